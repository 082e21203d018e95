"""Real-time mode: the run completes through a killed robot or relay, records the gap, and the node rejoins;
under a competing CPU hog the robots keep ticking and the run has one truth.

Sample k starts at the instant the supervisor announces (``graph_start.json`` in the output folder) + k Ts
on CLOCK_MONOTONIC, which this test process shares with the nodes, so it kills and restarts nodes at
chosen samples. The restarted node is started here, with the orchestrator's own command line from
graph.json, and stopped here by its pid.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from graph_util import LOST_MAX, assert_no_node_left, graph_nodes, read_json, run_launch, start_launch, write_scenario
from rosutil import ChildProcess, wait_until

pytestmark = pytest.mark.ros

# 20 s of run: the restarted node (a Python start-up, then discovery) must join more than 100 samples before
# the end, which took longer than the 8.5 s a 1200-sample run leaves beside three busy loops and the suite's
# other xdist worker on two cores
STEPS = 2000
KILL_AT, RESTART_AT = 150, 250
EXIT_INCOMPLETE = 3


def _wait_sample(start_ns: int, k: int, ts_s: float = 0.01) -> None:
    delay = (start_ns + int(k * ts_s * 1e9) - time.monotonic_ns()) / 1e9
    if delay > 0:
        time.sleep(delay)


def _sample_now(start_ns: int, ts_s: float = 0.01) -> int:
    """The sample whose instant last passed: where the run is, as this process finds it (it may itself have
    been held up past the sample it waited for, by a loaded machine)."""
    return (time.monotonic_ns() - start_ns) // int(ts_s * 1e9)


def _start_ns(out, child) -> int:
    """The start instant the supervisor announced (it waits for every node to be ready first)."""
    path = out / "graph_start.json"
    assert wait_until(path.exists, 120), child.describe()
    return read_json(path)["start_time_ns"]


def _kill_and_restart(graph_env, tmp_path, victim, want_rc, *launch_args):
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": STEPS, "perturbations": []})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--mode", "realtime", *launch_args)
    restarted = None
    try:
        start_ns = _start_ns(out, child)
        node = graph_nodes(out)[victim]
        _wait_sample(start_ns, KILL_AT)
        os.kill(node["pid"], signal.SIGKILL)  # the hard way: no chance to say goodbye
        at = {"kill": _sample_now(start_ns)}
        _wait_sample(start_ns, RESTART_AT)
        at["restart"] = _sample_now(start_ns)
        restarted = ChildProcess(node["argv"], env=graph_env, name=f"restarted {victim}")
        rc = child.wait(STEPS * 0.01 + 120)
        assert rc == want_rc, child.describe()
        # the restarted node leaves by itself once the supervisor announces the end
        assert restarted.wait(40) == 0, restarted.describe()
        stats = next(
            json.loads(line.split(" ", 1)[1])
            for line in restarted.stdout().splitlines()
            if line.startswith("MIXED_COORD_STATS ")
        )
    finally:
        if restarted is not None:
            restarted.close()
        child.close()
    assert_no_node_left(out)
    s = read_json(out / "summary.json")
    assert s["graph"]["died"] == {victim: -signal.SIGKILL}
    return out, s, stats, at


def test_killed_robot_leaves_a_gap_and_rejoins(graph_env, tmp_path):
    out, s, stats, at = _kill_and_restart(graph_env, tmp_path, "robot_2", EXIT_INCOMPLETE, "--stale-after", "0.2")
    gaps = s["graph"]["gaps"]
    assert list(gaps) == ["2"], gaps  # the others kept ticking: not one of their samples is missing
    ((a, b),) = gaps["2"]
    # robot 2 is missing from the kill (or up to LOST_MAX samples before it: records its writer had not
    # delivered die with the process) until the restarted process (a Python start-up) joins the run; a dead
    # process measures nothing, so the gap starts by the sample the kill found (+ 2: the signal's delivery)
    assert KILL_AT - LOST_MAX <= a <= at["kill"] + 2 and at["restart"] <= b < STEPS - 100, (gaps["2"], at)
    # it rejoined at the sample it found when it came up, from its reference pose, and ran to the end; what
    # it published from then on reached the recorder (transient local), so the gap ends where it joined
    assert stats["joined_at"] == b + 1 and stats["samples"] == STEPS + 1, (stats, gaps["2"])
    assert s["status"] == "incomplete" and s["graph"]["status"] == "incomplete"
    # one truth: the summary's P_T^form over the samples where every robot is present is the
    # supervisor's, and it says how many those are and why the others are missing
    assert s["complete_samples"] == STEPS + 1 - (b - a + 1) == s["graph"]["complete_samples"]
    assert s["p_form"] == pytest.approx(s["graph"]["p_form"], rel=1e-12, abs=0)
    assert f"robot 2 {a}..{b} ({b - a + 1} samples)" in s["message"] and "robot_2 (pid" in s["message"]


def test_killed_relay_cuts_deliveries_until_it_returns(graph_env, tmp_path):
    from mixed_coord.bag.reader import open_bag

    out, s, stats, at = _kill_and_restart(graph_env, tmp_path, "delay_relay", 0)
    # the robots kept ticking and holding their last values: no robot misses a sample
    assert s["graph"]["gaps"] == {} and s["status"] == "completed" and s["graph"]["status"] == "completed", s
    assert stats["published"] > 0, json.dumps(stats)
    ks = sorted({int(b.message.sample_index) for b in open_bag(out / "bag", topics=["/robot_1/neighbour_errors"])})
    during = [k for k in ks if at["kill"] + 15 < k < at["restart"]]
    assert not during, f"deliveries while the relay was dead: {during} ({at})"
    assert any(k < KILL_AT for k in ks), f"no deliveries before the kill: {ks[:5]}..{ks[-5:]}"
    assert any(k > RESTART_AT + 60 for k in ks), f"no deliveries after the restart (last {ks[-5:]}); {stats}"


def test_realtime_under_a_cpu_hog_loses_nothing_and_has_one_truth(graph_env, tmp_path):
    """A busy-looping process competes for the CPU throughout: every robot produces every sample once,
    and the launch summary, summary.json, the last /formation/metrics and `bag analyze` agree."""
    from mixed_coord.bag.analyze import analyze_bag, recorded_metrics
    from mixed_coord.bag.reader import open_bag

    steps = 1000
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": steps, "perturbations": []})
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        rc, s, child = run_launch(tmp_path / "run", graph_env, scenario, "--mode", "realtime", "--json", timeout_s=240)
    finally:
        hog.kill()
        hog.wait()
    out = tmp_path / "run"
    assert rc == 0, child.describe()
    assert_no_node_left(out)
    g = s["graph"]
    assert g["status"] == "completed" and g["gaps"] == {} and g["late_messages"] == 0, g
    for i in range(1, 5):  # a tick that starts more than Ts/2 late commands late (the last sample has no command)
        st = g["nodes"][f"robot_{i}"]["stats"]
        assert st["late_ticks"] - 1 <= st["late_commands"] <= steps, st
    for i in range(1, 5):  # one odom, reference, tracking error per sample; one cmd_vel, coupling per command
        for topic, n in (
            ("odom", steps + 1),
            ("reference", steps + 1),
            ("tracking_error", steps + 1),
            ("cmd_vel", steps),
            ("coupling", steps),
        ):
            ks = [
                int(round((b.message.header.stamp.sec * 1e9 + b.message.header.stamp.nanosec) / 1e7))
                for b in open_bag(out / "bag", topics=[f"/robot_{i}/{topic}"])
            ]
            assert sorted(ks) == list(range(n)), (i, topic, len(ks))
    a = analyze_bag(out / "bag")
    rec = recorded_metrics(out / "bag")
    assert s["status"] == a["status"] == "completed" and s["complete_samples"] == a["samples"] == steps + 1
    assert rec["samples"][-1] == steps + 1 == g["complete_samples"]
    for value in (a["p_form"], rec["p_form"][-1], g["p_form"]):
        assert value == pytest.approx(s["p_form"], rel=1e-12, abs=0)
    assert np.isfinite(s["p_form"])
    # the printed form says the same (the CLI's bag analyze)
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "bag", "analyze", str(out / "bag")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert f"P_T^form = {s['p_form']:.12g} m recomputed over {steps + 1} samples (completed)" in p.stdout


def test_realtime_delays_saved_as_a_trace_and_replayed(graph_env, tmp_path):
    """`bag trace` of a real-time run: the relay's measured per-link delays (τ = 30 ms plus what the graph
    adds), written as a trace file that a scenario's jitter model replays in-process."""
    import subprocess
    import sys

    import numpy as np
    import yaml

    from mixed_coord.bag.trace import delay_trace
    from mixed_coord.core.scenario import load_scenario

    scenario = write_scenario(
        tmp_path / "input.yaml", {"time.steps": 300, "perturbations": [], "communication.tau_s": 0.03}
    )
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--mode", "realtime")
    try:
        assert child.wait(60) == 0, child.describe()
    finally:
        child.close()
    assert_no_node_left(out)
    tr = delay_trace(out / "bag")
    d = np.asarray(tr["delays_s"])
    # real time on a shared machine skips and delays ticks under load: bounds that a loaded run also meets
    assert len(tr["links"]) == 12 and d.size > 12 * 100
    # log times are the recorder's: the relay holds each for 30 ms, but a recorder stalled with the rest logs a
    # sample and its delivery together once the stall ends (a delay near 0; 0.0195 s was the median once with both
    # cores stalled 0.8 s in every 3 s), so the hold shows in the upper part of the distribution
    assert np.percentile(d, 90) >= 0.025 and np.median(d) <= 1.0 and d.min() >= 0.0, (
        d.min(),
        np.median(d),
        np.percentile(d, 90),
    )
    trace = tmp_path / "trace.yaml"
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "bag", "trace", str(out / "bag"), "--out", str(trace)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert np.array_equal(yaml.safe_load(trace.read_text())["delays_s"], tr["delays_s"])
    sc = load_scenario(
        "paper",
        {
            "time.steps": 300,
            "perturbations": [],
            "communication.tau_s": 0.0,
            "communication.jitter": {"kind": "trace", "file": str(trace)},
        },
    )
    lag = sc.channels.realisation.arrival - np.arange(300)
    assert set(np.unique(lag)) <= {int(np.ceil(x / 0.01 - 1e-9)) for x in d}
