"""The mixed_coord_msgs interfaces: definition, CDR bytes, and the wire.

(a) the generated Python classes have the fields and types of the .msg
files; (b) rclpy's CDR serialisation round-trips and agrees byte for byte
with rosbags' independent serialiser fed the same .msg text, and the type
hashes agree; (c) two rclpy processes exchange a TrackingError over FastDDS
with every field intact.
"""

import array
import json
import math
import os
import sys
from pathlib import Path

import pytest

from rosutil import start_python, wait_until

pytestmark = pytest.mark.ros

MSG_DIR = Path(__file__).resolve().parents[1] / "msg_defs" / "mixed_coord_msgs" / "msg"
MSG_NAMES = ("TrackingError", "FormationMetrics", "StepDone", "LinkStats", "PlantState")

HEADER = {"stamp": {"sec": 12, "nanosec": 345_678_901}, "frame_id": "robot_2/base_link"}

# Non-default, non-round values so that a dropped or swapped field shows.
SAMPLES = {
    "TrackingError": {
        "header": HEADER,
        "robot_id": 2,
        "sequence": 2**40 + 7,
        "sample_index": 123_456_789_012,
        "e_x": 0.125,
        "e_y": -3.5e-3,
        "e_theta": 0.9 * math.pi,
        "frame": 1,
    },
    "FormationMetrics": {
        "header": {"stamp": {"sec": 3, "nanosec": 250_000_000}, "frame_id": "map"},
        "sample_index": 77,
        "p_form": 0.0421,
        "pair_i": [1, 1, 2],
        "pair_j": [2, 3, 3],
        "pair_distance_errors": [0.01, -0.2, 3.5e-4],
        "lyapunov_v": 1.25,
        "coupling_power": -0.03125,
        "samples": 78,
    },
    "StepDone": {
        "header": {"stamp": {"sec": 4, "nanosec": 5}, "frame_id": ""},
        "node_id": 3,
        "node_name": "robot_3",
        "sample_index": 2**33 + 1,
    },
    "LinkStats": {
        "header": {"stamp": {"sec": 9, "nanosec": 900}, "frame_id": ""},
        "receiver": 2,
        "sender": 1,
        "delivered": 1000,
        "dropped": 7,
        "rejected": 1,
        "last_delay_s": 0.15,
    },
    "PlantState": {
        "header": {"stamp": {"sec": 6, "nanosec": 123}, "frame_id": "map"},
        "robot_id": 4,
        "sample_index": 2**35 + 3,
        "x": 1.25,
        "y": -0.375,
        "theta": 7.5,
        "twist": [0.5, -0.125, 0.0625],
    },
}

# Field order matters: it is the CDR layout and part of the type hash.
EXPECTED_FIELDS = {
    "TrackingError": [
        ("header", "std_msgs/Header"),
        ("robot_id", "uint32"),
        ("sequence", "uint64"),
        ("sample_index", "uint64"),
        ("e_x", "double"),
        ("e_y", "double"),
        ("e_theta", "double"),
        ("frame", "uint8"),
    ],
    "FormationMetrics": [
        ("header", "std_msgs/Header"),
        ("sample_index", "uint64"),
        ("p_form", "double"),
        ("pair_i", "sequence<uint32>"),
        ("pair_j", "sequence<uint32>"),
        ("pair_distance_errors", "sequence<double>"),
        ("lyapunov_v", "double"),
        ("coupling_power", "double"),
        ("samples", "uint32"),
    ],
    "StepDone": [
        ("header", "std_msgs/Header"),
        ("node_id", "uint32"),
        ("node_name", "string"),
        ("sample_index", "uint64"),
    ],
    "LinkStats": [
        ("header", "std_msgs/Header"),
        ("receiver", "uint32"),
        ("sender", "uint32"),
        ("delivered", "uint64"),
        ("dropped", "uint64"),
        ("rejected", "uint64"),
        ("last_delay_s", "double"),
    ],
    "PlantState": [
        ("header", "std_msgs/Header"),
        ("robot_id", "uint32"),
        ("sample_index", "uint64"),
        ("x", "double"),
        ("y", "double"),
        ("theta", "double"),
        ("twist", "double[3]"),
    ],
}


