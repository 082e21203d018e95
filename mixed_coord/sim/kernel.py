"""The compiled kernel (numba): the one transcription of the core's sample step, metrics only, member-parallel.

``pip install 'mixed_coord[fast]'`` installs numba; the engine ``numba``
(``simulate_batch(..., kernel='numba')``, ``--engine numba``) then runs this
kernel. Every other engine calls the core's functions (:mod:`mixed_coord.core.step`,
the models' component-form methods); this kernel is the one place they are
*transcribed*, scalar by scalar in the same order of operations: ``measure``
(body_error, world_error and the angle wrap), ``shared``, ``held`` (the
stale-data policies), ``received``, ``coupling`` (the registered laws),
``command`` / ``fixed_command`` with the laws, inverses and limits of the
models it transcribes (:data:`TRANSCRIBED`: unicycle and omni3), ``advance``
(zoh_components) and ``diverged``. ``test/sim/test_kernel.py`` checks it
against the numpy engine for every feature: bit for bit wherever both use the
same libm functions (everything but the ``consensus-saturated`` law's tanh,
which numpy vectorises with its own implementation).

Robots of other models are refused before anything runs (:func:`check_models`).
Members are independent, so the time loop runs inside a ``prange`` over members.
The compiled code lives in :mod:`mixed_coord.sim._numba_kernel` (module-level
functions, so numba's on-disk cache is found again by a new process). This
module prepares its arrays from a :class:`~mixed_coord.sim.plan.Plan`.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ConfigError
from ..core.metrics import SETTLE_TOLERANCE_M
from .metrics import divergence_message, finish_metrics, settle_threshold

_REFD_BYTES = 6.4e7
#: coupling law -> its code in the compiled kernel's ``coupling``
_LAW_CODES = {"paper": 0, "consensus": 1, "consensus-saturated": 2}
#: the robot models the kernel transcribes
TRANSCRIBED = ("unicycle", "omni3")


def available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def get_kernel():
    """The compiled kernel (numba imports and the cache load happen on first use)."""
    from ._numba_kernel import kernel

    return kernel


def check_models(scenarios) -> None:
    """Refuse (ConfigError naming ``robots.types``) a batch with a robot model the kernel does not transcribe, or
    a coupling law it does not."""
    seen = set()
    for s in scenarios:
        if id(s) in seen:
            continue
        seen.add(id(s))
        for i, mo in enumerate(s.models):
            if mo.name not in TRANSCRIBED:
                raise ConfigError(
                    "robots.types",
                    s.type_string,
                    f"the numba kernel runs {' and '.join(TRANSCRIBED)} robots; robot {i + 1} is a "
                    f"{mo.name}: use engine numpy",
                )
        if s.coupling_law not in _LAW_CODES:
            raise ConfigError(
                "coupling.law",
                s.coupling_law,
                f"the numba kernel runs the laws {', '.join(_LAW_CODES)}: use engine numpy",
            )


def model_arrays(plan) -> dict:
    """The parameters of the transcribed models per (member, robot), as the kernel reads them."""
    B, m = plan.B, plan.m
    inf = np.inf
    out = {
        "Bm": np.tile(np.eye(3), (B, m, 1, 1)),
        "Bi": np.tile(np.eye(3), (B, m, 1, 1)),
        "u_lim": np.full((B, m, 2), inf),
        "u_wheel": np.full((B, m, 2), inf),
        "u_r": np.ones((B, m)),
        "u_b": np.ones((B, m)),
        "o_lim": np.full((B, m, 3), inf),
    }
    for b in plan.unique:
        models = plan.scs[b].models
        om = [i for i, mo in enumerate(models) if mo.name == "omni3"]
        un = [i for i, mo in enumerate(models) if mo.name != "omni3"]
        if om:
            out["Bm"][b, om] = [models[i].B for i in om]
            out["Bi"][b, om] = [models[i].B_inv for i in om]
            out["o_lim"][b, om] = np.array([models[i].lim for i in om])[:, None]
        if un:
            out["u_r"][b, un] = [models[i].wheel_radius_m for i in un]
            out["u_b"][b, un] = [models[i].track_width_m for i in un]
            out["u_lim"][b, un] = [models[i].lims[:2] for i in un]
            out["u_wheel"][b, un] = np.array([models[i].lims[2] for i in un])[:, None]
    if len(plan.unique) < B:
        for a in out.values():
            a[:] = a[plan.rep]
    # a finite limit anywhere (what model.has_limits says of each transcribed robot, asked of the arrays at once)
    limited = any(bool(np.isfinite(out[k]).any()) for k in ("u_lim", "u_wheel", "o_lim"))
    return dict(out, limited=limited)


def run_numba(plan):
    """Metrics-only run of a plan through the compiled kernel -> BatchMetrics."""
    k = get_kernel()
    B, m, N = plan.B, plan.m, plan.N
    x0 = plan.initial_states()
    comps = []
    for ref in plan.references():
        comps.append(
            np.stack(
                [
                    ref.q_ref[..., 0],
                    ref.q_ref[..., 1],
                    ref.q_ref[..., 2],
                    ref.qdot_ref[..., 0],
                    ref.qdot_ref[..., 1],
                    ref.qdot_ref[..., 2],
                    ref.v_ref,
                    ref.omega_ref,
                ],
                -1,
            )
        )
    REF = np.ascontiguousarray(np.stack(comps))  # (R, T, m, 8)
    pairs = plan.pairs
    # Reference pair distances depend on the reference only: computed once per reference where members
    # share references (otherwise the kernel computes them in place, the same arithmetic).
    pa, pb = pairs[:, 0].copy(), pairs[:, 1].copy()
    use_refd = B >= 2 * REF.shape[0] and REF.shape[0] * REF.shape[1] * len(pairs) * 8 <= _REFD_BYTES
    if use_refd:
        from ._numba_kernel import ref_pair_distances

        REFD = ref_pair_distances(REF, pa, pb)  # (R, T, P)
    else:
        REFD = np.zeros((1, 1, 1))
    mo = model_arrays(plan)
    nb_cnt = plan.nb_valid.sum(-1).astype(np.int64)
    p_cnt = np.array([len(s.perturbations) for s in plan.scs], dtype=np.int64)
    w_cnt = np.array([len(w) for w in plan.windows], dtype=np.int64)
    nw = max(int(w_cnt.max()) if B else 0, 1)
    w_k0 = np.full((B, nw), N + 2, dtype=np.int64)
    w_k1 = np.full((B, nw), -1, dtype=np.int64)
    for b, ws in enumerate(plan.windows):
        for n, (a, z) in enumerate(ws):
            w_k0[b, n], w_k1[b, n] = a, z
    src = plan.held_src if plan.random_channels else np.full((1, 1, 1, 1), -1, np.int32)
    law = np.array([_LAW_CODES[x] for x in plan.laws], dtype=np.int64)[plan.law_id]
    out = dict(
        sum_d2=np.zeros((B, len(pairs))),
        sum_pe2=np.zeros((B, m)),
        max_pe2=np.zeros((B, m)),
        samples=np.zeros(B, np.int64),
        status=np.zeros(B, np.int64),
        bad_robot=np.zeros(B, np.int64),
        bad_step=np.zeros(B, np.int64),
        bad_dist=np.zeros(B),
        last_out=np.full((B, nw, m), -1, np.int64),
    )
    k(
        x0,
        plan.body,
        plan.ts,
        plan.gains,
        plan.world,
        plan.wheel,
        mo["Bm"],
        mo["Bi"],
        mo["limited"],
        mo["u_lim"],
        mo["u_wheel"],
        mo["u_r"],
        mo["u_b"],
        mo["o_lim"],
        plan.nb,
        plan.nb_kx.reshape(B, -1),
        plan.nb_ky.reshape(B, -1),
        plan.nb_delay,
        nb_cnt,
        plan.D,
        p_cnt,
        plan.p_robot,
        plan.p_start,
        plan.p_stop,
        plan.p_drive,
        plan.p_twist,
        plan.p_push,
        w_cnt,
        w_k0,
        w_k1,
        plan.max_error,
        REF,
        REFD,
        use_refd,
        plan.ref_id,
        pa,
        pb,
        N,
        law,
        plan.saturation,
        plan.random_channels,
        src,
        plan.max_age,
        plan.predict,
        settle_threshold(SETTLE_TOLERANCE_M),
        *out.values(),
    )
    status, message = [], []
    for b in range(B):
        st = int(out["status"][b])
        if st == 0:
            status.append("completed")
            message.append("")
            continue
        status.append("diverged")
        message.append(
            divergence_message(
                int(out["bad_robot"][b]),
                int(out["bad_step"][b]),
                plan.scs[b].ts_s,
                st != 1,
                float(out["bad_dist"][b]),
                plan.max_error[b],
            )
        )
    return finish_metrics(
        plan, out["sum_d2"], out["sum_pe2"], out["max_pe2"], out["samples"], out["last_out"], status, message
    )
