"""Frozen-time spectral radii of the linearised sampled loop, delay margins, and their nonlinear check.

The delay margin of a coupling law is the largest uniform delay d (samples) such that the
linearisation is stable (largest frozen-time spectral radius < 1) for every delay 0, 1, …, d; it
is searched by a scan from d = 0 upwards that stops at the first unstable delay. Two shortcuts,
both exact statements about the linearisation, end a scan early:

- the coupling's first-order effect M = Σ_l E_l S_j is exactly zero (the paper's law: its terms
  are quadratic in the errors): the linearisation does not depend on the delay at all;
- a small-gain bound max_{|z|=1} ρ((zI − A)⁻¹M) < 1 at every sample with ρ(A) < 1
  (:func:`~mixed_coord.analysis.linear.delay_independent_bound`): stable for every uniform delay.

:func:`nonlinear_check` then runs the nonlinear closed loop (the engines, no perturbations) at a
delay with a small initial offset and with none, and measures the growth rate of their difference.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.scenario import Scenario
from .linear import (DENSE_MAX_STATES, StepMap, delay_independent_bound, frozen_blocks, is_stable,
                     predict_rotations, sample_grid, spectral_radius)
from .variants import uniform_delay_overrides, variant


class FrozenLoop:
    """Frozen-time Jacobian blocks of one scenario and law at a grid of samples (cached per link pattern)."""

    def __init__(self, sc: Scenario, law: str | None = None, times=None, grid: int = 60):
        self.sc = sc
        self.law = law or sc.coupling_law
        self.times = np.asarray(sample_grid(sc, grid) if times is None else times, dtype=np.int64)
        self._blocks: dict = {}

    def present(self, delays) -> np.ndarray:
        """Links whose term is in the law at these delays (drop-after-age drops links older than max age)."""
        ch = self.sc.channels
        if ch.stale_policy == "drop-after-age":
            return np.array([d <= ch.max_age_samples for d in delays], dtype=bool)
        return np.ones(len(delays), dtype=bool)

    def blocks(self, delays) -> list:
        key = tuple(self.present(delays))
        if key not in self._blocks:
            step = StepMap(self.sc, self.law, np.array(key, dtype=bool))
            self._blocks[key] = [frozen_blocks(step, int(k)) for k in self.times]
        return self._blocks[key]

    def rotations(self, k: int, delays):
        return predict_rotations(self.sc, int(k), delays) if self.sc.channels.stale_policy == "predict" else None

    def radii(self, delays, at=None) -> np.ndarray:
        """Frozen-time spectral radius at each grid sample (or at grid positions ``at``)."""
        bl = self.blocks(delays)
        idx = range(len(bl)) if at is None else at
        return np.array([spectral_radius(bl[i], delays, self.rotations(bl[i].k, delays)) for i in idx])

    def coupling_first_order_zero(self) -> bool:
        """Whether every E_l S_j (the coupling's linear effect) is exactly zero at every grid sample."""
        L = len(self.sc.topology.links)
        for b in self.blocks([0] * L):
            if np.any(b.E):
                return False
        return True


def delay_margin(loop: FrozenLoop, max_delay: int = 200) -> dict:
    """The largest uniform delay for which the frozen-time linearisation stays stable at every grid sample.

    Returns
    -------
    dict
        ``law``, ``margin_samples`` (None if unstable already at d = 0, or if no delay up to
        ``max_delay`` destabilises: then ``found`` is False), ``margin_s``, ``first_unstable``,
        ``rho_at_margin`` and ``rho_at_next`` (largest frozen-time ρ at d and d + 1, where computed),
        ``reason`` (a sentence), ``scanned_to``, ``rho_by_delay`` (largest ρ for each scanned d where the
        buffer is small enough for dense eigenvalues).
    """
    sc = loop.sc
    L = len(sc.topology.links)
    out = {"law": loop.law, "max_delay": int(max_delay), "grid_samples": int(loop.times.size)}
    if L == 0:
        rho = float(loop.radii([]).max())
        out.update(found=False, margin_samples=None, margin_s=None, first_unstable=None, rho_at_margin=rho,
                   rho_at_next=None, scanned_to=None, rho_by_delay={},
                   reason="the graph has no links: there is no delay to destabilise")
        return out
    rho0 = loop.radii([0] * L)
    by_d = {0: float(rho0.max())}
    if rho0.max() >= 1.0:
        out.update(found=True, margin_samples=None, margin_s=None, first_unstable=0, rho_at_margin=None,
                   rho_at_next=float(rho0.max()), scanned_to=0, rho_by_delay=by_d,
                   reason=f"the linearisation is unstable already without delay (largest frozen-time ρ = "
                          f"{rho0.max():.6f} at t = {loop.times[int(np.argmax(rho0))] * sc.ts_s:g} s)")
        return out
    if loop.coupling_first_order_zero() and sc.channels.stale_policy != "drop-after-age":
        out.update(found=False, margin_samples=None, margin_s=None, first_unstable=None,
                   rho_at_margin=float(rho0.max()), rho_at_next=None, scanned_to=int(max_delay),
                   rho_by_delay=by_d,
                   reason=f"none found up to {max_delay} samples: the coupling law vanishes to first order "
                          "(∂c/∂e = 0 at zero error), so the linearisation is the uncoupled loop whatever the "
                          f"delay (largest frozen-time ρ = {rho0.max():.6f} for every d)")
        return out
    if sc.channels.stale_policy != "drop-after-age":
        bound = max(delay_independent_bound(b) for b in loop.blocks([1] * L))
        out["small_gain_bound"] = float(bound)
        if bound < 1.0:
            out.update(found=False, margin_samples=None, margin_s=None, first_unstable=None,
                       rho_at_margin=None, rho_at_next=None, scanned_to=int(max_delay), rho_by_delay=by_d,
                       reason=f"none found up to {max_delay} samples, and none exists: stable for every uniform "
                              f"delay (ρ(A) < 1 and max over |z| = 1 of ρ((zI − A)⁻¹M) = {bound:.4f} < 1 at every "
                              "grid sample)")
            return out
    order = list(np.argsort(-rho0))
    prev_ok = 0
    for d in range(1, int(max_delay) + 1):
        delays = [d] * L
        bl = loop.blocks(delays)
        bad = None
        radii = []
        for i in order:
            ok, rho = is_stable(bl[i], delays, loop.rotations(bl[i].k, delays))
            if rho is not None:
                radii.append(rho)
            if not ok:
                bad = i
                break
        if radii and bad is None:
            by_d[d] = float(max(radii))
        if bad is not None:
            order.remove(bad)
            order.insert(0, bad)
            nxt = _rho_report(loop, delays, [bad])
            at_m = _rho_report(loop, [prev_ok] * L, None if _dense(sc, prev_ok) else [bad])
            out.update(found=True, margin_samples=prev_ok, margin_s=prev_ok * sc.ts_s, first_unstable=d,
                       rho_at_margin=at_m, rho_at_next=nxt, scanned_to=d, rho_by_delay=by_d,
                       unstable_at_t_s=float(loop.times[bad] * sc.ts_s),
                       reason=f"stable for d = 0..{prev_ok}, unstable at d = {d} samples "
                              f"(first at t = {loop.times[bad] * sc.ts_s:g} s)")
            return out
        prev_ok = d
    out.update(found=False, margin_samples=None, margin_s=None, first_unstable=None,
               rho_at_margin=_rho_report(loop, [int(max_delay)] * L, None if _dense(sc, max_delay) else [0]),
               rho_at_next=None, scanned_to=int(max_delay), rho_by_delay=by_d,
               reason=f"none found up to {max_delay} samples ({max_delay * sc.ts_s:g} s): every scanned delay "
                      "is stable at every grid sample")
    return out


def _dense(sc: Scenario, d: int) -> bool:
    return 3 * sc.m + 2 * sc.m * d <= DENSE_MAX_STATES


def _rho_report(loop: FrozenLoop, delays, at):
    """Largest frozen-time ρ over the grid (or at grid positions ``at`` where the buffer is long)."""
    return float(loop.radii(delays, at).max())


def _fit_slope(y) -> float:
    x = np.arange(y.size, dtype=float)
    x -= x.mean()
    return float(np.sum(x * (y - y.mean())) / np.sum(x * x))


def nonlinear_check(sc: Scenario, law: str, d: int, steps: int, offset_m: float = 1e-3) -> dict:
    """Growth rate of a small deviation in the nonlinear closed loop at a uniform delay of d samples.

    Two reference-engine runs of the scenario (law ``law``, delay d on every link, no jitter or loss,
    no perturbations, ``steps`` samples): one from the reference poses plus position offsets of
    ``offset_m`` (golden-angle directions, so that every mode of the fleet is excited) and heading
    offsets of up to ``offset_m`` rad, one from the reference poses. Their difference
    δ(t) = max_i ‖p_i − p'_i‖ removes the small forced error of the sampled reference (the ZOH does not
    land exactly on a curved reference) and grows or decays at the loop's rate. The growth rate is
    the least-squares slope of log δ per sample over the second half of the samples before δ leaves
    [1e-13, 0.1] m or either run stops.

    Returns
    -------
    dict
        ``delay_samples``, ``steps``, ``growth_per_sample``, ``verdict`` ('converging' or
        'diverging'), ``status`` of both runs, ``final_difference_m``, ``fit_samples``.
    """
    from ..sim.engine import simulate

    m = sc.m
    ang = 2.399963 * np.arange(m) + 0.3          # golden-angle directions: no mode of the fleet is missed
    dirs = np.stack([np.cos(ang), np.sin(ang)], -1)
    th0 = sc.reference.q_ref[0, :, 2]
    base = {**uniform_delay_overrides(sc, d), "coupling.law": law, "perturbations": [], "time.steps": int(steps)}
    s_off = variant(sc, {**base, "robots.initial_offsets_m": (offset_m * dirs).tolist(),
                         "robots.initial_heading": (th0 + offset_m * np.cos(1.7 * np.arange(m) + 0.5)).tolist()})
    s_nom = variant(sc, {**base, "robots.initial_offsets_m": np.zeros((m, 2)).tolist(),
                         "robots.initial_heading": th0.tolist()})
    r1, r0 = simulate(s_off), simulate(s_nom)
    n = min(r1.q.shape[0], r0.q.shape[0])
    diff = np.max(np.linalg.norm(r1.q[:n, :, :2] - r0.q[:n, :, :2], axis=-1), axis=-1)
    keep = np.nonzero((diff > 0.1) | (diff < 1e-13) | ~np.isfinite(diff))[0]
    stop = int(keep[0]) if keep.size else n
    stop = max(stop, 4)
    seg = diff[stop // 2:stop]
    seg = seg[np.isfinite(seg) & (seg > 0)]
    slope = _fit_slope(np.log(seg)) if seg.size >= 3 else float("nan")
    status = [r1.meta.get("status", "completed"), r0.meta.get("status", "completed")]
    diverging = (slope > 0) or ("diverged" in status) or (diff[min(stop, n - 1)] > 0.1)
    return {"delay_samples": int(d), "tau_s": d * sc.ts_s, "steps": int(steps), "offset_m": offset_m,
            "growth_per_sample": slope, "verdict": "diverging" if diverging else "converging",
            "status": status, "final_difference_m": float(diff[n - 1]), "fit_samples": int(seg.size),
            "fit_window": [int(stop // 2), int(stop)]}


def check_steps_for(rho_values, minimum: int = 1000, maximum: int = 6000) -> int:
    """Samples enough for a growth or decay of e^8 at the slowest of the given rates (bounded)."""
    rates = [abs(math.log(r)) for r in rho_values if r is not None and r > 0 and r != 1.0]
    if not rates:
        return minimum
    return int(min(maximum, max(minimum, math.ceil(16.0 / min(rates)))))


def check_margin(sc: Scenario, margin: dict, steps: int | None = None) -> dict | None:
    """Nonlinear runs at the margin and one sample beyond it; None where there is no margin to check."""
    d = margin.get("margin_samples")
    if not margin.get("found") or d is None:
        return None
    n = steps or check_steps_for([margin.get("rho_at_margin"), margin.get("rho_at_next")])
    at = nonlinear_check(sc, margin["law"], d, n)
    nxt = nonlinear_check(sc, margin["law"], d + 1, n)
    for run, rho in ((at, margin.get("rho_at_margin")), (nxt, margin.get("rho_at_next"))):
        run["log_rho"] = math.log(rho) if rho else None
        # e^(N log ρ): what the frozen-time rate predicts over the run; |N log ρ| < 2 cannot be told apart
        run["predicted_log_growth"] = n * run["log_rho"] if run["log_rho"] is not None else None
        run["resolvable"] = run["predicted_log_growth"] is not None and abs(run["predicted_log_growth"]) >= 2.0
    sep = at["verdict"] == "converging" and nxt["verdict"] == "diverging"
    return {"at_margin": at, "beyond": nxt, "separates": sep}
