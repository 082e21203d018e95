"""BagWriter and the recovering reader: rosbag2 metadata, MCAP layout, killed writers.

Independent references: rosidl's installed type hashes (share/<pkg>/msg/*.json),
rosbags' own rosbag2 reader, mcap's reader with mcap-ros2-support's
decoder, and the chunk index of the finished file (which bytes a cut loses).
"""

import json
import os
import shutil
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mixed_coord.bag.reader import bag_info, format_info, is_finished, open_bag, resolve_bag
from mixed_coord.bag.types import make_typestore, msg_dir
from mixed_coord.bag.writer import BagWriter, qos_profile, qos_profiles_yaml
from mixed_coord.core.errors import ConfigError
from rosutil import start_python, wait_until

TWIST = "geometry_msgs/msg/Twist"


def twist(store, x, z=0.25):
    ty = store.types
    V = ty["geometry_msgs/msg/Vector3"]
    return ty[TWIST](linear=V(x=float(x), y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=float(z)))


def read_meta(bag):
    return yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def write_cmd_bag(path, n, **options):
    """n Twists on /robot_1/cmd_vel, linear.x = k, log time k * 10 ms + 5 ns."""
    with BagWriter(path, **options) as w:
        h = w.add_topic("/robot_1/cmd_vel", TWIST)
        for k in range(n):
            w.write_msg(h, twist(w.typestore, k), k * 10_000_000 + 5)
    return Path(path)


# --- types -------------------------------------------------------------------


def installed_hash(msgtype):
    pkg, _, name = msgtype.split("/")
    path = Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.json"
    assert path.is_file(), f"{path} is not installed (build the venv with `make venv`)"
    hashes = {x["type_name"]: x["hash_string"] for x in json.loads(path.read_text())["type_hashes"]}
    return hashes[msgtype]


@pytest.mark.parametrize(
    "msgtype",
    [
        "mixed_coord_msgs/msg/TrackingError",
        "mixed_coord_msgs/msg/NeighbourErrors",
        "mixed_coord_msgs/msg/FormationMetrics",
        "mixed_coord_msgs/msg/StepDone",
        "mixed_coord_msgs/msg/LinkStats",
        "nav_msgs/msg/Odometry",
        "geometry_msgs/msg/Twist",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/Vector3Stamped",
        "rosgraph_msgs/msg/Clock",
        "std_msgs/msg/String",
        "mixed_coord_msgs/msg/SampleRecord",
        "mixed_coord_msgs/msg/PlantState",
        "tf2_msgs/msg/TFMessage",
        "visualization_msgs/msg/MarkerArray",
    ],
)
def test_type_hash_equals_rosidl(msgtype):
    assert make_typestore().hash_rihs01(msgtype) == installed_hash(msgtype)


def test_msg_dir_holds_every_interface():
    names = sorted(p.stem for p in msg_dir().glob("*.msg"))
    assert names == [
        "FormationMetrics",
        "LinkStats",
        "NeighbourErrors",
        "PlantState",
        "SampleRecord",
        "StepDone",
        "TrackingError",
    ]


# --- metadata.yaml -----------------------------------------------------------


def test_metadata_is_valid_from_the_start_and_tracks_flushes(tmp_path):
    clock = FakeClock()
    bag = tmp_path / "b"
    w = BagWriter(bag, flush_interval_s=0.5, clock=clock)
    meta = read_meta(bag)
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["message_count"] == 0
    assert meta["relative_file_paths"] == ["b_0.mcap"] and (bag / "b_0.mcap").is_file()
    h = w.add_topic("/robot_1/cmd_vel", TWIST)
    for k in range(7):
        w.write_msg(h, twist(w.typestore, k), 1_000 + k)
    assert read_meta(bag)["message_count"] == 0 and w.flushed_message_count == 0  # no time has passed
    clock.now += 0.5
    w.write_msg(h, twist(w.typestore, 7), 1_007)  # the first write 0.5 s later flushes
    assert w.flushed_message_count == 8
    meta = read_meta(bag)
    assert meta["message_count"] == 8 and meta["topics_with_message_count"][0]["message_count"] == 8
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 1_000 and meta["duration"]["nanoseconds"] == 7
    clock.now += 0.4
    assert not w.maybe_flush()
    clock.now += 0.1
    w.write_msg(h, twist(w.typestore, 8), 1_008)
    assert w.flushed_message_count == 9 and read_meta(bag)["message_count"] == 9
    w.close()
    assert read_meta(bag)["message_count"] == 9 and is_finished(bag / "b_0.mcap")
    w.close()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        w.write_msg(h, twist(w.typestore, 9), 1_009)


