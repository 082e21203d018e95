"""V(t) and the coupling power φ(t) along reference-engine runs; Theorems 1 and 2 checked, not assumed.

The proofs of Theorems 1 and 2 rest on φ = −Σ_i e_iᵀ (c_x, c_y, 0)_i being identically zero (eq. 7
without delay, eq. 13-14 with a uniform delay), so that dV/dt = −Σ k e_iᵀe_i. Here φ is computed
from a run (:func:`~mixed_coord.core.metrics.coupling_power`, V from
:func:`~mixed_coord.core.metrics.lyapunov`) and the identity is judged against rounding: it holds if
max |φ| is within 1000 machine epsilons of the largest single product |e_a,i c_a,i| of the run.
"""

from __future__ import annotations

import numpy as np

from ..core.metrics import coupling_power, lyapunov
from ..core.scenario import Scenario
from .variants import uniform_delay_overrides, variant

ROUNDING_FACTOR = 1000.0


def quiet_mask(sc: Scenario, n: int) -> np.ndarray:
    """(n,) True at samples k < n where no perturbation is active."""
    mask = np.ones(n, dtype=bool)
    for p in sc.perturbations:
        mask[p.start_step : min(p.stop_step, n)] = False
    return mask


def energy_of(sc: Scenario, result) -> dict:
    """V, φ and their statistics for one run of ``sc``.

    Returns
    -------
    dict
        ``t`` (T − 1,), ``V`` (T,), ``phi`` (T − 1,), ``max_abs_phi``, ``int_abs_phi`` (∫|φ| dt, rectangle
        rule over the held samples), the same over the samples with no perturbation active
        (``quiet_*``), ``scale`` (largest |e_a,i c_a,i|), ``rounding`` (the threshold),
        ``holds`` (max |φ| over quiet samples <= rounding), ``status``.
    """
    e, c = result.e, result.coupling
    n = c.shape[0]
    V = lyapunov(e)
    phi = coupling_power(e[:n], c)
    prod = np.abs(e[:n, :, :2] * c)
    scale = float(prod.max()) if prod.size else 0.0
    rounding = ROUNDING_FACTOR * np.finfo(float).eps * max(scale, np.finfo(float).tiny)
    quiet = quiet_mask(sc, n)
    aq = np.abs(phi[quiet])
    out = {
        "t": result.t[:n],
        "V": V,
        "phi": phi,
        "max_abs_phi": float(np.abs(phi).max()) if n else 0.0,
        "int_abs_phi": float(np.abs(phi).sum() * sc.ts_s),
        "quiet_samples": int(quiet.sum()),
        "quiet_max_abs_phi": float(aq.max()) if aq.size else 0.0,
        "quiet_int_abs_phi": float(aq.sum() * sc.ts_s),
        "V_max": float(V.max()) if V.size else 0.0,
        "V_end": float(V[-1]) if V.size else 0.0,
        "scale": scale,
        "rounding": float(rounding),
        "status": result.meta.get("status", "completed"),
    }
    out["holds"] = bool(out["quiet_max_abs_phi"] <= rounding)
    return out


def theorem_runs(sc: Scenario, simulate=None) -> dict:
    """φ along two reference-engine runs of the scenario: every delay 0 (Theorem 1) and a uniform delay
    (Theorem 2): the scenario's own delay if it is uniform and > 0, else one sample (τ = 0.5·Ts behaves
    so, the paper's delayed case). Perturbations stay as the scenario has them; the statistics over
    samples with none active are reported beside the totals.
    """
    if simulate is None:
        from ..sim.engine import simulate
    own = set(sc.link_delay_steps)
    d2 = next(iter(own)) if len(own) == 1 and next(iter(own)) > 0 and not sc.channels.random else 1
    cases = {
        "theorem1": (0, variant(sc, uniform_delay_overrides(sc, 0))),
        "theorem2": (d2, variant(sc, uniform_delay_overrides(sc, d2))),
    }
    out = {}
    for key, (d, s) in cases.items():
        r = simulate(s)
        en = energy_of(s, r)
        en["delay_samples"] = d
        en["tau_s"] = d * sc.ts_s
        out[key] = en
    out["symmetric_gains"] = bool(sc.topology.is_symmetric)
    out["law"] = sc.coupling_law
    out["scenario_is"] = (
        "theorem1"
        if set(sc.link_delay_steps) <= {0} and not sc.channels.random
        else "theorem2"
        if len(own) == 1 and not sc.channels.random
        else "neither"
    )
    return out


def theorem_statement(th: dict) -> list[str]:
    """Plain sentences: does φ ≡ 0 hold, and by how much does it fail."""
    lines = []
    for key, name, cond in (
        ("theorem1", "Theorem 1", "without delay"),
        ("theorem2", "Theorem 2", "with a uniform delay"),
    ):
        en = th[key]
        what = (
            f"{name}'s identity φ ≡ 0 ({cond}, τ = {en['tau_s']:g} s = {en['delay_samples']} samples, "
            f"law {th['law']}): "
        )
        if en["holds"]:
            what += (
                f"HOLDS to rounding on the {en['quiet_samples']} samples with no perturbation active "
                f"(max |φ| = {en['quiet_max_abs_phi']:.3g} <= {en['rounding']:.3g}, 1000 eps x the largest "
                f"|e c| product)"
            )
        else:
            what += (
                f"FAILS: max |φ| = {en['quiet_max_abs_phi']:.4g}, ∫|φ| dt = {en['quiet_int_abs_phi']:.4g} "
                f"over the samples with no perturbation active (rounding would be {en['rounding']:.3g})"
            )
        what += (
            f"; over the whole run (perturbations included) max |φ| = {en['max_abs_phi']:.4g}, "
            f"∫|φ| dt = {en['int_abs_phi']:.4g}; V from {en['V'][0]:.4g} to {en['V_end']:.4g} "
            f"(max {en['V_max']:.4g}); run {en['status']}"
        )
        lines.append(what)
    if not th["symmetric_gains"]:
        lines.append("The gains are not symmetric: the theorems' premise k^ij = k^ji does not hold here.")
    return lines
