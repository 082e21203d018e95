"""Metrics of many scenario variants at once, through an engine of :data:`mixed_coord.sim.engines.ENGINES` (the
batched one by default: every model, coupling law and channel; the reference engine on request)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Batch:
    """P_T^form of every member (inf where a member diverged), the engine used and a note."""

    p_form: np.ndarray
    status: list
    engine: str
    note: str = ""


#: Members per call of the batched engine.
RUN_CHUNK = 4096


def _chunk(args):
    scenarios, name = args
    from ..sim.engines import engine as named_engine

    bm = named_engine(name)(scenarios)
    return np.where(np.array(bm.status) == "completed", bm.p_form, np.inf), list(bm.status)


def p_form_batch(scenarios, engine: str = "batched", chunk: int = RUN_CHUNK, pool=None) -> Batch:
    """P_T^form and status of each scenario (same m and N), as one :class:`Batch`; no other metric.

    (:func:`mixed_coord.study.runner.metric_rows` gives every metric of a study's runs, one dict per run.)

    ``engine``: a name of :data:`mixed_coord.sim.engines.ENGINES` (``'auto'`` is ``'batched'``), called once
    per ``chunk`` members (the reference engine runs them one at a time).
    """
    from ..sim.engines import engine as named_engine

    name = "batched" if engine == "auto" else engine
    named_engine(name)  # an unknown name is refused here, before any work is sent anywhere
    scs = list(scenarios)
    if pool is not None and pool.workers > 1:  # spread over the pool's workers, a few chunks each
        chunk = max(1, min(chunk, -(-len(scs) // (4 * pool.workers))))
    parts = [(scs[a : a + chunk], name) for a in range(0, len(scs), chunk)]
    done = pool.map(_chunk, parts) if pool is not None else [_chunk(p) for p in parts]
    pf = [d[0] for d in done]
    st = [s for d in done for s in d[1]]
    return Batch(np.concatenate(pf) if pf else np.zeros(0), st, name)
