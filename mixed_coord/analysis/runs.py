"""Metrics of many scenario variants at once: the batched engine (every coupling law and channel), or the
reference engine on request."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.metrics import p_form


@dataclass(frozen=True)
class Batch:
    """P_T^form of every member (inf where a member diverged), the engine used and a note."""

    p_form: np.ndarray
    status: list
    engine: str
    note: str = ""


#: Members per call of the batched engine.
RUN_CHUNK = 4096


def p_form_batch(scenarios, engine: str = "batched", chunk: int = RUN_CHUNK) -> Batch:
    """P_T^form and status of each scenario (same m and N), as one :class:`Batch`; no other metric.

    (:func:`mixed_coord.study.runner.metric_rows` gives every metric of a study's runs, one dict per run.)

    ``engine='batched'`` (or ``'auto'``) uses :func:`~mixed_coord.sim.batched.simulate_batch`, every
    member in one call per ``chunk`` members; ``'reference'`` runs the reference engine one run at a time.
    """
    scs = list(scenarios)
    if engine in ("auto", "batched"):
        from ..sim.batched import simulate_batch

        pf, st = [], []
        for a in range(0, len(scs), chunk):
            bm = simulate_batch(scs[a:a + chunk], histories=False)
            pf.append(np.where(np.array(bm.status) == "completed", bm.p_form, np.inf))
            st += list(bm.status)
        return Batch(np.concatenate(pf) if pf else np.zeros(0), st, "batched")
    from ..sim.engine import simulate

    pf, st = [], []
    for sc in scs:
        r = simulate(sc)
        status = r.meta.get("status", "completed")
        st.append(status)
        pf.append(p_form(r.q, r.q_ref, sc.metric_pairs) if status == "completed" else np.inf)
    return Batch(np.array(pf, dtype=float), st, "reference")
