"""The batched engine equals the readable reference engine (the oracle) member by member."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mixed_coord.core.metrics import max_position_error, p_form, rms_position_error, summarize
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.batched import simulate_batch
from mixed_coord.sim.engine import simulate

FIELDS = ("q", "e", "inputs", "twists", "coupling", "received", "q_ref", "t", "links")


def assert_results_equal(a, b, tol=1e-12):
    for n in FIELDS:
        x, y = getattr(a, n), getattr(b, n)
        assert x.shape == y.shape, (n, x.shape, y.shape)
        assert np.array_equal(np.isnan(x), np.isnan(y)), n
        if x.size and not np.isnan(x).all():
            scale = max(1.0, float(np.nanmax(np.abs(x))))
            assert np.nanmax(np.abs(x - y)) <= tol * scale, (n, np.nanmax(np.abs(x - y)))
    assert a.meta["status"] == b.meta["status"] and a.meta["message"] == b.meta["message"]


@st.composite
def scenario_dicts(draw, m, steps, letters="uo"):
    types = draw(st.lists(st.sampled_from(letters), min_size=m, max_size=m))
    topo = draw(st.sampled_from(["complete", "path", "ring", "star", "pairs", "none"]))
    form = draw(
        st.sampled_from(
            [
                {"kind": "triangle"} if m == 4 else {"kind": "circle", "radius_m": 0.6},
                {"kind": "platoon", "lag_s": 1.5},
                {"kind": "wedge", "frame": "path"},
                {"kind": "line", "spacing_m": 0.4},
            ]
        )
    )
    path = draw(
        st.sampled_from(
            [
                {"kind": "figure_eight"},
                {"kind": "circle", "radius_m": 1.2, "period_s": 30.0},
                {"kind": "lissajous", "a_m": 1.5, "b_m": 1.0, "period_s": 90.0},
            ]
        )
    )
    ts = draw(st.sampled_from([0.01, 0.02, 0.005]))
    d = {
        "robots": {
            "types": "-".join(types),
            "initial_offsets_m": draw(
                st.lists(st.lists(st.floats(-0.3, 0.3), min_size=2, max_size=2), min_size=m, max_size=m)
            ),
        },
        "time": {"ts_s": ts, "steps": steps},
        "reference": {"path": path, "formation": form},
        "coupling": {
            "law": draw(st.sampled_from(["paper", "consensus", "consensus-saturated"])),
            "saturation_m": draw(st.floats(0.01, 1.0)),
            "sharing": draw(st.sampled_from(["as-measured", "world-frame"])),
            "omni_injection": draw(st.sampled_from(["task-space"] if "m" in types else ["task-space", "wheel"])),
            "k_x": draw(st.floats(0, 2)),
            "k_y": draw(st.floats(0, 20)),
        },
        "gains": {
            "unicycle": {"k_x": draw(st.floats(0.1, 2)), "k_y": draw(st.floats(1, 100)), "k_theta": 0.5},
            "omni": {"k_x": draw(st.floats(0.5, 3)), "k_y": 1.0, "k_theta": draw(st.floats(0.5, 2))},
        },
        "communication": {"topology": topo, "tau_s": draw(st.sampled_from([0.0, 0.5 * ts, 3 * ts]))},
        "perturbations": [],
        "metrics": {"formation_pairs": draw(st.sampled_from(["all", "edges"]))},
    }
    if topo == "path" and m >= 2 and draw(st.booleans()):
        d["communication"]["link_tau_s"] = [{"between": [1, 2], "tau_s": 5 * ts}]
    com = d["communication"]
    com["jitter"] = draw(
        st.sampled_from(
            [
                None,
                {"kind": "uniform", "max_s": 4 * ts},
                {"kind": "shifted-exponential", "shift_s": ts, "mean_s": 2 * ts},
                {"kind": "trace", "delays_s": [0.0, ts, 3.5 * ts], "order": "replay"},
            ]
        )
    )
    com["loss"] = draw(
        st.sampled_from(
            [None, {"kind": "bernoulli", "p": 0.3}, {"kind": "gilbert-elliott", "p_good_bad": 0.1, "p_bad_good": 0.3}]
        )
    )
    com["reordering"] = draw(st.booleans())
    com["seed"] = draw(st.integers(0, 2**32))
    com["stale"] = draw(
        st.sampled_from([{"policy": "hold"}, {"policy": "predict"}, {"policy": "drop-after-age", "max_age_s": 2 * ts}])
    )
    if topo == "path" and draw(st.booleans()):
        com["link_channels"] = [{"to": 2, "from": 1, "loss": {"kind": "bernoulli", "p": 0.8}}]
    if draw(st.booleans()):
        d["models"] = {
            "unicycle": {"v_max_mps": draw(st.floats(0.2, 1.0)), "wheel_speed_max_radps": 12.0},
            "omni3": {
                "wheel_speed_max_mps": draw(st.floats(0.2, 1.0)),
                "L_m": draw(st.floats(0.1, 0.4)),
                "alpha_rad": draw(st.floats(0.5, 2.5)),
            },
            "mecanum": {"wheel_speed_max_radps": draw(st.floats(5.0, 30.0)), "half_width_m": draw(st.floats(0.1, 0.3))},
            "carlike": {
                "steering_max_rad": draw(st.floats(0.8, 1.3)),
                "steering_rate_max_radps": draw(st.sampled_from([None, 2.0, 8.0])),
                "v_max_mps": draw(st.sampled_from([None, 0.6, 1.5])),
            },
        }
    elif "c" in types:
        d["models"] = {"carlike": {"steering_max_rad": 1.3}}
    for _ in range(draw(st.integers(0, 2))):
        r = draw(st.integers(1, m))
        a = draw(st.integers(0, steps - 2))
        z = draw(st.integers(a + 1, steps))
        if draw(st.booleans()):
            tw = [0.5, 0.0 if types[r - 1] in "uc" else draw(st.floats(-0.3, 0.3)), draw(st.floats(-1, 1))]
            d["perturbations"].append({"kind": "drive-away", "robot": r, "start_step": a, "stop_step": z, "twist": tw})
        else:
            d["perturbations"].append(
                {
                    "kind": "push",
                    "robot": r,
                    "start_step": a,
                    "stop_step": z,
                    "velocity_mps": [draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5))],
                }
            )
    return d


@given(st.integers(2, 5).flatmap(lambda m: st.lists(scenario_dicts(m, 120), min_size=1, max_size=3)))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
def test_batched_equals_reference_on_random_scenarios(dicts):
    from mixed_coord.core.scenario import scenario_from_dict

    for d in dicts[1:]:  # one batch sums P_T^form over one set of pairs
        d["metrics"] = dicts[0]["metrics"]
        d["communication"] = dict(dicts[0]["communication"], tau_s=d["communication"]["tau_s"])
    scs = [scenario_from_dict(d) for d in dicts]
    batch = simulate_batch(scs, histories=True)
    metrics = simulate_batch(scs)
    for sc, rb, pf, rms, mx in zip(
        scs, batch, metrics.p_form, metrics.rms_position_error_m, metrics.max_position_error_m
    ):
        ref = simulate(sc)
        assert_results_equal(ref, rb)
        assert math.isclose(pf, p_form(ref.q, ref.q_ref, sc.metric_pairs), rel_tol=1e-12, abs_tol=1e-15)
        assert np.allclose(rms, rms_position_error(ref.q, ref.q_ref), rtol=1e-12, atol=1e-15)
        assert np.allclose(mx, max_position_error(ref.q, ref.q_ref), rtol=1e-12, atol=1e-15)


def test_divergence_in_one_member_leaves_the_others_alone():
    good = load_scenario("paper", {"time.steps": 300, "perturbations": []})
    bad = load_scenario("paper", {"time.steps": 300, "perturbations": [], "gains": {"omni": {"k_x": 250.0}}})
    rb = simulate_batch([good, bad, good], histories=True)
    assert_results_equal(simulate(good), rb[0])
    # An unstable loop amplifies rounding differences (x 3.5 per step here): compare more loosely.
    assert_results_equal(simulate(bad), rb[1], tol=1e-9)
    assert_results_equal(rb[0], rb[2])
    m = simulate_batch([good, bad])
    assert m.status == ["completed", "diverged"] and m.samples[1] == simulate(bad).q.shape[0]


def test_batched_metrics_equal_the_summary_of_the_reference_engine():
    sc = load_scenario("paper", {"communication.tau_s": 0.005, "reference.formation": {"kind": "platoon"}})
    ref = simulate(sc)
    s = summarize(ref, sc.perturbations, sc.ts_s)
    bm = simulate_batch([sc])
    assert math.isclose(bm.p_form[0], s["p_form"], rel_tol=1e-12)
    want = np.array(s["resettling_time_per_robot_s"], dtype=object)
    got = bm.resettling_time_s[0]
    for n in range(want.shape[0]):
        for i in range(4):
            w = want[n, i]
            assert (got[n, i] == math.inf) if w == "inf" else math.isclose(got[n, i], w, rel_tol=1e-12)


def _scenarios_or_reject(dicts):
    """Scenarios of the drawn dicts (one batch: one set of pairs, one channel spec); a draw the scenario loader
    refuses (a car-like robot's reference curvature beyond its steering range) is rejected."""
    from hypothesis import reject

    from mixed_coord.core.errors import ConfigError
    from mixed_coord.core.scenario import scenario_from_dict

    for d in dicts[1:]:
        d["metrics"] = dicts[0]["metrics"]
        d["communication"] = dict(dicts[0]["communication"], tau_s=d["communication"]["tau_s"])
    try:
        return [scenario_from_dict(d) for d in dicts]
    except ConfigError:
        reject()


@given(st.integers(2, 5).flatmap(lambda m: st.lists(scenario_dicts(m, 120, "uomc"), min_size=1, max_size=3)))
@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
)
def test_batched_equals_reference_on_random_four_model_fleets(dicts):
    """Unicycles, omni, mecanum and car-like robots in any mix (members of different types in one batch):
    delays, jitter and loss, stale policies, limits, perturbations."""
    scs = _scenarios_or_reject(dicts)
    batch = simulate_batch(scs, histories=True)
    metrics = simulate_batch(scs)
    for sc, rb, pf in zip(scs, batch, metrics.p_form):
        ref = simulate(sc)
        assert_results_equal(ref, rb)
        assert rb.inputs.shape[-1] == max([3] + [mo.input_size for mo in sc.models])
        assert math.isclose(pf, p_form(ref.q, ref.q_ref, sc.metric_pairs), rel_tol=1e-12, abs_tol=1e-15)


