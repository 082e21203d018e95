"""Fleets in namespaces, and the nodes' ROS parameters (from a file, at run time, refused with a reason)."""

import json
import subprocess
import sys

import pytest

from graph_util import assert_equals_simulate, graph_nodes, read_json, start_launch, write_scenario
from rosutil import start_python, wait_until

pytestmark = pytest.mark.ros


def test_two_fleets_share_a_domain_without_seeing_each_other(graph_env, tmp_path):
    """Two lock-step fleets at once on one ROS domain, in namespaces fleet_a and fleet_b, with different
    scenarios: each equals its own in-process run bit for bit and no robot or relay saw a foreign message;
    an outside subscriber finds fleet_a's topics under /fleet_a."""
    a = write_scenario(tmp_path / "a.yaml", {"time.steps": 1500, "robots.types": "u-o-o-u", "perturbations": []})
    b = write_scenario(
        tmp_path / "b.yaml",
        {
            "time.steps": 1500,
            "robots.types": "o-u-u-o",
            "communication.topology": "ring",
            "communication.tau_s": 0.02,
            "perturbations": [],
        },
    )
    topics = {
        "/fleet_a/robot_1/odom": "nav_msgs/msg/Odometry",
        "/fleet_a/formation/metrics": "mixed_coord_msgs/msg/FormationMetrics",
        "/fleet_b/robot_2/tracking_error": "mixed_coord_msgs/msg/TrackingError",
        "/fleet_b/clock": "rosgraph_msgs/msg/Clock",
    }
    spec = [f"{t}={ty}" for t, ty in topics.items()]
    with start_python("nodes/topic_listener.py", 120, *spec, env=graph_env, name="listener") as listener:
        assert wait_until(lambda: "READY" in listener.stdout() or listener.proc.poll() is not None, 30), (
            listener.describe()
        )
        la = start_launch(tmp_path / "run_a", graph_env, a, "--namespace", "fleet_a", "--timeout", 30, name="a")
        lb = start_launch(tmp_path / "run_b", graph_env, b, "--namespace", "fleet_b", "--timeout", 30, name="b")
        try:
            rc_a, rc_b = la.wait(200), lb.wait(200)
        finally:
            la.close()
            lb.close()
        assert rc_a == 0, la.describe()
        assert rc_b == 0, lb.describe()
        assert listener.wait(timeout_s=30) == 0, listener.describe()
        got = {json.loads(line)["topic"] for line in listener.stdout().splitlines() if line.startswith("{")}
    assert got == set(topics)
    for run in ("run_a", "run_b"):
        assert_equals_simulate(tmp_path / run)
        g = read_json(tmp_path / run / "summary.json")["graph"]
        for i in range(1, 5):
            st = g["nodes"][f"robot_{i}"]["stats"]
            assert st["rejected"] == 0 and not st["rejected_reasons"] or set(st["rejected_reasons"].values()) == {0}
        assert sum(g["nodes"]["delay_relay"]["stats"]["rejected_by_sender"].values()) == 0
    argv = graph_nodes(tmp_path / "run_a")["robot_2"]["argv"]
    assert "__ns:=/fleet_a/robot_2" in argv


def test_parameters_from_a_file_change_at_run_time_and_bad_values_are_refused(graph_env, tmp_path):
    """A real-time fleet started with --params-file: an outside client reads the file's values, a valid
    change of a gain is taken, an invalid one and a change of a read-only parameter are refused with a
    reason, and the run completes."""
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    stale_after_s: 0.25\n"
        "/fleet_p/robot_1/robot_1:\n  ros__parameters:\n    gains:\n      k_x: 0.7\n"
    )
    sc = write_scenario(tmp_path / "in.yaml", {"time.steps": 2500, "perturbations": []})
    child = start_launch(
        tmp_path / "run",
        graph_env,
        sc,
        "--mode",
        "realtime",
        "--namespace",
        "fleet_p",
        "--params-file",
        params,
        "--timeout",
        30,
    )
    try:
        assert wait_until(
            lambda: (tmp_path / "run" / "graph_start.json").exists() or child.child.proc.poll() is not None, 90
        ), child.describe()
        node = "/fleet_p/robot_1/robot_1"
        p = subprocess.run(
            [
                sys.executable,
                "test/nodes/param_client.py",
                node,
                "40",
                "get:gains.k_x",
                "get:stale_after_s",
                "set:gains.k_x=-1.0",
                "set:gains.k_x=0.5",
                "get:gains.k_x",
                "set:robot_id=3",
                "get:gains.k_y",
            ],
            env=graph_env,
            capture_output=True,
            text=True,
            timeout=90,
        )
        assert p.returncode == 0, p.stdout + p.stderr
        out = [json.loads(line) for line in p.stdout.splitlines() if line.startswith("{")]
        by = {o["action"]: o for o in out}
        assert by["get:gains.k_x"]["value"] in (0.7, 0.5)  # the file's value (read before the change)
        assert out[0]["value"] == 0.7 and by["get:stale_after_s"]["value"] == 0.25
        bad = by["set:gains.k_x=-1.0"]
        assert not bad["successful"] and "out of range" in bad["reason"], bad
        assert by["set:gains.k_x=0.5"]["successful"] and out[4]["value"] == 0.5
        ro = by["set:robot_id=3"]
        assert not ro["successful"] and "read-only" in ro["reason"]
        assert by["get:gains.k_y"]["value"] == 1.0  # robot 1 is an omni robot: gains.omni.k_y
        rc = child.wait(150)
    finally:
        child.close()
    assert rc == 0, child.describe()


@pytest.mark.parametrize(
    "param,text",
    [
        ("gains.k_x:=-1.0", "gains.k_x"),
        ("robot_id:=9", "robot_id: invalid value 9; must be a robot of the scenario, 1..4"),
        ("viz_every:=-2", "viz_every"),
    ],
)
def test_a_bad_node_parameter_is_one_line_and_exit_2(ros_env, tmp_path, param, text):
    sc = write_scenario(tmp_path / "in.yaml", {"time.steps": 10, "perturbations": []})
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "mixed_coord.nodes.robot_node",
            "--ros-args",
            "-p",
            f"scenario:={sc}",
            "-p",
            "robot_id:=1",
            "-p",
            param,
        ],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    err = [line for line in p.stderr.splitlines() if line.strip()]
    assert p.returncode == 2, p.stderr
    assert len(err) == 1 and err[0].startswith("error: ") and text in err[0], p.stderr
    assert "Traceback" not in p.stderr
