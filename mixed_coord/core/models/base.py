"""The robot-model contract: what a model module provides, and the registry it registers in.

A model is one module of this package (see ``unicycle.py`` for the shortest
one) defining a frozen dataclass subclass of :class:`RobotModel` registered in
:data:`MODELS`. Its fields are the scenario's ``models.<name>`` section
(defaults, validation in ``__post_init__``); its class attributes say how the
rest of the project treats it:

``name``, ``type_letter``
    Registry name and the letter of type strings ('u-o-m-c').
``input_names``
    The input vector (wheel speeds, (v, ω), (v, δ), ...).
``holonomic``
    False: the error is in the body frame, the reference heading follows the
    path and the unicycle-family law applies (gains ``gains.unicycle``).
    True: world-frame error, heading per ``reference.omni_heading``,
    task-space law (gains ``gains.omni``).
``injections``
    The ``coupling.omni_injection`` values the model's law implements.
``stateful``
    The input limit depends on the previous input (a steering-rate limit).

and its methods, in **component form**: every argument and result is a
tuple of components that are Python floats (one robot, the robot nodes and
the reference engine) or arrays of one shape (the batched engine, the
linearisation), with the same operations in the same order either way, so
both produce the same numbers bit for bit:

``twist_of(inp) -> (u, s, r)``, ``input_of(u, s, r) -> inp``
    Input -> body twist and its inverse.
``control(e, ref, gains, c, th, wheel, prev) -> inp``
    The tracking law: error e = (e_x, e_y, e_θ), reference values at t_k
    ref = (v_r, ω_r, ẋ_r, ẏ_r, θ̇_r), gains (k_x, k_y, k_θ), coupling term
    c = (c_x, c_y), heading θ, ``wheel`` (the wheel injection selected: a bool
    or an array of bools) and the previous input.
``limit(inp, prev, h) -> inp``
    The input limits (saturation keeps the twist's direction where the
    model says so); ``h`` is the sampling time.
``check_reference(robot, t, v_ref, omega_ref)``
    Refuse a reference the model cannot follow (:class:`ConfigError` naming
    the robot and the time).

:meth:`RobotModel.stacked` turns the models of many robots of one class into
one object with the same attribute names holding arrays, which the batched
engine passes to the same methods.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..registry import Registry

MODELS: Registry[type] = Registry("robot model")

INF = math.inf


def finite_positive(name: str, value, allow_none: bool = False) -> None:
    """Raise :class:`ConfigError` unless ``value`` is a finite number > 0 (or None where allowed)."""
    if value is None and allow_none:
        return
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise ConfigError(name, value, "must be a finite number > 0" + (" or null (no limit)" if allow_none else ""))


def limit_or_inf(value):
    """A limit as a number: None (no limit) -> inf."""
    return INF if value is None else float(value)


def ratio(value, lim):
    """The factor in (0, 1] that brings |value| within ``lim`` (1 where it already is; floats or arrays).

    ``lim / |value|`` where ``|value| > lim``: the operation of
    :func:`saturation_scale`, so a component-wise minimum of ratios is that
    function's result bit for bit.
    """
    mag = abs(value)
    if isinstance(mag, float) and isinstance(lim, float):
        return lim / mag if mag > lim else 1.0
    mag = np.abs(value)
    over = mag > lim
    return np.divide(lim, mag, out=np.ones(np.broadcast(mag, lim).shape), where=over)


#: rows of scratch space that :meth:`RobotModel.control_into` and :meth:`RobotModel.twist_into` may use
WORK_ROWS = 11


class Rows(tuple):
    """The rows of a 2-D array as views made once: ``rows[i]`` is a tuple index where ``array[i]`` would make a
    new view each time (which costs as much as a small ufunc call). ``rows.array`` is the array and
    ``rows.block(i, j)`` its rows i..j-1 as one view, made once. The in-place model forms take their arrays so."""

    def __new__(cls, array):
        self = super().__new__(cls, array)  # a 2-D array iterates over its rows
        self.array = array
        self._blocks = {}
        return self

    def block(self, i: int, j: int):
        b = self._blocks.get((i, j))
        if b is None:
            b = self._blocks[i, j] = self.array[i:j]
        return b


def select(mask, a, b):
    """``a`` where ``mask`` else ``b``: a Python choice for a bool, ``np.where`` for an array of bools."""
    if mask is True or mask is False:
        return a if mask else b
    return np.where(mask, a, b)


def clip(x, lo, hi):
    """``x`` clipped to [lo, hi] (floats or arrays)."""
    if isinstance(x, float) and isinstance(lo, float) and isinstance(hi, float):
        return min(max(x, lo), hi)
    return np.minimum(np.maximum(x, lo), hi)


def saturation_scale(values, limits) -> np.ndarray:
    """Common factor in (0, 1] that brings every ``|values[..., c]|`` within ``limits[c]``.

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
    r = np.divide(limits, mag, out=np.ones(np.broadcast(mag, limits).shape), where=over)
    return np.min(r, axis=-1)