FLEET = str(Path(__file__).resolve().parents[2] / "config" / "mixed-fleet.yaml")


def perturbations_for(types: str) -> list:
    """A drive-away of the first robot (sideways where it can), a second one later, a push of the last robot."""
    letters = types.split("-")
    side = 0.0 if letters[0] in "uc" else 0.3
    return [
        {"kind": "drive-away", "robot": 1, "start_step": 300, "stop_step": 420, "twist": [0.5, side, 0.4]},
        {"kind": "drive-away", "robot": 2, "start_step": 350, "stop_step": 400, "twist": [0.2, 0.0, 0.0]},
        {"kind": "push", "robot": len(letters), "start_step": 500, "stop_step": 600, "velocity_mps": [0.3, -0.2]},
    ]


@pytest.mark.parametrize(
    "over",
    [
        {},
        {"communication.tau_s": 0.0, "coupling.law": "consensus"},
        {"coupling.sharing": "world-frame", "coupling.law": "consensus-saturated"},
        {"communication.jitter": {"kind": "uniform", "max_s": 0.05}, "communication.stale": {"policy": "predict"}},
        {
            "communication.loss": {"kind": "bernoulli", "p": 0.3},
            "communication.topology": "ring",
            "communication.stale": {"policy": "drop-after-age", "max_age_s": 0.03},
        },
        {"robots.types": "c-m-o-u", "models.carlike.steering_rate_max_radps": 0.5},
        {"robots.types": "m-m-c-c", "communication.topology": "star", "models.mecanum.wheel_speed_max_radps": 8.0},
    ],
    ids=["example", "consensus", "world-frame", "jitter-predict", "loss-drop", "c-m-o-u-rate", "m-m-c-c"],
)
def test_four_model_fleet_equals_the_reference_engine(over):
    sc = load_scenario(FLEET, {"time.steps": 1200, "perturbations": [], **over})
    sc = load_scenario(FLEET, {"time.steps": 1200, "perturbations": perturbations_for(sc.type_string), **over})
    ref = simulate(sc)
    rb = simulate_batch([sc, sc], histories=True)
    assert rb[0].inputs.shape == (1200, 4, 4)
    for r in rb:
        assert_results_equal(ref, r)
    bm = simulate_batch([sc])
    assert math.isclose(bm.p_form[0], p_form(ref.q, ref.q_ref, sc.metric_pairs), rel_tol=1e-12)


