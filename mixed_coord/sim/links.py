"""Links of the batched engine: what each robot sends, what it holds from each neighbour, its coupling term.

Work grows with the edges: neighbours are padded lists (G, slots), G the
largest degree, and delayed values come from a ring buffer of the last D + 1
shared errors, D the largest delay. Delayed values are read in one place
(:func:`deliver`): from the ring at k − d for constant delays (from the errors
themselves when there is no delay), or, with jitter or loss, as the held sample
``held_src[link, k]`` of the scenario's channel realisation (a value is copied
from the ring when a newer sample arrives, so the ring only spans the largest
delay); the stale-data policies (:func:`mixed_coord.core.step.held`) apply
there too. The coupling law is called in one place (:func:`couple`): the
registered function of each member's law, per link and axis, then summed over
the links in neighbour order.
"""

from __future__ import annotations

import numpy as np

from ..core import step
from ..core.laws import paper_coupling
from .inplace import paper_coupling_into
from .slots import uniform, uniform_bool

_NEVER = np.iinfo(np.int64).max


class Links:
    """The padded neighbour lists of every slot, (G, NS) arrays, and the delivery buffers.

    Attributes
    ----------
    G, D : int
    valid : ndarray of bool (G, NS)
        Real links (not padding).
    delay : ndarray of int (G, NS)
    gain : ndarray (2, 1, 1) or (2, G, NS)
        (k_x, k_y) per link.
    turn : bool or ndarray of bool (NS,)
        Slots that send R(θ) e and turn what they receive (body frame, world-frame sharing).
    gather_index : ndarray of int (2, G, NS)
        Flat index of each neighbour's (e_x, e_y) in a (2, NS) block.
    nb_pos : ndarray of int (G, m) or None
        Robot-major batches with one graph: position of each position's g-th neighbour.
    ring : ndarray (D + 1, 2, NS)
        The last D + 1 shared values.
    law_fns, law_masks, saturation
        The registered laws present, the slots of each (``None`` with one law) and s per slot.
    """

    def __init__(self, plan, S, E, Q):
        B, G, NS = plan.B, plan.G, S.n
        self.plan, self.G, self.D, self.NS = plan, G, plan.D, NS
        sb, si = S.b, S.i
        self.E, self.Exy, self.th = E, E[0:2], Q[2]
        self.E_own = E[0:2][:, None, :]
        nb_slot = S.sidx[sb[None, :], plan.nb[sb, si].T]  # (G, NS)
        self.valid = np.ascontiguousarray(plan.nb_valid[sb, si].T)
        self.delay = np.ascontiguousarray(plan.nb_delay[sb, si].T)
        kx, ky = plan.nb_kx[sb, si].T, plan.nb_ky[sb, si].T
        if plan.all_valid and np.all(kx == kx.flat[0]) and np.all(ky == ky.flat[0]):
            self.gain = np.array([kx.flat[0], ky.flat[0]])[:, None, None]
        else:
            self.gain = np.ascontiguousarray(np.stack([kx, ky]))
        self.turn = uniform_bool(S.of(plan.world[:, None] & plan.body))
        self.gather_index = np.arange(2)[:, None, None] * NS + nb_slot[None]
        self.nb_held = np.empty((2, G, NS))
        self.law_bufs = (np.empty((2, G, NS)), np.empty((2, G, NS)), np.empty((2, 1, NS)))
        self.nb_pos = None
        if S.robot_major and np.all(plan.nb == plan.nb[:1]) and np.all(plan.nb_valid == plan.nb_valid[:1]):
            self.nb_pos = S.pos[plan.nb[0][S.pos_robot].T]  # (G, m)
        self.nb_held_rm = self.nb_held.reshape(2, G, plan.m, B) if self.nb_pos is not None else None
        law_s = plan.law_id[sb]
        self.law_fns = plan.law_fns
        self.law_masks = (
            None if len(self.law_fns) == 1 else [(law_s == n)[None, None, :] for n in range(len(self.law_fns))]
        )
        sat = uniform(plan.saturation)
        self.saturation = sat if np.ndim(sat) == 0 else plan.saturation[sb][None, None, :]
        self.d0 = int(self.delay[self.valid][0]) if plan.uniform_delay else None
        self.random = plan.random_channels
        self.direct = self.D == 0 and not self.random and self.turn is False  # deliveries read E itself
        self.ring = np.zeros((self.D + 1, 2, NS))
        self.ring_flat = self.ring.reshape(-1)
        if self.random:
            self.src_by_step = np.ascontiguousarray(plan.held_src[sb, si].transpose(2, 1, 0))  # (N, G, NS)
            self.held_src = np.full((G, NS), -1, dtype=np.int32)
            self.held_val = np.zeros((2, G, NS))
        ages = plan.max_age
        self.max_age = np.where(ages < 0, _NEVER, ages)[sb][None, :] if (ages >= 0).any() else None
        self.predict_turn = None
        if plan.predict_turn is not None:
            self.predict_turn = plan.predict_turn[sb, si].T
            self.ref_of_slot = plan.ref_id[sb][None, :]
            self.nb_robot = plan.nb[sb, si].T
        self.mask_free = plan.all_valid and not self.random and self.max_age is None

    def gather(self, block):
        """Each slot's neighbours' values (2, G, NS) of a (2, NS) block, into ``nb_held`` (robot-major batches
        whose members share one graph: whole blocks of B slots)."""
        if self.nb_pos is not None:
            np.take(block.reshape(2, -1, self.plan.B), self.nb_pos, axis=1, out=self.nb_held_rm, mode="clip")
            return self.nb_held
        return np.take(block.reshape(-1), self.gather_index, out=self.nb_held, mode="clip")

    def reset(self, slots) -> None:
        """Zero the buffers of stopped members' slots (their values are never read again; keep them finite)."""
        self.ring[:, :, slots] = 0.0
        if self.random:
            self.held_val[:, :, slots] = 0.0


