"""Perturbation-direction sensitivity and coupling-gain tuning, on P_T^form.

A case is one list of perturbations replacing the scenario's own: the scenario's own list
('own'), or a push (world velocity, the spec's drive-away speed and window) of one robot in
+x, −x, +y or −y ('push'), since a unicycle's drive-away twist can only point along its heading.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import memory
from ..core.errors import ConfigError
from ..core.scenario import Scenario
from .runs import RUN_CHUNK, p_form_batch
from .variants import drive_away_cases, perturbation_dicts, push_cases, topology_with_gains, variant

CASE_KINDS = ("own", "push")


def cases_for(sc: Scenario, kinds=CASE_KINDS) -> list:
    """[(label, perturbation list)] for the case kinds ('own', 'push')."""
    out = []
    for kind in kinds:
        if kind not in CASE_KINDS:
            raise ConfigError("--cases", kind, f"allowed case kinds: {', '.join(CASE_KINDS)}")
        if kind == "own":
            out.append(("own perturbations", perturbation_dicts(sc)))
        else:
            for robot, label, p in push_cases(sc):
                out.append((f"push r{robot} {label}", [p]))
    return out


def gain_variants(sc: Scenario, gains, cases, law: str | None = None) -> list:
    """Scenarios for every (k_x, k_y) in ``gains`` (None: the scenario's own gains) × every case, gains-major."""
    out = []
    for g in gains:
        for _, perts in cases:
            over = {"perturbations": perts}
            if g is not None:  # None: the scenario's own graph and gains, as given
                over.update(
                    {
                        "communication.topology": topology_with_gains(sc, *g),
                        "coupling.k_x": float(g[0]),
                        "coupling.k_y": float(g[1]),
                    }
                )
            if law:
                over["coupling.law"] = law
            out.append(variant(sc, over))
    return out


def sensitivity(sc: Scenario, engine: str = "auto") -> dict:
    """P_T^form of a drive-away of each robot in body ±x (and ±y for omni robots) and a push in world ±x, ±y,
    with the scenario's coupling and with k = 0.

    Returns
    -------
    dict
        ``rows``: one per (robot, direction) with ``p_form_coupled``, ``p_form_uncoupled``, ``ratio``;
        ``engine``, ``note``, ``speed_mps``, ``window``.
    """
    pushes = [(r, lab, p) for r, lab, p in drive_away_cases(sc)] + push_cases(sc)
    on = [variant(sc, {"perturbations": [p]}) for _, _, p in pushes]
    off_topo = topology_with_gains(sc, 0.0, 0.0)
    off = [
        variant(
            sc, {"perturbations": [p], "communication.topology": off_topo, "coupling.k_x": 0.0, "coupling.k_y": 0.0}
        )
        for _, _, p in pushes
    ]
    res = p_form_batch(on + off, engine)
    n = len(pushes)
    rows = []
    for i, (robot, label, p) in enumerate(pushes):
        a, b = float(res.p_form[i]), float(res.p_form[n + i])
        rows.append(
            {
                "robot": robot,
                "type": sc.types[robot - 1],
                "kind": p["kind"],
                "direction": label,
                "p_form_coupled": a,
                "p_form_uncoupled": b,
                "ratio": a / b if b > 0 and math.isfinite(b) else None,
            }
        )
    p0 = next((p for _, _, p in pushes if p["kind"] == "push"), {})
    return {
        "rows": rows,
        "engine": res.engine,
        "note": res.note,
        "speed_mps": float(np.hypot(*p0.get("velocity_mps", [0, 0]))) if p0 else None,
        "window": [p0.get("start_step"), p0.get("stop_step")] if p0 else None,
    }


def _mean_pform(sc, gains, cases, law, engine, pool=None):
    res = p_form_batch(gain_variants(sc, gains, cases, law), engine, pool=pool)
    pf = res.p_form.reshape(len(gains), len(cases))
    return np.mean(pf, axis=1), res


def tune_memory_estimate(sc: Scenario, members: int, engine: str = "auto") -> memory.Estimate:
    """What :func:`tune` allocates for its largest grid of ``members`` runs
    (:func:`mixed_coord.core.memory.tune_estimate`): the variants, and one chunk of the batched engine."""
    m, N, L = sc.m, sc.steps, len(sc.topology.links)
    random = sc.channels.random
    if engine == "reference":
        batch = memory.reference_run_estimate(N, m, L, memory.link_delays(sc))
    else:
        G = memory.max_neighbours(sc)
        batch = memory.batched_estimate(
            min(members, RUN_CHUNK),
            N,
            m,
            G,
            L,
            max(memory.link_delays(sc) + [0]),
            channels=random,
            pairs=len(sc.metric_pairs),
            predict=sc.channels.stale_policy == "predict",
        )
    return memory.tune_estimate(members, batch, m, L, N, random)


def tune(
    sc: Scenario,
    law: str | None = None,
    kinds=CASE_KINDS,
    engine: str = "auto",
    kx_range=(1e-3, 1e2),
    ky_range=(1e-3, 1e2),
    points: int = 6,
    rounds: int = 2,
    progress=None,
    pool=None,
) -> dict:
    """Choose uniform coupling gains (k_x, k_y) minimising the mean P_T^form over the cases.

    A coarse grid of ``points`` × ``points`` log-spaced gains over the ranges, then ``rounds``
    refinements: a 5 × 5 log grid around the best point, spanning one coarse step each way
    (clipped to the ranges), the step halving every round. Every grid (all gains × all cases) is one call of the
    batched engine (metrics only). A member that diverges counts as P_T^form = inf.

    Returns
    -------
    dict
        ``law``, ``cases`` (labels), ``best`` {k_x, k_y, mean_p_form}, ``uncoupled`` {mean_p_form},
        ``own`` {k_x, k_y, mean_p_form} (the scenario's gains), ``gain_ratio`` (best / uncoupled),
        ``improvement_pct``, ``evaluations``, ``engine``, ``note``, ``history`` (every grid point).

    ``pool`` (:func:`mixed_coord.study.pool.open_pool`: local processes or a Dask cluster) spreads each
    grid's runs over its workers.

    Raises
    ------
    ConfigError
        If its largest grid would need more memory than is available, before anything runs.
    """
    law = law or sc.coupling_law
    cases = cases_for(sc, kinds)
    members = max(points * points + 2, 25 if rounds else 0) * len(cases)
    est = tune_memory_estimate(sc, members, engine)
    big = max(est.parts, key=lambda p: p[1])[0] if est.parts else ""
    if big in ("scenario variants", "channel realisations"):
        memory.check(est, None, "--points", points, hint="use fewer grid points or cases")
    else:
        memory.check(est, None, "time.steps", sc.steps, hint="use fewer steps or robots")
    say = progress or (lambda msg: None)
    lx, ly = np.log10(kx_range), np.log10(ky_range)
    gx, gy = np.linspace(lx[0], lx[1], points), np.linspace(ly[0], ly[1], points)
    own = tuple(float(g) for g in sc.coupling_gains)
    grid = [(10**a, 10**b) for a in gx for b in gy]
    fixed = [(0.0, 0.0), None]
    say(f"coarse grid: {len(grid)} gain pairs x {len(cases)} cases, plus k = 0 and the scenario's gains")
    means, res = _mean_pform(sc, fixed + grid, cases, law, engine, pool)
    engines, notes = {res.engine}, {res.note} - {""}
    history = [
        {"k_x": (g or own)[0], "k_y": (g or own)[1], "mean_p_form": float(v)} for g, v in zip(fixed + grid, means)
    ]
    uncoupled, own_mean = float(means[0]), float(means[1])
    cand = list(zip(grid, means[2:]))
    (bx, by), bv = min(cand, key=lambda t: t[1])
    step_x, step_y = (gx[1] - gx[0]) if points > 1 else 0.5, (gy[1] - gy[0]) if points > 1 else 0.5
    for r in range(rounds):
        ax = np.unique(np.clip(np.log10(bx) + np.linspace(-step_x, step_x, 5), lx[0], lx[1]))
        ay = np.unique(np.clip(np.log10(by) + np.linspace(-step_y, step_y, 5), ly[0], ly[1]))
        local = [(10**a, 10**b) for a in ax for b in ay]
        say(f"refinement {r + 1}: {len(local)} gain pairs around k_x = {bx:.4g}, k_y = {by:.4g}")
        lm, res = _mean_pform(sc, local, cases, law, engine, pool)
        engines.add(res.engine)
        notes |= {res.note} - {""}
        history += [{"k_x": g[0], "k_y": g[1], "mean_p_form": float(v)} for g, v in zip(local, lm)]
        j = int(np.argmin(lm))
        if lm[j] < bv:
            (bx, by), bv = local[j], float(lm[j])
        step_x, step_y = step_x / 2, step_y / 2
    best = {"k_x": float(bx), "k_y": float(by), "mean_p_form": float(bv)}
    if uncoupled <= bv:  # no coupling is at least as good as every grid point: say so, choose it
        best = {"k_x": 0.0, "k_y": 0.0, "mean_p_form": uncoupled}
    ratio = best["mean_p_form"] / uncoupled if uncoupled > 0 and math.isfinite(uncoupled) else None
    return {
        "law": law,
        "cases": [c[0] for c in cases],
        "best": best,
        "uncoupled": {"mean_p_form": uncoupled},
        "own": {"k_x": own[0], "k_y": own[1], "mean_p_form": own_mean},
        "gain_ratio": ratio,
        "improvement_pct": (1 - ratio) * 100 if ratio is not None else None,
        "evaluations": len(history) * len(cases),
        "engine": "+".join(sorted(engines)),
        "note": "; ".join(sorted(notes)),
        "history": history,
        "ranges": {"k_x": list(kx_range), "k_y": list(ky_range)},
        "points": points,
        "rounds": rounds,
    }
