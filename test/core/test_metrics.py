import math

import numpy as np
import pytest

from mixed_coord.core.metrics import (
    MetricsAccumulator,
    coupling_power,
    lyapunov,
    max_position_error,
    p_form,
    pair_distance_errors,
    resettling_times,
    rms_position_error,
    settle_windows,
)
from mixed_coord.core.scenario import Perturbation


def test_p_form_hand_computed():
    # Two robots whose reference distance is 1 m; actual distances 1, 1.5 and 0.5 m.
    q_ref = np.array([[[0, 0, 0], [1, 0, 0]]] * 3, float)
    q = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [0, 1.5, 0]], [[2, 2, 0], [2, 2.5, 0]]], float)
    assert math.isclose(p_form(q, q_ref), math.sqrt((0 + 0.25 + 0.25) / 3), rel_tol=1e-15)
    # Three robots: pairs (1,2), (1,3), (2,3) add up.
    q_ref3 = np.array([[[0, 0], [3, 0], [0, 4]]], float)
    q3 = np.array([[[0, 0], [2, 0], [0, 4]]], float)
    # δ12 = 3 - 2 = 1, δ13 = 4 - 4 = 0, δ23 = 5 - sqrt(20)
    assert math.isclose(p_form(q3, q_ref3), 1 + 0 + abs(5 - math.sqrt(20)), rel_tol=1e-15)
    assert np.allclose(pair_distance_errors(q3[0], q_ref3[0]), [1.0, 0.0, 5 - math.sqrt(20)])


def test_p_form_ignores_rotations_of_the_whole_formation():
    rng = np.random.default_rng(1)
    q_ref = rng.normal(size=(20, 4, 2))
    c, s = math.cos(0.7), math.sin(0.7)
    q = q_ref @ np.array([[c, s], [-s, c]]) + np.array([3.0, -1.0])
    assert p_form(q, q_ref) < 1e-13


def test_errors_lyapunov_and_coupling_power_hand_values():
    q_ref = np.zeros((2, 2, 3))
    q = np.array([[[0.3, 0.4, 0], [0, 0, 0]], [[0, 0, 0], [0, -0.1, 0]]])
    assert np.allclose(rms_position_error(q, q_ref), [math.sqrt(0.25 / 2), math.sqrt(0.01 / 2)])
    assert np.allclose(max_position_error(q, q_ref), [0.5, 0.1])
    e = np.array([[[1.0, 2.0, 0.5], [0.0, -1.0, 0.0]]])
    assert np.allclose(lyapunov(e), [1 + 4 + 0.25 + 1])
    c = np.array([[[0.1, 0.2], [0.3, 0.4]]])
    assert np.allclose(coupling_power(e, c), [-(0.1 + 0.4 - 0.4)])


def test_resettling_times():
    ts = 0.5
    err = np.zeros((12, 2))
    err[3:6, 0] = 1.0  # perturbed during [3, 5); out of the band until step 5
    err[5, 1] = 0.2  # robot 2 reacts
    err[8, 1] = 0.06  # and leaves the band once more at step 8
    err[9:, 0] = 0.07  # robot 1 leaves the band for good before the run ends
    win = settle_windows([Perturbation("drive-away", 0, 3, 5)], 11)
    assert win == [(5, 11)]
    rs = resettling_times(err, ts, win)
    assert rs[0, 1] == (8 - 5 + 1) * ts
    assert rs[0, 0] == math.inf
    assert resettling_times(np.zeros((12, 2)), ts, win)[0].tolist() == [0.0, 0.0]


def test_accumulator_equals_batch_metrics():
    rng = np.random.default_rng(7)
    T, m = 50, 5
    q_ref = rng.normal(size=(T, m, 3))
    q = q_ref + 0.05 * rng.normal(size=(T, m, 3))
    e = rng.normal(size=(T, m, 3))
    c = rng.normal(size=(T, m, 2))
    win = [(10, 30), (30, 49)]
    acc = MetricsAccumulator(m, 0.1, win)
    for k in range(T):
        acc.update(k, q[k], q_ref[k], e[k], c[k])
        assert math.isclose(acc.last_v, float(lyapunov(e[k])), rel_tol=1e-14)
        assert math.isclose(acc.last_phi, float(coupling_power(e[k], c[k])), rel_tol=1e-12, abs_tol=1e-15)
    assert math.isclose(acc.p_form(), p_form(q, q_ref), rel_tol=1e-13)
    assert np.allclose(acc.rms_position_error(), rms_position_error(q, q_ref), rtol=1e-13)
    from mixed_coord.core.metrics import position_errors

    assert np.array_equal(acc.resettling_times(), resettling_times(position_errors(q, q_ref), 0.1, win))


@pytest.mark.parametrize("n", [1, 17])
def test_accumulator_running_p_form(n):
    q_ref = np.zeros((n, 2, 2))
    q_ref[:, 1, 0] = 1.0
    q = q_ref.copy()
    q[:, 1, 0] = 1.2
    acc = MetricsAccumulator(2, 0.01)
    for k in range(n):
        acc.update(k, q[k], q_ref[k])
    assert math.isclose(acc.p_form(), 0.2, rel_tol=1e-12)


def test_p_form_over_the_graph_edges_only():
    from mixed_coord.core.scenario import load_scenario

    sc = load_scenario("paper", {"metrics.formation_pairs": "edges", "communication.topology": "path"})
    assert sc.metric_pairs.tolist() == [[0, 1], [1, 2], [2, 3]]
    rng = np.random.default_rng(5)
    q_ref, q = rng.normal(size=(30, 4, 2)), rng.normal(size=(30, 4, 2))
    full = pair_distance_errors(q, q_ref)  # pairs (0,1) (0,2) (0,3) (1,2) (1,3) (2,3)
    want = sum(math.sqrt(np.mean(full[:, n] ** 2)) for n in (0, 3, 5))
    assert math.isclose(p_form(q, q_ref, sc.metric_pairs), want, rel_tol=1e-14)
    assert load_scenario("paper").metric_pairs.shape == (6, 2)
