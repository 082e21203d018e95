"""Robot models: each maps its own input to one body twist (u, s, r).

One exact zero-order-hold step (:func:`mixed_coord.core.geometry.zoh_step`)
then integrates every model, so mixed fleets run through one kernel without
branching on the type in the inner loop. A unicycle's twist is (v, 0, ω).

Models are frozen dataclasses; parameters are validated in ``__post_init__``
(public constructors validate once, never in the hot loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .errors import ConfigError
from .geometry import rotate, rotate_inv
from .registry import Registry

MODELS: Registry[type] = Registry("robot model")


def _finite_positive(name: str, value, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise ConfigError(name, value, "must be a finite number > 0" + (" or null (no limit)" if allow_none else ""))


def saturation_scale(values, limits) -> np.ndarray:
    """Common factor in (0, 1] that brings every ``|values[..., c]|`` within ``limits[c]``.

    Scaling the whole input by one factor keeps the direction of the commanded
    twist (both models map input to twist linearly).

    Parameters
    ----------
    values : ndarray, shape (..., n)
    limits : ndarray, shape (n,)
        Positive limits; ``inf`` means unlimited.

    Returns
    -------
    ndarray, shape (...)
    """
    mag = np.abs(values)
    over = mag > limits
    ratio = np.divide(limits, mag, out=np.ones(np.broadcast(mag, limits).shape), where=over)
    return np.min(ratio, axis=-1)


class RobotModel:
    """Contract of a robot model.

    Subclasses define ``input_names`` and implement :meth:`twist` (input ->
    body twist) and :meth:`input_for_twist` (its inverse), and
    :meth:`saturate` (bring an input within the limits, keeping its
    direction). ``type_letter`` is the letter used in type strings ('u-o-o-u').
    """

    name: ClassVar[str]
    type_letter: ClassVar[str]
    input_names: ClassVar[tuple[str, ...]]

    @property
    def input_size(self) -> int:
        return len(self.input_names)

    def twist(self, inp):  # pragma: no cover - contract
        raise NotImplementedError

    def input_for_twist(self, twist):  # pragma: no cover - contract
        raise NotImplementedError

    def saturate(self, inp):  # pragma: no cover - contract
        raise NotImplementedError

    @property
    def has_limits(self) -> bool:
        return False


@MODELS.register("unicycle")
@dataclass(frozen=True)
class Unicycle(RobotModel):
    """Unicycle / differential drive (paper eq. 1): ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω.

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

    name: ClassVar[str] = "unicycle"
    type_letter: ClassVar[str] = "u"
    input_names: ClassVar[tuple[str, ...]] = ("v", "omega")

    def __post_init__(self):
        _finite_positive("wheel_radius_m", self.wheel_radius_m)
        _finite_positive("track_width_m", self.track_width_m)
        for n in ("v_max_mps", "omega_max_radps", "wheel_speed_max_radps"):
            _finite_positive(n, getattr(self, n), allow_none=True)

    @property
    def has_limits(self) -> bool:
        return any(x is not None for x in (self.v_max_mps, self.omega_max_radps, self.wheel_speed_max_radps))

    def twist(self, inp):
        """Body twist (v, 0, ω) of inputs (v, ω); shape (..., 2) -> (..., 3)."""
        inp = np.asarray(inp, dtype=float)
        return np.stack([inp[..., 0], np.zeros_like(inp[..., 0]), inp[..., 1]], -1)

    def input_for_twist(self, twist):
        """Inputs (v, ω) of a body twist (u, 0, r); a lateral component is refused."""
        twist = np.asarray(twist, dtype=float)
        if np.any(twist[..., 1] != 0.0):
            raise ConfigError("twist", twist.tolist(), "a unicycle cannot move sideways: s must be 0")
        return np.stack([twist[..., 0], twist[..., 2]], -1)

    def wheel_speeds(self, inp):
        """Wheel angular speeds (φ̇_right, φ̇_left) in rad/s of (v, ω); (..., 2) -> (..., 2).

        φ̇_R = (v + ω b/2) / r,  φ̇_L = (v − ω b/2) / r.
        """
        inp = np.asarray(inp, dtype=float)
        half = 0.5 * self.track_width_m * inp[..., 1]
        return np.stack([(inp[..., 0] + half) / self.wheel_radius_m,
                         (inp[..., 0] - half) / self.wheel_radius_m], -1)

    def input_from_wheel_speeds(self, wheels):
        """(v, ω) of wheel angular speeds (φ̇_R, φ̇_L): v = r(φ̇_R+φ̇_L)/2, ω = r(φ̇_R−φ̇_L)/b."""
        wheels = np.asarray(wheels, dtype=float)
        r = self.wheel_radius_m
        return np.stack([0.5 * r * (wheels[..., 0] + wheels[..., 1]),
                         r * (wheels[..., 0] - wheels[..., 1]) / self.track_width_m], -1)

    def saturate(self, inp):
        """Scale (v, ω) by one factor so |v|, |ω| and both wheel speeds are within limits."""
        inp = np.asarray(inp, dtype=float)
        if not self.has_limits:
            return inp
        lim = np.array([self.v_max_mps or np.inf, self.omega_max_radps or np.inf])
        scale = saturation_scale(inp, lim)
        if self.wheel_speed_max_radps is not None:
            wl = np.full(2, float(self.wheel_speed_max_radps))
            scale = np.minimum(scale, saturation_scale(self.wheel_speeds(inp), wl))
        return inp * scale[..., None]


