"""Four-wheel mecanum robot, rollers in X configuration (holonomic)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..laws import omni_task_components
from .base import MODELS, RobotModel, finite_positive, limit_or_inf, ratio


@MODELS.register("mecanum")
@dataclass(frozen=True)
class Mecanum(RobotModel):
    """Mecanum robot, X configuration; input: the wheel angular speeds (rad/s).

    Wheels in the order front-left, front-right, rear-left, rear-right; with
    wheel radius R, half-length a (centre to axle), half-width b (centre to
    wheel) and k = a + b, the inverse kinematics (body twist -> wheels) is

        φ̇_FL = (u − s − k r)/R,  φ̇_FR = (u + s + k r)/R,
        φ̇_RL = (u + s − k r)/R,  φ̇_RR = (u − s + k r)/R,

    and the forward map (wheels -> body twist; its least-squares inverse, exact
    on every wheel vector the inverse produces)

        u = R/4 (φ̇_FL + φ̇_FR + φ̇_RL + φ̇_RR),  s = R/4 (−φ̇_FL + φ̇_FR + φ̇_RL − φ̇_RR),
        r = R/(4k) (−φ̇_FL + φ̇_FR − φ̇_RL + φ̇_RR).

    Law: the task-space law of the omni robots (paper eq. 5/11, task-space
    injection), q̇ = q̇_r + K e + (c_x, c_y, 0) turned into the body frame and
    through the inverse kinematics; gains ``gains.omni``.
    Limits: one factor scales the four wheel speeds so that every
    |φ̇| <= wheel_speed_max_radps (the twist's direction is kept).

    Parameters
    ----------
    wheel_radius_m : float
        Wheel radius R (m).
    half_length_m, half_width_m : float
        a (centre to axle) and b (centre to wheel), m.
    wheel_speed_max_radps : float or None
        Limit on each wheel's angular speed; None means unlimited.
    """

    wheel_radius_m: float = 0.04
    half_length_m: float = 0.15
    half_width_m: float = 0.15
    wheel_speed_max_radps: float | None = None
    k: float = field(init=False, repr=False, compare=False)
    lim: float = field(init=False, repr=False, compare=False)

    name: ClassVar[str] = "mecanum"
    type_letter: ClassVar[str] = "m"
    input_names: ClassVar[tuple[str, ...]] = ("w_fl", "w_fr", "w_rl", "w_rr")
    holonomic: ClassVar[bool] = True

    def __post_init__(self):
        for n in ("wheel_radius_m", "half_length_m", "half_width_m"):
            finite_positive(n, getattr(self, n))
        finite_positive("wheel_speed_max_radps", self.wheel_speed_max_radps, allow_none=True)
        object.__setattr__(self, "k", float(self.half_length_m) + float(self.half_width_m))
        object.__setattr__(self, "lim", limit_or_inf(self.wheel_speed_max_radps))

    def _stack_derived(self, models) -> None:
        object.__setattr__(self, "k", np.array([mo.k for mo in models]))
        object.__setattr__(self, "lim", np.array([mo.lim for mo in models]))

    @property
    def has_limits(self) -> bool:
        return bool(np.any(np.isfinite(self.lim)))

    def twist_of(self, inp):
        fl, fr, rl, rr = inp
        q = 0.25 * self.wheel_radius_m
        return q * (fl + fr + rl + rr), q * (-fl + fr + rl - rr), q * (-fl + fr - rl + rr) / self.k

    def input_of(self, u, s, r):
        R, kr = self.wheel_radius_m, self.k * r
        return (u - s - kr) / R, (u + s + kr) / R, (u + s - kr) / R, (u - s + kr) / R

    def control(self, e, ref, gains, c, th, wheel, prev):
        vx, vy, vt = omni_task_components(
            e[0], e[1], e[2], ref[2], ref[3], ref[4], gains[0], gains[1], gains[2], c[0], c[1]
        )
        co, si = np.cos(th), np.sin(th)
        return self.input_of(co * vx + si * vy, -si * vx + co * vy, vt)

    wheel_joints: ClassVar[tuple[str, ...]] = (
        "front_left_wheel",
        "front_right_wheel",
        "rear_left_wheel",
        "rear_right_wheel",
    )

    def wheel_velocities(self, inp):
        return tuple(inp)

    def limit(self, inp, prev, h):
        lim = self.lim
        r = [ratio(w, lim) for w in inp]
        if isinstance(inp[0], float):
            scale = min(r)
        else:
            scale = np.minimum(np.minimum(r[0], r[1]), np.minimum(r[2], r[3]))
        return tuple(w * scale for w in inp)
