"""Faults in lock-step: injected garbage changes nothing; a dead node is named within the timeout; Ctrl-C.

Every launch runs in its own ROS domain; after each, every node pid the
orchestrator started must be gone.
"""

import os
import signal
import time

import numpy as np
import pytest

from graph_util import (
    assert_equals_simulate,
    assert_no_node_left,
    graph_nodes,
    read_json,
    run_launch,
    start_launch,
    wait_for_log,
    write_scenario,
)
from rosutil import start_python, wait_until

pytestmark = pytest.mark.ros

STEP_TIMEOUT_S = 3


def test_malformed_and_foreign_deliveries_are_counted_and_change_nothing(graph_env, tmp_path):
    # robot 1's only neighbour is robot 2, a unicycle (what injector.py assumes)
    # ~3000 samples (several seconds at the graph's speed): the injector's writer must be matched with
    # robot 1's reader for a good part of the run, and the graph waits for its own nodes only
    steps = 3000
    scenario = write_scenario(
        tmp_path / "input.yaml",
        {
            "time.steps": steps,
            "robots.types": "o-u-u-o",
            "communication.topology": "path",
            "communication.tau_s": 0.01,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 200, "stop_step": 260, "twist": [0.5, 0.0, 0.0]}
            ],
        },
    )
    with start_python("nodes/injector.py", 120, env=graph_env, name="injector") as inj:
        assert wait_until(lambda: "READY" in inj.stdout() or inj.proc.poll() is not None, 30), inj.describe()
        rc, summary, child = run_launch(tmp_path / "run", graph_env, scenario, timeout_s=150)
        inj.stop()
        assert rc == 0, child.describe() + inj.describe()
    out = tmp_path / "run"
    # the recorded neighbour_errors include the injected messages (the bag records the wire), so the
    # held-value history rebuilt from the bag is not compared here; everything the robots did is
    assert_equals_simulate(out, compare_received=False)
    st = summary["graph"]["nodes"]["robot_1"]["stats"]
    reasons = st["rejected_reasons"]
    assert all(reasons[r] > 0 for r in ("non-finite", "frame", "foreign", "future")), st
    assert st["rejected"] == sum(reasons.values())
    assert st["dropped"] > 0, st  # the duplicates
    # robot 1 still accepted exactly one delivery per sample from robot 2 (d = 1: samples 0..N-2)
    assert st["delivered_by_sender"] == {"2": steps - 1}, st
    for i in (2, 3, 4):
        other = summary["graph"]["nodes"][f"robot_{i}"]["stats"]
        assert other["rejected"] == 0 and other["dropped"] == 0, other
    assert_no_node_left(out)


def _kill_during_lockstep(graph_env, tmp_path, victim):
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": 3000, "perturbations": []})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--timeout", STEP_TIMEOUT_S)
    try:
        assert wait_for_log(out, "supervisor", "running 3000 steps", 60), child.describe()
        time.sleep(0.5)
        pid = graph_nodes(out)[victim]["pid"]
        os.kill(pid, signal.SIGKILL)
        t_kill = time.monotonic()
        rc = child.wait(STEP_TIMEOUT_S + 40)
        elapsed = time.monotonic() - t_kill
    finally:
        child.close()
    assert rc == 1, child.describe()
    # named within the timeout, plus stopping the others (bounded waits of a few seconds)
    assert elapsed < STEP_TIMEOUT_S + 15, elapsed
    s = read_json(out / "summary.json")
    g = s["graph"]
    assert g["status"] == "failed" and g["missing_nodes"] == [victim], g
    assert f"{victim} stopped answering" in g["message"]
    assert g["died"] == {victim: -signal.SIGKILL} and "was killed by SIGKILL" in g["message"]  # the launcher saw it
    assert s["status"] == "failed"
    assert_no_node_left(out)
    return out, g


def _check_partial_bag(out):
    """What was recorded before the failure is readable and equals the reference engine's prefix."""
    from mixed_coord.bag.convert import bag_to_result
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.engine import simulate

    sc = load_scenario(out / "scenario.yaml")
    got = bag_to_result(out / "bag", sc)
    T = got.q.shape[0]
    assert 2 < T < sc.steps + 1
    ref = simulate(sc)
    full = T - 1  # the last recorded sample may be partial
    np.testing.assert_array_equal(got.q[:full, :, :2], ref.q[:full, :, :2])
    np.testing.assert_array_equal(got.e[:full], ref.e[:full])


def test_killed_robot_is_named_and_run_fails(graph_env, tmp_path):
    out, g = _kill_during_lockstep(graph_env, tmp_path, "robot_2")
    # killed between samples: no error of the next one; killed inside one: it never finished it
    assert "from robot_2" in g["message"] or "robot_2 did not finish sample" in g["message"], g
    _check_partial_bag(out)


def test_killed_relay_is_named_and_run_fails(graph_env, tmp_path):
    out, g = _kill_during_lockstep(graph_env, tmp_path, "delay_relay")
    assert "delay_relay delivered nothing" in g["message"]
    _check_partial_bag(out)


def test_ctrl_c_stops_every_node(graph_env, tmp_path):
    from mixed_coord.bag.reader import open_bag

    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": 3000, "perturbations": []})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario)
    try:
        assert wait_for_log(out, "supervisor", "running 3000 steps", 60), child.describe()
        time.sleep(0.5)
        os.kill(child.pid, signal.SIGINT)
        rc = child.wait(30)
    finally:
        child.close()
    assert rc == 130, child.describe()
    assert_no_node_left(out)
    nodes = graph_nodes(out)
    assert all(n["returncode"] is not None for n in nodes.values())
    # the supervisor closed its bag on the way out
    assert sum(1 for _ in open_bag(out / "bag", topics=["/clock"])) > 1


def test_divergence_stops_where_the_reference_engine_stops(graph_env, tmp_path):
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.engine import simulate
    from mixed_coord.sim.result import Result

    scenario = write_scenario(
        tmp_path / "input.yaml",
        {
            "time.steps": 300,
            "safety.max_error_m": 0.3,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 50, "stop_step": 200, "twist": [0.5, 0.0, 0.0]}
            ],
        },
    )
    out = tmp_path / "run"
    rc, summary, child = run_launch(out, graph_env, scenario, timeout_s=120)
    assert rc == 1, child.describe()
    ref = simulate(load_scenario(out / "scenario.yaml"))
    assert ref.meta["status"] == "diverged" and "robot 2 diverged" in ref.meta["message"]
    g = summary["graph"]
    assert g["status"] == "diverged" and g["message"] == ref.meta["message"], g
    got = Result.load(out / "result.npz")
    assert got.meta["status"] == "diverged" and summary["status"] == "diverged"
    T = ref.q.shape[0]
    assert got.q.shape[0] == T and got.twists.shape[0] >= T - 1
    np.testing.assert_array_equal(got.q[: T - 1, :, :2], ref.q[: T - 1, :, :2])
    np.testing.assert_array_equal(got.q[T - 1, :2, :2], ref.q[T - 1, :2, :2])  # robots 1..2 were measured
    np.testing.assert_array_equal(got.twists[: T - 1], ref.twists)
    assert_no_node_left(out)
