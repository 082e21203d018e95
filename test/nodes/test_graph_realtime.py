"""Real-time mode: the run completes through a killed robot or relay, records the gap, and the node rejoins.

Sample k starts at ``start_time_ns + k Ts`` on CLOCK_MONOTONIC, which this
test process shares with the nodes, so it kills and restarts nodes at chosen
samples. The restarted node is started here, with the orchestrator's own
command line from graph.json, and stopped here by its pid.
"""

import json
import os
import signal
import time

import pytest

from graph_util import (assert_no_node_left, graph_nodes, read_json, start_launch, write_scenario)
from rosutil import ChildProcess, wait_until

pytestmark = pytest.mark.ros

STEPS = 700
KILL_AT, RESTART_AT = 150, 250
START_DELAY_S = 4.0


def _wait_sample(start_ns: int, k: int, ts_s: float = 0.01) -> None:
    delay = (start_ns + int(k * ts_s * 1e9) - time.monotonic_ns()) / 1e9
    if delay > 0:
        time.sleep(delay)


def _kill_and_restart(graph_env, tmp_path, victim, *launch_args):
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": STEPS, "perturbations": []})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--mode", "realtime", "--start-delay", START_DELAY_S,
                         *launch_args)
    restarted = None
    try:
        assert wait_until(lambda: victim in graph_nodes(out), 20), child.describe()
        doc = read_json(out / "graph.json")
        start_ns, node = doc["start_time_ns"], graph_nodes(out)[victim]
        _wait_sample(start_ns, KILL_AT)
        os.kill(node["pid"], signal.SIGKILL)  # the hard way: no chance to say goodbye
        _wait_sample(start_ns, RESTART_AT)
        restarted = ChildProcess(node["argv"], env=graph_env, name=f"restarted {victim}")
        rc = child.wait(START_DELAY_S + STEPS * 0.01 + 60)
        assert rc == 0, child.describe()
        # the restarted node leaves by itself once the supervisor announces the end
        assert restarted.wait(40) == 0, restarted.describe()
        stats = next(json.loads(line.split(" ", 1)[1]) for line in restarted.stdout().splitlines()
                     if line.startswith("MIXED_COORD_STATS "))
    finally:
        if restarted is not None:
            restarted.close()
        child.close()
    assert_no_node_left(out)
    s = read_json(out / "summary.json")
    assert s["graph"]["status"] == "completed", s["graph"]
    assert s["graph"]["died"] == {victim: -signal.SIGKILL}
    return out, s, stats


def _present_share(ranges, a: int, b: int) -> float:
    """The share of samples a..b that are not inside one of the gap ranges."""
    missing = sum(max(0, min(b, hi) - max(a, lo) + 1) for lo, hi in ranges)
    return 1.0 - missing / (b - a + 1)


def test_killed_robot_leaves_a_gap_and_rejoins(graph_env, tmp_path):
    out, s, stats = _kill_and_restart(graph_env, tmp_path, "robot_2", "--stale-after", "0.2")
    gaps = s["graph"]["gaps"]
    assert "2" in gaps, gaps
    a, b = max(gaps["2"], key=lambda r: r[1] - r[0])
    # robot 2 is missing from about the kill to a while after the restart (a Python start-up, then
    # discovery: what it publishes before the supervisor has matched it is lost)
    assert KILL_AT - 5 <= a <= KILL_AT + 15 and RESTART_AT <= b <= RESTART_AT + 300, gaps["2"]
    for other in ("1", "3", "4"):  # the others went on (a loaded machine may drop a few samples)
        assert _present_share(gaps.get(other, []), KILL_AT, STEPS) > 0.8, gaps
    # it rejoined at the sample it found when it came up, from its reference pose, and ran to the end;
    # what it published before discovery had matched it with the supervisor is lost (volatile QoS)
    assert RESTART_AT < stats["joined_at"] <= b + 1 and stats["samples"] == STEPS + 1, (stats, gaps["2"])
    assert s["status"] == "incomplete"  # the Result has the gap as NaN


def test_killed_relay_cuts_deliveries_until_it_returns(graph_env, tmp_path):
    from mixed_coord.bag.reader import open_bag

    out, s, stats = _kill_and_restart(graph_env, tmp_path, "delay_relay")
    gaps = s["graph"]["gaps"]
    for robot in ("1", "2", "3", "4"):  # the robots kept running without deliveries
        assert _present_share(gaps.get(robot, []), KILL_AT, STEPS) > 0.8, gaps
    assert stats["published"] > 0, json.dumps(stats)
    ks = sorted({int(b.message.sample_index) for b in open_bag(out / "bag", topics=["/robot_1/neighbour_errors"])})
    during = [k for k in ks if KILL_AT + 15 < k < RESTART_AT]
    assert not during, f"deliveries while the relay was dead: {during}"
    assert any(k < KILL_AT for k in ks), f"no deliveries before the kill: {ks[:5]}..{ks[-5:]}"
    assert any(k > RESTART_AT + 60 for k in ks), f"no deliveries after the restart (last {ks[-5:]}); {stats}"


def test_realtime_delays_saved_as_a_trace_and_replayed(graph_env, tmp_path):
    """`bag trace` of a real-time run: the relay's measured per-link delays (τ = 30 ms plus what the graph
    adds), written as a trace file that a scenario's jitter model replays in-process."""
    import subprocess
    import sys

    import numpy as np
    import yaml

    from mixed_coord.bag.trace import delay_trace
    from mixed_coord.core.scenario import load_scenario

    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": 300, "perturbations": [],
                                                        "communication.tau_s": 0.03})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--mode", "realtime", "--start-delay", 3.0)
    try:
        assert child.wait(60) == 0, child.describe()
    finally:
        child.close()
    assert_no_node_left(out)
    tr = delay_trace(out / "bag")
    d = np.asarray(tr["delays_s"])
    # real time on a shared machine skips and delays ticks under load: bounds that a loaded run also meets
    assert len(tr["links"]) == 12 and d.size > 12 * 100
    # log times are the recorder's (a sender's sample may reach it late); the relay holds each for 30 ms
    assert 0.025 <= np.median(d) <= 1.0 and d.min() >= 0.0, (d.min(), np.median(d))
    trace = tmp_path / "trace.yaml"
    p = subprocess.run([sys.executable, "-m", "mixed_coord.cli", "bag", "trace", str(out / "bag"), "--out",
                        str(trace)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert np.array_equal(yaml.safe_load(trace.read_text())["delays_s"], tr["delays_s"])
    sc = load_scenario("paper", {"time.steps": 300, "perturbations": [], "communication.tau_s": 0.0,
                                 "communication.jitter": {"kind": "trace", "file": str(trace)}})
    lag = sc.channels.realisation.arrival - np.arange(300)
    assert set(np.unique(lag)) <= {int(np.ceil(x / 0.01 - 1e-9)) for x in d}
