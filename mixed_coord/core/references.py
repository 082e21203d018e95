"""Reference paths with analytic derivatives.

Every path maps times t (T,) to a :class:`PathSample` holding the position
and its first three time derivatives, each of shape (T, 2), in the world
frame (m, m/s, m/s², m/s³). The third derivative is needed by path-frame
formation offsets (their acceleration involves the path's turn-rate rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .errors import ConfigError
from .registry import Registry

PATHS: Registry[type] = Registry("path")


@dataclass(frozen=True)
class PathSample:
    """Position and derivatives along a path.

    Attributes
    ----------
    p, v, a, j : ndarray, shape (T, 2)
        Position (m), velocity (m/s), acceleration (m/s²), jerk (m/s³).
    """

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray


def _num(name, value, positive=False, integer=False):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and positive and value <= 0:
        ok = False
    if ok and integer and int(value) != value:
        ok = False
    if not ok:
        what = "a finite " + ("integer" if integer else "number") + (" > 0" if positive else "")
        raise ConfigError(name, value, f"must be {what}")


class Path:
    """Contract: ``sample(t)`` with t of shape (T,) returns a :class:`PathSample`."""

    kind: ClassVar[str]

    def sample(self, t) -> PathSample:  # pragma: no cover - contract
        raise NotImplementedError


def _xy(x, y):
    x, y = np.broadcast_arrays(x, y)
    return np.stack([x, y], -1)


@PATHS.register("figure_eight")
@dataclass(frozen=True)
class FigureEight(Path):
    """Lemniscate of Gerono: c(t) = (x0 + A sin(Ωt), y0 + B sin(2Ωt)), Ω = 2π / period_s.

    Parameters
    ----------
    a_m, b_m : float
        Half-width A and half-height B (m).
    period_s : float
        Time of one lap (s).
    center_m : tuple of float
        Centre (x0, y0) (m).
    """

    a_m: float = 2.0
    b_m: float = 1.0
    period_s: float = 60.0
    center_m: tuple = (0.0, 0.0)
    kind: ClassVar[str] = "figure_eight"

    def __post_init__(self):
        _num("a_m", self.a_m, positive=True)
        _num("b_m", self.b_m, positive=True)
        _num("period_s", self.period_s, positive=True)

    @property
    def omega_radps(self) -> float:
        return 2.0 * np.pi / self.period_s

    def sample(self, t) -> PathSample:
        t = np.asarray(t, dtype=float)
        w, A, B = self.omega_radps, self.a_m, self.b_m
        s1, c1 = np.sin(w * t), np.cos(w * t)
        s2, c2 = np.sin(2.0 * w * t), np.cos(2.0 * w * t)
        p = _xy(self.center_m[0] + A * s1, self.center_m[1] + B * s2)
        v = _xy(A * w * c1, 2.0 * B * w * c2)
        a = _xy(-A * w * w * s1, -4.0 * B * w * w * s2)
        j = _xy(-A * w**3 * c1, -8.0 * B * w**3 * c2)
        return PathSample(p, v, a, j)


@PATHS.register("circle")
@dataclass(frozen=True)
class Circle(Path):
    """Circle c(t) = centre + R (cos(Ωt + φ), sin(Ωt + φ)), Ω = 2π / period_s (negative: clockwise)."""

    radius_m: float = 1.0
    period_s: float = 60.0
    center_m: tuple = (0.0, 0.0)
    phase_rad: float = 0.0
    kind: ClassVar[str] = "circle"

    def __post_init__(self):
        _num("radius_m", self.radius_m, positive=True)
        _num("period_s", self.period_s)
        if self.period_s == 0:
            raise ConfigError("period_s", self.period_s, "must be non-zero (negative turns clockwise)")
        _num("phase_rad", self.phase_rad)

    def sample(self, t) -> PathSample:
        t = np.asarray(t, dtype=float)
        w, R = 2.0 * np.pi / self.period_s, self.radius_m
        ang = w * t + self.phase_rad
        c, s = np.cos(ang), np.sin(ang)
        p = _xy(self.center_m[0] + R * c, self.center_m[1] + R * s)
        v = _xy(-R * w * s, R * w * c)
        a = _xy(-R * w * w * c, -R * w * w * s)
        j = _xy(R * w**3 * s, -R * w**3 * c)
        return PathSample(p, v, a, j)


@PATHS.register("line")
@dataclass(frozen=True)
class Line(Path):
    """Straight line at constant velocity: c(t) = start + velocity · t."""

    start_m: tuple = (0.0, 0.0)
    velocity_mps: tuple = (0.2, 0.0)
    kind: ClassVar[str] = "line"

    def sample(self, t) -> PathSample:
        t = np.asarray(t, dtype=float)
        p0 = np.asarray(self.start_m, float)
        v0 = np.asarray(self.velocity_mps, float)
        p = p0 + t[..., None] * v0
        v = np.broadcast_to(v0, p.shape).copy()
        z = np.zeros_like(p)
        return PathSample(p, v, z, z.copy())


@PATHS.register("lissajous")
@dataclass(frozen=True)
class Lissajous(Path):
    """Lissajous curve c(t) = centre + (A sin(n_x Ω t + φ), B sin(n_y Ω t)), Ω = 2π / period_s."""

    a_m: float = 2.0
    b_m: float = 1.0
    n_x: int = 3
    n_y: int = 2
    phase_rad: float = math.pi / 2.0
    period_s: float = 120.0
    center_m: tuple = (0.0, 0.0)
    kind: ClassVar[str] = "lissajous"

    def __post_init__(self):
        _num("a_m", self.a_m, positive=True)
        _num("b_m", self.b_m, positive=True)
        _num("n_x", self.n_x, positive=True, integer=True)
        _num("n_y", self.n_y, positive=True, integer=True)
        _num("period_s", self.period_s, positive=True)
        _num("phase_rad", self.phase_rad)

    def sample(self, t) -> PathSample:
        t = np.asarray(t, dtype=float)
        w = 2.0 * np.pi / self.period_s
        wx, wy = self.n_x * w, self.n_y * w
        ax = wx * t + self.phase_rad
        ay = wy * t
        A, B = self.a_m, self.b_m
        p = _xy(self.center_m[0] + A * np.sin(ax), self.center_m[1] + B * np.sin(ay))
        v = _xy(A * wx * np.cos(ax), B * wy * np.cos(ay))
        a = _xy(-A * wx**2 * np.sin(ax), -B * wy**2 * np.sin(ay))
        j = _xy(-A * wx**3 * np.cos(ax), -B * wy**3 * np.cos(ay))
        return PathSample(p, v, a, j)


@PATHS.register("spline")
@dataclass(frozen=True)
class Spline(Path):
    """Time-parameterised C² cubic spline through waypoints.

    Each coordinate is a cubic spline in t through (times_s[k], waypoints_m[k]).
    ``boundary='natural'`` (zero second derivative at the ends, constant-velocity
    extrapolation outside the time span) or ``'periodic'`` (the last waypoint
    must equal the first; the path repeats with period times_s[-1] − times_s[0]).

    Parameters
    ----------
    waypoints_m : sequence of (x, y), length n >= 3
    times_s : sequence of float, length n, strictly increasing
    boundary : {'natural', 'periodic'}
    """

    waypoints_m: tuple = ((0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (3.0, -1.0))
    times_s: tuple = (0.0, 10.0, 20.0, 30.0)
    boundary: str = "natural"
    kind: ClassVar[str] = "spline"
    _m: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        P = np.asarray(self.waypoints_m, dtype=float)
        T = np.asarray(self.times_s, dtype=float)
        if P.ndim != 2 or P.shape[1] != 2 or len(P) < 3 or not np.all(np.isfinite(P)):
            raise ConfigError("waypoints_m", self.waypoints_m, "must be a list of at least 3 finite [x, y] points")
        if T.shape != (len(P),) or not np.all(np.isfinite(T)) or np.any(np.diff(T) <= 0):
            raise ConfigError(
                "times_s", self.times_s, f"must be {len(P)} finite, strictly increasing times (one per waypoint)"
            )
        if self.boundary not in ("natural", "periodic"):
            raise ConfigError("boundary", self.boundary, "allowed: natural, periodic")
        if self.boundary == "periodic" and not np.allclose(P[0], P[-1]):
            raise ConfigError("waypoints_m", self.waypoints_m, "a periodic spline must end where it starts")
        object.__setattr__(self, "_m", self._second_derivatives(T, P))

    def _second_derivatives(self, T, P):
        n = len(T)
        h = np.diff(T)
        A = np.zeros((n, n))
        rhs = np.zeros((n, 2))
        for k in range(1, n - 1):
            A[k, k - 1] = h[k - 1]
            A[k, k] = 2.0 * (h[k - 1] + h[k])
            A[k, k + 1] = h[k]
            rhs[k] = 6.0 * ((P[k + 1] - P[k]) / h[k] - (P[k] - P[k - 1]) / h[k - 1])
        if self.boundary == "natural":
            A[0, 0] = A[-1, -1] = 1.0
        else:
            # M_0 = M_{n-1}, and slope continuity across the wrap.
            A[0, 0], A[0, -1] = 1.0, -1.0
            A[-1, 0] = 2.0 * h[0]
            A[-1, 1] = h[0]
            A[-1, -2] = h[-1]
            A[-1, -1] = 2.0 * h[-1]
            rhs[-1] = 6.0 * ((P[1] - P[0]) / h[0] - (P[-1] - P[-2]) / h[-1])
        return np.linalg.solve(A, rhs)

    def sample(self, t) -> PathSample:
        t = np.asarray(t, dtype=float)
        T = np.asarray(self.times_s, float)
        P = np.asarray(self.waypoints_m, float)
        M = self._m
        if self.boundary == "periodic":
            span = T[-1] - T[0]
            tt = T[0] + np.mod(t - T[0], span)
        else:
            tt = t
        k = np.clip(np.searchsorted(T, tt, side="right") - 1, 0, len(T) - 2)
        h = (T[k + 1] - T[k])[..., None]
        tc = np.clip(tt, T[0], T[-1]) if self.boundary == "natural" else tt
        a = T[k + 1][..., None] - tc[..., None]
        b = tc[..., None] - T[k][..., None]
        Mk, Mk1, Pk, Pk1 = M[k], M[k + 1], P[k], P[k + 1]
        p = (Mk * a**3 + Mk1 * b**3) / (6 * h) + (Pk / h - Mk * h / 6) * a + (Pk1 / h - Mk1 * h / 6) * b
        v = (-Mk * a**2 + Mk1 * b**2) / (2 * h) - (Pk / h - Mk * h / 6) + (Pk1 / h - Mk1 * h / 6)
        acc = (Mk * a + Mk1 * b) / h
        jerk = (Mk1 - Mk) / h
        if self.boundary == "natural":
            # Outside the time span: constant-velocity extrapolation from the end point.
            dt = (tt - tc)[..., None]
            outside = dt != 0.0
            p = np.where(outside, p + v * dt, p)
            acc = np.where(outside, 0.0, acc)
            jerk = np.where(outside, 0.0, jerk)
        return PathSample(p, v, acc, np.broadcast_to(jerk, p.shape).copy())


def path_from_config(cfg: dict, field: str = "reference.path") -> Path:
    """Build a registered path from a mapping with ``kind`` and its parameters."""
    from .schema import build_dataclass

    kind = cfg.get("kind", "figure_eight")
    cls = PATHS.get(kind, f"{field}.kind")
    return build_dataclass(cls, {k: v for k, v in cfg.items() if k != "kind"}, field)
