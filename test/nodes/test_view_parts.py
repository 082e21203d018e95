"""The view's and the records' CDR without a running graph: bytes rclpy reads, type hashes, FleetView.

Independent references: the messages rclpy builds and serialises from the same
values (field by field, not through this project's writers), rosbags' Jazzy
typestore for the type hashes of the standard types, and hand-computed link
states and frames.
"""

import json
import math
import sys
from pathlib import Path

import pytest

from mixed_coord.core import markers as mk
from mixed_coord.core.scenario import load_scenario

TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
MARKER_ARRAY_HASH = "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf"


def _installed_hash(msgtype):
    pkg, _, name = msgtype.split("/")
    path = Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.json"
    return {x["type_name"]: x["hash_string"] for x in json.loads(path.read_text())["type_hashes"]}[msgtype]


def test_tf2_and_visualization_types_are_the_standard_ones():
    """tf2_msgs/TFMessage (built from msg_defs/tf2_msgs where no ROS install provides it) and MarkerArray have
    the type hashes of rosbags' ROS 2 Jazzy typestore, i.e. upstream's."""
    from rosbags.typesys import Stores, get_typestore
    from tf2_msgs.msg import TFMessage  # noqa: F401 - importable in the venv
    from visualization_msgs.msg import MarkerArray  # noqa: F401

    store = get_typestore(Stores.ROS2_JAZZY)
    assert store.hash_rihs01("tf2_msgs/msg/TFMessage") == TF_HASH == _installed_hash("tf2_msgs/msg/TFMessage")
    assert (
        store.hash_rihs01("visualization_msgs/msg/MarkerArray")
        == MARKER_ARRAY_HASH
        == _installed_hash("visualization_msgs/msg/MarkerArray")
    )
    text = (Path(__file__).resolve().parents[2] / "msg_defs" / "tf2_msgs" / "msg" / "TFMessage.msg").read_text()
    assert text.strip() == "geometry_msgs/TransformStamped[] transforms"