@MODELS.register("omni3")
@dataclass(frozen=True)
class OmniWheel3(RobotModel):
    """Three-wheel omnidirectional robot (paper eq. 2, read in the body frame).

    ``[u, s, θ̇]ᵀ = B w`` with the wheel rim speeds w (m/s) and

        B = [[-cos α, -cos α, 1], [sin α, -sin α, 0], [1/L, 1/L, 1/L]],

    so ``q̇ = A(θ) w`` with ``A(θ) = diag(R(θ), 1) · B``;
    ``det B = 2 sin α (1 + cos α) / L``.

    Parameters
    ----------
    alpha_rad : float
        Wheel mounting angle α (rad); 0 and π (mod π) make B singular.
    L_m : float
        Centre-to-wheel distance L (m).
    wheel_radius_m : float
        Wheel radius (m), to convert rim speed to wheel angular speed.
    wheel_speed_max_mps : float or None
        Limit on each |w_i| (rim speed, m/s); None means unlimited.
    """

    alpha_rad: float = math.pi / 3.0
    L_m: float = 0.2
    wheel_radius_m: float = 0.03
    wheel_speed_max_mps: float | None = None
    B: np.ndarray = field(init=False, repr=False, compare=False)
    B_inv: np.ndarray = field(init=False, repr=False, compare=False)

    name: ClassVar[str] = "omni3"
    type_letter: ClassVar[str] = "o"
    input_names: ClassVar[tuple[str, ...]] = ("w1", "w2", "w3")

    def __post_init__(self):
        a = self.alpha_rad
        if not isinstance(a, (int, float)) or isinstance(a, bool) or not math.isfinite(a):
            raise ConfigError("alpha_rad", a, "must be a finite angle in rad")
        if abs(math.sin(a)) < 1e-9 or abs(1.0 + math.cos(a)) < 1e-9:
            raise ConfigError("alpha_rad", a, "must not be 0 or pi (mod pi): B would be singular")
        _finite_positive("L_m", self.L_m)
        _finite_positive("wheel_radius_m", self.wheel_radius_m)
        _finite_positive("wheel_speed_max_mps", self.wheel_speed_max_mps, allow_none=True)
        c, s, L = math.cos(a), math.sin(a), float(self.L_m)
        B = np.array([[-c, -c, 1.0], [s, -s, 0.0], [1.0 / L, 1.0 / L, 1.0 / L]])
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "B_inv", np.linalg.inv(B))

    @property
    def has_limits(self) -> bool:
        return self.wheel_speed_max_mps is not None

    def twist(self, inp):
        """Body twist B w; shape (..., 3) -> (..., 3)."""
        from .laws import mat3_apply

        inp = np.asarray(inp, dtype=float)
        return np.stack(mat3_apply(self.B, inp[..., 0], inp[..., 1], inp[..., 2]), -1)

    def input_for_twist(self, twist):
        """Wheel rim speeds B⁻¹ (u, s, r); shape (..., 3) -> (..., 3)."""
        from .laws import mat3_apply

        twist = np.asarray(twist, dtype=float)
        return np.stack(mat3_apply(self.B_inv, twist[..., 0], twist[..., 1], twist[..., 2]), -1)

    def world_matrix(self, theta):
        """A(θ) = diag(R(θ), 1) · B; shape (...) -> (..., 3, 3)."""
        theta = np.asarray(theta, dtype=float)
        c, s = np.cos(theta), np.sin(theta)
        z, o = np.zeros_like(theta), np.ones_like(theta)
        rot = np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)
        return rot @ self.B

    def world_matrix_inv(self, theta):
        """A(θ)⁻¹ = B⁻¹ · diag(R(θ)ᵀ, 1); shape (...) -> (..., 3, 3)."""
        theta = np.asarray(theta, dtype=float)
        c, s = np.cos(theta), np.sin(theta)
        z, o = np.zeros_like(theta), np.ones_like(theta)
        rot_t = np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1), np.stack([z, z, o], -1)], -2)
        return self.B_inv @ rot_t

    def input_for_world_velocity(self, theta, qdot):
        """Wheel speeds w = A(θ)⁻¹ q̇ for world velocities q̇ = (ẋ, ẏ, θ̇); (..., 3) -> (..., 3)."""
        from .laws import wheels_from_world

        qdot = np.asarray(qdot, dtype=float)
        return np.stack(wheels_from_world(self.B_inv, theta, qdot[..., 0], qdot[..., 1], qdot[..., 2]), -1)

    def world_velocity(self, theta, inp):
        """q̇ = A(θ) w; (..., 3) -> (..., 3)."""
        tw = self.twist(inp)
        return np.concatenate([rotate(theta, tw[..., :2]), tw[..., 2:3]], -1)

    def wheel_angular_speeds(self, inp):
        """Wheel angular speeds (rad/s) of rim speeds w (m/s)."""
        return np.asarray(inp, dtype=float) / self.wheel_radius_m

    def saturate(self, inp):
        """Scale w by one factor so every |w_i| <= wheel_speed_max_mps."""
        inp = np.asarray(inp, dtype=float)
        if not self.has_limits:
            return inp
        lim = np.full(3, float(self.wheel_speed_max_mps))
        return inp * saturation_scale(inp, lim)[..., None]


def model_for_letter(letter: str):
    """The registered model class whose ``type_letter`` is ``letter``."""
    for name in MODELS:
        cls = MODELS.get(name)
        if cls.type_letter == letter:
            return cls
    raise KeyError(letter)


TYPE_LETTERS = {"u": "unicycle", "o": "omni3"}
