"""The car-like model: bicycle kinematics, exact integration, steering and speed limits, infeasible references."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from integrators import rk4
from mixed_coord.core import step
from mixed_coord.core.agent import RobotAgent
from mixed_coord.core.errors import ConfigError
from mixed_coord.core.models import MODELS, CarLike
from mixed_coord.core.scenario import load_scenario


def test_registered_with_letter_c_and_hand_values():
    assert MODELS.get("carlike") is CarLike and CarLike.type_letter == "c" and not CarLike.holonomic
    car = CarLike(wheelbase_m=0.5)
    # δ = atan(0.5) turns at r = v tan δ / ℓ = 1 · 0.5 / 0.5 = 1 rad/s
    assert np.allclose(car.twist_of((1.0, math.atan(0.5))), (1.0, 0.0, 1.0), rtol=1e-15)
    assert np.allclose(car.input_of(1.0, 0.0, 1.0), (1.0, math.atan(0.5)), rtol=1e-15)
    # reversing: the same curvature ω / v with v < 0
    assert np.allclose(car.twist_of(car.input_of(-0.4, 0.0, 0.3)), (-0.4, 0.0, 0.3), rtol=1e-14)


@given(st.floats(-2, 2).filter(lambda v: abs(v) > 1e-3), st.floats(-0.55, 0.55), st.floats(-math.pi, math.pi))
@settings(max_examples=25, deadline=None)
def test_the_zoh_step_is_the_exact_solution(v, d, th0):
    car = CarLike()
    tw = car.twist_of((v, d))
    h = 0.05
    got = step.advance(1.0, 2.0, th0, tw, h)

    def qdot(q):
        return np.array([v * math.cos(q[2]), v * math.sin(q[2]), v * math.tan(d) / car.wheelbase_m])

    assert np.allclose(got, rk4(qdot, [1.0, 2.0, th0], h), rtol=0, atol=1e-11)


def test_law_is_the_unicycle_law_turned_into_a_steering_angle():
    car = CarLike(wheelbase_m=0.3)
    e, ref, K, c = (0.05, 0.01, 0.02), (0.3, 0.4, 0.0, 0.0, 0.0), (0.4, 100.0, 0.5), (0.0, 0.0)
    v, d = car.control(e, ref, K, c, 0.0, False, (0.0, 0.0))
    w = 0.4 + 100.0 * 0.3 * 0.01 * math.sin(0.02) / 0.02 + 0.5 * 0.02
    assert v == pytest.approx(0.3 * math.cos(0.02) + 0.4 * 0.05, rel=1e-15)
    assert d == pytest.approx(math.atan(0.3 * w / v), rel=1e-14)
    # v = 0 commands no curvature: the previous steering angle is kept
    v0, d0 = car.control((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0), K, c, 0.0, False, (0.0, 0.2))
    assert v0 == 0.0 and d0 == 0.2


def test_steering_angle_rate_and_speed_limits():
    car = CarLike(wheelbase_m=0.3, steering_max_rad=0.5, steering_rate_max_radps=2.0, v_max_mps=1.0)
    h = 0.01
    # from δ_prev = 0 a command of 0.45 rad moves at most 2 rad/s · 0.01 s = 0.02 rad
    v, d = car.limit((3.0, 0.45), (0.0, 0.0), h)
    assert v == 1.0 and d == pytest.approx(0.02, rel=1e-15)
    # the angle limit binds after the rate limit; negative speeds clip at -v_max
    v, d = car.limit((-2.0, -0.9), (0.0, -0.49), h)
    assert v == -1.0 and d == -0.5
    # through the agent, a step command is ramped at the rate limit over successive samples
    s = load_scenario(
        "paper",
        {
            "robots.types": "c-c-c-c",
            "time.steps": 50,
            "perturbations": [],
            "models.carlike.steering_rate_max_radps": 0.5,
            "reference.formation": {"kind": "line", "spacing_m": 0.5},
        },
    )
    a = RobotAgent(s, 0)
    a.q = (a.q[0], a.q[1] + 0.3, a.q[2])  # a large lateral error: the law asks for a sharp turn
    ds = []
    for k in range(5):
        cmd = a.command(k, a.measure(k), {})
        ds.append(cmd.inp[1])
        a.advance(cmd)
    steps = np.diff([0.0] + ds)
    assert np.all(np.abs(steps) <= 0.5 * s.ts_s * (1 + 1e-12)) and abs(ds[-1]) == pytest.approx(5 * 0.005)


def test_a_reference_too_sharp_for_the_steering_is_refused_naming_robot_and_time():
    with pytest.raises(ConfigError) as exc:
        load_scenario(
            "paper",
            {"robots.types": "u-c-u-u", "models.carlike.steering_max_rad": 0.1, "models.carlike.wheelbase_m": 0.5},
        )
    msg = str(exc.value)
    assert exc.value.field == "reference" and "robot 2 is car-like" in msg and "at t = " in msg
    assert "exceeds tan(steering_max_rad)/wheelbase_m = 0.2007 1/m" in msg


def test_a_drive_away_twist_the_car_cannot_produce_is_refused():
    with pytest.raises(ConfigError) as exc:
        load_scenario(
            "paper",
            {
                "robots.types": "u-c-u-u",
                "perturbations": [
                    {"kind": "drive-away", "robot": 2, "start_step": 10, "stop_step": 20, "twist": [0.0, 0.0, 1.0]}
                ],
            },
        )
    assert exc.value.field == "perturbations[0].twist" and "robot 2 is a carlike" in str(exc.value)


@pytest.mark.parametrize(
    "key,value,msg",
    [
        ("steering_max_rad", 1.6, "must be an angle in (0, pi/2) rad"),
        ("wheelbase_m", 0.0, "must be a finite number > 0"),
        ("steering_rate_max_radps", -1.0, "must be a finite number > 0 or null (no limit)"),
    ],
)
def test_bad_parameters_are_refused_naming_the_field(key, value, msg):
    with pytest.raises(ConfigError) as exc:
        load_scenario("paper", {"robots.types": "c-u-u-c", f"models.carlike.{key}": value})
    assert exc.value.field == f"models.carlike.{key}" and msg in str(exc.value)
