"""The compiled kernel, the one transcription of the core's step, against the engines that call the core.

Bit for bit against the numpy engine (which calls ``core.step`` and the models' methods) for every feature:
laws, sharing, injection, delays, jitter and loss, stale policies, limits, perturbations and divergence, with
one exception: numpy vectorises tanh (the ``consensus-saturated`` law) with its own implementation, which differs
from libm's (the kernel's) in the last bit of some values; there the bound below is asserted.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.metrics import max_position_error, p_form, rms_position_error
from mixed_coord.core.scenario import load_scenario, scenario_from_dict
from mixed_coord.sim.batched import simulate_batch
from mixed_coord.sim.engine import simulate
from test_batched import scenario_dicts

pytest.importorskip("numba")

#: relative bound on the metrics where the two differ (tanh: 1 ulp per evaluation, amplified by the closed
#: loop): at most 4.5e-12 measured over 150 random batches of 300 steps
TANH_RTOL = 1e-11


def batch(dicts):
    for d in dicts[1:]:  # one batch sums P_T^form over one set of pairs
        d["metrics"] = dicts[0]["metrics"]
        d["communication"] = dict(dicts[0]["communication"], tau_s=d["communication"]["tau_s"])
    return [scenario_from_dict(d) for d in dicts]


def assert_metrics_equal(a, b, exact=True):
    assert a.status == b.status and a.message == b.message and np.array_equal(a.samples, b.samples)
    for n in ("p_form", "rms_position_error_m", "max_position_error_m"):
        x, y = getattr(a, n), getattr(b, n)
        if exact:
            assert np.array_equal(x, y), (n, np.max(np.abs(x - y)))
        else:
            assert np.allclose(x, y, rtol=TANH_RTOL, atol=0), (n, np.max(np.abs(x - y)))
    for x, y in zip(a.resettling_time_s, b.resettling_time_s):
        assert np.array_equal(x, y, equal_nan=True) if exact else np.allclose(x, y, rtol=TANH_RTOL, equal_nan=True)


@given(st.integers(2, 5).flatmap(lambda m: st.lists(scenario_dicts(m, 150), min_size=1, max_size=4)))
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
def test_kernel_equals_the_numpy_engine_bit_for_bit(dicts):
    scs = batch(dicts)
    a = simulate_batch(scs, kernel="numba")
    b = simulate_batch(scs)
    assert_metrics_equal(a, b, exact=all(s.coupling_law != "consensus-saturated" for s in scs))


@pytest.mark.parametrize(
    "over",
    [
        {"coupling.law": "consensus"},
        {"coupling.law": "consensus-saturated", "coupling.saturation_m": 0.05},
        {"coupling.sharing": "world-frame", "communication.tau_s": 0.03},
        {"coupling.omni_injection": "wheel", "communication.topology": "ring"},
        {
            "communication.jitter": {"kind": "uniform", "max_s": 0.04},
            "communication.loss": {"kind": "bernoulli", "p": 0.2},
            "communication.stale": {"policy": "predict"},
        },
        {
            "communication.loss": {"kind": "gilbert-elliott", "p_good_bad": 0.1, "p_bad_good": 0.3},
            "communication.stale": {"policy": "drop-after-age", "max_age_s": 0.02},
        },
        {
            "models.unicycle.v_max_mps": 0.4,
            "models.unicycle.wheel_speed_max_radps": 9.0,
            "models.omni3.wheel_speed_max_mps": 0.3,
        },
        {
            "perturbations": [
                {"kind": "push", "robot": 2, "start_step": 100, "stop_step": 300, "velocity_mps": [0.4, 0.1]},
                {"kind": "drive-away", "robot": 1, "start_step": 200, "stop_step": 260, "twist": [0.5, 0.2, -0.3]},
            ]
        },
    ],
    ids=["consensus", "saturated", "world-frame", "wheel", "jitter-loss-predict", "ge-drop", "limits", "perturbations"],
)
def test_kernel_against_the_engines_that_call_the_core(over):
    """Each feature on the paper fleet: the kernel equals the numpy engine bit for bit (tanh: within the bound)
    and the reference engine's metrics to rounding."""
    sc = load_scenario("paper", {"time.steps": 1500, "perturbations": [], **over})
    a, b = simulate_batch([sc, sc], kernel="numba"), simulate_batch([sc, sc])
    assert_metrics_equal(a, b, exact=sc.coupling_law != "consensus-saturated")
    r = simulate(sc)
    assert np.isclose(a.p_form[0], p_form(r.q, r.q_ref, sc.metric_pairs), rtol=1e-12, atol=0)
    assert np.allclose(a.rms_position_error_m[0], rms_position_error(r.q, r.q_ref), rtol=1e-12, atol=0)
    assert np.allclose(a.max_position_error_m[0], max_position_error(r.q, r.q_ref), rtol=1e-12, atol=0)


def test_kernel_divergence_equals_the_numpy_engine():
    good = load_scenario("paper", {"time.steps": 300, "perturbations": []})
    bad = load_scenario("paper", {"time.steps": 300, "perturbations": [], "gains": {"omni": {"k_x": 250.0}}})
    a, b = simulate_batch([good, bad, good], kernel="numba"), simulate_batch([good, bad, good])
    assert a.status == ["completed", "diverged", "completed"]
    assert_metrics_equal(a, b)


def test_kernel_on_the_paper_grid_points():
    from mixed_coord.study.spec import load_study

    scs = list(load_study("paper").scenarios)[::7]
    a, b = simulate_batch(scs, kernel="numba"), simulate_batch(scs)
    assert_metrics_equal(a, b)


@pytest.mark.parametrize("types, robot, model", [("u-o-m-c", 3, "mecanum"), ("c-u-u-o", 1, "carlike")])
def test_kernel_refuses_models_it_does_not_transcribe(types, robot, model):
    sc = load_scenario(
        "paper",
        {
            "robots.types": types,
            "perturbations": [],
            "time.steps": 100,
            "models": {"carlike": {"steering_max_rad": 1.3}},
        },
    )
    with pytest.raises(ConfigError) as exc:
        simulate_batch([sc], kernel="numba")
    assert exc.value.field == "robots.types" and exc.value.value == types
    assert f"robot {robot} is a {model}: use engine numpy" in str(exc.value)
    assert "runs unicycle and omni3 robots" in str(exc.value)