def test_metadata_matches_rosbag2_jazzy_layout(tmp_path):
    bag = tmp_path / "run"
    with BagWriter(bag, custom_data={"mixed_coord.engine": "ros"}) as w:
        a = w.add_topic("/robot_2/odom", "nav_msgs/msg/Odometry", qos_profiles_yaml(depth=7))
        b = w.add_topic(
            "/mixed_coord/scenario",
            "std_msgs/msg/String",
            [{"reliability": "reliable", "durability": "transient_local", "depth": 1}],
        )
        w.write(
            b,
            bytes(
                w.typestore.serialize_cdr(w.typestore.types["std_msgs/msg/String"](data="x: 1"), "std_msgs/msg/String")
            ),
            0,
        )
        w.set_custom_data("mixed_coord.status", "completed")
        assert w.add_topic("/robot_2/odom", "nav_msgs/msg/Odometry") is a
        with pytest.raises(ValueError, match="was added with type"):
            w.add_topic("/robot_2/odom", TWIST)
    meta = read_meta(bag)
    assert set(meta) == {
        "version",
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
        "ros_distro",
    }
    assert meta["custom_data"] == {"mixed_coord.engine": "ros", "mixed_coord.status": "completed"}
    assert meta["ros_distro"] == "jazzy" and meta["compression_mode"] == ""
    odom, scen = meta["topics_with_message_count"]
    assert odom["message_count"] == 0 and scen["message_count"] == 1
    tm = odom["topic_metadata"]
    assert (tm["name"], tm["type"], tm["serialization_format"]) == ("/robot_2/odom", "nav_msgs/msg/Odometry", "cdr")
    assert tm["type_description_hash"] == installed_hash("nav_msgs/msg/Odometry")
    assert tm["offered_qos_profiles"] == [qos_profile(depth=7)]
    prof = scen["topic_metadata"]["offered_qos_profiles"][0]
    assert (prof["durability"], prof["depth"], prof["history"]) == ("transient_local", 1, "keep_last")
    assert prof["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert meta["files"] == [
        {
            "path": "run_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": 0},
            "duration": {"nanoseconds": 0},
            "message_count": 1,
        }
    ]


def test_metadata_text_is_pyyamls_safe_dump_whichever_dumper_writes_it(tmp_path):
    # the writer dumps with libyaml where PyYAML has it: the text must be the pure-Python dumper's
    with BagWriter(tmp_path / "run", custom_data={"mixed_coord.note": "a: 'b'\nc"}) as w:
        for r in range(1, 4):
            h = w.add_topic(f"/robot_{r}/odom", "nav_msgs/msg/Odometry", qos_profiles_yaml(depth=r))
            w.write(h, b"\x00\x01\x00\x00" + bytes(8 * r), r * 10**9)
    text = (tmp_path / "run" / "metadata.yaml").read_text()
    assert text == yaml.dump(yaml.safe_load(text), Dumper=yaml.SafeDumper, sort_keys=False)
    assert yaml.safe_load(text)["rosbag2_bagfile_information"]["custom_data"] == {"mixed_coord.note": "a: 'b'\nc"}


