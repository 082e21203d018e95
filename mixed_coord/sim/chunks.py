"""Chunks of samples: the references laid out per slot, then the metrics and divergence test of a chunk at once.

References that members share are computed once (:class:`~mixed_coord.sim.plan.Plan`'s
``ref_owner``) and laid out per slot for a chunk of samples when it starts
(:func:`load_references`). The phases keep each sample's pose; when
the chunk ends, :func:`close_chunk` computes the metric terms of all its samples
(|p_ref − p|², the pair-distance errors δ², the settling band), sums them in
sample order (the same sums, bit for bit, as one sample at a time) and runs the
reference engine's divergence test (first robot, non-finite first). A member
that diverged at sample k counts samples up to k; its later samples in the
chunk are not counted, and its state is reset to finite values (members are
independent, so the others never read it).
"""

from __future__ import annotations

import numpy as np

from ..core.metrics import SETTLE_TOLERANCE_M
from .inplace import ErrorBuffers, measure_into
from .metrics import divergence_message, finish_metrics, settle_threshold


def load_references(st, k0: int) -> int:
    """Lay out the references of samples k0 .. k0 + n − 1 per slot into ``st.ref`` (and the pair distances of
    the references into ``st.sums.ref_dist``); returns n."""
    plan = st.plan
    T = plan.N + 1
    k1 = min(T, k0 + st.chunk)
    n = k1 - k0
    sl = slice(k0, k1)
    refs = plan.references()
    src = np.stack(
        [
            np.stack(
                [
                    r.q_ref[sl, :, 0],
                    r.q_ref[sl, :, 1],
                    r.q_ref[sl, :, 2],
                    r.v_ref[sl],
                    r.omega_ref[sl],
                    r.qdot_ref[sl, :, 0],
                    r.qdot_ref[sl, :, 1],
                    r.qdot_ref[sl, :, 2],
                ],
                1,
            )
            for r in refs
        ],
        2,
    )  # (n, 8, R, m)
    np.take(src.reshape(n, -1), st.sums.ref_index, axis=1, out=st.ref[:n], mode="clip")
    ms = st.sums
    if ms.P:
        pa, pb = plan.pairs[:, 0], plan.pairs[:, 1]
        drx = src[:, 0][..., pa] - src[:, 0][..., pb]
        dry = src[:, 1][..., pa] - src[:, 1][..., pb]
        ms.ref_dist = np.take(np.sqrt(drx * drx + dry * dry).reshape(n, -1), ms.ref_dist_index, axis=1, mode="clip")
    return n


class MetricSums:
    """The metrics accumulated so far, per slot and per (pair, member).

    Attributes
    ----------
    sums : ndarray (NS + P B,)
        Σ_k |p_ref − p|² per slot, then Σ_k δ² per pair and member (pair-major).
    max_pe2 : ndarray (NS,)
        Largest |p_ref − p|² per slot.
    last_out : ndarray of int (n_windows, NS)
        1 + the last step inside each settling window with |p_ref − p| > 5 cm (0: none).
    alive : ndarray of bool (B,)
    samples : ndarray of int (B,)
        Samples counted.
    status, message : list of str
    """

    def __init__(self, st):
        plan, S = st.plan, st.slots
        B, m, NS = plan.B, plan.m, S.n
        T = plan.N + 1
        self.NS = NS
        comp = np.arange(8)[:, None]
        self.ref_index = comp * (plan.R * m) + (plan.ref_id[S.b] * m + S.i)[None, :]  # (8, NS) into (8, R, m)
        P = self.P = len(plan.pairs)
        bb, pp = np.tile(np.arange(B), P), np.repeat(np.arange(P), B)
        pair_a, pair_b = S.sidx[bb, plan.pairs[pp, 0]], S.sidx[bb, plan.pairs[pp, 1]]  # (P B,) slots
        self.pair_index = np.concatenate([pair_a, NS + pair_a, pair_b, NS + pair_b])  # x, y of both ends
        self.ref_dist_index = plan.ref_id[bb] * P + pp  # into (R, P)
        self.column_member = np.concatenate([S.b, bb])
        self.sums = np.zeros(NS + P * B)
        self.max_pe2 = np.zeros(NS)
        self.max_err = S.of_member(plan.max_error)
        self.max_e2 = float(np.square(np.min(self.max_err)) * 0.999999) if NS else np.inf
        self.settle = settle_threshold(SETTLE_TOLERANCE_M)
        self.alive = np.ones(B, dtype=bool)
        self.samples = np.zeros(B, dtype=np.int64)
        self.status, self.message = ["completed"] * B, [""] * B
        # settling windows per slot
        nw = self.nw = max([len(w) for w in plan.windows] + [0])
        self.w_k0 = np.full((B, max(nw, 1)), T + 1, dtype=np.int64)
        self.w_k1 = np.full((B, max(nw, 1)), -1, dtype=np.int64)
        self.in_window = np.zeros(T, dtype=bool)
        for b, ws in enumerate(plan.windows):
            for n, (a, z) in enumerate(ws):
                self.w_k0[b, n], self.w_k1[b, n] = a, z
                self.in_window[max(a, 0) : max(z + 1, 0)] = True
        self.wk0_slot = [self.w_k0[S.b, n] for n in range(nw)]
        self.wk1_slot = [self.w_k1[S.b, n] for n in range(nw)]
        self.last_out = np.zeros((max(nw, 1), NS), dtype=np.int64)
        self.ref_dist = None


