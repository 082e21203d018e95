"""The compiled kernel itself: the one transcription of the core's sample step (imported only when numba is
installed; see :mod:`mixed_coord.sim.kernel`, which prepares its arrays and refuses what it does not transcribe).

Every other engine calls :mod:`mixed_coord.core.step` and the models' component-form methods; this file
restates them scalar by scalar, in the same order of operations, for the unicycle and omni3 models:

* ``# errors``: ``step.measure`` (``laws.body_error`` / ``world_error``; :func:`wrap` is ``geometry.wrap_angle``);
* ``# divergence``: ``step.diverged``;
* ``# metrics``: the sums of :mod:`mixed_coord.sim.metrics` (|p_ref − p|², δ², the settling band);
* the ring and the held samples: ``step.shared``, the delay line, ``step.held`` (drop-after-age, predict),
  ``step.received``; :func:`coupling` is the registered laws, summed as ``step.coupling``;
* ``# perturbations`` and the law per model: ``step.command`` / ``step.fixed_command`` with ``Unicycle`` and
  ``OmniWheel3``'s ``control``, ``input_of``, ``limit`` and ``twist_of``;
* the new pose: ``step.advance`` (``geometry.zoh_components``).

``test/sim/test_kernel.py`` checks it against the numpy engine bit for bit (the ``consensus-saturated`` law's
tanh within a bound). Module-level functions, so that numba's on-disk cache (``cache=True``) finds them again
in a new process (a kernel built inside a function is a new closure every time and never hits the cache).
"""

import math

import numpy as np
from numba import njit, prange

PI = math.pi
TWO_PI = 2.0 * math.pi


@njit(inline="always")
def sinc(z):
    return 1.0 if z == 0.0 else math.sin(z) / z


@njit(inline="always")
def wrap(a):
    # pi - ((pi - a) mod 2 pi) with Python's (= numpy's) float mod; for |t| < 2 pi that mod is
    # exactly t or t + 2 pi (fmod(t, 2 pi) = t), so the fmod call is skipped there.
    t = PI - a
    if -TWO_PI < t < TWO_PI:
        return PI - (t + TWO_PI if t < 0.0 else t)
    return PI - (t % TWO_PI)


@njit(inline="always")
def coupling(e, enb, k, law, sat):
    """One link's term on one axis, the one place the coupling law is computed (core.laws transcribed).

    law: 0 paper (paper_coupling), 1 consensus (consensus_coupling), 2 consensus-saturated.
    """
    if law == 0:
        return k * enb * (e - enb) / math.sqrt(1.0 + e * e + enb * enb)
    if law == 1:
        return k * (e - enb)
    return k * (sat * math.tanh((e - enb) / sat))


@njit(inline="always")
def held_slot(slot, d, D):
    """Ring slot of the sample held over a link of delay d when the current sample is in ``slot``.

    The one place the delay is read: (k - d) mod (D + 1) without an integer division.
    """
    sl = slot - d
    return sl + (D + 1) if sl < 0 else sl


@njit(inline="always")
def sat_scale(val, lim):
    mag = abs(val)
    return lim / mag if mag > lim else 1.0


@njit(parallel=True, cache=True, error_model="numpy")
def ref_pair_distances(REF, pa, pb):
    """(R, T, P) reference distances of the metric pairs, the kernel's own arithmetic, once per reference."""
    R, T = REF.shape[0], REF.shape[1]
    P = pa.shape[0]
    out = np.empty((R, T, P))
    for rk in prange(R * T):
        r = rk // T
        k = rk - r * T
        for p in range(P):
            i = pa[p]
            j = pb[p]
            drx = REF[r, k, i, 0] - REF[r, k, j, 0]
            dry = REF[r, k, i, 1] - REF[r, k, j, 1]
            out[r, k, p] = math.sqrt(drx * drx + dry * dry)
    return out