def test_rosbags_and_mcap_read_the_writer_bag(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability
    from rosbags.rosbag2 import Reader

    bag = write_cmd_bag(tmp_path / "b", 500, flush_every_messages=64)
    with Reader(bag) as r:
        (conn,) = r.connections
        assert (conn.topic, conn.msgtype, conn.msgcount) == ("/robot_1/cmd_vel", TWIST, 500)
        assert conn.ext.offered_qos_profiles[0].durability == QosDurability.VOLATILE
        assert conn.digest == installed_hash(TWIST)
        times = [t for _, t, _ in r.messages()]
    assert times == [k * 10_000_000 + 5 for k in range(500)]
    with AnyReader([bag]) as r:
        xs = [r.deserialize(raw, c.msgtype).linear.x for c, _, raw in r.messages()]
    assert xs == list(range(500))
    with open(bag / "b_0.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.chunk_count == 8  # 64 messages per chunk
        (schema,) = summary.schemas.values()
        assert schema.encoding == "ros2msg" and b"MSG: geometry_msgs/Vector3" in schema.data
        (ch,) = summary.channels.values()
        assert ch.message_encoding == "cdr" and ch.metadata["topic_type_hash"] == installed_hash(TWIST)
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == [qos_profile()]
        got = [(m.log_time, d.linear.x, d.angular.z) for _, _, m, d in reader.iter_decoded_messages()]
    assert got == [(k * 10_000_000 + 5, float(k), 0.25) for k in range(500)]


def test_raw_bytes_are_stored_unchanged(tmp_path):
    store = make_typestore()
    payload = bytes(store.serialize_cdr(twist(store, 3.5), TWIST))
    odd = payload[:4] + bytes([7]) + payload[5:]  # not what rosbags would write, still a valid Twist
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/robot_1/cmd_vel", TWIST)
        w.write("/robot_1/cmd_vel", odd, 42, publish_time_ns=40)
        with pytest.raises(KeyError, match="not added"):
            w.write("/robot_9/cmd_vel", odd, 43)
        with pytest.raises(ValueError, match="4-byte header"):
            w.write("/robot_1/cmd_vel", b"\x00\x01", 43)
    (msg,) = list(open_bag(tmp_path / "b", raw=True))
    assert msg == ("/robot_1/cmd_vel", TWIST, 42, odd)


def test_refuses_to_overwrite_and_unknown_types(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "full")
    with BagWriter(tmp_path / "ok") as w:
        with pytest.raises(ValueError, match="unknown message type"):
            w.add_topic("/a", "nope_msgs/msg/Nothing")
        with pytest.raises(ValueError, match="absolute"):
            w.add_topic("a", TWIST)
        with pytest.raises(ValueError, match="unknown QoS keys"):
            w.add_topic("/b", TWIST, [{"relaibility": "reliable"}])


# --- crash safety ------------------------------------------------------------


def test_killed_writer_leaves_a_readable_bag(tmp_path):
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    bag = tmp_path / "killed"
    with start_python("bag/bag_writer_child.py", bag, env=dict(os.environ), name="writer") as child:

        def flushed():
            lines = [ln for ln in child.stdout().splitlines() if ln.startswith("flushed ")]
            return int(lines[-1].split()[1]) if lines else 0

        assert wait_until(lambda: flushed() >= 1500 or child.proc.poll() is not None, 30), child.describe()
        assert child.proc.poll() is None, child.describe()
        os.kill(child.pid, signal.SIGKILL)
        assert child.proc.wait(timeout=10) == -signal.SIGKILL
        on_disk = flushed()
    mcap = bag / "killed_0.mcap"
    assert not is_finished(mcap)
    with pytest.raises(ReaderError):  # why the recovery is needed: rosbags wants the footer
        with Reader(bag):
            pass
    xs = [m.message.linear.x for m in open_bag(bag)]
    assert len(xs) >= on_disk and xs == list(range(len(xs)))
    meta = read_meta(bag)  # still valid YAML, lagging behind the data at most
    assert 0 < meta["message_count"] <= len(xs)
    info = bag_info(bag)
    assert not info["finished"] and info["message_count"] == len(xs)
    assert info["topics"][0]["count"] == len(xs) and "NOT finished" in format_info(info)


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_a_cut_anywhere_loses_at_most_the_chunk_it_hits(tmp_path, compression):
    from mcap.reader import make_reader

    full = write_cmd_bag(tmp_path / "full", 300, flush_every_messages=25, compression=compression)
    data = (full / "full_0.mcap").read_bytes()
    with open(full / "full_0.mcap", "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) == 12
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    rng = np.random.default_rng(7)
    cuts = sorted(set(rng.integers(9, len(data), 40).tolist()) | {ends[0], ends[0] - 1, ends[5] + 3, len(data) - 1})
    for n, cut in enumerate(cuts):
        bag = tmp_path / f"cut{n}"
        bag.mkdir()
        shutil.copy(full / "metadata.yaml", bag / "metadata.yaml")
        (bag / "full_0.mcap").write_bytes(data[:cut])
        xs = [m.message.linear.x for m in open_bag(bag)]
        whole = sum(25 for e in ends if e <= cut)
        assert xs == list(range(len(xs))), cut
        assert whole <= len(xs) <= whole + 25, cut
        assert bag_info(bag)["message_count"] == len(xs)


def test_unreadable_paths_are_one_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such bag"):
        list(open_bag(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no .mcap file"):
        bag_info(tmp_path / "empty")
    (tmp_path / "fake.mcap").write_bytes(b"not an mcap at all")
    with pytest.raises(ConfigError, match="bad magic"):
        list(open_bag(tmp_path / "fake.mcap"))
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ConfigError, match="not a bag"):
        resolve_bag(tmp_path / "notes.txt")


def test_a_bare_mcap_file_is_a_bag(tmp_path):
    bag = write_cmd_bag(tmp_path / "b", 10)
    xs = [m.message.linear.x for m in open_bag(bag / "b_0.mcap")]
    assert xs == list(range(10))
    info = bag_info(bag / "b_0.mcap")
    assert info["finished"] and info["message_count"] == 10 and info["rosbag2_version"] is None


# --- what the supervisor records ---------------------------------------------


@pytest.mark.ros
def test_rclpy_serialised_messages_go_in_unchanged(tmp_path):
    """The recording path: bytes from rclpy (as a raw=True subscription delivers them) into the writer."""
    from mixed_coord_msgs.msg import TrackingError
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    od = Odometry()
    od.header.stamp.sec, od.header.stamp.nanosec, od.header.frame_id = 3, 250_000_000, "map"
    od.child_frame_id = "robot_2/base_link"
    od.pose.pose.position.x, od.pose.pose.orientation.z, od.twist.twist.angular.z = 1.25, 0.5, -0.75
    te = TrackingError(robot_id=2, sequence=325, sample_index=325, e_x=0.125, e_y=-2e-3, e_theta=0.3, frame=0)
    te.header.frame_id = "robot_2/base_link"
    raw_od, raw_te = serialize_message(od), serialize_message(te)
    with BagWriter(tmp_path / "rec") as w:
        w.add_topic("/robot_2/odom", "nav_msgs/msg/Odometry")
        h = w.add_topic("/robot_2/tracking_error", "mixed_coord_msgs/msg/TrackingError")
        w.write("/robot_2/odom", raw_od, 3_250_000_000)
        w.write(h, raw_te, 3_250_000_000)
    raw = {m.topic: m.message for m in open_bag(tmp_path / "rec", raw=True)}
    assert raw == {"/robot_2/odom": raw_od, "/robot_2/tracking_error": raw_te}
    got = {m.topic: m.message for m in open_bag(tmp_path / "rec")}
    o, t = got["/robot_2/odom"], got["/robot_2/tracking_error"]
    assert (o.header.stamp.sec, o.header.stamp.nanosec, o.child_frame_id) == (3, 250_000_000, "robot_2/base_link")
    assert (o.pose.pose.position.x, o.pose.pose.orientation.z, o.twist.twist.angular.z) == (1.25, 0.5, -0.75)
    assert (t.robot_id, t.sequence, t.e_x, t.e_y, t.e_theta, t.frame) == (2, 325, 0.125, -2e-3, 0.3, 0)


def test_threads_may_share_a_writer(tmp_path):
    import threading

    with BagWriter(tmp_path / "thr", flush_every_messages=37) as w:
        hs = [w.add_topic(f"/robot_{i}/cmd_vel", TWIST) for i in range(1, 5)]

        def work(i):
            for k in range(400):
                w.write_msg(hs[i], twist(w.typestore, k, z=i), k * 1000)

        threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=30)
    per = {}
    for m in open_bag(tmp_path / "thr"):
        per.setdefault(m.topic, []).append((m.log_time_ns, m.message.linear.x, m.message.angular.z))
    for i in range(4):
        assert sorted(per[f"/robot_{i + 1}/cmd_vel"]) == [(k * 1000, float(k), float(i)) for k in range(400)]


def test_bag_modules_but_replay_import_no_rclpy():
    import subprocess

    code = (
        "import sys, mixed_coord.bag.types, mixed_coord.bag.writer, mixed_coord.bag.reader, "
        "mixed_coord.bag.convert, mixed_coord.bag.analyze, mixed_coord.bag.replay, mixed_coord.commands.bag; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'matplotlib')); "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
