"""The batched engine: B scenarios x m robots advanced together as arrays.

It implements the reference engine's semantics (mixed types, as-measured and
world-frame sharing, both omni injections, per-link delays, perturbations,
saturation, divergence) for every member at once, calling the same core law
functions on (B, m, ...) arrays. Types are masks, not branches: both laws
are evaluated and the type selects, so one kernel runs mixed fleets.

Work grows with the edges: neighbours are padded lists (B, m, G), G the
largest degree, and delayed values come from a ring buffer of the last
D + 1 shared errors, D the largest delay. With ``histories=False`` only the
metrics are accumulated as the run goes (memory O(B m G + B m D)).

Members must share m and N; anything numeric may differ (gains, Ts, delays,
model parameters, offsets, perturbations, references). References that
members share are computed once (chunked in time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.geometry import rotate_inv, zoh_step
from ..core.laws import (omni_task_velocity, paper_coupling, received_in_own_frame, shared_error,
                         tracking_error_body, tracking_error_world, unicycle_law, world_to_wheels)
from ..core.metrics import SETTLE_TOLERANCE_M, pair_indices, settle_windows
from ..core.models import saturation_scale
from ..core.scenario import Scenario
from .result import Result

_REF_BUDGET_BYTES = 2e8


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


class _Plan:
    """Arrays built once from the scenarios (validation happened at scenario load)."""

    def __init__(self, scs):
        self.scs = scs
        B, m, N = len(scs), scs[0].m, scs[0].steps
        if any(s.m != m or s.steps != N for s in scs):
            raise ValueError("every member of a batch must have the same number of robots and steps")
        self.B, self.m, self.N = B, m, N
        self.uni = np.array([s.body_frame for s in scs])                       # (B, m)
        self.ts = np.array([s.ts_s for s in scs])[:, None]                      # (B, 1)
        self.ug = tuple(np.array([s.unicycle_gains[a] for s in scs])[:, None] for a in range(3))
        self.og = np.array([s.omni_gains for s in scs])[:, None, :]             # (B, 1, 3)
        self.world_sharing = np.array([s.sharing == "world-frame" for s in scs])
        self.wheel_injection = np.array([s.omni_injection == "wheel" for s in scs])
        if any(s.coupling_law != "paper" for s in scs):
            raise ValueError("the batched engine implements the 'paper' coupling law")
        # Models: omni B, B^-1 per member and robot; unicycle limits.
        eye = np.eye(3)
        self.Bm = np.tile(eye, (B, m, 1, 1))
        self.Binv = np.tile(eye, (B, m, 1, 1))
        inf = np.inf
        self.u_lim = np.full((B, m, 2), inf)
        self.u_wheel = np.full((B, m, 2), inf)
        self.u_r = np.ones((B, m))
        self.u_b = np.ones((B, m))
        self.o_lim = np.full((B, m, 3), inf)
        for b, s in enumerate(scs):
            for i, mod in enumerate(s.models):
                if s.types[i] == "omni3":
                    self.Bm[b, i], self.Binv[b, i] = mod.B, mod.B_inv
                    if mod.wheel_speed_max_mps is not None:
                        self.o_lim[b, i] = mod.wheel_speed_max_mps
                else:
                    self.u_r[b, i], self.u_b[b, i] = mod.wheel_radius_m, mod.track_width_m
                    self.u_lim[b, i] = (mod.v_max_mps or inf, mod.omega_max_radps or inf)
                    if mod.wheel_speed_max_radps is not None:
                        self.u_wheel[b, i] = mod.wheel_speed_max_radps
        self.limited = bool(np.isfinite(self.u_lim).any() or np.isfinite(self.u_wheel).any()
                            or np.isfinite(self.o_lim).any())
        # Neighbour lists, padded to the largest degree G.
        nbs = [[s.topology.neighbours(i) for i in range(m)] for s in scs]
        G = max([len(n) for row in nbs for n in row] + [0])
        self.G = G
        self.nb = np.tile(np.arange(m)[None, :, None], (B, 1, max(G, 1)))
        self.nb_k = np.zeros((B, m, max(G, 1), 2))
        self.nb_d = np.zeros((B, m, max(G, 1)), dtype=np.int64)
        self.nb_valid = np.zeros((B, m, max(G, 1)), dtype=bool)
        self.nb_link = np.full((B, m, max(G, 1)), -1, dtype=np.int64)
        for b, s in enumerate(scs):
            topo = s.topology
            for i in range(m):
                for g, j in enumerate(nbs[b][i]):
                    li = topo.link_index(i, j)
                    self.nb[b, i, g] = j
                    self.nb_k[b, i, g] = topo.gains[li]
                    self.nb_d[b, i, g] = s.link_delay_steps[li]
                    self.nb_valid[b, i, g] = True
                    self.nb_link[b, i, g] = li
        self.D = int(self.nb_d.max()) if G else 0
        # Perturbations, padded to the largest count P.
        P = max(len(s.perturbations) for s in scs)
        self.P = P
        self.p_robot = np.zeros((B, max(P, 1)), dtype=np.int64)
        self.p_start = np.zeros((B, max(P, 1)), dtype=np.int64)
        self.p_stop = np.zeros((B, max(P, 1)), dtype=np.int64)
        self.p_drive = np.zeros((B, max(P, 1)), dtype=bool)
        self.p_twist = np.zeros((B, max(P, 1), 3))
        self.p_push = np.zeros((B, max(P, 1), 2))
        self.active_steps = np.zeros(N + 1, dtype=bool)
        for b, s in enumerate(scs):
            for n, p in enumerate(s.perturbations):
                self.p_robot[b, n], self.p_start[b, n], self.p_stop[b, n] = p.robot, p.start_step, p.stop_step
                self.p_drive[b, n] = p.kind == "drive-away"
                self.p_twist[b, n], self.p_push[b, n] = p.twist, p.velocity_mps
                self.active_steps[p.start_step:p.stop_step] = True
        self.windows = [settle_windows(s.perturbations, N) for s in scs]
        self.max_err = np.array([s.max_error_m for s in scs])
        # Unique references.
        keys, self.ref_id = {}, np.zeros(B, dtype=np.int64)
        self.ref_owner = []
        for b, s in enumerate(scs):
            key = (s.path, s.formation, s.types, s.omni_heading, s.ts_s)
            if key not in keys:
                keys[key] = len(keys)
                self.ref_owner.append(b)
            self.ref_id[b] = keys[key]
        self.R = len(keys)


def _reference_chunk(plan: _Plan, k0: int, k1: int):
    """References of every unique key for steps k0..k1-1: arrays (R, C, m, ...)."""
    from ..core.fleet_reference import fleet_reference

    qs, qds, vs, ws = [], [], [], []
    for b in plan.ref_owner:
        s = plan.scs[b]
        if k0 == 0 and k1 == plan.N + 1:
            ref = s.reference
        else:
            ref = fleet_reference(s.path, s.formation, s.body_frame, np.arange(k0, k1) * s.ts_s, s.omni_heading)
        qs.append(ref.q_ref)
        qds.append(ref.qdot_ref)
        vs.append(ref.v_ref)
        ws.append(ref.omega_ref)
    return np.stack(qs), np.stack(qds), np.stack(vs), np.stack(ws)


def simulate_batch(scenarios, histories: bool = False):
    """Run B scenarios together.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Same number of robots and steps.
    histories : bool
        If True return one :class:`Result` per member (as the reference engine
        would); otherwise only :class:`BatchMetrics` (no histories are kept).

    Returns
    -------
    list of Result or BatchMetrics
    """
    plan = _Plan(list(scenarios))
    with np.errstate(all="ignore"):
        return _run(plan, histories)


def _run(plan: _Plan, histories: bool):
    B, m, N, G, D = plan.B, plan.m, plan.N, max(plan.G, 1), plan.D
    T = N + 1
    bix = np.arange(B)
    q = np.stack([s.initial_state() for s in plan.scs])                          # (B, m, 3)
    uni = plan.uni
    uni3 = uni[..., None]
    pairs = pair_indices(m)
    sum_d2 = np.zeros((B, len(pairs)))
    sum_pe2 = np.zeros((B, m))
    max_pe = np.zeros((B, m))
    alive = np.ones(B, dtype=bool)
    samples = np.zeros(B, dtype=np.int64)
    status = ["completed"] * B
    message = [""] * B
    nw = max([len(w) for w in plan.windows] + [0])
    w_k0 = np.full((B, max(nw, 1)), N + 2, dtype=np.int64)
    w_k1 = np.full((B, max(nw, 1)), -1, dtype=np.int64)
    for b, ws in enumerate(plan.windows):
        for n, (a, z) in enumerate(ws):
            w_k0[b, n], w_k1[b, n] = a, z
    last_out = np.full((B, max(nw, 1), m), -1, dtype=np.int64)
    ring = np.zeros((D + 1, B, m, 2))
    world_rx = plan.world_sharing[:, None, None] & uni[:, :, None]               # (B, m, 1)
    world_tx = plan.world_sharing[:, None] & uni                                  # (B, m)
    if histories:
        H = {"q": np.full((T, B, m, 3), np.nan), "e": np.full((T, B, m, 3), np.nan),
             "inputs": np.zeros((N, B, m, 3)), "twists": np.zeros((N, B, m, 3)), "coupling": np.zeros((N, B, m, 2)),
             "received": np.full((N, B, m, G, 2), np.nan), "q_ref": np.full((T, B, m, 3), np.nan)}
    one_ref = plan.R == 1
    per_ref = 8 * 8 * m * plan.R
    chunk = int(max(1, min(T, _REF_BUDGET_BYTES // max(per_ref, 1))))
    ref_k0, ref_k1 = 0, 0
    for k in range(T):
        if k >= ref_k1:
            ref_k0, ref_k1 = k, min(T, k + chunk)
            RQ, RQD, RV, RW = _reference_chunk(plan, ref_k0, ref_k1)
        kk = k - ref_k0
        if one_ref:
            qr = np.broadcast_to(RQ[0, kk], (B, m, 3))
            qdr = np.broadcast_to(RQD[0, kk], (B, m, 3))
            vr, wr = np.broadcast_to(RV[0, kk], (B, m)), np.broadcast_to(RW[0, kk], (B, m))
        else:
            qr, qdr, vr, wr = RQ[plan.ref_id, kk], RQD[plan.ref_id, kk], RV[plan.ref_id, kk], RW[plan.ref_id, kk]
        e = np.where(uni3, tracking_error_body(q, qr), tracking_error_world(q, qr))
        # Divergence (the reference engine's check_error, first robot first).
        bad_state = ~(np.isfinite(q).all(-1) & np.isfinite(e).all(-1))
        dist = np.hypot(e[..., 0], e[..., 1])
        bad = bad_state | (dist > plan.max_err[:, None])
        newly = alive & bad.any(-1)
        # Metrics of sample k (members alive at k, including those diverging at k).
        live = alive
        pe = np.hypot(qr[..., 0] - q[..., 0], qr[..., 1] - q[..., 1])
        dr = qr[:, pairs[:, 0], :2] - qr[:, pairs[:, 1], :2]
        da = q[:, pairs[:, 0], :2] - q[:, pairs[:, 1], :2]
        delta = np.sqrt(np.sum(dr * dr, -1)) - np.sqrt(np.sum(da * da, -1))
        sum_d2 += np.where(live[:, None], delta * delta, 0.0)
        sum_pe2 += np.where(live[:, None], pe * pe, 0.0)
        max_pe = np.where(live[:, None], np.maximum(max_pe, pe), max_pe)
        samples += live
        if nw:
            inw = live[:, None] & (w_k0 <= k) & (k <= w_k1)
            upd = inw[..., None] & (pe[:, None, :] > SETTLE_TOLERANCE_M)
            last_out = np.where(upd, (k - w_k0)[..., None], last_out)
        if histories:
            H["q"][k], H["e"][k], H["q_ref"][k] = q, e, qr
        if newly.any():
            for b in np.nonzero(newly)[0]:
                i = int(np.argmax(bad[b]))
                t = k * plan.scs[b].ts_s
                if bad_state[b, i]:
                    reason = "its state is not finite"
                else:
                    reason = (f"its position error {dist[b, i]:.4g} m exceeds safety.max_error_m = "
                              f"{plan.max_err[b]} m")
                status[b] = "diverged"
                message[b] = f"robot {i + 1} diverged at t = {t:.4f} s (step {k}): {reason}"
            alive = alive & ~newly
        if k == N or not alive.any():
            break
        # Share, deliver, couple.
        sh = np.where(world_tx[..., None], shared_error(e, q[..., 2], True, "world-frame"), e[..., :2])
        ring[k % (D + 1)] = sh
        if plan.G:
            if D == 0:
                e_nb = sh[bix[:, None, None], plan.nb]
                present = plan.nb_valid
            else:
                slot = (k - plan.nb_d) % (D + 1)
                e_nb = ring[slot, bix[:, None, None], plan.nb]
                present = plan.nb_valid & (k - plan.nb_d >= 0)
            e_nb = np.where(world_rx[..., None], received_in_own_frame(e_nb, q[..., 2][..., None], True,
                                                                       "world-frame"), e_nb)
            term = paper_coupling(e[:, :, None, :2], e_nb, plan.nb_k)
            c = np.sum(np.where(present[..., None], term, 0.0), axis=2)
        else:
            c = np.zeros((B, m, 2))
        # Perturbations active at k.
        fixed = None
        push = None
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
            c = np.where(fixed[..., None], 0.0, c)
        # Laws: both, then the type selects.
        inp_u = unicycle_law(e, vr, wr, plan.ug, c)
        c_task = np.where(plan.wheel_injection[:, None, None], 0.0, c)
        w = world_to_wheels(plan.Binv, q[..., 2], omni_task_velocity(e, qdr, plan.og, c_task))
        w = np.where(plan.wheel_injection[:, None, None], w + np.concatenate([c, np.zeros((B, m, 1))], -1), w)
        if fixed is not None:
            inp_u = np.where(fixed[..., None], ftw[..., [0, 2]], inp_u)
            w = np.where(fixed[..., None], np.einsum("...ij,...j->...i", plan.Binv, ftw), w)
        if plan.limited:
            su = saturation_scale(inp_u, plan.u_lim)
            half = 0.5 * plan.u_b * inp_u[..., 1]
            wheels = np.stack([(inp_u[..., 0] + half) / plan.u_r, (inp_u[..., 0] - half) / plan.u_r], -1)
            su = np.minimum(su, saturation_scale(wheels, plan.u_wheel))
            inp_u = inp_u * su[..., None]
            w = w * saturation_scale(w, plan.o_lim)[..., None]
        tw_o = np.einsum("...ij,...j->...i", plan.Bm, w)
        tw_u = np.stack([inp_u[..., 0], np.zeros((B, m)), inp_u[..., 1]], -1)
        twist = np.where(uni3, tw_u, tw_o)
        q_new = zoh_step(q, twist, plan.ts)
        if push is not None:
            q_new[..., :2] += push * plan.ts[..., None]
        if histories:
            H["inputs"][k] = np.where(uni3, np.concatenate([inp_u, np.zeros((B, m, 1))], -1), w)
            H["twists"][k], H["coupling"][k] = twist, c
            if plan.G:
                H["received"][k] = np.where(present[..., None], e_nb_raw(sh, ring, plan, k, bix), np.nan)
        q = np.where(alive[:, None, None], q_new, q)
    p_form = np.sum(np.sqrt(sum_d2 / np.maximum(samples, 1)[:, None]), -1)
    rms = np.sqrt(sum_pe2 / np.maximum(samples, 1)[:, None])
    rts = []
    for b, ws in enumerate(plan.windows):
        out = np.full((len(ws), m), np.inf)
        for n, (k0, k1) in enumerate(ws):
            k1c = min(k1, samples[b] - 1)
            if k0 > k1c:
                out[n] = np.nan
                continue
            lo = last_out[b, n]
            out[n] = np.where(lo < 0, 0.0, np.where(lo == k1c - k0, np.inf, (lo + 1) * plan.scs[b].ts_s))
        rts.append(out)
    metrics = BatchMetrics(p_form, rms, max_pe, rts, samples, status, message)
    if not histories:
        return metrics
    return [_member_result(plan, H, b, samples[b], status[b], message[b]) for b in range(B)]


def e_nb_raw(sh, ring, plan, k, bix):
    """Neighbour values as received (before a receiver's world->body rotation), (B, m, G, 2)."""
    if plan.D == 0:
        return sh[bix[:, None, None], plan.nb]
    return ring[(k - plan.nb_d) % (plan.D + 1), bix[:, None, None], plan.nb]


def _member_result(plan, H, b, n_samples, status, message) -> Result:
    s = plan.scs[b]
    Tk = int(n_samples)
    nk = min(Tk - 1, plan.N) if status == "completed" else Tk - 1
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


__all__ = ["BatchMetrics", "simulate_batch", "rotate_inv"]
