"""Car-like robot: the kinematic bicycle on the rear axle, with steering limits."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..laws import unicycle_inputs
from .base import MODELS, RobotModel, clip, finite_positive, limit_or_inf, select


@MODELS.register("carlike")
@dataclass(frozen=True)
class CarLike(RobotModel):
    """Kinematic bicycle, reference point on the rear axle; input (v, δ).

    ẋ = v cos θ, ẏ = v sin θ, θ̇ = v tan δ / ℓ: body twist (v, 0, v tan δ / ℓ).

    Law: the unicycle law (paper eq. 4/10, gains ``gains.unicycle``) gives
    (v, ω); the steering angle that turns at ω is δ = atan(ℓ ω / v) (with v = 0
    the previous δ is kept: no curvature is commanded). Limits, in this order:
    |δ − δ_prev| <= steering_rate_max_radps · Ts, |δ| <= steering_max_rad and
    |v| <= v_max_mps, each clipped on its own (speed and steering are separate
    actuators). The steering angle before sample 0 is 0 (wheels straight).

    A reference whose curvature |ω_r / v_r| exceeds tan(δ_max) / ℓ cannot be
    followed and is refused at load, naming the robot and the time.

    Parameters
    ----------
    wheelbase_m : float
        ℓ, rear axle to front axle (m).
    steering_max_rad : float
        δ_max, in (0, π/2).
    steering_rate_max_radps : float or None
        Limit on |δ̇|; None means unlimited.
    v_max_mps : float or None
        Limit on |v|; None means unlimited.
    """

    wheelbase_m: float = 0.3
    steering_max_rad: float = 0.6
    steering_rate_max_radps: float | None = None
    v_max_mps: float | None = None
    rate: float = field(init=False, repr=False, compare=False)
    vmax: float = field(init=False, repr=False, compare=False)

    name: ClassVar[str] = "carlike"
    type_letter: ClassVar[str] = "c"
    input_names: ClassVar[tuple[str, ...]] = ("v", "steering")
    holonomic: ClassVar[bool] = False
    stateful: ClassVar[bool] = True

    def __post_init__(self):
        finite_positive("wheelbase_m", self.wheelbase_m)
        d = self.steering_max_rad
        if not isinstance(d, (int, float)) or isinstance(d, bool) or not (0.0 < d < math.pi / 2):
            raise ConfigError("steering_max_rad", d, "must be an angle in (0, pi/2) rad")
        finite_positive("steering_rate_max_radps", self.steering_rate_max_radps, allow_none=True)
        finite_positive("v_max_mps", self.v_max_mps, allow_none=True)
        object.__setattr__(self, "rate", limit_or_inf(self.steering_rate_max_radps))
        object.__setattr__(self, "vmax", limit_or_inf(self.v_max_mps))

    def _stack_derived(self, models) -> None:
        object.__setattr__(self, "rate", np.array([mo.rate for mo in models]))
        object.__setattr__(self, "vmax", np.array([mo.vmax for mo in models]))

    @property
    def has_limits(self) -> bool:
        return True  # the steering angle is always bounded

    @property
    def max_curvature(self):
        """tan(δ_max) / ℓ (1/m)."""
        return np.tan(self.steering_max_rad) / self.wheelbase_m

    def twist_of(self, inp):
        v, d = inp
        return v, 0.0, v * (math.tan(d) if isinstance(d, float) else np.tan(d)) / self.wheelbase_m

    def input_of(self, u, s, r):
        if isinstance(u, float):
            return u, (math.atan(self.wheelbase_m * r / u) if u != 0.0 else 0.0)
        u = np.asarray(u, float)
        nz = u != 0.0
        return u, np.where(nz, np.arctan(self.wheelbase_m * r / np.where(nz, u, 1.0)), 0.0)

    def check_twist(self, twist, field: str) -> None:
        tw = np.asarray(twist, float)
        if np.any(tw[..., 1] != 0.0):
            raise ConfigError(field, tw.tolist(), "the lateral speed s must be 0 (it cannot move sideways)")
        u, r = tw[..., 0], tw[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            kappa = np.where(u != 0.0, np.abs(r / np.where(u != 0.0, u, 1.0)), np.where(r != 0.0, np.inf, 0.0))
        if np.any(kappa > self.max_curvature):
            raise ConfigError(
                field,
                tw.tolist(),
                f"a car-like robot turns with curvature at most "
                f"tan(steering_max_rad)/wheelbase_m = {self.max_curvature:.4g} 1/m (and cannot "
                "turn in place)",
            )

    def control(self, e, ref, gains, c, th, wheel, prev):
        v, w = unicycle_inputs(e[0], e[1], e[2], ref[0], ref[1], gains[0], gains[1], gains[2], c[0], c[1])
        if isinstance(v, float):
            d = math.atan(self.wheelbase_m * w / v) if v != 0.0 else prev[1]
            return v, d
        nz = v != 0.0
        return v, select(nz, np.arctan(self.wheelbase_m * w / np.where(nz, v, 1.0)), prev[1])

    def limit(self, inp, prev, h):
        v, d = inp
        step = self.rate * h
        d = clip(d, prev[1] - step, prev[1] + step)
        dmax = self.steering_max_rad
        d = clip(d, -dmax, dmax)
        vmax = self.vmax
        return clip(v, -vmax, vmax), d

    def check_reference(self, robot: int, t, v_ref, omega_ref) -> None:
        kappa = np.abs(np.asarray(omega_ref, float)) / np.asarray(v_ref, float)
        over = kappa > self.max_curvature * (1.0 + 1e-12)
        if over.any():
            k = int(np.argmax(over))
            raise ConfigError(
                "reference",
                f"robot {robot + 1} at t = {float(t[k]):.4f} s",
                f"robot {robot + 1} is car-like: its reference curvature {kappa[k]:.4g} 1/m at "
                f"t = {float(t[k]):.4f} s (step {k}) exceeds tan(steering_max_rad)/wheelbase_m = "
                f"{self.max_curvature:.4g} 1/m",
            )
