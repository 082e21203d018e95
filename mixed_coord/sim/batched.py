"""The batched engine: B scenarios x m robots advanced together as arrays.

It implements the reference engine's semantics (mixed types, as-measured and
world-frame sharing, both omni injections, per-link delays, jitter and loss,
stale-data policies, perturbations, saturation, divergence) for every member
at once. Every (member, robot) is a slot of flat arrays, sorted by type
(unicycles first), then robot, then member: each law runs on its own
contiguous slice of robots (nothing is computed twice and selected), and
where all members share their types a robot's slots form one block of B, so
neighbour values and pair distances are gathered block by block. State,
errors and twists are stacked component rows (x, y, θ), so one ufunc call
covers several components; every buffer is allocated once and written with
``out=``.

Work grows with the edges: neighbours are padded lists (G, slots), G the
largest degree, and delayed values come from a ring buffer of the last
D + 1 shared errors, D the largest delay. With ``histories=False`` only the
metrics are accumulated as the run goes (memory O(B m (G + D))).

The core's error, law and step functions are transcribed in the same order
of operations (cos θ and sin θ once per step, an exact mod-free angle wrap,
sinc without its zero fix-up unless needed), as the compiled kernel is; the
tests assert equality with the reference engine. Tests that only decide a
branch use exact equivalents instead of the square root: |p_ref − p| > 5 cm
is |p_ref − p|² > v with v the largest double whose square root is ≤ 5 cm,
and the divergence test runs ``hypot`` only when some |e|² comes within
1e-6 of max². The coupling law is called in one place (``_couple``: the
registry's function of each member's law) and delayed values are read in one
place (the ``# Deliver`` block): from the ring buffer at k − d for constant
delays (from the errors themselves when there is no delay), or, with jitter
or loss, as the held sample ``src[link, k]`` of the scenario's channel
realisation (a value is copied from the ring when a newer sample arrives, so
the ring only spans the largest delay); the stale-data policies
(drop-after-age, predict) apply there too.

Members must share m and N; anything numeric may differ (gains, Ts, delays,
model parameters, offsets, perturbations, references). References that
members share are computed once, then laid out per slot in time chunks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.geometry import wrap_angle
from ..core.laws import COUPLINGS, paper_coupling
from ..core.memory import check_batch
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
        # Members that are the same Scenario object share the per-member loops below (then copied by index).
        first: dict = {}
        rep = np.array([first.setdefault(id(s), b) for b, s in enumerate(scs)], dtype=np.int64)
        uniq = sorted(first.values())
        self.pairs = scs[0].metric_pairs
        if any(not np.array_equal(scs[b].metric_pairs, self.pairs) for b in uniq):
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
        for b in uniq:
            s = scs[b]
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
        if len(uniq) < B:
            for a in (Bm, Bi, self.u_lim, self.u_wheel, self.u_r, self.u_b, self.o_lim):
                a[:] = a[rep]
        om = ~self.uni
        self.Bm = [[_same(Bm[..., i, j][om]) if om.any() and np.all(Bm[..., i, j][om] == Bm[..., i, j][om][0])
                    else Bm[..., i, j] for j in range(3)] for i in range(3)]
        self.Bi = [[_same(Bi[..., i, j][om]) if om.any() and np.all(Bi[..., i, j][om] == Bi[..., i, j][om][0])
                    else Bi[..., i, j] for j in range(3)] for i in range(3)]
        self.limited = bool(np.isfinite(self.u_lim).any() or np.isfinite(self.u_wheel).any()
                            or np.isfinite(self.o_lim).any())
        # Neighbour lists, padded to the largest degree G; flat indices into (B * m) arrays.
        nbs = {b: [scs[b].topology.neighbours(i) for i in range(m)] for b in uniq}
        G = max([len(n) for row in nbs.values() for n in row] + [0])
        self.G = G
        Gp = max(G, 1)
        nb = np.tile(np.arange(m)[None, :, None], (B, 1, Gp))
        self.nb_kx = np.zeros((B, m, Gp))
        self.nb_ky = np.zeros((B, m, Gp))
        self.nb_d = np.zeros((B, m, Gp), dtype=np.int64)
        self.nb_valid = np.zeros((B, m, Gp), dtype=bool)
        self.nb_link = np.full((B, m, Gp), -1, dtype=np.int64)
        for b in uniq:
            s = scs[b]
            topo = s.topology
            for i in range(m):
                for g, j in enumerate(nbs[b][i]):
                    li = topo.link_index(i, j)
                    nb[b, i, g] = j
                    self.nb_kx[b, i, g], self.nb_ky[b, i, g] = topo.gains[li]
                    self.nb_d[b, i, g] = s.link_delay_steps[li]
                    self.nb_valid[b, i, g] = True
                    self.nb_link[b, i, g] = li
        if len(uniq) < B:
            for a in (nb, self.nb_kx, self.nb_ky, self.nb_d, self.nb_valid, self.nb_link):
                a[:] = a[rep]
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
        for b in uniq:
            for n, p in enumerate(scs[b].perturbations):
                self.p_robot[b, n], self.p_start[b, n], self.p_stop[b, n] = p.robot, p.start_step, p.stop_step
                self.p_drive[b, n] = p.kind == "drive-away"
                self.p_twist[b, n], self.p_push[b, n] = p.twist, p.velocity_mps
                self.active_steps[p.start_step:p.stop_step] = True
        if len(uniq) < B:
            for a in (self.p_robot, self.p_start, self.p_stop, self.p_drive, self.p_twist, self.p_push):
                a[:] = a[rep]
        wins = {b: settle_windows(scs[b].perturbations, N) for b in uniq}
        self.windows = [wins[r] for r in rep]
        self.max_err = np.array([s.max_error_m for s in scs])[:, None]
        # Unique references (computed once each).
        keys, self.ref_id, self.ref_owner = {}, np.zeros(B, dtype=np.int64), []
        for b in uniq:
            s = scs[b]
            key = (s.path, s.formation, s.types, s.omni_heading, s.ts_s)
            if key not in keys:
                keys[key] = len(keys)
                self.ref_owner.append(b)
            self.ref_id[b] = keys[key]
        self.ref_id = self.ref_id[rep]
        self.R = len(keys)
        if self.pred_turn is not None:                    # reference headings θ_r(k) of every robot, (R, T, m)
            self.thr_full = np.stack([scs[b].reference.q_ref[:, :, 2] for b in self.ref_owner])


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

    Raises
    ------
    ConfigError
        If the batch would need more memory than is available (:mod:`mixed_coord.core.memory`).
    """
    scenarios = list(scenarios)
    check_batch(scenarios, histories, kernel)
    plan = _Plan(scenarios)
    if kernel == "numba" and not histories:
        from .kernel import run_numba

        return run_numba(plan)
    with np.errstate(all="ignore"):
        return _run(plan, histories)


