"""Replay: a separate plain rclpy process receives the replayed /robot_1/odom with the recorded values.

The replay runs as ``mixed-coord bag replay`` in its own process; both join a
private ROS domain (the ros_env fixture). Every wait is bounded and both
processes are stopped by pid.
"""

import json
import math
import re
import sys

import pytest

from rosutil import ChildProcess, start_python, wait_until

pytestmark = pytest.mark.ros


def test_replayed_odometry_arrives_with_the_recorded_values(short_run, short_bag, ros_env):
    sc, orig = short_run
    T = orig.q.shape[0]
    with start_python("bag/odom_listener.py", "/robot_1/odom", T, 40, env=ros_env, name="listener") as sub:
        assert wait_until(lambda: "READY" in sub.stdout() or sub.proc.poll() is not None, 30), sub.describe()
        assert sub.proc.poll() is None, sub.describe()
        argv = [
            sys.executable,
            "-m",
            "mixed_coord.cli",
            "bag",
            "replay",
            str(short_bag),
            "--rate",
            "4",
            "--topics",
            "/robot_1/odom",
            "--wait-for-subscribers",
            "20",
        ]
        with ChildProcess(argv, env=ros_env, name="replay") as rep:
            assert rep.wait(timeout_s=60) == 0, rep.describe()
            out = rep.stdout()
            assert f"published {T} messages on 1 topics" in out, rep.describe()
        assert sub.wait(timeout_s=30) == 0, sub.describe()
        got = [json.loads(ln) for ln in sub.stdout().splitlines() if ln.startswith("{")]
    # 3 s of bag at rate 4 go out over at least 0.75 s: the timing is kept, not a burst.
    # (Receive times are not checked: a loaded machine may delay and bunch them.)
    span = float(re.search(r"over ([0-9.]+) s", out).group(1))
    assert 0.75 <= span < 5.0, out
    assert [g["stamp_ns"] for g in got] == [round(k * sc.ts_s * 1e9) for k in range(T)]
    for k in (0, 1, 150, T - 1):
        g = got[k]
        x, y, th = orig.q[k, 0]
        assert (g["frame_id"], g["child_frame_id"]) == ("map", "robot_1/base_link")
        assert (g["x"], g["y"], g["qz"], g["qw"]) == (x, y, math.sin(th / 2), math.cos(th / 2))
        assert g["twist"] == (orig.twists[k, 0].tolist() if k < T - 1 else [0.0, 0.0, 0.0])


def test_replay_republishes_tf_globally_and_markers_under_the_namespace(short_run, short_bag, ros_env, tmp_path):
    """`bag replay --namespace fleet_r`: /tf stays /tf (the TF tree is global; frames as recorded), the
    markers go to /fleet_r/markers; a plain rclpy subscriber gets every one with the recorded values."""
    from mixed_coord.bag.reader import open_bag

    sc, orig = short_run
    T = orig.q.shape[0]
    recorded = {t: [m.message for m in open_bag(short_bag, [t])] for t in ("/tf", "/markers")}
    seen = tmp_path / "seen.json"
    with start_python(
        "nodes/view_listener.py", seen, 60, 2, "/tf", "/fleet_r/markers", env=ros_env, name="view_listener"
    ) as sub:
        assert wait_until(lambda: "READY" in sub.stdout() or sub.proc.poll() is not None, 30), sub.describe()
        argv = [
            sys.executable,
            "-m",
            "mixed_coord.cli",
            "bag",
            "replay",
            str(short_bag),
            "--rate",
            "4",
            "--topics",
            "/tf",
            "/markers",
            "--namespace",
            "fleet_r",
            "--wait-for-subscribers",
            "20",
        ]
        with ChildProcess(argv, env=ros_env, name="replay") as rep:
            assert rep.wait(timeout_s=60) == 0, rep.describe()
            assert f"published {T + len(recorded['/markers'])} messages on 2 topics" in rep.stdout(), rep.describe()
        assert sub.wait(timeout_s=30) == 0, sub.describe()
    got = json.loads(seen.read_text())
    assert [t for t, _ in got["tf"]] == [round(k * sc.ts_s * 1e9) for k in range(T)]
    for (_, transforms), msg in zip(got["tf"], recorded["/tf"]):
        assert [(p, c, x, y) for p, c, x, y, *_ in transforms] == [
            (r.header.frame_id, r.child_frame_id, r.transform.translation.x, r.transform.translation.y)
            for r in msg.transforms
        ]
    assert len(got["markers"]) == len(recorded["/markers"])
    for (_, arr), msg in zip(got["markers"], recorded["/markers"]):
        assert [(ns, i, x, y) for _, ns, i, _, _, _, x, y, *_ in arr] == [
            (r.ns, r.id, r.pose.position.x, r.pose.position.y) for r in msg.markers
        ]
