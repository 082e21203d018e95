"""The monodromy (Floquet) rate of the time-varying linearised loop: against the frozen-time radius where
the loop is time invariant, against the growth of a small deviation in nonlinear runs where it is not,
and the delay margin built on it against converging and diverging nonlinear runs."""

import numpy as np
import pytest

from mixed_coord.analysis.floquet import PeriodicLoop, blocks_at_all_samples, horizon, monodromy, structured_maps
from mixed_coord.analysis.linear import StepMap, augmented, frozen_blocks, spectral_radius
from mixed_coord.analysis.margin import delay_margin, nonlinear_check
from mixed_coord.core.scenario import load_scenario

CIRCLE = {"kind": "circle", "radius_m": 1.5, "period_s": 4.0}


def _sc(over):
    m = len(over.get("robots.types", "o-u-u-o").split("-"))
    return load_scenario(
        "paper",
        {
            "perturbations": [],
            "coupling.law": "consensus",
            "robots.initial_offsets_m": [[0.0, 0.0]] * m,
            "reference.formation": {"kind": "triangle" if m == 4 else "circle"},
            "communication.topology": "complete",
            **over,
        },
    )


def test_blocks_at_all_samples_equal_the_frozen_blocks():
    sc = _sc({"time.steps": 300, "communication.topology": "ring"})
    step = StepMap(sc)
    ks = np.array([0, 7, 150, 299])
    A, E, S = blocks_at_all_samples(step, ks, chunk=3)
    for i, k in enumerate(ks):
        b = frozen_blocks(step, int(k))
        assert np.array_equal(A[i], b.A) and np.array_equal(E[i], b.E) and np.array_equal(S[i], b.S)


def test_horizon_is_the_period_of_a_closed_path_and_the_run_otherwise():
    hz = horizon(_sc({"time.steps": 300, "reference.path": CIRCLE}))
    assert hz["periodic"] and hz["H"] == 400 and hz["scenario"].steps == 400  # extended past the run
    hz = horizon(_sc({"time.steps": 300, "reference.path": {"kind": "line"}}))
    assert not hz["periodic"] and hz["H"] == 300
    hz = horizon(_sc({"time.steps": 300, "reference.path": {**CIRCLE, "period_s": 4.005}}))
    assert not hz["periodic"] and hz["H"] == 300 and "whole number" in hz["note"]


@pytest.mark.parametrize("d", [0, 2, 5])
def test_time_invariant_loop_rate_equals_the_frozen_time_spectral_radius(d):
    """All-omni fleet, task-space injection, omni heading 'zero': the Jacobian is the same at every sample
    (up to a heading→position term that leaves the spectrum alone), so λ_max = log ρ(J) exactly."""
    sc = _sc(
        {
            "robots.types": "o-o-o",
            "communication.topology": "complete",
            "coupling.k_x": 3.0,
            "coupling.k_y": 5.0,
            "reference.path": CIRCLE,
            "reference.omni_heading": "zero",
            "coupling.omni_injection": "task-space",
            "communication.tau_s": d * 0.01,
            "time.steps": 400,
        }
    )
    pl = PeriodicLoop(sc)
    delays = list(sc.link_delay_steps)
    assert set(delays) == {d} and pl.periodic and pl.H == 400
    lam = pl.rate(delays)["lambda_max"]
    step = StepMap(sc)
    for k in (0, 133, 399):
        rho = spectral_radius(frozen_blocks(step, k), delays)
        assert lam == pytest.approx(np.log(rho), rel=1e-6)
    # several delays in one pass give the same numbers as one at a time
    batch = pl.uniform_rates([0, d, 7])
    assert batch[d]["lambda_max"] == pytest.approx(lam, rel=1e-9)


