"""Metrics of many scenario variants at once: the batched engine, or the reference engine where the
batched one does not implement the scenario's coupling law."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.metrics import p_form


@dataclass(frozen=True)
class Batch:
    """P_T^form of every member (inf where a member diverged), the engine used and why."""

    p_form: np.ndarray
    status: list
    engine: str
    note: str = ""


def batched_unsupported(exc: Exception) -> bool:
    """Whether ``exc`` is the batched engine refusing a coupling law it does not implement."""
    return isinstance(exc, ValueError) and "coupling law" in str(exc)


def run_metrics(scenarios, engine: str = "auto", chunk: int = 4096) -> Batch:
    """P_T^form of each scenario (same m and N), metrics only.

    ``engine='auto'`` uses :func:`~mixed_coord.sim.batched.simulate_batch` (every member in one
    call per ``chunk`` members) and falls back to the reference engine, one run at a time, with a
    note saying so, when the batched engine does not implement the coupling law.
    """
    scs = list(scenarios)
    if engine in ("auto", "batched"):
        from ..sim.batched import simulate_batch

        try:
            pf, st = [], []
            for a in range(0, len(scs), chunk):
                bm = simulate_batch(scs[a:a + chunk], histories=False)
                pf.append(np.where(np.array(bm.status) == "completed", bm.p_form, np.inf))
                st += list(bm.status)
            return Batch(np.concatenate(pf) if pf else np.zeros(0), st, "batched")
        except ValueError as exc:
            if engine == "batched" or not batched_unsupported(exc):
                raise
            note = (f"the batched engine does not run coupling law {scs[0].coupling_law!r} "
                    f"({exc}); used the reference engine, one run at a time (slower)")
    else:
        note = ""
    from ..sim.engine import simulate

    pf, st = [], []
    for sc in scs:
        r = simulate(sc)
        status = r.meta.get("status", "completed")
        st.append(status)
        pf.append(p_form(r.q, r.q_ref, sc.metric_pairs) if status == "completed" else np.inf)
    return Batch(np.array(pf, dtype=float), st, "reference", note)
