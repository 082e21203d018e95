"""Formation and tracking metrics, from whole histories and sample by sample.

- P_T^form = Σ_{i<j} sqrt((1/l) Σ_{k=0}^{N} δ_ij(k)²), l = N + 1, with
  δ_ij(k) = ‖p_i(t_k) − p_j(t_k)‖ − ‖(x_i, y_i)(t_k) − (x_j, y_j)(t_k)‖
  (paper eq. "(8)" of section 4, as pinned by docs/paper-study.md; p are references);
- per-robot RMS and maximum position error;
- re-settling time: after each perturbation ends, the time until the robot's
  position error is within 5 cm and stays there until the next perturbation starts;
- V(t) = Σ_i e_iᵀ e_i, the paper's Lyapunov function;
- φ(t) = −Σ_i e_iᵀ c_i with c_i = (c_x, c_y, 0), the coupling power the proofs claim is zero.

:class:`MetricsAccumulator` computes the same quantities incrementally (the
supervisor node uses it); :func:`p_form` and friends work on whole histories.
"""

from __future__ import annotations

import math

import numpy as np

from .io import jsonable

SETTLE_TOLERANCE_M = 0.05


def pair_indices(m: int) -> np.ndarray:
    """(P, 2) pairs (i, j), i < j, 0-based, in the order (0,1), (0,2), ..., (m-2, m-1)."""
    return np.array([(i, j) for i in range(m) for j in range(i + 1, m)], dtype=np.int64).reshape(-1, 2)


def pair_distance_errors(pos, pos_ref, pairs=None) -> np.ndarray:
    """δ_ij = ‖p_ref,i − p_ref,j‖ − ‖p_i − p_j‖ for every pair i < j (or the given pairs).

    Parameters
    ----------
    pos, pos_ref : ndarray, shape (..., m, >=2)
        Positions (the first two components are used) and reference positions.
    pairs : ndarray of int, shape (P, 2), optional
        Default: every pair, :func:`pair_indices`.

    Returns
    -------
    ndarray, shape (..., P)
    """
    pos = np.asarray(pos, dtype=float)[..., :2]
    pos_ref = np.asarray(pos_ref, dtype=float)[..., :2]
    pr = pair_indices(pos.shape[-2]) if pairs is None else np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    dr = pos_ref[..., pr[:, 0], :] - pos_ref[..., pr[:, 1], :]
    da = pos[..., pr[:, 0], :] - pos[..., pr[:, 1], :]
    return np.sqrt(np.sum(dr * dr, -1)) - np.sqrt(np.sum(da * da, -1))


def p_form(q, q_ref, pairs=None) -> float:
    """P_T^form of a history.

    Parameters
    ----------
    q, q_ref : ndarray, shape (T, m, >=2)
    pairs : ndarray of int, shape (P, 2), optional
        Default: every pair.

    Returns
    -------
    float
        Σ over pairs of the RMS of δ_ij over the T = l samples (m).
    """
    d = pair_distance_errors(q, q_ref, pairs)
    return float(np.sum(np.sqrt(np.mean(d * d, axis=0))))


def position_errors(q, q_ref) -> np.ndarray:
    """(T, m) Euclidean position errors ‖p_ref − p‖ (m)."""
    d = np.asarray(q_ref, float)[..., :2] - np.asarray(q, float)[..., :2]
    return np.sqrt(np.sum(d * d, -1))


def rms_position_error(q, q_ref) -> np.ndarray:
    """(m,) RMS position error over the history (m)."""
    pe = position_errors(q, q_ref)
    return np.sqrt(np.mean(pe * pe, axis=0))


def max_position_error(q, q_ref) -> np.ndarray:
    """(m,) largest position error over the history (m)."""
    return np.max(position_errors(q, q_ref), axis=0)


def lyapunov(e) -> np.ndarray:
    """V = Σ_i e_iᵀ e_i; (T, m, 3) -> (T,)."""
    e = np.asarray(e, float)
    return np.sum(e * e, axis=(-1, -2))


def coupling_power(e, c) -> np.ndarray:
    """φ = −Σ_i e_iᵀ (c_x, c_y, 0); e (T', m, >=2), c (T', m, 2) -> (T',)."""
    e = np.asarray(e, float)[..., :2]
    return -np.sum(e * np.asarray(c, float), axis=(-1, -2))


