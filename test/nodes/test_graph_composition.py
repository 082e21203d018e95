"""Composition: K robot nodes per process (``launch --robots-per-process K``) change nothing of a run.

Lock-step runs equal the in-process engine bit for bit for K = 1, K = 2 (five robots: an uneven split
2 + 2 + 1) and K = all, on the paper scenario and on a delayed, jittered, lossy one; a node that fails
inside a shared process (fault injection: ``MIXED_COORD_FAULT``) is named and the others stop cleanly in
lock-step and go on in real time; a killed container's robots are all named; Ctrl-C stops a composed graph.
"""

import os
import re
import signal
import time

import pytest

from graph_util import (
    LOST_MAX,
    assert_equals_simulate,
    assert_no_node_left,
    graph_nodes,
    read_json,
    run_launch,
    start_launch,
    wait_for_log,
    write_scenario,
)
from mixed_coord.core.topics import LOCKSTEP_WINDOW

pytestmark = pytest.mark.ros

STEPS = 300
M = 5
FLEET = {
    "robots.types": "o-u-u-o-u",
    "communication.topology": "ring",
    "reference.formation": {"kind": "grid", "spacing_m": 0.5},
    "robots.initial_offsets_m": [[-0.1, 0.1], [0.1, -0.1], [-0.1, 0.1], [0.1, -0.1], [-0.1, 0.1]],
}
SCENARIOS = {
    # the paper scenario's laws and gains, five robots, a drive-away and a push inside the run
    "paper5": {
        **FLEET,
        "perturbations": [
            {"kind": "drive-away", "robot": 2, "start_step": 100, "stop_step": 150, "twist": [0.5, 0.0, 0.0]},
            {"kind": "push", "robot": 4, "start_step": 80, "stop_step": 140, "velocity_mps": [0.2, -0.1]},
        ],
    },
    # delayed, jittered and lossy links, consensus coupling (seeded channel realisation)
    "paper5-jitter": {
        **FLEET,
        "coupling.law": "consensus",
        "communication.tau_s": 0.02,
        "communication.jitter": {"kind": "uniform", "max_s": 0.03},
        "communication.loss": {"kind": "bernoulli", "p": 0.1},
        "communication.seed": 7,
        "perturbations": [
            {"kind": "drive-away", "robot": 3, "start_step": 60, "stop_step": 120, "twist": [0.5, 0.0, 0.0]}
        ],
    },
}
#: robots per process -> the processes launch starts besides the supervisor and the relay
LAYOUTS = {
    1: {f"robot_{i}": [] for i in range(1, M + 1)},
    2: {"robots_1-2": ["robot_1", "robot_2"], "robots_3-4": ["robot_3", "robot_4"], "robots_5": ["robot_5"]},
    M: {f"robots_1-{M}": [f"robot_{i}" for i in range(1, M + 1)]},
}


@pytest.fixture(scope="module")
def composed_runs(ros_env, tmp_path_factory):
    """(scenario, K) -> output folder of a finished lock-step launch (each in its own ROS domain)."""
    out = {}
    base = int(ros_env["ROS_DOMAIN_ID"])
    n = 0
    for name, over in SCENARIOS.items():
        for k in LAYOUTS:
            n += 1
            folder = tmp_path_factory.mktemp(f"{name}-k{k}")
            scenario = write_scenario(folder / "input.yaml", {"time.steps": STEPS, **over})
            env = dict(ros_env, ROS_DOMAIN_ID=str(100 + (base - 100 + 23 * n) % 101))
            rc, summary, child = run_launch(
                folder / "run", env, scenario, "--timeout", 20, "--robots-per-process", k, timeout_s=180
            )
            assert rc == 0, child.describe()
            out[(name, k)] = folder / "run"
    return out


