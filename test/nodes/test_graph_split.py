"""The split graph: controller_node + plant_node per robot, and controllers driving outside robots.

Lock-step: bit for bit the in-process engine (so robot_node too). Real time: controllers at 100 Hz
driving plants that publish odometry at 50 Hz keep the formation, also with 20 ms of pose latency.
Faults: poses stop -> zero command within two ticks and a diagnostic, poses resume -> tracking resumes,
a NaN pose is refused and counted.
"""

import json
import signal

import numpy as np
import pytest

from graph_util import (
    assert_clean_exit,
    assert_equals_simulate,
    assert_no_node_left,
    graph_nodes,
    read_json,
    run_launch,
    write_scenario,
)
from rosutil import start_python, wait_until

pytestmark = pytest.mark.ros

STEPS = 300
LOCKSTEP = {
    # the paper scenario (types o-u-u-o, complete graph) with a drive-away and a push inside the run
    "paper": {
        "perturbations": [
            {"kind": "drive-away", "robot": 2, "start_step": 100, "stop_step": 150, "twist": [0.5, 0.0, 0.0]},
            {"kind": "push", "robot": 3, "start_step": 80, "stop_step": 140, "velocity_mps": [0.2, -0.1]},
        ]
    },
    # delayed, jittered and lossy links on a ring, consensus coupling, all four robot models with limits
    "uomc-ring-jitter": {
        "robots.types": "u-o-m-c",
        "communication.topology": "ring",
        "coupling.law": "consensus",
        "communication.tau_s": 0.02,
        "communication.jitter": {"kind": "uniform", "max_s": 0.03},
        "communication.loss": {"kind": "bernoulli", "p": 0.1},
        "communication.seed": 3,
        "models.carlike": {"steering_max_rad": 0.7, "v_max_mps": 1.0},
        "models.mecanum": {"wheel_speed_max_radps": 20.0},
        "perturbations": [
            {"kind": "drive-away", "robot": 4, "start_step": 60, "stop_step": 90, "twist": [0.5, 0.0, 0.0]}
        ],
    },
}


@pytest.fixture(scope="module")
def split_runs(ros_env, tmp_path_factory):
    out = {}
    base = int(ros_env["ROS_DOMAIN_ID"])
    for n, (name, over) in enumerate(LOCKSTEP.items()):
        folder = tmp_path_factory.mktemp(name)
        scenario = write_scenario(folder / "input.yaml", {"time.steps": STEPS, **over})
        env = dict(ros_env, ROS_DOMAIN_ID=str(100 + (base - 100 + 37 * (n + 1)) % 101))
        rc, _summary, child = run_launch(folder / "run", env, scenario, "--split", "--timeout", 20, timeout_s=200)
        assert rc == 0, child.describe()
        out[name] = folder / "run"
    return out


@pytest.mark.parametrize("name", list(LOCKSTEP))
def test_split_lockstep_equals_the_in_process_engine(split_runs, name):
    out = split_runs[name]
    assert_equals_simulate(out, compare_received=True)
    nodes = graph_nodes(out)
    assert sorted(n for n in nodes if n.startswith("plant_")) == ["plant_1", "plant_2", "plant_3", "plant_4"]
    assert_clean_exit(out)
    assert_no_node_left(out)
    g = read_json(out / "summary.json")["graph"]["nodes"]
    for i in range(1, 5):
        ctrl, plant = g[f"robot_{i}"]["stats"], _stats(out, f"plant_{i}")
        assert ctrl["node"] == "controller_node" and ctrl["pose_source"] == "plant_state"
        assert ctrl["poses"] == STEPS + 1 and ctrl["lost_ticks"] == 0
        assert plant["commands_accepted"] == STEPS and sum(plant["commands_refused"].values()) == 0


def _stats(out, node):
    for line in (out / "logs" / f"{node}.log").read_text().splitlines():
        if line.startswith("MIXED_COORD_STATS "):
            return json.loads(line.split(" ", 1)[1])
    raise AssertionError(f"{node} printed no stats")


def _in_process_p_form(scenario_path):
    from mixed_coord.commands.run import summary_for
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.engine import simulate

    sc = load_scenario(scenario_path)
    return summary_for(sc, simulate(sc))["p_form"]


