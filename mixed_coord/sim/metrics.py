"""The metrics of a batch (:class:`BatchMetrics`), finished from the sums the engines accumulate.

Both the numpy engine (:mod:`mixed_coord.sim.batched`) and the compiled kernel
(:mod:`mixed_coord.sim.kernel`) accumulate, per member, the sums of the squared
position errors and of the squared pair-distance errors, the largest squared
position error and the last step outside the settling band in every window;
:func:`finish_metrics` turns them into the metrics of
:mod:`mixed_coord.core.metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


def settle_threshold(tol: float) -> float:
    """The largest double v with sqrt(v) <= tol, so that sqrt(p) > tol exactly when p > v (sqrt is monotone)."""
    v = tol * tol
    while np.sqrt(np.nextafter(v, np.inf)) <= tol:
        v = np.nextafter(v, np.inf)
    while np.sqrt(v) > tol:
        v = np.nextafter(v, -np.inf)
    return float(v)


def divergence_message(robot: int, step: int, ts_s: float, finite: bool, dist: float, max_error_m: float) -> str:
    """The message of a member that stopped (``robot`` 0-based), as the reference engine words it."""
    reason = (
        "its state is not finite"
        if not finite
        else f"its position error {dist:.4g} m exceeds safety.max_error_m = {max_error_m} m"
    )
    return f"robot {robot + 1} diverged at t = {step * ts_s:.4f} s (step {step}): {reason}"


def finish_metrics(plan, sum_d2, sum_pe2, max_pe2, samples, last_out, status, message) -> BatchMetrics:
    """BatchMetrics from the accumulated sums of a :class:`~mixed_coord.sim.plan.Plan`'s members.

    ``sum_d2`` (B, P): Σ_k δ²; ``sum_pe2``, ``max_pe2`` (B, m): Σ_k |p_ref − p|² and its largest term;
    ``samples`` (B,): samples counted; ``last_out[b, n, i]``: the last step offset within perturbation
    window n at which robot i was outside the 5 cm band (-1: never).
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
    return BatchMetrics(
        np.sum(np.sqrt(sum_d2 / n), -1), np.sqrt(sum_pe2 / n), np.sqrt(max_pe2), rts, samples, status, message
    )
