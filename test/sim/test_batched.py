"""The batched engine equals the readable reference engine (the oracle) member by member."""

import math

import numpy as np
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
def scenario_dicts(draw, m, steps):
    types = draw(st.lists(st.sampled_from("uo"), min_size=m, max_size=m))
    topo = draw(st.sampled_from(["complete", "path", "ring", "star", "pairs", "none"]))
    form = draw(st.sampled_from([{"kind": "triangle"} if m == 4 else {"kind": "circle", "radius_m": 0.6},
                                 {"kind": "platoon", "lag_s": 1.5}, {"kind": "wedge", "frame": "path"},
                                 {"kind": "line", "spacing_m": 0.4}]))
    path = draw(st.sampled_from([{"kind": "figure_eight"}, {"kind": "circle", "radius_m": 1.2, "period_s": 30.0},
                                 {"kind": "lissajous", "a_m": 1.5, "b_m": 1.0, "period_s": 90.0}]))
    ts = draw(st.sampled_from([0.01, 0.02, 0.005]))
    d = {"robots": {"types": "-".join(types),
                    "initial_offsets_m": draw(st.lists(st.lists(st.floats(-0.3, 0.3), min_size=2, max_size=2),
                                                       min_size=m, max_size=m))},
         "time": {"ts_s": ts, "steps": steps},
         "reference": {"path": path, "formation": form},
         "coupling": {"law": draw(st.sampled_from(["paper", "consensus", "consensus-saturated"])),
                      "saturation_m": draw(st.floats(0.01, 1.0)),
                      "sharing": draw(st.sampled_from(["as-measured", "world-frame"])),
                      "omni_injection": draw(st.sampled_from(["task-space", "wheel"])),
                      "k_x": draw(st.floats(0, 2)), "k_y": draw(st.floats(0, 20))},
         "gains": {"unicycle": {"k_x": draw(st.floats(0.1, 2)), "k_y": draw(st.floats(1, 100)), "k_theta": 0.5},
                   "omni": {"k_x": draw(st.floats(0.5, 3)), "k_y": 1.0, "k_theta": draw(st.floats(0.5, 2))}},
         "communication": {"topology": topo, "tau_s": draw(st.sampled_from([0.0, 0.5 * ts, 3 * ts]))},
         "perturbations": [], "metrics": {"formation_pairs": draw(st.sampled_from(["all", "edges"]))}}
    if topo == "path" and m >= 2 and draw(st.booleans()):
        d["communication"]["link_tau_s"] = [{"between": [1, 2], "tau_s": 5 * ts}]
    com = d["communication"]
    com["jitter"] = draw(st.sampled_from([None, {"kind": "uniform", "max_s": 4 * ts},
                                          {"kind": "shifted-exponential", "shift_s": ts, "mean_s": 2 * ts},
                                          {"kind": "trace", "delays_s": [0.0, ts, 3.5 * ts], "order": "replay"}]))
    com["loss"] = draw(st.sampled_from([None, {"kind": "bernoulli", "p": 0.3},
                                        {"kind": "gilbert-elliott", "p_good_bad": 0.1, "p_bad_good": 0.3}]))
    com["reordering"] = draw(st.booleans())
    com["seed"] = draw(st.integers(0, 2 ** 32))
    com["stale"] = draw(st.sampled_from([{"policy": "hold"}, {"policy": "predict"},
                                         {"policy": "drop-after-age", "max_age_s": 2 * ts}]))
    if topo == "path" and draw(st.booleans()):
        com["link_channels"] = [{"to": 2, "from": 1, "loss": {"kind": "bernoulli", "p": 0.8}}]
    if draw(st.booleans()):
        d["models"] = {"unicycle": {"v_max_mps": draw(st.floats(0.2, 1.0)), "wheel_speed_max_radps": 12.0},
                       "omni3": {"wheel_speed_max_mps": draw(st.floats(0.2, 1.0)), "L_m": draw(st.floats(0.1, 0.4)),
                                 "alpha_rad": draw(st.floats(0.5, 2.5))}}
    for _ in range(draw(st.integers(0, 2))):
        r = draw(st.integers(1, m))
        a = draw(st.integers(0, steps - 2))
        z = draw(st.integers(a + 1, steps))
        if draw(st.booleans()):
            tw = [0.5, 0.0 if types[r - 1] == "u" else draw(st.floats(-0.3, 0.3)), draw(st.floats(-1, 1))]
            d["perturbations"].append({"kind": "drive-away", "robot": r, "start_step": a, "stop_step": z,
                                       "twist": tw})
        else:
            d["perturbations"].append({"kind": "push", "robot": r, "start_step": a, "stop_step": z,
                                       "velocity_mps": [draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5))]})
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
    for sc, rb, pf, rms, mx in zip(scs, batch, metrics.p_form, metrics.rms_position_error_m,
                                   metrics.max_position_error_m):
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


