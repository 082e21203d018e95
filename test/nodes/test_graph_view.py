"""The graph's view: /tf and the fleet's markers reach an outside subscriber, and the bag holds them.

One lock-step launch in namespace /fleet_v (all four models, a ring with
d = 2 on every link) with a plain rclpy subscriber of /tf and
/fleet_v/markers running beside it (module fixture). Independent references:
the bag's odometry and references read with rosbags alone, the documented
frame names, ids and counts, and the link states the scenario's delays imply.
"""

import json
import math

import pytest

from graph_util import assert_equals_simulate, assert_no_node_left, run_launch, write_scenario
from rosutil import start_python, wait_until

pytestmark = pytest.mark.ros

STEPS = 1500
M = 4
FLEET = "fleet_v"
VIZ_EVERY = 10  # the supervisor's default 10 Hz at Ts = 10 ms
LIFETIME_NS = 500_000_000
# the documented (ns, id) of every marker of an array, in order
MARKER_IDS = (
    [("robots", i) for i in range(1, M + 1)]
    + [("headings", 0)]
    + [("references", i) for i in range(1, M + 1)]
    + [("trails", i) for i in range(1, M + 1)]
    + [("errors", i) for i in range(1, M + 1)]
    + [("links", 0)]
)
FRAMES = [("map", f"{FLEET}/robot_{i}/base_link") for i in range(1, M + 1)] + [
    ("map", f"{FLEET}/robot_{i}/reference") for i in range(1, M + 1)
]
# RGB of the link states (core.markers.LINK_COLOURS): fresh, delayed, stale, lost
STATE_RGB = {
    (0.17, 0.63, 0.17): "fresh",
    (1.0, 0.73, 0.0): "delayed",
    (1.0, 0.4, 0.0): "stale",
    (0.84, 0.15, 0.16): "lost",
}


@pytest.fixture(scope="module")
def viewed_run(ros_env, tmp_path_factory):
    """(output folder, what the outside subscriber received) of one lock-step launch of fleet_v."""
    tmp = tmp_path_factory.mktemp("view")
    env = dict(ros_env, ROS_DOMAIN_ID=str(100 + (int(ros_env["ROS_DOMAIN_ID"]) - 100 + 57) % 101))
    scenario = write_scenario(
        tmp / "input.yaml",
        {
            "time.steps": STEPS,
            "robots.types": "u-o-m-c",
            "communication.topology": "ring",
            "communication.tau_s": 0.02,
            "models.carlike": {"steering_max_rad": 0.7, "v_max_mps": 1.0},
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 300, "stop_step": 360, "twist": [0.5, 0.0, 0.0]}
            ],
        },
    )
    seen = tmp / "seen.json"
    with start_python(
        "nodes/view_listener.py", seen, 240, 5, "/tf", f"/{FLEET}/markers", env=env, name="view_listener"
    ) as sub:
        assert wait_until(lambda: "READY" in sub.stdout() or sub.proc.poll() is not None, 30), sub.describe()
        rc, summary, child = run_launch(
            tmp / "run", env, scenario, "--namespace", FLEET, "--timeout", 30, timeout_s=240
        )
        assert rc == 0, child.describe()
        assert sub.wait(timeout_s=60) == 0, sub.describe()
    return tmp / "run", json.loads(seen.read_text()), summary


