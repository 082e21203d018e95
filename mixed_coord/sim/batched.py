"""The batched engine: B scenarios x m robots advanced together as arrays.

It runs the core's sample step (:mod:`mixed_coord.core.step`) for every
member at once: mixed models, as-measured and world-frame sharing, both omni
injections, per-link delays, jitter and loss, stale-data policies,
perturbations, input limits and divergence. Every (member, robot) is a slot
of flat arrays, grouped by model class (:mod:`mixed_coord.sim.slots`); one
sample is a sequence of named phases over the run's
:class:`~mixed_coord.sim.state.State` (:mod:`mixed_coord.sim.phases`,
:mod:`mixed_coord.sim.links`), and the metrics and the divergence test run
per chunk of samples (:mod:`mixed_coord.sim.chunks`). With ``histories=False``
only the metrics are accumulated as the run goes (memory O(B m (G + D))).

How each phase calls the core:

* errors: ``step.measure`` (``laws.body_error`` / ``world_error``), in place
  (:func:`~mixed_coord.sim.inplace.measure_into`);
* shared and received values: ``step.shared`` and ``step.received``;
  stale-data policies: ``step.held``;
* coupling: the registered law of each member (``core.laws``; the paper law in
  place, :func:`~mixed_coord.sim.inplace.paper_coupling_into`), summed over
  links in neighbour order as ``step.coupling`` does;
* law and limits: ``step.command`` / ``step.fixed_command`` on each group's
  stacked model (the model's own ``control``, ``input_of`` and ``limit``),
  then ``model.twist_of``;
* motion: ``step.advance`` (``geometry.zoh_components``), in place
  (:func:`~mixed_coord.sim.inplace.zoh_into`).

The in-place forms are bit-identical to the core's functions (tested); they
would go if the core's ``measure``/``body_error``, ``zoh_components`` and
``paper_coupling`` took an ``out=`` argument and precomputed cos θ, sin θ.

Members must share m and N; anything numeric may differ (gains, Ts, delays,
model parameters, offsets, perturbations, references).
"""

from __future__ import annotations

import numpy as np

from ..core.memory import check_batch
from .chunks import MetricSums, close_chunk, finish, load_references
from .links import couple, deliver
from .metrics import BatchMetrics  # noqa: F401  (the type the engine returns)
from .phases import advance, control, measure, perturbations
from .plan import Plan
from .result import Result
from .state import State


def simulate_batch(scenarios, histories: bool = False, kernel: str = "numpy"):
    """Run B scenarios together.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Same number of robots and steps.
    histories : bool
        If True return one :class:`Result` per member (as the reference engine
        would); otherwise only :class:`~mixed_coord.sim.metrics.BatchMetrics` (no histories are kept).
    kernel : {'numpy', 'numba'}
        'numba' runs metrics-only batches through the optional compiled kernel
        (:mod:`mixed_coord.sim.kernel`); histories always use numpy.

    Returns
    -------
    list of Result or BatchMetrics

    Raises
    ------
    ConfigError
        If the batch would need more memory than is available (:mod:`mixed_coord.core.memory`), or the
        compiled kernel does not run one of its robot models.
    """
    scenarios = list(scenarios)
    check_batch(scenarios, histories, kernel)
    if kernel == "numba" and not histories:
        from .kernel import check_models, run_numba

        check_models(scenarios)
        return run_numba(Plan(scenarios))
    plan = Plan(scenarios)
    with np.errstate(all="ignore"):
        return run(plan, histories)


def run(plan: Plan, histories: bool = False):
    """The numpy engine over a plan: BatchMetrics, or one Result per member with ``histories``."""
    st = State(plan, histories)
    st.sums = MetricSums(st)
    N = plan.N
    links = st.links
    H = st.H if histories else None
    sidx = st.slots.sidx
    k0 = 0
    while k0 <= N:
        n = load_references(st, k0)
        for j in range(n):
            k = k0 + j
            measure(st, j)
            if k == N:
                break
            if links is not None:
                held, present = deliver(links, k)
                if histories:
                    H["received"][k] = np.where(present, held, np.nan)[:, :, sidx].transpose(2, 3, 1, 0)
                couple(links, held, present, st.coupling)
            pert = perturbations(st, k)
            control(st, j, pert)
            if histories:
                H["inputs"][k] = st.inputs[:, sidx].transpose(1, 2, 0)
                H["twists"][k] = st.twist[:, sidx].transpose(1, 2, 0)
                H["coupling"][k] = st.coupling[:, sidx].transpose(1, 2, 0)
            advance(st, pert)
        if not close_chunk(st, k0, n):
            break
        k0 += n
    metrics = finish(st)
    if not histories:
        return metrics
    return [member_result(plan, H, b, metrics.samples[b], metrics.status[b], metrics.message[b]) for b in range(plan.B)]


def member_result(plan: Plan, H: dict, b: int, n_samples: int, status: str, message: str) -> Result:
    """Member b's Result from the batch's histories (``received`` back in the topology's link order, ``inputs`` as
    wide as the member's widest model input, at least 3)."""
    s = plan.scs[b]
    Tk = int(n_samples)
    nk = Tk - 1
    links = s.topology.links
    width = max([3] + [mo.input_size for mo in s.models])  # as the reference engine's
    rec = np.full((nk, len(links), 2), np.nan)
    for i in range(plan.m):
        for g in range(plan.G):
            li = plan.nb_link[b, i, g]
            if li >= 0:
                rec[:, li] = H["received"][:nk, b, i, g]
    return Result(
        t=s.times[:Tk].copy(),
        q=H["q"][:Tk, b].copy(),
        q_ref=H["q_ref"][:Tk, b].copy(),
        e=H["e"][:Tk, b].copy(),
        inputs=H["inputs"][:nk, b, :, :width].copy(),
        twists=H["twists"][:nk, b].copy(),
        coupling=H["coupling"][:nk, b].copy(),
        received=rec,
        links=np.array(links, dtype=np.int64).reshape(-1, 2),
        meta={"scenario": s.data, "types": list(s.types), "status": status, "message": message, "engine": "batched"},
    )
