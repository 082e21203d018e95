"""Formations: robot i's reference path from the formation centre path.

Three kinds of formation (each a frozen dataclass, registered by name):

- world-fixed offsets, p_i(t) = c(t) + d_i (the spec's 'triangle');
- path-frame offsets, p_i(t) = c(t) + R(ψ(t)) d_i with ψ the centre path's
  heading, so the shape turns with the path;
- the platoon (time lag), p_i(t) = c(t − lag_i) (the spec's 'platoon', lag_i = (i − 1) λ).

Generators give offsets for any m: line, wedge, circle, grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .geometry import rotate
from .references import Path, PathSample
from .registry import Registry
from .schema import check_keys, choice, join, number

FORMATIONS: Registry = Registry("formation")

_SQ3 = math.sqrt(3.0)
#: The spec's triangle: three robots on an equilateral triangle, one at its centre.
TRIANGLE_OFFSETS_M = ((0.5, 0.0), (-0.25, 0.25 * _SQ3), (-0.25, -0.25 * _SQ3), (0.0, 0.0))


@dataclass(frozen=True)
class Formation:
    """Reference of each robot derived from a centre path.

    Attributes
    ----------
    offsets_m : tuple of (dx, dy), length m
        Offsets d_i (m), in the world frame or in the path frame.
    frame : {'world', 'path'}
        Frame of the offsets.
    lags_s : tuple of float, length m
        Time lags (s): robot i follows the centre path delayed by lags_s[i].
    name : str
        Preset or generator name, for reports.
    """

    offsets_m: tuple
    frame: str
    lags_s: tuple
    name: str = "custom"

    def __post_init__(self):
        if len(self.offsets_m) != len(self.lags_s):
            raise ConfigError("formation", self.name, "offsets and lags must have one entry per robot")
        choice(self.frame, "formation.frame", ("world", "path"))

    @property
    def size(self) -> int:
        return len(self.offsets_m)

    def sample(self, path: Path, t) -> PathSample:
        """Reference positions and derivatives of every robot.

        Parameters
        ----------
        path : Path
            The formation centre path c(t).
        t : ndarray, shape (T,)

        Returns
        -------
        PathSample
            With arrays of shape (T, m, 2).
        """
        t = np.asarray(t, dtype=float)
        lags = np.asarray(self.lags_s, dtype=float)
        d = np.asarray(self.offsets_m, dtype=float)  # (m, 2)
        if np.all(lags == 0.0):
            c = path.sample(t)
            cs = [np.repeat(x[:, None, :], self.size, axis=1) for x in (c.p, c.v, c.a, c.j)]
        else:
            cols = [path.sample(t - lag) for lag in lags]
            cs = [np.stack([getattr(s, n) for s in cols], axis=1) for n in ("p", "v", "a", "j")]
        p, v, a, j = cs
        if not np.any(d):
            return PathSample(p, v, a, j)
        if self.frame == "world":
            return PathSample(p + d, v, a, j)
        # Path frame: p = c + R(ψ) d, ψ = atan2(ċ_y, ċ_x).
        #   ṗ = ċ + ψ̇ J R d,   p̈ = c̈ + ψ̈ J R d − ψ̇² R d,
        #   ψ̇ = n / s², n = ċ_x c̈_y − ċ_y c̈_x, s² = |ċ|², ψ̈ = (ṅ s² − n ṡ²) / s⁴.
        s2 = np.sum(v * v, -1)
        if np.any(s2 <= 1e-18):
            raise ConfigError("formation.frame", "path", "path-frame offsets need a centre path that never stops")
        n = v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]
        ndot = v[..., 0] * j[..., 1] - v[..., 1] * j[..., 0]
        s2dot = 2.0 * np.sum(v * a, -1)
        psi = np.arctan2(v[..., 1], v[..., 0])
        psid = n / s2
        psidd = (ndot * s2 - n * s2dot) / (s2 * s2)
        Rd = rotate(psi, np.broadcast_to(d, p.shape))
        JRd = np.stack([-Rd[..., 1], Rd[..., 0]], -1)
        pp = p + Rd
        vv = v + psid[..., None] * JRd
        aa = a + psidd[..., None] * JRd - (psid**2)[..., None] * Rd
        # The jerk of offset points is not needed by any reference quantity.
        return PathSample(pp, vv, aa, np.full_like(pp, np.nan))


def _offsets_line(m, spacing):
    return tuple((0.0, spacing * (0.5 * (m - 1) - i)) for i in range(m))


def _offsets_wedge(m, spacing):
    out = [(0.0, 0.0)]
    for i in range(1, m):
        rank = (i + 1) // 2
        side = 1.0 if i % 2 else -1.0
        out.append((-spacing * rank * math.cos(math.pi / 6), side * spacing * rank * math.sin(math.pi / 6)))
    return tuple(out)


def _offsets_circle(m, radius):
    return tuple((radius * math.cos(2 * math.pi * i / m), radius * math.sin(2 * math.pi * i / m)) for i in range(m))


def _offsets_grid(m, spacing):
    cols = math.ceil(math.sqrt(m))
    rows = math.ceil(m / cols)
    out = []
    for i in range(m):
        r, c = divmod(i, cols)
        out.append((spacing * (0.5 * (rows - 1) - r), spacing * (c - 0.5 * (cols - 1))))
    return tuple(out)


_GENERATORS = {"line": _offsets_line, "wedge": _offsets_wedge, "circle": _offsets_circle, "grid": _offsets_grid}


def _frame(cfg, field):
    return choice(cfg.get("frame", "world"), join(field, "frame"), ("world", "path"))


@FORMATIONS.register("triangle")
def _triangle(cfg, m, field):
    """The spec's triangle (m = 4), world-fixed; ``scale`` multiplies the offsets."""
    check_keys(cfg, ("kind", "scale"), field)
    if m != 4:
        raise ConfigError(
            join(field, "kind"),
            "triangle",
            f"the triangle preset has 4 robots, the scenario has {m}; use circle, wedge, line, grid or offsets",
        )
    s = number(cfg.get("scale", 1.0), join(field, "scale"), positive=True)
    return Formation(tuple((s * x, s * y) for x, y in TRIANGLE_OFFSETS_M), "world", (0.0,) * m, "triangle")