# sinc(z) = sin(z)/z with sinc(0) = 1 is computed as fmin(sin(z)/z, 1) (marked "see _SINC" below): for
# finite z != 0, |sin z| <= |z| holds for the faithfully rounded libm sin because z itself is a double, so
# sin(z)/z <= 1 and fmin leaves it alone, while 0/0 is NaN, which fmin turns into 1. A non-finite z gives 1
# instead of NaN, but then θ is already non-finite and so is the new pose. One call instead of a zero test
# and a fix-up (omni robots often turn at exactly r = 0).


def _paper_into(e, enb, k, out, tmp, small):
    """core.laws.paper_coupling into preallocated buffers, same order of operations (tests assert equality):
    k ê (e − ê) / sqrt(1 + e² + ê²)."""
    np.multiply(k, enb, out=out)
    np.subtract(e, enb, out=tmp)
    np.multiply(out, tmp, out=out)
    np.multiply(e, e, out=small)
    np.add(1.0, small, out=small)
    np.multiply(enb, enb, out=tmp)
    np.add(small, tmp, out=tmp)
    np.sqrt(tmp, out=tmp)
    return np.divide(out, tmp, out=out)


def _couple(fns, masks, e, enb, k, sat, bufs=None):
    """One link term per padded link and axis: the registry's law of each member (the one call of the law;
    the paper law, the common case, writes into ``bufs``)."""
    if len(fns) == 1:
        if fns[0] is paper_coupling and bufs is not None:
            return _paper_into(e, enb, k, *bufs)
        return fns[0](e, enb, k, sat)
    out = None
    for fn, mask in zip(fns, masks):
        t = fn(e, enb, k, sat)
        out = t if out is None else np.where(mask, t, out)
    return out


def _settle_threshold(tol: float) -> float:
    """The largest double v with sqrt(v) <= tol, so that sqrt(p) > tol exactly when p > v (sqrt is monotone)."""
    v = tol * tol
    while np.sqrt(np.nextafter(v, np.inf)) <= tol:
        v = np.nextafter(v, np.inf)
    while np.sqrt(v) > tol:
        v = np.nextafter(v, -np.inf)
    return float(v)