def deliver(L: Links, k: int):
    """Share sample k's errors and deliver: the values (2, G, NS) each slot holds from its neighbours at k
    (as sent, after the stale policy) and where one is present (``L.valid`` itself where every link is)."""
    if L.turn is False:
        shared = L.Exy
    else:
        shared = np.stack(step.shared(L.turn, L.E[0], L.E[1], L.th))
    present = L.valid
    src_k = None
    D1 = L.D + 1
    if L.random:  # held sample per link from the channel realisation
        L.ring[k % D1] = shared
        s_now = L.src_by_step[k]
        new = s_now != L.held_src
        if new.any():
            got = np.take(L.ring_flat, (s_now % D1) * (2 * L.NS) + L.gather_index, mode="clip")
            L.held_val = np.where(new, got, L.held_val)
            L.held_src = s_now
        held = L.held_val
        present = L.valid & (s_now >= 0)
        src_k = s_now
    elif L.direct:
        held = L.gather(L.Exy)
    elif L.d0 is not None:
        L.ring[k % D1] = shared
        if k >= L.d0:
            held = L.gather(L.ring[(k - L.d0) % D1])
        else:
            held = L.nb_held
            present = np.zeros_like(L.valid)
        src_k = k - L.d0
    else:
        L.ring[k % D1] = shared
        held = np.take(L.ring_flat, ((k - L.delay) % D1) * (2 * L.NS) + L.gather_index, mode="clip")
        present = L.valid & (k >= L.delay)
        src_k = k - L.delay
    if src_k is not None and L.max_age is not None:  # drop-after-age
        present = present & step.held("drop-after-age", k - src_k, L.max_age, None, None)[2]
    if src_k is not None and L.predict_turn is not None:  # predict: turn body-frame values with θ_r,j
        turn = L.predict_turn & present & (src_k != k)
        if turn.any():
            ks = np.broadcast_to(np.maximum(src_k, 0), L.nb_robot.shape)
            th_r = L.plan.ref_headings
            dth = th_r[L.ref_of_slot, k, L.nb_robot] - th_r[L.ref_of_slot, ks, L.nb_robot]
            vx, vy, _ = step.held("predict", k - src_k, None, held[0], held[1], dth)
            held = np.stack([np.where(turn, vx, held[0]), np.where(turn, vy, held[1])])
    return held, present


def couple(L: Links, held, present, C) -> None:
    """C <- Σ_links law(e, ê, k, s) per axis (:func:`mixed_coord.core.step.coupling` over the padded links), the
    held values first turned into the receiver's frame (:func:`mixed_coord.core.step.received`)."""
    if L.turn is not False:
        held = np.stack(step.received(L.turn, held[0], held[1], L.th))
    if present is not L.valid and not present.any():
        C[:] = 0.0
        return
    e, k, sat = L.E_own, L.gain, L.saturation
    if L.law_masks is None:
        fn = L.law_fns[0]
        t = paper_coupling_into(e, held, k, *L.law_bufs) if fn is paper_coupling else fn(e, held, k, sat)
    else:
        t = None
        for fn, mask in zip(L.law_fns, L.law_masks):
            tn = fn(e, held, k, sat)
            t = tn if t is None else np.where(mask, tn, t)
    if not (L.mask_free and present is L.valid):
        t = np.where(present, t, 0.0)
    # Σ over links in neighbour order: a reduction over a non-innermost axis adds whole rows in order, left to
    # right, as the core's step.coupling sums its neighbours.
    np.add.reduce(t, axis=1, out=C)
