"""Three-wheel omnidirectional robot (paper eq. 2, read in the body frame)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..geometry import rotate
from ..laws import Columns, mat3_apply, omni_task_components, wheels_from_world
from .base import MODELS, RobotModel, finite_positive, limit_or_inf, ratio, select


@MODELS.register("omni3")
@dataclass(frozen=True)
class OmniWheel3(RobotModel):
    """Three-wheel omnidirectional robot; input: the wheel rim speeds w (m/s).

    ``[u, s, θ̇]ᵀ = B w`` with

        B = [[-cos α, -cos α, 1], [sin α, -sin α, 0], [1/L, 1/L, 1/L]],

    so ``q̇ = A(θ) w`` with ``A(θ) = diag(R(θ), 1) · B``;
    ``det B = 2 sin α (1 + cos α) / L``.

    Law: paper eq. 5/11, ``w = A(θ)⁻¹ (q̇_r + K e + (c_x, c_y, 0))`` (task-space
    injection, the form the proof uses) or, with ``coupling.omni_injection:
    wheel`` (eq. 5 as printed), ``w = A(θ)⁻¹ (q̇_r + K e) + (c_x, c_y, 0)``.
    Limits: one factor scales w so that every |w_i| <= wheel_speed_max_mps.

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
    Bc: tuple = field(init=False, repr=False, compare=False)
    Bic: tuple = field(init=False, repr=False, compare=False)
    lim: float = field(init=False, repr=False, compare=False)

    name: ClassVar[str] = "omni3"
    type_letter: ClassVar[str] = "o"
    input_names: ClassVar[tuple[str, ...]] = ("w1", "w2", "w3")
    holonomic: ClassVar[bool] = True
    injections: ClassVar[tuple[str, ...]] = ("task-space", "wheel")

    def __post_init__(self):
        a = self.alpha_rad
        if not isinstance(a, (int, float)) or isinstance(a, bool) or not math.isfinite(a):
            raise ConfigError("alpha_rad", a, "must be a finite angle in rad")
        if abs(math.sin(a)) < 1e-9 or abs(1.0 + math.cos(a)) < 1e-9:
            raise ConfigError("alpha_rad", a, "must not be 0 or pi (mod pi): B would be singular")
        finite_positive("L_m", self.L_m)
        finite_positive("wheel_radius_m", self.wheel_radius_m)
        finite_positive("wheel_speed_max_mps", self.wheel_speed_max_mps, allow_none=True)
        c, s, L = math.cos(a), math.sin(a), float(self.L_m)
        B = np.array([[-c, -c, 1.0], [s, -s, 0.0], [1.0 / L, 1.0 / L, 1.0 / L]])
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "B_inv", np.linalg.inv(B))
        # the matrices by components, as Python floats (indexed M[i][j] by the component-form maps)
        object.__setattr__(self, "Bc", tuple(tuple(row) for row in B.tolist()))
        object.__setattr__(self, "Bic", tuple(tuple(row) for row in self.B_inv.tolist()))
        object.__setattr__(self, "lim", limit_or_inf(self.wheel_speed_max_mps))

    def _stack_derived(self, models) -> None:
        object.__setattr__(self, "Bc", _stack_matrix([mo.B for mo in models]))
        object.__setattr__(self, "Bic", _stack_matrix([mo.B_inv for mo in models]))
        object.__setattr__(self, "lim", np.array([mo.lim for mo in models]))

    @property
    def has_limits(self) -> bool:
        return bool(np.any(np.isfinite(self.lim)))

    def twist_of(self, inp):
        return mat3_apply(self.Bc, inp[0], inp[1], inp[2])

    def input_of(self, u, s, r):
        return mat3_apply(self.Bic, u, s, r)

    def control(self, e, ref, gains, c, th, wheel, prev):
        cx, cy = c
        v = omni_task_components(
            e[0],
            e[1],
            e[2],
            ref[2],
            ref[3],
            ref[4],
            gains[0],
            gains[1],
            gains[2],
            select(wheel, 0.0, cx),
            select(wheel, 0.0, cy),
        )
        w1, w2, w3 = wheels_from_world(self.Bic, th, *v)
        return select(wheel, w1 + cx, w1), select(wheel, w2 + cy, w2), w3

    def control_into(self, out, e, ref, gains, c, th, wheel, prev, work):
        """:meth:`control` in place, operation for operation (:func:`~mixed_coord.core.laws.omni_task_components`,
        :func:`~mixed_coord.core.laws.wheels_from_world` by the columns of B⁻¹)."""
        ex, ey, et = e
        kx, ky, kt = gains
        cx, cy = c
        mul, add = np.multiply, np.add
        vx, vy, vt, cs0, cs1, a, b, t = work[0:8]
        tx, ty = select(wheel, 0.0, cx), select(wheel, 0.0, cy)
        mul(kx, ex, out=vx)
        add(ref[2], vx, out=vx)
        add(vx, tx, out=vx)  # (ẋ_r + k_x e_x) + c_x
        mul(ky, ey, out=vy)
        add(ref[3], vy, out=vy)
        add(vy, ty, out=vy)
        mul(kt, et, out=vt)
        add(ref[4], vt, out=vt)  # θ̇_r + k_θ e_θ
        np.cos(th, out=cs0)
        np.sin(th, out=cs1)
        mul(cs0, vx, out=a)
        mul(cs1, vy, out=t)
        add(a, t, out=a)  # c v_x + s v_y
        mul(cs0, vy, out=b)
        mul(cs1, vx, out=t)
        np.subtract(b, t, out=b)  # −s v_x + c v_y as c v_y − s v_x (the same sum)
        _columns_into(self.Bic, a, b, vt, out.array, work.block(8, 11))
        w1, w2, w3 = out
        if wheel is True:
            add(w1, cx, out=w1)
            add(w2, cy, out=w2)
        elif wheel is not False:
            w1[...] = np.where(wheel, w1 + cx, w1)
            w2[...] = np.where(wheel, w2 + cy, w2)
        return w1, w2, w3

    def twist_into(self, U, inp, work):
        _columns_into(self.Bc, inp[0], inp[1], inp[2], U.array, work.block(8, 11))

    def limit(self, inp, prev, h):
        w1, w2, w3 = inp
        lim = self.lim
        if isinstance(w1, float):
            scale = min(ratio(w1, lim), ratio(w2, lim), ratio(w3, lim))
        else:
            scale = np.minimum(np.minimum(ratio(w1, lim), ratio(w2, lim)), ratio(w3, lim))
        return w1 * scale, w2 * scale, w3 * scale

    # --- world-frame views ------------------------------------------------------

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
        qdot = np.asarray(qdot, dtype=float)
        return np.stack(wheels_from_world(self.B_inv, theta, qdot[..., 0], qdot[..., 1], qdot[..., 2]), -1)

    def world_velocity(self, theta, inp):
        """q̇ = A(θ) w; (..., 3) -> (..., 3)."""
        tw = self.twist(inp)
        return np.concatenate([rotate(theta, tw[..., :2]), tw[..., 2:3]], -1)

    wheel_joints: ClassVar[tuple[str, ...]] = ("wheel_1", "wheel_2", "wheel_3")

    def wheel_velocities(self, inp):
        r = self.wheel_radius_m
        return inp[0] / r, inp[1] / r, inp[2] / r

    def wheel_angular_speeds(self, inp):
        """Wheel angular speeds (rad/s) of rim speeds w (m/s)."""
        return np.asarray(inp, dtype=float) / self.wheel_radius_m


def _columns_into(M, a, b, c, out, tmp) -> None:
    """out (3, n) <- :func:`~mixed_coord.core.laws.mat3_apply` (M, a, b, c) for a stacked M (:class:`Columns`)."""
    c0, c1, c2 = M.cols
    np.multiply(c0, a, out=out)
    np.multiply(c1, b, out=tmp)
    np.add(out, tmp, out=out)
    np.multiply(c2, c, out=tmp)
    np.add(out, tmp, out=out)


def _stack_matrix(mats):
    """M[i][j] as arrays over robots (a scalar where every robot has the same entry)."""
    arr = np.array(mats)
    return Columns(
        tuple(
            tuple(arr[0, i, j] if np.all(arr[:, i, j] == arr[0, i, j]) else arr[:, i, j] for j in range(3))
            for i in range(3)
        )
    )
