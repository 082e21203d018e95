"""Planar geometry: rotations, angle wrapping, the unnormalised sinc, the exact ZOH step.

Frames follow REP-103: world x east, y north, angles counter-clockwise.
Arrays put batch axes first and components last.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * np.pi


def wrap_angle(a):
    """Wrap angles into (-pi, pi].

    Parameters
    ----------
    a : float or ndarray, any shape
        Angles in rad.

    Returns
    -------
    float or ndarray, same shape
        ``pi - ((pi - a) mod 2 pi)``, so pi maps to pi and -pi maps to pi.
    """
    return np.pi - np.mod(np.pi - a, TWO_PI)


def sinc(z):
    """Unnormalised sinc, sin(z)/z with sinc(0) = 1 (``np.sinc`` is the normalised one).

    Parameters
    ----------
    z : float or ndarray, any shape

    Returns
    -------
    float or ndarray, same shape
    """
    if isinstance(z, float) and math.isfinite(z):  # one number (RobotAgent's hot path): no array round trip
        return math.sin(z) / z if z != 0.0 else 1.0
    z = np.asarray(z, dtype=float)
    zero = z == 0.0
    safe = np.where(zero, 1.0, z)
    out = np.where(zero, 1.0, np.sin(safe) / safe)
    return out if out.ndim else float(out)


def rotation(theta):
    """2-D rotation matrices R(theta).

    Parameters
    ----------
    theta : float or ndarray, shape (...)

    Returns
    -------
    ndarray, shape (..., 2, 2)
        ``[[cos, -sin], [sin, cos]]``.
    """
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def rotate(theta, v):
    """Rotate planar vectors by theta: R(theta) @ v.

    Parameters
    ----------
    theta : float or ndarray, shape (...)
    v : ndarray, shape (..., 2)

    Returns
    -------
    ndarray, shape (..., 2)
    """
    c, s = np.cos(theta), np.sin(theta)
    x, y = v[..., 0], v[..., 1]
    return np.stack([c * x - s * y, s * x + c * y], -1)


def rotate_inv(theta, v):
    """Rotate planar vectors by -theta: R(theta)^T @ v (world -> body)."""
    c, s = np.cos(theta), np.sin(theta)
    x, y = v[..., 0], v[..., 1]
    return np.stack([c * x + s * y, -s * x + c * y], -1)


def zoh_components(x, y, th, u, s, r, h):
    """The exact ZOH step on separate components (arrays of any one shape, or floats).

    Δ(x, y) = h · sinc(r h / 2) · R(θ + r h / 2) · (u, s),  Δθ = r h.
    The one implementation of the step: :func:`zoh_step` and the batched
    engine both call it.
    """
    half = 0.5 * r * h
    scale = h * sinc(half)
    mid = th + half
    c, sn = np.cos(mid), np.sin(mid)
    return x + scale * (c * u - sn * s), y + scale * (sn * u + c * s), th + r * h


def zoh_step(q, twist, h):
    """Exact integration of a body twist held constant for ``h`` seconds.

    For body velocity (u, s) and turn rate r held over h (docs/paper-study.md, "Time"):

        Δ(x, y) = h · sinc(r h / 2) · R(θ + r h / 2) · (u, s),   Δθ = r h.

    Parameters
    ----------
    q : ndarray, shape (..., 3)
        Poses (x, y, θ) in m, m, rad, world frame.
    twist : ndarray, shape (..., 3)
        Body twists (u, s, r) in m/s, m/s, rad/s.
    h : float or ndarray broadcastable to (...)
        Hold time in s.

    Returns
    -------
    ndarray, shape (..., 3)
        Poses after h seconds (θ is not wrapped).
    """
    q = np.asarray(q, dtype=float)
    twist = np.asarray(twist, dtype=float)
    out = zoh_components(q[..., 0], q[..., 1], q[..., 2], twist[..., 0], twist[..., 1], twist[..., 2], h)
    return np.stack(out, -1)


def body_to_world_velocity(theta, twist):
    """World velocity (ẋ, ẏ, θ̇) of a body twist (u, s, r) at heading theta.

    Parameters
    ----------
    theta : float or ndarray, shape (...)
    twist : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    twist = np.asarray(twist, dtype=float)
    xy = rotate(theta, twist[..., :2])
    return np.concatenate([xy, twist[..., 2:3]], -1)
