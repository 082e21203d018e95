"""The live view of a running graph (``mixed-coord launch --live``) and of its bag (``mixed-coord view BAG``), seen
by a client that speaks the Foxglove WebSocket protocol (test/foxglove_client.py: websockets, not foxglove-sdk) and
decodes every payload with the schema the server advertised, registered into an empty rosbags typestore.

One real-time launch (module fixture) serves every test here: the client connects to the bridge as soon as the
launch announces it (``live.json``), subscribes to the topics it wants as they are advertised, and collects until the
run ends. /tf and the markers come from the graph's visualization; their assertions are in test functions of their
own. Every wait is bounded; the launch child is stopped by its pid, and the bridge by the launch (checked).
"""

import json
import math
import sys
import time
from types import SimpleNamespace

import pytest

from foxglove_client import SUBPROTOCOLS, FoxgloveClient, assert_tf_and_markers
from graph_util import assert_no_node_left, pid_alive, start_launch, write_scenario
from mixed_coord.core import topics as tp
from rosutil import ChildProcess, private_domain, wait_until

pytestmark = pytest.mark.ros

STEPS = 1000  # 10 s of real time at Ts = 0.01 s
ODOM, METRICS, TF = tp.robot_topic(1, "odom"), tp.METRICS_TOPIC, "/tf"
MARKER_TYPE = "visualization_msgs/msg/MarkerArray"
ENOUGH = 20  # messages of each wanted topic


def _wanted(c: FoxgloveClient) -> list:
    return [ODOM, METRICS, TF, *c.topics_of_type(MARKER_TYPE)]


def _collect(c: FoxgloveClient, until, timeout_s: float) -> None:
    """Subscribe to the wanted topics as they are advertised and receive until ``until()`` or the deadline."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not c.closed and not until():
        c.subscribe(_wanted(c))
        c.poll(0.1)


def _enough(c: FoxgloveClient) -> bool:
    markers = c.topics_of_type(MARKER_TYPE)
    return bool(markers) and all(len(c.messages[t]) >= ENOUGH for t in [ODOM, METRICS, TF, *markers])


@pytest.fixture(scope="module")
def live_run(ros_env, tmp_path_factory):
    env = dict(ros_env, ROS_DOMAIN_ID=str(private_domain()))
    tmp = tmp_path_factory.mktemp("live")
    sc = write_scenario(tmp / "in.yaml", {"time.steps": STEPS, "perturbations": []})
    out = tmp / "run"
    child = start_launch(out, env, sc, "--mode", "realtime", "--start-delay", 2, "--live", "--port", 0, name="live")
    client = None
    try:
        assert wait_until(lambda: (out / "live.json").is_file() or child.child.proc.poll() is not None, 120), (
            child.describe()
        )
        assert (out / "live.json").is_file(), child.describe()
        info = json.loads((out / "live.json").read_text())
        client = FoxgloveClient(info["url"])
        _collect(client, lambda: _enough(client), STEPS * 0.01 + 120)
        client.close()
        rc = child.wait(120)
    finally:
        if client is not None:
            client.close()
        child.close()
    return SimpleNamespace(out=out, rc=rc, client=client, info=info, launch=child)


def test_a_live_launch_streams_odometry_and_metrics_decoded_with_the_advertised_schemas(live_run):
    c, launch = live_run.client, live_run.launch
    assert live_run.rc in (0, 3), launch.describe()  # 3: a real-time run with samples missing on a loaded machine
    assert c.subprotocol in SUBPROTOCOLS
    assert live_run.info["host"] == "127.0.0.1" and live_run.info["url"].startswith("ws://127.0.0.1:")
    assert c.server_info is not None and c.server_info["op"] == "serverInfo"
    for topic, schema_name in ((ODOM, tp.ODOM_TYPE), (METRICS, tp.METRICS_TYPE)):
        ch = c.channel(topic)
        assert ch is not None, sorted(x["topic"] for x in c.channels.values())
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == ("cdr", "ros2msg", schema_name)
        assert len(c.messages[topic]) >= ENOUGH, (topic, len(c.messages[topic]), launch.describe())
    # the schema is the bag writer's ros2msg text of the type, and the bag records the same type on that topic
    from mixed_coord.bag.reader import bag_info
    from mixed_coord.bag.types import make_typestore, message_definition

    assert c.channel(ODOM)["schema"] == message_definition(make_typestore(), tp.ODOM_TYPE)[0]
    recorded = {t["name"]: t["type"] for t in bag_info(live_run.out / "bag")["topics"]}
    assert recorded[ODOM] == tp.ODOM_TYPE and recorded[METRICS] == tp.METRICS_TYPE

    ks = []
    for _, payload in c.messages[ODOM]:
        odom = c.decode(ODOM, payload)
        assert odom.child_frame_id == tp.body_frame(1) and odom.header.frame_id == tp.WORLD_FRAME
        p = odom.pose.pose.position
        assert math.isfinite(p.x) and math.isfinite(p.y)
    for log_ns, payload in c.messages[METRICS]:
        m = c.decode(METRICS, payload)
        assert math.isfinite(m.p_form) and m.p_form >= 0 and m.samples >= 1
        assert len(m.pair_i) == len(m.pair_j) == len(m.pair_distance_errors) == 6  # 4 robots: 6 pairs
        ks.append(m.sample_index)
        assert abs(log_ns - time.time_ns()) < 600e9  # log time: the publisher's wall-clock send time
    assert ks == sorted(ks)  # best effort, keep last: samples may be skipped, never reordered

    # the bridge subscribed to what the client asked for, and only to that; it left with the graph
    log = (live_run.out / "logs" / "foxglove_live.log").read_text()
    stats = json.loads(
        next(line for line in log.splitlines() if line.startswith(tp.STATS_PREFIX))[len(tp.STATS_PREFIX) :]
    )
    wanted = set(_wanted(c))
    assert all(n == 0 for t, n in stats["forwarded"].items() if t not in wanted), stats
    assert stats["forwarded"][ODOM] >= len(c.messages[ODOM])
    assert not pid_alive(live_run.info["pid"])
    assert_no_node_left(live_run.out)


def test_a_live_launch_streams_tf_and_markers(live_run):
    """Waits on the graph's /tf (tf2_msgs/TFMessage) and <fleet>/markers (visualization_msgs/MarkerArray)."""
    c = live_run.client
    markers = c.topics_of_type(MARKER_TYPE)
    assert c.channel(TF) is not None and c.channel(TF)["schemaName"] == "tf2_msgs/msg/TFMessage", sorted(
        x["topic"] for x in c.channels.values()
    )
    assert markers == ["/markers"], markers
    assert len(c.messages[TF]) >= ENOUGH and all(len(c.messages[m]) >= ENOUGH for m in markers)
    assert_tf_and_markers(c, markers, exact_odom=False)


