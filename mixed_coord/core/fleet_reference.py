"""Per-robot reference poses and velocities on the sample grid.

From each robot's reference position p_i(t) and its analytic derivatives
(docs/paper-study.md, "References"):

- unicycle: θ_r = atan2(ẏ_r, ẋ_r), v_r = ‖ṗ_i‖, ω_r = (ẋ_r ÿ_r − ẏ_r ẍ_r) / v_r²;
- omni-wheel: θ_r = 0 and q̇_r = (ẋ_r, ẏ_r, 0) (``omni_heading='zero'``, the spec),
  or the path heading with θ̇_r = ω_r (``omni_heading='path'``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .formations import Formation
from .references import Path

#: Below this reference speed (m/s) a unicycle reference is refused.
MIN_UNICYCLE_SPEED_MPS = 1e-9


@dataclass(frozen=True)
class FleetReference:
    """Reference of every robot at every sample.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times t_k = k Ts (s).
    q_ref : ndarray, shape (T, m, 3)
        Reference poses (x_r, y_r, θ_r).
    qdot_ref : ndarray, shape (T, m, 3)
        Reference world velocities (ẋ_r, ẏ_r, θ̇_r).
    v_ref : ndarray, shape (T, m)
        Reference speed ‖ṗ_i‖ (m/s).
    omega_ref : ndarray, shape (T, m)
        Reference turn rate θ̇_r (rad/s); the path's curvature rate for unicycles.
    """

    t: np.ndarray
    q_ref: np.ndarray
    qdot_ref: np.ndarray
    v_ref: np.ndarray
    omega_ref: np.ndarray


def fleet_reference(path: Path, formation: Formation, body_frame, t, omni_heading: str = "zero") -> FleetReference:
    """Sample the references of a fleet.

    Parameters
    ----------
    path : Path
        Formation centre path.
    formation : Formation
    body_frame : sequence of bool, length m
        True for unicycles (heading from the path), False for omni robots.
    t : ndarray, shape (T,)
    omni_heading : {'zero', 'path'}

    Raises
    ------
    ConfigError
        If a unicycle's reference speed reaches zero (naming the robot and time).
    """
    t = np.asarray(t, dtype=float)
    s = formation.sample(path, t)
    xd, yd = s.v[..., 0], s.v[..., 1]
    xdd, ydd = s.a[..., 0], s.a[..., 1]
    speed = np.sqrt(xd * xd + yd * yd)
    uni = np.asarray(body_frame, dtype=bool)
    if uni.any():
        low = (speed <= MIN_UNICYCLE_SPEED_MPS) & uni[None, :]
        if low.any():
            k, i = np.argwhere(low)[0]
            raise ConfigError(
                "reference",
                f"robot {i + 1} at t = {t[k]:.4f} s",
                f"a non-holonomic robot needs a reference speed > 0, but robot {i + 1}'s reference speed is "
                f"{speed[k, i]:.3g} m/s at t = {t[k]:.4f} s (step {k})",
            )
    with np.errstate(divide="ignore", invalid="ignore"):
        heading = np.arctan2(yd, xd)
        omega = (xd * ydd - yd * xdd) / (speed * speed)
    omega = np.where(speed > 0, omega, 0.0)
    follow_path = uni[None, :] | (omni_heading == "path")
    theta_r = np.where(follow_path, heading, 0.0)
    theta_dot = np.where(follow_path, omega, 0.0)
    q_ref = np.stack([s.p[..., 0], s.p[..., 1], theta_r], -1)
    qdot = np.stack([xd, yd, theta_dot], -1)
    return FleetReference(t, q_ref, qdot, speed, theta_dot)
