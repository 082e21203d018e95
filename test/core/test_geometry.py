import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mixed_coord.core.geometry import rotate, rotate_inv, rotation, sinc, wrap_angle, zoh_step

finite = st.floats(-50, 50, allow_nan=False)


def rk4_body(q, twist, h, n=4000):
    """Fine RK4 integration of q̇ = (R(θ)(u, s), r) for a constant body twist."""
    u, s, r = twist

    def f(x):
        c, sn = math.cos(x[2]), math.sin(x[2])
        return np.array([c * u - sn * s, sn * u + c * s, r])

    x = np.array(q, float)
    dt = h / n
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-8, 8), st.floats(-4, 4), st.floats(0.001, 0.5))
@settings(max_examples=40, deadline=None)
def test_zoh_step_matches_fine_rk4(u, s, r, theta, h):
    q = np.array([0.3, -1.2, theta])
    exact = zoh_step(q, np.array([u, s, r]), h)
    ref = rk4_body(q, (u, s, r), h, n=400)
    assert np.allclose(exact, ref, atol=1e-11, rtol=0)


def test_zoh_step_straight_and_turning_closed_forms():
    # r = 0: a straight segment.
    q = zoh_step(np.array([1.0, 2.0, 0.3]), np.array([0.5, 0.0, 0.0]), 2.0)
    assert np.allclose(q, [1.0 + math.cos(0.3), 2.0 + math.sin(0.3), 0.3], atol=1e-15)
    # A quarter circle of radius v / ω = 0.4 m from the origin heading east.
    v, w = 0.2, 0.5
    h = (math.pi / 2) / w
    q = zoh_step(np.zeros(3), np.array([v, 0.0, w]), h)
    assert np.allclose(q, [0.4, 0.4, math.pi / 2], atol=1e-14)


def test_zoh_step_batches_like_single_steps():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(5, 4, 3))
    tw = rng.normal(size=(5, 4, 3))
    batched = zoh_step(q, tw, 0.01)
    one = np.array([[zoh_step(q[b, i], tw[b, i], 0.01) for i in range(4)] for b in range(5)])
    assert np.array_equal(batched, one)


@given(st.floats(-1e3, 1e3))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert abs(math.remainder(w - a, 2 * math.pi)) < 1e-9


def test_wrap_angle_edges():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi / 2) == -math.pi / 2
    assert wrap_angle(0.0) == 0.0


def test_sinc_is_unnormalised():
    assert sinc(0.0) == 1.0
    assert sinc(math.pi / 2) == 2 / math.pi
    assert abs(sinc(1e-9) - 1.0) < 1e-15
    assert np.allclose(sinc(np.array([0.0, 1.0, -2.0])), [1.0, math.sin(1.0), math.sin(2.0) / 2.0])


@given(finite, st.floats(-10, 10), st.floats(-10, 10))
def test_rotations_are_inverse(theta, x, y):
    v = np.array([x, y])
    assert np.allclose(rotate_inv(theta, rotate(theta, v)), v, atol=1e-12)
    assert np.allclose(rotation(theta) @ v, rotate(theta, v), atol=1e-12)


def test_sinc_scalar_path_equals_the_array_path():
    import math

    import numpy as np

    from mixed_coord.core.geometry import sinc

    zs = np.concatenate([np.linspace(-4, 4, 2001), np.logspace(-12, 1, 500), -np.logspace(-12, 1, 500), [0.0]])
    arr = sinc(zs)
    for z, a in zip(zs.tolist(), arr.tolist()):
        assert sinc(z) == a
    assert sinc(0.0) == 1.0 and math.isnan(sinc(float("nan")))
