"""The split graph: controller_node + plant_node per robot, and controllers driving outside robots.

Lock-step: bit for bit the in-process engine (so robot_node too). Real time: controllers at 100 Hz
driving plants that publish odometry at 50 Hz keep the formation, also with 20 ms of pose latency.
Faults: poses stop -> zero command within two ticks and a diagnostic, poses resume -> tracking resumes,
a NaN pose is refused and counted.
"""

import json

import numpy as np
import pytest

from graph_util import (
    assert_clean_exit,
    assert_equals_simulate,
    assert_no_node_left,
    graph_nodes,
    read_json,
    run_launch,
    stop_for_report,
    wait_ready,
    write_scenario,
)
from rosutil import start_python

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


def _zoh(q, twist, h):
    """Poses (n, 3) after holding the body twists (n, 3) for h (n,) seconds, integrated in closed form (the
    test's own: the body displacement of a constant twist, rotated into the world)."""
    u, s, r = twist.T
    rh = r * h
    small = np.abs(r) < 1e-12
    r_ = np.where(small, 1.0, r)
    sin_over = np.where(small, h, np.sin(rh) / r_)  # ∫ cos(r t) dt over [0, h]
    vers_over = np.where(small, 0.0, 2.0 * np.sin(rh / 2) ** 2 / r_)  # ∫ sin(r t) dt
    bx, by = u * sin_over - s * vers_over, u * vers_over + s * sin_over
    c, sn = np.cos(q[:, 2]), np.sin(q[:, 2])
    return np.stack([q[:, 0] + c * bx - sn * by, q[:, 1] + sn * bx + c * by, q[:, 2] + rh], axis=1)


def _pose_residuals(q, tick_ns, states, timeout_s, window_ns=5_000_000_000, extrapolate=True):
    """For each pose q[k] (x, y, θ) a controller recorded at its tick ``tick_ns[k]`` (the plants' clock): the
    distance from the nearest pose it may have computed from the plant's exact states ``states`` (a list of
    [stamp_ns, x, y, θ, held twist]): a state stamped s <= t_k (the newest it had received, whichever that
    was), extrapolated over t_k - s under its held twist where 0 < t_k - s <= timeout_s, taken as it is where
    older (lost localisation). NaN where no state lies in the window before the tick. (T,)"""
    states = sorted(states, key=lambda row: row[0])
    stamps = np.array([row[0] for row in states], dtype=np.int64)  # ns since 1970 need all 64 bits
    values = np.array([row[1:] for row in states], dtype=float)
    out = np.full(len(q), np.nan)
    for k, (pose, t) in enumerate(zip(q, tick_ns)):
        lo, hi = np.searchsorted(stamps, t - window_ns), np.searchsorted(stamps, t, side="right")
        if lo == hi:
            continue
        age = (int(t) - stamps[lo:hi]) / 1e9
        near = values[lo:hi, :3].copy()
        ext = extrapolate & (age > 0) & (age <= timeout_s)
        near[ext] = _zoh(near[ext], values[lo:hi][ext, 3:6], age[ext])
        dth = np.remainder(pose[2] - near[:, 2] + np.pi, 2 * np.pi) - np.pi
        out[k] = np.sqrt((pose[0] - near[:, 0]) ** 2 + (pose[1] - near[:, 1]) ** 2 + dth**2).min()
    return out


