"""The live view without a ROS graph: ``mixed-coord view BAG`` over the Foxglove WebSocket protocol, the layout,
and the one-line errors when the optional foxglove-sdk is missing.

The client (test/foxglove_client.py) speaks the protocol itself (websockets, not foxglove-sdk) and decodes every
payload with the schema the server advertised, registered into an empty rosbags typestore; the bag's own bytes and
schema records, read here with mcap, are the independent reference. The served bag is an in-process run exported
as the graph records it (``result_to_bag``). Every wait is bounded; every server process is stopped by its pid.
"""

import json
import math
import socket
import sys
from pathlib import Path

import pytest

from foxglove_client import PAUSE, PLAY, SUBPROTOCOLS, FoxgloveClient, assert_tf_and_markers
from mixed_coord.cli import main
from mixed_coord.core import topics as tp
from rosutil import ChildProcess, wait_until

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "config" / "foxglove-layout.json"
STEPS, TS_NS = 300, 10_000_000  # a 3 s bag of the paper fleet (Ts = 0.01 s)
ODOM, METRICS = tp.robot_topic(1, "odom"), tp.METRICS_TOPIC


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    from mixed_coord.bag.convert import result_to_bag
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.engine import simulate

    sc = load_scenario("paper", {"time.steps": STEPS, "perturbations": []})
    return result_to_bag(simulate(sc), sc, tmp_path_factory.mktemp("view") / "bag")


def bag_records(bag):
    """topic -> (schema name, schema text), and topic -> {log time: CDR bytes}, read with mcap alone."""
    from mcap.reader import make_reader

    schemas, data = {}, {}
    for f in sorted(Path(bag).glob("*.mcap")):
        with open(f, "rb") as fh:
            for schema, channel, message in make_reader(fh).iter_messages():
                schemas[channel.topic] = (schema.name, schema.data.decode())
                data.setdefault(channel.topic, {})[message.log_time] = message.data
    return schemas, data


def start_view(bag, info: Path, *args) -> ChildProcess:
    argv = [
        sys.executable,
        "-m",
        "mixed_coord.cli",
        "view",
        str(bag),
        "--port",
        "0",
        "--info-file",
        str(info),
        *map(str, args),
    ]
    return ChildProcess(argv, env=None, name="view")


def connect(child: ChildProcess, info: Path) -> tuple:
    assert wait_until(info.is_file, 60), child.describe()
    doc = json.loads(info.read_text())
    client = FoxgloveClient(doc["url"])
    assert client.wait_for(lambda: client.server_info is not None and client.channel(ODOM) is not None, 10), (
        child.describe()
    )
    return client, doc


def listening_addresses(port: int) -> set:
    """Local IPv4 addresses with a socket listening on ``port`` (from /proc/net/tcp)."""
    found = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if int(p, 16) == port and state == "0A":  # LISTEN
            found.add(socket.inet_ntoa(bytes.fromhex(addr)[::-1]))
    return found


