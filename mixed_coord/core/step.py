"""The sample step, defined once: errors, shared values, held values, coupling, law, limits, motion, divergence.

Every engine runs sample k of robot i as these functions, in this order:

1. :func:`measure` -> the tracking error e_k (body frame for non-holonomic
   models, world frame for holonomic ones);
2. :func:`shared` -> the (e_x, e_y) sent to the neighbours (as measured, or
   rotated into the world frame under ``coupling.sharing: world-frame``);
3. :func:`held` -> the stale-data policy applied to the newest value that
   arrived from each neighbour (``hold``, ``drop-after-age``, ``predict``);
4. :func:`received` and :func:`coupling` -> the coupling term c (held values
   in the receiver's frame, the registered coupling law per link and axis,
   summed in ascending neighbour order);
5. :func:`command` -> the model's tracking law with c (or a drive-away's fixed
   twist), then the model's input limits;
6. :func:`advance` -> the exact zero-order-hold step of the model's body
   twist, plus a push perturbation's velocity;
7. :func:`diverged` -> whether the run must stop.

The functions work in **component form**: arguments are Python floats (one
robot: :class:`~mixed_coord.core.agent.RobotAgent`, which the robot nodes run)
or arrays of one shape (the batched engine's slots, the linearisation's
columns), with the same operations in the same order, so every engine gets
the same numbers bit for bit. Where a choice depends on the robot or the
member (frame, sharing, injection), it is a bool for one robot and an array
of bools for many (:func:`~mixed_coord.core.models.base.select`). The
compiled kernel (:mod:`mixed_coord.sim._numba_kernel`) is the one
transcription of these functions; tests check it against them.
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import zoh_components
from .laws import body_error, world_error
from .models.base import select

STALE_POLICIES = ("hold", "drop-after-age", "predict")


def measure(body, x, y, th, xr, yr, thr):
    """Tracking error (e_x, e_y, e_θ): :func:`body_error` where ``body``, else :func:`world_error`."""
    if body is True:
        return body_error(x, y, th, xr, yr, thr)
    if body is False:
        return world_error(x, y, th, xr, yr, thr)
    bx, by, bt = body_error(x, y, th, xr, yr, thr)
    wx, wy, _ = world_error(x, y, th, xr, yr, thr)
    return np.where(body, bx, wx), np.where(body, by, wy), bt


def shared(turn, ex, ey, th):
    """The (e_x, e_y) a robot sends: as measured, or R(θ) e where ``turn`` (a body-frame robot under
    world-frame sharing)."""
    if turn is False:
        return ex, ey
    c, s = np.cos(th), np.sin(th)
    return select(turn, c * ex - s * ey, ex), select(turn, s * ex + c * ey, ey)


def received(turn, vx, vy, th):
    """A held value as the receiver's law uses it: R(θ)ᵀ v where ``turn`` (a body-frame receiver under
    world-frame sharing), else as it arrived."""
    if turn is False:
        return vx, vy
    c, s = np.cos(th), np.sin(th)
    return select(turn, c * vx + s * vy, vx), select(turn, -s * vx + c * vy, vy)


def held(policy: str, age, max_age, vx, vy, dth=None):
    """The stale-data policy on a value ``age`` samples old: (value, present).

    ``hold`` uses it as it is; ``drop-after-age`` drops it (present False) once
    ``age > max_age``; ``predict`` turns a body-frame value with the sender's
    reference heading change ``dth`` = θ_r,j(k) − θ_r,j(k − age) (R(dth)ᵀ v;
    ``dth`` None: nothing to turn). Floats, or arrays with ``present`` an array.
    """
    if policy == "drop-after-age":
        return vx, vy, age <= max_age
    if policy == "predict" and dth is not None:
        c, s = np.cos(dth), np.sin(dth)
        return c * vx + s * vy, -s * vx + c * vy, True
    return vx, vy, True


def coupling(fn, ex, ey, values, sat):
    """Coupling term (c_x, c_y) = Σ_links fn(e, ê, k, sat) per axis, in the order of ``values``.

    ``values``: (ê_x, ê_y, k_x, k_y) per link whose term is in the law (the
    receiver's own frame), in ascending neighbour order.
    """
    cx = cy = 0.0
    for vx, vy, kx, ky in values:
        cx = cx + fn(ex, vx, kx, sat)
        cy = cy + fn(ey, vy, ky, sat)
    return cx, cy


def command(model, e, ref, gains, c, th, wheel, prev, h, limited=True):
    """The model's input at sample k: its tracking law with coupling c, then its limits."""
    inp = model.control(e, ref, gains, c, th, wheel, prev)
    return model.limit(inp, prev, h) if limited else inp


def command_into(model, out, work, e, ref, gains, c, th, wheel, prev, h, limited=True):
    """:func:`command` on a stacked model's arrays, its law written into ``out`` (``model.control_into``, the same
    numbers bit for bit; ``work`` its scratch rows)."""
    inp = model.control_into(out, e, ref, gains, c, th, wheel, prev, work)
    return model.limit(inp, prev, h) if limited else inp


def fixed_command(model, twist, prev, h, limited=True):
    """The input that produces a fixed body twist (a drive-away perturbation), then the limits."""
    inp = model.input_of(*twist)
    return model.limit(inp, prev, h) if limited else inp


def advance(x, y, th, twist, h, push=None):
    """The pose at t_{k+1}: the exact ZOH step of the body twist over h, plus ``push`` = (ẋ, ẏ) · h."""
    u, s, r = twist
    x, y, th = zoh_components(x, y, th, u, s, r, h)
    if push is not None:
        x, y = x + push[0] * h, y + push[1] * h
    return x, y, th


def diverged(ex, ey, et, x, y, th, max_error_m: float):
    """None if the robot may go on, else why it must stop (one robot, floats)."""
    d2 = ex * ex + ey * ey
    lim = max_error_m
    # fast exact pass: finite values well inside the limit (NaN fails every comparison)
    if d2 < 0.999999 * lim * lim and math.isfinite(x + y + th + et):
        return None
    if not all(math.isfinite(v) for v in (x, y, th, ex, ey, et)):
        return "its state is not finite"
    dist = float(np.hypot(ex, ey))
    if dist > max_error_m:
        return f"its position error {dist:.4g} m exceeds safety.max_error_m = {max_error_m} m"
    return None


# --- the same steps on stacked vectors (histories: (..., 3) errors, (..., 2) values) -------------------------


def shared_errors(e, th, body, sharing: str):
    """:func:`shared` on error vectors e (..., 3) with headings th (...) -> (..., 2)."""
    e = np.asarray(e, dtype=float)
    turn = np.asarray(body, bool) & (sharing == "world-frame")
    sx, sy = shared(turn if turn.any() else False, e[..., 0], e[..., 1], th)
    return np.stack(np.broadcast_arrays(sx, sy), -1)


def received_values(v, th, body, sharing: str):
    """:func:`received` on held values v (..., 2) of receivers with headings th (...) -> (..., 2)."""
    v = np.asarray(v, dtype=float)
    turn = np.asarray(body, bool) & (sharing == "world-frame")
    rx, ry = received(turn if turn.any() else False, v[..., 0], v[..., 1], th)
    return np.stack(np.broadcast_arrays(rx, ry), -1)
