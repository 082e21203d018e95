"""analyze_bag: the recomputed metrics equal core.metrics.summarize of the in-process Result,
the recorded /formation/metrics agree with them, and a tampered recording shows as a difference."""

import math

import numpy as np
import pytest

from mixed_coord.bag.analyze import analyze_bag, running_p_form, series_stats
from mixed_coord.bag.reader import bag_info, open_bag
from mixed_coord.bag.writer import BagWriter
from mixed_coord.core import topics as tp
from mixed_coord.core.metrics import coupling_power, lyapunov, p_form, summarize


def assert_close(a, b, path="report"):
    if isinstance(b, dict):
        assert set(a) >= set(b), path
        for k in b:
            assert_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(b, (list, tuple)):
        assert len(a) == len(b), path
        for n, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, f"{path}[{n}]")
    elif isinstance(b, float) and math.isfinite(b):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-12), path
    else:
        assert a == b, path


def test_analyze_equals_summarize_of_the_in_process_result(short_run, short_bag):
    sc, orig = short_run
    report = analyze_bag(short_bag)
    expected = summarize(orig, sc.perturbations, sc.ts_s)
    assert expected["resettling_time_s"]  # the drive-away of robot 2 is in it
    assert_close(report, expected)
    assert report["p_form_complete_samples"] == pytest.approx(expected["p_form"], rel=1e-12)
    assert (report["scenario"], report["types"], report["topology"], report["tau_s"], report["engine"]) == (
        "paper",
        "o-u-u-o",
        "complete",
        0.03,
        "reference",
    )
    V, phi = lyapunov(orig.e), coupling_power(orig.e[:-1], orig.coupling)
    assert_close(report["lyapunov"], series_stats(orig.t, V))
    assert report["lyapunov"]["max"] == pytest.approx(V.max(), rel=1e-12)
    assert report["coupling_power"]["max_abs"] == pytest.approx(np.abs(phi).max(), rel=1e-12)
    assert report["coupling_power"]["max_abs"] > 1e-6  # with delay φ is not zero


def test_recorded_metrics_agree(short_run, short_bag):
    sc, orig = short_run
    report = analyze_bag(short_bag)
    rec, diff = report["recorded"], report["difference"]
    assert rec["sample_index"] == orig.q.shape[0] - 1 and rec["samples"] == orig.q.shape[0]
    assert rec["p_form"] == pytest.approx(p_form(orig.q, orig.q_ref), rel=1e-12, abs=0)
    assert abs(diff["p_form"]) < 1e-12 and diff["running_p_form_max_abs"] < 1e-12
    assert diff["lyapunov_max_abs"] < 1e-12 and diff["coupling_power_max_abs"] < 1e-12
    assert diff["recorded_samples_beyond_result"] == 0


def test_running_p_form_is_p_form_of_each_prefix(short_run):
    _, orig = short_run
    run = running_p_form(orig.q, orig.q_ref)
    for k in (0, 1, 77, orig.q.shape[0] - 1):
        assert run[k] == pytest.approx(p_form(orig.q[: k + 1], orig.q_ref[: k + 1]), rel=1e-12, abs=1e-15)


def test_a_wrong_recording_shows_as_a_difference(short_bag, tmp_path):
    info = bag_info(short_bag)
    bag = tmp_path / "tampered"
    with BagWriter(bag, custom_data=info["custom_data"]) as w:
        for t in info["topics"]:
            w.add_topic(t["name"], t["type"], t["offered_qos_profiles"])
        for m in open_bag(short_bag):
            msg = m.message
            if m.topic == tp.METRICS_TOPIC:
                msg.p_form += 0.01
            w.write_msg(m.topic, msg, m.log_time_ns)
    report = analyze_bag(bag)
    assert report["difference"]["p_form"] == pytest.approx(-0.01, rel=1e-9)
    assert report["difference"]["running_p_form_max_abs"] == pytest.approx(0.01, rel=1e-9)
    assert report["difference"]["lyapunov_max_abs"] < 1e-12