def settle_windows(perturbations, steps: int):
    """For each perturbation, the step window [stop, next start or N] in which it must re-settle."""
    starts = sorted(p.start_step for p in perturbations)
    out = []
    for p in perturbations:
        later = [s for s in starts if s >= p.stop_step]
        out.append((p.stop_step, min(later) if later else steps))
    return out


def resettling_times(pos_err, ts_s: float, windows, tol: float = SETTLE_TOLERANCE_M) -> np.ndarray:
    """Re-settling time of every robot after every perturbation.

    Parameters
    ----------
    pos_err : ndarray, shape (T, m)
        Position errors.
    ts_s : float
    windows : list of (stop_step, end_step)
        From :func:`settle_windows`.
    tol : float
        The band (m), 5 cm by default.

    Returns
    -------
    ndarray, shape (n_perturbations, m)
        Seconds from the perturbation's end until the error enters the band for
        good (within the window); 0 if it never left; inf if it never settles.
    """
    pos_err = np.asarray(pos_err, float)
    out = np.full((len(windows), pos_err.shape[1]), np.inf)
    for n, (k0, k1) in enumerate(windows):
        k1 = min(k1, pos_err.shape[0] - 1)
        if k0 > k1:
            out[n] = np.nan
            continue
        seg = pos_err[k0 : k1 + 1]
        for i in range(seg.shape[1]):
            outside = np.nonzero(seg[:, i] > tol)[0]
            if outside.size == 0:
                out[n, i] = 0.0
            elif outside[-1] < seg.shape[0] - 1:
                out[n, i] = (outside[-1] + 1) * ts_s
    return out


class MetricsAccumulator:
    """The metrics above, accumulated one sample at a time (memory O(m²), no histories).

    Parameters
    ----------
    m : int
        Number of robots.
    ts_s : float
    windows : list of (stop_step, end_step), optional
        Re-settling windows (:func:`settle_windows`).
    """

    def __init__(self, m: int, ts_s: float, windows=(), pairs=None):
        self.m = m
        self.ts_s = ts_s
        self.pairs = pair_indices(m) if pairs is None else np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        self.samples = 0
        self.sum_delta2 = np.zeros(len(self.pairs))
        self.sum_pos2 = np.zeros(m)
        self.max_pos = np.zeros(m)
        self.windows = list(windows)
        self._last_out = np.full((len(self.windows), m), -1, dtype=np.int64)
        self._seen_end = np.zeros(len(self.windows), dtype=bool)
        self.last_delta = np.zeros(len(self.pairs))
        self.last_v = 0.0
        self.last_phi = 0.0

    def update(self, k: int, pos, pos_ref, e=None, c=None) -> None:
        """Add sample k: positions (m, >=2), reference positions (m, >=2), errors (m, 3), coupling (m, 2)."""
        d = pair_distance_errors(pos, pos_ref, self.pairs)
        self.last_delta = d
        self.sum_delta2 += d * d
        pe = position_errors(pos, pos_ref)
        self.sum_pos2 += pe * pe
        self.max_pos = np.maximum(self.max_pos, pe)
        for n, (k0, k1) in enumerate(self.windows):
            if k0 <= k <= k1:
                self._last_out[n] = np.where(pe > SETTLE_TOLERANCE_M, k - k0, self._last_out[n])
                if k == k1:
                    self._seen_end[n] = True
        if e is not None:
            self.last_v = float(lyapunov(e))
        if e is not None and c is not None:
            self.last_phi = float(coupling_power(e, c))
        self.samples += 1

    def p_form(self) -> float:
        if not self.samples:
            return math.nan
        return float(np.sum(np.sqrt(self.sum_delta2 / self.samples)))

    def rms_position_error(self) -> np.ndarray:
        return np.sqrt(self.sum_pos2 / max(self.samples, 1))

    def resettling_times(self) -> np.ndarray:
        """As :func:`resettling_times`; windows not yet finished give inf if still outside the band."""
        out = np.where(self._last_out < 0, 0.0, (self._last_out + 1) * self.ts_s)
        for n, (k0, k1) in enumerate(self.windows):
            if self._seen_end[n]:
                out[n] = np.where(self._last_out[n] == k1 - k0, np.inf, out[n])
            elif self.samples <= k0:
                out[n] = np.nan
        return out


def gaps_text(gaps: dict) -> str:
    """'robot 2 150..260 (111 samples); robot 3 ...' of gaps {robot (1-based): [(first, last), ...]}."""
    return "; ".join(
        f"robot {r} " + ", ".join(f"{a}..{b}" for a, b in rs) + f" ({sum(b - a + 1 for a, b in rs)} samples)"
        for r, rs in sorted(gaps.items(), key=lambda x: int(x[0]))
    )


