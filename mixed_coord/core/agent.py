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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import rotate_inv, zoh_step
from .laws import COUPLINGS, omni_law, received_in_own_frame, shared_error, tracking_error_body, \
    tracking_error_world, unicycle_law
from .scenario import Scenario


@dataclass
class Command:
    """What the controller decided at one sample.

    Attributes
    ----------
    inp : ndarray, shape (n_in,)
        The model's input after saturation ((v, ω) or wheel rim speeds).
    twist : ndarray, shape (3,)
        Body twist (u, s, r) applied over the sample.
    coupling : ndarray, shape (2,)
        Coupling term (c_x, c_y) (zero while a drive-away replaces the law).
    push : ndarray, shape (2,)
        World-frame velocity added by a push perturbation.
    """

    inp: np.ndarray
    twist: np.ndarray
    coupling: np.ndarray
    push: np.ndarray


class RobotAgent:
    """Plant + controller of robot ``index`` (0-based) of a scenario.

    Parameters
    ----------
    scenario : Scenario
    index : int
    q0 : ndarray, shape (3,), optional
        Initial pose; the scenario's by default.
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
        self.neighbours = scenario.topology.neighbours(index)
        topo = scenario.topology
        self.gains = {j: np.asarray(topo.gains[topo.link_index(index, j)], float) for j in self.neighbours}
        self.coupling_fn = COUPLINGS.get(scenario.coupling_law)
        self.sat = scenario.coupling_saturation_m
        self.stale_policy = scenario.channels.stale_policy
        self.max_age = scenario.channels.max_age_samples
        # Neighbours whose shared values are body-frame numbers (unicycles sharing as measured): `predict` turns them.
        self.turns_with_ref = {j: scenario.types[j] == "unicycle" and scenario.sharing == "as-measured"
                               for j in self.neighbours}
        self.perturbations = [p for p in scenario.perturbations if p.robot == index]
        self.q = np.array(scenario.initial_state()[index] if q0 is None else q0, dtype=float)

    def measure(self, k: int) -> np.ndarray:
        """Tracking error e_k (3,) from the current pose and the reference at t_k."""
        if self.unicycle:
            return tracking_error_body(self.q, self.q_ref[k])
        return tracking_error_world(self.q, self.q_ref[k])

    def shared(self, e: np.ndarray) -> np.ndarray:
        """The (e_x, e_y) sent to neighbours (2,), per the scenario's sharing mode."""
        return shared_error(e, self.q[2], self.unicycle, self.sc.sharing)

    def held_values(self, k: int, inbox) -> dict:
        """Neighbour values the law uses at sample k, from ``inbox`` (a core :class:`Inbox`) and the stale policy.

        Returns a mapping neighbour (0-based) -> (ê_x, ê_y) as sent; a neighbour
        missing from it contributes no term (nothing arrived yet, or its value
        is older than ``max_age_s`` under ``drop-after-age``).
        """
        out = {}
        for j in self.neighbours:
            got = inbox.latest(j)
            if got is None:
                continue
            ks, val = got
            out[j] = self.stale_value(j, ks, k, val)
            if out[j] is None:
                del out[j]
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
        return rotate_inv(th[k] - th[ks], np.asarray(val, float))

    def coupling(self, e: np.ndarray, received: dict) -> np.ndarray:
        """Coupling term (c_x, c_y) (2,) from the held neighbour values.

        ``received`` maps a neighbour (0-based) to its held (ê_x, ê_y) or None
        (nothing arrived yet: no term). Neighbours are summed in ascending order.
        """
        c = np.zeros(2)
        for j in self.neighbours:
            val = received.get(j)
            if val is None:
                continue
            e_nb = received_in_own_frame(np.asarray(val, float), self.q[2], self.unicycle, self.sc.sharing)
            c = c + self.coupling_fn(e[:2], e_nb, self.gains[j], self.sat)
        return c

    def command(self, k: int, e: np.ndarray, received: dict) -> Command:
        """Input for sample k: the law (eq. 4/5, 10/11), or a perturbation's fixed command."""
        push = np.zeros(2)
        fixed = None
        for p in self.perturbations:
            if p.active(k):
                if p.kind == "drive-away":
                    fixed = np.asarray(p.twist, float)
                else:
                    push = push + np.asarray(p.velocity_mps, float)
        if fixed is not None:
            c = np.zeros(2)
            inp = self.model.input_for_twist(fixed)
        else:
            c = self.coupling(e, received)
            if self.unicycle:
                inp = unicycle_law(e, self.v_ref[k], self.omega_ref[k], self.sc.unicycle_gains, c)
            else:
                inp = omni_law(self.model, self.q[2], e, self.qdot_ref[k], self.sc.omni_gains, c,
                               self.sc.omni_injection)
        inp = self.model.saturate(inp)
        return Command(inp, self.model.twist(inp), c, push)

    def advance(self, cmd: Command) -> np.ndarray:
        """Integrate the held command over one sample (exact ZOH, plus a push); returns the new pose."""
        h = self.sc.ts_s
        q = zoh_step(self.q, cmd.twist, h)
        if cmd.push.any():
            q = q + np.array([cmd.push[0] * h, cmd.push[1] * h, 0.0])
        self.q = q
        return q
