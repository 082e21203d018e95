"""Delay margins of the linearised sampled loop, and their nonlinear check.

The delay margin of a coupling law (:func:`delay_margin`) is the largest uniform delay d (samples)
such that the time-varying linearisation about the reference is stable for every delay 0, 1, …, d:
its largest Lyapunov exponent λ_max = log ρ(Φ)/H < 0, Φ the monodromy matrix over the reference
period (:mod:`~mixed_coord.analysis.floquet`). It is searched by a scan from d = 0 upwards (several
delays per pass over the samples) that stops at the first d with λ_max >= 0. Two shortcuts end a
scan early:

- the coupling's first-order effect E_l S_j is exactly zero at every sample (the paper's law: its
  terms are quadratic in the errors): the linearisation does not depend on the delay at all (exact);
- a small-gain bound max_{|z|=1} ρ((zI − A)⁻¹M) < 1 with ρ(A) < 1 at every frozen-time grid sample
  (:func:`~mixed_coord.analysis.linear.delay_independent_bound`): stable for every uniform delay. Exact
  for a time-invariant loop; for a time-varying one it is a frozen-time statement, so the scan ends
  there only if λ_max < 0 also at the spot-checked delays 1, 2, 4, 8, … (and says so).

The frozen-time margin (:func:`frozen_delay_margin`: largest frozen-time spectral radius < 1 at a grid
of samples) is kept next to it as extra information.

:func:`nonlinear_check` then runs the nonlinear closed loop (the reference engine, no perturbations) at a
delay with a small initial offset and with none, and measures the growth rate of their difference
(per period, where the reference is periodic), which :func:`check_margin` compares with λ_max.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.scenario import Scenario
from .floquet import PeriodicLoop, single_thread_blas
from .linear import (
    DENSE_MAX_STATES,
    StepMap,
    delay_independent_bound,
    frozen_blocks,
    is_stable,
    predict_rotations,
    sample_grid,
    spectral_radius,
)
from .variants import uniform_delay_overrides, variant

#: Angles on |z| = 1 of the small-gain bound's first grid (refined around its largest values).
SMALL_GAIN_POINTS = 1024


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


def frozen_delay_margin(loop: FrozenLoop, max_delay: int = 200) -> dict:
    """The largest uniform delay for which the FROZEN-TIME linearisation stays stable at every grid sample
    (extra information next to :func:`delay_margin`, which decides on the time-varying loop).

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
        out.update(
            found=False,
            margin_samples=None,
            margin_s=None,
            first_unstable=None,
            rho_at_margin=rho,
            rho_at_next=None,
            scanned_to=None,
            rho_by_delay={},
            reason="the graph has no links: there is no delay to destabilise",
        )
        return out
    rho0 = loop.radii([0] * L)
    by_d = {0: float(rho0.max())}
    if rho0.max() >= 1.0:
        out.update(
            found=True,
            margin_samples=None,
            margin_s=None,
            first_unstable=0,
            rho_at_margin=None,
            rho_at_next=float(rho0.max()),
            scanned_to=0,
            rho_by_delay=by_d,
            reason=f"the linearisation is unstable already without delay (largest frozen-time ρ = "
            f"{rho0.max():.6f} at t = {loop.times[int(np.argmax(rho0))] * sc.ts_s:g} s)",
        )
        return out
    if loop.coupling_first_order_zero() and sc.channels.stale_policy != "drop-after-age":
        out.update(
            found=False,
            margin_samples=None,
            margin_s=None,
            first_unstable=None,
            rho_at_margin=float(rho0.max()),
            rho_at_next=None,
            scanned_to=int(max_delay),
            rho_by_delay=by_d,
            reason=f"none found up to {max_delay} samples: the coupling law vanishes to first order "
            "(∂c/∂e = 0 at zero error), so the linearisation is the uncoupled loop whatever the "
            f"delay (largest frozen-time ρ = {rho0.max():.6f} for every d)",
        )
        return out
    if sc.channels.stale_policy != "drop-after-age":
        bound = max(delay_independent_bound(b, SMALL_GAIN_POINTS) for b in loop.blocks([1] * L))
        out["small_gain_bound"] = float(bound)
        if bound < 1.0:
            out.update(
                found=False,
                margin_samples=None,
                margin_s=None,
                first_unstable=None,
                rho_at_margin=None,
                rho_at_next=None,
                scanned_to=int(max_delay),
                rho_by_delay=by_d,
                reason=f"none found up to {max_delay} samples, and none exists: stable for every uniform "
                f"delay (ρ(A) < 1 and max over |z| = 1 of ρ((zI − A)⁻¹M) = {bound:.4f} < 1 at every "
                "grid sample)",
            )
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
            out.update(
                found=True,
                margin_samples=prev_ok,
                margin_s=prev_ok * sc.ts_s,
                first_unstable=d,
                rho_at_margin=at_m,
                rho_at_next=nxt,
                scanned_to=d,
                rho_by_delay=by_d,
                unstable_at_t_s=float(loop.times[bad] * sc.ts_s),
                reason=f"stable for d = 0..{prev_ok}, unstable at d = {d} samples "
                f"(first at t = {loop.times[bad] * sc.ts_s:g} s)",
            )
            return out
        prev_ok = d
    out.update(
        found=False,
        margin_samples=None,
        margin_s=None,
        first_unstable=None,
        rho_at_margin=_rho_report(loop, [int(max_delay)] * L, None if _dense(sc, max_delay) else [0]),
        rho_at_next=None,
        scanned_to=int(max_delay),
        rho_by_delay=by_d,
        reason=f"none found up to {max_delay} samples ({max_delay * sc.ts_s:g} s): every scanned delay "
        "is stable at every grid sample",
    )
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


