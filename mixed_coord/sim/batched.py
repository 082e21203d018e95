"""The batched engine: B scenarios x m robots advanced together as arrays.

It implements the reference engine's semantics (mixed types, as-measured and
world-frame sharing, both omni injections, per-link delays, perturbations,
saturation, divergence) for every member at once, calling the core's
component-form law functions on (B, m) arrays. Types are masks, not
branches: both laws are evaluated and the type selects, so one kernel runs
mixed fleets.

Work grows with the edges: neighbours are padded lists (B, m, G), G the
largest degree, and delayed values come from a ring buffer of the last
D + 1 shared errors, D the largest delay. With ``histories=False`` only the
metrics are accumulated as the run goes (memory O(B m (G + D))).

Where the hot loop gains from it (cos θ and sin θ once per step, an exact
mod-free angle wrap, sinc without its zero fix-up unless needed), the core's
error, law and step functions are transcribed in the same order of
operations, as the compiled kernel is; the tests assert equality with the
reference engine. The coupling law is called in one place (``_couple``: the
registry's function of each member's law) and delayed values are read in one
place (the ``# Deliver`` block): from the ring buffer at k − d for constant
delays, or, with jitter or loss, as the held sample ``src[link, k]`` of the
scenario's channel realisation (a value is copied from the ring when a newer
sample arrives, so the ring only spans the largest delay); the stale-data
policies (drop-after-age, predict) apply there too.

Members must share m and N; anything numeric may differ (gains, Ts, delays,
model parameters, offsets, perturbations, references). References that
members share are computed once, then laid out per member in time chunks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.geometry import wrap_angle
from ..core.laws import COUPLINGS, mat3_apply, omni_task_components
from ..core.metrics import SETTLE_TOLERANCE_M, settle_windows
from ..core.models import saturation_scale
from .result import Result

_CHUNK_BYTES = 3e7
TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class BatchMetrics:
    """Metrics of every member of a batch.

    Attributes
    ----------
    p_form : ndarray, shape (B,)
    rms_position_error_m, max_position_error_m : ndarray, shape (B, m)
    resettling_time_s : list of ndarray, each (n_perturbations_b, m)
    samples : ndarray of int, shape (B,)
        Samples counted (N + 1 for completed runs).
    status : list of str
        'completed' or 'diverged'.
    message : list of str
    """

    p_form: np.ndarray
    rms_position_error_m: np.ndarray
    max_position_error_m: np.ndarray
    resettling_time_s: list
    samples: np.ndarray
    status: list
    message: list


def _same(a):
    """a[0] if every member/robot has the same value (a scalar is cheaper in the hot loop), else a."""
    return a.flat[0] if a.size and np.all(a == a.flat[0]) else a


class _Plan:
    """Arrays built once from the scenarios (validation happened at scenario load)."""

    def __init__(self, scs):
        self.scs = scs
        B, m, N = len(scs), scs[0].m, scs[0].steps
        if any(s.m != m or s.steps != N for s in scs):
            raise ValueError("every member of a batch must have the same number of robots and steps")
        # Coupling laws: the registry's functions, one per law present; members select by mask.
        laws = [s.coupling_law for s in scs]
        self.laws = sorted(set(laws))
        self.law_fns = [COUPLINGS.get(law) for law in self.laws]
        self.law_masks = [np.array([x == law for x in laws])[:, None, None] for law in self.laws]
        self.law_id = np.array([self.laws.index(x) for x in laws], dtype=np.int64)
        self.sat = _same(np.array([s.coupling_saturation_m for s in scs], float)[:, None, None])
        self.B, self.m, self.N = B, m, N
        self.pairs = scs[0].metric_pairs
        if any(not np.array_equal(s.metric_pairs, self.pairs) for s in scs):
            raise ValueError("every member of a batch must sum P_T^form over the same pairs")
        self.uni = np.array([s.body_frame for s in scs])                          # (B, m)
        self.any_uni, self.any_omni = bool(self.uni.any()), bool((~self.uni).any())
        self.ts = _same(np.array([[s.ts_s] for s in scs]))
        ug = np.array([s.unicycle_gains for s in scs])
        og = np.array([s.omni_gains for s in scs])
        self.ug = [_same(ug[:, a:a + 1]) for a in range(3)]
        self.og = [_same(og[:, a:a + 1]) for a in range(3)]
        ws = np.array([s.sharing == "world-frame" for s in scs])
        self.world_tx = ws[:, None] & self.uni if ws.any() else None                # (B, m)
        wi = np.array([s.omni_injection == "wheel" for s in scs])
        self.wheel_inj = wi[:, None] if wi.any() else None
        Bm = np.tile(np.eye(3), (B, m, 1, 1))
        Bi = np.tile(np.eye(3), (B, m, 1, 1))
        inf = np.inf
        self.u_lim = np.full((B, m, 2), inf)
        self.u_wheel = np.full((B, m, 2), inf)
        self.u_r, self.u_b = np.ones((B, m)), np.ones((B, m))
        self.o_lim = np.full((B, m, 3), inf)
        for b, s in enumerate(scs):
            for i, mod in enumerate(s.models):
                if s.types[i] == "omni3":
                    Bm[b, i], Bi[b, i] = mod.B, mod.B_inv
                    if mod.wheel_speed_max_mps is not None:
                        self.o_lim[b, i] = mod.wheel_speed_max_mps
                else:
                    self.u_r[b, i], self.u_b[b, i] = mod.wheel_radius_m, mod.track_width_m
                    self.u_lim[b, i] = (mod.v_max_mps or inf, mod.omega_max_radps or inf)
                    if mod.wheel_speed_max_radps is not None:
                        self.u_wheel[b, i] = mod.wheel_speed_max_radps
        om = ~self.uni
        self.Bm = [[_same(Bm[..., i, j][om]) if om.any() and np.all(Bm[..., i, j][om] == Bm[..., i, j][om][0])
                    else Bm[..., i, j] for j in range(3)] for i in range(3)]
        self.Bi = [[_same(Bi[..., i, j][om]) if om.any() and np.all(Bi[..., i, j][om] == Bi[..., i, j][om][0])
                    else Bi[..., i, j] for j in range(3)] for i in range(3)]
        self.limited = bool(np.isfinite(self.u_lim).any() or np.isfinite(self.u_wheel).any()
                            or np.isfinite(self.o_lim).any())
        # Neighbour lists, padded to the largest degree G; flat indices into (B * m) arrays.
        nbs = [[s.topology.neighbours(i) for i in range(m)] for s in scs]
        G = max([len(n) for row in nbs for n in row] + [0])
        self.G = G
        Gp = max(G, 1)
        nb = np.tile(np.arange(m)[None, :, None], (B, 1, Gp))
        self.nb_kx = np.zeros((B, m, Gp))
        self.nb_ky = np.zeros((B, m, Gp))
        self.nb_d = np.zeros((B, m, Gp), dtype=np.int64)
        self.nb_valid = np.zeros((B, m, Gp), dtype=bool)
        self.nb_link = np.full((B, m, Gp), -1, dtype=np.int64)
        for b, s in enumerate(scs):
            topo = s.topology
            for i in range(m):
                for g, j in enumerate(nbs[b][i]):
                    li = topo.link_index(i, j)
                    nb[b, i, g] = j
                    self.nb_kx[b, i, g], self.nb_ky[b, i, g] = topo.gains[li]
                    self.nb_d[b, i, g] = s.link_delay_steps[li]
                    self.nb_valid[b, i, g] = True
                    self.nb_link[b, i, g] = li
        self.nb = nb
        self.flat_nb = (np.arange(B)[:, None, None] * m + nb)
        self.D = int(self.nb_d.max()) if G else 0
        # Channels: with jitter or loss in any member, the held sample of each padded link at every step
        # (the core realisation's src table; constant-delay members get k - d), read in the Deliver block.
        self.chan = bool(G) and any(s.channels.random for s in scs)
        self.src = None
        if self.chan:
            self.src = np.full((B, m, Gp, N), -1, dtype=np.int32)
            kk = np.arange(N)
            for b, s in enumerate(scs):
                real = s.channels.realisation if s.channels.random else None
                if real is not None:
                    self.D = max(self.D, real.max_delay)
                for i in range(m):
                    for g in range(G):
                        li = self.nb_link[b, i, g]
                        if li < 0:
                            continue
                        self.src[b, i, g] = real.src[li] if real is not None else np.where(
                            kk >= self.nb_d[b, i, g], kk - self.nb_d[b, i, g], -1)
        # Stale-data policies: drop-after-age (max age in samples per member) and predict.
        ages = np.array([s.channels.max_age_samples if s.channels.stale_policy == "drop-after-age" else -1
                         for s in scs], dtype=np.int64)
        self.max_age_arr = ages
        self.max_age = np.where(ages < 0, np.iinfo(np.int64).max, ages)[:, None, None] if (ages >= 0).any() \
            else None
        pred = np.array([s.channels.stale_policy == "predict" for s in scs])
        self.predict_arr = pred
        self.pred_turn = None
        if bool(G) and pred.any():
            as_meas = np.array([s.sharing == "as-measured" for s in scs])
            sender_uni = np.take_along_axis(self.uni, nb.reshape(B, -1), 1).reshape(nb.shape)
            self.pred_turn = (pred & as_meas)[:, None, None] & sender_uni & self.nb_valid
            if not self.pred_turn.any():
                self.pred_turn = None
        self.uniform_d = bool(G) and bool(np.all(self.nb_d[self.nb_valid] == self.nb_d[self.nb_valid][0]))
        self.all_valid = bool(self.nb_valid.all())
        # Perturbations, padded to the largest count P.
        P = max(len(s.perturbations) for s in scs)
        self.P = P
        shape = (B, max(P, 1))
        self.p_robot, self.p_start = np.zeros(shape, np.int64), np.zeros(shape, np.int64)
        self.p_stop, self.p_drive = np.zeros(shape, np.int64), np.zeros(shape, bool)
        self.p_twist, self.p_push = np.zeros(shape + (3,)), np.zeros(shape + (2,))
        self.active_steps = np.zeros(N + 1, dtype=bool)
        for b, s in enumerate(scs):
            for n, p in enumerate(s.perturbations):
                self.p_robot[b, n], self.p_start[b, n], self.p_stop[b, n] = p.robot, p.start_step, p.stop_step
                self.p_drive[b, n] = p.kind == "drive-away"
                self.p_twist[b, n], self.p_push[b, n] = p.twist, p.velocity_mps
                self.active_steps[p.start_step:p.stop_step] = True
        self.windows = [settle_windows(s.perturbations, N) for s in scs]
        self.max_err = np.array([s.max_error_m for s in scs])[:, None]
        # Unique references (computed once each).
        keys, self.ref_id, self.ref_owner = {}, np.zeros(B, dtype=np.int64), []
        for b, s in enumerate(scs):
            key = (s.path, s.formation, s.types, s.omni_heading, s.ts_s)
            if key not in keys:
                keys[key] = len(keys)
                self.ref_owner.append(b)
            self.ref_id[b] = keys[key]
        self.R = len(keys)
        if self.pred_turn is not None:                    # reference headings θ_r(k) of every robot, (R, T, m)
            self.thr_full = np.stack([scs[b].reference.q_ref[:, :, 2] for b in self.ref_owner])


def _reference_chunk(plan: _Plan, k0: int, k1: int) -> np.ndarray:
    """(8, C, B or 1, m) components x_r, y_r, θ_r, ẋ_r, ẏ_r, θ̇_r, v_r, ω_r for steps k0..k1-1."""
    from ..core.fleet_reference import fleet_reference

    comps = []
    for b in plan.ref_owner:
        s = plan.scs[b]
        ref = s.reference if (k0 == 0 and k1 == plan.N + 1) else fleet_reference(
            s.path, s.formation, s.body_frame, np.arange(k0, k1) * s.ts_s, s.omni_heading)
        sl = slice(k0, k1) if ref.t.shape[0] == plan.N + 1 else slice(None)
        comps.append(np.stack([ref.q_ref[sl, :, 0], ref.q_ref[sl, :, 1], ref.q_ref[sl, :, 2],
                               ref.qdot_ref[sl, :, 0], ref.qdot_ref[sl, :, 1], ref.qdot_ref[sl, :, 2],
                               ref.v_ref[sl], ref.omega_ref[sl]]))                   # (8, C, m)
    U = np.stack(comps, 2)                                                         # (8, C, R, m)
    if plan.R == 1:
        return U
    return np.ascontiguousarray(U[:, :, plan.ref_id])                              # (8, C, B, m)


def _wrap(a):
    """core.geometry.wrap_angle, exactly: for |π − a| < 2π numpy's float mod is t or t + 2π (fmod(t, 2π) = t)."""
    t = np.pi - a
    if np.abs(t).max(initial=0.0) < TWO_PI:
        return np.pi - (t + (t < 0.0) * TWO_PI)
    return wrap_angle(a)


