"""Tracking errors, tracking laws and coupling terms (paper eq. 4, 5, 10, 11), in component form.

Each function takes and returns separate components (Python floats for one
robot, arrays of one shape for many), so the one definition serves every
engine: the sample step (:mod:`mixed_coord.core.step`) and the robot models
(:mod:`mixed_coord.core.models`) are made of these functions.
"""

from __future__ import annotations

import numpy as np

from .geometry import sinc, wrap_angle
from .registry import Registry

COUPLINGS: Registry = Registry("coupling law")

SHARING_MODES = ("as-measured", "world-frame")
OMNI_INJECTIONS = ("task-space", "wheel")


def body_error(x, y, th, xr, yr, thr):
    """Body-frame error components (e_x, e_y, e_θ) of poses (x, y, θ) w.r.t. references (arrays or floats)."""
    dx, dy = xr - x, yr - y
    c, s = np.cos(th), np.sin(th)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(thr - th)


def world_error(x, y, th, xr, yr, thr):
    """World-frame error components (x_r − x, y_r − y, wrap(θ_r − θ))."""
    return xr - x, yr - y, wrap_angle(thr - th)


@COUPLINGS.register("paper")
def paper_coupling(e_own, e_nb, k, sat=None):
    """One link's contribution to the paper's coupling term (eq. 4/5, delayed: eq. 10/11).

    c_a = k_a · ê_a · (e_a − ê_a) / sqrt(1 + e_a² + ê_a²), per axis a ∈ {x, y}
    (as printed: per axis, not a 2-D norm).

    Error dynamics: quadratic in the errors, so it vanishes to first order about
    the reference (the linearised closed loop is the uncoupled one, whatever
    the graph and the delay); without delay its contributions cancel in
    Σ_i e_iᵀ c_i (Theorem 1), but it is not synchronising: an undisturbed robot
    (e_i = 0) is pushed by −k ê_j² / sqrt(1 + ê_j²).

    Parameters
    ----------
    e_own : ndarray, shape (..., 2)
        The receiver's current (e_x, e_y).
    e_nb : ndarray, shape (..., 2)
        The neighbour's latest received (ê_x, ê_y).
    k : ndarray, shape (..., 2)
        Link gains (k_x, k_y).
    sat : float, optional
        Unused (the signature all coupling laws share).

    Returns
    -------
    ndarray, shape (..., 2)
    """
    return k * e_nb * (e_own - e_nb) / np.sqrt(1.0 + e_own * e_own + e_nb * e_nb)


@COUPLINGS.register("consensus")
def consensus_coupling(e_own, e_nb, k, sat=None):
    """One link's contribution to the consensus (synchronisation) coupling: c_a = k_a (e_a − ê_a).

    The mutual coupling on tracking errors of the cross-coupled and
    virtual-structure literature (e.g. Sadowska et al., the paper's ref. [7]).
    Omni robots (task-space injection, as-measured world-frame errors): with
    ė_i = −K e_i − c_i the delay-free closed loop is, per axis a ∈ {x, y},
    ė_a = −(k_a^o I_m + k_a^c L) e_a (L the graph Laplacian of the link
    gains; stacked: ė = −(K ⊗ I + k·L) e), stable for every symmetric
    non-negative gain graph because L ⪰ 0 and K ≻ 0. Unicycles: c_x adds to v
    (ė_x ≈ −k_x^u e_x − c_x) and c_y to ω, which moves e_y through
    ė_y ≈ v_r e_θ; the linearisation about the reference is time varying
    (v_r, ω_r) and its stability is what ``mixed-coord analyze`` computes.

    Parameters and return value as :func:`paper_coupling`.
    """
    return k * (e_own - e_nb)


@COUPLINGS.register("consensus-saturated")
def consensus_saturated_coupling(e_own, e_nb, k, sat=0.1):
    """Consensus through a smooth saturation: c_a = k_a · s · tanh((e_a − ê_a) / s).

    Equal to :func:`consensus_coupling` to first order (same linearisation, same
    delay-free stability condition), but each link's term is bounded by
    k_a · s however large a perturbation is (``coupling.saturation_m`` = s).

    Parameters and return value as :func:`paper_coupling`; ``sat`` is s (> 0).
    """
    return k * (sat * np.tanh((e_own - e_nb) / sat))


def unicycle_inputs(ex, ey, et, v_r, omega_r, kx, ky, kt, cx, cy):
    """Unicycle tracking law with coupling (paper eq. 4; eq. 10 with delayed ê): returns (v, ω).

    v = v_r cos e_θ + k_x e_x + c_x,
    ω = ω_r + k_y v_r e_y sinc(e_θ) + k_θ e_θ + c_y,

    e = (e_x, e_y, e_θ) the body-frame error, (v_r, ω_r) the reference speed and
    turn rate, (c_x, c_y) the coupling term.
    """
    v = v_r * np.cos(et) + kx * ex + cx
    w = omega_r + ky * v_r * ey * sinc(et) + kt * et + cy
    return v, w


def omni_task_components(ex, ey, et, xd_r, yd_r, thd_r, kx, ky, kt, cx, cy):
    """The task-space law (paper eq. 5/11): world velocity (v_x, v_y, v_θ) = q̇_r + K e + (c_x, c_y, 0).

    e the world-frame error, q̇_r = (ẋ_r, ẏ_r, θ̇_r) the reference velocity,
    K = diag(k_x, k_y, k_θ); a holonomic model turns it into its inputs.
    """
    return (xd_r + kx * ex) + cx, (yd_r + ky * ey) + cy, thd_r + kt * et


class Columns:
    """A 3×3 matrix whose entries are per-slot arrays (a stacked model's), kept also as its columns.

    ``M[i][j]`` reads an entry as for a nested tuple; :func:`mat3_apply` on array components multiplies
    whole columns (3, n) instead of nine entries: the same products and the same left-to-right sums per
    row, so the same numbers bit for bit, in a third of the array operations.
    """

    __slots__ = ("rows", "cols")

    def __init__(self, rows):
        self.rows = rows
        cols = []
        for j in range(3):
            col = np.broadcast_arrays(*[np.asarray(rows[i][j], dtype=float) for i in range(3)])
            col = np.array(col)
            cols.append(col if col.ndim == 2 else col[:, None])
        self.cols = tuple(cols)

    def __getitem__(self, i):
        return self.rows[i]


def mat3_apply(M, a, b, c):
    """(M @ (a, b, c)) by components, summed left to right; M indexable as M[i][j] (floats or arrays)."""
    if type(M) is Columns and type(a) is np.ndarray:
        c0, c1, c2 = M.cols
        out = c0 * a
        out += c1 * b
        out += c2 * c
        return out[0], out[1], out[2]
    return (
        M[0][0] * a + M[0][1] * b + M[0][2] * c,
        M[1][0] * a + M[1][1] * b + M[1][2] * c,
        M[2][0] * a + M[2][1] * b + M[2][2] * c,
    )


def wheels_from_world(B_inv, th, vx, vy, vth):
    """Wheel speeds A(θ)⁻¹ (v_x, v_y, v_θ) by components (B_inv indexable as B_inv[i][j])."""
    c, s = np.cos(th), np.sin(th)
    return mat3_apply(B_inv, c * vx + s * vy, -s * vx + c * vy, vth)
