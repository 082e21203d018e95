"""Monte Carlo studies: grid points over many channel realisations, means with 95 % confidence intervals.

A study with ``replicates: N`` (or ``seeds:``) runs every grid point once per
channel seed (:mod:`mixed_coord.study.spec`). Here:

- :func:`mean_ci` is the mean and its two-sided 95 % Student-t interval,
  mean ± t_{0.975, n−1} · s / √n (s the sample standard deviation): the
  realisations of one grid point are independent draws of the channel;
- :func:`grid_means` folds the replicate rows of a study into one row per grid
  point (P_T^form the mean, with ``p_form_lo``, ``p_form_hi``, ``replicates``);
- :func:`claims_with_intervals` judges the paper's claims at the means, and
  again on every replicate alone (every grid point under the same seed): a
  claim's support gets a 95 % interval over the replicates, a verdict that
  changes inside it says so, and a case (one comparison of a claim) whose
  outcome is not the same in at least 95 % of the replicates is marked not
  significant.
"""

from __future__ import annotations

import math

import numpy as np

from .claims import check_claims, verdict_of

#: two-sided 95 % quantiles t_{0.975, df} of Student's t (df 1..30), then 40, 60, 120, inf
_T975 = {
    1: 12.706,
    2: 4.303,
    3: 3.182,
    4: 2.776,
    5: 2.571,
    6: 2.447,
    7: 2.365,
    8: 2.306,
    9: 2.262,
    10: 2.228,
    11: 2.201,
    12: 2.179,
    13: 2.160,
    14: 2.145,
    15: 2.131,
    16: 2.120,
    17: 2.110,
    18: 2.101,
    19: 2.093,
    20: 2.086,
    21: 2.080,
    22: 2.074,
    23: 2.069,
    24: 2.064,
    25: 2.060,
    26: 2.056,
    27: 2.052,
    28: 2.048,
    29: 2.045,
    30: 2.042,
    40: 2.021,
    60: 2.000,
    120: 1.980,
}
_Z975 = 1.959964
#: a case is significant when its outcome is the same in at least this share of the replicates
AGREEMENT = 0.95
REPLICATE_COLUMNS = ("replicate", "seed")


def t975(df: int) -> float:
    """t_{0.975, df}: the table above, linear in 1/df between its entries (exact at them)."""
    if df < 1:
        return math.inf
    if df in _T975:
        return _T975[df]
    keys = sorted(_T975)
    if df > keys[-1]:
        lo, hi, a, b = keys[-1], math.inf, _T975[keys[-1]], _Z975
    else:
        lo = max(k for k in keys if k < df)
        hi = min(k for k in keys if k > df)
        a, b = _T975[lo], _T975[hi]
    w = (1 / lo - 1 / df) / (1 / lo - (0 if hi == math.inf else 1 / hi))
    return a + w * (b - a)


def mean_ci(values) -> tuple[float, float, float]:
    """(mean, low, high) of the 95 % t interval; one value: (v, v, v). Non-finite values make it inf."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    if not np.all(np.isfinite(x)):
        return math.inf, math.inf, math.inf
    m = float(x.mean())
    if x.size == 1:
        return m, m, m
    h = t975(x.size - 1) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return m, m - h, m + h


def is_monte_carlo(rows) -> bool:
    return bool(rows) and "replicate" in rows[0]


def _key(row, columns):
    return tuple(row[c] for c in columns)


def grid_means(rows: list[dict], columns) -> list[dict]:
    """One row per grid point (its columns without replicate and seed): p_form the replicates' mean, with
    ``p_form_lo``, ``p_form_hi`` (95 % t interval) and ``replicates``; status 'completed' only if every
    replicate completed."""
    cols = [c for c in columns if c not in REPLICATE_COLUMNS]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(_key(r, cols), []).append(r)
    out = []
    for key, grp in groups.items():
        m, lo, hi = mean_ci([g["p_form"] for g in grp])
        status = "completed" if all(g.get("status") == "completed" for g in grp) else "diverged"
        out.append(
            {
                **dict(zip(cols, key)),
                "p_form": m,
                "p_form_lo": lo,
                "p_form_hi": hi,
                "replicates": len(grp),
                "status": status,
            }
        )
    return out


def claims_with_intervals(rows: list[dict], columns, formations, types, topologies, taus) -> list:
    """The claims at the grid means, each with ``support_ci`` (95 % over replicates), ``flips`` (the verdict
    at an end of that interval differs), ``not_significant`` (its cases' indices) and ``agreement`` (per
    case, the share of replicates with the mean's outcome)."""
    claims = check_claims(grid_means(rows, columns), formations, types, topologies, taus)
    by_rep: dict = {}
    for r in rows:
        by_rep.setdefault(r["replicate"], []).append(r)
    reps = [check_claims(grp, formations, types, topologies, taus) for _, grp in sorted(by_rep.items())]
    for i, c in enumerate(claims):
        supports = [rc[i].support for rc in reps]
        m, lo, hi = mean_ci(supports)
        c.support_ci = (max(0.0, lo), min(1.0, hi))
        ends = {verdict_of(c.support_ci[0]), verdict_of(c.support_ci[1])}
        c.flips = ends != {c.verdict}
        hits = np.array([rc[i].hits for rc in reps], dtype=bool)  # (replicates, cases)
        mine = np.array(c.hits, dtype=bool)
        c.agreement = (hits == mine[None, :]).mean(axis=0).tolist() if hits.size else []
        c.not_significant = [k for k, a in enumerate(c.agreement) if a < AGREEMENT]
        c.replicates = len(reps)
    return claims


def interval_note(c) -> str:
    """One line on a claim's 95 % interval and its cases that are not significant."""
    lo, hi = c.support_ci
    note = f"support 95 % interval {lo:.0%}–{hi:.0%} over {c.replicates} realisations"
    if c.flips:
        note += f"; the verdict flips inside it ({verdict_of(lo)} at {lo:.0%}, {verdict_of(hi)} at {hi:.0%})"
    ns = len(c.not_significant)
    note += f"; {ns} of {c.cases} cases not significant (outcome the same in < {AGREEMENT:.0%} of realisations)"
    return note