@FORMATIONS.register("platoon")
def _platoon(cfg, m, field):
    """The spec's platoon: p_i(t) = c(t − (i − 1) λ), λ = ``lag_s``."""
    check_keys(cfg, ("kind", "lag_s"), field)
    lag = number(cfg.get("lag_s", 2.0), join(field, "lag_s"), nonneg=True)
    return Formation(((0.0, 0.0),) * m, "world", tuple(i * lag for i in range(m)), "platoon")


@FORMATIONS.register("offsets")
def _explicit(cfg, m, field):
    """Explicit offsets (and optional per-robot lags), in the world or the path frame."""
    check_keys(cfg, ("kind", "offsets_m", "frame", "lags_s"), field)
    frame = _frame(cfg, field)
    offs = cfg.get("offsets_m")
    if not isinstance(offs, (list, tuple)) or len(offs) != m:
        raise ConfigError(join(field, "offsets_m"), offs, f"must be a list of {m} [dx, dy] offsets (one per robot)")
    offs_t = []
    for i, o in enumerate(offs):
        f = join(join(field, "offsets_m"), i)
        if not isinstance(o, (list, tuple)) or len(o) != 2:
            raise ConfigError(f, o, "must be [dx, dy] in m")
        offs_t.append((number(o[0], join(f, 0)), number(o[1], join(f, 1))))
    lags = cfg.get("lags_s", [0.0] * m)
    if not isinstance(lags, (list, tuple)) or len(lags) != m:
        raise ConfigError(join(field, "lags_s"), lags, f"must be a list of {m} lags in s (one per robot)")
    lags_t = tuple(number(x, join(join(field, "lags_s"), i), nonneg=True) for i, x in enumerate(lags))
    return Formation(tuple(offs_t), frame, lags_t, "offsets")


def _generated(kind, size_key):
    def build(cfg, m, field):
        check_keys(cfg, ("kind", size_key, "frame"), field)
        size = number(cfg.get(size_key, 0.5), join(field, size_key), positive=True)
        return Formation(_GENERATORS[kind](m, size), _frame(cfg, field), (0.0,) * m, kind)

    build.__doc__ = f"Generated {kind} offsets for any m; ``{size_key}`` sets the size."
    return build


for _kind, _key in (("line", "spacing_m"), ("wedge", "spacing_m"), ("grid", "spacing_m"), ("circle", "radius_m")):
    FORMATIONS.register(_kind)(_generated(_kind, _key))


def formation_from_config(cfg, m: int, field: str = "reference.formation") -> Formation:
    """Build the formation of ``m`` robots from a mapping (or a bare preset name).

    Accepted forms::

        {kind: triangle}                      # spec preset, m = 4
        {kind: platoon, lag_s: 2.0}           # lag_i = (i - 1) * lag_s
        {kind: offsets, offsets_m: [[dx, dy], ...], frame: world|path, lags_s: [...]}
        {kind: line|wedge|grid, spacing_m: 0.5, frame: world|path}
        {kind: circle, radius_m: 0.5, frame: world|path}
    """
    if isinstance(cfg, str):
        cfg = {"kind": cfg}
    if not isinstance(cfg, dict):
        raise ConfigError(field, cfg, "must be a preset name or a mapping with 'kind'")
    build = FORMATIONS.get(cfg.get("kind"), join(field, "kind"))
    return build(cfg, m, field)