def _rclpy_marker_array(markers, t_ns):
    """An rclpy MarkerArray filled field by field from plain markers."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    arr = MarkerArray()
    for m in markers:
        x = Marker()
        x.header.frame_id = "map"
        x.header.stamp.sec, x.header.stamp.nanosec = divmod(t_ns, 10**9)
        x.ns, x.id, x.type, x.action = m.ns, m.id, m.type, Marker.ADD
        x.pose.position.x, x.pose.position.y, x.pose.position.z = m.x, m.y, m.z
        x.pose.orientation.z, x.pose.orientation.w = math.sin(m.theta / 2), math.cos(m.theta / 2)
        x.scale.x, x.scale.y, x.scale.z = m.scale
        x.color.r, x.color.g, x.color.b, x.color.a = m.color
        x.lifetime.sec, x.lifetime.nanosec = divmod(round(m.lifetime_s * 1e9), 10**9)
        x.points = [Point(x=p[0], y=p[1], z=p[2]) for p in m.points]
        x.colors = [ColorRGBA(r=c[0], g=c[1], b=c[2], a=c[3]) for c in m.colors]
        x.text = m.text
        arr.markers.append(x)
    return arr


def test_marker_and_transform_bytes_are_what_rclpy_reads():
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import Marker, MarkerArray

    from mixed_coord.nodes.cdr_view import MarkerArrayEncoder, tf_cdr

    assert (
        Marker.ARROW,
        Marker.CUBE,
        Marker.CYLINDER,
        Marker.LINE_STRIP,
        Marker.LINE_LIST,
        Marker.TEXT_VIEW_FACING,
        Marker.ADD,
    ) == (mk.ARROW, mk.CUBE, mk.CYLINDER, mk.LINE_STRIP, mk.LINE_LIST, mk.TEXT_VIEW_FACING, mk.ADD)
    sc = load_scenario("paper", {"time.steps": 20, "perturbations": [], "robots.types": "u-o-m-c"})
    q = sc.reference.q_ref[7] + 0.0125
    trails = [[mk.trail_point(0.1 * n, -0.2 * n) for n in range(c)] for c in (0, 1, 5, 21)]
    states = [n % 4 for n in range(len(sc.topology.links))]
    enc = MarkerArrayEncoder("map")
    for t_ns, texts in ((123_456_789_012, [(0.01, -0.02, 0.1)] * 4), (7, [(math.nan, 0.0, 0.0)] * 4)):
        markers = mk.scene_markers(sc.models, q, sc.reference.q_ref[7], texts, trails, sc.topology.links, states, 0.5)
        want = _rclpy_marker_array(markers, t_ns)
        got = enc.encode(t_ns, markers)
        # rclpy leaves padding uninitialised; compare what both deserialise to, and the lengths
        assert deserialize_message(got, MarkerArray) == deserialize_message(serialize_message(want), MarkerArray)
        assert len(got) == len(serialize_message(want))
    body, ref = mk.robot_frames(4, "fleet_a/")
    frames = ["map", "fleet_a/robot_2/odom", "map", "map"]
    for tfs in (mk.transforms(q, q + 1, body, ref), mk.transforms(q, q + 1, body, ref, pose_frames=frames)):
        want = TFMessage()
        for t in tfs:
            x = TransformStamped()
            x.header.frame_id, x.child_frame_id = t.parent, t.child
            x.header.stamp.sec, x.header.stamp.nanosec = 12, 5
            x.transform.translation.x, x.transform.translation.y = t.x, t.y
            x.transform.rotation.z, x.transform.rotation.w = math.sin(t.theta / 2), math.cos(t.theta / 2)
            want.transforms.append(x)
        got = tf_cdr(12 * 10**9 + 5, tfs, {})
        assert deserialize_message(got, TFMessage) == want and len(got) == len(serialize_message(want))


def _neighbour_errors(receiver, k, errors, frame_id=""):
    from mixed_coord_msgs.msg import NeighbourErrors

    from mixed_coord.nodes.messages import stamp, tracking_error_msg

    ne = NeighbourErrors(
        receiver=receiver, sample_index=k, errors=[tracking_error_msg(*e[:2], e[2], 0.01, *e[3:]) for e in errors]
    )
    ne.header.stamp = stamp(k * 10**7)
    ne.header.frame_id = frame_id
    return ne


def test_sample_records_are_mixed_coord_msgs_sample_records():
    """Records with deliveries at both alignments (0 and 4 modulo 8: copied and re-laid out) deserialise in
    rclpy to the message built field by field; the supervisor's reader gives every field back, and each
    delivery's own bytes deserialise to the message the robot received."""
    from mixed_coord_msgs.msg import NeighbourErrors, SampleRecord
    from rclpy.serialization import deserialize_message, serialize_message

    from mixed_coord.nodes import records
    from mixed_coord.nodes.messages import stamp

    nes = [
        _neighbour_errors(
            3, 5, [(1, 4, 3, 0, "robot_1/base_link", [0.1, 0.2], 0.3), (2, 5, 4, 1, "map", [0.4, 0.5], 0.6)]
        ),
        _neighbour_errors(3, 6, [], frame_id="injected"),
        _neighbour_errors(3, 7, [(4, 6, 2, 1, "x", [-0.4, 1e300], -0.0)], frame_id="ab"),
    ]
    raws = [serialize_message(n) for n in nes]
    phases = set()
    for frames in (
        ("map", "robot_3/base_link", "map"),
        ("robot_3/odom", "base_link", "robot_3/base_link"),
        ("m", "ab", "c"),
    ):
        for sub in (nes, nes[1:], nes[::-1], []):
            got_raw = [raws[nes.index(n)] for n in sub]
            enc = records.RecordEncoder(*frames)
            rec = enc.encode(
                5 * 10**7 + 3,
                3,
                77,
                (1.0, 2.0, 9.5),
                (4.0, 5.0, -6.0),
                True,
                (0.1, 0.2, 0.3),
                (0.5, 0.6),
                [records.Delivery.parse(r) for r in got_raw],
            )
            want = SampleRecord(
                robot_id=3,
                sample_index=77,
                child_frame_id=frames[1],
                coupling_frame_id=frames[2],
                pose=[1.0, 2.0, 9.5],
                reference=[4.0, 5.0, -6.0],
                commanded=True,
                twist=[0.1, 0.2, 0.3],
                coupling=[0.5, 0.6],
                received=sub,
            )
            want.header.stamp = stamp(5 * 10**7 + 3)
            want.header.frame_id = frames[0]
            assert deserialize_message(rec, SampleRecord) == want
            assert len(rec) == len(serialize_message(want))
            back = records.read_record(rec)
            assert back[:11] == (
                3,
                77,
                5 * 10**7 + 3,
                *frames,
                (1.0, 2.0, 9.5),
                (4.0, 5.0, -6.0),
                True,
                (0.1, 0.2, 0.3),
                (0.5, 0.6),
            )
            assert [deserialize_message(own, NeighbourErrors) for _, own in back.received] == sub
            assert [f for f, _ in back.received] == [records.read_neighbour_errors(r)[0] for r in got_raw]
            assert records.read_record(serialize_message(want))[:11] == back[:11]
            off = enc.s.size
            for r in got_raw:  # where each delivery sits in the record
                off += -off % 4
                phases.add(off % 8)
                off += records.Delivery.parse(r).end - 4
    assert phases == {0, 4}
    # the last sample: no command
    last = records.RecordEncoder("map", "robot_1/base_link", "map").encode(
        0, 1, 9, (0.0,) * 3, (0.0,) * 3, False, (0.0,) * 3, (0.0,) * 2
    )
    assert not deserialize_message(last, SampleRecord).commanded and not records.read_record(last).commanded
    for bad in (last[:-1], b"\x00\x00" + last[2:], last[:20]):
        with pytest.raises((ValueError, Exception)):
            records.read_record(bad)


