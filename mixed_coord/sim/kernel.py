"""The optional compiled kernel (numba): the batched engine's metrics-only run, member-parallel.

``pip install 'mixed_coord[fast]'`` installs numba; ``simulate_batch(...,
engine='numba')`` (and ``--engine numba``) then runs this kernel. It is a
scalar transcription of the core's component-form functions (body_error,
unicycle_inputs, omni_task_components, wheels_from_world, paper_coupling,
zoh_components, saturation) in the same order of operations, so it agrees
with the numpy engines to rounding (tests assert 1e-12). Members are
independent, so the time loop runs inside a ``prange`` over members.
"""

from __future__ import annotations

import math

import numpy as np

_KERNEL = None


def available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _build():
    import numba
    from numba import njit, prange

    PI = math.pi
    TWO_PI = 2.0 * math.pi

    @njit(inline="always")
    def sinc(z):
        return 1.0 if z == 0.0 else math.sin(z) / z

    @njit(inline="always")
    def wrap(a):
        return PI - ((PI - a) % TWO_PI)

    @njit(inline="always")
    def coupling(e, enb, k):
        return k * enb * (e - enb) / math.sqrt(1.0 + e * e + enb * enb)

    @njit(inline="always")
    def sat_scale(val, lim):
        mag = abs(val)
        return lim / mag if mag > lim else 1.0

    @njit(parallel=True, cache=True)
    def kernel(x0, uni, ts, ug, og, world, wheelinj, Bm, Bi, limited, u_lim, u_wheel, u_r, u_b, o_lim,
               nb, nb_kx, nb_ky, nb_d, nb_cnt, D, p_cnt, p_robot, p_start, p_stop, p_drive, p_twist, p_push,
               w_cnt, w_k0, w_k1, max_err, REF, ref_id, pa, pb, N,
               sum_d2, sum_pe2, max_pe, samples, status, bad_robot, bad_step, bad_dist, last_out):
        B, m = uni.shape
        for b in prange(B):
            x = x0[b, :, 0].copy()
            y = x0[b, :, 1].copy()
            th = x0[b, :, 2].copy()
            ex = np.zeros(m)
            ey = np.zeros(m)
            eth = np.zeros(m)
            ring = np.zeros((D + 1, m, 2))
            nx = np.zeros(m)
            ny = np.zeros(m)
            nth = np.zeros(m)
            h = ts[b]
            rid = ref_id[b]
            for k in range(N + 1):
                # errors
                for i in range(m):
                    xr = REF[0, k, rid, i]
                    yr = REF[1, k, rid, i]
                    thr = REF[2, k, rid, i]
                    dx = xr - x[i]
                    dy = yr - y[i]
                    if uni[b, i]:
                        c = math.cos(th[i])
                        s = math.sin(th[i])
                        ex[i] = c * dx + s * dy
                        ey[i] = -s * dx + c * dy
                    else:
                        ex[i] = dx
                        ey[i] = dy
                    eth[i] = wrap(thr - th[i])
                # divergence (first robot; non-finite first)
                bad = 0
                for i in range(m):
                    fin = (math.isfinite(x[i]) and math.isfinite(y[i]) and math.isfinite(th[i])
                           and math.isfinite(ex[i]) and math.isfinite(ey[i]) and math.isfinite(eth[i]))
                    if not fin:
                        bad = 1
                    else:
                        dist = math.hypot(ex[i], ey[i])
                        if dist > max_err[b]:
                            bad = 2
                            bad_dist[b] = dist
                    if bad:
                        bad_robot[b] = i
                        break
                # metrics of sample k
                for i in range(m):
                    dx = REF[0, k, rid, i] - x[i]
                    dy = REF[1, k, rid, i] - y[i]
                    pe = math.sqrt(dx * dx + dy * dy)
                    sum_pe2[b, i] += pe * pe
                    if pe > max_pe[b, i]:
                        max_pe[b, i] = pe
                    for n in range(w_cnt[b]):
                        if w_k0[b, n] <= k and k <= w_k1[b, n] and pe > 0.05:
                            last_out[b, n, i] = k - w_k0[b, n]
                for p in range(pa.shape[0]):
                    i = pa[p]
                    j = pb[p]
                    drx = REF[0, k, rid, i] - REF[0, k, rid, j]
                    dry = REF[1, k, rid, i] - REF[1, k, rid, j]
                    dax = x[i] - x[j]
                    day = y[i] - y[j]
                    d = math.sqrt(drx * drx + dry * dry) - math.sqrt(dax * dax + day * day)
                    sum_d2[b, p] += d * d
                samples[b] += 1
                if bad:
                    status[b] = bad
                    bad_step[b] = k
                    break
                if k == N:
                    break
                slot = k % (D + 1)
                for i in range(m):
                    if world[b] and uni[b, i]:
                        c = math.cos(th[i])
                        s = math.sin(th[i])
                        ring[slot, i, 0] = c * ex[i] - s * ey[i]
                        ring[slot, i, 1] = s * ex[i] + c * ey[i]
                    else:
                        ring[slot, i, 0] = ex[i]
                        ring[slot, i, 1] = ey[i]
                for i in range(m):
                    cx = 0.0
                    cy = 0.0
                    for g in range(nb_cnt[b, i]):
                        d = nb_d[b, i, g]
                        if k < d:
                            continue
                        j = nb[b, i, g]
                        sl = (k - d) % (D + 1)
                        ax = ring[sl, j, 0]
                        ay = ring[sl, j, 1]
                        if world[b] and uni[b, i]:
                            c = math.cos(th[i])
                            s = math.sin(th[i])
                            ax, ay = c * ax + s * ay, -s * ax + c * ay
                        cx += coupling(ex[i], ax, nb_kx[b, i, g])
                        cy += coupling(ey[i], ay, nb_ky[b, i, g])
                    # perturbations
                    fixed = False
                    fu = 0.0
                    fs = 0.0
                    fr = 0.0
                    pushx = 0.0
                    pushy = 0.0
                    for p in range(p_cnt[b]):
                        if p_robot[b, p] == i and p_start[b, p] <= k and k < p_stop[b, p]:
                            if p_drive[b, p]:
                                fixed = True
                                fu = p_twist[b, p, 0]
                                fs = p_twist[b, p, 1]
                                fr = p_twist[b, p, 2]
                            else:
                                pushx = pushx + p_push[b, p, 0]
                                pushy = pushy + p_push[b, p, 1]
                    if fixed:
                        cx = 0.0
                        cy = 0.0
                    if uni[b, i]:
                        if fixed:
                            v = fu
                            w = fr
                        else:
                            vr = REF[6, k, rid, i]
                            wr = REF[7, k, rid, i]
                            v = vr * math.cos(eth[i]) + ug[b, 0] * ex[i] + cx
                            w = wr + ug[b, 1] * vr * ey[i] * sinc(eth[i]) + ug[b, 2] * eth[i] + cy
                        if limited:
                            sc = min(sat_scale(v, u_lim[b, i, 0]), sat_scale(w, u_lim[b, i, 1]))
                            half = 0.5 * u_b[b, i] * w
                            sw = min(sat_scale((v + half) / u_r[b, i], u_wheel[b, i, 0]),
                                     sat_scale((v - half) / u_r[b, i], u_wheel[b, i, 1]))
                            sc = min(sc, sw)
                            v = v * sc
                            w = w * sc
                        u = v
                        sv = 0.0
                        r = w
                    else:
                        if fixed:
                            w1 = Bi[b, i, 0, 0] * fu + Bi[b, i, 0, 1] * fs + Bi[b, i, 0, 2] * fr
                            w2 = Bi[b, i, 1, 0] * fu + Bi[b, i, 1, 1] * fs + Bi[b, i, 1, 2] * fr
                            w3 = Bi[b, i, 2, 0] * fu + Bi[b, i, 2, 1] * fs + Bi[b, i, 2, 2] * fr
                        else:
                            tcx = 0.0 if wheelinj[b] else cx
                            tcy = 0.0 if wheelinj[b] else cy
                            vx = (REF[3, k, rid, i] + og[b, 0] * ex[i]) + tcx
                            vy = (REF[4, k, rid, i] + og[b, 1] * ey[i]) + tcy
                            vt = REF[5, k, rid, i] + og[b, 2] * eth[i]
                            c = math.cos(th[i])
                            s = math.sin(th[i])
                            bx = c * vx + s * vy
                            by = -s * vx + c * vy
                            w1 = Bi[b, i, 0, 0] * bx + Bi[b, i, 0, 1] * by + Bi[b, i, 0, 2] * vt
                            w2 = Bi[b, i, 1, 0] * bx + Bi[b, i, 1, 1] * by + Bi[b, i, 1, 2] * vt
                            w3 = Bi[b, i, 2, 0] * bx + Bi[b, i, 2, 1] * by + Bi[b, i, 2, 2] * vt
                            if wheelinj[b]:
                                w1 = w1 + cx
                                w2 = w2 + cy
                        if limited:
                            sc = min(sat_scale(w1, o_lim[b, i, 0]), sat_scale(w2, o_lim[b, i, 1]),
                                     sat_scale(w3, o_lim[b, i, 2]))
                            w1 = w1 * sc
                            w2 = w2 * sc
                            w3 = w3 * sc
                        u = Bm[b, i, 0, 0] * w1 + Bm[b, i, 0, 1] * w2 + Bm[b, i, 0, 2] * w3
                        sv = Bm[b, i, 1, 0] * w1 + Bm[b, i, 1, 1] * w2 + Bm[b, i, 1, 2] * w3
                        r = Bm[b, i, 2, 0] * w1 + Bm[b, i, 2, 1] * w2 + Bm[b, i, 2, 2] * w3
                    half = 0.5 * r * h
                    scale = h * sinc(half)
                    mid = th[i] + half
                    c = math.cos(mid)
                    s = math.sin(mid)
                    nx[i] = x[i] + scale * (c * u - s * sv) + pushx * h
                    ny[i] = y[i] + scale * (s * u + c * sv) + pushy * h
                    nth[i] = th[i] + r * h
                for i in range(m):
                    x[i] = nx[i]
                    y[i] = ny[i]
                    th[i] = nth[i]

    del numba
    return kernel


