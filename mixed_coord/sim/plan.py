"""The plan of a batch: every per-member array the batched engine and the compiled kernel read.

A :class:`Plan` is built once from B scenarios (same m robots and N steps;
validation happened when each scenario was loaded) and is read-only
afterwards. It knows no robot model by name: robots are described by their
model objects (``plan.scs[b].models[i]``), their frame (``body``) and their law
gains; the batched engine groups them by model class
(:mod:`mixed_coord.sim.slots`), the compiled kernel refuses the models it does
not transcribe (:mod:`mixed_coord.sim.kernel`).

Members that are the same Scenario object are prepared once and copied by
index (a study or a benchmark often repeats one object).
"""

from __future__ import annotations

import numpy as np

from ..core.laws import COUPLINGS
from ..core.metrics import settle_windows


class Plan:
    """Arrays of a batch of B scenarios with m robots and N steps, built once.

    Padded neighbour lists have G = the largest in-degree entries per robot
    (Gp = max(G, 1) in the arrays); padded perturbation lists have P_n = the
    largest number of perturbations per member (at least 1 in the arrays).

    Attributes
    ----------
    scs : list of Scenario
    B, m, N : int
        Members, robots, steps (T = N + 1 samples).
    unique : list of int
        The first member of every distinct Scenario object.
    rep : ndarray of int, (B,)
        The first member that is the same Scenario object as each member.
    laws : list of str
        The coupling laws present, sorted; ``law_fns`` their registered functions.
    law_id : ndarray of int, (B,)
        Each member's law as an index into ``laws``.
    saturation : ndarray, (B,)
        ``coupling.saturation_m`` of every member.
    pairs : ndarray of int, (P, 2)
        Robot pairs P_T^form sums over (the same for every member).
    body : ndarray of bool, (B, m)
        Robots whose error is in their body frame (non-holonomic models).
    ts : ndarray, (B,)
        Sampling time of every member (s).
    gains : ndarray, (B, m, 3)
        Each robot's law gains (k_x, k_y, k_θ) (``Scenario.law_gains``).
    world : ndarray of bool, (B,)
        Members sharing in the world frame (``coupling.sharing: world-frame``).
    wheel : ndarray of bool, (B,)
        Members whose omni robots add the coupling term to the wheels.
    input_size : int
        Width of the ``inputs`` histories: the largest model input, at least 3.
    G, D : int
        Largest in-degree; largest delay in samples (the delay ring spans D + 1 samples).
    nb, nb_link : ndarray of int, (B, m, Gp)
        Neighbour robot and topology link of every padded entry (-1: padding; ``nb`` is then the robot itself).
    nb_kx, nb_ky : ndarray, (B, m, Gp)
        Link gains.
    nb_delay : ndarray of int, (B, m, Gp)
        Constant link delays in samples.
    nb_valid : ndarray of bool, (B, m, Gp)
        Entries that are real links.
    uniform_delay, all_valid : bool
        Every real link has the same delay; no entry is padding.
    random_channels : bool
        Some member has jitter or loss: deliveries follow ``held_src``.
    held_src : ndarray of int32, (B, m, Gp, N), or None
        The sample each padded link holds at every step (-1: nothing yet), from the
        scenario's channel realisation (constant-delay members: k - d).
    max_age : ndarray of int, (B,)
        ``drop-after-age`` members' largest age in samples, -1 for the other policies.
    predict : ndarray of bool, (B,)
        Members under the ``predict`` stale policy.
    predict_turn : ndarray of bool, (B, m, Gp), or None
        Links whose held values ``predict`` turns (body-frame values shared as measured).
    ref_headings : ndarray, (R, T, m), or None
        Reference headings θ_r of every reference, where ``predict`` turns values.
    n_perturb : int
        P_n, the largest number of perturbations of a member.
    p_robot, p_start, p_stop : ndarray of int, (B, max(P_n, 1))
    p_drive : ndarray of bool, (B, max(P_n, 1))
        Drive-away (True) or push.
    p_twist : ndarray, (B, max(P_n, 1), 3)
        A drive-away's body twist (u, s, r).
    p_push : ndarray, (B, max(P_n, 1), 2)
        A push's world velocity.
    perturbed_steps : ndarray of bool, (N + 1,)
        Steps at which some perturbation is active.
    windows : list of list of (int, int)
        Each member's settling windows (:func:`~mixed_coord.core.metrics.settle_windows`).
    max_error : ndarray, (B,)
        ``safety.max_error_m``.
    ref_id : ndarray of int, (B,)
        Each member's reference as an index into ``ref_owner`` (members with equal path, formation,
        types, heading mode and Ts share one).
    ref_owner : list of int
        The member whose ``reference`` each of the R references is.
    R : int
    """

    def __init__(self, scs):
        scs = list(scs)
        self.scs = scs
        B, m, N = len(scs), scs[0].m, scs[0].steps
        if any(s.m != m or s.steps != N for s in scs):
            raise ValueError("every member of a batch must have the same number of robots and steps")
        self.B, self.m, self.N = B, m, N
        first: dict = {}
        rep = np.array([first.setdefault(id(s), b) for b, s in enumerate(scs)], dtype=np.int64)
        uniq = sorted(first.values())
        self.unique, self.rep = uniq, rep
        copy = len(uniq) < B

        def spread(*arrays):
            if copy:
                for a in arrays:
                    a[:] = a[rep]

        self.pairs = scs[0].metric_pairs
        if any(not np.array_equal(scs[b].metric_pairs, self.pairs) for b in uniq):
            raise ValueError("every member of a batch must sum P_T^form over the same pairs")
        laws = [s.coupling_law for s in scs]
        self.laws = sorted(set(laws))
        self.law_fns = [COUPLINGS.get(law) for law in self.laws]
        self.law_id = np.array([self.laws.index(x) for x in laws], dtype=np.int64)
        self.saturation = np.array([s.coupling_saturation_m for s in scs], float)
        self.ts = np.array([s.ts_s for s in scs], float)
        self.world = np.array([s.sharing == "world-frame" for s in scs])
        self.wheel = np.array([s.omni_injection == "wheel" for s in scs])
        self.max_error = np.array([s.max_error_m for s in scs], float)
        self.body = np.zeros((B, m), dtype=bool)
        self.gains = np.zeros((B, m, 3))
        for b in uniq:
            s = scs[b]
            self.body[b] = s.body_frame
            self.gains[b] = [s.law_gains(i) for i in range(m)]
        spread(self.body, self.gains)
        self.input_size = max([3] + [mo.input_size for b in uniq for mo in scs[b].models])
        self._neighbours(scs, uniq, spread)
        self._channels(scs)
        self._perturbations(scs, uniq, rep, spread)
        self._references(scs, uniq, rep)

    def _neighbours(self, scs, uniq, spread) -> None:
        B, m = self.B, self.m
        nbs = {b: [scs[b].topology.neighbours(i) for i in range(m)] for b in uniq}
        G = max([len(n) for row in nbs.values() for n in row] + [0])
        self.G = G
        Gp = max(G, 1)
        self.nb = np.tile(np.arange(m)[None, :, None], (B, 1, Gp))
        self.nb_kx = np.zeros((B, m, Gp))
        self.nb_ky = np.zeros((B, m, Gp))
        self.nb_delay = np.zeros((B, m, Gp), dtype=np.int64)
        self.nb_valid = np.zeros((B, m, Gp), dtype=bool)
        self.nb_link = np.full((B, m, Gp), -1, dtype=np.int64)
        for b in uniq:
            s = scs[b]
            topo = s.topology
            for i in range(m):
                for g, j in enumerate(nbs[b][i]):
                    li = topo.link_index(i, j)
                    self.nb[b, i, g] = j
                    self.nb_kx[b, i, g], self.nb_ky[b, i, g] = topo.gains[li]
                    self.nb_delay[b, i, g] = s.link_delay_steps[li]
                    self.nb_valid[b, i, g] = True
                    self.nb_link[b, i, g] = li
        spread(self.nb, self.nb_kx, self.nb_ky, self.nb_delay, self.nb_valid, self.nb_link)
        self.D = int(self.nb_delay.max()) if G else 0
        real = self.nb_delay[self.nb_valid]
        self.uniform_delay = bool(G) and bool(np.all(real == real[0]))
        self.all_valid = bool(self.nb_valid.all())

    def _channels(self, scs) -> None:
        """Held samples of random channels; the stale-data policies."""
        B, m, N, G = self.B, self.m, self.N, self.G
        self.random_channels = bool(G) and any(s.channels.random for s in scs)
        self.held_src = None
        if self.random_channels:
            self.held_src = np.full((B, m, max(G, 1), N), -1, dtype=np.int32)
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
                        d = self.nb_delay[b, i, g]
                        self.held_src[b, i, g] = real.src[li] if real is not None else np.where(kk >= d, kk - d, -1)
        self.max_age = np.array(
            [s.channels.max_age_samples if s.channels.stale_policy == "drop-after-age" else -1 for s in scs],
            dtype=np.int64,
        )
        self.predict = np.array([s.channels.stale_policy == "predict" for s in scs])
        self.predict_turn = None
        if G and self.predict.any():
            as_measured = ~self.world
            sender_body = np.take_along_axis(self.body, self.nb.reshape(B, -1), 1).reshape(self.nb.shape)
            turn = (self.predict & as_measured)[:, None, None] & sender_body & self.nb_valid
            self.predict_turn = turn if turn.any() else None

    def _perturbations(self, scs, uniq, rep, spread) -> None:
        B, N = self.B, self.N
        P = max(len(s.perturbations) for s in scs)
        self.n_perturb = P
        shape = (B, max(P, 1))
        self.p_robot, self.p_start = np.zeros(shape, np.int64), np.zeros(shape, np.int64)
        self.p_stop, self.p_drive = np.zeros(shape, np.int64), np.zeros(shape, bool)
        self.p_twist, self.p_push = np.zeros(shape + (3,)), np.zeros(shape + (2,))
        self.perturbed_steps = np.zeros(N + 1, dtype=bool)
        for b in uniq:
            for n, p in enumerate(scs[b].perturbations):
                self.p_robot[b, n], self.p_start[b, n], self.p_stop[b, n] = p.robot, p.start_step, p.stop_step
                self.p_drive[b, n] = p.kind == "drive-away"
                self.p_twist[b, n], self.p_push[b, n] = p.twist, p.velocity_mps
                self.perturbed_steps[p.start_step : p.stop_step] = True
        spread(self.p_robot, self.p_start, self.p_stop, self.p_drive, self.p_twist, self.p_push)
        wins = {b: settle_windows(scs[b].perturbations, N) for b in uniq}
        self.windows = [wins[r] for r in rep]

    def _references(self, scs, uniq, rep) -> None:
        keys: dict = {}
        ref_id = np.zeros(self.B, dtype=np.int64)
        self.ref_owner = []
        for b in uniq:
            s = scs[b]
            key = (s.path, s.formation, s.types, s.omni_heading, s.ts_s)
            if key not in keys:
                keys[key] = len(keys)
                self.ref_owner.append(b)
            ref_id[b] = keys[key]
        self.ref_id = ref_id[rep]
        self.R = len(keys)
        self.ref_headings = None
        if self.predict_turn is not None:
            self.ref_headings = np.stack([scs[b].reference.q_ref[:, :, 2] for b in self.ref_owner])

    def references(self):
        """The R FleetReference objects, in ``ref_id`` order."""
        return [self.scs[b].reference for b in self.ref_owner]

    def initial_states(self):
        """(B, m, 3) initial poses, each distinct scenario's computed once."""
        q0 = {b: self.scs[b].initial_state() for b in self.unique}
        return np.stack([q0[b] for b in self.rep])