def test_fleet_view_tf_links_and_missing_robots():
    """FleetView: /tf of every sample (the fast path equals the generic transforms), markers at visualised
    samples only, link states from the deliveries as of each sample (a later delivery does not count
    early, a foreign or non-finite entry never), a missing robot left out."""
    from rclpy.serialization import deserialize_message
    from tf2_msgs.msg import TFMessage
    from visualization_msgs.msg import MarkerArray

    from mixed_coord.nodes import records
    from mixed_coord.nodes.cdr_view import tf_cdr
    from mixed_coord.nodes.view import FleetView

    # ring of 4, tau = 0.02 s at Ts = 0.01: d = 2 on every link
    sc = load_scenario(
        "paper", {"time.steps": 40, "perturbations": [], "communication.topology": "ring", "communication.tau_s": 0.02}
    )
    view = FleetView(sc, "fleet_a/", viz_rate_hz=25.0)
    assert view.every == 4 and view.lifetime_s == 0.5
    links = [tuple(lk) for lk in sc.topology.links]
    q = [tuple(x) for x in sc.reference.q_ref[3] + 0.01]
    qr = [tuple(x) for x in sc.reference.q_ref[3]]
    e = [(0.01, 0.0, 0.0)] * 4
    tf_live, tf_bag, markers = view.sample(0, q, qr, e)
    assert tf_live == tf_bag
    body, ref = mk.robot_frames(4, "fleet_a/")
    assert tf_bag == tf_cdr(0, mk.transforms(q, qr, body, ref))
    msg = deserialize_message(tf_bag, TFMessage)
    assert [(t.header.frame_id, t.child_frame_id) for t in msg.transforms] == [
        ("map", f"fleet_a/robot_{i}/base_link") for i in range(1, 5)
    ] + [("map", f"fleet_a/robot_{i}/reference") for i in range(1, 5)]

    def link_states(markers_raw):
        lk = deserialize_message(markers_raw, MarkerArray).markers[-1]
        assert lk.ns == "links"
        cols = [(round(c.r, 2), round(c.g, 2), round(c.b, 2)) for c in lk.colors[::6]]
        return [[tuple(round(v, 2) for v in c[:3]) for c in mk.LINK_COLOURS].index(c) for c in cols]

    assert link_states(markers) == [mk.LOST] * len(links)
    assert len(deserialize_message(markers, MarkerArray).markers) == 4 * 4 + 2
    # robot 1 (index 0) receives robot 2's sample 0 at sample 2 (d = 2), and entries it would refuse
    body2 = (0, "fleet_a/robot_2/base_link")  # robot 2, a unicycle, shares in its body frame
    ne = _neighbour_errors(
        1,
        2,
        [
            (2, 0, 0, *body2, [0.1, 0.2], 0.3),
            (2, 0, 1, 1, "map", [0.1, 0.2], 0.3),  # the wrong frame
            (4, 1, 9, 1, "map", [0.1, 0.2], 0.3),  # sample 9 at 2: future
            (3, 1, 1, 1, "map", [0.1, 0.2], 0.3),  # robot 3: not a neighbour
            (4, 1, 1, 1, "map", [math.nan, 0.2], 0.3),
        ],
    )  # not finite
    from rclpy.serialization import serialize_message

    view.note_deliveries(0, 2, records.Delivery.parse(serialize_message(ne)).fields)
    for k in (1, 2, 3):
        assert view.sample(k, q, qr, e)[2] is None  # not visualised
    n12 = links.index((0, 1))
    states = link_states(view.sample(4, q, qr, e)[2])
    want = [mk.LOST] * len(links)
    want[n12] = mk.STALE  # k - k_s = 4 > d + 1
    assert states == want
    view.note_deliveries(
        0,
        12,
        records.Delivery.parse(
            serialize_message(_neighbour_errors(1, 12, [(2, 10, 10, *body2, [0.1, 0.2], 0.3)]))
        ).fields,
    )
    assert link_states(view.sample(8, q, qr, e)[2])[n12] == mk.STALE  # the delivery at 12 does not count at 8
    assert link_states(view.sample(12, q, qr, e)[2])[n12] == mk.DELAYED  # 12 - 10 = d
    # robot 3 missing at sample 16: left out of /tf and of the markers, with the links that touch it
    q3 = list(q)
    q3[2] = (math.nan,) * 3
    tf_live, tf_bag, markers = view.sample(16, q3, qr, e)
    tf = deserialize_message(tf_bag, TFMessage)
    assert [t.child_frame_id for t in tf.transforms] == [body[0], body[1], body[3], ref[0], ref[1], ref[3]]
    arr = deserialize_message(markers, MarkerArray).markers
    assert [(x.ns, x.id) for x in arr if x.ns == "robots"] == [("robots", 1), ("robots", 2), ("robots", 4)]
    assert len(arr) == 4 * 3 + 2
    kept = [lk for lk in links if 2 not in lk]
    assert len(arr[-1].points) == 6 * len(kept) and len(kept) == 4
    assert all(math.isfinite(p.x) for x in arr for p in x.points)
    assert view.tf_count == 8 and view.marker_count == 5  # samples 0-4, 8, 12, 16; markers at 0, 4, ..., 16
    # a robot in its driver's frame: the live /tf leaves odom -> base_link to the driver
    view.set_frames(1, "fleet_a/robot_2/odom", "fleet_a/robot_2/base_link")
    tf_live, tf_bag, _ = view.sample(17, q, qr, e)
    live = [(t.header.frame_id, t.child_frame_id) for t in deserialize_message(tf_live, TFMessage).transforms]
    bag = [(t.header.frame_id, t.child_frame_id) for t in deserialize_message(tf_bag, TFMessage).transforms]
    assert ("map", "fleet_a/robot_2/odom") in live and ("fleet_a/robot_2/odom", body[1]) not in live
    assert ("fleet_a/robot_2/odom", body[1]) in bag and len(bag) == len(live) + 1 == 9
