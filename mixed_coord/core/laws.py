"""Tracking errors, tracking laws and coupling terms (paper eq. 4, 5, 10, 11).

Pure functions over numpy arrays with batch axes first; they work for one
robot (shape (3,)) and for batches (shape (..., 3)) alike. This is the only
copy of the control arithmetic: the in-process engines and the robot nodes
all call these functions.
"""

from __future__ import annotations

import numpy as np

from .geometry import rotate, rotate_inv, sinc, wrap_angle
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


def tracking_error_body(q, q_ref):
    """Unicycle tracking error in the body frame.

    e_x = cos θ (x_r − x) + sin θ (y_r − y), e_y = −sin θ (x_r − x) + cos θ (y_r − y),
    e_θ = wrap(θ_r − θ).

    Parameters
    ----------
    q, q_ref : ndarray, shape (..., 3)
        Pose and reference pose (x, y, θ), world frame.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    q = np.asarray(q, dtype=float)
    q_ref = np.asarray(q_ref, dtype=float)
    return np.stack(body_error(q[..., 0], q[..., 1], q[..., 2], q_ref[..., 0], q_ref[..., 1], q_ref[..., 2]), -1)


def tracking_error_world(q, q_ref):
    """Omni-wheel tracking error in the world frame: e = (x_r − x, y_r − y, wrap(θ_r − θ)).

    Parameters
    ----------
    q, q_ref : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    q = np.asarray(q, dtype=float)
    q_ref = np.asarray(q_ref, dtype=float)
    return np.stack(world_error(q[..., 0], q[..., 1], q[..., 2], q_ref[..., 0], q_ref[..., 1], q_ref[..., 2]), -1)


