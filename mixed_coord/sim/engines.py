"""The in-process engines behind one signature, by name: :data:`ENGINES`.

Every engine takes a list of scenarios (same number of robots and steps) and
returns, with ``histories=True``, one :class:`~mixed_coord.sim.result.Result`
per scenario, otherwise the :class:`~mixed_coord.sim.metrics.BatchMetrics` of
all of them::

    from mixed_coord.sim.engines import engine
    results = engine("reference")([sc], histories=True)
    metrics = engine("batched")(scenarios)

``reference``
    The readable loop over samples and robots (:mod:`mixed_coord.sim.engine`),
    one scenario at a time; the oracle of the others.
``batched``
    The numpy engine: all members as arrays (:mod:`mixed_coord.sim.batched`).
``numba``
    The compiled kernel (:mod:`mixed_coord.sim.kernel`; the optional numba
    package) for metrics; its histories come from the numpy engine.

``run``, studies, ``analyze`` and ``tune`` pick their engine here; :func:`engine`
validates a name once (a :class:`ConfigError` naming the field and the names).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ConfigError
from .metrics import BatchMetrics


class Engine:
    """An engine: ``engine(scenarios, histories=False)``; ``engine.check(scenarios)`` refuses, before anything
    runs, what it cannot run (memory is checked by each call)."""

    def __init__(self, name: str, run, check=None, doc: str = ""):
        self.name, self._run, self._check, self.__doc__ = name, run, check, doc

    def __call__(self, scenarios, histories: bool = False):
        return self._run(list(scenarios), histories)

    def check(self, scenarios) -> None:
        if self._check is not None:
            self._check(list(scenarios))

    def __repr__(self) -> str:
        return f"<engine {self.name}>"


def _reference(scenarios, histories):
    from .engine import simulate

    results = [simulate(sc) for sc in scenarios]
    return results if histories else metrics_of(scenarios, results)


def _batched(scenarios, histories):
    from .batched import simulate_batch

    return simulate_batch(scenarios, histories=histories)


def _numba_check(scenarios):
    from .kernel import available, check_models

    if not available():
        raise ConfigError(
            "engine",
            "numba",
            "needs the optional 'fast' extra (pip install 'mixed_coord[fast]'); use the engine batched",
        )
    check_models(scenarios)


def _numba(scenarios, histories):
    from .batched import simulate_batch

    _numba_check(scenarios)
    return simulate_batch(scenarios, histories=histories, kernel="numba")


#: engine name -> Engine: engine(scenarios, histories=False) -> list of Result or BatchMetrics
ENGINES = {
    "reference": Engine("reference", _reference, doc="The reference engine over each scenario in turn."),
    "batched": Engine("batched", _batched, doc="The numpy batched engine."),
    "numba": Engine("numba", _numba, _numba_check, doc="The compiled kernel (metrics); histories from numpy."),
}


def engine(name: str, field: str = "engine") -> Engine:
    """The engine called ``name``; a name that is not one of :data:`ENGINES` is refused naming ``field``."""
    try:
        return ENGINES[name]
    except (KeyError, TypeError):
        raise ConfigError(field, name, f"must be one of {', '.join(ENGINES)}") from None


def metrics_of(scenarios, results) -> BatchMetrics:
    """BatchMetrics of Results (each over the samples it has, as the batched engines count them)."""
    from ..core.metrics import (
        max_position_error,
        p_form,
        position_errors,
        resettling_times,
        rms_position_error,
        settle_windows,
    )

    pf, rms, mx, rts, samples, status, message = [], [], [], [], [], [], []
    for sc, r in zip(scenarios, results):
        pf.append(p_form(r.q, r.q_ref, sc.metric_pairs))
        rms.append(rms_position_error(r.q, r.q_ref))
        mx.append(max_position_error(r.q, r.q_ref))
        rts.append(resettling_times(position_errors(r.q, r.q_ref), sc.ts_s, settle_windows(sc.perturbations, sc.steps)))
        samples.append(r.q.shape[0])
        status.append(r.meta.get("status", "completed"))
        message.append(r.meta.get("message", ""))
    return BatchMetrics(
        np.array(pf, dtype=float), np.array(rms), np.array(mx), rts, np.array(samples, dtype=np.int64), status, message
    )
