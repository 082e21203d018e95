"""One robot: its plant (model + exact ZOH step) and its controller (laws + coupling).

The same :class:`RobotAgent` runs inside the in-process reference engine and
inside each ROS 2 robot node, so both produce the same numbers. A sample k:

1. :meth:`RobotAgent.measure` -> the tracking error e_k from the current pose;
2. :meth:`RobotAgent.shared` -> the (e_x, e_y) it sends to its neighbours;
3. :meth:`RobotAgent.held_values` -> the neighbour values its law uses at k: the
   newest sample that has arrived in its inbox, after the scenario's
   stale-data policy (none: no term);
   :meth:`RobotAgent.command` -> input, body twist and coupling term from e_k and
   those values;
4. :meth:`RobotAgent.advance` -> the pose at t_{k+1}.

One robot is a handful of 2- and 3-vectors, so the agent works on Python
floats: it calls the core's component-form functions
(:func:`~mixed_coord.core.laws.body_error`, :func:`~mixed_coord.core.laws.unicycle_inputs`,
:func:`~mixed_coord.core.laws.omni_task_components`,
:func:`~mixed_coord.core.laws.wheels_from_world`,
:func:`~mixed_coord.core.geometry.zoh_components`, the ``COUPLINGS`` laws per
axis) with scalars instead of building small arrays. They are the functions
the array forms are made of, and numpy float64 scalar arithmetic is the same
IEEE arithmetic as on arrays, so the numbers are those of the array forms bit
for bit. Vectors come back as tuples of floats (errors, shared values,
commands, the pose ``q``); they index and convert to arrays like the arrays
they replace.
"""

from __future__ import annotations

import numpy as np

from .geometry import rotate, rotate_inv, zoh_components
from .laws import COUPLINGS, body_error, mat3_apply, omni_task_components, unicycle_inputs, wheels_from_world, \
    world_error
from .models import OmniWheel3, Unicycle
from .scenario import Scenario

_ZERO2 = (0.0, 0.0)


class Command:
    """What the controller decided at one sample (vectors as tuples of floats).

    Attributes
    ----------
    inp : tuple of float, length n_in
        The model's input after saturation ((v, ω) or wheel rim speeds).
    twist : tuple of 3 floats
        Body twist (u, s, r) applied over the sample.
    coupling : tuple of 2 floats
        Coupling term (c_x, c_y) (zero while a drive-away replaces the law).
    push : tuple of 2 floats
        World-frame velocity added by a push perturbation.
    """

    __slots__ = ("inp", "twist", "coupling", "push")

    def __init__(self, inp, twist, coupling, push=_ZERO2):
        self.inp = inp
        self.twist = twist
        self.coupling = coupling
        self.push = push

    def __repr__(self) -> str:
        return f"Command(inp={self.inp}, twist={self.twist}, coupling={self.coupling}, push={self.push})"


def _floats(v) -> tuple:
    return tuple(float(x) for x in v)


