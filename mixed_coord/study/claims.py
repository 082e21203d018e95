"""The paper's four claims, each checked against the study's numbers by a stated criterion.

Every verdict is computed here from the results rows; nothing is written by
hand. A claim's *support* is the fraction of its cases that agree with it:

    support >= 0.75: reproduced;  0.40 <= support < 0.75: partly;  below: not reproduced.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

REPRODUCED, PARTLY = 0.75, 0.40
TOPOLOGY_EDGES = {"complete": 6, "ring": 4, "path": 3, "star": 3, "pairs": 2, "cross-pairs": 2, "none": 0}
HOMOGENEOUS = ("u-u-u-u", "o-o-o-o")
CLOSE_REL = 0.05


@dataclass
class Claim:
    number: int
    text: str
    criterion: str
    support: float
    cases: int
    verdict: str
    deciding: list = field(default_factory=list)  # rows of (case, figures...) for the report
    deciding_header: tuple = ()
    summary: str = ""
    hits: list = field(default_factory=list)  # per case (in the order of ``deciding``): does it agree?


def verdict_of(support: float) -> str:
    if support >= REPRODUCED:
        return "reproduced"
    if support >= PARTLY:
        return "partly"
    return "not reproduced"


def _table(rows):
    """{(formation, types, topology, tau): p_form}"""
    return {(r["formation"], r["types"], r["topology"], float(r["tau"])): float(r["p_form"]) for r in rows}


def _ranks(x):
    x = np.asarray(x, float)
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x), dtype=float)
    for v in np.unique(x):  # average ranks over ties
        sel = x == v
        ranks[sel] = ranks[sel].mean()
    return ranks


def spearman(x, y) -> float:
    rx, ry = _ranks(x), _ranks(y)
    rx, ry = rx - rx.mean(), ry - ry.mean()
    den = np.sqrt((rx * rx).sum() * (ry * ry).sum())
    return float((rx * ry).sum() / den) if den else 0.0


def check_claims(rows, formations, types, topologies, taus) -> list[Claim]:
    """The four claims over the paper grid (``taus`` = (0, delayed))."""
    P = _table(rows)
    tau0, tau1 = taus
    claims = []

    # 1. with every robot communicating, P_T^form is smallest
    dec, hits, hit = [], 0, []
    for f in formations:
        for ty in types:
            vals = {to: P[(f, ty, to, tau0)] for to in topologies}
            best = min(vals, key=vals.get)
            hit.append(best == "complete")
            hits += hit[-1]
            rank = sorted(vals.values()).index(vals["complete"]) + 1
            dec.append((f, ty, vals["complete"], best, vals[best], rank))
    n = len(dec)
    claims.append(
        Claim(
            1,
            "with every robot communicating, P_T^form is smallest",
            "per formation and robot types, delay-free: the complete topology has the smallest "
            "P_T^form of the seven topologies",
            hits / n,
            n,
            verdict_of(hits / n),
            dec,
            ("formation", "types", "P complete", "best topology", "P best", "rank of complete (1-7)"),
            f"complete is the best topology in {hits} of {n} cases",
            hits=hit,
        )
    )

    # 2. with less sharing, P_T^form tends to grow
    dec, hits, hit = [], 0, []
    edges = [TOPOLOGY_EDGES[t] for t in topologies]
    for f in formations:
        for ty in types:
            vals = [P[(f, ty, to, tau0)] for to in topologies]
            rho = spearman(edges, vals)
            hit.append(bool(rho < 0))
            hits += hit[-1]
            dec.append((f, ty, rho, vals[topologies.index("complete")], vals[topologies.index("none")]))
    n = len(dec)
    claims.append(
        Claim(
            2,
            "with less sharing, P_T^form tends to grow",
            "per formation and robot types, delay-free: the Spearman rank correlation between the "
            "number of shared links (complete 6, ring 4, path 3, star 3, pairs 2, cross-pairs 2, none 0) "
            "and P_T^form is negative",
            hits / n,
            n,
            verdict_of(hits / n),
            dec,
            ("formation", "types", "Spearman rho", "P complete", "P none"),
            f"negative in {hits} of {n} cases; mean rho = {np.mean([d[2] for d in dec]):+.2f}",
            hits=hit,
        )
    )

    # 3. with tau = 0.5 Ts, performance is close to that of no sharing at all
    dec, hits, closer, within, hit = [], 0, 0, 0, []
    for f in formations:
        for ty in types:
            p_none = P[(f, ty, "none", tau1)]
            for to in topologies:
                if to == "none":
                    continue
                pd, p0 = P[(f, ty, to, tau1)], P[(f, ty, to, tau0)]
                rel = abs(pd - p_none) / p_none
                near = abs(pd - p_none) < abs(pd - p0)
                within += rel <= CLOSE_REL
                closer += near
                hit.append(bool(rel <= CLOSE_REL and near))
                hits += hit[-1]
                dec.append((f, ty, to, pd, p_none, rel, p0, "yes" if near else "no"))
    n = len(dec)
    claims.append(
        Claim(
            3,
            "with tau = 0.5 Ts, performance is close to that of no sharing at all",
            f"per formation, robot types and topology other than none: P_T^form with tau = 0.5 Ts is "
            f"within {CLOSE_REL:.0%} of P_T^form without sharing and closer to it than to the "
            f"delay-free P_T^form of the same topology (the delay, not the topology, makes the sharing "
            f"useless)",
            hits / n,
            n,
            verdict_of(hits / n),
            dec,
            (
                "formation",
                "types",
                "topology",
                "P delayed",
                "P none",
                "|rel. diff| to none",
                "P delay-free",
                "closer to none",
            ),
            f"both in {hits} of {n} cases: within {CLOSE_REL:.0%} of no sharing in {within}, closer to "
            f"no sharing than to the delay-free value in {closer}; median change from delay-free "
            f"{np.median([abs(d[3] - d[6]) / d[6] for d in dec]):.1%}",
            hits=hit,
        )
    )

    # 4. mixed groups tend to do better than all-unicycle or all-omni groups
    dec, hits, either, hit = [], 0, 0, []
    mixed = [t for t in types if t not in HOMOGENEOUS]
    for f in formations:
        for to in topologies:
            hom = {h: P[(f, h, to, tau0)] for h in HOMOGENEOUS if h in types}
            for ty in mixed:
                p = P[(f, ty, to, tau0)]
                hit.append(bool(p < min(hom.values())))
                hits += hit[-1]
                either += p < max(hom.values())
                dec.append((f, to, ty, p, hom.get("u-u-u-u"), hom.get("o-o-o-o")))
    n = len(dec)
    claims.append(
        Claim(
            4,
            "mixed groups tend to do better than all-unicycle or all-omni groups",
            "per formation and topology, delay-free: a mixed group's P_T^form is below both the "
            "all-unicycle and the all-omni group's",
            hits / n,
            n,
            verdict_of(hits / n),
            dec,
            ("formation", "topology", "types", "P mixed", "P u-u-u-u", "P o-o-o-o"),
            f"below both in {hits} of {n} cases, below at least one in {either} of {n}",
            hits=hit,
        )
    )
    return claims
