import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mixed_coord.core.laws import body_error, paper_coupling, unicycle_inputs, world_error
from mixed_coord.core.models import OmniWheel3
from mixed_coord.core.step import received_values, shared_errors

small = st.floats(-3, 3, allow_nan=False)


def test_tracking_errors_hand_values():
    q = np.array([1.0, 2.0, math.pi / 2])
    qr = np.array([1.5, 2.25, -3.0])
    # World difference (0.5, 0.25); heading pi/2: body x is world y.
    eb = body_error(*q, *qr)
    assert np.allclose(eb[:2], [0.25, -0.5])
    assert math.isclose(eb[2], -3.0 - math.pi / 2 + 2 * math.pi)
    ew = world_error(*q, *qr)
    assert np.allclose(ew[:2], [0.5, 0.25]) and ew[2] == eb[2]


def test_paper_coupling_hand_value():
    c = paper_coupling(np.array([0.2, -0.1]), np.array([0.5, 0.3]), np.array([0.06, 10.0]))
    ex = 0.06 * 0.5 * (0.2 - 0.5) / math.sqrt(1 + 0.04 + 0.25)
    ey = 10.0 * 0.3 * (-0.1 - 0.3) / math.sqrt(1 + 0.01 + 0.09)
    assert np.allclose(c, [ex, ey], rtol=1e-15)


@given(arrays(float, (6, 2), elements=small), st.floats(0, 5), st.floats(0, 20))
@settings(max_examples=50)
def test_coupling_power_sums_to_zero_for_symmetric_gains(e, kx, ky):
    """Σ_i e_iᵀ c_i = 0 without delay and with k^ij = k^ji (the proofs' φ = 0)."""
    m = e.shape[0]
    rng = np.random.default_rng(int(abs(kx * 1000)))
    K = rng.uniform(0, 1, (m, m))
    K = K + K.T
    total = 0.0
    scale = 0.0
    for i in range(m):
        c = np.zeros(2)
        for j in range(m):
            if j != i:
                term = paper_coupling(e[i], e[j], K[i, j] * np.array([kx, ky]))
                c += term
                scale += np.abs(e[i] * term).sum()
        total += e[i] @ c
    assert abs(total) <= 1e-12 * max(1.0, scale)


def test_coupling_power_is_not_zero_with_delay():
    # Delayed values break the cancellation: e_i ê_j (e_i − ê_j) + e_j ê_i (e_j − ê_i) != 0.
    now = np.array([[0.3, 0.1], [-0.2, 0.4]])
    before = np.array([[0.1, 0.0], [0.0, 0.2]])
    k = np.array([1.0, 1.0])
    phi = now[0] @ paper_coupling(now[0], before[1], k) + now[1] @ paper_coupling(now[1], before[0], k)
    assert abs(phi) > 1e-3


def test_unicycle_law_is_feedforward_at_zero_error_and_matches_eq4():
    out = unicycle_inputs(0.0, 0.0, 0.0, 0.25, -0.4, 0.4, 100.0, 0.5, 0.0, 0.0)
    assert np.array_equal(out, [0.25, -0.4])
    v, w = unicycle_inputs(0.1, -0.02, 0.3, 0.2, 0.1, 0.4, 100.0, 0.5, 0.01, -0.2)
    assert math.isclose(v, 0.2 * math.cos(0.3) + 0.4 * 0.1 + 0.01, rel_tol=1e-15)
    assert math.isclose(w, 0.1 + 100 * 0.2 * -0.02 * math.sin(0.3) / 0.3 + 0.5 * 0.3 - 0.2, rel_tol=1e-14)


@given(
    st.floats(-7, 7),
    arrays(float, 3, elements=small),
    arrays(float, 3, elements=small),
    arrays(float, 2, elements=small),
)
@settings(max_examples=40)
def test_omni_law_task_space_gives_the_commanded_world_velocity(theta, e, qdot, c):
    model = OmniWheel3(L_m=0.2)
    K = (2.0, 1.0, 1.0)
    ref = (0.0, 0.0, *qdot)
    w = model.control(tuple(e), ref, K, tuple(c), theta, False, None)
    want = qdot + np.array(K) * e + np.array([c[0], c[1], 0.0])
    assert np.allclose(model.world_velocity(theta, np.array(w)), want, atol=1e-10)
    # Eq. 5 as printed adds the coupling to the first two wheel speeds instead.
    w5 = model.control(tuple(e), ref, K, tuple(c), theta, True, None)
    w0 = model.control(tuple(e), ref, K, (0.0, 0.0), theta, False, None)
    assert np.allclose(np.array(w5) - np.array(w0), [c[0], c[1], 0.0], atol=1e-12)


def test_sharing_modes():
    e = np.array([0.3, -0.1, 0.2])
    theta = 0.7
    assert np.array_equal(shared_errors(e, theta, True, "as-measured"), e[:2])
    world = shared_errors(e, theta, True, "world-frame")
    assert np.allclose(world, [0.3 * math.cos(0.7) + 0.1 * math.sin(0.7), 0.3 * math.sin(0.7) - 0.1 * math.cos(0.7)])
    assert np.array_equal(shared_errors(e, theta, False, "world-frame"), e[:2])
    # A body-frame receiver rotates world errors back into its body frame; a holonomic one uses them as they are.
    assert np.allclose(received_values(world, theta, True, "world-frame"), e[:2])
    assert np.array_equal(received_values(world, theta, False, "world-frame"), world)
    assert np.array_equal(received_values(world, theta, True, "as-measured"), world)


def test_consensus_couplings_hand_values_bound_and_first_order():
    from mixed_coord.core.laws import consensus_coupling, consensus_saturated_coupling

    e, en, k = np.array([0.2, -0.1]), np.array([0.5, 0.3]), np.array([0.06, 10.0])
    assert np.array_equal(consensus_coupling(e, en, k), [0.06 * -0.3, 10.0 * -0.4])
    sat = consensus_saturated_coupling(e, en, k, 0.1)
    assert np.allclose(sat, [0.06 * 0.1 * np.tanh(-3.0), 10.0 * 0.1 * np.tanh(-4.0)], rtol=1e-15)
    big = consensus_saturated_coupling(np.array([100.0, -100.0]), np.zeros(2), k, 0.1)
    assert np.all(np.abs(big) <= k * 0.1) and np.allclose(np.abs(big), k * 0.1)
    small = np.array([1e-6, -2e-6])
    assert np.allclose(
        consensus_saturated_coupling(small, np.zeros(2), k, 0.1), consensus_coupling(small, 0, k), rtol=1e-9
    )


def test_consensus_is_zero_on_agreement_and_pulls_towards_the_neighbour():
    from mixed_coord.core.laws import consensus_coupling

    k = np.array([1.0, 1.0])
    assert np.array_equal(consensus_coupling(np.array([0.3, 0.3]), np.array([0.3, 0.3]), k), [0.0, 0.0])
    # omni: ė_i = −K e_i − c_i; with e_i = 0 and a displaced neighbour, c pushes e_i towards ê_j
    c = consensus_coupling(np.zeros(2), np.array([0.2, -0.1]), k)
    assert np.all(-c * np.array([0.2, -0.1]) > 0)