def _sinc(z):
    """core.geometry.sinc for arrays: sin(z)/z, 1 where z = 0 (the fix-up only when some z is 0)."""
    out = np.sin(z) / z
    if not np.all(z):
        out = np.where(z == 0.0, 1.0, out)
    return out


def _couple(plan: _Plan, e, enb, k):
    """One axis of every link's coupling term: the registry's law of each member (the one call of the law)."""
    if len(plan.law_fns) == 1:
        return plan.law_fns[0](e, enb, k, plan.sat)
    out = None
    for fn, mask in zip(plan.law_fns, plan.law_masks):
        t = fn(e, enb, k, plan.sat)
        out = t if out is None else np.where(mask, t, out)
    return out


def simulate_batch(scenarios, histories: bool = False, kernel: str = "numpy"):
    """Run B scenarios together.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Same number of robots and steps.
    histories : bool
        If True return one :class:`Result` per member (as the reference engine
        would); otherwise only :class:`BatchMetrics` (no histories are kept).
    kernel : {'numpy', 'numba'}
        'numba' runs metrics-only batches through the optional compiled kernel
        (:mod:`mixed_coord.sim.kernel`); histories always use numpy.

    Returns
    -------
    list of Result or BatchMetrics
    """
    plan = _Plan(list(scenarios))
    if kernel == "numba" and not histories:
        from .kernel import run_numba

        return run_numba(plan)
    with np.errstate(all="ignore"):
        return _run(plan, histories)


