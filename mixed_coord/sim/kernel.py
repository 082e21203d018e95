"""The optional compiled kernel (numba): the batched engine's metrics-only run, member-parallel.

``pip install 'mixed_coord[fast]'`` installs numba; ``simulate_batch(...,
engine='numba')`` (and ``--engine numba``) then runs this kernel. It is a
scalar transcription of the core's component-form functions (body_error,
unicycle_inputs, omni_task_components, wheels_from_world, the registered
coupling laws, zoh_components, saturation, the stale-data policies) in the same order of operations, so it agrees
with the numpy engines to rounding (tests assert 1e-12). Members are
independent, so the time loop runs inside a ``prange`` over members.

The compiled code lives in :mod:`mixed_coord.sim._numba_kernel` (module-level
functions, so numba's on-disk cache is found again by a new process); there
the coupling law is evaluated in one function (``coupling``) and the delay is
read in one place (``held_slot``). This module prepares the arrays.
"""

from __future__ import annotations

import numpy as np

_REFD_BYTES = 6.4e7
#: coupling law -> its code in the compiled kernel's ``coupling``
_LAW_CODES = {"paper": 0, "consensus": 1, "consensus-saturated": 2}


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


def run_numba(plan):
    """Metrics-only run of a batched plan through the compiled kernel -> BatchMetrics."""
    from .batched import finish_metrics

    k = get_kernel()
    B, m, N = plan.B, plan.m, plan.N
    T = N + 1
    x0 = np.stack([s.initial_state() for s in plan.scs])
    comps = []
    for b in plan.ref_owner:
        ref = plan.scs[b].reference
        comps.append(np.stack([ref.q_ref[..., 0], ref.q_ref[..., 1], ref.q_ref[..., 2], ref.qdot_ref[..., 0],
                               ref.qdot_ref[..., 1], ref.qdot_ref[..., 2], ref.v_ref, ref.omega_ref], -1))
    REF = np.ascontiguousarray(np.stack(comps))                                      # (R, T, m, 8)
    pairs = plan.pairs
    # Reference pair distances depend on the reference only: computed once per reference where members
    # share references (otherwise the kernel computes them in place, the same arithmetic).
    pa, pb = pairs[:, 0].copy(), pairs[:, 1].copy()
    use_refd = B >= 2 * REF.shape[0] and REF.shape[0] * REF.shape[1] * len(pairs) * 8 <= _REFD_BYTES
    if use_refd:
        from ._numba_kernel import ref_pair_distances

        REFD = ref_pair_distances(REF, pa, pb)                                          # (R, T, P)
    else:
        REFD = np.zeros((1, 1, 1))
    full = lambda a: np.ascontiguousarray(np.broadcast_to(a, (B, m)) if np.ndim(a) < 2 else a)  # noqa: E731
    ts = np.array([s.ts_s for s in plan.scs])
    ug = np.array([s.unicycle_gains for s in plan.scs])
    og = np.array([s.omni_gains for s in plan.scs])
    world = np.array([s.sharing == "world-frame" for s in plan.scs])
    wheelinj = np.array([s.omni_injection == "wheel" for s in plan.scs])
    Bm = np.stack([np.stack([np.stack([full(plan.Bm[i][j]) for j in range(3)], -1) for i in range(3)], -2)])[0]
    Bi = np.stack([np.stack([np.stack([full(plan.Bi[i][j]) for j in range(3)], -1) for i in range(3)], -2)])[0]
    nb_cnt = plan.nb_valid.sum(-1).astype(np.int64)
    p_cnt = np.array([len(s.perturbations) for s in plan.scs], dtype=np.int64)
    w_cnt = np.array([len(w) for w in plan.windows], dtype=np.int64)
    nw = max(int(w_cnt.max()) if B else 0, 1)
    w_k0 = np.full((B, nw), N + 2, dtype=np.int64)
    w_k1 = np.full((B, nw), -1, dtype=np.int64)
    for b, ws in enumerate(plan.windows):
        for n, (a, z) in enumerate(ws):
            w_k0[b, n], w_k1[b, n] = a, z
    out = dict(sum_d2=np.zeros((B, len(pairs))), sum_pe2=np.zeros((B, m)), max_pe=np.zeros((B, m)),
               samples=np.zeros(B, np.int64), status=np.zeros(B, np.int64), bad_robot=np.zeros(B, np.int64),
               bad_step=np.zeros(B, np.int64), bad_dist=np.zeros(B), last_out=np.full((B, nw, m), -1, np.int64))
    k(x0, plan.uni, ts, ug, og, world, wheelinj, Bm, Bi, plan.limited, plan.u_lim, plan.u_wheel, plan.u_r,
      plan.u_b, plan.o_lim, plan.nb, plan.nb_kx.reshape(B, -1), plan.nb_ky.reshape(B, -1), plan.nb_d, nb_cnt,
      plan.D, p_cnt, plan.p_robot, plan.p_start, plan.p_stop, plan.p_drive, plan.p_twist, plan.p_push, w_cnt, w_k0, w_k1,
      plan.max_err[:, 0].copy(), REF, REFD, use_refd, plan.ref_id, pa, pb, N,
      np.array([_LAW_CODES[x] for x in plan.laws], dtype=np.int64)[plan.law_id],
      np.array([sc.coupling_saturation_m for sc in plan.scs], float), plan.chan,
      plan.src if plan.chan else np.full((1, 1, 1, 1), -1, np.int32), plan.max_age_arr, plan.predict_arr,
      *out.values())
    samples = out["samples"]
    status, message = [], []
    for b in range(B):
        st = int(out["status"][b])
        if st == 0:
            status.append("completed")
            message.append("")
            continue
        i, kk = int(out["bad_robot"][b]), int(out["bad_step"][b])
        reason = ("its state is not finite" if st == 1 else
                  f"its position error {out['bad_dist'][b]:.4g} m exceeds safety.max_error_m = "
                  f"{plan.max_err[b, 0]} m")
        status.append("diverged")
        message.append(f"robot {i + 1} diverged at t = {kk * plan.scs[b].ts_s:.4f} s (step {kk}): {reason}")
    return finish_metrics(plan, out["sum_d2"], out["sum_pe2"], out["max_pe"], samples, out["last_out"], status,
                          message)