#: Initial offset (m, and rad for headings) of the nonlinear check.
CHECK_OFFSET = 1e-5
#: The check's difference leaves the fit when it drops below this (m; rounding) or exceeds 0.1 m.
CHECK_FLOOR = 1e-13


def nonlinear_check(
    sc: Scenario, law: str, d: int, steps: int, offset_m: float = CHECK_OFFSET, period: int | None = None
) -> dict:
    """Growth rate of a small deviation in the nonlinear closed loop at a uniform delay of d samples.

    Two reference-engine runs of the scenario (law ``law``, delay d on every link, no jitter or loss,
    no perturbations, ``steps`` samples): one from the reference poses plus position offsets of
    ``offset_m`` (golden-angle directions, so that every mode of the fleet is excited) and heading
    offsets of up to ``offset_m`` rad, one from the reference poses. Their difference
    δ(t) = max_i ‖p_i − p'_i‖ removes the small forced error of the sampled reference (the ZOH does not
    land exactly on a curved reference) and grows or decays at the loop's rate. The fit uses the
    samples before δ leaves [1e-13, 0.1] m or either run stops. With ``period`` H (a periodic
    reference) and at least three whole periods in the fit, the growth rate is the least-squares
    slope of the per-period means of log δ over periods 1, 2, … (period 0 is the transient), divided
    by H: a periodic modulation of the Floquet solution cancels in the means. Otherwise it is the
    least-squares slope of log δ per sample over the second half of the samples.

    Returns
    -------
    dict
        ``delay_samples``, ``steps``, ``growth_per_sample``, ``method`` ('period means' or 'slope'),
        ``slope_second_half`` (the plain slope, for comparison), ``verdict`` ('converging' or
        'diverging'), ``status`` of both runs, ``final_difference_m``, ``fit_window``, ``fit_samples``.
    """
    from ..sim.engine import simulate

    m = sc.m
    ang = 2.399963 * np.arange(m) + 0.3  # golden-angle directions: no mode of the fleet is missed
    dirs = np.stack([np.cos(ang), np.sin(ang)], -1)
    th0 = sc.reference.q_ref[0, :, 2]
    base = {**uniform_delay_overrides(sc, d), "coupling.law": law, "perturbations": [], "time.steps": int(steps)}
    s_off = variant(
        sc,
        {
            **base,
            "robots.initial_offsets_m": (offset_m * dirs).tolist(),
            "robots.initial_heading": (th0 + offset_m * np.cos(1.7 * np.arange(m) + 0.5)).tolist(),
        },
    )
    s_nom = variant(
        sc, {**base, "robots.initial_offsets_m": np.zeros((m, 2)).tolist(), "robots.initial_heading": th0.tolist()}
    )
    r1, r0 = simulate(s_off), simulate(s_nom)
    n = min(r1.q.shape[0], r0.q.shape[0])
    diff = np.max(np.linalg.norm(r1.q[:n, :, :2] - r0.q[:n, :, :2], axis=-1), axis=-1)
    keep = np.nonzero((diff > 0.1) | (diff < CHECK_FLOOR) | ~np.isfinite(diff))[0]
    stop = int(keep[0]) if keep.size else n
    stop = max(stop, 4)
    seg = diff[stop // 2 : stop]
    seg = seg[np.isfinite(seg) & (seg > 0)]
    slope_half = _fit_slope(np.log(seg)) if seg.size >= 3 else float("nan")
    method, window, fit_n = "slope", [int(stop // 2), int(stop)], int(seg.size)
    slope = slope_half
    if period and stop // int(period) >= 3:
        H = int(period)
        P = stop // H
        means = np.array([np.mean(np.log(diff[j * H : (j + 1) * H])) for j in range(1, P)])
        slope = _fit_slope(means) / H
        method, window, fit_n = "period means", [H, P * H], (P - 1) * H
    status = [r1.meta.get("status", "completed"), r0.meta.get("status", "completed")]
    diverging = (slope > 0) or ("diverged" in status) or (diff[min(stop, n - 1)] > 0.1)
    return {
        "delay_samples": int(d),
        "tau_s": d * sc.ts_s,
        "steps": int(steps),
        "offset_m": offset_m,
        "growth_per_sample": slope,
        "method": method,
        "slope_second_half": slope_half,
        "verdict": "diverging" if diverging else "converging",
        "status": status,
        "final_difference_m": float(diff[n - 1]),
        "fit_samples": fit_n,
        "fit_window": window,
        "period_samples": int(period) if period else None,
    }


#: Nonlinear check length: at least this many periods of a periodic reference ...
CHECK_PERIODS = 3
#: ... and at most this many samples per run.
CHECK_MAX_STEPS = 36_000


def check_steps_for(lambdas, period: int | None = None, minimum: int = 1000, maximum: int = CHECK_MAX_STEPS) -> int:
    """Samples per check run: enough for e^8 growth or decay at the slowest of the rates ``lambdas``
    (per sample), and with a periodic reference a whole number of periods, at least :data:`CHECK_PERIODS`;
    between ``minimum`` and ``maximum`` (rounded down to whole periods)."""
    rates = [abs(x) for x in lambdas if x is not None and math.isfinite(x) and x != 0.0]
    want = math.ceil(8.0 / min(rates)) if rates else minimum
    if period:
        H = int(period)
        per = max(CHECK_PERIODS, math.ceil(want / H) + 1)
        per = min(per, max(CHECK_PERIODS, maximum // H))
        return int(per * H)
    return int(min(maximum, max(minimum, want)))


def check_margin(
    sc: Scenario,
    margin: dict,
    steps: int | None = None,
    offset_m: float = CHECK_OFFSET,
    max_steps: int = CHECK_MAX_STEPS,
) -> dict | None:
    """Nonlinear runs at the margin and one sample beyond it; None where there is no margin to check.

    Each run's measured growth per sample is set beside λ_max of the linearised loop at its delay
    (``lambda``); ``resolvable`` says whether λ_max predicts at least e^0.5 growth or decay over the
    fitted samples (below that, rounding of the fit and the nonlinear terms can decide the sign).
    """
    d = margin.get("margin_samples")
    if not margin.get("found") or d is None:
        return None
    H = margin.get("horizon_samples") if margin.get("periodic") else None
    lam = (margin.get("lambda_at_margin"), margin.get("lambda_beyond"))
    n = int(steps) if steps else check_steps_for(lam, H, maximum=max_steps)
    at = nonlinear_check(sc, margin["law"], d, n, offset_m, H)
    nxt = nonlinear_check(sc, margin["law"], d + 1, n, offset_m, H)
    for run, x in ((at, lam[0]), (nxt, lam[1])):
        run["lambda"] = x
        run["log_rho"] = x  # the name of the older reports: log of the mean growth per sample
        run["predicted_log_growth"] = x * run["fit_samples"] if x is not None else None
        run["resolvable"] = run["predicted_log_growth"] is not None and abs(run["predicted_log_growth"]) >= 0.5
        g = run["growth_per_sample"]
        run["relative_difference"] = abs(g - x) / abs(x) if x and g is not None and math.isfinite(g) else None
    sep = at["verdict"] == "converging" and nxt["verdict"] == "diverging"
    return {"at_margin": at, "beyond": nxt, "separates": sep, "steps": n}


#: The scan stops before a buffer would make the monodromy matrix larger than this many states.
MAX_STATES = 500
#: Delays per pass over the samples in the scan.
SCAN_BATCH = 8


def _states(sc: Scenario, d: int) -> int:
    return 3 * sc.m + 2 * sc.m * int(d)


def _time_invariant(blocks) -> bool:
    for X in blocks:
        if X.size and np.max(np.ptp(X, axis=0)) > 1e-9 * max(1.0, float(np.max(np.abs(X)))):
            return False
    return True


def delay_margin(
    target,
    law: str | None = None,
    max_delay: int = 200,
    grid: int = 60,
    check: bool = True,
    check_steps: int | None = None,
    frozen: bool = True,
    max_states: int = MAX_STATES,
    check_max_steps: int | None = None,
) -> dict:
    """The largest uniform delay for which the time-varying linearisation has λ_max < 0 for every 0..d.

    Parameters
    ----------
    target : Scenario or FrozenLoop
        The scenario (a :class:`FrozenLoop` gives its scenario, law and frozen-time grid).
    law : str, optional
        Coupling law; the scenario's (or the loop's) by default.
    max_delay : int
        Largest delay scanned (samples).
    grid : int
        Frozen-time grid samples for the small-gain bound and the frozen-time numbers.
    check : bool
        Also run :func:`check_margin` (nonlinear runs at the margin and one beyond).
    check_steps : int, optional
        Samples per check run (default :func:`check_steps_for`, at most ``check_max_steps``).
    check_max_steps : int, optional
        Default :data:`CHECK_PERIODS` periods of a periodic reference (else 6000 samples), which keeps a
        call of the paper scenario near 30 s; ``mixed-coord analyze`` passes :data:`CHECK_MAX_STEPS`.
    frozen : bool
        Also compute the frozen-time margin (:func:`frozen_delay_margin`, extra information).
    max_states : int
        The scan stops before the monodromy matrix would exceed this many states.

    Returns
    -------
    dict
        ``law``, ``found`` (a destabilising delay was found), ``margin_samples`` (None if unstable at
        d = 0 or if none was found), ``margin_s``, ``first_unstable``, ``lambda_at_margin`` and
        ``lambda_beyond`` (λ_max per sample at d and d + 1), ``rho_at_margin`` / ``rho_beyond`` (the
        mean growth per sample ρ̄ = e^{λ_max}; ``rho_at_next`` = ``rho_beyond``), ``searched_up_to``
        (= ``scanned_to``), ``lambda_by_delay``, ``horizon_samples``, ``periodic``, ``reason``;
        ``frozen`` (the frozen-time margin's numbers) if asked; with ``check``: ``check`` (as
        :func:`check_margin`), ``nonlinear_at_margin``, ``nonlinear_beyond`` (verdict and measured
        rate, as text) and ``separates`` (bool, None where there is nothing to check).
    """
    import time

    t0 = time.perf_counter()
    if isinstance(target, FrozenLoop):
        sc, law, floop = target.sc, law or target.law, target
    else:
        sc, law = target, law or target.coupling_law
        floop = FrozenLoop(sc, law, grid=grid)
    pl = PeriodicLoop(sc, law)
    L = len(sc.topology.links)
    out = {
        "law": law,
        "method": "monodromy (Floquet) of the time-varying linearisation",
        "max_delay": int(max_delay),
        "horizon_samples": pl.H,
        "periodic": pl.periodic,
        "period_s": pl.period_s,
        "horizon_note": pl.note,
        "found": False,
        "margin_samples": None,
        "margin_s": None,
        "first_unstable": None,
        "lambda_at_margin": None,
        "lambda_beyond": None,
        "searched_up_to": None,
        "lambda_by_delay": {},
    }
    horizon_txt = (
        f"monodromy over one reference period ({pl.H} samples)"
        if pl.periodic
        else f"monodromy over the run ({pl.H} samples; {pl.note})"
    )
    with single_thread_blas():
        lam_by = out["lambda_by_delay"]

        def lam(ds):
            res = pl.uniform_rates(ds)
            for d, r in res.items():
                lam_by[int(d)] = r["lambda_max"]
            return {d: r["lambda_max"] for d, r in res.items()}

        if frozen:
            fr = frozen_delay_margin(floop, max_delay)
            out["frozen"] = {
                k: fr.get(k)
                for k in (
                    "margin_samples",
                    "margin_s",
                    "first_unstable",
                    "rho_at_margin",
                    "rho_at_next",
                    "reason",
                    "small_gain_bound",
                    "unstable_at_t_s",
                    "grid_samples",
                )
            }
            out["frozen"]["rho_d0"] = fr["rho_by_delay"].get(0)
        if L == 0:
            r = pl.rate([])
            out.update(
                lambda_at_margin=r["lambda_max"],
                searched_up_to=None,
                reason="the graph has no links: there is no delay to destabilise",
            )
            return _finish(out, sc, check, check_steps, t0, check_max_steps)
        l0 = lam([0])[0]
        if l0 >= 0.0:
            out.update(
                found=True,
                first_unstable=0,
                lambda_beyond=l0,
                searched_up_to=0,
                reason=f"the linearisation is unstable already without delay (λ_max = {l0:.4g} per sample, "
                f"{horizon_txt})",
            )
            return _finish(out, sc, check, check_steps, t0, check_max_steps)
        A, E, S = pl.blocks([0] * L)
        if not np.any(E) and sc.channels.stale_policy != "drop-after-age":
            out.update(
                lambda_at_margin=l0,
                searched_up_to=int(max_delay),
                reason=f"none found up to {max_delay} samples: the coupling law vanishes to first order "
                "(∂c/∂e = 0 at zero error at every sample), so the linearisation is the uncoupled "
                f"loop whatever the delay (λ_max = {l0:.4g} per sample for every d)",
            )
            return _finish(out, sc, check, check_steps, t0, check_max_steps)
        if sc.channels.stale_policy != "drop-after-age":
            bound = out["frozen"].get("small_gain_bound") if frozen else None
            if bound is None:
                bound = max(delay_independent_bound(b, SMALL_GAIN_POINTS) for b in floop.blocks([1] * L))
            out["small_gain_bound"] = float(bound)
            if bound < 1.0:
                if _time_invariant((A, E, S)):
                    out.update(
                        searched_up_to=int(max_delay),
                        reason=f"none found up to {max_delay} samples, and none exists: a time-invariant loop, "
                        f"stable for every uniform delay (ρ(A) < 1 and max over |z| = 1 of "
                        f"ρ((zI − A)⁻¹M) = {bound:.4f} < 1)",
                    )
                    return _finish(out, sc, check, check_steps, t0, check_max_steps)
                spots = [d for d in (1, 2, 4, 8, 16, 32, 64, 128) if d <= max_delay and _states(sc, d) <= max_states]
                sl = lam(spots)
                if all(v < 0 for v in sl.values()):
                    out.update(
                        searched_up_to=int(max(spots + [0])),
                        reason=f"none found: the frozen-time small-gain bound is {bound:.4f} < 1 at every grid "
                        "sample (stable for every uniform delay if the loop were time invariant; it is "
                        f"not) and λ_max < 0 at the spot-checked delays {spots}",
                    )
                    return _finish(out, sc, check, check_steps, t0, check_max_steps)
        d = 1
        last = 0
        while d <= max_delay and _states(sc, d) <= max_states:
            batch = [x for x in range(d, d + SCAN_BATCH) if x <= max_delay and _states(sc, x) <= max_states]
            lb = lam(batch)
            bad = [x for x in batch if lb[x] >= 0.0]
            if bad:
                f = bad[0]
                out.update(
                    found=True,
                    margin_samples=f - 1,
                    margin_s=(f - 1) * sc.ts_s,
                    first_unstable=f,
                    lambda_at_margin=lam_by[f - 1],
                    lambda_beyond=lb[f],
                    searched_up_to=f,
                    reason=f"λ_max < 0 for d = 0..{f - 1}, λ_max = {lb[f]:.3g} >= 0 at d = {f} samples ({horizon_txt})",
                )
                return _finish(out, sc, check, check_steps, t0, check_max_steps)
            last = batch[-1]
            d = last + 1
        capped = d <= max_delay
        out.update(
            lambda_at_margin=lam_by[last],
            searched_up_to=int(last),
            reason=(
                f"none found up to {last} samples ({last * sc.ts_s:g} s): λ_max < 0 for every scanned delay"
                + (f"; the scan stops there (a longer buffer would exceed {max_states} states)" if capped else "")
                + f" ({horizon_txt})"
            ),
        )
        return _finish(out, sc, check, check_steps, t0, check_max_steps)


def _finish(out: dict, sc: Scenario, check: bool, check_steps, t0, check_max_steps=None) -> dict:
    import time

    if check_max_steps is None:
        check_max_steps = CHECK_PERIODS * out["horizon_samples"] if out.get("periodic") else 6000

    lam_m, lam_b = out.get("lambda_at_margin"), out.get("lambda_beyond")
    out["rho_at_margin"] = math.exp(lam_m) if lam_m is not None else None
    out["rho_beyond"] = math.exp(lam_b) if lam_b is not None else None
    out["rho_at_next"] = out["rho_beyond"]
    out["scanned_to"] = out.get("searched_up_to")
    out["linear_seconds"] = time.perf_counter() - t0
    if check:
        chk = check_margin(sc, out, check_steps, max_steps=check_max_steps)
        out["check"] = chk
        if chk is None:
            out.update(nonlinear_at_margin="-", nonlinear_beyond="-", separates=None)
        else:

            def txt(r):
                return f"{r['verdict']} ({r['growth_per_sample']:.3g}/sample vs λ_max {r['lambda']:.3g})"

            out.update(
                nonlinear_at_margin=txt(chk["at_margin"]),
                nonlinear_beyond=txt(chk["beyond"]),
                separates=bool(chk["separates"]),
            )
    out["seconds"] = time.perf_counter() - t0
    return out
