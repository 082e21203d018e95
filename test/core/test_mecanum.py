"""The mecanum model: kinematics hand values and round trips, exact integration, input limits, its law."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from integrators import rk4
from mixed_coord.core import step
from mixed_coord.core.errors import ConfigError
from mixed_coord.core.models import MODELS, Mecanum
from mixed_coord.core.scenario import load_scenario

f = st.floats(-2, 2, allow_nan=False)


def test_registered_with_letter_m_and_hand_values():
    assert MODELS.get("mecanum") is Mecanum and Mecanum.type_letter == "m" and Mecanum.holonomic
    m = Mecanum(wheel_radius_m=0.05, half_length_m=0.2, half_width_m=0.1)
    # pure forward u = 0.5: every wheel (0.5)/0.05 = 10 rad/s
    assert np.allclose(m.input_of(0.5, 0.0, 0.0), [10.0] * 4)
    # pure sideways s = 0.5 (left): FL -, FR +, RL +, RR -
    assert np.allclose(m.input_of(0.0, 0.5, 0.0), [-10.0, 10.0, 10.0, -10.0])
    # pure rotation r = 1: k = 0.3, FL and RL -6, FR and RR +6
    assert np.allclose(m.input_of(0.0, 0.0, 1.0), [-6.0, 6.0, -6.0, 6.0])


@given(f, f, f, st.floats(0.01, 0.2), st.floats(0.05, 0.5), st.floats(0.05, 0.5))
@settings(max_examples=60)
def test_forward_map_inverts_the_inverse_kinematics(u, s, r, R, a, b):
    m = Mecanum(wheel_radius_m=R, half_length_m=a, half_width_m=b)
    assert np.allclose(m.twist_of(m.input_of(u, s, r)), (u, s, r), rtol=1e-12, atol=1e-12)
    assert np.allclose(m.twist(m.input_for_twist([u, s, r])), [u, s, r], rtol=1e-12, atol=1e-12)


@given(f, f, f, st.floats(-math.pi, math.pi))
@settings(max_examples=25, deadline=None)
def test_the_zoh_step_is_the_exact_solution(u, s, r, th0):
    m = Mecanum()
    inp = m.input_of(u, s, r)
    twist = m.twist_of(inp)
    h = 0.05
    got = step.advance(0.3, -0.2, th0, twist, h)

    def qdot(q):
        c, sn = math.cos(q[2]), math.sin(q[2])
        return np.array([c * twist[0] - sn * twist[1], sn * twist[0] + c * twist[1], twist[2]])

    assert np.allclose(got, rk4(qdot, [0.3, -0.2, th0], h), rtol=0, atol=1e-11)


def test_limits_scale_all_four_wheels_by_one_factor():
    m = Mecanum(wheel_radius_m=0.05, half_length_m=0.2, half_width_m=0.1, wheel_speed_max_radps=5.0)
    inp = m.input_of(0.5, 0.25, 0.0)  # wheels (5, 15, 15, 5) rad/s
    out = m.limit(inp, None, 0.01)
    assert max(abs(w) for w in out) == pytest.approx(5.0, rel=1e-15)
    assert np.allclose(np.array(out) / np.array(inp), 1 / 3, rtol=1e-15)
    tw = m.twist_of(out)  # the direction of the twist is kept
    assert np.allclose(np.array(tw) / np.array([0.5, 0.25, 0.0]).clip(1e-300), [1 / 3, 1 / 3, 0.0], atol=1e-15)
    assert m.limit(m.input_of(0.1, 0.0, 0.0), None, 0.01) == m.input_of(0.1, 0.0, 0.0)


def test_law_commands_the_task_space_velocity():
    m = Mecanum()
    e, c, K = (0.1, -0.2, 0.3), (0.05, -0.01), (2.0, 1.0, 1.0)
    qd = (0.2, 0.1, 0.05)
    th = 0.7
    inp = m.control(e, (0.0, 0.0, *qd), K, c, th, False, None)
    u, s, r = m.twist_of(inp)
    world = (math.cos(th) * u - math.sin(th) * s, math.sin(th) * u + math.cos(th) * s, r)
    want = (qd[0] + K[0] * e[0] + c[0], qd[1] + K[1] * e[1] + c[1], qd[2] + K[2] * e[2])
    assert np.allclose(world, want, rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    "key,value,msg",
    [
        ("wheel_radius_m", 0.0, "must be a finite number > 0"),
        ("half_width_m", -0.1, "must be a finite number > 0"),
        ("wheel_speed_max_radps", float("nan"), "finite"),
    ],
)
def test_bad_parameters_are_refused_naming_the_field(key, value, msg):
    with pytest.raises(ConfigError) as exc:
        load_scenario("paper", {"robots.types": "m-u-u-m", f"models.mecanum.{key}": value})
    assert exc.value.field == f"models.mecanum.{key}" and msg in str(exc.value)


def test_the_wheel_injection_is_refused_for_a_mecanum_robot():
    with pytest.raises(ConfigError) as exc:
        load_scenario("paper", {"robots.types": "o-u-u-m", "coupling.omni_injection": "wheel"})
    assert exc.value.field == "coupling.omni_injection"
    assert "robot 4 is a mecanum, whose law takes: task-space" in str(exc.value)
