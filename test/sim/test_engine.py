import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mixed_coord.core.metrics import coupling_power, p_form, position_errors
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engine import simulate
from mixed_coord.sim.result import Result
from spec_oracle import run as oracle_run

QUIET = {"perturbations": [], "robots.initial_offsets_m": [[0.0, 0.0]] * 4, "communication.topology": "none"}


@pytest.mark.parametrize(
    "types, topology, formation, tau",
    [
        ("o-u-u-o", "complete", "triangle", 0.0),
        ("u-o-u-o", "ring", "platoon", 0.005),
        ("u-u-u-u", "star", "triangle", 0.03),
        ("o-o-o-o", "cross-pairs", "platoon", 0.0),
    ],
)
def test_engine_equals_an_independent_implementation_of_the_spec(types, topology, formation, tau):
    want, pos = oracle_run(types, topology, formation, tau)
    sc = load_scenario(
        "paper",
        {
            "robots.types": types,
            "communication.topology": topology,
            "reference.formation": {"kind": formation},
            "communication.tau_s": tau,
        },
    )
    r = simulate(sc)
    assert r.completed
    assert math.isclose(p_form(r.q, r.q_ref), want, rel_tol=1e-9)
    assert np.allclose(r.q[..., :2], pos, atol=1e-9, rtol=0)


@pytest.mark.parametrize(
    "path, types",
    [
        ({"kind": "line", "start_m": [0.5, -1.0], "velocity_mps": [0.25, 0.1]}, "u-o-u-o"),
        ({"kind": "circle", "radius_m": 0.8, "period_s": 25.0}, "u-u-u-u"),
        ({"kind": "circle", "radius_m": 0.8, "period_s": -25.0}, "u-u-u-u"),
    ],
)
def test_exact_tracking_from_zero_error_on_references_a_held_input_follows(path, types):
    sc = load_scenario(
        "paper",
        {
            **QUIET,
            "robots.types": types,
            "reference.path": path,
            "time.steps": 2000,
            "reference.formation": {"kind": "line", "spacing_m": 0.3},
        },
    )
    r = simulate(sc)
    assert position_errors(r.q, r.q_ref).max() < 1e-12
    assert np.abs(r.e[..., 2]).max() < 1e-12


def test_figure_eight_tracking_stays_at_the_sampling_error_and_halves_with_ts():
    maxes = []
    for ts, steps in ((0.01, 3000), (0.005, 6000)):
        sc = load_scenario("paper", {**QUIET, "robots.types": "u-o-u-o", "time.ts_s": ts, "time.steps": steps})
        maxes.append(position_errors(simulate(sc).q, sc.reference.q_ref).max())
    assert 1e-4 < maxes[0] < 4e-4
    assert 1.9 < maxes[0] / maxes[1] < 2.1


@given(
    st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)), min_size=4, max_size=4),
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    st.lists(st.sampled_from("uo"), min_size=4, max_size=4),
    st.sampled_from(["none", "complete", "ring", "star"]),
)
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_convergence_from_random_initial_errors(offsets, heading_errors, letters, topology):
    raw = {
        "perturbations": [],
        "time.steps": 3000,
        "robots.types": "-".join(letters),
        "robots.initial_offsets_m": [list(o) for o in offsets],
        "communication.topology": topology,
    }
    sc0 = load_scenario("paper", raw)
    heading = (sc0.reference.q_ref[0, :, 2] + np.array(heading_errors)).tolist()
    sc = load_scenario("paper", {**raw, "robots.initial_heading": heading})
    r = simulate(sc)
    assert r.completed
    pe = position_errors(r.q, r.q_ref)
    assert pe[-500:].max() < 1e-3
    assert np.abs(r.e[-500:, :, 2]).max() < 1e-3


def test_coupling_power_is_zero_without_delay_and_not_with_delay():
    base = {"perturbations": [], "time.steps": 1500}
    r0 = simulate(load_scenario("paper", base))
    phi0 = coupling_power(r0.e[:-1], r0.coupling)
    assert np.abs(r0.coupling).max() > 0.1  # the coupling is active ...
    assert np.abs(phi0).max() < 1e-14  # ... and power-neutral (Theorem 1's φ = 0)
    r1 = simulate(load_scenario("paper", {**base, "communication.tau_s": 0.005}))
    assert np.abs(coupling_power(r1.e[:-1], r1.coupling)).max() > 1e-3  # Theorem 2's φ(τ) = 0 fails


def test_divergence_stops_naming_robot_and_time_and_keeps_what_was_computed():
    sc = load_scenario("paper", {"gains": {"omni": {"k_x": 250.0}}, "time.steps": 500, "perturbations": []})
    r = simulate(sc)
    assert r.meta["status"] == "diverged"
    assert "robot 1 diverged at t = " in r.meta["message"] and "exceeds safety.max_error_m" in r.meta["message"]
    T = r.q.shape[0]
    assert 1 < T < 501 and r.inputs.shape[0] == T - 1 and np.all(np.isfinite(r.q[:-1]))
    assert not np.all(np.isnan(r.q[-1]))
    bound = load_scenario(
        "paper",
        {"gains": {"omni": {"k_x": 250.0}}, "time.steps": 500, "perturbations": [], "safety": {"max_error_m": 0.5}},
    )
    assert simulate(bound).q.shape[0] < T


def test_result_save_load_round_trip(tmp_path):
    sc = load_scenario("paper", {"time.steps": 50, "perturbations": [], "communication.tau_s": 0.02})
    r = simulate(sc)
    path = r.save(tmp_path / "r.npz")
    back = Result.load(path)
    for name in ("t", "q", "q_ref", "e", "inputs", "twists", "coupling", "received", "links"):
        assert np.array_equal(getattr(back, name), getattr(r, name), equal_nan=True), name
    assert back.meta == r.meta and back.meta["scenario"]["communication"]["tau_s"] == 0.02


def test_inputs_and_twists_are_consistent_with_the_models():
    sc = load_scenario(
        "paper",
        {
            "time.steps": 200,
            "models": {"unicycle": {"v_max_mps": 0.25}},
            "perturbations": [
                {"kind": "push", "robot": 1, "start_step": 20, "stop_step": 60, "velocity_mps": [0.0, 0.3]}
            ],
        },
    )
    r = simulate(sc)
    for i, model in enumerate(sc.models):
        n = model.input_size
        assert np.allclose(model.twist(r.inputs[:, i, :n]), r.twists[:, i], atol=1e-14)
        if sc.types[i] == "unicycle":
            assert np.abs(r.inputs[:, i, 0]).max() <= 0.25 + 1e-15
    # The push moves robot 1 (omni, world-frame error) north on top of its own motion.
    calm = simulate(
        load_scenario("paper", {"time.steps": 200, "models": {"unicycle": {"v_max_mps": 0.25}}, "perturbations": []})
    )
    assert np.array_equal(calm.e[20], r.e[20])
    assert r.e[60, 0, 1] - calm.e[60, 0, 1] < -0.05
