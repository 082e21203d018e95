"""The batched engine's state: every buffer of a run, allocated once, with the names the phases use.

Arrays hold one column per slot (:mod:`mixed_coord.sim.slots`) and one row per
component, so one ufunc call covers several components. Time runs in chunks
of ``chunk`` samples: the references of a chunk are laid out per slot when it
starts, the poses and errors of its samples are kept, and the metrics and the
divergence test of the whole chunk run when it ends
(:mod:`mixed_coord.sim.chunks`).
"""

from __future__ import annotations

import numpy as np

from ..core.models.base import WORK_ROWS, Rows
from .inplace import ErrorBuffers, ZohBuffers
from .links import Links
from .slots import Slots, uniform

#: bytes of the per-chunk arrays (references, poses, errors, metric terms): they stay in cache
CHUNK_BYTES = 6e6
#: float64 words per sample that a chunk's formation metric touches per (pair, member): the two ends' x and y,
#: their differences, the distance, its error and the term
PAIR_WORDS = 8
#: reference rows laid out per slot: pose (x_r, y_r, θ_r), then the law's ref = (v_r, ω_r, ẋ_r, ẏ_r, θ̇_r)
REF_ROWS = 8


class GroupState:
    """What the control phase reads and keeps for one model group (views into the state's arrays).

    Attributes
    ----------
    group : ModelGroup
    e : tuple of 3 arrays
        The group's errors (e_x, e_y, e_θ).
    c : tuple of 2 arrays
        Its coupling terms.
    th : ndarray
        Its headings.
    h : float or ndarray
        Its sampling times.
    prev : tuple of arrays
        The input each slot applied at the previous sample (a stateful model's limit reads it).
    """

    def __init__(self, group, E, C, Q, U, ref, h):
        sl = group.sl
        self.group, self.model, self.sl = group, group.model, sl
        self.e = (E[0, sl], E[1, sl], E[2, sl])
        self.c = (C[0, sl], C[1, sl])
        self.th = Q[2, sl]
        self.h = h if np.ndim(h) == 0 else h[sl]
        self.h_slots = [float(x) for x in np.broadcast_to(self.h, (group.n,))] if group.per_slot else None
        self.prev = group.initial_input()
        if not group.per_slot:
            # the law's rows, two sets used in turn (``prev`` is the other one), scratch, the group's twist
            # columns, as Rows; its reference rows (v_r, ω_r, ẋ_r, ẏ_r, θ̇_r) per sample of a chunk as Rows
            # made on first use (:meth:`refs_of`), then used again by every later chunk
            self.out = [Rows(np.empty((group.input_size, group.n))) for _ in range(2)]
            self.turn = 0
            self.work = Rows(np.empty((WORK_ROWS, group.n)))
            self.U = Rows(U[:, sl])
            self.ref = ref
            self.refs = [None] * len(ref)

    def refs_of(self, j: int) -> Rows:
        """The group's reference rows at sample j of the chunk."""
        r = self.refs[j]
        if r is None:
            r = self.refs[j] = Rows(self.ref[j, 3:8, self.sl])
        return r


class State:
    """Everything one run of the batched engine reads and writes.

    Attributes
    ----------
    plan, slots, histories
    NS : int
        Number of slots.
    h, h2 : float or ndarray (NS,)
        Sampling time per slot (a float where uniform) and its half.
    pose : ndarray (3, NS)
        Rows x, y, θ (world frame); ``x``, ``y``, ``th`` are its rows.
    error : ndarray (3, NS)
        Rows e_x, e_y, e_θ in each robot's own frame.
    coupling : ndarray (2, NS)
        (c_x, c_y).
    twist : ndarray (3, NS)
        Body twist rows (u, s, r) held over the sample.
    inputs : ndarray (input_size, NS) or None
        Applied inputs (kept for histories only).
    groups : list of GroupState
    links : Links or None
        Neighbour lists, delay ring and law of the coupling (None without links).
    chunk : int
        Samples per chunk.
    ref : ndarray (chunk, 8, NS)
        The chunk's reference rows per slot.
    ref_pose : list of ndarray (3, NS)
        Rows (x_r, y_r, θ_r) of ``ref`` per sample of the chunk (views made once).
    pose_hist : ndarray (chunk, 3, NS)
        Poses of the chunk's samples (``pose_rows``: per sample).
    eth_numeric : list of bool
        Per sample of the chunk: every e_θ is a number (not NaN).
    error_hist : ndarray (chunk, 3, NS) or None
        Errors of the chunk's samples (histories only).
    """

    def __init__(self, plan, histories: bool):
        self.plan, self.histories = plan, histories
        S = self.slots = Slots(plan)
        NS = self.NS = S.n
        self.h = uniform(S.of_member(plan.ts))
        self.h2 = 0.5 * self.h
        q0 = plan.initial_states().reshape(plan.B * plan.m, 3)
        self.pose = np.ascontiguousarray(q0[S.bm].T)
        self.x, self.y, self.th = self.pose
        self.error = np.zeros((3, NS))
        self.coupling = np.zeros((2, NS))
        self.twist = np.zeros((3, NS))
        self.inputs = np.zeros((plan.input_size, NS)) if histories else None
        self.error_bufs = ErrorBuffers(NS, S.n_body)
        self.zoh_bufs = ZohBuffers(NS)
        self.links = Links(plan, S, self.error, self.pose) if plan.G else None
        # chunks of samples
        T = plan.N + 1
        per_step = 8 * (REF_ROWS * NS + 7 * NS + PAIR_WORDS * len(plan.pairs) * plan.B)
        self.chunk = int(max(1, min(T, CHUNK_BYTES // max(per_step, 1))))
        self.ref = np.empty((self.chunk, REF_ROWS, NS))
        self.groups = [
            GroupState(g, self.error, self.coupling, self.pose, self.twist, self.ref, self.h) for g in S.groups
        ]
        self.ref_pose = [self.ref[j, 0:3] for j in range(self.chunk)]
        self.pose_hist = np.empty((self.chunk, 3, NS))
        self.pose_rows = list(self.pose_hist)
        self.eth_numeric = [True] * self.chunk
        self.error_hist = np.empty((self.chunk, 3, NS)) if histories else None
        self.ref_k0 = 0
        # perturbations: per slot of (b, i)
        self.perturbed_steps = plan.perturbed_steps.tolist()
        if histories:
            B, m, N = plan.B, plan.m, plan.N
            self.H = {
                "q": np.full((T, B, m, 3), np.nan),
                "e": np.full((T, B, m, 3), np.nan),
                "q_ref": np.full((T, B, m, 3), np.nan),
                "inputs": np.zeros((N, B, m, plan.input_size)),
                "twists": np.zeros((N, B, m, 3)),
                "coupling": np.zeros((N, B, m, 2)),
                "received": np.full((N, B, m, max(plan.G, 1), 2), np.nan),
            }
        self.sums = None  # chunks.MetricSums, set by the engine