def complete_samples(result):
    """The samples P_T^form is taken over: ``...`` (all) unless ``result.meta['gaps']`` says samples are
    missing (a recorded real-time run), then the (T,) mask of the samples where every robot's pose and
    tracking error are there, the samples the supervisor's running metrics use."""
    if not result.meta.get("gaps"):
        return Ellipsis
    return np.all(
        np.isfinite(result.q[..., 0]) & np.isfinite(result.e[..., 0]) & np.isfinite(result.q_ref[..., 0]), axis=1
    )


def summarize(result, perturbations=None, ts_s: float | None = None, pairs=None) -> dict:
    """Summary of a Result: p_form, per-robot RMS and max error, re-settling times.

    ``p_form`` and the per-robot RMS and maximum errors are taken over the samples where every robot is
    present (:func:`complete_samples`: all of them unless the Result records gaps), ``complete_samples``
    says how many those are.

    Parameters
    ----------
    result : Result
    perturbations : sequence of Perturbation, optional
        The scenario's; re-settling times are computed for each.
    pairs : ndarray of int, shape (P, 2), optional
        The pairs P_T^form sums over (``Scenario.metric_pairs``); default every pair.
    ts_s : float, optional
        Sampling time (taken from ``result.t`` if not given).
    """
    q, qr = result.q, result.q_ref
    ts = ts_s if ts_s is not None else (float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0)
    complete = complete_samples(result)
    qc, qrc = (q, qr) if complete is Ellipsis else (q[complete], qr[complete])
    some = qc.shape[0] > 0
    nan_m = [math.nan] * q.shape[1]
    out = {
        "p_form": p_form(qc, qrc, pairs) if some else math.nan,
        "samples": int(q.shape[0]),
        "complete_samples": int(qc.shape[0]),
        "rms_position_error_m": rms_position_error(qc, qrc).tolist() if some else nan_m,
        "max_position_error_m": max_position_error(qc, qrc).tolist() if some else nan_m,
        "status": result.meta.get("status", "completed"),
    }
    if result.meta.get("message"):
        out["message"] = result.meta["message"]
    if perturbations:
        steps = int(result.meta.get("scenario", {}).get("time", {}).get("steps", q.shape[0] - 1))
        windows = settle_windows(perturbations, steps)
        rs = resettling_times(position_errors(q, qr), ts, windows)
        out["resettling_time_s"] = [
            {
                "robot": p.robot + 1,
                "start_step": p.start_step,
                "stop_step": p.stop_step,
                "perturbed_robot_s": _num(rs[n, p.robot]),
                "fleet_max_s": _num(np.max(rs[n])),
            }
            for n, p in enumerate(perturbations)
        ]
        out["resettling_time_per_robot_s"] = [[_num(x) for x in row] for row in rs]
    return out


def robot_table(summary: dict, labels, label_width: int = 8) -> list[str]:
    """Per-robot lines of a :func:`summarize` result: RMS and max error, re-settling after each perturbation.

    ``labels`` names each robot's type (model names or letters); "never" marks a robot that did not re-settle.
    """

    def cell(v, spec):
        if v is None:
            return "-"
        if v == "inf":
            return "never"
        return format(v, spec) if isinstance(v, (int, float)) else str(v)

    pert = summary.get("resettling_time_s", [])
    hdr = f"{'robot':>5} {'type':>{label_width}} {'RMS err (m)':>12} {'max err (m)':>12}"
    for p in pert:
        hdr += f" {'settle r' + str(p['robot']) + '@' + str(p['stop_step']) + ' (s)':>18}"
    lines = [hdr]
    per = summary.get("resettling_time_per_robot_s", [])
    for i, label in enumerate(labels):
        row = (
            f"{i + 1:>5} {label:>{label_width}} {cell(summary['rms_position_error_m'][i], '12.6f'):>12} "
            f"{cell(summary['max_position_error_m'][i], '12.6f'):>12}"
        )
        for n in range(len(pert)):
            row += f" {cell(per[n][i], '.2f'):>18}"
        lines.append(row)
    return lines


def _num(x):
    """A number for a JSON summary: :func:`~mixed_coord.core.io.jsonable`'s rule (nan -> None, ±inf -> "±inf")."""
    return jsonable(float(x))