class RobotModel:
    """Contract of a robot model (see the module docstring)."""

    name: ClassVar[str]
    type_letter: ClassVar[str]
    input_names: ClassVar[tuple[str, ...]]
    holonomic: ClassVar[bool]
    injections: ClassVar[tuple[str, ...]] = ("task-space",)
    stateful: ClassVar[bool] = False

    # --- derived -------------------------------------------------------------

    @property
    def input_size(self) -> int:
        return len(self.input_names)

    @property
    def error_frame(self) -> str:
        """'world' (holonomic models) or 'body'."""
        return "world" if self.holonomic else "body"

    @property
    def gains_section(self) -> str:
        """The ``gains`` section the law reads: 'omni' (task-space law) or 'unicycle'."""
        return "omni" if self.holonomic else "unicycle"

    @property
    def has_limits(self) -> bool:
        return False

    def initial_input(self) -> tuple:
        """The input held before sample 0 (the ``prev`` of the first :meth:`control` / :meth:`limit`)."""
        return (0.0,) * self.input_size

    # --- the component-form contract ------------------------------------------

    def twist_of(self, inp) -> tuple:  # pragma: no cover - contract
        raise NotImplementedError

    def input_of(self, u, s, r) -> tuple:  # pragma: no cover - contract
        raise NotImplementedError

    def control(self, e, ref, gains, c, th, wheel, prev) -> tuple:  # pragma: no cover - contract
        raise NotImplementedError

    def limit(self, inp, prev, h) -> tuple:
        return inp

    # --- in-place forms for a stacked model (the batched engine's hot loop) --------------------------------

    def control_into(self, out, e, ref, gains, c, th, wheel, prev, work) -> tuple:
        """:meth:`control` on array components, written into ``out`` (:class:`Rows` of an (input_size, n)
        array); returns its rows.

        ``ref`` holds the five reference rows (a :class:`Rows` or a 2-D array), ``work`` is scratch space
        (:class:`Rows` of :data:`WORK_ROWS` rows of n). A model may override this with the same operations in
        the same order on preallocated rows (no temporaries), which gives the same numbers bit for bit
        (``test/core/test_inplace_models.py`` checks every registered model); this default calls
        :meth:`control` and copies.
        """
        for a, v in enumerate(self.control(e, ref, gains, c, th, wheel, prev)):
            out[a][...] = v
        return tuple(out)

    def twist_into(self, U, inp, work) -> None:
        """:meth:`twist_of` of array inputs written into ``U`` (:class:`Rows` of a (3, n) array: u, s, r)."""
        u, s, r = self.twist_of(inp)
        U[0][...], U[1][...], U[2][...] = u, s, r

    def check_reference(self, robot: int, t, v_ref, omega_ref) -> None:
        """Refuse a reference this model cannot follow; robot is 0-based, arrays over t."""

    def check_twist(self, twist, field: str) -> None:
        """Refuse a fixed body twist (a drive-away perturbation) the model cannot produce."""

    #: names of the joints :meth:`wheel_velocities` commands (empty: no wheel-level command interface)
    wheel_joints: ClassVar[tuple[str, ...]] = ()

    def wheel_velocities(self, inp) -> tuple:
        """Joint velocities (rad/s) of an input, in the order of :attr:`wheel_joints` (what a
        forward_command_controller of the wheels takes); only for models that have wheel joints."""
        raise NotImplementedError(f"a {self.name} robot has no wheel-velocity command interface")

    # --- array forms (..., n) of the contract ---------------------------------

    def twist(self, inp):
        """Body twist (u, s, r) of inputs; shape (..., n_in) -> (..., 3)."""
        inp = np.asarray(inp, dtype=float)
        u, s, r = self.twist_of(tuple(inp[..., i] for i in range(self.input_size)))
        return np.stack(np.broadcast_arrays(u, s, r), -1)

    def input_for_twist(self, twist):
        """Inputs of body twists (u, s, r); shape (..., 3) -> (..., n_in)."""
        twist = np.asarray(twist, dtype=float)
        self.check_twist(twist, "twist")
        return np.stack(np.broadcast_arrays(*self.input_of(twist[..., 0], twist[..., 1], twist[..., 2])), -1)

    def saturate(self, inp, prev=None, h: float = 1.0):
        """Inputs within the limits; shape (..., n_in) -> (..., n_in)."""
        inp = np.asarray(inp, dtype=float)
        if not self.has_limits:
            return inp
        comps = tuple(inp[..., i] for i in range(self.input_size))
        prev = (
            self.initial_input()
            if prev is None
            else tuple(np.asarray(prev, float)[..., i] for i in range(self.input_size))
        )
        return np.stack(np.broadcast_arrays(*self.limit(comps, prev, h)), -1)

    # --- many robots of one class ---------------------------------------------

    @classmethod
    def stacked(cls, models):
        """One object of this class whose fields are arrays over ``models`` (all of this class).

        None (no limit) becomes inf; derived attributes are stacked too
        (:meth:`_stack_derived`). No validation runs: every model was validated.
        """
        obj = object.__new__(cls)
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            vals = [getattr(mo, f.name) for mo in models]
            if all(v is None for v in vals):
                arr = None
            else:
                arr = np.array([INF if v is None else v for v in vals], dtype=float)
            object.__setattr__(obj, f.name, arr)
        obj._stack_derived(models)
        return obj

    def _stack_derived(self, models) -> None:
        """Stack attributes computed in ``__post_init__`` (none by default)."""
