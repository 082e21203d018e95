"""One robot: its plant (model + exact ZOH step) and its controller (laws + coupling).

The same :class:`RobotAgent` runs inside the in-process reference engine and
inside each ROS 2 robot node, so both produce the same numbers. A sample k is
the core's step (:mod:`mixed_coord.core.step`) on Python floats:

1. :meth:`RobotAgent.measure` -> the tracking error e_k from the current pose;
2. :meth:`RobotAgent.shared` -> the (e_x, e_y) it sends to its neighbours;
3. :meth:`RobotAgent.held_values` -> the neighbour values its law uses at k: the
   newest sample that has arrived in its inbox, after the scenario's
   stale-data policy (none: no term);
   :meth:`RobotAgent.command` -> input, body twist and coupling term from e_k and
   those values;
4. :meth:`RobotAgent.advance` -> the pose at t_{k+1}.

The robot's model (:mod:`mixed_coord.core.models`) supplies its law, limits
and twist map; the agent knows no model by name. Vectors come back as tuples
of floats (errors, shared values, commands, the pose ``q``); they index and
convert to arrays like the arrays they replace.
"""

from __future__ import annotations

import numpy as np

from . import step
from .laws import COUPLINGS
from .scenario import Scenario  # noqa: F401 (the type of RobotAgent's scenario)

_ZERO2 = (0.0, 0.0)


class Command:
    """What the controller decided at one sample (vectors as tuples of floats).

    Attributes
    ----------
    inp : tuple of float, length n_in
        The model's input after its limits.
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
    return tuple(map(float, v))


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
    body : bool
        The robot's error is in its body frame (a non-holonomic model).
    """

    def __init__(self, scenario: Scenario, index: int, q0=None):
        self.sc = scenario
        self.index = index
        self.model = m = scenario.models[index]
        self.body = not m.holonomic
        ref = scenario.reference
        self.q_ref = ref.q_ref[:, index, :]
        self.qdot_ref = ref.qdot_ref[:, index, :]
        self.v_ref = ref.v_ref[:, index]
        self.omega_ref = ref.omega_ref[:, index]
        # the same numbers as Python floats, read once per sample: (v_r, ω_r, ẋ_r, ẏ_r, θ̇_r)
        self._q_ref = self.q_ref.tolist()
        self._ref = [
            (v, w, xd, yd, td)
            for v, w, (xd, yd, td) in zip(self.v_ref.tolist(), self.omega_ref.tolist(), self.qdot_ref.tolist())
        ]
        self.neighbours = scenario.topology.neighbours(index)
        topo = scenario.topology
        self.gains = {j: np.asarray(topo.gains[topo.link_index(index, j)], float) for j in self.neighbours}
        self._gains = [(j, float(self.gains[j][0]), float(self.gains[j][1])) for j in self.neighbours]
        self.coupling_fn = COUPLINGS.get(scenario.coupling_law)
        self.sat = scenario.coupling_saturation_m
        world = scenario.sharing == "world-frame"
        self._turn = world and self.body  # sends R(θ) e, and turns what it receives
        self.stale_policy = scenario.channels.stale_policy
        self.max_age = scenario.channels.max_age_samples
        # Neighbours whose shared values are body-frame numbers (body-frame senders sharing as measured):
        # the predict policy turns them.
        self.turns_with_ref = {j: not scenario.models[j].holonomic and not world for j in self.neighbours}
        self.perturbations = [p for p in scenario.perturbations if p.robot == index]
        self._law_gains = tuple(float(g) for g in scenario.law_gains(index))
        self._wheel = scenario.omni_injection == "wheel"
        self._limits = m.has_limits
        self.h = float(scenario.ts_s)
        self.prev = _floats(m.initial_input())
        self.q = scenario.initial_state()[index] if q0 is None else q0

    # --- the law's gains ------------------------------------------------------

    @property
    def law_gains(self) -> tuple:
        """(k_x, k_y, k_θ) of the robot's tracking law (the scenario's, unless changed)."""
        return self._law_gains

    def set_law_gain(self, axis: int, value: float) -> None:
        """Change one gain of the tracking law (0: k_x, 1: k_y, 2: k_θ), from the next command on."""
        g = list(self._law_gains)
        g[axis] = float(value)
        self._law_gains = tuple(g)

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
        ex, ey, et = step.measure(self.body, self._x, self._y, self._th, xr, yr, thr)
        return float(ex), float(ey), float(et)

    def shared(self, e) -> tuple:
        """The (e_x, e_y) sent to neighbours, per the scenario's sharing mode."""
        sx, sy = step.shared(self._turn, float(e[0]), float(e[1]), self._th)
        return float(sx), float(sy)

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
        dth = None
        if self.stale_policy == "predict" and self.turns_with_ref[j]:
            th = self.sc.reference.q_ref[:, j, 2]
            dth = th[k] - th[ks]
        vx, vy, present = step.held(self.stale_policy, k - ks, self.max_age, float(val[0]), float(val[1]), dth)
        if not present:
            return None
        return val if dth is None else (float(vx), float(vy))

    def coupling(self, e, received: dict) -> tuple:
        """Coupling term (c_x, c_y) from the held neighbour values.

        ``received`` maps a neighbour (0-based) to its held (ê_x, ê_y) or None
        (nothing arrived yet: no term). Neighbours are summed in ascending
        order; each link's law is applied per axis.
        """
        turn, th, get = self._turn, self._th, received.get
        vals = []
        for j, kx, ky in self._gains:
            val = get(j)
            if val is not None:
                vx, vy = step.received(turn, val[0], val[1], th)
                vals.append((vx, vy, kx, ky))
        cx, cy = step.coupling(self.coupling_fn, e[0], e[1], vals, self.sat)
        return float(cx), float(cy)

    def command(self, k: int, e, received: dict) -> Command:
        """Input for sample k: the model's law (eq. 4/5, 10/11), or a perturbation's fixed command."""
        push = _ZERO2
        fixed = None
        for p in self.perturbations:
            if p.active(k):
                if p.kind == "drive-away":
                    fixed = p.twist
                else:
                    push = (push[0] + float(p.velocity_mps[0]), push[1] + float(p.velocity_mps[1]))
        m = self.model
        if fixed is not None:
            c = _ZERO2
            inp = _floats(step.fixed_command(m, tuple(float(x) for x in fixed), self.prev, self.h, self._limits))
        else:
            c = self.coupling(e, received)
            inp = _floats(
                step.command(
                    m,
                    e,
                    self._ref[k],
                    self._law_gains,
                    c,
                    self._th,
                    self._wheel,
                    self.prev,
                    self.h,
                    self._limits,
                )
            )
        self.prev = inp
        return Command(inp, self.twist(inp), c, push)

    def twist(self, inp) -> tuple:
        """Body twist (u, s, r) of an input, by components (the model's :meth:`twist_of`)."""
        return _floats(self.model.twist_of(inp))

    def advance(self, cmd: Command) -> tuple:
        """Integrate the held command over one sample (exact ZOH, plus a push); returns the new pose."""
        push = cmd.push if (cmd.push[0] or cmd.push[1]) else None
        x, y, th = step.advance(self._x, self._y, self._th, cmd.twist, self.h, push)
        self._x, self._y, self._th = float(x), float(y), float(th + 0.0)
        return self._x, self._y, self._th