def _view(bag, info_path) -> ChildProcess:
    argv = [sys.executable, "-m", "mixed_coord.cli", "view", str(bag), "--port", "0", "--info-file", str(info_path)]
    return ChildProcess(argv, env=None, name="view")


def _view_client(live_run, tmp_path):
    """(view child, client) playing the live launch's bag, with everything wanted collected."""
    info = tmp_path / "view.json"
    child = _view(live_run.out / "bag", info)
    assert wait_until(info.is_file, 60), child.describe()
    c = FoxgloveClient(json.loads(info.read_text())["url"])
    assert c.wait_for(lambda: c.channel(ODOM) is not None, 10), child.describe()
    return child, c


def test_view_of_the_launch_bag_streams_odometry_and_metrics(live_run, tmp_path):
    child, c = _view_client(live_run, tmp_path)
    try:
        with c:
            assert {"playbackControl", "time"} <= set(c.server_info["capabilities"])
            c.subscribe([ODOM, METRICS])
            assert c.wait_for(lambda: len(c.messages[ODOM]) >= ENOUGH and len(c.messages[METRICS]) >= ENOUGH, 30), (
                child.describe()
            )
            odom = c.last(ODOM)
            assert odom.child_frame_id == tp.body_frame(1) and odom.header.frame_id == tp.WORLD_FRAME
            m = c.last(METRICS)
            assert math.isfinite(m.p_form) and m.samples >= 1
            times = [t for t, _ in c.messages[METRICS]]
            assert times == sorted(times)
        assert child.stop() == 0, child.describe()
    finally:
        child.close()


def test_view_of_the_launch_bag_streams_tf_and_markers(live_run, tmp_path):
    """Waits on the graph's /tf and markers being recorded in its bag."""
    child, c = _view_client(live_run, tmp_path)
    try:
        with c:
            markers = c.topics_of_type(MARKER_TYPE)
            topics = sorted(x["topic"] for x in c.channels.values())
            assert c.channel(TF) is not None and markers == ["/markers"], topics
            c.subscribe([TF, ODOM, *markers])
            assert c.wait_for(
                lambda: len(c.messages[TF]) >= ENOUGH and all(len(c.messages[t]) >= 2 for t in markers), 30
            ), child.describe()
            assert_tf_and_markers(c, markers, exact_odom=True)
    finally:
        child.close()
