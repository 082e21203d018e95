"""Variants of a validated scenario (another law, gains, delay, perturbations), rebuilt through validation.

Every variant goes back through :func:`~mixed_coord.core.scenario.scenario_from_dict` from the
scenario's normalised mapping (``Scenario.data``, topology inline with every gain explicit), so a
variant is exactly what a scenario file with those fields would give.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from ..core.scenario import Scenario, scenario_from_dict, set_dotted


def _rebuild(sc: Scenario, data: dict) -> Scenario:
    base = Path(sc.source).parent if sc.source else None
    return scenario_from_dict(data, sc.source, base)


def variant(sc: Scenario, overrides: dict) -> Scenario:
    """The scenario with dotted-path overrides (``{'coupling.law': 'consensus', 'time.steps': 500}``)."""
    data = copy.deepcopy(sc.data)
    for k, v in overrides.items():
        data = set_dotted(data, k, v)
    return _rebuild(sc, data)


def topology_with_gains(sc: Scenario, k_x: float, k_y: float) -> dict:
    """The scenario's topology mapping with every edge and link carrying gains (k_x, k_y)."""
    topo = copy.deepcopy(sc.data["communication"]["topology"])
    for key in ("edges", "links"):
        for e in topo.get(key, []) or []:
            e["k_x"], e["k_y"] = float(k_x), float(k_y)
    return topo


def with_gains(sc: Scenario, k_x: float, k_y: float, extra: dict | None = None) -> Scenario:
    """Every link of the scenario's graph with coupling gains (k_x, k_y); k = 0 switches coupling off."""
    over = {
        "communication.topology": topology_with_gains(sc, k_x, k_y),
        "coupling.k_x": float(k_x),
        "coupling.k_y": float(k_y),
    }
    return variant(sc, {**over, **(extra or {})})


def uniform_delay_overrides(sc: Scenario, d: int) -> dict:
    """Overrides giving every link the same constant delay of d samples (no jitter, no loss)."""
    return {
        "communication.tau_s": float(d) * sc.ts_s,
        "communication.link_tau_s": [],
        "communication.jitter": None,
        "communication.loss": None,
        "communication.link_channels": [],
    }


def with_uniform_delay(sc: Scenario, d: int, extra: dict | None = None) -> Scenario:
    """The scenario with a uniform constant delay of d samples on every link (τ = d·Ts)."""
    out = variant(sc, {**uniform_delay_overrides(sc, d), **(extra or {})})
    if out.link_delay_steps and set(out.link_delay_steps) != {int(d)}:  # pragma: no cover - delay_samples is exact
        raise RuntimeError(f"tau = {d} * Ts did not give {d} samples: {out.link_delay_steps}")
    return out


def push_cases(sc: Scenario, speed_mps: float | None = None, window: tuple | None = None) -> list:
    """One push per robot and direction (+x, −x, +y, −y), world-frame velocity, as perturbation lists.

    A unicycle's drive-away twist can only point along its heading, so every direction is a
    ``push`` (a world velocity added to the robot's motion), for every robot type alike.

    Parameters
    ----------
    speed_mps : float, optional
        Push speed; default the speed of the scenario's first perturbation, else 0.5 m/s.
    window : (start_step, stop_step), optional
        Default the window of the scenario's first perturbation, else 2 s from N/4.

    Returns
    -------
    list of (robot 1-based, direction label, perturbation mapping)
    """
    import math

    first = sc.perturbations[0] if sc.perturbations else None
    if speed_mps is None:
        if first is None:
            speed_mps = 0.5
        elif first.kind == "drive-away":
            speed_mps = math.hypot(first.twist[0], first.twist[1]) or 0.5
        else:
            speed_mps = math.hypot(*first.velocity_mps) or 0.5
    if window is None:
        if first is not None:
            window = (first.start_step, first.stop_step)
        else:
            k0 = sc.steps // 4
            window = (k0, min(sc.steps, k0 + max(1, int(round(2.0 / sc.ts_s)))))
    dirs = (("+x", (1.0, 0.0)), ("-x", (-1.0, 0.0)), ("+y", (0.0, 1.0)), ("-y", (0.0, -1.0)))
    out = []
    for i in range(sc.m):
        for label, (ux, uy) in dirs:
            out.append(
                (
                    i + 1,
                    label,
                    {
                        "kind": "push",
                        "robot": i + 1,
                        "start_step": int(window[0]),
                        "stop_step": int(window[1]),
                        "velocity_mps": [speed_mps * ux, speed_mps * uy],
                    },
                )
            )
    return out


def drive_away_cases(sc: Scenario, speed_mps: float | None = None, window: tuple | None = None) -> list:
    """One drive-away per robot and body direction: +x, −x for every robot, +y, −y for omni robots.

    The robot replaces its law by the body twist (±v, 0, 0) or (0, ±v, 0) over the window (a unicycle
    cannot move sideways, so it has no ±y drive-away; its world ±y case is the push). Speed and
    window as :func:`push_cases`.

    Returns
    -------
    list of (robot 1-based, direction label, perturbation mapping)
    """
    pushes = push_cases(sc, speed_mps, window)
    v = float(np.hypot(*pushes[0][2]["velocity_mps"])) if pushes else 0.5
    a, z = (pushes[0][2]["start_step"], pushes[0][2]["stop_step"]) if pushes else (0, 1)
    dirs = (("+x", (v, 0.0)), ("-x", (-v, 0.0)), ("+y", (0.0, v)), ("-y", (0.0, -v)))
    out = []
    for i in range(sc.m):
        for label, (u, s_) in dirs:
            if s_ != 0.0 and not sc.models[i].holonomic:
                continue
            out.append(
                (
                    i + 1,
                    label,
                    {
                        "kind": "drive-away",
                        "robot": i + 1,
                        "start_step": int(a),
                        "stop_step": int(z),
                        "twist": [u, s_, 0.0],
                    },
                )
            )
    return out


def perturbation_dicts(sc: Scenario) -> list:
    """The scenario's own perturbations as mappings (as a scenario file writes them)."""
    return copy.deepcopy(sc.data.get("perturbations") or [])