@pytest.mark.parametrize("latency_s", [0.0, 0.02])
def test_realtime_controllers_driving_plants_keep_the_formation(graph_env, tmp_path, latency_s):
    """Controllers at 100 Hz (Ts = 0.01 s), plants publishing odometry at 50 Hz (not aligned with the
    ticks; with 20 ms of latency on every pose) keep the formation, judged by what does not depend on how the
    machine schedules the processes:

    - every pose a controller used is its plant's exact state (recorded by an outside subscriber of
      plant_state) extrapolated to the controller's tick under the twist the plant held, to 1e-12: the
      right time (the ticks on the plants' clock from sample 0's as the controller reports it, which is the
      supervisor's announced start), the right frame, the right extrapolation; shifting the ticks by half a
      sample, or not extrapolating, misses by far more;
    - every sample of every robot is in the record, and after the drive-away (1 m) the whole fleet is back
      within 10 cm for ten samples running at least (a quiet machine keeps it inside 5 cm for the last ~6 s; one
      that stalls both cores 0.8 s in every 3 s got inside 5 cm for 30 samples and more between the stalls, and
      with the other half of the suite beside it to 5.2 cm at best).

    P_T^form itself is not bounded here: on a quiet machine it is within ~1 % of the in-process run
    (docs/real-robots.md), but a machine that stalls the processes (other loads, a shared VM's steal) lets
    every robot drive its held command through the stall, which costs formation accuracy as it would on real
    robots (+59 % once on a loaded CI machine, +89 % with both cores taken 0.8 s in every 3 s)."""
    from mixed_coord.sim.result import Result

    steps, ts_ns, timeout_s = 2000, 10_000_000, 0.5
    scenario = write_scenario(
        tmp_path / "in.yaml",
        {
            "time.steps": steps,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 500, "stop_step": 700, "twist": [0.5, 0.0, 0.0]}
            ],
        },
    )
    with start_python("nodes/state_recorder.py", 300, 4, env=graph_env, name="states") as rec:
        wait_ready(rec)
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
            "--pose-timeout",
            timeout_s,
            "--start-delay",
            3,
            timeout_s=200,
        )
        assert rc == 0, child.describe()
        report = stop_for_report(rec)
    states = {int(i): v for i, v in json.loads(report).items()}
    assert summary["graph"]["complete_samples"] == steps + 1
    want = _in_process_p_form(tmp_path / "run" / "scenario.yaml")
    print(f"P_T^form {summary['p_form']:.6g} m, in process {want:.6g} m ({summary['p_form'] / want - 1:+.1%})")

    r = Result.load(tmp_path / "run" / "result.npz")
    start = read_json(tmp_path / "run" / "graph_start.json")["start_time_system_ns"]
    g = summary["graph"]["nodes"]
    for i in range(1, 5):
        tick0 = g[f"robot_{i}"]["stats"]["tick0_ros_ns"]
        assert abs(tick0 - start) < 1_000_000, (i, tick0 - start)  # one machine: the announced start, to rounding
        ticks = tick0 + np.arange(steps + 1, dtype=np.int64) * ts_ns
        q = r.q[:, i - 1]
        res = _pose_residuals(q, ticks, states[i], timeout_s)
        # the recorder matched the plant before sample 0 (the start is 3 s after the launch), or on a loaded
        # machine soon after: from a second past its first state on, whatever the controller used, it has it
        first = min(row[0] for row in states[i])
        checked = np.flatnonzero(ticks >= first + 1_000_000_000)
        assert len(checked) and checked[0] < 300 and np.isfinite(res[checked]).all(), (i, checked[:1])
        assert res[checked].max() < 1e-12, (i, res[checked].max(), int(checked[np.argmax(res[checked])]))
        # the check resolves the time and the extrapolation: half a sample off, or the states unextrapolated,
        # and most poses are micrometres off at least
        shifted = _pose_residuals(q[checked], ticks[checked] + ts_ns // 2, states[i], timeout_s)
        held = _pose_residuals(q[checked], ticks[checked], states[i], timeout_s, extrapolate=False)
        assert np.nanmedian(shifted) > 1e-6 and np.median(held) > 1e-6, (i, np.nanmedian(shifted), np.median(held))

    err = np.nanmax(np.hypot(r.e[:, :, 0], r.e[:, :, 1]), axis=1)  # the fleet's largest position error
    inside = np.concatenate([[0], (err[700:] < 0.1).astype(int), [0]])
    edges = np.flatnonzero(np.diff(inside))
    assert (edges[1::2] - edges[::2]).max(initial=0) >= 10, err[700:].min()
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
        wait_ready(robots)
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
            "--start-delay",
            3,
            timeout_s=200,
        )
        assert rc == 0, child.describe()
        report = stop_for_report(robots)
    seen = json.loads(report)
    marks, cmds = seen["marks"], seen["commands"]
    g = summary["graph"]["nodes"]
    # the blackout is lost localisation (a loaded machine may delay other poses past the timeout too: each such
    # episode is also lost localisation, counted as such)
    assert g["robot_1"]["stats"]["lost_events"] >= 1 and g["robot_1"]["stats"]["lost_ticks"] > 0
    assert g["robot_2"]["stats"]["poses_refused"]["non-finite"] == 1  # the NaN pose: refused and counted, once
    # judged by the commands' stamps (the controller's ticks), whatever the machine's load delays: every command
    # stamped more than the pose timeout after the last pose before the blackout is zero until poses return
    b1, last_pose = marks["blackout_end_1"], marks["last_pose_1"]
    deadline = last_pose + int(timeout_s * 1e9)
    window = [c for c in cmds[0] if deadline < c[0] < b1]
    assert window and all(c[1:] == [0.0] * 3 for c in window), window[:5]
    # tracking again as soon as poses return: on a quiet machine at the next tick or two (a pose delivered late
    # may miss one); 1 s bounds a loaded one, whose stalls delay the next tick that runs
    moving = [c[0] for c in cmds[0] if c[0] >= b1 and any(v != 0.0 for v in c[1:])]
    assert moving and moving[0] - b1 <= 1_000_000_000, (moving[0] - b1) / 1e6
    levels = [(t, lvl) for t, name, lvl, _msg in seen["diagnostics"] if name.startswith("/fleet_x/robot_1/")]
    # ERROR while lost: the last word before the first tick that tracked again (declared in the blackout, or
    # before it where a stalled machine had already let the poses age past the timeout and the loss ran on)
    said = [lvl for t, lvl in sorted(levels) if t < moving[0]]
    assert said and said[-1] == 2, levels
    assert any(lvl == 0 and t >= b1 for t, lvl in levels), levels  # OK once poses return
    assert_no_node_left(tmp_path / "run")
