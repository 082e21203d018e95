"""The graph's parts that need no running graph: entry validation, CDR field readers, launch input errors,
process helpers, and the one-way imports (core.topics, validation, processes import no rclpy)."""

import math
import subprocess
import sys

import pytest

from mixed_coord.core.scenario import load_scenario
from mixed_coord.nodes.validation import FRAME_BODY, FRAME_WORLD, EntryChecker, own_frame, sent_frame


def test_ros_free_node_modules_import_no_rclpy():
    code = (
        "import sys\nimport mixed_coord.nodes, mixed_coord.core.topics, mixed_coord.nodes.validation, "
        "mixed_coord.nodes.processes, mixed_coord.nodes.cdr, mixed_coord.nodes.samples, mixed_coord.nodes.view, "
        "mixed_coord.nodes.cdr_view, mixed_coord.nodes.records, mixed_coord.core.markers, "
        "mixed_coord.commands.launch\n"
        "print(','.join(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py'))))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == ""


def test_sample_bookkeeping_blames_settles_and_notes_gaps():
    from mixed_coord.nodes.samples import Sample, add_gap, blame, settled

    s = Sample(3, last=False)
    assert s.missing == 6 and s.absent("record") == [0, 1, 2]
    s.mark("tracking_error", 0), s.mark("tracking_error", 0), s.mark("odom", 1)  # twice counts once; odom not needed
    assert s.missing == 5
    assert blame(s, 7, 10, 7) == (["robot_2", "robot_3"], "no tracking error of sample 7 from robot_2, robot_3")
    for i in (1, 2):
        s.mark("tracking_error", i)
    s.mark("record", 1)
    assert blame(s, 7, 10, 6) == (
        ["delay_relay"],
        "all tracking errors of sample 7 are in but delay_relay delivered nothing to robot_1, robot_3",
    )
    assert blame(s, 7, 10, 7) == (["robot_1", "robot_3"], "robot_1, robot_3 did not finish sample 7")
    # real time: robots 1 and 3 sent later samples on both topics, so nothing more of 7 comes
    assert settled(s, 7, 10, [8, 7, 9], [8, 7, 8], age_ns=0, lag_ns=100, lag_samples=3)
    assert not settled(s, 7, 10, [8, 7, 9], [7, 7, 8], age_ns=100, lag_ns=100, lag_samples=3)
    assert settled(s, 7, 10, [8, 7, 9], [7, 7, 10], age_ns=101, lag_ns=100, lag_samples=3)  # 10 >= 7 + 3
    assert not settled(s, 7, 10, [8, 7, 9], [7, 7, 9], age_ns=500, lag_ns=100, lag_samples=3)
    assert settled(s, 7, 10, [8, 7, 9], [7, 7, 9], age_ns=501, lag_ns=100, lag_samples=3)  # > 5 lags
    gaps = {}
    for k in (3, 4, 5, 9):
        add_gap(gaps, 2, k)
    assert gaps == {2: [[3, 5], [9, 9]]}


def test_robot_topics_parse_back():
    from mixed_coord.core.topics import parse_robot_topic, robot_link_stats_topic, robot_node_name, robot_topic

    assert parse_robot_topic(robot_topic(12, "odom")) == (12, "odom") and robot_node_name(3) == "robot_3"
    assert parse_robot_topic(robot_link_stats_topic(2)) == (2, "link_stats")
    for topic in ("/clock", "/robot_x/odom", "robot_1/odom", "/robot_1/a/b", "/robots_1/odom"):
        assert parse_robot_topic(topic) is None, topic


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
    assert chk.check(2, 5, 0.1, -0.2, 0.3, *body2, now_k=7) is None  # due: 5 + 2 <= 7
    assert chk.check(2, 6, 0.1, -0.2, 0.3, *body2, now_k=7) == "future"  # not due before sample 8
    assert chk.check(2, 5, math.nan, 0.0, 0.0, *body2, now_k=7) == "non-finite"
    assert chk.check(2, 5, 0.0, 0.0, math.inf, *body2, now_k=7) == "non-finite"
    assert chk.check(3, 5, 0.0, 0.0, 0.0, FRAME_BODY, "robot_3/base_link", now_k=7) == "foreign"
    assert chk.check(0, 5, 0.0, 0.0, 0.0, FRAME_WORLD, "map", now_k=7) == "foreign"
    assert chk.check(2, 5, 0.0, 0.0, 0.0, FRAME_WORLD, "map", now_k=7) == "frame"
    assert chk.check(2, 5, 0.0, 0.0, 0.0, FRAME_BODY, "robot_3/base_link", now_k=7) == "frame"
    assert chk.counts == {"non-finite": 2, "foreign": 2, "frame": 2, "future": 1, "malformed": 0}
    assert chk.rejected == 7


def test_cdr_readers_agree_with_rclpy():
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message, serialize_message

    from mixed_coord.nodes import cdr
    from mixed_coord.nodes.messages import (
        Odometry,
        TrackingError,
        Vector3Stamped,
        coupling_msg,
        odom_msg,
        tracking_error_msg,
        yaw_of,
    )

    for robot, k, frame_id in ((1, 0, "robot_1/base_link"), (12, 123456, "map"), (3, 7, "robot_3/gps_ant")):
        raw = serialize_message(odom_msg(robot, k, 0.01, [1.25, -3.5, 2.9], [0.1, 0.0, -0.4]))
        o = deserialize_message(raw, Odometry)
        assert cdr.stamp_ns(raw) == o.header.stamp.sec * 10**9 + o.header.stamp.nanosec == k * 10**7
        assert cdr.odom_pose(raw) == (o.pose.pose.position.x, o.pose.pose.position.y, yaw_of(o.pose.pose.orientation))
        raw = serialize_message(tracking_error_msg(robot, 2**40 + 3, k, 0.01, 0, frame_id, [0.125, -7e-3], -2.5))
        te = deserialize_message(raw, TrackingError)
        assert (
            cdr.tracking_error_values(raw) == (te.sample_index, te.e_x, te.e_y, te.e_theta) == (k, 0.125, -7e-3, -2.5)
        )
        raw = serialize_message(coupling_msg(k, 0.01, frame_id, [3.5e-3, -0.75]))
        v = deserialize_message(raw, Vector3Stamped).vector
        assert cdr.vector3_stamped(raw) == (v.x, v.y, v.z) == (3.5e-3, -0.75, 0.0)
    with pytest.raises(ValueError):
        cdr.stamp_ns(b"\x00\x03\x00\x00" + bytes(16))  # not plain CDR


def _launch(*args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "launch", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize(
    "args, where",
    [
        (["paper", "--tau", "-1"], "--tau"),
        (["paper", "--types", "u-x-o-o"], "--types"),
        (["paper", "--timeout", "0"], "--timeout"),
        (["no-such-scenario.yaml"], "no-such-scenario"),
    ],
)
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
    code = (
        "import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\nprint('up', flush=True)\ntime.sleep(60)\n"
    )
    n = NodeProcess("stubborn", [sys.executable, "-c", code], tmp_path / "stubborn.log").start(dict())
    from rosutil import wait_until

    assert wait_until(lambda: "up" in n.log_path.read_text(), 20)
    import signal

    rc = n.stop(sequence=((signal.SIGINT, 0.3), (signal.SIGTERM, 0.3), (signal.SIGKILL, 5.0)))
    assert rc == -signal.SIGKILL and n.signals_sent == ["SIGINT", "SIGTERM", "SIGKILL"]
    assert not n.running()


def test_cdr_writers_give_the_messages_rclpy_reads():
    """Every pre-serialised message the nodes publish deserialises to the message the rclpy objects hold
    (the bytes differ only in padding, which rclpy leaves uninitialised and these writers zero)."""
    from rclpy.serialization import deserialize_message, serialize_message

    from mixed_coord.nodes import cdr
    from mixed_coord.nodes.messages import (
        Clock,
        NeighbourErrors,
        Odometry,
        PoseStamped,
        StepDone,
        TrackingError,
        TwistStamped,
        Vector3Stamped,
        clock_msg,
        cmd_vel_msg,
        coupling_msg,
        odom_msg,
        pose_msg,
        stamp,
        step_done_msg,
        tracking_error_msg,
    )

    k, ts = 12345, 0.01
    t_ns = round(k * ts * 1e9)
    q = [1.25, -3.5, 2.9]
    half = 0.5 * q[2]
    pose = (q[0], q[1], math.sin(half), math.cos(half))
    got = deserialize_message(cdr.OdomEncoder("map", "robot_3/base_link").encode(t_ns, *pose, 0.1, 0.0, -0.4), Odometry)
    assert got == odom_msg(3, k, ts, q, [0.1, 0.0, -0.4])
    assert deserialize_message(cdr.PoseEncoder("map").encode(t_ns, *pose), PoseStamped) == pose_msg(k, ts, q)
    assert deserialize_message(
        cdr.TwistStampedEncoder("robot_3/base_link").encode(t_ns, 0.1, 0.2, -0.3), TwistStamped
    ) == cmd_vel_msg(3, k, ts, [0.1, 0.2, -0.3])
    assert deserialize_message(
        cdr.Vector3StampedEncoder("robot_1/base_link").encode(t_ns, 0.5, -0.25, 0.0), Vector3Stamped
    ) == coupling_msg(k, ts, "robot_1/base_link", [0.5, -0.25])
    te = cdr.TrackingErrorEncoder("map").encode(t_ns, 2, 2**40 + 3, k, 0.125, -7e-3, -2.5, FRAME_WORLD)
    want = tracking_error_msg(2, 2**40 + 3, k, ts, FRAME_WORLD, "map", [0.125, -7e-3], -2.5)
    assert deserialize_message(te, TrackingError) == want
    assert cdr.tracking_error(serialize_message(want)) == (
        t_ns,
        "map",
        2,
        2**40 + 3,
        k,
        0.125,
        -7e-3,
        -2.5,
        FRAME_WORLD,
    )
    assert deserialize_message(cdr.clock_cdr(t_ns), Clock) == clock_msg(k, ts)
    assert deserialize_message(cdr.StepDoneEncoder(0, "delay_relay").encode(t_ns, k), StepDone) == step_done_msg(
        0, "delay_relay", k, ts
    )
    # neighbour_errors: entries with frame ids of different lengths (alignment), and none
    for errors in (
        [
            tracking_error_msg(1, 4, 3, ts, FRAME_BODY, "robot_1/base_link", [0.1, 0.2], 0.3),
            tracking_error_msg(2, 5, 4, ts, FRAME_WORLD, "map", [0.4, 0.5], 0.6),
            tracking_error_msg(4, 6, 2, ts, FRAME_WORLD, "x", [-0.4, 1e300], -0.0),
        ],
        [],
    ):
        ne = NeighbourErrors(receiver=3, sample_index=5, errors=errors)
        ne.header.stamp = stamp(5 * 10**7)
        fields = cdr.neighbour_errors(serialize_message(ne))
        assert fields[:3] == (5 * 10**7, 3, 5) and len(fields[3]) == len(errors)
        assert deserialize_message(cdr.neighbour_errors_cdr(*fields), NeighbourErrors) == ne
        # the relay's encoder (each entry encoded once, reused at either alignment) gives the same bytes
        ents = [cdr.Entry(f) for f in fields[3]]
        assert cdr.neighbour_errors_entries_cdr(*fields[:3], ents) == cdr.neighbour_errors_cdr(*fields)
        assert cdr.neighbour_errors_entries_cdr(*fields[:3], ents[::-1]) == cdr.neighbour_errors_cdr(
            *fields[:3], fields[3][::-1]
        )
        assert cdr.neighbour_errors_entries_cdr(*fields[:3], ents[1:]) == cdr.neighbour_errors_cdr(
            *fields[:3], fields[3][1:]
        )
    # formation metrics, with and without pairs
    from mixed_coord_msgs.msg import FormationMetrics

    for pairs in ([(1, 2), (1, 3), (2, 3)], [(1, 2)], []):
        fm = FormationMetrics(
            sample_index=k,
            p_form=0.125,
            pair_i=[a for a, _ in pairs],
            pair_j=[b for _, b in pairs],
            pair_distance_errors=[0.5 * n - 0.3 for n in range(len(pairs))],
            lyapunov_v=1e-3,
            coupling_power=-2.5,
            samples=k + 1,
        )
        fm.header.stamp = stamp(t_ns)
        fm.header.frame_id = "map"
        enc = cdr.FormationMetricsEncoder("map", [a for a, _ in pairs], [b for _, b in pairs])
        got = enc.encode(t_ns, k, 0.125, [0.5 * n - 0.3 for n in range(len(pairs))], 1e-3, -2.5, k + 1)
        assert deserialize_message(got, FormationMetrics) == fm and len(got) == len(serialize_message(fm))


def test_discovery_profile_reaches_every_participant_port():
    """The generated Fast DDS profile lists 127.0.0.1 at the RTPS discovery port 7410 + 250 d + 2 p of every
    participant id p the launch can produce, and nothing else."""
    import xml.etree.ElementTree as ET

    from mixed_coord.commands.launch import discovery_profile_xml

    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    for shm in (False, True):
        root = ET.fromstring(discovery_profile_xml(17, 70, shared_memory=shm))
        part = root.find("d:profiles/d:participant", ns)
        assert part.get("is_default_profile") == "true"
        locs = part.findall("d:rtps/d:builtin/d:initialPeersList/d:locator/d:udpv4", ns)
        assert [loc.find("d:address", ns).text for loc in locs] == ["127.0.0.1"] * 70
        assert [int(loc.find("d:port", ns).text) for loc in locs] == [7410 + 250 * 17 + 2 * p for p in range(70)]
        # every address the profile names is the loopback address; without shared memory it brings its one
        # transport (UDPv4, whitelist 127.0.0.1) and the builtin ones (shared memory) are off
        assert {a.text for a in root.iter(f"{{{ns['d']}}}address")} == {"127.0.0.1"}
        rtps = part.find("d:rtps", ns)
        if shm:
            assert (
                rtps.find("d:useBuiltinTransports", ns) is None
                and root.find("d:profiles/d:transport_descriptors", ns) is None
            )
            continue
        assert rtps.find("d:useBuiltinTransports", ns).text == "false"
        (desc,) = root.findall("d:profiles/d:transport_descriptors/d:transport_descriptor", ns)
        assert desc.find("d:type", ns).text == "UDPv4" and desc.find("d:non_blocking_send", ns).text == "true"
        (writer,) = root.findall("d:profiles/d:data_writer", ns)
        hb = writer.find("d:times/d:heartbeatPeriod", ns)
        assert writer.get("is_default_profile") == "true" and int(hb.find("d:nanosec", ns).text) == 50_000_000
        assert int(hb.find("d:sec", ns).text) == 0
        assert [t.text for t in rtps.findall("d:userTransports/d:transport_id", ns)] == [
            desc.find("d:transport_id", ns).text
        ]
        for where in ("d:defaultUnicastLocatorList", "d:builtin/d:metatrafficUnicastLocatorList"):
            assert [a.text for a in rtps.findall(where + "/d:locator/d:udpv4/d:address", ns)] == ["127.0.0.1"]
        assert rtps.find("d:builtin/d:metatrafficMulticastLocatorList", ns) is None


def test_profile_durations_keep_nanoseconds_below_a_second():
    from mixed_coord.commands.dds import _duration_xml

    # Fast DDS reads <nanosec> as the part below one second: 10^9 there is not a valid duration
    assert _duration_xml(0.05) == "<sec>0</sec><nanosec>50000000</nanosec>"
    assert _duration_xml(1.0) == "<sec>1</sec><nanosec>0</nanosec>"
    assert _duration_xml(2.25) == "<sec>2</sec><nanosec>250000000</nanosec>"


def test_discovery_profile_only_under_localhost_fastdds(tmp_path):
    from mixed_coord.commands.launch import EXTRA_PARTICIPANTS, add_discovery_profile

    env = {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_DOMAIN_ID": "42",
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
    }
    shm_env = dict(env)
    path = add_discovery_profile(shm_env, tmp_path / "shm", 66, transport="shm")
    assert shm_env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(path)
    assert shm_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"  # rmw_fastrtps's own localhost transports
    assert path.read_text().count("<locator>") == 66 + EXTRA_PARTICIPANTS
    path = add_discovery_profile(env, tmp_path, 66)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(path)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"  # so that rmw_fastrtps applies the profile's transport
    assert path.read_text().count("<locator>") == 66 + EXTRA_PARTICIPANTS + 2  # + the two unicast locators
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    for other in (
        {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
        {"FASTRTPS_DEFAULT_PROFILES_FILE": "mine.xml"},
        {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
    ):
        e = {**env, **other}
        e.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None) if "FASTRTPS_DEFAULT_PROFILES_FILE" not in other else None
        before = dict(e)
        assert add_discovery_profile(e, tmp_path / "x", 66) is None and e == before


def test_clock_offset_is_not_moved_by_a_stall_between_the_readings():
    """A reading of the clock that stalls (a process preempted between it and the monotonic clock's reading)
    moves an unbracketed offset by the stall; the bracketed one keeps the tightest of its readings and agrees
    with an undisturbed measurement to well under the stall."""
    import time

    from mixed_coord.nodes.clocksync import offset_from_monotonic_ns

    stall_ns = 20_000_000
    calls = []

    def stalling_read():
        r = time.time_ns()
        if not calls:  # the first reading stalls after reading its clock, before the monotonic one
            t = time.monotonic_ns()
            while time.monotonic_ns() - t < stall_ns:
                pass
        calls.append(r)
        return r

    undisturbed = offset_from_monotonic_ns()
    bracketed = offset_from_monotonic_ns(stalling_read)
    calls.clear()
    unbracketed = stalling_read() - time.monotonic_ns()  # one pair, as a plain difference reads it
    assert abs(unbracketed - undisturbed) > stall_ns * 0.9
    assert abs(bracketed - undisturbed) < stall_ns / 10, (bracketed - undisturbed, len(calls))


@pytest.mark.parametrize("name", ["robot_3", "supervisor"])
def test_a_launch_waits_for_its_nodes_reports_not_for_a_hung_teardown(tmp_path, name):
    """A launch (the supervisor; in a part without the core, the part's nodes) waits while a node has not
    reported its exit status; a process whose nodes have all reported but which does not end (a DDS teardown
    that hangs) is left to the end grace and the stop, not waited on for ever."""
    import os

    from mixed_coord.commands.parts import still_running
    from mixed_coord.nodes.processes import EXIT_PREFIX, NodeProcess
    from rosutil import wait_until

    go = tmp_path / "go"
    code = (
        "import json, os, time\n"
        f"while not os.path.exists({str(go)!r}): time.sleep(0.01)\n"
        f"print({EXIT_PREFIX!r} + json.dumps({{'node': {name!r}, 'status': 0}}), flush=True)\n"
        "time.sleep(60)\n"  # the teardown that hangs
    )
    n = NodeProcess(name, [sys.executable, "-c", code], tmp_path / f"{name}.log").start(dict(os.environ))
    try:
        running = still_running([n])
        assert wait_until(lambda: n.running(), 10) and running()  # no report yet: the part runs
        go.touch()
        assert wait_until(lambda: not running(), 20), n.log_path.read_text()
        assert n.running() and n.node_status() == 0  # reported 0 and still up: not waited on
    finally:
        n.stop()