@given(st.integers(2, 5).flatmap(lambda m: st.lists(scenario_dicts(m, 150), min_size=1, max_size=4)))
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
def test_compiled_kernel_equals_the_numpy_engine(dicts):
    from mixed_coord.core.scenario import scenario_from_dict

    for d in dicts[1:]:
        d["metrics"] = dicts[0]["metrics"]
        d["communication"] = dict(dicts[0]["communication"], tau_s=d["communication"]["tau_s"])
    scs = [scenario_from_dict(d) for d in dicts]
    a = simulate_batch(scs, kernel="numba")
    b = simulate_batch(scs)
    assert a.status == b.status and a.message == b.message and np.array_equal(a.samples, b.samples)
    assert np.allclose(a.p_form, b.p_form, rtol=1e-12, atol=1e-15)
    assert np.allclose(a.rms_position_error_m, b.rms_position_error_m, rtol=1e-12, atol=1e-15)
    assert np.allclose(a.max_position_error_m, b.max_position_error_m, rtol=1e-12, atol=1e-15)
    for x, y in zip(a.resettling_time_s, b.resettling_time_s):
        assert np.array_equal(x, y, equal_nan=True)


def test_compiled_kernel_on_the_paper_grid_points():
    from mixed_coord.study.spec import load_study

    scs = list(load_study("paper").scenarios)[::7]
    a, b = simulate_batch(scs, kernel="numba"), simulate_batch(scs)
    assert np.allclose(a.p_form, b.p_form, rtol=1e-12, atol=0)


def test_exact_shortcuts_of_the_batched_engine():
    """The transcriptions and exact shortcuts the batched engine uses equal the core's arithmetic bit for bit."""
    from mixed_coord.core.geometry import sinc
    from mixed_coord.core.laws import paper_coupling
    from mixed_coord.core.metrics import SETTLE_TOLERANCE_M
    from mixed_coord.sim.batched import _paper_into, _settle_threshold

    rng = np.random.default_rng(7)
    e = rng.standard_normal((2, 1, 50)) * 10.0 ** rng.integers(-6, 3, (2, 1, 50))
    enb = rng.standard_normal((2, 3, 50)) * 10.0 ** rng.integers(-6, 3, (2, 3, 50))
    for k in (np.array([0.06, 10.0])[:, None, None], rng.uniform(0, 2, (2, 3, 50))):
        got = _paper_into(e, enb, k, np.empty((2, 3, 50)), np.empty((2, 3, 50)), np.empty((2, 1, 50)))
        assert np.array_equal(got, paper_coupling(e, enb, k))
    # sinc as fmin(sin z / z, 1)
    z = np.concatenate([[0.0, -0.0, 5e-324, -1e-310], rng.uniform(-4, 4, 10000), rng.uniform(-1e-9, 1e-9, 1000)])
    with np.errstate(all="ignore"):
        assert np.array_equal(np.fmin(np.sin(z) / z, 1.0), sinc(z))
    # |p| > tol exactly when |p|² > v
    v = _settle_threshold(SETTLE_TOLERANCE_M)
    assert np.sqrt(v) <= SETTLE_TOLERANCE_M < np.sqrt(np.nextafter(v, np.inf))
    # the coupling sum: one reduction over the link axis adds links in order, left to right
    t = rng.standard_normal((2, 7, 300)) * 10.0 ** rng.integers(-8, 8, (2, 7, 300))
    want = t[:, 0].copy()
    for g in range(1, 7):
        want = want + t[:, g]
    assert np.array_equal(np.add.reduce(t, axis=1), want)
