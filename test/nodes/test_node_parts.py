"""The graph's parts that need no running graph: entry validation, CDR field readers, launch input errors,
process helpers, and the one-way imports (names, validation, processes import no rclpy)."""

import math
import subprocess
import sys

import pytest

from mixed_coord.core.scenario import load_scenario
from mixed_coord.nodes.validation import FRAME_BODY, FRAME_WORLD, EntryChecker, own_frame, sent_frame


def test_ros_free_node_modules_import_no_rclpy():
    code = ("import sys\nimport mixed_coord.nodes, mixed_coord.nodes.names, mixed_coord.nodes.validation, "
            "mixed_coord.nodes.processes, mixed_coord.nodes.cdr, mixed_coord.commands.launch\n"
            "print(','.join(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py'))))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == ""


def test_frames_follow_the_sharing_mode():
    sc = load_scenario("paper", {"robots.types": "u-o-o-u"})
    assert sent_frame(sc, 0) == (FRAME_BODY, "robot_1/base_link")
    assert sent_frame(sc, 1) == (FRAME_WORLD, "map")
    assert own_frame(sc, 3) == (FRAME_BODY, "robot_4/base_link")
    world = load_scenario("paper", {"robots.types": "u-o-o-u", "coupling.sharing": "world-frame"})
    assert sent_frame(world, 0) == (FRAME_WORLD, "map")
    assert own_frame(world, 0) == (FRAME_BODY, "robot_1/base_link")


def test_frame_constants_match_the_message():
    msg = pytest.importorskip("mixed_coord_msgs.msg")
    assert (FRAME_BODY, FRAME_WORLD) == (msg.TrackingError.FRAME_BODY, msg.TrackingError.FRAME_WORLD)


def test_entry_checker_names_one_reason_per_fault():
    sc = load_scenario("paper", {"robots.types": "o-u-u-o", "communication.topology": "path"})
    # receiver robot 1 (index 0): its only neighbour is robot 2, a unicycle, over a link of d = 2
    chk = EntryChecker(sc, {1: 2})
    body2 = (FRAME_BODY, "robot_2/base_link")
    assert chk.check(2, 5, 0.1, -0.2, 0.3, *body2, now_k=7) is None           # due: 5 + 2 <= 7
    assert chk.check(2, 6, 0.1, -0.2, 0.3, *body2, now_k=7) == "future"       # not due before sample 8
    assert chk.check(2, 5, math.nan, 0.0, 0.0, *body2, now_k=7) == "non-finite"
    assert chk.check(2, 5, 0.0, 0.0, math.inf, *body2, now_k=7) == "non-finite"
    assert chk.check(3, 5, 0.0, 0.0, 0.0, FRAME_BODY, "robot_3/base_link", now_k=7) == "foreign"
    assert chk.check(0, 5, 0.0, 0.0, 0.0, FRAME_WORLD, "map", now_k=7) == "foreign"
    assert chk.check(2, 5, 0.0, 0.0, 0.0, FRAME_WORLD, "map", now_k=7) == "frame"
    assert chk.check(2, 5, 0.0, 0.0, 0.0, FRAME_BODY, "robot_3/base_link", now_k=7) == "frame"
    assert chk.counts == {"non-finite": 2, "foreign": 2, "frame": 2, "future": 1}
    assert chk.rejected == 7


def test_cdr_readers_agree_with_rclpy():
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message, serialize_message

    from mixed_coord.nodes import cdr
    from mixed_coord.nodes.messages import (Odometry, TrackingError, Vector3Stamped, coupling_msg, odom_msg,
                                            tracking_error_msg, yaw_of)

    for robot, k, frame_id in ((1, 0, "robot_1/base_link"), (12, 123456, "map"), (3, 7, "robot_3/gps_ant")):
        raw = serialize_message(odom_msg(robot, k, 0.01, [1.25, -3.5, 2.9], [0.1, 0.0, -0.4]))
        o = deserialize_message(raw, Odometry)
        assert cdr.stamp_ns(raw) == o.header.stamp.sec * 10**9 + o.header.stamp.nanosec == k * 10**7
        assert cdr.odom_pose(raw) == (o.pose.pose.position.x, o.pose.pose.position.y, yaw_of(o.pose.pose.orientation))
        raw = serialize_message(tracking_error_msg(robot, 2**40 + 3, k, 0.01, 0, frame_id, [0.125, -7e-3], -2.5))
        te = deserialize_message(raw, TrackingError)
        assert cdr.tracking_error_values(raw) == (te.sample_index, te.e_x, te.e_y, te.e_theta) == (k, 0.125, -7e-3,
                                                                                                   -2.5)
        raw = serialize_message(coupling_msg(k, 0.01, frame_id, [3.5e-3, -0.75]))
        v = deserialize_message(raw, Vector3Stamped).vector
        assert cdr.vector3_stamped(raw) == (v.x, v.y, v.z) == (3.5e-3, -0.75, 0.0)
    with pytest.raises(ValueError):
        cdr.stamp_ns(b"\x00\x03\x00\x00" + bytes(16))  # not plain CDR


def _launch(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "mixed_coord.cli", "launch", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("args, where", [
    (["paper", "--tau", "-1"], "--tau"),
    (["paper", "--types", "u-x-o-o"], "--types"),
    (["paper", "--timeout", "0"], "--timeout"),
    (["no-such-scenario.yaml"], "no-such-scenario"),
])
def test_bad_input_exits_2_naming_the_option(tmp_path, args, where):
    p = _launch(*args, "--out", str(tmp_path / "out"))
    assert p.returncode == 2, p.stderr
    assert where in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "out" / "graph.json").exists()  # nothing was started


def test_an_existing_bag_is_never_overwritten(tmp_path):
    (tmp_path / "out" / "bag").mkdir(parents=True)
    (tmp_path / "out" / "bag" / "metadata.yaml").write_text("x")
    p = _launch("paper", "--out", str(tmp_path / "out"))
    assert p.returncode == 2 and "--out" in p.stderr and "bag" in p.stderr


def test_parameter_values_stay_strings():
    from mixed_coord.commands.launch import _param

    assert _param(0.0) == "0.0" and _param(10.0) == "10.0" and _param(3) == "3"
    assert _param("/tmp/run/scenario.yaml") == "/tmp/run/scenario.yaml"
    assert _param("/tmp/a: b/scenario.yaml") == '"/tmp/a: b/scenario.yaml"'


def test_pick_domain_skips_a_taken_domain():
    import socket

    from mixed_coord.nodes.processes import domain_in_use, pick_domain

    d = pick_domain(7)
    assert 10 <= d < 100
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", 7410 + 250 * d))
        assert domain_in_use(d)
        assert pick_domain(d - 10) != d


def test_node_process_stop_escalates(tmp_path):
    from mixed_coord.nodes.processes import NodeProcess

    # a child that ignores SIGINT and SIGTERM: only SIGKILL ends it
    code = ("import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\nprint('up', flush=True)\ntime.sleep(60)\n")
    n = NodeProcess("stubborn", [sys.executable, "-c", code], tmp_path / "stubborn.log").start(dict())
    from rosutil import wait_until

    assert wait_until(lambda: "up" in n.log_path.read_text(), 20)
    import signal

    rc = n.stop(sequence=((signal.SIGINT, 0.3), (signal.SIGTERM, 0.3), (signal.SIGKILL, 5.0)))
    assert rc == -signal.SIGKILL and n.signals_sent == ["SIGINT", "SIGTERM", "SIGKILL"]
    assert not n.running()
