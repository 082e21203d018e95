"""The study beyond the paper: its report (which of the paper's claims hold for each coupling law).

Writes into the study folder::

    fig_pform_vs_delay.{png,svg}   mean P_T^form over types x formations vs delay, per topology, per coupling
    fig_pform_vs_loss.{png,svg}    the same vs message loss (delay-free)
    fig_delay_margins.{png,svg}    delay margin of the linearised loop per topology and coupling
    margins.json                   the margins and their nonlinear checks (reused by a rerun of the same study)
    REPORT.md

Every verdict is computed by :mod:`mixed_coord.study.claims` from ``results.csv``
(the paper's claims on the delay-free, loss-free rows of each coupling, claim 3
with τ = 0.5·Ts), nothing is written by hand. A run that diverged counts as
P_T^form = ∞ (worse than any completed run).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..core.io import atomic_write_text
from .claims import CLOSE_REL, PARTLY, REPRODUCED, check_claims
from .paper import _axis_values, _md_table

MARGIN_TYPES = "o-u-u-o"
MARGIN_FORMATION = "triangle"


def _p(r) -> float:
    return float(r["p_form"]) if r.get("status") == "completed" else math.inf


def beyond_tables(flat: list[dict]) -> dict:
    """{(formation, types, topology, coupling, tau, loss): P} with diverged runs as inf."""
    return {
        (r["formation"], r["types"], r["topology"], r["coupling"], float(r["tau"]), float(r["loss"])): _p(r)
        for r in flat
    }


def claims_per_coupling(flat, formations, types, topologies, couplings, ts_s) -> dict:
    """coupling -> the four claims on its loss-free rows with taus (0, 0.5 Ts)."""
    out = {}
    for c in couplings:
        rows = [{**r, "p_form": _p(r)} for r in flat if r["coupling"] == c and float(r["loss"]) == 0.0]
        out[c] = check_claims(rows, formations, types, topologies, (0.0, 0.5 * ts_s))
    return out


def delay_effect(P, formations, types, topologies, coupling, taus, loss=0.0) -> list[tuple]:
    """Per delay: share of cases closer to no sharing than to delay-free, median |change|, diverged count."""
    rows = []
    for tau in taus[1:]:
        closer = within = n = div = 0
        changes = []
        for f in formations:
            for ty in types:
                p_none = P[(f, ty, "none", coupling, tau, loss)]
                for to in topologies:
                    if to == "none":
                        continue
                    pd, p0 = P[(f, ty, to, coupling, tau, loss)], P[(f, ty, to, coupling, 0.0, loss)]
                    n += 1
                    if not math.isfinite(pd):
                        div += 1
                        continue
                    closer += abs(pd - p_none) < abs(pd - p0)
                    within += abs(pd - p_none) / p_none <= CLOSE_REL
                    changes.append((pd - p0) / p0)
        rows.append((tau, n, closer, within, div, float(np.median(changes)) if changes else math.nan))
    return rows


def _mean_over(P, formations, types, topology, coupling, tau, loss) -> float:
    vals = [P[(f, ty, topology, coupling, tau, loss)] for f in formations for ty in types]
    return float(np.mean(vals)) if all(math.isfinite(v) for v in vals) else math.inf


def _margin_of(sc) -> dict:
    from ..analysis.margin import delay_margin

    return delay_margin(sc)


def _margins(study, topologies, couplings, jobs: int = 1, cluster: str | None = None) -> list[dict]:
    """Delay margins of the linearised loop for the default types and formation, per topology and coupling
    (spread over ``jobs`` worker processes, or the Dask cluster ``cluster``)."""
    keys, scs = [], []
    for c in couplings:
        for to in topologies:
            run = next(
                r
                for r in study.runs
                if all(
                    r.columns[k] == v
                    for k, v in (
                        ("types", MARGIN_TYPES),
                        ("formation", MARGIN_FORMATION),
                        ("topology", to),
                        ("coupling", c),
                        ("tau", 0.0),
                        ("loss", 0.0),
                    )
                )
            )
            keys.append((c, to))
            scs.append(study.scenarios[run.index])
    from .pool import open_pool

    with open_pool(min(jobs, len(scs)) if len(scs) > 1 else 1, cluster) as pool:
        results = pool.map(_margin_of, scs)
    return [{"coupling": c, "topology": to, **res} for (c, to), res in zip(keys, results)]


def _dash(x):
    return "-" if x is None else ("yes" if x is True else "no" if x is False else x)


def write_beyond_report(
    study, out: Path, rows: list[dict], margins: bool = True, jobs: int = 1, cluster: str | None = None
) -> dict:
    """Figures, margins.json and REPORT.md; returns {'claims': {coupling: [...]}, 'figures': [...]}."""
    from .. import plotting

    out = Path(out)
    flat = [{**r["columns"], **r["metrics"]} for r in rows]
    formations = _axis_values(study, "formation")
    types = _axis_values(study, "types")
    topologies = _axis_values(study, "topology")
    couplings = _axis_values(study, "coupling")
    taus = sorted({float(v) for v in _axis_values(study, "tau")})
    losses = sorted({float(v) for v in _axis_values(study, "loss")})
    sc0 = study.scenarios[0]
    ts = sc0.ts_s
    P = beyond_tables(flat)
    claims = claims_per_coupling(flat, formations, types, topologies, couplings, ts)

    figs = []
    delay_series = [
        {to: [_mean_over(P, formations, types, to, c, t, 0.0) for t in taus] for to in topologies} for c in couplings
    ]
    figs += plotting.line_panels(
        delay_series,
        [t / ts for t in taus],
        [f"coupling '{c}', no loss" for c in couplings],
        out / "fig_pform_vs_delay",
        "delay τ / Ts",
        logx=True,
        logy=True,
        suptitle="mean P_T^form over robot types and formations vs delay",
        ylabel="mean P_T^form (m)",
    )
    loss_series = [
        {to: [_mean_over(P, formations, types, to, c, 0.0, lo) for lo in losses] for to in topologies}
        for c in couplings
    ]
    figs += plotting.line_panels(
        loss_series,
        losses,
        [f"coupling '{c}', τ = 0" for c in couplings],
        out / "fig_pform_vs_loss",
        "message loss probability",
        logy=True,
        suptitle="mean P_T^form over robot types and formations vs Bernoulli loss",
        ylabel="mean P_T^form (m)",
    )
    margin_rows = []
    if margins:
        cache = out / "margins.json"
        old = json.loads(cache.read_text()) if cache.is_file() else {}
        if isinstance(old, dict) and old.get("fingerprint") == study.fingerprint:
            margin_rows = old["margins"]  # same study: a rerun reuses its margins
        else:
            margin_rows = _margins(study, [t for t in topologies if t != "none"], couplings, jobs, cluster)
            atomic_write_text(
                cache, json.dumps({"fingerprint": study.fingerprint, "margins": margin_rows}, indent=2, default=str)
            )
        series = [
            {
                c: [
                    (m["margin_samples"] if m["margin_samples"] is not None else m["searched_up_to"])
                    for m in margin_rows
                    if m["coupling"] == c
                ]
                for c in couplings
            }
        ]
        open_ = []
        for c in couplings:
            tops = [f"{m['topology']}" for m in margin_rows if m["coupling"] == c and m["margin_samples"] is None]
            lims = sorted(
                {m["searched_up_to"] for m in margin_rows if m["coupling"] == c and m["margin_samples"] is None}
            )
            if tops:
                open_.append(f"{c}: {', '.join(tops)} (up to {'/'.join(map(str, lims))})")
        figs += plotting.slices(
            series,
            [t for t in topologies if t != "none"],
            [f"'{MARGIN_TYPES}', {MARGIN_FORMATION}: largest stable delay (samples)"],
            out / "fig_delay_margins",
            "delay margin of the linearised sampled loop\nbar at the scan limit, no instability "
            "found, for\n" + "\n".join(open_)
            if open_
            else "delay margin of the linearised sampled loop",
            ylabel="delay margin (samples)",
        )
    text = _report(study, flat, formations, types, topologies, couplings, taus, losses, P, claims, margin_rows, ts)
    atomic_write_text(out / "REPORT.md", text)
    return {"claims": claims, "figures": [str(p) for p in figs], "margins": margin_rows}


def claims_matrix(claims: dict) -> str:
    couplings = list(claims)
    lines = [f"{'claim':<70} " + " ".join(f"{c:<34}" for c in couplings)]
    for n in range(4):
        c0 = claims[couplings[0]][n]
        lines.append(
            f"{str(c0.number) + '. ' + c0.text:<70} "
            + " ".join(f"{claims[c][n].verdict + f' ({claims[c][n].support:.0%})':<34}" for c in couplings)
        )
    return "\n".join(lines)


def _report(study, flat, formations, types, topologies, couplings, taus, losses, P, claims, margin_rows, ts) -> str:
    sc = study.scenarios[0]
    n = len(flat)
    div = sum(1 for r in flat if r.get("status") != "completed")
    parts = [
        "# Beyond the paper: a synchronising coupling, delays and loss\n",
        f"{n} runs ({len(types)} robot types x {len(topologies)} topologies x {len(formations)} formations x "
        f"{len(couplings)} coupling laws x {len(taus)} delays x {len(losses)} loss rates) of the scenario "
        f"`{study.data['base']}` (the paper study's set-up, docs/paper-study.md: m = {sc.m}, Ts = {sc.ts_s} s, "
        f"N = {sc.steps}, drive-aways of robots 2 and 4, coupling gains k_x, k_y = {sc.coupling_gains} on "
        f"every link, as-measured sharing). Coupling laws: "
        + ", ".join(f"`{c}`" for c in couplings)
        + " (`paper`: k ê(e − ê)/sqrt(1 + e² + ê²) per axis, as printed; `consensus`: k (e_i − ê_j)). Delays "
        f"τ = {', '.join(f'{t / ts:g} Ts' for t in taus)}; Bernoulli message loss "
        f"{', '.join(f'{lo:.0%}' for lo in losses)} on every link (seed {sc.channels.seed}, the same "
        f"realisation for every grid point with the same links), the receiver holding the newest value. "
        f"{div} of {n} runs diverged (a position error above {sc.max_error_m} m); they count as "
        f"P_T^form = inf. Every number is in `results.csv` at full precision.\n",
        "## Which of the paper's claims hold, per coupling\n",
        f"The paper's four claims, each judged exactly as in the paper study's report "
        f"(`mixed_coord.study.claims`: support = share of cases agreeing, reproduced at >= {REPRODUCED:.0%}, "
        f"partly at >= {PARTLY:.0%}), on each coupling's loss-free rows; claim 3 compares τ = 0.5·Ts with "
        f"τ = 0. Computed, not written.\n",
        _md_table(
            ("claim", *[f"`{c}`" for c in couplings]),
            [
                (
                    f"{claims[couplings[0]][i].number}. {claims[couplings[0]][i].text}",
                    *[
                        f"**{claims[c][i].verdict}** ({claims[c][i].support:.0%} of {claims[c][i].cases}): "
                        f"{claims[c][i].summary}"
                        for c in couplings
                    ],
                )
                for i in range(4)
            ],
        ),
        "",
    ]
    # consensus vs paper
    if len(couplings) == 2:
        a, b = couplings
        parts += [
            f"## `{b}` against `{a}`\n",
            f"Share of grid points (formation x types x topology other than none) where `{b}` gives a "
            f"smaller P_T^form than `{a}`, per delay and loss:\n",
        ]
        tab = []
        for t in taus:
            row = [f"{t / ts:g} Ts"]
            for lo in losses:
                wins = tot = 0
                for f in formations:
                    for ty in types:
                        for to in topologies:
                            if to == "none":
                                continue
                            tot += 1
                            wins += P[(f, ty, to, b, t, lo)] < P[(f, ty, to, a, t, lo)]
                row.append(f"{wins / tot:.0%} ({wins}/{tot})")
            tab.append(row)
        parts += [_md_table(("delay", *[f"loss {lo:.0%}" for lo in losses]), tab), ""]
    parts += [
        "## Does delay make sharing useless (claim 3 at every delay)?\n",
        "Per coupling and delay, over formation x types x topology other than none (loss-free): cases whose "
        "P_T^form is closer to no sharing than to the delay-free value of the same topology, cases within "
        f"{CLOSE_REL:.0%} of no sharing, diverged runs, and the median relative change from delay-free.\n",
    ]
    for c in couplings:
        rows = delay_effect(P, formations, types, topologies, c, taus)
        parts += [
            f"### `{c}`\n",
            _md_table(
                (
                    "delay",
                    "cases",
                    "closer to none",
                    f"within {CLOSE_REL:.0%} of none",
                    "diverged",
                    "median change from τ = 0",
                ),
                [
                    (f"{t / ts:g} Ts", nn, cl, wi, dv, f"{md:+.2%}" if math.isfinite(md) else "n/a")
                    for t, nn, cl, wi, dv, md in rows
                ],
            ),
            "",
        ]
    parts += [
        "## P_T^form vs delay and loss, per topology\n",
        "Mean over the robot types and formations (inf when a run diverged); the figures plot these.\n",
    ]
    for c in couplings:
        parts += [
            f"### `{c}`, vs delay (no loss)\n",
            _md_table(
                ("topology", *[f"τ = {t / ts:g} Ts" for t in taus]),
                [(to, *[_mean_over(P, formations, types, to, c, t, 0.0) for t in taus]) for to in topologies],
            ),
            "",
            f"### `{c}`, vs loss (τ = 0)\n",
            _md_table(
                ("topology", *[f"loss {lo:.0%}" for lo in losses]),
                [(to, *[_mean_over(P, formations, types, to, c, 0.0, lo) for lo in losses]) for to in topologies],
            ),
            "",
        ]
    if margin_rows:
        parts += [
            "## Delay margins per topology\n",
            f"Largest uniform delay keeping the linearisation of the sampled closed loop (about the reference, "
            f"the delay buffer as states; `mixed-coord analyze`) stable, for '{MARGIN_TYPES}' in the "
            f"{MARGIN_FORMATION} formation. The loop is time varying, so stability is that of its "
            f"monodromy matrix over the reference period: ρ̄ = exp(λ_max) is the mean growth per sample "
            f"(stable below 1). Checked against nonlinear runs (no perturbation, small initial offset, "
            f"whole periods) at the margin and one sample beyond. 'none up to N': no instability "
            f"up to N samples (the scan's limit). Near the margin the growth per sample is tiny (|λ_max| ~ "
            f"1e-6 .. 1e-4), so a {sc.steps}-step run beyond the margin need not diverge within the run.\n",
            _md_table(
                (
                    "coupling",
                    "topology",
                    "margin (samples)",
                    "margin (s)",
                    "ρ̄ at margin",
                    "ρ̄ beyond",
                    "nonlinear at margin",
                    "nonlinear beyond",
                    "separates",
                ),
                [
                    (
                        m["coupling"],
                        m["topology"],
                        m["margin_samples"] if m["margin_samples"] is not None else f"none up to {m['searched_up_to']}",
                        m["margin_s"] if m["margin_s"] is not None else "-",
                        *[
                            _dash(m.get(key))
                            for key in (
                                "rho_at_margin",
                                "rho_beyond",
                                "nonlinear_at_margin",
                                "nonlinear_beyond",
                                "separates",
                            )
                        ],
                    )
                    for m in margin_rows
                ],
                nd=6,
            ),
            "",
        ]
    for c in couplings:
        for cl in claims[c]:
            parts += [
                f"### `{c}`, claim {cl.number}: {cl.text}\n",
                f"Criterion: {cl.criterion}. Support {cl.support:.0%} of {cl.cases} cases: **{cl.verdict}**; "
                f"{cl.summary}.\n",
                _md_table(cl.deciding_header, cl.deciding),
                "",
            ]
    parts += ["## Figures\n", "![P vs delay](fig_pform_vs_delay.png)\n", "![P vs loss](fig_pform_vs_loss.png)\n"]
    if margin_rows:
        parts += ["![delay margins](fig_delay_margins.png)\n"]
    return "\n".join(parts)