def test_qr_reorthonormalisation_and_rescaling_alone_give_the_same_monodromy():
    sc = _sc({"robots.types": "u-o-u", "reference.path": CIRCLE, "communication.tau_s": 0.03, "time.steps": 400})
    pl = PeriodicLoop(sc)
    delays = list(sc.link_delay_steps)
    A1, B, C = structured_maps(*pl.blocks(delays), sc.topology.links, delays)
    plain = monodromy(A1, B, C, matrix=True)
    qr = monodromy(A1, B, C, reorth=25, matrix=True)
    assert qr["log_rho"] == pytest.approx(plain["log_rho"], rel=1e-9, abs=1e-12)
    # and the product of the dense one-step matrices, directly
    step = StepMap(sc)
    Phi = np.eye(plain["states"])
    for k in range(pl.H):
        Phi = augmented(frozen_blocks(step, k), delays) @ Phi
    assert np.log(np.max(np.abs(np.linalg.eigvals(Phi)))) == pytest.approx(plain["log_rho"], rel=1e-7)


def test_monodromy_rate_is_the_nonlinear_growth_rate_of_a_small_deviation_for_unicycles():
    """Three unicycles on a figure eight (v_r(t), ω_r(t) vary: a time-varying loop) with consensus and a
    delay of 3 samples: the rate measured over whole periods is λ_max within 5 % (1.8 % when written).

    The linearisation is about the reference; the nonlinear loop runs about its own periodic orbit, which
    is off the reference by the forced tracking error of the sampled loop (3 mm with an 8 s period, where
    the two rates differ by 18 %; 0.3 mm with 32 s, 1.1 %): the path is kept slow for that reason."""
    sc = _sc(
        {
            "robots.types": "u-u-u",
            "reference.path": {"kind": "figure_eight", "a_m": 1.0, "b_m": 0.5, "period_s": 24.0},
            "coupling.k_x": 2.0,
            "coupling.k_y": 20.0,
            "time.steps": 2400,
        }
    )
    pl = PeriodicLoop(sc)
    assert pl.periodic and pl.H == 2400
    L = len(sc.topology.links)
    d = 3
    lam = pl.rate([d] * L)["lambda_max"]
    step = StepMap(sc)
    frozen = [np.log(spectral_radius(frozen_blocks(step, k), [d] * L)) for k in range(0, 2400, 300)]
    assert np.ptp(frozen) > 0.1 * abs(lam)  # frozen time varies: not a time-invariant loop
    chk = nonlinear_check(sc, "consensus", d, 3 * pl.H, offset_m=1e-4, period=pl.H)
    assert chk["method"] == "period means" and chk["fit_window"] == [2400, 7200]
    assert chk["growth_per_sample"] == pytest.approx(lam, rel=0.05)


def test_margin_separates_converging_from_diverging_runs_for_a_mixed_consensus_fleet():
    """o-u-u-o on a 10 s circle (H = 1000 samples) with strong consensus: margin 2 samples; the nonlinear
    runs converge at d = 2 and diverge at d = 3, at the rates λ_max predicts (within 10 %; 5 % when written)."""
    sc = _sc(
        {
            "robots.types": "o-u-u-o",
            "reference.path": {"kind": "circle", "radius_m": 1.0, "period_s": 10.0},
            "coupling.k_x": 12.0,
            "coupling.k_y": 12.0,
            "time.steps": 400,
        }
    )
    mg = delay_margin(sc, max_delay=40, grid=8, check=True, check_steps=4000)
    assert mg["found"] and mg["margin_samples"] == 2 and mg["horizon_samples"] == 1000 and mg["periodic"]
    assert mg["lambda_at_margin"] < 0.0 <= mg["lambda_beyond"]
    assert mg["frozen"]["margin_samples"] is not None  # the frozen-time numbers ride along
    chk = mg["check"]
    assert chk["at_margin"]["verdict"] == "converging" and chk["beyond"]["verdict"] == "diverging"
    assert mg["separates"] is True
    for run, lam in ((chk["at_margin"], mg["lambda_at_margin"]), (chk["beyond"], mg["lambda_beyond"])):
        assert run["method"] == "period means"
        assert run["growth_per_sample"] == pytest.approx(lam, rel=0.10)
    for key in (
        "margin_samples",
        "margin_s",
        "searched_up_to",
        "rho_at_margin",
        "rho_beyond",
        "nonlinear_at_margin",
        "nonlinear_beyond",
        "separates",
    ):
        assert key in mg
