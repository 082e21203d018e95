import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.models import MODELS, OmniWheel3, Unicycle


def test_registry_has_both_models_and_refuses_duplicates():
    assert MODELS.names() == ["carlike", "mecanum", "omni3", "unicycle"]
    assert MODELS.get("unicycle") is Unicycle and MODELS.get("omni3") is OmniWheel3
    with pytest.raises(ValueError, match="already registered"):
        MODELS.register("unicycle")(Unicycle)
    with pytest.raises(ConfigError, match="did you mean 'omni3'"):
        MODELS.get("omni")


@given(st.floats(-20, 20), st.floats(0.1, math.pi - 0.1), st.floats(0.05, 2.0))
@settings(max_examples=60)
def test_omni_world_matrix_inverse(theta, alpha, L):
    m = OmniWheel3(alpha_rad=alpha, L_m=L)
    A = m.world_matrix(theta)
    assert np.allclose(A @ m.world_matrix_inv(theta), np.eye(3), atol=1e-9)
    assert math.isclose(np.linalg.det(m.B), 2 * math.sin(alpha) * (1 + math.cos(alpha)) / L, rel_tol=1e-9)


def test_omni_body_map_hand_values():
    m = OmniWheel3(alpha_rad=math.pi / 3, L_m=0.2)
    # w = (1, 1, 1): u = -cos a - cos a + 1 = 0, s = 0, r = 3 / L = 15.
    assert np.allclose(m.twist([1.0, 1.0, 1.0]), [0.0, 0.0, 15.0], atol=1e-15)
    # w = (1, -1, 0): u = 0, s = 2 sin a, r = 0.
    assert np.allclose(m.twist([1.0, -1.0, 0.0]), [0.0, math.sqrt(3), 0.0], atol=1e-15)
    w = m.input_for_twist([0.5, 0.0, 0.0])
    assert np.allclose(m.twist(w), [0.5, 0.0, 0.0], atol=1e-15)
    # World velocity at heading pi/2: body forward is world +y.
    assert np.allclose(m.world_velocity(math.pi / 2, w), [0.0, 0.5, 0.0], atol=1e-15)


@pytest.mark.parametrize("alpha", [0.0, math.pi, -math.pi, 2 * math.pi])
def test_omni_singular_alpha_refused(alpha):
    with pytest.raises(ConfigError, match="alpha_rad"):
        OmniWheel3(alpha_rad=alpha)


@pytest.mark.parametrize("L", [0.0, -0.2, float("nan"), float("inf")])
def test_omni_bad_L_refused(L):
    with pytest.raises(ConfigError, match="L_m"):
        OmniWheel3(L_m=L)


def test_unicycle_wheel_view_hand_values_and_round_trip():
    u = Unicycle(wheel_radius_m=0.05, track_width_m=0.3)
    # v = 0.5, ω = 1: right (0.5 + 0.15) / 0.05 = 13, left (0.5 - 0.15) / 0.05 = 7 rad/s.
    assert np.allclose(u.wheel_speeds([0.5, 1.0]), [13.0, 7.0])
    assert np.allclose(u.input_from_wheel_speeds([13.0, 7.0]), [0.5, 1.0])
    assert np.allclose(u.twist([0.5, 1.0]), [0.5, 0.0, 1.0])
    assert np.allclose(u.input_for_twist([0.5, 0.0, 1.0]), [0.5, 1.0])
    with pytest.raises(ConfigError, match="sideways"):
        u.input_for_twist([0.5, 0.1, 1.0])


@given(st.floats(-5, 5), st.floats(-5, 5))
def test_unicycle_saturation_keeps_direction(v, w):
    model = Unicycle(v_max_mps=0.3, omega_max_radps=1.5, wheel_speed_max_radps=8.0)
    out = model.saturate(np.array([v, w]))
    assert abs(out[0]) <= 0.3 + 1e-12 and abs(out[1]) <= 1.5 + 1e-12
    assert np.all(np.abs(model.wheel_speeds(out)) <= 8.0 + 1e-9)
    # Same direction: out = s * in with 0 < s <= 1.
    assert abs(out[0] * w - out[1] * v) < 1e-12
    assert out[0] * v >= 0 and out[1] * w >= 0
    if abs(v) <= 0.3 and abs(w) <= 1.5 and np.all(np.abs(model.wheel_speeds([v, w])) <= 8.0):
        assert np.array_equal(out, [v, w])


@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_omni_saturation_keeps_twist_direction(w):
    model = OmniWheel3(wheel_speed_max_mps=0.8)
    w = np.array(w)
    out = model.saturate(w)
    assert np.all(np.abs(out) <= 0.8 + 1e-12)
    t_in, t_out = model.twist(w), model.twist(out)
    assert np.allclose(np.cross(t_in, t_out), 0.0, atol=1e-9)
    assert np.dot(t_in, t_out) >= -1e-12


def test_no_limits_is_identity():
    assert np.array_equal(Unicycle().saturate(np.array([9.0, -7.0])), [9.0, -7.0])
    assert np.array_equal(OmniWheel3().saturate(np.array([9.0, -7.0, 3.0])), [9.0, -7.0, 3.0])