def msg_class(name):
    # Imported inside the tests so that collecting this file needs no ROS.
    from mixed_coord_msgs import msg

    return getattr(msg, name)


def filled(name, values=None):
    from rosutil import fill_message

    return fill_message(msg_class(name)(), SAMPLES[name] if values is None else values)


def rosbags_typestore():
    """A ROS2_JAZZY typestore with the .msg sources of this repository registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"mixed_coord_msgs/msg/{path.stem}"))
    typestore.register(types)
    return typestore


def rosbags_to_dict(obj, like):
    """The fields of a rosbags message named by the keys of ``like``."""
    if isinstance(like, dict):
        return {key: rosbags_to_dict(getattr(obj, key), sub) for key, sub in like.items()}
    if isinstance(like, list):
        return obj.tolist()
    return obj


def tracking_error_padding(frame_id_len):
    """Offsets of the CDR alignment padding bytes in a serialised TrackingError.

    Offsets count from the start of the buffer, 4-byte encapsulation header
    included; alignment is relative to the end of that header (XCDR1).
    """
    layout = [4, 4, "string", 4, 8, 8, 8, 8, 8, 1]  # sec, nanosec, frame_id, robot_id, ...
    pos, padding = 0, []
    for size in layout:
        if size == "string":
            size, align = 4 + frame_id_len + 1, 4
        else:
            align = size
        while pos % align:
            padding.append(4 + pos)
            pos += 1
        pos += size
    return padding


# --- (a) definitions ---------------------------------------------------------


@pytest.mark.parametrize("name", MSG_NAMES)
def test_fields_names_types_and_order(name):
    cls = msg_class(name)
    assert list(cls.get_fields_and_field_types().items()) == EXPECTED_FIELDS[name]
    msg = filled(name)
    from rosutil import message_to_dict

    assert message_to_dict(msg) == SAMPLES[name]


def test_python_types_of_fields():
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    te = filled("TrackingError")
    assert isinstance(te.header, Header) and isinstance(te.header.stamp, Time)
    assert all(isinstance(getattr(te, f), int) for f in ("robot_id", "sequence", "sample_index", "frame"))
    assert all(isinstance(getattr(te, f), float) for f in ("e_x", "e_y", "e_theta"))
    fm = filled("FormationMetrics")
    assert isinstance(fm.pair_i, array.array) and fm.pair_i.typecode == "I"
    assert isinstance(fm.pair_distance_errors, array.array) and fm.pair_distance_errors.typecode == "d"
    assert isinstance(filled("StepDone").node_name, str)


def test_frame_constants():
    cls = msg_class("TrackingError")
    assert (cls.FRAME_BODY, cls.FRAME_WORLD) == (0, 1)
    assert cls().frame == cls.FRAME_BODY


# --- (b) CDR bytes -----------------------------------------------------------


@pytest.mark.parametrize("name", MSG_NAMES)
def test_rclpy_serialisation_round_trip(name):
    from rclpy.serialization import deserialize_message, serialize_message

    msg = filled(name)
    back = deserialize_message(serialize_message(msg), msg_class(name))
    assert back == msg


# "robot_2/gps_ant" (15 characters) needs no alignment padding at all, so
# its bytes must match exactly; the others exercise the padding.
@pytest.mark.parametrize("frame_id", ["robot_2/base_link", "map", "robot_2/gps_ant", ""])
def test_tracking_error_bytes_equal_rosbags(frame_id):
    from rclpy.serialization import deserialize_message, serialize_message

    values = {**SAMPLES["TrackingError"], "header": {**HEADER, "frame_id": frame_id}}
    ours = serialize_message(filled("TrackingError", values))

    typestore = rosbags_typestore()
    types = typestore.types
    theirs = bytes(
        typestore.serialize_cdr(
            types["mixed_coord_msgs/msg/TrackingError"](
                header=types["std_msgs/msg/Header"](
                    stamp=types["builtin_interfaces/msg/Time"](sec=12, nanosec=345_678_901), frame_id=frame_id
                ),
                robot_id=2,
                sequence=2**40 + 7,
                sample_index=123_456_789_012,
                e_x=0.125,
                e_y=-3.5e-3,
                e_theta=0.9 * math.pi,
                frame=1,
            ),
            "mixed_coord_msgs/msg/TrackingError",
        )
    )

    assert len(ours) == len(theirs)
    assert ours[:4] == theirs[:4] == b"\x00\x01\x00\x00"  # CDR little endian
    # rclpy (Fast-CDR) leaves alignment padding uninitialised (it differs
    # from process to process), rosbags writes zeros: compare all other bytes.
    padding = set(tracking_error_padding(len(frame_id)))
    if frame_id == "robot_2/gps_ant":
        assert not padding
    assert all(theirs[i] == 0 for i in padding)
    assert [b for i, b in enumerate(ours) if i not in padding] == [b for i, b in enumerate(theirs) if i not in padding]

    # Each side decodes the other's bytes to the same values.
    assert rosbags_to_dict(typestore.deserialize_cdr(ours, "mixed_coord_msgs/msg/TrackingError"), values) == values
    assert deserialize_message(theirs, msg_class("TrackingError")) == filled("TrackingError", values)


@pytest.mark.parametrize("name", MSG_NAMES)
def test_rosbags_decodes_rclpy_bytes(name):
    from rclpy.serialization import serialize_message

    typestore = rosbags_typestore()
    decoded = typestore.deserialize_cdr(serialize_message(filled(name)), f"mixed_coord_msgs/msg/{name}")
    assert rosbags_to_dict(decoded, SAMPLES[name]) == SAMPLES[name]


@pytest.mark.parametrize("name", MSG_NAMES)
def test_type_hash_matches_rosidl(name):
    """The RIHS01 hash rosbags computes from the .msg source equals rosidl's.

    rosidl writes it into share/mixed_coord_msgs/msg/NAME.json at build time;
    a mismatch means the installed build is stale or the two disagree, and
    bags written with rosbags' schema would not match the live topics.
    """
    # A venv with the PyPI wheels has no AMENT_PREFIX_PATH: it is its own prefix.
    prefixes = os.environ.get("AMENT_PREFIX_PATH") or sys.prefix
    found = [
        Path(prefix) / "share" / "mixed_coord_msgs" / "msg" / f"{name}.json" for prefix in prefixes.split(os.pathsep)
    ]
    found = [path for path in found if path.is_file()]
    assert found, f"{name}.json not installed under {prefixes}"
    description = json.loads(found[0].read_text())
    hashes = {entry["type_name"]: entry["hash_string"] for entry in description["type_hashes"]}
    assert rosbags_typestore().hash_rihs01(f"mixed_coord_msgs/msg/{name}") == hashes[f"mixed_coord_msgs/msg/{name}"]


# --- (c) on the wire ---------------------------------------------------------


def test_tracking_error_between_two_processes(ros_env):
    values = SAMPLES["TrackingError"]
    topic = "/robot_2/tracking_error"
    with start_python(
        "msg_peer.py", "sub", "mixed_coord_msgs/msg/TrackingError", topic, 30, env=ros_env, name="subscriber"
    ) as sub:
        assert wait_until(lambda: "READY" in sub.stdout() or sub.proc.poll() is not None, 30), sub.describe()
        assert sub.proc.poll() is None, sub.describe()
        with start_python(
            "msg_peer.py",
            "pub",
            "mixed_coord_msgs/msg/TrackingError",
            topic,
            json.dumps(values),
            60,
            env=ros_env,
            name="publisher",
        ) as pub:
            returncode = sub.wait(timeout_s=40)
            assert returncode == 0, sub.describe() + "\n" + pub.describe()
        received = json.loads(sub.stdout().strip().splitlines()[-1])
    assert received == values