def _bag(out):
    """topic -> [(log time, message)] of the run's bag, read with rosbags alone (no mixed_coord code)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    got = {}
    with AnyReader([out / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [
            c
            for c in r.connections
            if c.topic == "/tf" or c.topic == "/markers" or c.topic.endswith(("/odom", "/reference"))
        ]
        for c, t, raw in r.messages(connections=conns):
            got.setdefault(c.topic, []).append((t, r.deserialize(raw, c.msgtype)))
    return got


def _stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def _k(t_ns):
    return round(t_ns / 1e7)


def _state(rgba):
    return STATE_RGB[tuple(round(v, 2) for v in rgba[:3])]


def test_outside_subscriber_receives_tf_and_markers_with_the_documented_frames_and_ids(viewed_run):
    out, seen, summary = viewed_run
    tf, markers = seen["tf"], seen["markers"]
    assert tf and markers
    bag_tf = {_stamp(m.transforms[0].header): m for _, m in _bag(out)["/tf"]}
    stamps = [t for t, _ in tf]
    assert stamps == sorted(set(stamps))  # one message per sample, in order
    for t, transforms in tf:
        # every published sample: map -> fleet_v/robot_<i>/base_link and .../reference of all four robots
        assert [(p, c) for p, c, *_ in transforms] == FRAMES, t
        recorded = bag_tf[t].transforms  # what the graph published is what it recorded
        for (_, _, x, y, z, qx, qy, qz, qw), r in zip(transforms, recorded):
            assert (x, y, z, qx, qy, qz, qw) == (
                r.transform.translation.x,
                r.transform.translation.y,
                0.0,
                0.0,
                0.0,
                r.transform.rotation.z,
                r.transform.rotation.w,
            )
    for t, arr in markers:
        k = _k(t)
        assert k % VIZ_EVERY == 0 or k == STEPS, k
        assert [(ns, i) for _, ns, i, *_ in arr] == MARKER_IDS
        assert {(fr, action, life) for fr, _, _, _, action, life, *_ in arr} == {("map", 0, LIFETIME_NS)}
        links = arr[-1]
        assert len(links[11]) == 6 * 2 * M  # a ring of 4: 8 directed links, 6 points each
        states = {_state(c) for c in links[12]}
        # d = 2 on every link: nothing held before sample 2, then the value of k - 2 ("delayed")
        assert states == ({"lost"} if k < 2 else {"delayed"}), (k, states)
    g = summary["graph"]
    assert g["tf_messages"] == STEPS + 1 and g["marker_arrays"] == STEPS // VIZ_EVERY + 1
    assert_no_node_left(out)


def test_a_launched_bag_read_with_rosbags_alone_holds_tf_and_markers_at_the_odometry_poses(viewed_run):
    out, _, _ = viewed_run
    bag = _bag(out)
    odom = {
        (topic.split("/")[1], _stamp(m.header)): m for topic in bag if topic.endswith("/odom") for _, m in bag[topic]
    }
    ref = {
        (topic.split("/")[1], _stamp(m.header)): m
        for topic in bag
        if topic.endswith("/reference")
        for _, m in bag[topic]
    }
    assert len(bag["/tf"]) == STEPS + 1
    for t_log, msg in bag["/tf"]:
        t = _stamp(msg.transforms[0].header)
        assert t == t_log
        assert [(x.header.frame_id, x.child_frame_id) for x in msg.transforms] == FRAMES
        for i in range(M):
            o, r = odom[f"robot_{i + 1}", t], ref[f"robot_{i + 1}", t]
            assert o.child_frame_id == f"{FLEET}/robot_{i + 1}/base_link" and o.header.frame_id == "map"
            for x, pose in ((msg.transforms[i], o.pose.pose), (msg.transforms[M + i], r.pose)):
                tr, rot = x.transform.translation, x.transform.rotation
                assert (tr.x, tr.y, tr.z) == (pose.position.x, pose.position.y, 0.0)
                assert (rot.x, rot.y, rot.z, rot.w) == (0.0, 0.0, pose.orientation.z, pose.orientation.w)
    arrays = bag["/markers"]
    assert [_k(t) for t, _ in arrays] == list(range(0, STEPS + 1, VIZ_EVERY))
    for t, arr in arrays:
        assert [(x.ns, x.id) for x in arr.markers] == MARKER_IDS
        by = {(x.ns, x.id): x for x in arr.markers}
        for i in range(1, M + 1):
            for ns, pose in (("robots", odom[f"robot_{i}", t].pose.pose), ("references", ref[f"robot_{i}", t].pose)):
                g = by[ns, i]
                th = 2 * math.atan2(g.pose.orientation.z, g.pose.orientation.w)
                half = 0.5 * g.scale.x if g.type == 0 else 0.0  # an ARROW starts at its pose
                assert g.pose.position.x + half * math.cos(th) == pytest.approx(pose.position.x, abs=1e-12)
                assert g.pose.position.y + half * math.sin(th) == pytest.approx(pose.position.y, abs=1e-12)
                assert (g.pose.orientation.z, g.pose.orientation.w) == pytest.approx(
                    (pose.orientation.z, pose.orientation.w), abs=1e-15
                )
            assert by["errors", i].text.startswith(f"robot_{i}: |e| ")
        # glyphs by model: u-o-m-c
        assert [by["robots", i].type for i in range(1, M + 1)] == [0, 3, 3, 1]
    assert_equals_simulate(out)