def test_members_of_different_fleets_in_one_batch():
    """Model groups span different robots of different members; each member equals its own reference run."""
    scs = [
        load_scenario(FLEET, {"time.steps": 800, "perturbations": perturbations_for(t), "robots.types": t})
        for t in ("u-o-m-c", "c-m-o-u", "u-u-o-o", "m-c-c-m")
    ]
    for sc, r in zip(scs, simulate_batch(scs, histories=True)):
        assert_results_equal(simulate(sc), r)
        assert r.inputs.shape[-1] == (4 if "m" in sc.type_string else 3)


def test_a_diverging_car_like_member_stops_alone():
    good = load_scenario(FLEET, {"time.steps": 600, "perturbations": []})
    bad = load_scenario(
        FLEET,
        {
            "time.steps": 600,
            "perturbations": [],
            "safety.max_error_m": 0.05,
            "robots.initial_offsets_m": [[0, 0], [0, 0], [0, 0], [0.2, 0.3]],
        },
    )
    rb = simulate_batch([good, bad, good], histories=True)
    ref = simulate(bad)
    assert ref.meta["status"] == "diverged" and "robot 4" in ref.meta["message"]
    assert_results_equal(ref, rb[1])
    assert_results_equal(simulate(good), rb[0])
    assert_results_equal(rb[0], rb[2])
    m = simulate_batch([good, bad, good])
    assert m.status == ["completed", "diverged", "completed"] and m.samples[1] == ref.q.shape[0]
    assert m.message[1] == ref.meta["message"]


def test_a_unicycle_omni_batch_keeps_three_inputs():
    r = simulate_batch([load_scenario("paper", {"time.steps": 50, "perturbations": []})], histories=True)[0]
    assert r.inputs.shape == (50, 4, 3)