@pytest.mark.parametrize("k", list(LAYOUTS))
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_composed_lockstep_equals_simulate(composed_runs, name, k):
    out = composed_runs[(name, k)]
    assert_equals_simulate(out)
    assert_no_node_left(out)
    procs = graph_nodes(out)
    assert sorted(procs) == sorted(["supervisor", "delay_relay", *LAYOUTS[k]])
    for proc, members in LAYOUTS[k].items():
        assert procs[proc].get("members", []) == members
        assert procs[proc]["returncode"] == 0 and not procs[proc]["signals"], procs[proc]
    g = read_json(out / "summary.json")["graph"]
    assert g["robots_per_process"] == k
    for i in range(1, M + 1):  # every node's own counters and exit status, whichever process it shared
        node = g["nodes"][f"robot_{i}"]
        assert node["returncode"] == 0 and node["stats"]["robot_id"] == i and node["stats"]["samples"] == STEPS + 1


def test_composed_bags_hold_the_same_messages(composed_runs):
    """K = 1 and K = all record the same messages on every topic (the bag's contents, not only the Result;
    the final link statistics, recorded as far as they arrive within the supervisor's last 0.5 s, aside)."""
    from mixed_coord.bag.reader import open_bag

    def contents(out):
        got = {}
        for msg in open_bag(out / "bag", raw=True):
            if msg.topic.endswith("link_stats"):
                continue
            got.setdefault(msg.topic, []).append(bytes(msg.message))
        return {t: sorted(v) for t, v in got.items()}

    a, b = contents(composed_runs[("paper5-jitter", 1)]), contents(composed_runs[("paper5-jitter", M)])
    assert sorted(a) == sorted(b) and a == b


def _faulty_env(graph_env, node: str, k: int) -> dict:
    return dict(graph_env, MIXED_COORD_FAULT=f"{node}@{k}")


@pytest.mark.parametrize("k", [1, M])
def test_node_failing_in_a_shared_process_is_named_and_the_others_stop(graph_env, tmp_path, k):
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": STEPS, **SCENARIOS["paper5"]})
    out = tmp_path / "run"
    env = _faulty_env(graph_env, "robot_2", 120)
    rc, s, child = run_launch(out, env, scenario, "--timeout", 3, "--robots-per-process", k, timeout_s=120)
    assert rc == 1, child.describe()
    g = s["graph"]
    assert g["status"] == "failed" and g["missing_nodes"] == ["robot_2"], g
    # it fails measuring sample 120, right after sending its records up to 119, which its writer, destroyed
    # with it, may or may not have delivered; it measured 120 once /clock had reached 120 - LOCKSTEP_WINDOW,
    # so the supervisor had every record before that and stops at the first record of robot_2 it lacks
    stopped = re.search(r"lock-step run stopped at sample (\d+) ", g["message"])
    assert stopped and 120 - LOCKSTEP_WINDOW <= int(stopped.group(1)) <= 120, g["message"]
    assert "robot_2 stopped answering" in g["message"]
    assert g["died"] == {"robot_2": 1} and "robot_2 (pid" in g["message"], g
    log = (out / "logs" / f"{g['nodes']['robot_2']['process']}.log").read_text()
    assert "node robot_2 failed" in log and "fault injected into robot_2 at sample 120" in log
    # the others were stopped cleanly: each ended by itself on the supervisor's end of run
    for i in (1, 3, 4, 5):
        assert g["nodes"][f"robot_{i}"]["returncode"] == 0, g["nodes"][f"robot_{i}"]
    assert g["nodes"]["delay_relay"]["returncode"] == 0
    assert all(not p["signals"] for p in graph_nodes(out).values()), graph_nodes(out)
    assert_no_node_left(out)


