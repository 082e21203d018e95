"""The sampled closed loop linearised about the reference, with the delay buffer as states.

One step of the loop at sample k, for deviations δq_i = q_i − q_r,i(t_k) (world frame, 3 per robot)
and the neighbour values ê_l each link l = (receiver i, sender j) holds, is built from the core
functions only (:class:`StepMap`): the core's sample step (:mod:`mixed_coord.core.step`: errors,
shared and received values, the registered coupling law, each robot model's tracking law and limits,
the exact ZOH step) on arrays of perturbation columns. Its
Jacobians at δq = 0, ê = 0 (:func:`frozen_blocks`, central differences batched over perturbation
columns) are

    A_k = ∂δq_{k+1}/∂δq_k (3m × 3m),  E_k = ∂δq_{k+1}/∂ê (3m × 2L),  S_k = ∂s_k/∂δq_k (2m × 3m),

s_k the shared errors. With link delays d_l (samples) the loop is linear in
z_k = (δq_k, s_{k−1}, …, s_{k−D}) (3m + 2mD states, D = max d_l):

    δq_{k+1} = (A_k + Σ_{d_l = 0} E_l S_{j(l)}) δq_k + Σ_{d_l ≥ 1} E_l P_l s_{j(l), k−d_l},
    s_k = S_k δq_k,  and the buffer shifts by one sample,

P_l the rotation of the 'predict' stale policy (identity otherwise). :func:`augmented` builds
that matrix. Its nonzero eigenvalues μ are the roots of
det(μI − A' − Σ_{d≥1} μ^{−d} M_d) = 0 (A' = A + the undelayed terms, M_d = Σ_{d_l = d} E_l P_l S_j),
which :func:`count_outside` counts by the argument principle for long buffers where a dense
eigenvalue solve would be slow.

Frozen time: the loop is time varying (a non-holonomic robot's v_r(t), ω_r(t); world-frame rotations), so
each A_k, E_k, S_k is evaluated at one sample and the spectral radius is that of the one-step
map held constant. A frozen-time radius below 1 at every sample neither proves nor disproves
stability of the time-varying loop; it is the local rate the loop would have if it stopped varying.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import step
from ..core.geometry import wrap_angle
from ..core.laws import COUPLINGS
from ..core.scenario import Scenario

#: Above this many states the dense eigenvalue solve gives way to the argument-principle count.
DENSE_MAX_STATES = 300


@dataclass(frozen=True)
class Blocks:
    """Jacobians of one loop step at sample k (see the module docstring).

    Attributes
    ----------
    k : int
    A : ndarray, shape (3m, 3m)
    E : ndarray, shape (3m, 2L)
        Columns 2l, 2l + 1: link l's (ê_x, ê_y).
    S : ndarray, shape (2m, 3m)
        Rows 2j, 2j + 1: robot j's shared (s_x, s_y).
    links : tuple of (receiver, sender)
    """

    k: int
    A: np.ndarray
    E: np.ndarray
    S: np.ndarray
    links: tuple


class StepMap:
    """One sample of the closed loop as a function of deviations, batched over columns.

    Parameters
    ----------
    sc : Scenario
    law : str, optional
        Coupling law (registered name); the scenario's by default.
    present : ndarray of bool, shape (L,), optional
        Links whose term is in the law (a link dropped by the ``drop-after-age`` policy is not).
    """

    def __init__(self, sc: Scenario, law: str | None = None, present=None):
        self.sc = sc
        self.m = sc.m
        self.links = tuple(sc.topology.links)
        self.L = len(self.links)
        self.recv = np.array([r for r, _ in self.links], dtype=np.int64)
        self.send = np.array([s for _, s in self.links], dtype=np.int64)
        self.gains = np.array(sc.topology.gains, dtype=float).reshape(-1, 2)
        self.fn = COUPLINGS.get(law or sc.coupling_law, "coupling.law")
        self.present = np.ones(self.L, bool) if present is None else np.asarray(present, bool)
        self.uni = sc.body_frame
        # body-frame robots under world-frame sharing send R(θ) e and turn what they receive
        self.turn = self.uni & (sc.sharing == "world-frame")
        ref = sc.reference
        self.q_ref, self.qdot_ref, self.v_ref, self.w_ref = ref.q_ref, ref.qdot_ref, ref.v_ref, ref.omega_ref

    def __call__(self, k: int, dq, e_nb):
        """δq_{k+1} and the shared errors s_k.

        Parameters
        ----------
        k : int or ndarray of int, shape (K,)
            Sample, 0 <= k < N; with K samples every array below has a leading K axis
            (``dq`` of shape (K, P, m, 3), ...), one loop step per sample at once.
        dq : ndarray, shape (P, m, 3)
            Pose deviations from q_r(t_k) (world frame).
        e_nb : ndarray, shape (P, L, 2)
            The value each link's receiver holds from its sender (as sent).

        Returns
        -------
        dq_next : ndarray, shape (P, m, 3)
            Deviations from q_r(t_{k+1}), heading wrapped.
        shared : ndarray, shape (P, m, 2)
        """
        sc, m = self.sc, self.m
        k = np.asarray(k)
        # per-sample reference values, with a column axis after the sample axis when k is an array
        at = (lambda a: a[k][:, None]) if k.ndim else (lambda a: a[k])
        qr = at(self.q_ref)
        xr, yr, thr = qr[..., 0], qr[..., 1], qr[..., 2]
        x, y, th = xr + dq[..., 0], yr + dq[..., 1], thr + dq[..., 2]
        ex, ey, eth = step.measure(self.uni, x, y, th, xr, yr, thr)
        sx, sy = step.shared(self.turn, ex, ey, th)
        shared = np.stack([sx, sy], -1)
        c = np.zeros(dq.shape[:-2] + (m, 2))
        if self.L:
            r = self.recv
            e_nb = np.asarray(e_nb, float)
            nx_, ny_ = step.received(self.turn[r], e_nb[..., 0], e_nb[..., 1], th[..., r])
            for l in range(self.L):
                if not self.present[l]:
                    continue
                i = r[l]
                cx, cy = step.coupling(
                    self.fn,
                    ex[..., i],
                    ey[..., i],
                    [(nx_[..., l], ny_[..., l], self.gains[l, 0], self.gains[l, 1])],
                    sc.coupling_saturation_m,
                )
                c[..., i, 0] += cx
                c[..., i, 1] += cy
        out = np.empty_like(np.asarray(dq, float))
        qn = at(self.q_ref[1:])
        v_ref, w_ref, qdot_ref = at(self.v_ref), at(self.w_ref), at(self.qdot_ref)
        wheel = sc.omni_injection == "wheel"
        for i, model in enumerate(sc.models):
            ref = (v_ref[..., i], w_ref[..., i], qdot_ref[..., i, 0], qdot_ref[..., i, 1], qdot_ref[..., i, 2])
            e = (ex[..., i], ey[..., i], eth[..., i])
            # the previous input of a stateful model (a steering-rate limit): the reference's own input at t_k,
            # so the limit does not bind for small deviations
            prev = model.input_of(ref[0], 0.0 * ref[0], ref[1]) if model.stateful else model.initial_input()
            inp = step.command(
                model,
                e,
                ref,
                sc.law_gains(i),
                (c[..., i, 0], c[..., i, 1]),
                th[..., i],
                wheel,
                prev,
                sc.ts_s,
                model.has_limits,
            )
            twist = model.twist_of(inp)
            nx, ny, nth = step.advance(x[..., i], y[..., i], th[..., i], twist, sc.ts_s)
            out[..., i, 0] = nx - qn[..., i, 0]
            out[..., i, 1] = ny - qn[..., i, 1]
            out[..., i, 2] = wrap_angle(nth - qn[..., i, 2])
        return out, shared


def difference_columns(n: int, eps: float) -> np.ndarray:
    """(2n, n) central-difference perturbations: +eps on each state, then -eps on each."""
    P = np.zeros((2 * n, n))
    P[np.arange(n), np.arange(n)] = eps
    P[n + np.arange(n), np.arange(n)] = -eps
    return P


def frozen_blocks(step: StepMap, k: int, eps: float = 1e-5) -> Blocks:
    """A_k, E_k, S_k by central differences of :class:`StepMap` about δq = 0, ê = 0.

    All 2·(3m + 2L) perturbed evaluations run as one batch of columns. The paper's
    coupling gives E = 0 and no contribution to A exactly (its terms are quadratic, so the
    two sides of each difference are equal).
    """
    m, L = step.m, step.L
    nq, ne = 3 * m, 2 * L
    n = nq + ne
    P = difference_columns(n, eps)
    dq = P[:, :nq].reshape(2 * n, m, 3)
    enb = P[:, nq:].reshape(2 * n, L, 2)
    nxt, sh = step(k, dq, enb)
    F = nxt.reshape(2 * n, nq)
    G = sh.reshape(2 * n, 2 * m)
    J = (F[:n] - F[n:]).T / (2 * eps)  # (3m, n)
    Sd = (G[:n] - G[n:]).T / (2 * eps)  # (2m, n)
    return Blocks(k, J[:, :nq], J[:, nq:], Sd[:, :nq], step.links)


def predict_rotations(sc: Scenario, k: int, delays) -> list:
    """Per link, the 2×2 matrix the 'predict' stale policy applies to a value d_l samples old (else I)."""
    out = []
    th = sc.reference.q_ref[:, :, 2]
    for (_, j), d in zip(sc.topology.links, delays):
        turn = (
            sc.channels.stale_policy == "predict"
            and d > 0
            and not sc.models[j].holonomic
            and sc.sharing == "as-measured"
            and k - d >= 0
        )
        if not turn:
            out.append(np.eye(2))
            continue
        a = th[k, j] - th[k - d, j]
        c, s = np.cos(a), np.sin(a)
        out.append(np.array([[c, s], [-s, c]]))  # R(a)ᵀ, as rotate_inv
    return out


def delay_polynomial(blocks: Blocks, delays, rotations=None):
    """(A', {d: M_d}) of det(μI − A' − Σ_d μ^{−d} M_d) for link delays ``delays`` (samples, one per link)."""
    A1 = blocks.A.copy()
    Ms: dict[int, np.ndarray] = {}
    for l, ((_, j), d) in enumerate(zip(blocks.links, delays)):
        El = blocks.E[:, 2 * l : 2 * l + 2]
        if rotations is not None:
            El = El @ rotations[l]
        term = El @ blocks.S[2 * j : 2 * j + 2]
        if d == 0:
            A1 += term
        else:
            Ms[int(d)] = Ms.get(int(d), 0.0) + term
    return A1, Ms


def augmented(blocks: Blocks, delays, rotations=None) -> np.ndarray:
    """The one-step matrix of z = (δq, s_{k−1}, …, s_{k−D}), shape (3m + 2mD, 3m + 2mD)."""
    nq = blocks.A.shape[0]
    m2 = blocks.S.shape[0]
    used = [int(d) for d in delays]
    D = max([d for d in used if d > 0] + [0])
    n = nq + m2 * D
    J = np.zeros((n, n))
    J[:nq, :nq] = blocks.A
    for l, ((_, j), d) in enumerate(zip(blocks.links, used)):
        El = blocks.E[:, 2 * l : 2 * l + 2]
        if rotations is not None:
            El = El @ rotations[l]
        if d == 0:
            J[:nq, :nq] += El @ blocks.S[2 * j : 2 * j + 2]
        else:
            c0 = nq + (d - 1) * m2 + 2 * j
            J[:nq, c0 : c0 + 2] += El
    if D:
        J[nq : nq + m2, :nq] = blocks.S
        for b in range(1, D):
            r0 = nq + b * m2
            J[r0 : r0 + m2, r0 - m2 : r0] = np.eye(m2)
    return J


def _phase_and_speed(A1, Ms, w):
    """At points w (K,) on a circle: the phase (unit complex) of p(w) = det(I − w A' − Σ_d w^{d+1} M_d),
    log|p|, and d(arg p)/dω for w = r e^{iω} (Im tr(X⁻¹ dX/dω), X the matrix above)."""
    n = A1.shape[0]
    X = np.eye(n)[None] - w[:, None, None] * A1[None]
    dX = -1j * w[:, None, None] * A1[None]
    for d, M in Ms.items():
        wd = w ** (d + 1)
        X = X - wd[:, None, None] * M[None]
        dX = dX - (1j * (d + 1) * wd)[:, None, None] * M[None]
    sign, logabs = np.linalg.slogdet(X)
    with np.errstate(all="ignore"):
        speed = np.imag(np.trace(np.linalg.solve(X, dX), axis1=-2, axis2=-1))
    return sign, logabs, speed


def count_outside(A1, Ms, radius: float = 1.0, max_points: int = 4_000_000) -> int:
    """Number of eigenvalues μ with |μ| > radius of the delayed loop (A', M_d), by the argument principle.

    The w = 1/μ are the roots of p(w) = det(I − w A' − Σ_d w^{d+1} M_d) (p(0) = 1), so the count is
    the winding number of p along |w| = 1/radius. The circle is sampled at 16 points per degree of
    p (at least 256) and each interval is split until the phase moves by less than π/4 across it
    and its length times the phase speed at either end is below π/4 (so a root near the circle,
    of any multiplicity, cannot hide between two samples). A root on the circle itself counts as
    outside (the loop is then not strictly stable).
    """
    n = A1.shape[0]
    D = max(list(Ms) + [0])
    K = max(256, 16 * n * (D + 1))
    om = np.linspace(0.0, 2 * np.pi, K + 1)
    rad = 1.0 / radius
    sign, logabs, speed = _phase_and_speed(A1, Ms, rad * np.exp(1j * om))
    for _ in range(60):
        if np.any(sign == 0) or np.any(~np.isfinite(logabs)) or np.any(~np.isfinite(speed)):
            return max(1, n)  # a root on the circle (or numerically on it)
        dphi = np.angle(sign[1:] / sign[:-1])
        h = np.diff(om)
        bad = (np.abs(dphi) > np.pi / 4) | (np.maximum(np.abs(speed[1:]), np.abs(speed[:-1])) * h > np.pi / 4)
        if not bad.any():
            return int(round(np.sum(dphi) / (2 * np.pi)))
        if om.size + bad.sum() > max_points:
            break
        mids = 0.5 * (om[:-1][bad] + om[1:][bad])
        s2, l2, v2 = _phase_and_speed(A1, Ms, rad * np.exp(1j * mids))
        order = np.argsort(np.concatenate([om, mids]), kind="stable")
        om = np.concatenate([om, mids])[order]
        sign, logabs, speed = (
            np.concatenate([sign, s2])[order],
            np.concatenate([logabs, l2])[order],
            np.concatenate([speed, v2])[order],
        )
    raise RuntimeError("the argument-principle count did not resolve (a root lies within rounding of the circle)")


def spectral_radius(blocks: Blocks, delays, rotations=None, method: str = "auto", tol: float = 1e-9) -> float:
    """Frozen-time spectral radius of the delayed loop at one sample.

    ``method``: 'dense' (eigenvalues of :func:`augmented`), 'winding' (bisection on the radius with
    :func:`count_outside`), 'auto' (dense up to :data:`DENSE_MAX_STATES` states).
    """
    D = max([int(d) for d in delays if d > 0] + [0])
    n = blocks.A.shape[0] + blocks.S.shape[0] * D
    if method == "dense" or (method == "auto" and n <= DENSE_MAX_STATES):
        J = augmented(blocks, delays, rotations)
        return float(np.max(np.abs(np.linalg.eigvals(J)))) if J.size else 0.0
    A1, Ms = delay_polynomial(blocks, delays, rotations)
    hi = max(1.0, np.linalg.norm(A1, 2) + sum(np.linalg.norm(M, 2) for M in Ms.values())) * 1.01
    lo = 0.0
    if count_outside(A1, Ms, hi) > 0:  # pragma: no cover - the bound above holds
        raise RuntimeError("spectral radius bound violated")
    while hi - lo > tol * max(hi, 1e-300):
        mid = 0.5 * (lo + hi)
        if mid <= 0.0:
            break
        if count_outside(A1, Ms, mid) > 0:
            lo = mid
        else:
            hi = mid
    return hi


def is_stable(blocks: Blocks, delays, rotations=None) -> tuple[bool, float | None]:
    """(ρ < 1, ρ or None): dense eigenvalues for short buffers, the argument principle for long ones."""
    D = max([int(d) for d in delays if d > 0] + [0])
    n = blocks.A.shape[0] + blocks.S.shape[0] * D
    if n <= DENSE_MAX_STATES:
        rho = spectral_radius(blocks, delays, rotations, method="dense")
        return rho < 1.0, rho
    A1, Ms = delay_polynomial(blocks, delays, rotations)
    return count_outside(A1, Ms, 1.0) == 0, None


def delay_independent_bound(blocks: Blocks, points: int = 4096) -> float:
    """max over |z| = 1 of ρ((zI − A)⁻¹ M), M = Σ_l E_l S_j(l) (every link delayed alike); inf if ρ(A) >= 1.

    If ρ(A) < 1 and this is < 1, the loop is stable for every uniform delay d >= 0: z ↦ (zI − A)⁻¹M is
    analytic for |z| >= 1 and vanishes at infinity, log ρ of it is subharmonic, so its maximum over
    |z| >= 1 is on the circle, and |z^{−d}| <= 1 there (a small-gain argument on the characteristic
    equation det(I − z^{−d}(zI − A)⁻¹M) = 0). The maximum is taken on a grid of ``points`` angles,
    refined around the largest values.
    """
    A = blocks.A
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return float("inf")
    _, Ms = delay_polynomial(blocks, [1] * len(blocks.links))
    M = Ms.get(1, np.zeros_like(A))
    if not np.any(M):
        return 0.0
    n = A.shape[0]

    def rho_at(om):
        z = np.exp(1j * om)
        X = np.linalg.solve(z[:, None, None] * np.eye(n)[None] - A[None], np.broadcast_to(M, (om.size, n, n)))
        return np.max(np.abs(np.linalg.eigvals(X)), axis=-1)

    om = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    vals = rho_at(om)
    best = float(vals.max())
    step = 2 * np.pi / points
    for c in om[np.argsort(vals)[-8:]]:
        grid = c + np.linspace(-step, step, 65)
        best = max(best, float(rho_at(grid).max()))
    return best


def sample_grid(sc: Scenario, count: int) -> np.ndarray:
    """``count`` evenly spaced samples in [0, N − 1] (distinct, ascending)."""
    return np.unique(np.round(np.linspace(0, sc.steps - 1, max(1, int(count)))).astype(np.int64))
