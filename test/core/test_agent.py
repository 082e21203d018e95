"""RobotAgent works on Python floats; its numbers are those of the core's array forms, bit for bit."""

import numpy as np
import pytest

from mixed_coord.core.agent import Command, RobotAgent
from mixed_coord.core.geometry import rotate, rotate_inv, zoh_step
from mixed_coord.core.laws import (COUPLINGS, omni_law, received_in_own_frame, shared_error, tracking_error_body,
                                   tracking_error_world, unicycle_law)
from mixed_coord.core.scenario import load_scenario


def sc(**over):
    base = {"time.steps": 300, "perturbations": []}
    base.update({k.replace("__", "."): v for k, v in over.items()})
    return load_scenario("paper", base)


def array_command(a: RobotAgent, k: int, e, received: dict):
    """The agent's command of sample k written with the core's array functions (as before the float form)."""
    s = a.sc
    c = np.zeros(2)
    for j in a.neighbours:
        val = received.get(j)
        if val is None:
            continue
        e_nb = received_in_own_frame(np.asarray(val, float), a.q[2], a.unicycle, s.sharing)
        c = c + COUPLINGS.get(s.coupling_law)(np.asarray(e[:2]), e_nb, a.gains[j], s.coupling_saturation_m)
    if a.unicycle:
        inp = unicycle_law(np.asarray(e), a.v_ref[k], a.omega_ref[k], s.unicycle_gains, c)
    else:
        inp = omni_law(a.model, a.q[2], np.asarray(e), a.qdot_ref[k], s.omni_gains, c, s.omni_injection)
    inp = a.model.saturate(inp)
    return inp, a.model.twist(inp), c


LIMITS = {"models.unicycle.v_max_mps": 0.3, "models.unicycle.omega_max_radps": 1.0,
          "models.unicycle.wheel_speed_max_radps": 8.0, "models.omni3.wheel_speed_max_mps": 0.25}


@pytest.mark.parametrize("over", [
    {},
    {"coupling.law": "consensus", "coupling.sharing": "world-frame"},
    {"coupling.law": "consensus-saturated", "coupling.omni_injection": "wheel", **LIMITS},
])
def test_agent_equals_the_array_forms(over):
    s = sc(**over)
    rng = np.random.default_rng(3)
    for i in range(s.m):
        a = RobotAgent(s, i)
        for k in (0, 17, 150):
            q = np.asarray(a.q_ref[k]) + rng.normal(0, 0.3, 3)
            a.q = q
            assert a.q == tuple(q.tolist()) and all(type(x) is float for x in a.q)
            e = a.measure(k)
            want = (tracking_error_body if a.unicycle else tracking_error_world)(q, a.q_ref[k])
            assert all(type(x) is float for x in e) and np.array_equal(e, want)
            assert np.array_equal(a.shared(e), shared_error(want, q[2], a.unicycle, s.sharing))
            received = {j: tuple(rng.normal(0, 0.4, 2).tolist()) for j in a.neighbours[1:]}
            cmd = a.command(k, e, received)
            inp, twist, c = array_command(a, k, e, received)
            assert np.array_equal(cmd.inp, inp) and np.array_equal(cmd.twist, twist)
            assert np.array_equal(cmd.coupling, c) and cmd.push == (0.0, 0.0)
            assert np.array_equal(a.advance(cmd), zoh_step(q, twist, s.ts_s))


def test_world_frame_sharing_rotates():
    s = sc(**{"coupling.sharing": "world-frame"})
    a = RobotAgent(s, 1)   # a unicycle
    assert a.unicycle
    e = a.measure(0)
    assert np.array_equal(a.shared(e), rotate(a.q[2], np.array(e[:2])))
    got = a.coupling(e, {0: (0.2, -0.1)})
    e_nb = rotate_inv(a.q[2], np.array([0.2, -0.1]))
    assert np.array_equal(got, COUPLINGS.get(s.coupling_law)(np.array(e[:2]), e_nb, a.gains[0], s.coupling_saturation_m))


def test_perturbations_fix_the_command_and_push():
    s = sc(perturbations=[{"kind": "drive-away", "robot": 2, "start_step": 5, "stop_step": 10, "twist": [0.5, 0.0, 0.1]},
                          {"kind": "push", "robot": 1, "start_step": 5, "stop_step": 10, "velocity_mps": [0.3, -0.2]}])
    a, b = RobotAgent(s, 1), RobotAgent(s, 0)
    cmd = a.command(5, a.measure(5), {})
    assert isinstance(cmd, Command) and cmd.twist == (0.5, 0.0, 0.1) and cmd.coupling == (0.0, 0.0)
    assert a.command(10, a.measure(10), {}).twist != (0.5, 0.0, 0.1)
    q = np.array(b.q)
    pushed = b.command(5, b.measure(5), {})
    assert pushed.push == (0.3, -0.2)
    want = zoh_step(q, pushed.twist, s.ts_s) + np.array([0.3 * s.ts_s, -0.2 * s.ts_s, 0.0])
    assert np.array_equal(b.advance(pushed), want)