def tracking_error(q, q_ref, body_frame):
    """Tracking error of mixed robots: body frame where ``body_frame`` is true (unicycles).

    Parameters
    ----------
    q, q_ref : ndarray, shape (..., 3)
    body_frame : bool or ndarray of bool, shape (...)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    eb = tracking_error_body(q, q_ref)
    ew = tracking_error_world(q, q_ref)
    return np.where(np.asarray(body_frame)[..., None], eb, ew)


def shared_error(e, theta, body_frame, sharing: str):
    """The (e_x, e_y) a robot sends to its neighbours.

    ``as-measured`` (the paper's choice): the numbers its own law uses, body frame
    for a unicycle, world frame for an omni robot. ``world-frame``: always the
    world-frame position error, R(θ) e for a body-frame error.

    Parameters
    ----------
    e : ndarray, shape (..., 3)
    theta : ndarray, shape (...)
    body_frame : bool or ndarray of bool, shape (...)
    sharing : {'as-measured', 'world-frame'}

    Returns
    -------
    ndarray, shape (..., 2)
    """
    e = np.asarray(e, dtype=float)
    if sharing == "as-measured":
        return e[..., :2].copy()
    return np.where(np.asarray(body_frame)[..., None], rotate(theta, e[..., :2]), e[..., :2])


def received_in_own_frame(e_nb, theta, body_frame, sharing: str):
    """Neighbour errors as the receiver's law uses them.

    As-measured sharing uses the numbers as they arrive; world-frame sharing
    rotates them into a unicycle receiver's body frame, R(θ_i)ᵀ ê_j.

    Parameters
    ----------
    e_nb : ndarray, shape (..., 2)
    theta : ndarray, shape (...)
        Receiver heading (rad).
    body_frame : bool or ndarray of bool, shape (...)
        Receiver is a unicycle.
    sharing : {'as-measured', 'world-frame'}

    Returns
    -------
    ndarray, shape (..., 2)
    """
    e_nb = np.asarray(e_nb, dtype=float)
    if sharing == "as-measured":
        return e_nb
    return np.where(np.asarray(body_frame)[..., None], rotate_inv(theta, e_nb), e_nb)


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


def unicycle_law(e, v_r, omega_r, gains, c):
    """Unicycle tracking law with coupling (paper eq. 4; eq. 10 with delayed ê).

    v = v_r cos e_θ + k_xu e_x + c_x,
    ω = ω_r + k_yu v_r e_y sinc(e_θ) + k_θu e_θ + c_y.

    Parameters
    ----------
    e : ndarray, shape (..., 3)
        Body-frame error (e_x, e_y, e_θ).
    v_r, omega_r : ndarray, shape (...)
        Reference speed (m/s) and turn rate (rad/s).
    gains : sequence of 3 floats
        (k_xu, k_yu, k_θu).
    c : ndarray, shape (..., 2)
        Coupling term (c_x, c_y).

    Returns
    -------
    ndarray, shape (..., 2)
        (v, ω) in m/s, rad/s.
    """
    kx, ky, kt = gains
    e = np.asarray(e, dtype=float)
    c = np.asarray(c, dtype=float)
    return np.stack(unicycle_inputs(e[..., 0], e[..., 1], e[..., 2], v_r, omega_r, kx, ky, kt, c[..., 0], c[..., 1]),
                    -1)


def unicycle_inputs(ex, ey, et, v_r, omega_r, kx, ky, kt, cx, cy):
    """Component form of :func:`unicycle_law`: returns (v, ω) (arrays of one shape, or floats)."""
    v = v_r * np.cos(et) + kx * ex + cx
    w = omega_r + ky * v_r * ey * sinc(et) + kt * et + cy
    return v, w


def omni_task_velocity(e, qdot_r, gains, c):
    """World velocity the omni law commands: q̇_r + K e + (c_x, c_y, 0) (paper eq. 5/11, task-space form).

    Parameters
    ----------
    e : ndarray, shape (..., 3)
        World-frame error.
    qdot_r : ndarray, shape (..., 3)
        Reference world velocity (ẋ_r, ẏ_r, θ̇_r).
    gains : ndarray, shape (3,) or (..., 3)
        (k_xo, k_yo, k_θo).
    c : ndarray, shape (..., 2)
        Coupling term; zeros for the printed eq. 5, which adds it to the wheels.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    e = np.asarray(e, dtype=float)
    qdot_r = np.asarray(qdot_r, dtype=float)
    K = np.asarray(gains, dtype=float)
    c = np.asarray(c, dtype=float)
    return np.stack(omni_task_components(e[..., 0], e[..., 1], e[..., 2], qdot_r[..., 0], qdot_r[..., 1],
                                         qdot_r[..., 2], K[..., 0], K[..., 1], K[..., 2], c[..., 0], c[..., 1]), -1)


def omni_task_components(ex, ey, et, xd_r, yd_r, thd_r, kx, ky, kt, cx, cy):
    """Component form of :func:`omni_task_velocity`: (v_x, v_y, v_θ) = q̇_r + K e + (c_x, c_y, 0)."""
    return (xd_r + kx * ex) + cx, (yd_r + ky * ey) + cy, thd_r + kt * et


def mat3_apply(M, a, b, c):
    """(M @ (a, b, c)) by components, summed left to right; M indexable as M[i][j] (floats or arrays)."""
    return (M[0][0] * a + M[0][1] * b + M[0][2] * c, M[1][0] * a + M[1][1] * b + M[1][2] * c,
            M[2][0] * a + M[2][1] * b + M[2][2] * c)


def wheels_from_world(B_inv, th, vx, vy, vth):
    """Wheel speeds A(θ)⁻¹ (v_x, v_y, v_θ) by components (B_inv indexable as B_inv[i][j])."""
    c, s = np.cos(th), np.sin(th)
    return mat3_apply(B_inv, c * vx + s * vy, -s * vx + c * vy, vth)


def world_to_wheels(B_inv, theta, qdot):
    """Wheel speeds w = A(θ)⁻¹ q̇ = B⁻¹ diag(R(θ)ᵀ, 1) q̇.

    Parameters
    ----------
    B_inv : ndarray, shape (3, 3) or (..., 3, 3)
    theta : ndarray, shape (...)
    qdot : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    qdot = np.asarray(qdot, dtype=float)
    B_inv = np.asarray(B_inv, dtype=float)
    M = [[B_inv[..., i, j] for j in range(3)] for i in range(3)]
    return np.stack(wheels_from_world(M, theta, qdot[..., 0], qdot[..., 1], qdot[..., 2]), -1)


def omni_law(model, theta, e, qdot_r, gains, c, injection: str = "task-space"):
    """Omni-wheel tracking law with coupling (paper eq. 5/11).

    task-space (the form the proof, eq. 6, uses; the default)::

        w = A(θ)⁻¹ (q̇_r + K e + (c_x, c_y, 0)),   K = diag(k_xo, k_yo, k_θo)

    wheel (eq. 5 as printed): ``w = A(θ)⁻¹ (q̇_r + K e) + (c_x, c_y, 0)``.

    Parameters
    ----------
    model : OmniWheel3
    theta : ndarray, shape (...)
        Measured heading (rad).
    e : ndarray, shape (..., 3)
        World-frame error.
    qdot_r : ndarray, shape (..., 3)
        Reference world velocity (ẋ_r, ẏ_r, θ̇_r).
    gains : sequence of 3 floats
        (k_xo, k_yo, k_θo).
    c : ndarray, shape (..., 2)
    injection : {'task-space', 'wheel'}

    Returns
    -------
    ndarray, shape (..., 3)
        Wheel rim speeds (m/s).
    """
    c = np.asarray(c, dtype=float)
    if injection == "task-space":
        return world_to_wheels(model.B_inv, theta, omni_task_velocity(e, qdot_r, gains, c))
    w = world_to_wheels(model.B_inv, theta, omni_task_velocity(e, qdot_r, gains, np.zeros_like(c)))
    return w + np.concatenate([c, np.zeros_like(c[..., :1])], -1)