def close_chunk(st, k0: int, n: int) -> bool:
    """Metrics and divergence of the chunk's n samples k0 .. k0 + n − 1; False when no member is left."""
    ms, S = st.sums, st.slots
    NS = ms.NS
    q, ref = st.pose_hist[:n], st.ref[:n]
    terms = np.empty((n, ms.sums.size))
    pe2 = terms[:, :NS]
    dx = ref[:, 0] - q[:, 0]
    dy = ref[:, 1] - q[:, 1]
    np.multiply(dx, dx, out=pe2)
    np.add(pe2, dy * dy, out=pe2)  # |p_ref − p|²
    if ms.P:
        ends = np.take(st.pose_hist[:n].reshape(n, -1), ms.pair_index, axis=1, mode="clip").reshape(n, 2, 2, -1)
        d = np.subtract(ends[:, 0], ends[:, 1], out=ends[:, 0])  # (x_a − x_b, y_a − y_b)
        np.multiply(d, d, out=d)
        dist = np.sqrt(d[:, 0] + d[:, 1])
        dl = np.subtract(ms.ref_dist[:n], dist, out=dist)
        np.multiply(dl, dl, out=terms[:, NS:])  # δ² per pair and member
    # Divergence: the reference engine's test. |p_ref − p|² well below max² with finite headings and no NaN e_θ
    # is conclusive (|e| = |p_ref − p| up to rounding); otherwise the exact test, sample by sample.
    last_row = None
    if not (np.maximum.reduce(pe2, axis=None) < ms.max_e2 and np.isfinite(q[:, 2]).all() and all(st.eth_numeric[:n])):
        last_row = _diverged(st, k0, n, q, _chunk_errors(st, n))
    elif not ms.alive.all():
        last_row = np.where(ms.alive, n - 1, -1)
    if last_row is not None:
        live = np.arange(n)[:, None] <= last_row[ms.column_member][None, :]
        np.copyto(terms, 0.0, where=~live)
        ms.samples += last_row + 1
    else:
        ms.samples += n
    # Σ in sample order: the same additions as one sample at a time
    sums = ms.sums
    for r in range(n):
        np.add(sums, terms[r], out=sums)
    np.maximum(ms.max_pe2, np.maximum.reduce(pe2, axis=0), out=ms.max_pe2)
    if ms.nw and ms.in_window[k0 : k0 + n].any():
        outside = pe2 > ms.settle
        kk = np.arange(k0, k0 + n)[:, None]
        for w in range(ms.nw):
            inside = (ms.wk0_slot[w] <= kk) & (kk <= ms.wk1_slot[w]) & outside
            if inside.any():
                np.maximum(ms.last_out[w], np.max(np.where(inside, kk + 1, 0), axis=0), out=ms.last_out[w])
    if st.histories:
        H, sidx = st.H, S.sidx
        H["q"][k0 : k0 + n] = q[:, :, sidx].transpose(0, 2, 3, 1)
        H["e"][k0 : k0 + n] = st.error_hist[:n][:, :, sidx].transpose(0, 2, 3, 1)
        H["q_ref"][k0 : k0 + n] = ref[:, 0:3][:, :, sidx].transpose(0, 2, 3, 1)
    if not ms.alive.all():
        _reset(st, n)
    return bool(ms.alive.any())