class _Slots:
    """The engine's layout: every (member b, robot i) is a slot of flat arrays, unicycles first.

    Slots are sorted by (type, robot, member), so each law runs on one contiguous slice of its own robots,
    and where every member has the same types a robot's slots across the batch are one block of B.
    """

    def __init__(self, plan: _Plan):
        B, m = plan.B, plan.m
        flat_uni = plan.uni.ravel()
        bm = np.arange(B * m)
        self.bm = np.lexsort((bm // m, bm % m, ~flat_uni))    # flat (b * m + i) of each slot
        self.b, self.i = self.bm // m, self.bm % m
        self.n, self.nu = B * m, int(flat_uni.sum())
        sidx = np.empty(B * m, dtype=np.int64)
        sidx[self.bm] = np.arange(B * m)
        self.sidx = sidx.reshape(B, m)                        # slot of (b, i)
        self.B, self.m = B, m
        # Robot-major: every member has the same types, so slot = pos * B + b, pos the robot's place in the order.
        self.pos_robot = self.i[::B] if B else self.i
        self.robot_major = bool(B) and np.array_equal(self.b, np.tile(np.arange(B), m)) and \
            np.array_equal(self.i, np.repeat(self.pos_robot, B))
        self.pos = np.argsort(self.pos_robot) if self.robot_major else None   # robot -> pos

    def of(self, a):
        """A (B, m)-broadcastable array as one value per slot, (n,)."""
        return np.broadcast_to(np.asarray(a), (self.B, self.m)).ravel()[self.bm]


def _small(a):
    """A float where every entry is equal (cheaper in the hot loop), else the array."""
    a = np.asarray(a, dtype=float)
    return float(a.flat[0]) if a.size and np.all(a == a.flat[0]) else a


def _rows(vals, sl):
    """Per-slot rows stacked as (n_rows, 1) where each row is constant on slice sl, else (n_rows, len)."""
    rows = [np.asarray(v)[sl] for v in vals]
    if all(r.size == 0 or np.all(r == r.flat[0]) for r in rows):
        return np.array([[float(r.flat[0]) if r.size else 0.0] for r in rows])
    return np.stack([np.asarray(r, dtype=float) for r in rows])


def _run(plan: _Plan, histories: bool):
    B, m, N, G, D = plan.B, plan.m, plan.N, plan.G, plan.D
    T = N + 1
    S = _Slots(plan)
    NS, nu = S.n, S.nu
    no = NS - nu
    of, sidx = S.of, S.sidx
    pi = np.pi
    mul, add, sub, div, cos, sin, sqrt = (np.multiply, np.add, np.subtract, np.divide, np.cos, np.sin, np.sqrt)
    maxr, minr, fmin = np.maximum.reduce, np.minimum.reduce, np.fmin
    # State and errors, one row per component: Q = (x, y, θ), E = (e_x, e_y, e_θ) in each robot's own frame.
    q0 = np.stack([s.initial_state() for s in plan.scs]).reshape(B * m, 3)
    Q = np.ascontiguousarray(q0[S.bm].T)
    x, y, th = Q
    Qxy = Q[0:2]
    E = np.zeros((3, NS))
    ex, ey, eth = E
    Exy = E[0:2]
    CS = np.empty((2, NS))                                   # cos θ, sin θ
    cth, sth = CS
    h = _small(of(plan.ts))
    h2 = 0.5 * h
    uS, oS = slice(0, nu), slice(nu, NS)
    # Gains and matrices per slot (floats where uniform).
    kxu, kyu, ktu = (_small(of(g)[uS]) for g in plan.ug)
    OG = _rows([of(g) for g in plan.og], oS)                     # (3, 1) or (3, no)
    BiC = [_rows([of(plan.Bi[i][j]) for i in range(3)], oS) for j in range(3)]
    BmC = [_rows([of(plan.Bm[i][j]) for i in (0, 2, 1)], oS) for j in range(3)]   # rows (u, r, s)
    world = of(plan.world_tx) if plan.world_tx is not None else None
    wheel = of(plan.wheel_inj)[oS] if plan.wheel_inj is not None else None
    if wheel is not None and not wheel.any():
        wheel = None
    if plan.limited:
        u_lim = plan.u_lim.reshape(-1, 2)[S.bm][uS]
        u_wheel = plan.u_wheel.reshape(-1, 2)[S.bm][uS]
        u_r, u_b = of(plan.u_r)[uS], of(plan.u_b)[uS]
        o_lim = plan.o_lim.reshape(-1, 3)[S.bm][oS]
    max_err_s = of(plan.max_err)
    max_e2 = float(np.square(np.min(max_err_s)) * 0.999999) if NS else np.inf   # |e|² < this: |e| <= max_err
    # Links: (2, G, NS) arrays of every slot's padded neighbour list (neighbour order: the reference's sum).
    if G:
        sb, si = S.b, S.i
        nb_slot = sidx[sb[None, :], plan.nb[sb, si].T]           # (G, NS)
        valid = np.ascontiguousarray(plan.nb_valid[sb, si].T)
        dly = np.ascontiguousarray(plan.nb_d[sb, si].T)
        kx, ky = plan.nb_kx[sb, si].T, plan.nb_ky[sb, si].T
        if plan.all_valid and np.all(kx == kx.flat[0]) and np.all(ky == ky.flat[0]):
            K = np.array([kx.flat[0], ky.flat[0]])[:, None, None]
        else:
            K = np.ascontiguousarray(np.stack([kx, ky]))
        gidx = np.arange(2)[:, None, None] * NS + nb_slot[None]   # flat into one (2, NS) block
        ENB = np.empty((2, G, NS))
        law_bufs = (np.empty((2, G, NS)), np.empty((2, G, NS)), np.empty((2, 1, NS)))
        # Robot-major batches whose members share one graph: a neighbour is a whole block of B slots.
        nb_pos = None
        if S.robot_major and np.all(plan.nb == plan.nb[:1]) and np.all(plan.nb_valid == plan.nb_valid[:1]):
            nb_pos = S.pos[plan.nb[0][S.pos_robot].T]             # (G, m): pos of the g-th neighbour of pos p
        law_s = plan.law_id[sb]
        fns = plan.law_fns
        masks = [(law_s == n)[None, None, :] for n in range(len(fns))]
        sat = plan.sat if np.ndim(plan.sat) == 0 else of(np.asarray(plan.sat).reshape(B, 1))[None, None, :]
        d0 = int(dly[valid][0]) if plan.uniform_d else None
        direct = D == 0 and not plan.chan and world is None       # deliveries read E itself (no ring needed)
        e_flat = E.reshape(-1)[:2 * NS]
        ring = np.zeros((D + 1, 2, NS))
        ring_flat = ring.reshape(-1)
        if plan.chan:
            srcT = np.ascontiguousarray(plan.src[sb, si].transpose(2, 1, 0))   # (N, G, NS)
            held_src = np.full((G, NS), -1, dtype=np.int32)
            heldE = np.zeros((2, G, NS))
        max_age = of(plan.max_age.reshape(B, 1))[None, :] if plan.max_age is not None else None
        if plan.pred_turn is not None:
            pred_turn = plan.pred_turn[sb, si].T
            rid_s = plan.ref_id[sb][None, :]
            nb_rob = plan.nb[sb, si].T
        mask_free = plan.all_valid and not plan.chan and max_age is None
    C = np.zeros((2, NS))                                        # coupling (c_x, c_y)
    # Buffers of the laws and the step.
    UA, UB = np.empty(nu), np.empty(nu)
    VW = np.empty((2, nu))
    O3, W, WT = np.empty((3, no)), np.empty((3, no)), np.empty((3, no))
    OA, OB, BV = np.empty((2, no)), np.empty((2, no)), np.empty((2, no))
    U = np.zeros((3, NS))                                        # twist rows (u, r, s); s = 0 for unicycles
    Uo = U[:, oS]
    TA, TB = np.empty((2, nu)), np.empty((2, nu))
    HALF, SC, MID = np.empty(NS), np.empty(NS), np.empty(NS)
    CSM, P1, P2 = np.empty((2, NS)), np.empty((2, NS)), np.empty((2, NS))
    WT1, WT2 = np.empty(NS), np.empty(NS)
    WB = np.empty(NS, dtype=bool)
    # Views, made once (a view costs as much as a small ufunc call).
    ex_u, ey_u, et_u, E_o, E_own = ex[:nu], ey[:nu], eth[:nu], E[:, oS], Exy[:, None, :]
    CS_u, CS_o, C_u, C_o, U_u = CS[:, :nu], CS[:, oS], C[:, :nu], C[:, oS], U[0:2, :nu]
    U0, U1, U2 = U
    TA0, TA1 = TA
    TB0, TB1 = TB
    VW0, VW1 = VW
    O3xy, (O30, O31, O32) = O3[0:2], O3
    OA0, OA1 = OA
    OB0, OB1 = OB
    BV0, BV1 = BV
    W0, W1, W2 = W
    CSM0, CSM1 = CSM
    P10, P11 = P1
    P20, P21 = P2
    BiC0, BiC1, BiC2 = BiC
    BmC0, BmC1, BmC2 = BmC
    chan, uniform_d, pred, limited = plan.chan, plan.uniform_d, plan.pred_turn is not None, plan.limited
    active_steps = plan.active_steps.tolist()
    # Metrics: M = (|p_ref - p|² of every slot, δ² of every pair of every member (pair-major)).
    pairs = plan.pairs
    P = len(pairs)
    PB = P * B
    M = np.zeros(NS + PB)
    PE2, DEL = M[:NS], M[NS:]
    SUM_M = np.zeros(NS + PB)
    MAXPE2 = np.zeros(NS)
    if P:
        bb = np.tile(np.arange(B), P)
        pp = np.repeat(np.arange(P), B)
        pidx = (np.arange(2)[None, :, None] * NS
                + np.stack([sidx[bb, pairs[pp, 0]], sidx[bb, pairs[pp, 1]]])[:, None])   # (end, axis, PB)
        PG, PD = np.empty((2, 2, PB)), np.empty((2, PB))
        PG0, PG1, (PD0, PD1) = PG[0], PG[1], PD
        PDIST = np.empty(PB)
        refd_idx = plan.ref_id[bb] * P + pp                      # into (R, P) per step
    q_flat = Q.reshape(-1)[:2 * NS]
    E3 = Exy.reshape(2, m, B)
    thr_settle = _settle_threshold(SETTLE_TOLERANCE_M)
    alive = np.ones(B, dtype=bool)
    all_alive = True
    count = 0
    samples = None
    live_ext = None
    status, message = ["completed"] * B, [""] * B
    # Settling windows per slot: lastk[n] = 1 + the last step inside window n with |p_ref - p| > 5 cm (0: none).
    nw = max([len(w) for w in plan.windows] + [0])
    w_k0 = np.full((B, max(nw, 1)), N + 2, dtype=np.int64)
    w_k1 = np.full((B, max(nw, 1)), -1, dtype=np.int64)
    for b, ws in enumerate(plan.windows):
        for n, (a, z) in enumerate(ws):
            w_k0[b, n], w_k1[b, n] = a, z
    win_steps = np.zeros(T + 1, dtype=bool)
    for ws in plan.windows:
        for a, z in ws:
            win_steps[max(a, 0):max(z + 1, 0)] = True
    win_steps = win_steps.tolist()
    wk0_s = [of(w_k0[:, n:n + 1]) for n in range(nw)]
    wk1_s = [of(w_k1[:, n:n + 1]) for n in range(nw)]
    w_edges = set(w_k0.ravel().tolist()) | set((w_k1.ravel() + 1).tolist())   # steps where a window opens/closes
    inw = [None] * nw                                            # None: no slot, True: every slot, else a mask
    lastk = np.zeros((max(nw, 1), NS), dtype=np.int64)
    lastk_n = list(lastk)
    OUT, OUTK = np.empty(NS, dtype=bool), np.empty(NS, dtype=np.int64)
    if histories:
        H = {"q": np.full((T, B, m, 3), np.nan), "e": np.full((T, B, m, 3), np.nan),
             "q_ref": np.full((T, B, m, 3), np.nan), "inputs": np.zeros((N, B, m, 3)),
             "twists": np.zeros((N, B, m, 3)), "coupling": np.zeros((N, B, m, 2)),
             "received": np.full((N, B, m, max(G, 1), 2), np.nan)}
        IN = np.zeros((3, NS))                                   # model inputs: (v, ω, 0) or wheel speeds
    # References, laid out per slot in chunks: rows x_r, y_r, θ_r, then (v_r, ω_r, k_yu v_r) for unicycles
    # and (ẋ_r, ẏ_r, θ̇_r) for omni robots.
    R = plan.R
    rid = plan.ref_id[S.b]
    comp = np.array([[0, 1, 2, 6, 7, 6], [0, 1, 2, 3, 4, 5]])[(np.arange(NS) >= nu).astype(int)].T
    ridx = comp * (R * m) + (rid * m + S.i)[None, :]             # (6, NS) into (8, R, m) per step
    refs = [plan.scs[b].reference for b in plan.ref_owner]
    chunk = int(max(1, min(T, 1.2e6 // (8 * 6 * max(NS, 1)))))   # rows stay in cache
    ref_k0 = ref_k1 = 0
    for k in range(T):
        if k >= ref_k1:
            ref_k0, ref_k1 = k, min(T, k + chunk)
            sl = slice(ref_k0, ref_k1)
            SRC = np.stack([np.stack([r.q_ref[sl, :, 0], r.q_ref[sl, :, 1], r.q_ref[sl, :, 2], r.qdot_ref[sl, :, 0],
                                      r.qdot_ref[sl, :, 1], r.qdot_ref[sl, :, 2], r.v_ref[sl], r.omega_ref[sl]], 1)
                            for r in refs], 2)                   # (C, 8, R, m)
            RC = np.take(SRC.reshape(SRC.shape[0], -1), ridx, axis=1)      # (C, 6, NS)
            if nu:
                mul(kyu, RC[:, 5, :nu], out=RC[:, 5, :nu])
            if P:
                drx = SRC[:, 0][..., pairs[:, 0]] - SRC[:, 0][..., pairs[:, 1]]
                dry = SRC[:, 1][..., pairs[:, 0]] - SRC[:, 1][..., pairs[:, 1]]
                REFD = np.take(np.sqrt(drx * drx + dry * dry).reshape(SRC.shape[0], -1), refd_idx, axis=1)
        RCk = RC[k - ref_k0]
        # Errors: core.laws.body_error (unicycles) and world_error transcribed, cos θ and sin θ once per step.
        sub(RCk[0:3], Q, out=E)                                  # x_r - x, y_r - y, θ_r - θ
        cos(th, out=cth)
        sin(th, out=sth)
        mul(Exy, Exy, out=P1)
        add(P10, P11, out=PE2)                                   # |p_ref - p|² (world frame)
        if nu:
            mul(CS_u, ex_u, out=TA)                              # c dx, s dx
            mul(CS_u, ey_u, out=TB)                              # c dy, s dy
            add(TA0, TB1, out=ex_u)                              # c dx + s dy
            sub(TB0, TA1, out=ey_u)                              # -s dx + c dy
        # e_θ = wrap(θ_r - θ), exactly: for |π − a| < 2π numpy's float mod is t or t + 2π.
        sub(pi, eth, out=WT1)
        hi, lo = maxr(WT1), minr(WT1)
        fast = hi < TWO_PI and lo > -TWO_PI
        if fast:
            if lo < 0.0:
                np.less(WT1, 0.0, out=WB)
                mul(WB, TWO_PI, out=WT2)
                add(WT1, WT2, out=WT1)
            sub(pi, WT1, out=eth)
        else:
            eth[:] = wrap_angle(eth)
        # Metrics of sample k.
        if P:
            np.take(q_flat, pidx, out=PG, mode="clip")
            sub(PG0, PG1, out=PD)
            mul(PD, PD, out=PD)
            add(PD0, PD1, out=PDIST)
            sqrt(PDIST, out=PDIST)
            sub(REFD[k - ref_k0], PDIST, out=DEL)
            mul(DEL, DEL, out=DEL)
        if not all_alive:
            mul(M, live_ext, out=M)
            samples += alive
        else:
            count += 1
        add(SUM_M, M, out=SUM_M)
        np.maximum(MAXPE2, PE2, out=MAXPE2)
        if nw and k in w_edges:
            for n in range(nw):
                a_ = (wk0_s[n] <= k) & (k <= wk1_s[n])
                inw[n] = True if a_.all() else (a_ if a_.any() else None)
        if nw and win_steps[k]:
            np.greater(PE2, thr_settle, out=OUT)
            for n in range(nw):
                if inw[n] is None:
                    continue
                mul(OUT if inw[n] is True else OUT & inw[n], k + 1, out=OUTK)
                np.maximum(lastk_n[n], OUTK, out=lastk_n[n])
        if histories:
            H["q"][k] = Q[:, sidx].transpose(1, 2, 0)
            H["e"][k] = E[:, sidx].transpose(1, 2, 0)
            H["q_ref"][k] = RCk[0:3][:, sidx].transpose(1, 2, 0)
        # Divergence: the reference engine's check (first robot, non-finite first). |e|² well below max² with a
        # finite wrap (a non-finite θ makes it fail) is conclusive; otherwise the exact test.
        if not (fast and (maxr(PE2) < max_e2 if NS else True)):
            dist = np.hypot(ex, ey)
            bad = ~(dist <= max_err_s) | np.isnan(eth) | ~np.isfinite(th)
            bad_bm = bad[sidx]
            newly = alive & bad_bm.any(-1)
            for b in np.nonzero(newly)[0]:
                i = int(np.argmax(bad_bm[b]))
                s_ = sidx[b, i]
                fin = np.isfinite([x[s_], y[s_], th[s_], ex[s_], ey[s_], eth[s_]]).all()
                reason = ("its state is not finite" if not fin else
                          f"its position error {dist[s_]:.4g} m exceeds safety.max_error_m = "
                          f"{plan.max_err[b, 0]} m")
                status[b] = "diverged"
                message[b] = f"robot {i + 1} diverged at t = {k * plan.scs[b].ts_s:.4f} s (step {k}): {reason}"
            if newly.any():
                if all_alive:
                    samples = np.full(B, count, dtype=np.int64)
                alive = alive & ~newly
                all_alive = False
                live_ext = np.concatenate([of(alive[:, None]), np.tile(alive, P)]).astype(float)
            reset = ~alive[S.b]                  # stopped members: their values are never read again; keep them finite
        else:
            reset = None
        if k == N or not (all_alive or alive.any()):
            break
        # Share (as measured, or world frame for unicycles), deliver, couple.
        # Deliver: the one read of delayed values (ENB, present per padded link).
        if G:
            if world is not None:
                SH = np.stack([np.where(world, cth * ex - sth * ey, ex), np.where(world, sth * ex + cth * ey, ey)])
            else:
                SH = Exy
            present = valid
            src_k = None
            if chan:                              # held sample per link from the channel realisation
                ring[k % (D + 1)] = SH
                s_now = srcT[k]
                new = s_now != held_src
                if new.any():
                    heldE = np.where(new, ring_flat[(s_now % (D + 1)) * (2 * NS) + gidx], heldE)
                    held_src = s_now
                enb = heldE
                present = valid & (s_now >= 0)
                src_k = s_now
            elif direct:
                if nb_pos is not None:
                    enb = E3[:, nb_pos].reshape(2, G, NS)
                else:
                    np.take(e_flat, gidx, out=ENB, mode="clip")
                    enb = ENB
            elif uniform_d:
                ring[k % (D + 1)] = SH
                if k >= d0:
                    np.take(ring[(k - d0) % (D + 1)].reshape(-1), gidx, out=ENB, mode="clip")
                else:
                    present = np.zeros_like(valid)
                enb = ENB
                src_k = k - d0
            else:
                ring[k % (D + 1)] = SH
                enb = ring_flat[((k - dly) % (D + 1)) * (2 * NS) + gidx]
                present = valid & (k >= dly)
                src_k = k - dly
            if max_age is not None and src_k is not None:   # stale policy drop-after-age
                present = present & ((k - src_k) <= max_age)
            if pred and src_k is not None:   # stale policy predict: turn with θ_r,j
                turn = pred_turn & present & (src_k != k)
                if turn.any():
                    sk = np.broadcast_to(np.maximum(src_k, 0), nb_rob.shape)
                    dth = plan.thr_full[rid_s, k, nb_rob] - plan.thr_full[rid_s, sk, nb_rob]
                    c_, s_ = np.cos(dth), np.sin(dth)
                    enb = np.stack([np.where(turn, c_ * enb[0] + s_ * enb[1], enb[0]),
                                    np.where(turn, -s_ * enb[0] + c_ * enb[1], enb[1])])
            if histories:
                H["received"][k] = np.where(present, enb, np.nan)[:, :, sidx].transpose(2, 3, 1, 0)
            if world is not None:             # a unicycle receiver rotates world errors into its body frame
                enb = np.stack([np.where(world, cth * enb[0] + sth * enb[1], enb[0]),
                                np.where(world, -sth * enb[0] + cth * enb[1], enb[1])])
            if present is not valid and not present.any():
                C[:] = 0.0
            else:
                t_ = _couple(fns, masks, E_own, enb, K, sat, law_bufs)
                if not (mask_free and present is valid):
                    t_ = np.where(present, t_, 0.0)
                # Σ over links in neighbour order: a reduction over a non-innermost axis adds whole rows in
                # order, left to right, as the reference sums its neighbours.
                add.reduce(t_, axis=1, out=C)
        # Perturbations active at k.
        fixed = push = None
        if active_steps[k]:
            act = (plan.p_start <= k) & (k < plan.p_stop)
            fx = np.zeros((B, m), dtype=bool)
            ftw = np.zeros((B, m, 3))
            pu_ = np.zeros((B, m, 2))
            bix = np.arange(B)
            for n in range(plan.P):
                a = act[:, n]
                if not a.any():
                    continue
                d = a & plan.p_drive[:, n]
                fx[bix[d], plan.p_robot[d, n]] = True
                ftw[bix[d], plan.p_robot[d, n]] = plan.p_twist[d, n]
                pu = a & ~plan.p_drive[:, n]
                pu_[bix[pu], plan.p_robot[pu, n]] += plan.p_push[pu, n]
            if fx.any():
                fixed = fx.ravel()[S.bm]
                ftw = ftw.reshape(-1, 3)[S.bm].T
                C[:, fixed] = 0.0
            if pu_.any():
                push = pu_.reshape(-1, 2)[S.bm].T
        # Each law on its own robots.
        if nu:
            # core.laws.unicycle_inputs, transcribed (same order of operations).
            cos(et_u, out=UA)
            mul(RCk[3, :nu], UA, out=UA)                         # v_r cos e_θ
            mul(kxu, ex_u, out=UB)
            add(UA, UB, out=VW0)
            sin(et_u, out=UA)
            div(UA, et_u, out=UA)                                # sinc e_θ ...
            fmin(UA, 1.0, out=UA)                                # ... = 1 at 0 (see _SINC)
            mul(RCk[5, :nu], ey_u, out=UB)                       # k_yu v_r e_y
            mul(UB, UA, out=UB)
            add(RCk[4, :nu], UB, out=UB)
            mul(ktu, et_u, out=UA)
            add(UB, UA, out=VW1)
            add(VW, C_u, out=U_u)                                # (v, ω)
            if fixed is not None:
                fu = fixed[:nu]
                U[0, :nu][fu] = ftw[0, :nu][fu]
                U[1, :nu][fu] = ftw[2, :nu][fu]
            if limited:
                v, w = U[0, :nu], U[1, :nu]
                su = saturation_scale(np.stack([v, w], -1), u_lim)
                half = 0.5 * u_b * w
                wheels = np.stack([(v + half) / u_r, (v - half) / u_r], -1)
                su = np.minimum(su, saturation_scale(wheels, u_wheel))
                mul(v, su, out=v)
                mul(w, su, out=w)
            if histories:
                IN[0:2, :nu] = U[0:2, :nu]
        if no:
            # core.laws.omni_task_components and wheels_from_world with the step's cos θ, sin θ.
            mul(OG, E_o, out=O3)
            add(RCk[3:6, oS], O3, out=O3)                        # q̇_r + K e
            add(O3xy, C_o if wheel is None else np.where(wheel, 0.0, C_o), out=O3xy)
            mul(CS_o, O30, out=OA)
            mul(CS_o, O31, out=OB)
            add(OA0, OB1, out=BV0)                               # c v_x + s v_y
            sub(OB0, OA1, out=BV1)                               # -s v_x + c v_y
            mul(BiC0, BV0, out=W)                                # B⁻¹ (…), summed left to right
            mul(BiC1, BV1, out=WT)
            add(W, WT, out=W)
            mul(BiC2, O32, out=WT)
            add(W, WT, out=W)
            if wheel is not None:
                W[0:2] = np.where(wheel, W[0:2] + C[:, oS], W[0:2])
            if fixed is not None:
                fo = fixed[oS]
                if fo.any():
                    fw = ftw[:, oS]
                    W[:] = np.where(fo, BiC[0] * fw[0] + BiC[1] * fw[1] + BiC[2] * fw[2], W)   # B⁻¹ twist
            if limited:
                mul(W, saturation_scale(W.T, o_lim), out=W)
            if histories:
                IN[:, oS] = W
            mul(BmC0, W0, out=Uo)                                # twist B w, rows (u, r, s)
            mul(BmC1, W1, out=WT)
            add(Uo, WT, out=Uo)
            mul(BmC2, W2, out=WT)
            add(Uo, WT, out=Uo)
        if histories:
            H["inputs"][k] = IN[:, sidx].transpose(1, 2, 0)
            H["twists"][k] = U[(0, 2, 1), :][:, sidx].transpose(1, 2, 0)
            H["coupling"][k] = C[:, sidx].transpose(1, 2, 0)
        # core.geometry.zoh_components, transcribed (same order of operations).
        mul(U1, h2, out=HALF)                                    # r h / 2
        sin(HALF, out=SC)
        div(SC, HALF, out=SC)
        fmin(SC, 1.0, out=SC)                                    # sinc(0) = 1 (see _SINC)
        mul(h, SC, out=SC)                                       # h sinc(r h / 2)
        add(th, HALF, out=MID)
        cos(MID, out=CSM0)
        sin(MID, out=CSM1)
        mul(CSM, U0, out=P1)                                     # c u, s u
        mul(CSM, U2, out=P2)                                     # c s, s s
        sub(P10, P21, out=P10)
        add(P11, P20, out=P11)
        mul(SC, P1, out=P1)
        add(Qxy, P1, out=Qxy)
        mul(U1, h, out=HALF)
        add(th, HALF, out=th)
        if push is not None:
            add(Qxy, push * h, out=Qxy)
        if reset is not None and reset.any():
            Q[:, reset] = RCk[0:3, reset]
            if G:
                ring[:, :, reset] = 0.0
                if plan.chan:
                    heldE[:, :, reset] = 0.0
    if all_alive:
        samples = np.full(B, count, dtype=np.int64)
    sum_pe2 = SUM_M[:NS][sidx]
    sum_d2 = np.ascontiguousarray(SUM_M[NS:].reshape(P, B).T)   # (B, P), summed over P as the kernel's is
    max_pe = np.sqrt(MAXPE2)[sidx]
    last_out = np.full((B, max(nw, 1), m), -1, dtype=np.int64)
    for n in range(nw):
        lk = lastk[n][sidx]
        last_out[:, n] = np.where(lk > 0, lk - 1 - w_k0[:, n:n + 1], -1)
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
