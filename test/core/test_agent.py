"""RobotAgent runs the core step on Python floats; the same step on arrays gives the same numbers, bit for bit."""

import math

import numpy as np
import pytest

from mixed_coord.core import step
from mixed_coord.core.agent import Command, RobotAgent
from mixed_coord.core.geometry import zoh_step
from mixed_coord.core.laws import COUPLINGS
from mixed_coord.core.scenario import load_scenario


def sc(**over):
    base = {
        "time.steps": 300,
        "perturbations": [],
        "robots.types": "o-u-m-c",
        "reference.formation": {"kind": "line", "spacing_m": 0.5},
    }
    base.update({k.replace("__", "."): v for k, v in over.items()})
    return load_scenario("paper", base)


def array_command(s, i: int, k: int, q, e, received: dict, prev):
    """Sample k of robot i by the core step on one-element arrays (the batched engines' form), with a
    stacked model of the robot's class."""
    mo = s.models[i]
    model = type(mo).stacked([mo])
    a1 = lambda v: np.array([float(v)])  # noqa: E731
    th = a1(q[2])
    turn = bool(not mo.holonomic and s.sharing == "world-frame")
    topo = s.topology
    vals = []
    for j in topo.neighbours(i):
        val = received.get(j)
        if val is None:
            continue
        vx, vy = step.received(np.array([turn]), a1(val[0]), a1(val[1]), th)
        kx, ky = topo.gains[topo.link_index(i, j)]
        vals.append((vx, vy, kx, ky))
    c = step.coupling(COUPLINGS.get(s.coupling_law), a1(e[0]), a1(e[1]), vals, s.coupling_saturation_m)
    c = tuple(np.zeros(1) + x for x in c)
    ref = s.reference
    r = (ref.v_ref[k, i], ref.omega_ref[k, i], *ref.qdot_ref[k, i])
    inp = step.command(
        model,
        tuple(a1(x) for x in e),
        tuple(a1(x) for x in r),
        s.law_gains(i),
        c,
        th,
        np.array([s.omni_injection == "wheel"]),
        tuple(a1(p) for p in prev),
        s.ts_s,
        mo.has_limits,
    )
    twist = model.twist_of(inp)
    return (
        [float(np.asarray(x)[0]) for x in inp],
        [float(np.broadcast_to(x, (1,))[0]) for x in twist],
        [float(x[0]) for x in c],
    )


LIMITS = {
    "models.unicycle.v_max_mps": 0.3,
    "models.unicycle.omega_max_radps": 1.0,
    "models.unicycle.wheel_speed_max_radps": 8.0,
    "models.omni3.wheel_speed_max_mps": 0.25,
    "models.mecanum.wheel_speed_max_radps": 6.0,
    "models.carlike.v_max_mps": 0.3,
    "models.carlike.steering_rate_max_radps": 2.0,
}


@pytest.mark.parametrize(
    "over",
    [
        {},
        {"coupling.law": "consensus", "coupling.sharing": "world-frame"},
        {
            "coupling.law": "consensus-saturated",
            "robots.types": "o-u-o-u",
            "coupling.omni_injection": "wheel",
            **LIMITS,
        },
        {"coupling.law": "consensus-saturated", **LIMITS},
    ],
)
def test_agent_equals_the_step_on_arrays(over):
    s = sc(**over)
    rng = np.random.default_rng(3)
    for i in range(s.m):
        a = RobotAgent(s, i)
        for k in (0, 17, 150):
            q = np.asarray(a.q_ref[k]) + rng.normal(0, 0.3, 3)
            a.q = q
            assert a.q == tuple(q.tolist()) and all(type(x) is float for x in a.q)
            e = a.measure(k)
            body = not s.models[i].holonomic
            want = step.measure(np.array([body]), *(np.array([x]) for x in q), *(np.array([x]) for x in a.q_ref[k]))
            assert all(type(x) is float for x in e) and np.array_equal(e, [float(w[0]) for w in want])
            received = {j: tuple(rng.normal(0, 0.4, 2).tolist()) for j in a.neighbours[1:]}
            prev = a.prev
            cmd = a.command(k, e, received)
            inp, twist, c = array_command(s, i, k, q, e, received, prev)
            assert list(cmd.inp) == inp and list(cmd.twist) == twist and list(cmd.coupling) == c
            assert cmd.push == (0.0, 0.0) and a.prev == cmd.inp
            assert np.array_equal(a.advance(cmd), zoh_step(q, np.array(twist), s.ts_s))


def test_world_frame_sharing_rotates():
    s = sc(**{"coupling.sharing": "world-frame"})
    a = RobotAgent(s, 1)  # a unicycle
    assert a.body
    e = a.measure(0)
    c, sn = math.cos(a.q[2]), math.sin(a.q[2])
    assert np.allclose(a.shared(e), (c * e[0] - sn * e[1], sn * e[0] + c * e[1]), rtol=0, atol=1e-15)
    got = a.coupling(e, {0: (0.2, -0.1)})
    e_nb = np.array([c * 0.2 + sn * -0.1, -sn * 0.2 + c * -0.1])
    want = COUPLINGS.get(s.coupling_law)(np.array(e[:2]), e_nb, a.gains[0], s.coupling_saturation_m)
    assert np.allclose(got, want, rtol=1e-14, atol=0)


def test_perturbations_fix_the_command_and_push():
    s = sc(
        perturbations=[
            {"kind": "drive-away", "robot": 2, "start_step": 5, "stop_step": 10, "twist": [0.5, 0.0, 0.1]},
            {"kind": "push", "robot": 1, "start_step": 5, "stop_step": 10, "velocity_mps": [0.3, -0.2]},
        ]
    )
    a, b = RobotAgent(s, 1), RobotAgent(s, 0)
    cmd = a.command(5, a.measure(5), {})
    assert isinstance(cmd, Command) and cmd.twist == (0.5, 0.0, 0.1) and cmd.coupling == (0.0, 0.0)
    assert a.command(10, a.measure(10), {}).twist != (0.5, 0.0, 0.1)
    q = np.array(b.q)
    pushed = b.command(5, b.measure(5), {})
    assert pushed.push == (0.3, -0.2)
    want = zoh_step(q, pushed.twist, s.ts_s) + np.array([0.3 * s.ts_s, -0.2 * s.ts_s, 0.0])
    assert np.array_equal(b.advance(pushed), want)