def _chunk_errors(st, n: int):
    """The errors of the chunk's n samples (n, 3, NS): kept for histories, else measured again from the kept
    poses (the same operations on the same numbers: the same bits)."""
    if st.error_hist is not None:
        return st.error_hist[:n]
    e = np.empty((n, 3, st.NS))
    buf = ErrorBuffers(st.NS, st.slots.n_body)
    for j in range(n):
        measure_into(e[j], st.ref_pose[j], st.pose_hist[j], st.slots.n_body, buf)
    return e


def _diverged(st, k0, n, q, e):
    """The exact divergence test of the chunk; None if no member diverged, else each member's last counted row
    (n − 1 for members going on, −1 for members stopped before the chunk)."""
    ms, plan, S = st.sums, st.plan, st.slots
    dist = np.hypot(e[:, 0], e[:, 1])
    bad = ~(dist <= ms.max_err) | np.isnan(e[:, 2]) | ~np.isfinite(q[:, 2])
    bad_bm = bad[:, S.sidx]  # (n, B, m)
    hit = bad_bm.any(-1) & ms.alive[None, :]
    newly = hit.any(0)
    if ms.alive.all() and not newly.any():
        return None
    last_row = np.where(ms.alive, n - 1, -1)
    for b in np.nonzero(newly)[0]:
        r = int(np.argmax(hit[:, b]))
        i = int(np.argmax(bad_bm[r, b]))
        s = S.sidx[b, i]
        fin = bool(np.isfinite([q[r, 0, s], q[r, 1, s], q[r, 2, s], e[r, 0, s], e[r, 1, s], e[r, 2, s]]).all())
        ms.status[b] = "diverged"
        ms.message[b] = divergence_message(i, k0 + r, plan.scs[b].ts_s, fin, float(dist[r, s]), plan.max_error[b])
        last_row[b] = r
    ms.alive &= ~newly
    return last_row


def _reset(st, n: int) -> None:
    """Stopped members' slots back to finite values (their reference pose, no held values, no previous input)."""
    dead = ~st.sums.alive[st.slots.b]
    st.pose[:, dead] = st.ref[n - 1, 0:3][:, dead]
    if st.links is not None:
        st.links.reset(dead)
    for gs in st.groups:
        d = dead[gs.sl]
        if d.any():
            init = gs.group.initial_input()
            if gs.group.per_slot:
                gs.prev = [a if dd else p for a, p, dd in zip(init, gs.prev, d.tolist())]
            else:
                gs.prev = tuple(np.where(d, a, p) for a, p in zip(init, gs.prev))


def finish(st):
    """BatchMetrics of the run."""
    ms, plan, S = st.sums, st.plan, st.slots
    B, P, NS, sidx = plan.B, ms.P, ms.NS, S.sidx
    sum_pe2 = ms.sums[:NS][sidx]
    sum_d2 = np.ascontiguousarray(ms.sums[NS:].reshape(P, B).T)  # (B, P)
    last_out = np.full((B, max(ms.nw, 1), plan.m), -1, dtype=np.int64)
    for w in range(ms.nw):
        lk = ms.last_out[w][sidx]
        last_out[:, w] = np.where(lk > 0, lk - 1 - ms.w_k0[:, w : w + 1], -1)
    return finish_metrics(plan, sum_d2, sum_pe2, ms.max_pe2[sidx], ms.samples, last_out, ms.status, ms.message)