def test_killed_container_names_every_robot_in_it(graph_env, tmp_path):
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": 3000, **FLEET, "perturbations": []})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--timeout", 3, "--robots-per-process", 2)
    try:
        assert wait_for_log(out, "supervisor", "running 3000 steps", 90), child.describe()
        time.sleep(0.5)
        os.kill(graph_nodes(out)["robots_3-4"]["pid"], signal.SIGKILL)
        rc = child.wait(60)
    finally:
        child.close()
    assert rc == 1, child.describe()
    g = read_json(out / "summary.json")["graph"]
    # the supervisor names the robots the failed sample lacks (one that had finished it before the kill is
    # not); the launcher names both nodes of the killed process
    assert g["status"] == "failed" and g["missing_nodes"] and set(g["missing_nodes"]) <= {"robot_3", "robot_4"}, g
    assert g["died"] == {"robot_3": -signal.SIGKILL, "robot_4": -signal.SIGKILL}, g
    assert "robot_3 (pid" in g["message"] and "robot_4 (pid" in g["message"]
    assert_no_node_left(out)


@pytest.mark.parametrize("k", [1, 2, M])
def test_ctrl_c_stops_a_composed_graph(graph_env, tmp_path, k):
    from mixed_coord.bag.reader import open_bag

    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": 3000, **FLEET, "perturbations": []})
    out = tmp_path / "run"
    child = start_launch(out, graph_env, scenario, "--robots-per-process", k)
    try:
        assert wait_for_log(out, "supervisor", "running 3000 steps", 90), child.describe()
        time.sleep(0.5)
        os.kill(child.pid, signal.SIGINT)
        rc = child.wait(30)
    finally:
        child.close()
    assert rc == 130, child.describe()
    assert_no_node_left(out)
    assert all(n["returncode"] is not None for n in graph_nodes(out).values())
    assert sum(1 for _ in open_bag(out / "bag", topics=["/clock"])) > 1


@pytest.mark.parametrize("k", [1, M])
def test_realtime_node_failing_in_a_shared_process_leaves_the_others_running(graph_env, tmp_path, k):
    steps, fault_at = 600, 150
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": steps, **FLEET, "perturbations": []})
    out = tmp_path / "run"
    env = _faulty_env(graph_env, "robot_2", fault_at)
    rc, s, child = run_launch(out, env, scenario, "--mode", "realtime", "--robots-per-process", k, timeout_s=180)
    assert rc == 3, child.describe()  # incomplete: robot 2 is missing from its failure on
    g = s["graph"]
    assert list(g["gaps"]) == ["2"], g["gaps"]  # the others kept ticking: not one of their samples is missing
    ((a, b),) = g["gaps"]["2"]
    # from the sample it failed at, or up to LOST_MAX earlier: records its writer had not delivered go down with it
    assert fault_at - LOST_MAX <= a <= fault_at and b == steps, g["gaps"]
    assert g["died"] == {"robot_2": 1}, g
    for i in (1, 3, 4, 5):
        assert g["nodes"][f"robot_{i}"]["returncode"] == 0 and g["nodes"][f"robot_{i}"]["stats"]["samples"] == steps + 1
    assert_no_node_left(out)


def test_composed_split_graph_equals_simulate(graph_env, tmp_path):
    """--split with K = 2: each robot's controller and plant share a container (a plant before the
    controller it drives), and the lock-step run still equals the in-process engine bit for bit."""
    scenario = write_scenario(tmp_path / "input.yaml", {"time.steps": STEPS, **SCENARIOS["paper5"]})
    out = tmp_path / "run"
    rc, s, child = run_launch(out, graph_env, scenario, "--split", "--robots-per-process", 2, timeout_s=180)
    assert rc == 0, child.describe()
    assert_equals_simulate(out)
    procs = graph_nodes(out)
    assert procs["robots_5"]["members"] == ["plant_5", "robot_5"]
    assert procs["robots_1-2"]["members"] == ["plant_1", "robot_1", "plant_2", "robot_2"]
    g = s["graph"]
    for i in range(1, M + 1):
        assert g["nodes"][f"plant_{i}"]["stats"]["commands_accepted"] == STEPS
        assert g["nodes"][f"robot_{i}"]["stats"]["pose_source"] == "plant_state"
    assert_no_node_left(out)