def get_kernel():
    global _KERNEL  # noqa: PLW0603 - the compiled function, built once per process
    if _KERNEL is None:
        _KERNEL = _build()
    return _KERNEL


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
                               ref.qdot_ref[..., 1], ref.qdot_ref[..., 2], ref.v_ref, ref.omega_ref]))
    REF = np.ascontiguousarray(np.stack(comps, 2))                                   # (8, T, R, m)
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
    pairs = plan.pairs
    out = dict(sum_d2=np.zeros((B, len(pairs))), sum_pe2=np.zeros((B, m)), max_pe=np.zeros((B, m)),
               samples=np.zeros(B, np.int64), status=np.zeros(B, np.int64), bad_robot=np.zeros(B, np.int64),
               bad_step=np.zeros(B, np.int64), bad_dist=np.zeros(B), last_out=np.full((B, nw, m), -1, np.int64))
    k(x0, plan.uni, ts, ug, og, world, wheelinj, Bm, Bi, plan.limited, plan.u_lim, plan.u_wheel, plan.u_r,
      plan.u_b, plan.o_lim, plan.nb, plan.nb_kx, plan.nb_ky, plan.nb_d, nb_cnt, plan.D, p_cnt, plan.p_robot,
      plan.p_start, plan.p_stop, plan.p_drive, plan.p_twist, plan.p_push, w_cnt, w_k0, w_k1,
      plan.max_err[:, 0].copy(), REF, plan.ref_id, pairs[:, 0].copy(), pairs[:, 1].copy(), N, *out.values())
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
