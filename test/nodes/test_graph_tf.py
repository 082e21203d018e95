"""Controllers whose poses come from tf: `launch --plant external --pose-source tf` driving outside robots.

A separate rclpy process (tf_robot.py) plays the robots: each integrates the cmd_vel it receives, and
publishes ``map -> <prefix>robot_<i>/odom`` on /tf_static (a localiser's offset, 0.5 to 1.7 rad and up to
0.8 m) and ``odom -> base_link`` on /tf at 50 Hz; controllers at 50 Hz. Independent references: the robots'
own ground truth in ``map`` (every pose a controller recorded lies on it: the composed and interpolated
transform, to rounding), the scenario's reference at the robots' CLOCK_MONOTONIC stamps (they track), the
blackout's and the NaN's instants as the robots saw them, and the transforms on /tf as the robots saw them
(no echo of a base_link from the graph; its reference frames still come).
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from graph_util import assert_no_node_left, read_json, run_launch, stop_for_report, wait_ready, write_scenario
from rosutil import start_python
from tf_robot import offset

pytestmark = pytest.mark.ros

TF_HZ, TS, POSE_TIMEOUT_S = 50, 0.02, 0.5


#: the robot's poses a sample's pose may come from: up to this long before its tick (a pose is used until it
#: is pose_timeout_s old, and held through the 1.5 s blackout) and after it (the later pose of an interpolation:
#: the first one kept after the controller was stalled, its reader's keep-last 100, tf2's depth, overtaken)
BEFORE_NS = AFTER_NS = 5_000_000_000


def _track_residuals(q, q_mono, truth, truth_mono):
    """Distance of each pose q (T, 3), taken at CLOCK_MONOTONIC ``q_mono`` (T,), from the robot's ground truth
    (n, 3) at ``truth_mono`` (n,), in (x, y, θ): zero exactly where it is one of the truth's poses or the
    interpolation (linear in x, y and θ: slerp of a planar rotation) between two of them, around its time:
    consecutive ones, or where the controller missed transforms any two. (T,)"""

    def nearest(pose, a, b):
        p = np.repeat(pose[None, :], len(a), axis=0)
        p[:, 2] = a[:, 2] + np.remainder(p[:, 2] - a[:, 2] + math.pi, 2 * math.pi) - math.pi  # a's branch
        d = b - a
        n2 = (d * d).sum(axis=1)
        r = np.clip(((p - a) * d).sum(axis=1) / np.where(n2 > 0, n2, 1.0), 0.0, 1.0)
        return np.linalg.norm(p - (a + r[:, None] * d), axis=1).min(initial=np.inf)

    out = np.empty(len(q))
    for k, (pose, t) in enumerate(zip(np.asarray(q, float), q_mono)):
        near = truth[np.searchsorted(truth_mono, t - BEFORE_NS) : np.searchsorted(truth_mono, t + AFTER_NS)]
        out[k] = nearest(pose, near[:-1], near[1:])
        if out[k] > 1e-12:
            i, j = np.triu_indices(len(near), 2)
            out[k] = min(out[k], nearest(pose, near[i], near[j]))
    return out


def test_controllers_drive_robots_localised_on_tf(graph_env, tmp_path):
    """Robot 1's transforms stop for 1.5 s (a zero command from the first tick past the pose timeout, which on
    a quiet machine is the next one, an ERROR on the fleet's /diagnostics, tracking again once they return);
    robot 2 publishes one NaN transform (refused and counted by robot 2's controller, never used)."""
    steps = 600
    # Controllers at 50 Hz, 12 s. A loaded machine that starves the processes (controllers skipping ticks,
    # the robots' commands and poses late; a tf pose is not extrapolated to the tick, a transform has no
    # twist) puts a tenth of a second and more of delay into the loop; the paper's unicycle gain k_y = 100
    # (ω_n = 5 rad/s) and coupling k_y = 10 lose their margins to that, these keep them.
    over = {
        "time.steps": steps,
        "time.ts_s": TS,
        "perturbations": [],
        "gains.unicycle.k_y": 10.0,
        "gains.unicycle.k_theta": 1.0,
        "coupling.k_y": 2.0,
    }
    scenario = write_scenario(tmp_path / "in.yaml", over)
    with start_python(
        "nodes/tf_robot.py",
        scenario,
        "/fleet_t",
        90,
        TF_HZ,
        "--blackout",
        "1:4:5.5",
        "--nan",
        "2:2",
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
            "--pose-source",
            "tf",
            "--namespace",
            "fleet_t",
            "--pose-timeout",
            POSE_TIMEOUT_S,
            timeout_s=200,
        )
        assert rc == 0, child.describe()
        report = stop_for_report(robots)
    seen = json.loads(report)
    (tmp_path / "robots.json").write_text(report)  # what the robots saw, for a failure's post-mortem
    g = summary["graph"]["nodes"]
    stats = [g[f"robot_{i}"]["stats"] for i in range(1, 5)]
    assert all(s["pose_source"] == "tf" for s in stats)

    # the echo rule: no base_link of these robots from the graph on /tf, their reference frames still there
    assert seen["echoes"] == [] and seen["references"] > 0
    assert all(s["tf_refused"]["conflict"] == 0 for s in stats), [s["tf_refused"] for s in stats]

    # every pose a controller recorded is its robot's ground truth composed through map -> odom -> base_link
    # (the localiser's offsets move the odom frame's poses by 0.2 m and 0.5 rad and more)
    from mixed_coord.sim.result import Result

    r = Result.load(tmp_path / "run" / "result.npz")
    assert r.q.shape == (steps + 1, 4, 3) and np.isfinite(r.q).all()
    start = read_json(tmp_path / "run" / "graph_start.json")["start_time_ns"]
    tick_mono = start + np.arange(steps + 1) * int(TS * 1e9)
    for i in range(4):
        truth = np.array([t[2:] for t in seen["truth"][i]])
        truth_mono = np.array([t[1] for t in seen["truth"][i]])
        res = _track_residuals(r.q[:, i], tick_mono, truth, truth_mono)
        assert res.max() < 1e-9, (i + 1, res.max(), int(np.argmax(res)))
        # the check tells the chain from its last edge: the same poses in the odom frame (a controller that missed
        # map -> odom) are off the truth by far more than its 1e-9 (any two poses in a 10 s window make a lot of
        # chords: some pass within centimetres, none within a micrometre)
        (ox, oy, oth), q = offset(i), r.q[:: steps // 20, i]
        c, s = math.cos(oth), math.sin(oth)
        dx, dy = q[:, 0] - ox, q[:, 1] - oy
        in_odom = np.stack([c * dx + s * dy, -s * dx + c * dy, q[:, 2] - oth], axis=1)
        assert _track_residuals(in_odom, tick_mono[:: steps // 20], truth, truth_mono).min() > 1e-6

    # they track: the robots' true positions against the reference at their own stamps, over the last second,
    # all within 10 cm (from 14 cm at the start; a quiet machine gives a few mm, a loaded one that starves the
    # controllers costs accuracy; a controller in the wrong frame would be the localiser's 0.5 m and more off)
    from mixed_coord.core.scenario import load_scenario

    sc = load_scenario(tmp_path / "run" / "scenario.yaml")
    for i in range(4):
        last = [
            (k, x, y)
            for _t, mono, x, y, _th in seen["truth"][i]
            if steps - round(1.0 / TS) <= (k := round((mono - start) / 1e9 / TS)) <= steps
        ]
        err = [math.hypot(x - sc.reference.q_ref[k, i, 0], y - sc.reference.q_ref[k, i, 1]) for k, x, y in last]
        assert last and max(err) < 0.1, (i + 1, max(err, default=None))

    # the NaN: refused and counted by robot 2's controller (its chain); the others saw it, off their chains
    assert stats[1]["poses_refused"]["non-finite"] == 1
    assert all(s["tf_refused"]["non-finite"] == 1 for s in stats), [s["tf_refused"] for s in stats]
    assert [s["poses_refused"]["non-finite"] for s in (stats[0], stats[2], stats[3])] == [0, 0, 0]

    # robot 1's blackout: zero from the first tick past the pose timeout, the diagnostic, then tracking again.
    # A command stamped t_k after (the last transform before the blackout) + pose_timeout_s that was decided
    # before the transforms returned (it arrived before b1) is zero, however late a loaded machine ran that
    # tick: nothing newer than that transform existed.
    assert stats[0]["lost_events"] >= 1 and stats[0]["lost_ticks"] > 0
    b0, b1 = seen["marks"]["blackout_start_1"], seen["marks"]["blackout_end_1"]
    last_pose = max(t[0] for t in seen["truth"][0] if t[0] < b0)
    cmds = seen["commands"][0]
    lost_at = last_pose + int(POSE_TIMEOUT_S * 1e9)
    after = [c for c in cmds if lost_at < c[0] and c[4] < b1]
    assert after and all(c[1:4] == [0.0] * 3 for c in after), [c for c in after if c[1:4] != [0.0] * 3][:3]
    # before it, it was tracking (the loss is not declared at once: the last command stamped before it is not
    # zero, whether a stalled machine left ticks unpublished in between or not), and the zero came at the next
    # tick that ran: on a quiet machine t_k within a sample of lost_at (1 s bounds a loaded one, whose stalls
    # delay the next tick that runs)
    before = max((c for c in cmds if c[0] <= lost_at - 2 * int(1e9 / TF_HZ)), key=lambda c: c[0], default=None)
    assert before is not None and before[1:4] != [0.0] * 3, before
    assert after[0][0] - lost_at <= 1e9, (after[0][0] - lost_at) / 1e6
    moving = [c[0] for c in cmds if c[0] >= b1 and c[1:4] != [0.0] * 3]
    assert moving and moving[0] - b1 <= 1e9, (moving[0] - b1) / 1e6 if moving else None
    levels = [(t, lvl) for t, name, lvl, _msg in seen["diagnostics"] if name.startswith("/fleet_t/robot_1/")]
    # ERROR while lost: the last word before the first tick that tracked again (declared in the blackout, or
    # before it where a stalled machine had already let the poses age past the timeout and the loss ran on)
    said = [lvl for t, lvl in sorted(levels) if t < moving[0]]
    assert said and said[-1] == 2, levels
    assert any(lvl == 0 and t >= b1 for t, lvl in levels), levels  # OK once poses return
    assert_no_node_left(tmp_path / "run")


def test_the_live_tf_leaves_a_tf_localised_robots_base_link_to_it():
    """FleetView with robot 2 localised on /tf: the live /tf has the other robots' poses and every reference,
    not robot 2's base_link; the bag's /tf has every pose."""
    from rclpy.serialization import deserialize_message
    from tf2_msgs.msg import TFMessage

    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.nodes.view import FleetView

    sc = load_scenario("paper", {"time.steps": 20, "perturbations": []})
    view = FleetView(sc, "fleet_a/", 0.0, tf_pose={1})
    q = [(1.0, 2.0, 0.5), (-1.5, 0.25, 4.0), (0.3, 0.1, 0.0), (0.2, -0.4, 1.0)]
    qr, e = [(x + 0.1, y, th) for x, y, th in q], [(0.0, 0.0, 0.0)] * 4
    live, bag, _ = view.sample(3, q, qr, e)

    def edges(raw):
        return [(t.header.frame_id, t.child_frame_id) for t in deserialize_message(raw, TFMessage).transforms]

    body = [("map", f"fleet_a/robot_{i}/base_link") for i in range(1, 5)]
    ref = [("map", f"fleet_a/robot_{i}/reference") for i in range(1, 5)]
    assert edges(live) == [body[0], body[2], body[3], *ref]
    assert edges(bag) == [*body, *ref]
    poses = {t.child_frame_id: t.transform.translation.x for t in deserialize_message(live, TFMessage).transforms}
    assert poses["fleet_a/robot_3/base_link"] == 0.3 and poses["fleet_a/robot_2/reference"] == -1.4
    # in its driver's frame F as well: neither map -> F nor F -> base_link live, both in the bag
    view.set_frames(1, "fleet_a/robot_2/odom", "fleet_a/robot_2/base_link")
    live, bag, _ = view.sample(4, q, qr, e)
    assert edges(live) == [body[0], body[2], body[3], *ref]
    assert ("map", "fleet_a/robot_2/odom") in edges(bag) and ("fleet_a/robot_2/odom", body[1][1]) in edges(bag)
    # a robot missing at a sample is left out of both, whatever its source
    q[1] = (math.nan,) * 3
    live, bag, _ = view.sample(5, q, qr, e)
    assert edges(live) == [body[0], body[2], body[3], ref[0], ref[2], ref[3]]


@pytest.mark.parametrize(
    "value,want", [("", set()), ("none", set()), ("all", {0, 1, 2, 3}), ("1, 3", {0, 2}), (2, {1}), ([4, 1], {0, 3})]
)
def test_robot_sets_of_the_supervisor(value, want):
    from mixed_coord.nodes.view import robot_set

    assert robot_set(value, 4) == want


def _run(argv, env, timeout_s=60):
    return subprocess.run(argv, env=env, capture_output=True, text=True, timeout=timeout_s)


def test_bad_tf_options_are_refused_with_the_reason(graph_env, tmp_path):
    scenario = write_scenario(tmp_path / "in.yaml", {"time.steps": 50, "perturbations": []})
    p = _run(
        [
            sys.executable,
            "-m",
            "mixed_coord.nodes.supervisor",
            "--ros-args",
            "-p",
            f"scenario:={scenario}",
            "-p",
            f"bag_path:={tmp_path / 'bag'}",
            "-p",
            "tf_pose_robots:=1,7",
        ],
        graph_env,
    )
    assert p.returncode == 2, p.stderr
    assert (
        "error: node supervisor: tf_pose_robots: invalid value '1,7'; must be 'all', 'none' or robot ids 1..4 "
        "separated by commas (e.g. '1,3')"
    ) in p.stderr
    assert "Traceback" not in p.stderr
    ctrl = [sys.executable, "-m", "mixed_coord.nodes.controller_node", "--ros-args", "-r", "__node:=robot_1"]
    ctrl += ["-r", "__ns:=/robot_1", "-p", f"scenario:={scenario}", "-p", "robot_id:=1", "-p", "pose_source:=tf"]
    p = _run(ctrl, graph_env)  # lock-step, as for pose_source pose
    assert p.returncode == 2, p.stderr
    assert (
        "error: node robot_1: pose_source: invalid value 'tf'; lock-step needs the pose of every sample from a "
        "plant (plant_state or odom): a tf lookup interpolates between the broadcasters' stamps"
    ) in p.stderr
    p = _run([*ctrl, "-p", "mode:=realtime", "-p", "pose_topic:=/robot_1/tf"], graph_env)
    assert p.returncode == 2 and "pose_topic: invalid value '/robot_1/tf'; pose_source tf listens on /tf" in p.stderr
    launch = [sys.executable, "-m", "mixed_coord.cli", "launch", str(scenario), "--out", str(tmp_path / "run")]
    p = _run([*launch, "--plant", "external", "--pose-source", "tf"], graph_env)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert (
        "--pose-source: invalid value 'tf'; needs --mode realtime (lock-step needs the pose of every sample from "
        "a plant)"
    ) in p.stderr
    p = _run([*launch, "--split", "--mode", "realtime", "--pose-source", "tf"], graph_env)
    assert p.returncode == 2 and "needs --plant external (plant nodes publish odom)" in p.stderr, p.stderr
    assert not (tmp_path / "run").exists()  # refused before anything was written or started
