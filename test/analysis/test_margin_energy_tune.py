"""Delay margin against nonlinear runs, Theorem 1's identity and its failure with delay, tuning."""

import numpy as np
import pytest

from mixed_coord.analysis.energy import energy_of, theorem_runs
from mixed_coord.analysis.margin import FrozenLoop, delay_margin
from mixed_coord.analysis.sensitivity import tune
from mixed_coord.core.metrics import coupling_power
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engine import simulate

SHORT = {
    "time.steps": 300,
    "perturbations": [
        {"kind": "drive-away", "robot": 2, "start_step": 100, "stop_step": 150, "twist": [0.5, 0.0, 0.0]}
    ],
}


def test_strong_consensus_margin_separates_converging_from_diverging_nonlinear_runs():
    sc = load_scenario(
        "paper",
        {
            "robots.types": "o-o-o-o",
            "coupling.law": "consensus",
            "coupling.k_x": 40.0,
            "coupling.k_y": 40.0,
            "time.steps": 200,
            "perturbations": [],
        },
    )
    mg = delay_margin(FrozenLoop(sc, grid=4), max_delay=20, check=True, check_steps=800)
    assert mg["found"] and mg["margin_samples"] is not None and mg["margin_samples"] <= 5
    assert mg["lambda_at_margin"] < 0.0 <= mg["lambda_beyond"]
    assert mg["rho_at_margin"] < 1.0 <= mg["rho_beyond"]
    # an all-omni loop is time invariant to first order: the frozen-time margin is the same
    assert mg["frozen"]["margin_samples"] == mg["margin_samples"]
    chk = mg["check"]
    assert chk["at_margin"]["verdict"] == "converging" and chk["beyond"]["verdict"] == "diverging"
    assert chk["separates"] and mg["separates"] is True
    # the measured growth beyond the margin is λ_max (= log of the frozen-time ρ here)
    assert chk["beyond"]["growth_per_sample"] == pytest.approx(mg["lambda_beyond"], rel=0.05)
    assert mg["lambda_beyond"] == pytest.approx(np.log(mg["frozen"]["rho_at_next"]), rel=1e-6)


def test_paper_law_has_no_delay_margin_because_it_vanishes_to_first_order():
    sc = load_scenario("paper", {"time.steps": 200, "perturbations": []})
    mg = delay_margin(FrozenLoop(sc, grid=3), max_delay=200)
    assert not mg["found"] and mg["margin_samples"] is None and "first order" in mg["reason"]
    assert mg["check"] is None and mg["separates"] is None and mg["searched_up_to"] == 200


def test_theorem1_identity_holds_without_delay_and_fails_with_delay():
    sc = load_scenario("paper", {"time.steps": 300, "perturbations": []})
    th = theorem_runs(sc)
    t1, t2 = th["theorem1"], th["theorem2"]
    assert t1["holds"] and t1["max_abs_phi"] < 1e-15 and t1["scale"] > 1e-3  # coupling is active, φ cancels
    assert not t2["holds"] and t2["max_abs_phi"] > 1e-6 and t2["delay_samples"] == 1
    # independent: φ straight from a run at τ = 0.5 Ts
    r = simulate(load_scenario("paper", {"time.steps": 300, "perturbations": [], "communication.tau_s": 0.005}))
    assert t2["max_abs_phi"] == pytest.approx(np.abs(coupling_power(r.e[:-1], r.coupling)).max(), rel=1e-12)


def test_energy_excludes_perturbation_windows():
    sc = load_scenario("paper", SHORT)
    en = energy_of(sc, simulate(sc))
    assert en["quiet_samples"] == 300 - 50
    assert en["holds"] and en["max_abs_phi"] > 1e-6  # a drive-away robot drops its term: φ ≠ 0 only then


def test_tune_is_at_least_as_good_as_no_coupling():
    sc = load_scenario("paper", SHORT)
    r = tune(sc, points=3, rounds=1)
    assert r["engine"] == "batched"
    assert r["best"]["mean_p_form"] <= r["uncoupled"]["mean_p_form"]
    assert r["gain_ratio"] <= 1.0
    assert len(r["cases"]) == 1 + 4 * sc.m
    hist = [h["mean_p_form"] for h in r["history"]]
    assert r["best"]["mean_p_form"] == pytest.approx(min(hist + [r["uncoupled"]["mean_p_form"]]))
