"""The paper study's report: figures like the paper's, the tables behind them, the claims' verdicts.

Writes into the study folder::

    fig3_trajectories.{png,svg}      platoon 'o-u-u-o', no sharing vs fully coupled (paper Fig. 3)
    fig4_pform_delay_free.{png,svg}  P_T^form over types x topologies per formation (Fig. 4)
    fig5_6_slices.{png,svg}          slices for 'o-u-o-u' and 'u-o-o-o' (Fig. 5 and 6)
    fig7_pform_delayed.{png,svg}     the same with tau = 0.5 Ts (Fig. 7)
    fig_delay_change.{png,svg}       P(tau = 0.5 Ts) - P(tau = 0) per run
    fig_time_series.{png,svg}        pair distance errors and V(t) of the default grid point
    REPORT.md
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.io import atomic_write_text
from .claims import PARTLY, REPRODUCED, check_claims
from .montecarlo import AGREEMENT, claims_with_intervals, grid_means, interval_note, is_monte_carlo

SLICE_TYPES = ("o-u-o-u", "u-o-o-o")


def _axis_values(study, column):
    seen = []
    for r in study.runs:
        v = r.columns[column]
        if v not in seen:
            seen.append(v)
    return seen


def _find(study, **cols):
    for r in study.runs:
        if all(r.columns.get(k) == v for k, v in cols.items()):
            return r
    raise KeyError(cols)


def _fmt(x, nd=4):
    if isinstance(x, float):
        return f"{x:.{nd}f}" if math.isfinite(x) else str(x)
    return str(x)


def _md_table(header, rows, nd=4):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        out.append("| " + " | ".join(_fmt(x, nd) for x in r) + " |")
    return "\n".join(out)


def write_paper_report(study, out: Path, rows: list[dict], ros_checks: list[dict] | None = None) -> dict:
    """Figures, REPORT.md; returns {'claims': [...], 'figures': [...]}."""
    from .. import plotting
    from ..sim.engines import ENGINES

    out = Path(out)
    flat = [{**r["columns"], **r["metrics"]} for r in rows]
    formations = _axis_values(study, "formation")
    types = _axis_values(study, "types")
    topologies = _axis_values(study, "topology")
    taus = sorted({float(v) for v in _axis_values(study, "tau")})
    replicates = flat if is_monte_carlo(flat) else None
    if replicates:  # Monte Carlo: tables and figures of the means over the channel realisations
        flat = grid_means(replicates, study.columns)
    P = {(r["formation"], r["types"], r["topology"], float(r["tau"])): r["p_form"] for r in flat}
    tab = {
        (f, t): np.array([[P[(f, ty, to, t)] for to in topologies] for ty in types]) for f in formations for t in taus
    }
    figs = []
    # (a) Fig. 3 and (f) time series: re-run with histories.
    r_none = _find(study, formation="platoon", types="o-u-u-o", topology="none", tau=0.0)
    r_full = _find(study, formation="platoon", types="o-u-u-o", topology="complete", tau=0.0)
    r_def = _find(study, formation="triangle", types="o-u-u-o", topology="complete", tau=0.0)
    res = ENGINES["batched"]([study.scenarios[r.index] for r in (r_none, r_full, r_def)], histories=True)
    figs += plotting.plot_trajectory_pair(
        res[0],
        res[1],
        (
            f"no information sharing (P = {P[('platoon', 'o-u-u-o', 'none', 0.0)]:.4f} m)",
            f"fully coupled (P = {P[('platoon', 'o-u-u-o', 'complete', 0.0)]:.4f} m)",
        ),
        out / "fig3_trajectories",
        "platoon 'o-u-u-o': references dashed, drive-aways thick",
    )
    figs += plotting.heatmaps(
        [tab[(f, taus[0])] for f in formations],
        types,
        topologies,
        [f"'{f}', delay-free" for f in formations],
        out / "fig4_pform_delay_free",
        "P_T^form (m) over robot types x communication topologies",
    )
    series = [{f"{ty} ({f})": tab[(f, taus[0])][types.index(ty)] for f in formations} for ty in SLICE_TYPES]
    figs += plotting.slices(
        series, topologies, [f"'{ty}'" for ty in SLICE_TYPES], out / "fig5_6_slices", "slices of P_T^form, delay-free"
    )
    figs += plotting.heatmaps(
        [tab[(f, taus[1])] for f in formations],
        types,
        topologies,
        [f"'{f}', tau = {taus[1]:g} s" for f in formations],
        out / "fig7_pform_delayed",
        "P_T^form (m) with delayed sharing",
    )
    figs += plotting.heatmaps(
        [tab[(f, taus[1])] - tab[(f, taus[0])] for f in formations],
        types,
        topologies,
        [f"'{f}'" for f in formations],
        out / "fig_delay_change",
        f"change caused by the delay: P(tau = {taus[1]:g} s) - P(tau = 0) (m)",
        fmt="{:+.3f}",
        diverging=True,
        cbar_label="ΔP_T^form (m)",
    )
    figs += plotting.time_series(
        res[2], out / "fig_time_series", "triangle 'o-u-u-o', complete, tau = 0: pair distance errors and V(t)"
    )
    if replicates:
        claims = claims_with_intervals(replicates, study.columns, formations, types, topologies, taus)
    else:
        claims = check_claims(flat, formations, types, topologies, taus)
    text = _report_text(study, flat, formations, types, topologies, taus, tab, claims, ros_checks)
    atomic_write_text(out / "REPORT.md", text)
    return {"claims": claims, "figures": [str(p) for p in figs]}


def claims_table(claims) -> str:
    lines = [f"{'claim':<72} {'verdict':<15} deciding figures"]
    for c in claims:
        lines.append(f"{str(c.number) + '. ' + c.text:<72} {c.verdict:<15} {c.summary}")
        if hasattr(c, "support_ci"):
            lines.append(f"{'':<72} {'':<15} {interval_note(c)}")
    return "\n".join(lines)


def _report_text(study, flat, formations, types, topologies, taus, tab, claims, ros_checks) -> str:
    sc = study.scenarios[0]
    n = len(flat)
    mc = "replicates" in flat[0]
    what = (
        f"{n} grid points, each over {flat[0]['replicates']} channel realisations (seeds "
        f"{study.data['seeds'][0]}..{study.data['seeds'][-1]}; {n * flat[0]['replicates']} runs)"
        if mc
        else f"{n} runs"
    )
    parts = [
        "# The paper study, reproduced and judged\n",
        f"{what} ({len(types)} robot types x {len(topologies)} topologies x {len(formations)} formations x "
        f"{len(taus)} delays) of the scenario `{study.data['base']}`, as `docs/paper-study.md` pins them down: "
        f"m = {sc.m} robots on a lemniscate of Gerono (A = 2 m, B = 1 m, 60 s lap), Ts = {sc.ts_s} s, "
        f"N = {sc.steps} steps, exact zero-order-hold integration; gains k_xu, k_yu, k_θu = "
        f"{sc.unicycle_gains}, k_xo, k_yo, k_θo = {sc.omni_gains}, coupling k_x, k_y = {sc.coupling_gains} on "
        f"every edge; drive-aways of robot 2 in steps [1500, 1700) and robot 4 in [3500, 3700); "
        f"as-measured sharing; delays tau = {', '.join(f'{t:g} s' for t in taus)}. "
        f"P_T^form sums, over the six pairs, the RMS error in keeping each pair's reference distance "
        f"(l = N + 1 samples). Every number below is in `results.csv` at full precision.\n",
        "## Verdicts\n",
        f"A claim's support is the share of its cases that agree with it (criteria below): "
        f"reproduced at >= {REPRODUCED:.0%}, partly at >= {PARTLY:.0%}, otherwise not reproduced. "
        "The verdicts are computed by `mixed_coord.study.claims`; nothing here is written by hand.\n",
    ]
    if mc:
        parts += [
            f"Monte Carlo: every P_T^form below is the mean over the channel realisations; each claim is "
            f"judged at the means, and on every realisation alone, which gives its support a 95 % "
            f"Student-t interval over the realisations; a case whose outcome is not the same in at least "
            f"{AGREEMENT:.0%} of the realisations is marked not significant (n.s.).\n",
            _md_table(
                ("claim", "verdict", "support", "95 % interval", "n.s. cases", "deciding figures"),
                [
                    (
                        f"{c.number}. {c.text}",
                        c.verdict + (" (flips inside the interval)" if c.flips else ""),
                        f"{c.support:.0%} of {c.cases}",
                        f"{c.support_ci[0]:.0%}–{c.support_ci[1]:.0%}",
                        len(c.not_significant),
                        c.summary,
                    )
                    for c in claims
                ],
            ),
            "",
        ]
    else:
        parts += [
            _md_table(
                ("claim", "verdict", "support", "deciding figures"),
                [(f"{c.number}. {c.text}", c.verdict, f"{c.support:.0%} of {c.cases}", c.summary) for c in claims],
            ),
            "",
        ]
    for c in claims:
        parts += [
            f"### Claim {c.number}: {c.text}\n",
            f"Criterion: {c.criterion}. Support {c.support:.0%} of {c.cases} cases: **{c.verdict}**; {c.summary}.\n",
        ]
        if mc:
            parts += [
                interval_note(c) + ".\n",
                _md_table(
                    (*c.deciding_header, "agreement", "significant"),
                    [(*d, f"{a:.0%}", "yes" if a >= AGREEMENT else "n.s.") for d, a in zip(c.deciding, c.agreement)],
                ),
                "",
            ]
        else:
            parts += [_md_table(c.deciding_header, c.deciding), ""]
    for t in taus:
        for f in formations:
            parts += [
                f"## P_T^form (m), formation '{f}', tau = {t:g} s ({'Fig. 4' if t == taus[0] else 'Fig. 7'})\n",
                _md_table(("types", *topologies), [(ty, *tab[(f, t)][i]) for i, ty in enumerate(types)]),
                "",
            ]
    for f in formations:
        d = tab[(f, taus[1])] - tab[(f, taus[0])]
        parts += [
            f"## Change caused by the delay, formation '{f}' (P(tau = {taus[1]:g} s) - P(0), m)\n",
            _md_table(("types", *topologies), [(ty, *d[i]) for i, ty in enumerate(types)]),
            "",
        ]
    if mc:
        parts += [
            "## P_T^form over the realisations: means and 95 % intervals\n",
            _md_table(
                ("formation", "types", "topology", "tau", "mean", "low", "high", "realisations"),
                [
                    (
                        r["formation"],
                        r["types"],
                        r["topology"],
                        r["tau"],
                        r["p_form"],
                        r["p_form_lo"],
                        r["p_form_hi"],
                        r["replicates"],
                    )
                    for r in flat
                ],
            ),
            "",
        ]
    parts += [
        "## Slices (Fig. 5 and 6)\n",
        _md_table(
            ("types", "formation", *topologies),
            [(ty, f, *tab[(f, taus[0])][types.index(ty)]) for ty in SLICE_TYPES for f in formations],
        ),
        "",
    ]
    if ros_checks:
        worst = max(c["max_abs_diff"] for c in ros_checks)
        parts += [
            "## Through the ROS 2 graph\n",
            f"{len(ros_checks)} grid points were also run through the full ROS 2 graph in lock-step mode; "
            f"the largest difference from the in-process run over every state and P_T^form is {worst:.3g}.\n",
            _md_table(
                ("run", "formation", "types", "topology", "tau", "P in-process", "P ROS", "max |state diff|", "bag"),
                [
                    (
                        c["run"],
                        c["formation"],
                        c["types"],
                        c["topology"],
                        c["tau"],
                        c["p_in_process"],
                        c["p_ros"],
                        f"{c['max_abs_diff']:.3g}",
                        c["bag"],
                    )
                    for c in ros_checks
                ],
                nd=12,
            ),
            "",
        ]
    parts += [
        "## Figures\n",
        "![Fig. 3](fig3_trajectories.png)\n",
        "![Fig. 4](fig4_pform_delay_free.png)\n",
        "![Fig. 5 and 6](fig5_6_slices.png)\n",
        "![Fig. 7](fig7_pform_delayed.png)\n",
        "![delay change](fig_delay_change.png)\n",
        "![time series](fig_time_series.png)\n",
    ]
    return "\n".join(parts)
