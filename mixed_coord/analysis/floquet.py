"""The time-varying linearised loop over a whole reference period: monodromy matrix and Lyapunov rate.

The frozen-time radii of :mod:`~mixed_coord.analysis.linear` hold each one-step Jacobian J_k constant.
The sampled loop about a moving reference is time varying, and the object that decides whether a small
deviation grows is the state-transition (monodromy) matrix over the horizon

    Φ = J_{H−1} ··· J_1 J_0,

J_k the one-step map of z_k = (δq_k, s_{k−1}, …, s_{k−D}) at sample k (the delay buffer as states,
:func:`~mixed_coord.analysis.linear.augmented`). When the reference is periodic with H samples (a closed
path whose period is a whole number of samples) J_{k+H} = J_k, the eigenvalues of Φ are the loop's Floquet
multipliers and

    λ_max = log ρ(Φ) / H       (per sample; ρ̄ = e^{λ_max} the mean growth factor per sample)

is its largest Lyapunov exponent: a small deviation grows or decays like e^{λ_max k} over whole periods,
whatever the frozen-time radii say. For a path that is not periodic H is the scenario's run length N and
λ_max is the mean rate of the dominant direction over the run (exact for a time-invariant loop, where
Φ = J^N and λ_max = log ρ(J)).

Method (:func:`monodromy`): the blocks A_k, E_k, S_k at every sample k = 0..H−1 come from one batch of
central differences (:func:`blocks_at_all_samples`: the step map evaluated for all samples and all
perturbation columns at once). An orthonormal basis of the n = 3m + 2mD states (the identity) is propagated
through the structured map without forming J_k: δq ← A'_k δq + Σ_d B_{k,d} s_{k−d}, the buffer shifts by
one and takes s_k = S_k δq (a ring of D slots), A'_k = A_k + the undelayed links' E_l S_j, B_{k,d} the
links with delay d (E_l P_l, P_l the 'predict' rotation). Every ``reorth`` samples the basis is
re-orthonormalised by QR, Z = Q R (the standard Lyapunov-exponent method): log|diag R| accumulates the
finite-time exponents and R_acc ← R R_acc (scaled, the scale kept as a logarithm) keeps Φ = Q R_acc e^{s}
without overflow or underflow, so ρ(Φ) and λ_max come from the eigenvalues of Q R_acc.
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager

import numpy as np

from ..core.scenario import Scenario
from .linear import StepMap, difference_columns

#: Rescale the propagated basis every this many samples (no overflow or underflow).
RESCALE = 25
#: Periods longer than this many samples are not extended to; the run length is used instead.
MAX_PERIOD_SAMPLES = 200_000


def path_period_s(path) -> float | None:
    """The period (s) of a closed reference path, None for an open one (line, natural spline)."""
    if getattr(path, "kind", None) == "spline":
        if getattr(path, "boundary", "natural") != "periodic":
            return None
        return float(path.times_s[-1] - path.times_s[0])
    p = getattr(path, "period_s", None)
    return abs(float(p)) if p else None


def horizon(sc: Scenario) -> dict:
    """The horizon H of the monodromy matrix and the scenario whose reference covers it.

    H is the reference period in samples when the path is closed and its period is a whole number of
    samples (checked: the references at 0 and H agree, headings modulo 2π); the scenario is then
    extended to H samples if its run is shorter. Otherwise H = N, the scenario's steps.

    Returns
    -------
    dict
        ``H``, ``periodic`` (bool), ``period_s`` (None for an open path), ``scenario`` (covering H),
        ``note`` (why not periodic, where not).
    """
    T = path_period_s(sc.path)
    out = {"H": int(sc.steps), "periodic": False, "period_s": T, "scenario": sc, "note": ""}
    if T is None:
        out["note"] = "open path: the horizon is the run"
        return out
    h = T / sc.ts_s
    H = int(round(h))
    if abs(h - H) > 1e-6 * max(1.0, h) or H < 1:
        out["note"] = f"the period {T:g} s is not a whole number of samples: the horizon is the run"
        return out
    if H > MAX_PERIOD_SAMPLES:
        out["note"] = f"the period is {H} samples, longer than {MAX_PERIOD_SAMPLES}: the horizon is the run"
        return out
    cover = sc
    if H > sc.steps:
        from .variants import variant

        cover = variant(sc, {"time.steps": H})
    ref = cover.reference
    dq = ref.q_ref[H] - ref.q_ref[0]
    dq[:, 2] = np.angle(np.exp(1j * dq[:, 2]))
    scale = 1.0 + float(np.max(np.abs(ref.q_ref[: H + 1, :, :2])))
    if np.max(np.abs(dq)) > 1e-9 * scale or np.max(np.abs(ref.qdot_ref[H] - ref.qdot_ref[0])) > 1e-9 * (
        1.0 + np.max(np.abs(ref.qdot_ref))
    ):
        out["note"] = "the fleet reference does not repeat after the path period: the horizon is the run"
        return out
    out.update(H=H, periodic=True, scenario=cover)
    return out


def blocks_at_all_samples(step: StepMap, ks, eps: float = 1e-5, chunk: int = 500):
    """A_k, E_k, S_k (as :func:`~mixed_coord.analysis.linear.frozen_blocks`) at every sample of ``ks`` at once.

    Returns
    -------
    A : ndarray, shape (K, 3m, 3m)
    E : ndarray, shape (K, 3m, 2L)
    S : ndarray, shape (K, 2m, 3m)
    """
    m, L = step.m, step.L
    nq, ne = 3 * m, 2 * L
    n = nq + ne
    P = difference_columns(n, eps)
    ks = np.asarray(ks, dtype=np.int64)
    K = ks.size
    A = np.empty((K, nq, nq))
    E = np.empty((K, nq, ne))
    S = np.empty((K, 2 * m, nq))
    for a in range(0, K, chunk):
        kk = ks[a : a + chunk]
        c = kk.size
        dq = np.broadcast_to(P[:, :nq].reshape(1, 2 * n, m, 3), (c, 2 * n, m, 3))
        enb = np.broadcast_to(P[:, nq:].reshape(1, 2 * n, L, 2), (c, 2 * n, L, 2))
        nxt, sh = step(kk, dq, enb)
        F = nxt.reshape(c, 2 * n, nq)
        G = sh.reshape(c, 2 * n, 2 * m)
        J = np.swapaxes(F[:, :n] - F[:, n:], 1, 2) / (2 * eps)  # (c, 3m, n)
        Sd = np.swapaxes(G[:, :n] - G[:, n:], 1, 2) / (2 * eps)  # (c, 2m, n)
        A[a : a + c] = J[:, :, :nq]
        E[a : a + c] = J[:, :, nq:]
        S[a : a + c] = Sd[:, :, :nq]
    return A, E, S


def predict_rotations_all(sc: Scenario, ks, delays):
    """(K, L, 2, 2) matrices of the 'predict' stale policy per sample and link (identity where it does not turn)."""
    ks = np.asarray(ks, dtype=np.int64)
    L = len(sc.topology.links)
    out = np.broadcast_to(np.eye(2), (ks.size, L, 2, 2)).copy()
    if sc.channels.stale_policy != "predict" or sc.sharing != "as-measured":
        return out
    th = sc.reference.q_ref[:, :, 2]
    for l, ((_, j), d) in enumerate(zip(sc.topology.links, delays)):
        d = int(d)
        if d <= 0 or sc.models[j].holonomic:
            continue
        ok = ks - d >= 0
        a = np.where(ok, th[ks, j] - th[np.maximum(ks - d, 0), j], 0.0)
        c, s = np.cos(a), np.sin(a)
        out[:, l] = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)  # R(a)ᵀ, as rotate_inv
    return out


def structured_maps(A, E, S, links, delays, rotations=None):
    """(A' (K, 3m, 3m), {d: B_d (K, 3m, 2m)}, C (K, 2m, 3m)) of the delayed loop, per sample.

    δq_{k+1} = A'_k δq_k + Σ_d B_{k,d} s_{k−d},  s_k = C_k δq_k: the undelayed links fold into A', the
    delayed ones into B_d at their sender's columns (E_l P_l, P_l from ``rotations`` (K, L, 2, 2) or I).
    """
    A1 = A.copy()
    K, nq, _ = A.shape
    m2 = S.shape[1]
    B: dict[int, np.ndarray] = {}
    for l, ((_, j), d) in enumerate(zip(links, delays)):
        El = E[:, :, 2 * l : 2 * l + 2]
        if rotations is not None:
            El = El @ rotations[:, l]
        d = int(d)
        if d == 0:
            A1 += El @ S[:, 2 * j : 2 * j + 2]
        else:
            if d not in B:
                B[d] = np.zeros((K, nq, m2))
            B[d][:, :, 2 * j : 2 * j + 2] += El
    return A1, B, S


@contextmanager
def single_thread_blas():
    """Run the block with one BLAS thread (restored after), where numpy's OpenBLAS lets us set it.

    The matrices here have a few hundred rows at most; on a small, shared machine OpenBLAS threads
    spinning on them made one 132 × 132 eigenvalue solve take 6 s instead of 0.1 s.
    """
    lib = _openblas()
    if lib is None:
        yield
        return
    before = int(lib.scipy_openblas_get_num_threads64_())
    lib.scipy_openblas_set_num_threads64_(1)
    try:
        yield
    finally:
        lib.scipy_openblas_set_num_threads64_(before)


_OPENBLAS: list = []


def _openblas():
    if not _OPENBLAS:
        lib = None
        try:
            import ctypes
            import glob
            import os

            here = os.path.dirname(np.__file__)
            for f in sorted(
                glob.glob(os.path.join(here, os.pardir, "numpy.libs", "libscipy_openblas*"))
                + glob.glob(os.path.join(here, ".dylibs", "libscipy_openblas*"))
            ):
                cand = ctypes.CDLL(f)
                if hasattr(cand, "scipy_openblas_set_num_threads64_") and hasattr(
                    cand, "scipy_openblas_get_num_threads64_"
                ):
                    lib = cand
                    break
        except OSError:  # pragma: no cover - no such library: leave BLAS alone
            lib = None
        _OPENBLAS.append(lib)
    return _OPENBLAS[0]


def _spectrum(Phi, log_scale: float, K: int) -> dict:
    n = Phi.shape[0]
    mu = np.linalg.eigvals(Phi) if n else np.zeros(0)
    amu = np.sort(np.abs(mu))[::-1]
    with np.errstate(divide="ignore"):
        logs = np.log(amu) + log_scale
    log_rho = float(logs[0]) if n else -math.inf
    top = mu[np.argsort(-np.abs(mu))][:1]
    return {
        "states": int(n),
        "samples": int(K),
        "log_rho": log_rho,
        "lambda_max": log_rho / K,
        "rho_bar": math.exp(log_rho / K),
        "rho": math.exp(log_rho) if log_rho < 700 else math.inf,
        "dominant_is_real": bool(top.size and abs(top[0].imag) <= 1e-12 * abs(top[0])),
        "log_multipliers": [float(v) for v in logs[:8]],
    }


class _Basis:
    """G propagated bases (G, n, n), kept bounded: a scalar rescale every ``rescale`` samples (its log kept)
    and, if ``reorth``, a QR re-orthonormalisation Z = QR every ``reorth`` samples with R accumulated."""

    def __init__(self, Z, rescale: int, reorth: int | None):
        self.Z = Z
        G, n, _ = Z.shape
        self.rescale, self.reorth = int(rescale), (int(reorth) if reorth else 0)
        self.log_scale = np.zeros(G)
        self.R = np.broadcast_to(np.eye(n), (G, n, n)).copy() if self.reorth else None

    def after_step(self, k: int, last: bool):
        done = k + 1
        if self.reorth and (done % self.reorth == 0 or last):
            Q, R = np.linalg.qr(self.Z)
            self.Z[...] = Q
            self.R = R @ self.R
            self._scale(self.R)
        elif done % self.rescale == 0 or last:
            self._scale(self.Z)

    def _scale(self, X):
        s = np.max(np.abs(X), axis=(1, 2))
        s = np.where((s > 0) & np.isfinite(s), s, 1.0)
        X /= s[:, None, None]
        self.log_scale += np.log(s)

    def phi(self, g: int, Zc, n_g: int):
        """Leading n_g × n_g block of Φ_g / e^{log_scale_g} (Zc the canonical-order rows of basis g)."""
        if self.R is None:
            return Zc[:n_g, :n_g]
        return Zc[:n_g] @ self.R[g][:, :n_g]


def monodromy(A1, B: dict, C, rescale: int = RESCALE, reorth: int | None = None, matrix: bool = False) -> dict:
    """Propagate the identity of z = (δq, s_{k−1}, …, s_{k−D}) through the structured loop over K samples.

    Parameters
    ----------
    A1, B, C : as :func:`structured_maps` (K samples: Φ = J_{K−1} ··· J_0)
    rescale : int
        Divide the basis by its largest entry every this many samples (the logarithm kept), so that
        nothing overflows or underflows.
    reorth : int, optional
        Also re-orthonormalise the basis by QR every this many samples, accumulating R (the
        Lyapunov-exponent method). It leaves ρ(Φ) as it is (tested) and costs an n × n QR each time.
    matrix : bool
        Also return Φ / e^{log_scale} (``phi_scaled``, ``log_scale``).

    Returns
    -------
    dict
        ``states`` n, ``samples`` K, ``log_rho`` = log ρ(Φ), ``lambda_max`` = log ρ(Φ)/K (per sample),
        ``rho_bar`` = e^{λ_max}, ``rho`` = ρ(Φ) (inf past a float's range), ``dominant_is_real``,
        ``log_multipliers`` (log |μ| of Φ's largest eigenvalues, descending, up to 8).
    """
    K, nq, _ = A1.shape
    m2 = C.shape[1]
    D = max(list(B) + [0])
    n = nq + m2 * D
    Z = np.zeros((1, n, n))
    q = Z[0, :nq]
    q[:, :nq] = np.eye(nq)
    buf = Z[0, nq:].reshape(D, m2, n) if D else None
    for d in range(1, D + 1):  # canonical order (δq_0, s_{−1}, …, s_{−D}); slot of s_k: k mod D
        c0 = nq + (d - 1) * m2
        buf[(-d) % D][:, c0 : c0 + m2] = np.eye(m2)
    basis = _Basis(Z, rescale, reorth)
    items = sorted(B.items())
    qn = np.empty((nq, n))
    tmp = np.empty((nq, n))
    with single_thread_blas():
        for k in range(K):
            q, buf = basis.Z[0, :nq], (basis.Z[0, nq:].reshape(D, m2, n) if D else None)
            np.matmul(A1[k], q, out=qn)
            for d, Bd in items:
                np.matmul(Bd[k], buf[(k - d) % D], out=tmp)
                qn += tmp
            if D:
                np.matmul(C[k], q, out=buf[k % D])
            q[...] = qn
            basis.after_step(k, k == K - 1)
        Zs = basis.Z[0]
        rows = [Zs[:nq]] + [Zs[nq:].reshape(D, m2, n)[(K - d) % D] for d in range(1, D + 1)]
        Zc = np.concatenate(rows, 0) if D else Zs.copy()
        Phi = basis.phi(0, Zc, n)
        out = _spectrum(Phi, float(basis.log_scale[0]), K)
    out["reorth"] = basis.reorth or None
    if matrix:
        out["phi_scaled"] = Phi
        out["log_scale"] = float(basis.log_scale[0])
    return out


def uniform_delay_rates(A, Bs, C, delays, rescale: int = RESCALE, reorth: int | None = None) -> list:
    """:func:`monodromy` for several uniform delays at once (one pass over the samples for all of them).

    Every link has the same delay d, so δq_{k+1} = A_k δq_k + B_k s_{k−d} with the same A_k, B_k
    (Σ_l E_l at the sender's columns, ``Bs`` (K, 3m, 2m)) and C_k = S_k for every d. All delays share one
    ring of R = max d + 1 slots of s (written before it is read, so d = 0 reads s_k); problem g's
    state (δq, s_{k−1}, …, s_{k−d_g}) is a closed subsystem of the extended state (the other slots are
    written but never read by it), so its monodromy matrix is the leading block of the extended one.

    Returns
    -------
    list of dict, one per delay (as :func:`monodromy`, with ``delay_samples``)
    """
    ds = np.array([int(d) for d in delays], dtype=np.int64)
    G = ds.size
    K, nq, _ = A.shape
    m2 = C.shape[1]
    R = int(ds.max()) + 1
    n = nq + m2 * R
    Z = np.zeros((G, n, n))
    Z[:, :nq, :nq] = np.eye(nq)
    ring = Z[:, nq:].reshape(G, R, m2, n)
    for d in range(1, R + 1):
        c0 = nq + (d - 1) * m2
        ring[:, (-d) % R, :, c0 : c0 + m2] = np.eye(m2)
    basis = _Basis(Z, rescale, reorth)
    gi = np.arange(G)
    with single_thread_blas():
        for k in range(K):
            Zk = basis.Z
            q = Zk[:, :nq]
            ring = Zk[:, nq:].reshape(G, R, m2, n)
            ring[:, k % R] = C[k] @ q
            read = ring[gi, (k - ds) % R]
            q[...] = A[k] @ q + Bs[k] @ read
            basis.after_step(k, k == K - 1)
        out = []
        for g in range(G):
            Zg = basis.Z[g]
            rows = [Zg[:nq]] + [Zg[nq:].reshape(R, m2, n)[(K - d) % R] for d in range(1, R + 1)]
            Zc = np.concatenate(rows, 0)
            n_g = nq + m2 * int(ds[g])
            r = _spectrum(basis.phi(g, Zc, n_g), float(basis.log_scale[g]), K)
            r["delay_samples"] = int(ds[g])
            r["reorth"] = basis.reorth or None
            out.append(r)
    return out


def sender_sum(E, links, m: int, rotations=None):
    """(K, 3m, 2m): Σ_l E_l (P_l) at the columns of link l's sender."""
    K, nq, _ = E.shape
    Bs = np.zeros((K, nq, 2 * m))
    for l, (_, j) in enumerate(links):
        El = E[:, :, 2 * l : 2 * l + 2]
        if rotations is not None:
            El = El @ rotations[:, l]
        Bs[:, :, 2 * j : 2 * j + 2] += El
    return Bs


class PeriodicLoop:
    """Blocks of one scenario and law at every sample of the horizon (:func:`horizon`), and λ_max per delay.

    Parameters
    ----------
    sc : Scenario
    law : str, optional
        Coupling law; the scenario's by default.
    rescale, reorth : int
        As :func:`monodromy`.
    """

    def __init__(self, sc: Scenario, law: str | None = None, rescale: int = RESCALE, reorth: int | None = None):
        self.sc = sc
        self.law = law or sc.coupling_law
        self.rescale, self.reorth = int(rescale), reorth
        hz = horizon(sc)
        self.H, self.periodic, self.period_s, self.note = hz["H"], hz["periodic"], hz["period_s"], hz["note"]
        self.cover = hz["scenario"]
        self.ks = np.arange(self.H, dtype=np.int64)
        self._blocks: dict = {}
        self._rates: dict = {}
        self.seconds = 0.0

    def present(self, delays) -> np.ndarray:
        """Links whose term is in the law at these delays (drop-after-age drops links older than max age)."""
        ch = self.sc.channels
        if ch.stale_policy == "drop-after-age":
            return np.array([d <= ch.max_age_samples for d in delays], dtype=bool)
        return np.ones(len(delays), dtype=bool)

    def blocks(self, delays):
        """(A, E, S) at every sample for the links present at these delays (cached per pattern)."""
        key = tuple(bool(b) for b in self.present(delays))
        if key not in self._blocks:
            step = StepMap(self.cover, self.law, np.array(key, dtype=bool))
            self._blocks[key] = blocks_at_all_samples(step, self.ks)
        return self._blocks[key]

    def _rotations(self, delays):
        return (
            predict_rotations_all(self.cover, self.ks, delays) if self.sc.channels.stale_policy == "predict" else None
        )

    def rate(self, delays) -> dict:
        """:func:`monodromy` for these link delays (one per link), cached."""
        key = tuple(int(d) for d in delays)
        if key not in self._rates:
            t0 = time.perf_counter()
            A, E, S = self.blocks(delays)
            A1, B, C = structured_maps(A, E, S, self.sc.topology.links, delays, self._rotations(delays))
            r = monodromy(A1, B, C, self.rescale, self.reorth)
            r.update(horizon_samples=self.H, periodic=self.periodic)
            self._rates[key] = r
            self.seconds += time.perf_counter() - t0
        return self._rates[key]

    def uniform_rates(self, ds) -> dict:
        """{d: :func:`monodromy` result} for uniform delays d on every link, several per pass where possible."""
        L = len(self.sc.topology.links)
        todo = [int(d) for d in ds if (int(d),) * L not in self._rates]
        if todo and self.sc.channels.stale_policy != "predict" and L:
            t0 = time.perf_counter()
            groups: dict = {}
            for d in todo:
                groups.setdefault(tuple(bool(b) for b in self.present([d] * L)), []).append(d)
            for group in groups.values():
                A, E, S = self.blocks([group[0]] * L)
                Bs = sender_sum(E, self.sc.topology.links, self.sc.m)
                for r in uniform_delay_rates(A, Bs, S, group, self.rescale, self.reorth):
                    r.update(horizon_samples=self.H, periodic=self.periodic)
                    self._rates[(r["delay_samples"],) * L] = r
            self.seconds += time.perf_counter() - t0
        return {int(d): self.rate([int(d)] * L) for d in ds}

    def lambda_max(self, delays) -> float:
        return self.rate(delays)["lambda_max"]