@pytest.mark.parametrize("latency_s", [0.0, 0.02])
def test_realtime_controllers_driving_plants_keep_the_formation(graph_env, tmp_path, latency_s):
    """Controllers at 100 Hz (Ts = 0.01 s), plants publishing odometry at 50 Hz (not aligned with the
    ticks; with 20 ms of latency on every pose) keep the formation: every sample of every robot, every
    robot back in the 5 cm band at the end, P_T^form near the in-process run's.

    On a quiet machine P_T^form is within ~1 % of the in-process run (docs/real-robots.md has the
    figures); a loaded machine makes controllers miss ticks (each holds its command through them), which
    costs formation accuracy, so the bound here is 50 %: what it catches is a controller that uses poses
    at the wrong time or in the wrong frame, which moves P_T^form by far more."""
    scenario = write_scenario(
        tmp_path / "in.yaml",
        {
            "time.steps": 2000,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 500, "stop_step": 700, "twist": [0.5, 0.0, 0.0]}
            ],
        },
    )
    rc, summary, child = run_launch(
        tmp_path / "run",
        graph_env,
        scenario,
        "--split",
        "--mode",
        "realtime",
        "--odom-rate",
        50,
        "--pose-latency",
        latency_s,
        timeout_s=200,
    )
    assert rc == 0, child.describe()
    want = _in_process_p_form(tmp_path / "run" / "scenario.yaml")
    got = summary["p_form"]
    assert abs(got - want) <= 0.50 * want, (got, want)
    assert summary["graph"]["complete_samples"] == 2001
    from mixed_coord.sim.result import Result

    r = Result.load(tmp_path / "run" / "result.npz")
    last = np.hypot(r.e[-200:, :, 0], r.e[-200:, :, 1])
    assert np.nanmax(last) < 0.05, np.nanmax(last, axis=0)
    for i in range(1, 5):
        st = _stats(tmp_path / "run", f"plant_{i}")
        assert st["odom_published"] > 0 and sum(st["commands_refused"].values()) == 0


def test_controllers_drive_outside_robots_through_lost_and_bad_poses(graph_env, tmp_path):
    """--plant external in a namespace: a separate rclpy process plays the four robots (odometry out at
    50 Hz best effort, TwistStamped in). Robot 1's poses stop for 1 s: its controller commands zero from its
    first tick past the pose timeout and says so on the fleet's /diagnostics (ERROR), then tracks again as
    soon as poses return (OK). A NaN pose of robot 2 is refused and counted, never used."""
    scenario = write_scenario(tmp_path / "in.yaml", {"time.steps": 1500, "perturbations": []})
    timeout_s = 0.1
    with start_python(
        "nodes/fake_robot.py",
        scenario,
        "/fleet_x",
        60,
        50,
        "--blackout",
        "1:5:6",
        "--nan",
        "2:3",
        env=graph_env,
        name="robots",
    ) as robots:
        assert wait_until(lambda: "READY" in robots.stdout() or robots.proc.poll() is not None, 30), robots.describe()
        rc, summary, child = run_launch(
            tmp_path / "run",
            graph_env,
            scenario,
            "--mode",
            "realtime",
            "--plant",
            "external",
            "--namespace",
            "fleet_x",
            "--pose-timeout",
            timeout_s,
            timeout_s=200,
        )
        assert rc == 0, child.describe()
        robots.proc.send_signal(signal.SIGINT)
        assert wait_until(lambda: robots.proc.poll() is not None, 30)
        lines = [line for line in robots.stdout().splitlines() if line.startswith("{")]
        assert lines, robots.describe()
    seen = json.loads(lines[-1])
    marks, cmds = seen["marks"], seen["commands"]
    g = summary["graph"]["nodes"]
    # the blackout is lost localisation (a loaded machine may delay other poses past the timeout too: each such
    # episode is also lost localisation, counted as such)
    assert g["robot_1"]["stats"]["lost_events"] >= 1 and g["robot_1"]["stats"]["lost_ticks"] > 0
    assert g["robot_2"]["stats"]["poses_refused"]["non-finite"] == 1  # the NaN pose: refused and counted, once
    # judged by the commands' stamps (the controller's ticks), whatever the machine's load delays: every command
    # stamped more than the pose timeout after the last pose before the blackout is zero until poses return
    b0, b1, last_pose = marks["blackout_start_1"], marks["blackout_end_1"], marks["last_pose_1"]
    deadline = last_pose + int(timeout_s * 1e9)
    window = [c for c in cmds[0] if deadline < c[0] < b1]
    assert window and all(c[1:] == [0.0] * 3 for c in window), window[:5]
    # tracking again as soon as poses return (within the pose timeout: a pose delivered late by a loaded machine
    # may miss a tick or two)
    moving = [c[0] for c in cmds[0] if c[0] >= b1 and any(v != 0.0 for v in c[1:])]
    assert moving and moving[0] - b1 <= int(timeout_s * 1e9), (moving[0] - b1) / 1e6
    levels = [(t, lvl) for t, name, lvl, _msg in seen["diagnostics"] if name.startswith("/fleet_x/robot_1/")]
    assert any(lvl == 2 and b0 <= t < b1 for t, lvl in levels), levels  # ERROR while lost
    assert any(lvl == 0 and t >= b1 for t, lvl in levels), levels  # OK once poses return
    assert_no_node_left(tmp_path / "run")