def _run(plan: _Plan, histories: bool):
    B, m, N, G, D = plan.B, plan.m, plan.N, plan.G, plan.D
    T = N + 1
    bix = np.arange(B)
    q0 = np.stack([s.initial_state() for s in plan.scs])
    x, y, th = q0[..., 0].copy(), q0[..., 1].copy(), q0[..., 2].copy()
    uni = plan.uni
    pairs = plan.pairs
    pa, pb = pairs[:, 0], pairs[:, 1]
    sum_d2 = np.zeros((B, len(pairs)))
    sum_pe2 = np.zeros((B, m))
    max_pe = np.zeros((B, m))
    alive = np.ones(B, dtype=bool)
    all_alive = True
    samples = np.zeros(B, dtype=np.int64)
    status, message = ["completed"] * B, [""] * B
    nw = max([len(w) for w in plan.windows] + [0])
    w_k0 = np.full((B, max(nw, 1)), N + 2, dtype=np.int64)
    w_k1 = np.full((B, max(nw, 1)), -1, dtype=np.int64)
    for b, ws in enumerate(plan.windows):
        for n, (a, z) in enumerate(ws):
            w_k0[b, n], w_k1[b, n] = a, z
    last_out = np.full((B, max(nw, 1), m), -1, dtype=np.int64)
    win_steps = np.zeros(T + 1, dtype=bool)          # steps inside some member's settling window
    for ws in plan.windows:
        for a, z in ws:
            win_steps[max(a, 0):max(z + 1, 0)] = True
    BM = B * m
    ringx, ringy = np.zeros((D + 1, BM)), np.zeros((D + 1, BM))
    if plan.chan:
        held_src = np.full(plan.nb.shape, -1, dtype=np.int32)
        heldx, heldy = np.zeros(plan.nb.shape), np.zeros(plan.nb.shape)
    zeros = np.zeros((B, m))
    if histories:
        H = {"q": np.full((T, B, m, 3), np.nan), "e": np.full((T, B, m, 3), np.nan),
             "q_ref": np.full((T, B, m, 3), np.nan), "inputs": np.zeros((N, B, m, 3)),
             "twists": np.zeros((N, B, m, 3)), "coupling": np.zeros((N, B, m, 2)),
             "received": np.full((N, B, m, max(G, 1), 2), np.nan)}
    per_step = 8 * 8 * m * (B if plan.R > 1 else 1)
    chunk = int(max(1, min(T, _CHUNK_BYTES // per_step)))
    ref_k1 = 0
    refd_chunks = chunk * (B if plan.R > 1 else 1) * len(pairs) * 8 <= _CHUNK_BYTES / 4
    for k in range(T):
        if k >= ref_k1:
            ref_k0, ref_k1 = k, min(T, k + chunk)
            REF = _reference_chunk(plan, ref_k0, ref_k1)
            if refd_chunks:                                # reference pair distances, (C, B or 1, P)
                drx, dry = REF[0][..., pa] - REF[0][..., pb], REF[1][..., pa] - REF[1][..., pb]
                REFD = np.sqrt(drx * drx + dry * dry)
        xr, yr, thr, xdr, ydr, thdr, vr, wr = REF[:, k - ref_k0]
        if refd_chunks:
            dref = REFD[k - ref_k0]
        else:
            drx, dry = xr[..., pa] - xr[..., pb], yr[..., pa] - yr[..., pb]
            dref = np.sqrt(drx * drx + dry * dry)
        # Errors (body frame for unicycles, world frame for omni robots): core.laws.body_error and
        # world_error transcribed, with cos θ and sin θ computed once per step for every use below.
        cth, sth = np.cos(th), np.sin(th)
        dx, dy = xr - x, yr - y
        ex = np.where(uni, cth * dx + sth * dy, dx)
        ey = np.where(uni, -sth * dx + cth * dy, dy)
        eth = _wrap(thr - th)
        # Divergence: the reference engine's check (first robot, non-finite first). A non-finite θ makes
        # e_θ NaN, so one combined test suffices; the exact reasons are worked out only when it fails.
        dist = np.hypot(ex, ey)
        chk = dist + 0.0 * eth
        any_bad = not (chk <= plan.max_err).all()
        # Metrics of sample k.
        pe = np.sqrt(dx * dx + dy * dy)
        dax, day = x[..., pa] - x[..., pb], y[..., pa] - y[..., pb]
        delta = dref - np.sqrt(dax * dax + day * day)
        if all_alive:
            sum_d2 += delta * delta
            sum_pe2 += pe * pe
            np.maximum(max_pe, pe, out=max_pe)
            samples += 1
        else:
            live = alive[:, None]
            sum_d2 += np.where(live, delta * delta, 0.0)
            sum_pe2 += np.where(live, pe * pe, 0.0)
            max_pe = np.where(live, np.maximum(max_pe, pe), max_pe)
            samples += alive
        if nw and win_steps[k]:
            inw = alive[:, None] & (w_k0 <= k) & (k <= w_k1)
            if inw.any():
                upd = inw[..., None] & (pe[:, None, :] > SETTLE_TOLERANCE_M)
                last_out = np.where(upd, (k - w_k0)[..., None], last_out)
        if histories:
            H["q"][k] = np.stack([x, y, th], -1)
            H["e"][k] = np.stack([ex, ey, eth], -1)
            H["q_ref"][k] = np.stack([np.broadcast_to(xr, (B, m)), np.broadcast_to(yr, (B, m)),
                                      np.broadcast_to(thr, (B, m))], -1)
        if any_bad:
            bad = ~(dist <= plan.max_err) | np.isnan(eth) | ~np.isfinite(th)
            newly = alive & bad.any(-1)
            for b in np.nonzero(newly)[0]:
                i = int(np.argmax(bad[b]))
                fin = np.isfinite([x[b, i], y[b, i], th[b, i], ex[b, i], ey[b, i], eth[b, i]]).all()
                reason = ("its state is not finite" if not fin else
                          f"its position error {dist[b, i]:.4g} m exceeds safety.max_error_m = "
                          f"{plan.max_err[b, 0]} m")
                status[b] = "diverged"
                message[b] = f"robot {i + 1} diverged at t = {k * plan.scs[b].ts_s:.4f} s (step {k}): {reason}"
            alive = alive & ~newly
            all_alive = bool(alive.all())
        if k == N or not alive.any():
            break
        # Share (as measured, or world frame for unicycles), deliver through the ring buffer, couple.
        # Deliver: the one read of the ring buffer (enbx, enby, present per padded link).
        if plan.world_tx is not None:
            c, s = cth, sth
            shx = np.where(plan.world_tx, c * ex - s * ey, ex)
            shy = np.where(plan.world_tx, s * ex + c * ey, ey)
        else:
            shx, shy = ex, ey
        slot_now = k % (D + 1)
        ringx[slot_now] = shx.ravel()
        ringy[slot_now] = shy.ravel()
        if G:
            if plan.chan:                 # held sample per link from the channel realisation
                s_now = plan.src[..., k]
                new = s_now != held_src
                if new.any():
                    flat = (s_now % (D + 1)) * BM + plan.flat_nb
                    heldx = np.where(new, ringx.ravel()[flat], heldx)
                    heldy = np.where(new, ringy.ravel()[flat], heldy)
                    held_src = s_now
                enbx, enby = heldx, heldy
                present = plan.nb_valid & (s_now >= 0)
                src_k = s_now
            elif plan.uniform_d:
                d0 = int(plan.nb_d[plan.nb_valid][0])
                present = plan.nb_valid if k >= d0 else np.zeros_like(plan.nb_valid)
                srcx, srcy = ringx[(k - d0) % (D + 1)], ringy[(k - d0) % (D + 1)]
                enbx, enby = srcx[plan.flat_nb], srcy[plan.flat_nb]
                src_k = k - d0
            else:
                flat = ((k - plan.nb_d) % (D + 1)) * BM + plan.flat_nb
                enbx, enby = ringx.ravel()[flat], ringy.ravel()[flat]
                present = plan.nb_valid & (k >= plan.nb_d)
                src_k = k - plan.nb_d
            if plan.max_age is not None:  # stale policy drop-after-age
                present = present & ((k - src_k) <= plan.max_age)
            if plan.pred_turn is not None:  # stale policy predict: turn body-frame values with θ_r,j
                turn = plan.pred_turn & present & (src_k != k)
                if turn.any():
                    sk = np.broadcast_to(np.maximum(src_k, 0), plan.nb.shape)
                    rid = plan.ref_id[:, None, None]
                    dth = plan.thr_full[rid, k, plan.nb] - plan.thr_full[rid, sk, plan.nb]
                    c_, s_ = np.cos(dth), np.sin(dth)
                    enbx, enby = (np.where(turn, c_ * enbx + s_ * enby, enbx),
                                  np.where(turn, -s_ * enbx + c_ * enby, enby))
            if histories:
                H["received"][k] = np.where(present[..., None], np.stack([enbx, enby], -1), np.nan)
            if plan.world_tx is not None:  # a unicycle receiver rotates world errors into its body frame
                c3, s3 = cth[..., None], sth[..., None]
                rx = plan.world_tx[..., None]
                enbx, enby = np.where(rx, c3 * enbx + s3 * enby, enbx), np.where(rx, -s3 * enbx + c3 * enby, enby)
            tx = _couple(plan, ex[..., None], enbx, plan.nb_kx)
            ty = _couple(plan, ey[..., None], enby, plan.nb_ky)
            if not (plan.all_valid and k >= D and not plan.chan and plan.max_age is None):
                tx = np.where(present, tx, 0.0)
                ty = np.where(present, ty, 0.0)
            if G <= 16:
                cx, cy = tx[..., 0].copy(), ty[..., 0].copy()
                for g in range(1, G):
                    cx += tx[..., g]
                    cy += ty[..., g]
            else:
                cx, cy = tx.sum(-1), ty.sum(-1)
        else:
            cx, cy = zeros, zeros
        # Perturbations active at k.
        fixed = push = None
        if plan.active_steps[k]:
            act = (plan.p_start <= k) & (k < plan.p_stop)
            fixed = np.zeros((B, m), dtype=bool)
            ftw = np.zeros((B, m, 3))
            push = np.zeros((B, m, 2))
            for n in range(plan.P):
                a = act[:, n]
                if not a.any():
                    continue
                d = a & plan.p_drive[:, n]
                fixed[bix[d], plan.p_robot[d, n]] = True
                ftw[bix[d], plan.p_robot[d, n]] = plan.p_twist[d, n]
                pu = a & ~plan.p_drive[:, n]
                push[bix[pu], plan.p_robot[pu, n]] += plan.p_push[pu, n]
            cx = np.where(fixed, 0.0, cx)
            cy = np.where(fixed, 0.0, cy)
        # Both laws; the type selects.
        if plan.any_uni:
            # core.laws.unicycle_inputs, transcribed (same order of operations).
            v = vr * np.cos(eth) + plan.ug[0] * ex + cx
            w = wr + plan.ug[1] * vr * ey * _sinc(eth) + plan.ug[2] * eth + cy
            if fixed is not None:
                v, w = np.where(fixed, ftw[..., 0], v), np.where(fixed, ftw[..., 2], w)
        else:
            v = w = zeros
        if plan.any_omni:
            if plan.wheel_inj is not None:
                tcx, tcy = np.where(plan.wheel_inj, 0.0, cx), np.where(plan.wheel_inj, 0.0, cy)
            else:
                tcx, tcy = cx, cy
            vx, vy, vt = omni_task_components(ex, ey, eth, xdr, ydr, thdr, plan.og[0], plan.og[1], plan.og[2],
                                              tcx, tcy)
            # core.laws.wheels_from_world with the step's cos θ, sin θ.
            w1, w2, w3 = mat3_apply(plan.Bi, cth * vx + sth * vy, -sth * vx + cth * vy, vt)
            if plan.wheel_inj is not None:
                w1, w2 = np.where(plan.wheel_inj, w1 + cx, w1), np.where(plan.wheel_inj, w2 + cy, w2)
            if fixed is not None:
                f1, f2, f3 = mat3_apply(plan.Bi, ftw[..., 0], ftw[..., 1], ftw[..., 2])
                w1, w2, w3 = np.where(fixed, f1, w1), np.where(fixed, f2, w2), np.where(fixed, f3, w3)
        else:
            w1 = w2 = w3 = zeros
        if plan.limited:
            inp_u = np.stack([v, w], -1)
            su = saturation_scale(inp_u, plan.u_lim)
            half = 0.5 * plan.u_b * w
            wheels = np.stack([(v + half) / plan.u_r, (v - half) / plan.u_r], -1)
            su = np.minimum(su, saturation_scale(wheels, plan.u_wheel))
            v, w = v * su, w * su
            so = saturation_scale(np.stack([w1, w2, w3], -1), plan.o_lim)
            w1, w2, w3 = w1 * so, w2 * so, w3 * so
        if plan.any_omni:
            uo, so_, ro = mat3_apply(plan.Bm, w1, w2, w3)
            u = np.where(uni, v, uo)
            s_ = np.where(uni, 0.0, so_)
            r = np.where(uni, w, ro)
        else:
            u, s_, r = v, zeros, w
        # core.geometry.zoh_components, transcribed (same order of operations).
        half = 0.5 * r * plan.ts
        scale = plan.ts * _sinc(half)
        mid = th + half
        cm, sm = np.cos(mid), np.sin(mid)
        nx, ny, nth = x + scale * (cm * u - sm * s_), y + scale * (sm * u + cm * s_), th + r * plan.ts
        if push is not None:
            nx = nx + push[..., 0] * plan.ts
            ny = ny + push[..., 1] * plan.ts
        if histories:
            H["inputs"][k] = np.stack([np.where(uni, v, w1), np.where(uni, w, w2), np.where(uni, 0.0, w3)], -1)
            H["twists"][k] = np.stack([u, np.broadcast_to(s_, (B, m)), r], -1)
            H["coupling"][k] = np.stack([np.broadcast_to(cx, (B, m)), np.broadcast_to(cy, (B, m))], -1)
        if all_alive:
            x, y, th = nx, ny, nth
        else:
            live = alive[:, None]
            x, y, th = np.where(live, nx, x), np.where(live, ny, y), np.where(live, nth, th)
    metrics = finish_metrics(plan, sum_d2, sum_pe2, max_pe, samples, last_out, status, message)
    if not histories:
        return metrics
    return [_member_result(plan, H, b, samples[b], status[b], message[b]) for b in range(B)]


def finish_metrics(plan, sum_d2, sum_pe2, max_pe, samples, last_out, status, message) -> BatchMetrics:
    """BatchMetrics from the accumulated sums (shared by the numpy loop and the compiled kernel).

    ``last_out[b, n, i]``: the last step offset within perturbation window n at
    which robot i was outside the 5 cm band (-1: never).
    """
    n = np.maximum(samples, 1)[:, None]
    rts = []
    for b, ws in enumerate(plan.windows):
        out = np.full((len(ws), plan.m), np.inf)
        for i_w, (k0, k1) in enumerate(ws):
            k1c = min(k1, samples[b] - 1)
            if k0 > k1c:
                out[i_w] = np.nan
                continue
            lo = last_out[b, i_w]
            out[i_w] = np.where(lo < 0, 0.0, np.where(lo == k1c - k0, np.inf, (lo + 1) * plan.scs[b].ts_s))
        rts.append(out)
    return BatchMetrics(np.sum(np.sqrt(sum_d2 / n), -1), np.sqrt(sum_pe2 / n), max_pe, rts, samples, status, message)


def _member_result(plan, H, b, n_samples, status, message) -> Result:
    s = plan.scs[b]
    Tk = int(n_samples)
    nk = Tk - 1
    links = s.topology.links
    rec = np.full((nk, len(links), 2), np.nan)
    for i in range(plan.m):
        for g in range(plan.G):
            li = plan.nb_link[b, i, g]
            if li >= 0:
                rec[:, li] = H["received"][:nk, b, i, g]
    return Result(t=s.times[:Tk].copy(), q=H["q"][:Tk, b].copy(), q_ref=H["q_ref"][:Tk, b].copy(),
                  e=H["e"][:Tk, b].copy(), inputs=H["inputs"][:nk, b].copy(), twists=H["twists"][:nk, b].copy(),
                  coupling=H["coupling"][:nk, b].copy(), received=rec,
                  links=np.array(links, dtype=np.int64).reshape(-1, 2),
                  meta={"scenario": s.data, "types": list(s.types), "status": status, "message": message,
                        "engine": "batched"})