def test_view_serves_a_bag_with_its_own_schemas_and_playback_controls(bag, tmp_path):
    schemas, data = bag_records(bag)
    info = tmp_path / "view.json"
    child = start_view(bag, info)
    try:
        c, doc = connect(child, info)
        with c:
            assert c.subprotocol in SUBPROTOCOLS
            assert doc["host"] == "127.0.0.1" and listening_addresses(doc["port"]) == {"127.0.0.1"}
            si = c.server_info
            assert {"playbackControl", "time"} <= set(si["capabilities"])
            end_ns = STEPS * TS_NS
            assert (si["dataStartTime"], si["dataEndTime"]) == (
                {"sec": 0, "nsec": 0},
                {"sec": end_ns // 10**9, "nsec": end_ns % 10**9},
            )
            # one channel per topic, with the bag's own schema record
            assert sorted(ch["topic"] for ch in c.channels.values()) == sorted(schemas)
            for ch in c.channels.values():
                assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg"
                assert (ch["schemaName"], ch["schema"]) == schemas[ch["topic"]]
            assert c.channel(ODOM)["schemaName"] == "nav_msgs/msg/Odometry"

            c.subscribe([ODOM, METRICS])  # playback starts with the first subscription
            assert c.wait_for(lambda: len(c.messages[ODOM]) >= 20 and len(c.messages[METRICS]) >= 20, 20), (
                child.describe()
            )
            assert c.states and c.states[0]["status"] == "Playing"
            for topic in (ODOM, METRICS):
                for t, payload in c.messages[topic]:
                    assert payload == data[topic][t]  # the recorded CDR, as it is, with its log time
            odom = c.last(ODOM)
            assert odom.child_frame_id == tp.body_frame(1) and odom.header.frame_id == tp.WORLD_FRAME
            t_odom = c.messages[ODOM][-1][0]
            assert odom.header.stamp.sec * 10**9 + odom.header.stamp.nanosec == t_odom
            metrics = c.last(METRICS)
            assert math.isfinite(metrics.p_form) and metrics.p_form >= 0
            assert metrics.sample_index * TS_NS == c.messages[METRICS][-1][0] and metrics.samples >= 1

            # pause: the state answers the request, and nothing more comes
            c.playback(PAUSE, 1.0, None, "pause-1")
            assert c.wait_for(lambda: c.state_for("pause-1"), 5)
            assert c.state_for("pause-1")["status"] == "Paused"
            c.drain(0.3)
            n = len(c.messages[ODOM])
            c.drain(0.5)
            assert len(c.messages[ODOM]) == n

            # seek to 2 s and play at 4x: playback goes on from there to the end of the bag
            seek = 2 * 10**9
            c.playback(PLAY, 4.0, seek, "seek-1")
            assert c.wait_for(lambda: c.state_for("seek-1"), 5)
            s = c.state_for("seek-1")
            assert s["status"] == "Playing" and s["did_seek"] and s["speed"] == 4.0
            assert seek <= s["current_time"] < seek + 200 * TS_NS
            # the Ended state comes on the server's control queue, the data on its data queue: wait for both
            assert c.wait_for(
                lambda: any(x["status"] == "Ended" for x in c.states) and c.messages[ODOM][-1][0] == end_ns, 10
            ), c.states
            after = [t for t, _ in c.messages[ODOM][n:]]
            assert after and min(after) >= seek and after[0] <= seek + 300 * TS_NS and max(after) == end_ns
            assert c.times and max(c.times) == end_ns  # the time capability: the playback clock reached the end

            # play after the end starts again from the beginning
            c.playback(PLAY, 4.0, None, "again")
            assert c.wait_for(lambda: c.state_for("again"), 5)
            assert c.state_for("again")["did_seek"] and c.state_for("again")["current_time"] < seek
        assert child.stop() == 0, child.describe()
        assert "view: stopped" in child.stderr()
    finally:
        child.close()


def test_view_loops_and_waits_for_play_when_paused(bag, tmp_path):
    info = tmp_path / "loop.json"
    child = start_view(bag, info, "--loop", "--paused", "--speed", 8)
    try:
        c, _ = connect(child, info)
        with c:
            c.subscribe([METRICS])
            c.drain(0.6)
            assert not c.messages[METRICS] and not c.states  # --paused: no autoplay
            c.playback(PLAY, 8.0, None, "go")
            assert c.wait_for(lambda: c.state_for("go"), 5) and c.state_for("go")["status"] == "Playing"

            def looped():
                times = [t for t, _ in c.messages[METRICS]]
                return any(b < a for a, b in zip(times, times[1:]))

            def restarts():  # the loop's own states (no request id), sent on the server's control queue
                return [s for s in c.states if s["did_seek"] and not s["request_id"]]

            assert c.wait_for(lambda: looped() and restarts(), 15), child.describe()
            restart = restarts()
            assert restart[0]["status"] == "Playing" and restart[0]["current_time"] < 5 * TS_NS
            assert not any(s["status"] == "Ended" for s in c.states)
    finally:
        child.close()


def test_without_foxglove_view_and_launch_live_exit_2_with_one_line(bag, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "foxglove", None)  # `import foxglove` now raises ImportError
    assert main(["view", str(bag)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "view needs the optional package foxglove-sdk" in err[0], err
    assert "pip install 'mixed_coord[live]'" in err[0]
    out = tmp_path / "run"
    assert main(["launch", "paper", "--live", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mixed-coord: error: --live needs the optional package foxglove-sdk"), (
        err
    )
    assert not out.exists()  # nothing was written or started


def test_server_options_are_checked_before_anything_starts(bag, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["launch", "paper", "--port", "9000", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--port" in err[0] and "together with --live" in err[0], err
    assert not out.exists()
    with pytest.raises(SystemExit) as exc:
        main(["view", str(bag), "--port", "70000"])
    assert exc.value.code == 2
    assert main(["view", str(tmp_path / "no-such-bag")]) == 2
    assert "no such bag" in capsys.readouterr().err
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        assert main(["view", str(bag), "--port", str(busy.getsockname()[1])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot listen there" in err[0], err


def test_the_bridge_streams_a_fleet_and_the_shared_tf_with_the_bag_writers_schemas(tmp_path):
    from mixed_coord.bag.types import make_typestore
    from mixed_coord.bag.writer import BagWriter
    from mixed_coord.live.bridge import wanted
    from mixed_coord.live.schemas import ros2msg_schema

    assert wanted("/robot_1/odom", "/") and wanted("/rosout", "/")
    assert wanted("/fleet_a/robot_1/odom", "/fleet_a") and wanted("/fleet_a/markers", "/fleet_a")
    assert wanted("/tf", "/fleet_a") and wanted("/tf_static", "/fleet_a")  # one TF tree for every fleet
    assert not wanted("/fleet_b/robot_1/odom", "/fleet_a") and not wanted("/fleet_ab/clock", "/fleet_a")
    assert not wanted("/robot_1/odom", "/fleet_a")
    store = make_typestore()
    assert ros2msg_schema(store, "nope_msgs/msg/Nope") is None
    # the live schema of a type is the schema record the bag writer stores for it
    with BagWriter(tmp_path / "b") as w:
        for t in (tp.ODOM_TYPE, tp.METRICS_TYPE, tp.LINK_STATS_TYPE):
            w.add_topic(f"/{t.replace('/', '_')}", t)
    from mcap.reader import make_reader

    with open(w.mcap_path, "rb") as fh:
        recorded = {s.name: s.data.decode() for s in make_reader(fh).get_summary().schemas.values()}
    assert {t: ros2msg_schema(store, t) for t in recorded} == recorded


def _layout_topics(layout: dict) -> dict:
    """Topic -> set of fields the layout reads from it (plot paths, 3D topics, the link-table script's inputs)."""
    import re

    used = {}
    for cfg in layout["configById"].values():
        for path in cfg.get("paths", []):
            topic, _, field = path["value"].partition(".")
            used.setdefault(topic, set()).add(field)
        for topic in cfg.get("topics", {}):
            used.setdefault(topic, set())
    for node in layout["userNodes"].values():
        inputs = re.search(r"export const inputs = \[([^\]]*)\]", node["sourceCode"]).group(1)
        for topic in re.findall(r'"([^"]+)"', inputs):
            used.setdefault(topic, set()).update(re.findall(r"m\.(\w+)", node["sourceCode"]))
    return used


def test_layout_shows_the_fleet_metrics_errors_and_link_stats():
    from mixed_coord.bag.types import make_typestore

    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    assert set(panels) == set(_mosaic_leaves(layout["layout"]))  # every panel is placed, none is missing
    (three_d,) = [cfg for pid, cfg in panels.items() if pid.startswith("3D!")]
    assert three_d["followTf"] == tp.WORLD_FRAME
    plots = [p["value"] for pid, cfg in panels.items() if pid.startswith("Plot!") for p in cfg["paths"]]
    assert f"{METRICS}.p_form" in plots
    for i in range(1, 5):
        assert {f"{tp.robot_topic(i, 'tracking_error')}.{c}" for c in ("e_x", "e_y", "e_theta")} <= set(plots)
    (table,) = [cfg for pid, cfg in panels.items() if pid.startswith("Table!")]
    (script,) = layout["userNodes"].values()
    assert f'export const output = "{table["topicPath"].rsplit(".", 1)[0]}"' in script["sourceCode"]
    # every topic the layout reads (but the 3D panel's markers, from the graph's visualization) is a graph topic,
    # and every field it reads is a field of that topic's type
    types = {tp.METRICS_TOPIC: tp.METRICS_TYPE}
    for i in range(1, 5):
        types.update({tp.robot_topic(i, name): t for name, t in tp.ROBOT_TOPICS.items()})
        types[tp.robot_link_stats_topic(i)] = tp.LINK_STATS_TYPE
    store = make_typestore()
    for topic, fields in _layout_topics(layout).items():
        if topic == "/markers":
            continue
        assert topic in types, topic
        names = {name for name, _ in store.fielddefs[types[topic]][1]}
        assert fields <= names, (topic, fields - names)


def _mosaic_leaves(node):
    if isinstance(node, str):
        return [node]
    return _mosaic_leaves(node["first"]) + _mosaic_leaves(node["second"])


# --- /tf and markers: they come with the graph's visualization (tf and a MarkerArray per fleet) ------------------


def test_view_streams_tf_and_markers_and_the_layout_shows_them(bag, tmp_path):
    """Waits on the graph's /tf (tf2_msgs/TFMessage) and <fleet>/markers (visualization_msgs/MarkerArray) in the
    bags (``result_to_bag`` and the supervisor's recording)."""
    schemas, _ = bag_records(bag)
    markers = sorted(t for t, (name, _) in schemas.items() if name == "visualization_msgs/msg/MarkerArray")
    assert schemas.get("/tf", ("",))[0] == "tf2_msgs/msg/TFMessage", sorted(schemas)
    assert markers == ["/markers"], markers
    layout = json.loads(LAYOUT.read_text())
    (three_d,) = [cfg for pid, cfg in layout["configById"].items() if pid.startswith("3D!")]
    assert three_d["topics"]["/markers"]["visible"]

    info = tmp_path / "tf.json"
    child = start_view(bag, info)
    try:
        c, _ = connect(child, info)
        with c:
            c.subscribe(["/tf", *markers, ODOM])
            assert c.wait_for(
                lambda: (
                    len(c.messages["/tf"]) >= 5 and all(len(c.messages[m]) >= 2 for m in markers) and c.messages[ODOM]
                ),
                20,
            ), child.describe()
            assert_tf_and_markers(c, markers, exact_odom=True)
    finally:
        child.close()


@pytest.mark.ros
def test_launch_live_on_a_busy_port_exits_2_before_any_node_starts(tmp_path, capsys):
    out = tmp_path / "run"
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        assert main(["launch", "paper", "--live", "--port", str(port), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(
        f"mixed-coord: error: --port: invalid value '127.0.0.1:{port}'; the live view cannot listen on 127.0.0.1:{port}"
    ), err
    assert "Address already in use" in err[0]
    assert not (out / "graph.json").exists() and not (out / "bag").exists()  # no node was started
