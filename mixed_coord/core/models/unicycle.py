"""Unicycle / differential drive (paper eq. 1): ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..laws import unicycle_inputs
from .base import MODELS, RobotModel, finite_positive, limit_or_inf, ratio


@MODELS.register("unicycle")
@dataclass(frozen=True)
class Unicycle(RobotModel):
    """Unicycle / differential drive; input (v, ω), body twist (v, 0, ω).

    Law: paper eq. 4 (eq. 10 with delayed values), :func:`~mixed_coord.core.laws.unicycle_inputs`.
    Limits: one factor scales (v, ω) so that |v|, |ω| and both wheel speeds
    are within their limits (the direction of the twist is kept).

    Parameters
    ----------
    wheel_radius_m : float
        Wheel radius r (m), for the differential-drive wheel view.
    track_width_m : float
        Distance b between the two wheels (m).
    v_max_mps, omega_max_radps : float or None
        Limits on |v| and |ω|; None means unlimited.
    wheel_speed_max_radps : float or None
        Limit on each wheel's angular speed |φ̇| (rad/s).
    """

    wheel_radius_m: float = 0.05
    track_width_m: float = 0.3
    v_max_mps: float | None = None
    omega_max_radps: float | None = None
    wheel_speed_max_radps: float | None = None
    lims: tuple = field(init=False, repr=False, compare=False)

    name: ClassVar[str] = "unicycle"
    type_letter: ClassVar[str] = "u"
    input_names: ClassVar[tuple[str, ...]] = ("v", "omega")
    holonomic: ClassVar[bool] = False

    def __post_init__(self):
        finite_positive("wheel_radius_m", self.wheel_radius_m)
        finite_positive("track_width_m", self.track_width_m)
        for n in ("v_max_mps", "omega_max_radps", "wheel_speed_max_radps"):
            finite_positive(n, getattr(self, n), allow_none=True)
        object.__setattr__(
            self,
            "lims",
            tuple(limit_or_inf(getattr(self, n)) for n in ("v_max_mps", "omega_max_radps", "wheel_speed_max_radps")),
        )

    def _stack_derived(self, models) -> None:
        object.__setattr__(self, "lims", tuple(np.array([mo.lims[a] for mo in models]) for a in range(3)))

    @property
    def has_limits(self) -> bool:
        # one robot's limits are floats (math: an engine asks this of every robot of a batch)
        return any(math.isfinite(x) if isinstance(x, float) else bool(np.isfinite(x).any()) for x in self.lims)

    def twist_of(self, inp):
        return inp[0], 0.0, inp[1]

    def input_of(self, u, s, r):
        return u, r

    def check_twist(self, twist, field: str) -> None:
        if np.any(np.asarray(twist, float)[..., 1] != 0.0):
            raise ConfigError(
                field, np.asarray(twist).tolist(), "the lateral speed s must be 0 (it cannot move sideways)"
            )

    def control(self, e, ref, gains, c, th, wheel, prev):
        return unicycle_inputs(e[0], e[1], e[2], ref[0], ref[1], gains[0], gains[1], gains[2], c[0], c[1])

    def control_into(self, out, e, ref, gains, c, th, wheel, prev, work):
        """:func:`~mixed_coord.core.laws.unicycle_inputs` in place, operation for operation.

        sinc(e_θ) is ``fmin(sin e_θ / e_θ, 1)``: for a finite e_θ ≠ 0, |sin z| ≤ |z| (z a double), so fmin keeps
        the quotient, and 0/0 = NaN becomes 1, as sinc(0) = 1; e_θ is a wrapped angle (finite or NaN), and a
        NaN e_θ makes ω NaN either way (k_θ e_θ). The caller ignores floating-point warnings (0/0).
        """
        ex, ey, et = e
        kx, ky, kt = gains
        cx, cy = c
        v, w = out[0], out[1]
        t1, t2 = work[0], work[1]
        mul, add = np.multiply, np.add
        np.cos(et, out=t1)
        mul(ref[0], t1, out=v)  # v_r cos e_θ
        mul(kx, ex, out=t2)
        add(v, t2, out=v)  # + k_x e_x
        add(v, cx, out=v)  # + c_x
        mul(ky, ref[0], out=t1)
        mul(t1, ey, out=t1)  # k_y v_r e_y
        np.sin(et, out=t2)
        np.divide(t2, et, out=t2)
        np.fmin(t2, 1.0, out=t2)  # sinc e_θ
        mul(t1, t2, out=t1)
        add(ref[1], t1, out=w)  # ω_r + k_y v_r e_y sinc e_θ
        mul(kt, et, out=t2)
        add(w, t2, out=w)  # + k_θ e_θ
        add(w, cy, out=w)  # + c_y
        return v, w

    def twist_into(self, U, inp, work):
        U[0][...] = inp[0]
        U[1][...] = 0.0
        U[2][...] = inp[1]

    def limit(self, inp, prev, h):
        v, w = inp
        lv, lw, lwh = self.lims
        scale = np.minimum(ratio(v, lv), ratio(w, lw)) if not isinstance(v, float) else min(ratio(v, lv), ratio(w, lw))
        if np.any(np.isfinite(lwh)):
            half = 0.5 * self.track_width_m * w
            r = self.wheel_radius_m
            wr = ratio((v + half) / r, lwh)
            wl = ratio((v - half) / r, lwh)
            scale = np.minimum(scale, np.minimum(wr, wl)) if not isinstance(v, float) else min(scale, wr, wl)
        return v * scale, w * scale

    # --- the differential-drive wheel view ------------------------------------

    wheel_joints: ClassVar[tuple[str, ...]] = ("right_wheel", "left_wheel")

    def wheel_velocities(self, inp):
        half = 0.5 * self.track_width_m * inp[1]
        return (inp[0] + half) / self.wheel_radius_m, (inp[0] - half) / self.wheel_radius_m

    def wheel_speeds(self, inp):
        """Wheel angular speeds (φ̇_right, φ̇_left) in rad/s of (v, ω); (..., 2) -> (..., 2).

        φ̇_R = (v + ω b/2) / r,  φ̇_L = (v − ω b/2) / r.
        """
        inp = np.asarray(inp, dtype=float)
        half = 0.5 * self.track_width_m * inp[..., 1]
        return np.stack([(inp[..., 0] + half) / self.wheel_radius_m, (inp[..., 0] - half) / self.wheel_radius_m], -1)

    def input_from_wheel_speeds(self, wheels):
        """(v, ω) of wheel angular speeds (φ̇_R, φ̇_L): v = r(φ̇_R+φ̇_L)/2, ω = r(φ̇_R−φ̇_L)/b."""
        wheels = np.asarray(wheels, dtype=float)
        r = self.wheel_radius_m
        return np.stack(
            [0.5 * r * (wheels[..., 0] + wheels[..., 1]), r * (wheels[..., 0] - wheels[..., 1]) / self.track_width_m],
            -1,
        )