# error_model='numpy': no zero-divisor checks (every divisor here is nonzero or guarded), same results.
@njit(parallel=True, cache=True, error_model="numpy")
def kernel(
    x0,
    uni,
    ts,
    gains,
    world,
    wheelinj,
    Bm,
    Bi,
    limited,
    u_lim,
    u_wheel,
    u_r,
    u_b,
    o_lim,
    nb,
    kxf,
    kyf,
    nb_d,
    nb_cnt,
    D,
    p_cnt,
    p_robot,
    p_start,
    p_stop,
    p_drive,
    p_twist,
    p_push,
    w_cnt,
    w_k0,
    w_k1,
    max_err,
    REF,
    REFD,
    use_refd,
    ref_id,
    pa,
    pb,
    N,
    law,
    satv,
    chan,
    src,
    max_age,
    predict,
    settle,
    sum_d2,
    sum_pe2,
    max_pe2,
    samples,
    status,
    bad_robot,
    bad_step,
    bad_dist,
    last_out,
):
    B, m = uni.shape
    for b in prange(B):
        x = x0[b, :, 0].copy()
        y = x0[b, :, 1].copy()
        th = x0[b, :, 2].copy()
        ex = np.zeros(m)
        ey = np.zeros(m)
        eth = np.zeros(m)
        ring = np.zeros((D + 1, m, 2))
        heldx = np.zeros((m, nb.shape[2]))
        heldy = np.zeros((m, nb.shape[2]))
        held_src = np.full((m, nb.shape[2]), -1, np.int64)
        lw = law[b]
        sat = satv[b]
        age_max = max_age[b]
        pred = predict[b] and not world[b]
        nx = np.zeros(m)
        ny = np.zeros(m)
        nth = np.zeros(m)
        Gp = nb.shape[2]
        h = ts[b]
        rid = ref_id[b]
        slot = 0  # k mod (D + 1), the ring slot of sample k
        for k in range(N + 1):
            # errors
            for i in range(m):
                xr = REF[rid, k, i, 0]
                yr = REF[rid, k, i, 1]
                thr = REF[rid, k, i, 2]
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
            lim2 = max_err[b] * max_err[b] * 0.999999
            for i in range(m):
                # Fast exact pre-check: a finite heading and |e|^2 clearly inside the limit (false for NaN)
                # imply the check below passes (hypot is accurate to 1 ulp).
                if math.isfinite(th[i]) and ex[i] * ex[i] + ey[i] * ey[i] < lim2:
                    continue
                fin = (
                    math.isfinite(x[i])
                    and math.isfinite(y[i])
                    and math.isfinite(th[i])
                    and math.isfinite(ex[i])
                    and math.isfinite(ey[i])
                    and math.isfinite(eth[i])
                )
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
                dx = REF[rid, k, i, 0] - x[i]
                dy = REF[rid, k, i, 1] - y[i]
                pe2 = dx * dx + dy * dy
                sum_pe2[b, i] += pe2
                if pe2 > max_pe2[b, i]:
                    max_pe2[b, i] = pe2
                for n in range(w_cnt[b]):
                    if w_k0[b, n] <= k and k <= w_k1[b, n] and pe2 > settle:
                        last_out[b, n, i] = k - w_k0[b, n]
            for p in range(pa.shape[0]):
                i = pa[p]
                j = pb[p]
                if use_refd:
                    dref = REFD[rid, k, p]
                else:
                    drx = REF[rid, k, i, 0] - REF[rid, k, j, 0]
                    dry = REF[rid, k, i, 1] - REF[rid, k, j, 1]
                    dref = math.sqrt(drx * drx + dry * dry)
                dax = x[i] - x[j]
                day = y[i] - y[j]
                d = dref - math.sqrt(dax * dax + day * day)
                sum_d2[b, p] += d * d
            samples[b] += 1
            if bad:
                status[b] = bad
                bad_step[b] = k
                break
            if k == N:
                break
            slot = slot + 1 if k > 0 else 0
            if slot > D:
                slot = 0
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
                rot = world[b] and uni[b, i]
                cx = 0.0
                cy = 0.0
                for g in range(nb_cnt[b, i]):
                    j = nb[b, i, g]
                    if chan:  # held sample from the channel realisation
                        ks = np.int64(src[b, i, g, k])
                        if ks < 0:
                            continue
                        if ks != held_src[i, g]:
                            sl = ks % (D + 1)
                            heldx[i, g] = ring[sl, j, 0]
                            heldy[i, g] = ring[sl, j, 1]
                            held_src[i, g] = ks
                        ax = heldx[i, g]
                        ay = heldy[i, g]
                    else:
                        d = nb_d[b, i, g]
                        if k < d:  # nothing arrived yet over this link: no term
                            continue
                        sl = held_slot(slot, d, D)
                        ks = k - d
                        ax = ring[sl, j, 0]
                        ay = ring[sl, j, 1]
                    if age_max >= 0 and k - ks > age_max:  # stale policy drop-after-age
                        continue
                    if pred and uni[b, j] and ks != k:  # stale policy predict: turn with θ_r,j
                        dth = REF[rid, k, j, 2] - REF[rid, ks, j, 2]
                        c = math.cos(dth)
                        s = math.sin(dth)
                        ax, ay = c * ax + s * ay, -s * ax + c * ay
                    if rot:  # world-frame values into a unicycle's body frame
                        c = math.cos(th[i])
                        s = math.sin(th[i])
                        ax, ay = c * ax + s * ay, -s * ax + c * ay
                    cx += coupling(ex[i], ax, kxf[b, i * Gp + g], lw, sat)
                    cy += coupling(ey[i], ay, kyf[b, i * Gp + g], lw, sat)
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
                        vr = REF[rid, k, i, 6]
                        wr = REF[rid, k, i, 7]
                        v = vr * math.cos(eth[i]) + gains[b, i, 0] * ex[i] + cx
                        w = wr + gains[b, i, 1] * vr * ey[i] * sinc(eth[i]) + gains[b, i, 2] * eth[i] + cy
                    if limited:
                        sc = min(sat_scale(v, u_lim[b, i, 0]), sat_scale(w, u_lim[b, i, 1]))
                        half = 0.5 * u_b[b, i] * w
                        sw = min(
                            sat_scale((v + half) / u_r[b, i], u_wheel[b, i, 0]),
                            sat_scale((v - half) / u_r[b, i], u_wheel[b, i, 1]),
                        )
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
                        vx = (REF[rid, k, i, 3] + gains[b, i, 0] * ex[i]) + tcx
                        vy = (REF[rid, k, i, 4] + gains[b, i, 1] * ey[i]) + tcy
                        vt = REF[rid, k, i, 5] + gains[b, i, 2] * eth[i]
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
                        sc = min(
                            sat_scale(w1, o_lim[b, i, 0]), sat_scale(w2, o_lim[b, i, 1]), sat_scale(w3, o_lim[b, i, 2])
                        )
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