class RobotAgent:
    """Plant + controller of robot ``index`` (0-based) of a scenario.

    Parameters
    ----------
    scenario : Scenario
    index : int
    q0 : array-like, shape (3,), optional
        Initial pose; the scenario's by default.

    Attributes
    ----------
    q : tuple of 3 floats
        The current pose (x, y, θ); assign any 3-sequence to move the robot.
    """

    def __init__(self, scenario: Scenario, index: int, q0=None):
        self.sc = scenario
        self.index = index
        self.model = scenario.models[index]
        self.unicycle = scenario.types[index] == "unicycle"
        ref = scenario.reference
        self.q_ref = ref.q_ref[:, index, :]
        self.qdot_ref = ref.qdot_ref[:, index, :]
        self.v_ref = ref.v_ref[:, index]
        self.omega_ref = ref.omega_ref[:, index]
        # the same numbers as Python floats, read once per sample
        self._q_ref = self.q_ref.tolist()
        self._qdot_ref = self.qdot_ref.tolist()
        self._v_ref = self.v_ref.tolist()
        self._omega_ref = self.omega_ref.tolist()
        self.neighbours = scenario.topology.neighbours(index)
        topo = scenario.topology
        self.gains = {j: np.asarray(topo.gains[topo.link_index(index, j)], float) for j in self.neighbours}
        self._gains = [(j, float(self.gains[j][0]), float(self.gains[j][1])) for j in self.neighbours]
        self.coupling_fn = COUPLINGS.get(scenario.coupling_law)
        self.sat = scenario.coupling_saturation_m
        self.sharing = scenario.sharing
        self._rotate_received = scenario.sharing != "as-measured" and self.unicycle
        self.stale_policy = scenario.channels.stale_policy
        self.max_age = scenario.channels.max_age_samples
        # Neighbours whose shared values are body-frame numbers (unicycles sharing as measured): `predict` turns them.
        self.turns_with_ref = {j: scenario.types[j] == "unicycle" and scenario.sharing == "as-measured"
                               for j in self.neighbours}
        self.perturbations = [p for p in scenario.perturbations if p.robot == index]
        self._ugains = tuple(float(g) for g in scenario.unicycle_gains)
        self._ogains = tuple(float(g) for g in scenario.omni_gains)
        self._wheel_injection = scenario.omni_injection != "task-space"
        m = self.model
        self._limits = m.has_limits
        # input -> twist by components: the models' own maps (Unicycle.twist: (v, 0, ω); OmniWheel3.twist: B w)
        if isinstance(m, OmniWheel3):
            self._B = m.B.tolist()
            self._B_inv = m.B_inv.tolist()
        self._kind = "unicycle" if type(m) is Unicycle else "omni3" if type(m) is OmniWheel3 else None
        self.h = float(scenario.ts_s)
        self.q = scenario.initial_state()[index] if q0 is None else q0

    # --- the pose -----------------------------------------------------------

    @property
    def q(self) -> tuple:
        return (self._x, self._y, self._th)

    @q.setter
    def q(self, value) -> None:
        self._x, self._y, self._th = (float(v) for v in value)

    def reference_pose(self, k: int) -> tuple:
        """The reference pose (x_r, y_r, θ_r) at t_k, as floats."""
        return tuple(self._q_ref[k])

    # --- one sample ---------------------------------------------------------

    def measure(self, k: int) -> tuple:
        """Tracking error e_k = (e_x, e_y, e_θ) from the current pose and the reference at t_k."""
        xr, yr, thr = self._q_ref[k]
        err = body_error if self.unicycle else world_error
        ex, ey, et = err(self._x, self._y, self._th, xr, yr, thr)
        return float(ex), float(ey), float(et)

    def shared(self, e) -> tuple:
        """The (e_x, e_y) sent to neighbours, per the scenario's sharing mode."""
        if self.sharing == "as-measured" or not self.unicycle:
            return float(e[0]), float(e[1])
        return _floats(rotate(self._th, np.array([e[0], e[1]], float)))

    def held_values(self, k: int, inbox) -> dict:
        """Neighbour values the law uses at sample k, from ``inbox`` (a core :class:`Inbox`) and the stale policy.

        Returns a mapping neighbour (0-based) -> (ê_x, ê_y) as sent; a neighbour
        missing from it contributes no term (nothing arrived yet, or its value
        is older than ``max_age_s`` under ``drop-after-age``).
        """
        out = {}
        latest = inbox.latest
        hold = self.stale_policy == "hold"
        for j in self.neighbours:
            got = latest(j)
            if got is None:
                continue
            ks, val = got
            if not (hold or ks == k):
                val = self.stale_value(j, ks, k, val)
                if val is None:
                    continue
            out[j] = val
        return out

    def stale_value(self, j: int, ks: int, k: int, val):
        """Apply the stale-data policy to neighbour j's value sampled at ``ks`` and used at ``k`` (None: no term)."""
        if self.stale_policy == "hold" or ks == k:
            return val
        if self.stale_policy == "drop-after-age":
            return None if k - ks > self.max_age else val
        if not self.turns_with_ref[j]:
            return val
        th = self.sc.reference.q_ref[:, j, 2]
        return _floats(rotate_inv(th[k] - th[ks], np.asarray(val, float)))

    def coupling(self, e, received: dict) -> tuple:
        """Coupling term (c_x, c_y) from the held neighbour values.

        ``received`` maps a neighbour (0-based) to its held (ê_x, ê_y) or None
        (nothing arrived yet: no term). Neighbours are summed in ascending
        order; each link's law is applied per axis.
        """
        fn, sat = self.coupling_fn, self.sat
        ex, ey = e[0], e[1]
        cx = cy = 0.0
        for j, kx, ky in self._gains:
            val = received.get(j)
            if val is None:
                continue
            if self._rotate_received:  # world-frame sharing: into this unicycle's body frame
                val = rotate_inv(self._th, np.asarray(val, float))
            cx = cx + fn(ex, float(val[0]), kx, sat)
            cy = cy + fn(ey, float(val[1]), ky, sat)
        return float(cx), float(cy)

    def command(self, k: int, e, received: dict) -> Command:
        """Input for sample k: the law (eq. 4/5, 10/11), or a perturbation's fixed command."""
        push = _ZERO2
        fixed = None
        for p in self.perturbations:
            if p.active(k):
                if p.kind == "drive-away":
                    fixed = np.asarray(p.twist, float)
                else:
                    push = (push[0] + float(p.velocity_mps[0]), push[1] + float(p.velocity_mps[1]))
        if fixed is not None:
            c = _ZERO2
            inp = _floats(self.model.input_for_twist(fixed))
        else:
            c = self.coupling(e, received)
            ex, ey, et = e[0], e[1], e[2]
            if self.unicycle:
                kx, ky, kt = self._ugains
                inp = _floats(unicycle_inputs(ex, ey, et, self._v_ref[k], self._omega_ref[k], kx, ky, kt, c[0], c[1]))
            else:
                xd, yd, thd = self._qdot_ref[k]
                kx, ky, kt = self._ogains
                cx, cy = (0.0, 0.0) if self._wheel_injection else c
                v = omni_task_components(ex, ey, et, xd, yd, thd, kx, ky, kt, cx, cy)
                w1, w2, w3 = wheels_from_world(self._B_inv, self._th, *v)
                if self._wheel_injection:  # eq. 5 as printed: the coupling goes to the wheels
                    w1, w2, w3 = w1 + c[0], w2 + c[1], w3 + 0.0
                inp = (float(w1), float(w2), float(w3))
        if self._limits:
            inp = _floats(self.model.saturate(np.array(inp)))
        return Command(inp, self.twist(inp), c, push)

    def twist(self, inp) -> tuple:
        """Body twist (u, s, r) of an input, by components (the model's :meth:`twist`)."""
        if self._kind == "unicycle":
            return inp[0], 0.0, inp[1]
        if self._kind == "omni3":
            return _floats(mat3_apply(self._B, inp[0], inp[1], inp[2]))
        return _floats(self.model.twist(np.array(inp)))

    def advance(self, cmd: Command) -> tuple:
        """Integrate the held command over one sample (exact ZOH, plus a push); returns the new pose."""
        h = self.h
        u, s, r = cmd.twist
        x, y, th = zoh_components(self._x, self._y, self._th, u, s, r, h)
        push = cmd.push
        if push[0] or push[1]:
            x, y, th = x + push[0] * h, y + push[1] * h, th + 0.0
        self._x, self._y, self._th = float(x), float(y), float(th)
        return self._x, self._y, self._th
