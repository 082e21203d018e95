"""Result -> bag -> Result, read back three ways (open_bag, rosbags' AnyReader, mcap + mcap_ros2).

The references: the in-process Result itself (the round trip must give it
back), closed forms of the message contents (quaternion of θ, stamps t_k, the
sender sample k − d of a held neighbour value), core.metrics on the Result
for the recorded metrics, and the two independent decoders agreeing.
"""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from mixed_coord.bag.convert import bag_markers, bag_to_result, recorded_topics, result_to_bag
from mixed_coord.bag.reader import open_bag
from mixed_coord.bag.writer import BagWriter
from mixed_coord.core import topics as tp
from mixed_coord.core.errors import ConfigError
from mixed_coord.core.geometry import wrap_angle
from mixed_coord.core.markers import DELAYED, LINK_COLOURS, LOST, VIZ_RATE_HZ, viz_every, viz_sample
from mixed_coord.core.metrics import coupling_power, lyapunov, p_form, pair_distance_errors
from mixed_coord.core.scenario import load_scenario, scenario_from_dict

EXACT = ("t", "e", "twists", "coupling", "received", "links")


def assert_same_result(back, orig):
    for name in EXACT:
        a, b = getattr(orig, name), getattr(back, name)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name
    for name in ("q", "q_ref"):
        a, b = getattr(orig, name), getattr(back, name)
        assert np.array_equal(a[..., :2], b[..., :2]), name
        assert np.max(np.abs(wrap_angle(a[..., 2] - b[..., 2]))) < 1e-12, name
    np.testing.assert_allclose(back.inputs, orig.inputs, rtol=1e-12, atol=1e-14)


def test_round_trip_gives_the_result_back(short_run, short_bag):
    sc, orig = short_run
    back = bag_to_result(short_bag)
    assert_same_result(back, orig)
    assert np.max(np.abs(back.q[..., 2] - orig.q[..., 2])) < 1e-12  # anchored: not only modulo 2π
    assert np.max(np.abs(np.diff(back.q[..., 2], axis=0))) < 0.5  # continuous
    assert back.meta["scenario"] == orig.meta["scenario"] and back.meta["types"] == orig.meta["types"]
    assert (back.meta["status"], back.meta["message"], back.meta["engine"], back.meta["gaps"]) == (
        "completed",
        "",
        "reference",
        {},
    )
    assert back.completed


def test_headings_beyond_pi_stay_continuous(tmp_path):
    from mixed_coord.sim.engine import simulate

    # robot 2 (a unicycle) spins 8 rad/s for 0.7 s: its θ passes π and stays a turn away.
    sc = load_scenario(
        "paper",
        {
            "time.steps": 150,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 20, "stop_step": 90, "twist": [0.2, 0, 8.0]}
            ],
        },
    )
    orig = simulate(sc)
    assert orig.q[:, 1, 2].max() > math.pi + 1.0
    back = bag_to_result(result_to_bag(orig, sc, tmp_path / "spin"))
    assert_same_result(back, orig)
    assert np.max(np.abs(back.q[..., 2] - orig.q[..., 2])) < 1e-12


def test_message_counts_and_stamps_with_rosbags(short_run, short_bag):
    from rosbags.rosbag2 import Reader

    sc, orig = short_run
    T = orig.q.shape[0]
    expected = {SCEN: 1 for SCEN in ["/mixed_coord/scenario"]}
    expected.update({tp.CLOCK_TOPIC: T, tp.METRICS_TOPIC: T})
    for i in range(1, sc.m + 1):
        expected.update({tp.robot_topic(i, n): T for n in ("odom", "reference", "tracking_error")})
        expected.update({tp.robot_topic(i, n): T - 1 for n in ("cmd_vel", "coupling", "neighbour_errors")})
    every = viz_every(sc.ts_s, VIZ_RATE_HZ)
    expected.update({tp.TF_TOPIC: T, tp.MARKERS_TOPIC: len([k for k in range(T) if viz_sample(k, every, T - 1)])})
    with Reader(short_bag) as r:
        assert {c.topic: c.msgcount for c in r.connections} == expected
        assert {c.topic: c.msgtype for c in r.connections} == {k: v[0] for k, v in recorded_topics(sc.m).items()}
        times = {}
        for c, t, _ in r.messages():
            times.setdefault(c.topic, []).append(t)
    ts_ns = [round(k * sc.ts_s * 1e9) for k in range(T)]
    assert times["/robot_3/odom"] == ts_ns and times["/robot_3/cmd_vel"] == ts_ns[:-1]
    assert times["/mixed_coord/scenario"] == [0]


def test_tf_and_markers_with_rosbags_anyreader(short_run, short_bag):
    """The exported bag's /tf holds every robot's pose and reference at every sample, its markers the glyphs
    at the poses and the links' states (d = 3: lost until sample 3, then delayed), read by rosbags alone."""
    from rosbags.highlevel import AnyReader

    sc, orig = short_run
    T, m = orig.q.shape[0], sc.m
    with AnyReader([Path(short_bag)]) as r:
        conns = [c for c in r.connections if c.topic in (tp.TF_TOPIC, tp.MARKERS_TOPIC)]
        got = {}
        for c, t, raw in r.messages(connections=conns):
            got.setdefault(c.topic, []).append((t, r.deserialize(raw, c.msgtype)))
    assert [t for t, _ in got[tp.TF_TOPIC]] == [round(k * sc.ts_s * 1e9) for k in range(T)]
    for k, (_, tf) in enumerate(got[tp.TF_TOPIC]):
        assert [(x.header.frame_id, x.child_frame_id) for x in tf.transforms] == [
            ("map", f"robot_{i}/base_link") for i in range(1, m + 1)
        ] + [("map", f"robot_{i}/reference") for i in range(1, m + 1)]
        for i in range(m):
            for x, q in ((tf.transforms[i], orig.q[k, i]), (tf.transforms[m + i], orig.q_ref[k, i])):
                tr, rot = x.transform.translation, x.transform.rotation
                assert (tr.x, tr.y, tr.z) == (q[0], q[1], 0.0)
                assert (rot.x, rot.y, rot.z, rot.w) == (0.0, 0.0, math.sin(q[2] / 2), math.cos(q[2] / 2))
    every = viz_every(sc.ts_s, VIZ_RATE_HZ)
    marks = got[tp.MARKERS_TOPIC]
    assert [t for t, _ in marks] == [round(k * sc.ts_s * 1e9) for k in range(T) if viz_sample(k, every, T - 1)]
    for t, arr in marks:
        k = round(t / (sc.ts_s * 1e9))
        assert len(arr.markers) == 4 * m + 2
        robots = [x for x in arr.markers if x.ns == "robots"]
        for i, g in enumerate(robots):
            assert g.id == i + 1 and g.header.frame_id == "map"
            th = 2 * math.atan2(g.pose.orientation.z, g.pose.orientation.w)
            cx = g.pose.position.x + (0.5 * g.scale.x * math.cos(th) if g.type == 0 else 0.0)
            cy = g.pose.position.y + (0.5 * g.scale.x * math.sin(th) if g.type == 0 else 0.0)
            assert (cx, cy) == pytest.approx(tuple(orig.q[k, i, :2]), abs=1e-12)
        links = arr.markers[-1]
        states = {(round(c.r, 2), round(c.g, 2)) for c in links.colors}
        want = LINK_COLOURS[LOST] if k < 3 else LINK_COLOURS[DELAYED]
        assert states == {(round(want[0], 2), round(want[1], 2))}, k


def test_message_values_with_rosbags_anyreader(short_run, short_bag):
    from rosbags.highlevel import AnyReader

    sc, orig = short_run
    T = orig.q.shape[0]
    with AnyReader([Path(short_bag)]) as r:
        conns = [
            c
            for c in r.connections
            if c.topic in ("/robot_3/odom", "/robot_1/reference", "/mixed_coord/scenario", "/robot_4/coupling")
        ]
        got = {}
        for c, t, raw in r.messages(connections=conns):
            got.setdefault(c.topic, []).append((t, r.deserialize(raw, c.msgtype)))
    odom = got["/robot_3/odom"]
    for k in (0, 57, T - 1):
        t, o = odom[k]
        assert t == o.header.stamp.sec * 10**9 + o.header.stamp.nanosec == round(k * sc.ts_s * 1e9)
        assert (o.header.frame_id, o.child_frame_id) == ("map", "robot_3/base_link")
        x, y, th = orig.q[k, 2]
        ori = o.pose.pose.orientation
        assert (o.pose.pose.position.x, o.pose.pose.position.y) == (x, y)
        assert (ori.x, ori.y, ori.z, ori.w) == (0.0, 0.0, math.sin(th / 2), math.cos(th / 2))
        tw = o.twist.twist
        want = orig.twists[k, 2] if k < T - 1 else np.zeros(3)
        assert (tw.linear.x, tw.linear.y, tw.angular.z) == tuple(want)
        assert not o.pose.covariance.any()
    ref = got["/robot_1/reference"][100][1]
    assert (ref.header.frame_id, ref.pose.position.x, ref.pose.position.y) == ("map", *orig.q_ref[100, 0, :2])
    cp = got["/robot_4/coupling"][60][1]
    assert (cp.header.frame_id, cp.vector.x, cp.vector.y, cp.vector.z) == ("map", *orig.coupling[60, 3], 0.0)
    ((_, scen),) = got["/mixed_coord/scenario"]
    assert scenario_from_dict(yaml.safe_load(scen.data)).data == sc.data


def mcap_messages(bag, topics):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (path,) = Path(bag).glob("*.mcap")
    out = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        counts = reader.get_summary().statistics.channel_message_counts
        chans = reader.get_summary().channels
        for _, ch, m, d in reader.iter_decoded_messages(topics=topics):
            out.setdefault(ch.topic, []).append((m.log_time, d))
    return out, {chans[c].topic: n for c, n in counts.items()}


def test_tracking_and_neighbour_errors_with_mcap(short_run, short_bag):
    sc, orig = short_run
    T, d = orig.q.shape[0], sc.link_delay_steps[0]
    assert set(sc.link_delay_steps) == {3}
    topics = ["/robot_1/tracking_error", "/robot_2/tracking_error", "/robot_2/neighbour_errors"]
    got, counts = mcap_messages(short_bag, topics)
    assert counts["/robot_2/neighbour_errors"] == T - 1 and counts["/formation/metrics"] == T
    for robot, frame, frame_id in ((1, 1, "map"), (2, 0, "robot_2/base_link")):
        msgs = got[f"/robot_{robot}/tracking_error"]
        assert [m.sample_index for _, m in msgs] == list(range(T)) == [m.sequence for _, m in msgs]
        for k in (0, 80, T - 1):
            m = msgs[k][1]
            assert (m.robot_id, m.frame, m.header.frame_id) == (robot, frame, frame_id)
            assert (m.e_x, m.e_y, m.e_theta) == tuple(orig.e[k, robot - 1])
    links = [tuple(lk) for lk in orig.links]
    for k, (t, ne) in enumerate(got["/robot_2/neighbour_errors"]):
        assert (ne.receiver, ne.sample_index, t) == (2, k, round(k * sc.ts_s * 1e9))
        if k < d:
            assert ne.errors == []
            continue
        assert [x.robot_id for x in ne.errors] == [1, 3, 4]
        for x in ne.errors:
            s = x.robot_id - 1
            assert (x.sample_index, x.sequence) == (k - d, k - d)
            assert (x.e_x, x.e_y) == tuple(orig.received[k, links.index((1, s))])
            assert (x.e_x, x.e_y, x.e_theta) == tuple(orig.e[k - d, s])  # as-measured sharing
            assert x.frame == (0 if sc.types[s] == "unicycle" else 1)


def test_rosbags_and_mcap_decode_the_same_values(short_bag):
    topics = ["/robot_3/neighbour_errors", "/formation/metrics", "/robot_1/odom"]
    via_mcap, _ = mcap_messages(short_bag, topics)
    via_rosbags = {}
    for m in open_bag(short_bag, topics=topics):
        via_rosbags.setdefault(m.topic, []).append((m.log_time_ns, m.message))
    assert {k: len(v) for k, v in via_mcap.items()} == {k: len(v) for k, v in via_rosbags.items()}
    for (t1, a), (t2, b) in zip(via_mcap["/robot_3/neighbour_errors"], via_rosbags["/robot_3/neighbour_errors"]):
        assert t1 == t2 and a.sample_index == b.sample_index
        assert [(x.robot_id, x.sample_index, x.e_x, x.e_y, x.e_theta) for x in a.errors] == [
            (x.robot_id, x.sample_index, x.e_x, x.e_y, x.e_theta) for x in b.errors
        ]
    for (t1, a), (t2, b) in zip(via_mcap["/formation/metrics"], via_rosbags["/formation/metrics"]):
        assert t1 == t2 and a.p_form == b.p_form and list(a.pair_distance_errors) == b.pair_distance_errors.tolist()
    for (t1, a), (t2, b) in zip(via_mcap["/robot_1/odom"], via_rosbags["/robot_1/odom"]):
        assert t1 == t2 and a.pose.pose.position.x == b.pose.pose.position.x
        assert a.pose.pose.orientation.z == b.pose.pose.orientation.z


def test_recorded_metrics_equal_core_metrics(short_run, short_bag):
    sc, orig = short_run
    T = orig.q.shape[0]
    fm = [m.message for m in open_bag(short_bag, topics=[tp.METRICS_TOPIC])]
    assert [m.sample_index for m in fm] == list(range(T)) and fm[-1].samples == T
    assert fm[-1].p_form == pytest.approx(p_form(orig.q, orig.q_ref), rel=1e-12, abs=0)
    assert fm[10].p_form == pytest.approx(p_form(orig.q[:11], orig.q_ref[:11]), rel=1e-12, abs=0)
    assert fm[0].pair_i.tolist() == [1, 1, 1, 2, 2, 3] and fm[0].pair_j.tolist() == [2, 3, 4, 3, 4, 4]
    np.testing.assert_array_equal(fm[42].pair_distance_errors, pair_distance_errors(orig.q[42], orig.q_ref[42]))
    assert fm[42].lyapunov_v == lyapunov(orig.e[42])
    assert fm[42].coupling_power == coupling_power(orig.e[42:43], orig.coupling[42:43])[0]
    assert math.isnan(fm[-1].coupling_power)  # no command at the last sample
    assert (fm[7].header.frame_id, fm[7].header.stamp.nanosec) == ("map", 70_000_000)


def copy_bag_without(src, dst, drop):
    """Rewrite a bag keeping the messages for which drop(topic, log_time_ns) is false."""
    from mixed_coord.bag.reader import bag_info

    info = bag_info(src)
    with BagWriter(dst, custom_data=info["custom_data"]) as w:
        for t in info["topics"]:
            w.add_topic(t["name"], t["type"], t["offered_qos_profiles"])
        for m in open_bag(src, raw=True):
            if not drop(m.topic, m.log_time_ns):
                w.write(m.topic, m.message, m.log_time_ns)
    return dst


def test_a_gap_is_nan_filled_and_recorded(short_run, short_bag, tmp_path):
    sc, orig = short_run
    ns = round(sc.ts_s * 1e9)
    bag = copy_bag_without(
        short_bag, tmp_path / "gap", lambda topic, t: topic.startswith("/robot_2/") and 100 * ns <= t <= 120 * ns
    )
    back = bag_to_result(bag)
    assert back.meta["gaps"] == {2: [(100, 120)]}
    assert back.meta["status"] == "incomplete" and "robot 2 100..120" in back.meta["message"]
    assert np.isnan(back.q[100:121, 1]).all() and np.isnan(back.twists[100:121, 1]).all()
    assert np.isnan(back.received[100:121, 3:6]).all()  # robot 2's held values (links 3..5)
    keep = np.ones(back.q.shape[0], bool)
    keep[100:121] = False
    assert np.array_equal(back.q[keep, 1, :2], orig.q[keep, 1, :2])
    assert np.array_equal(back.e[:, [0, 2, 3]], orig.e[:, [0, 2, 3]])
    # θ stays unwrapped and continuous across the gap.
    assert np.max(np.abs(back.q[keep, 1, 2] - orig.q[keep, 1, 2])) < 1e-12


def test_samples_are_attributed_by_stamp_whatever_the_log_times(short_run, short_bag, tmp_path):
    """A real-time recorder logs messages when it handles them: a stalled one logs a burst of samples at
    one instant, and every log time is off by its own latency. The Result must not change."""
    from mixed_coord.bag.reader import bag_info

    sc, orig = short_run
    ns = round(sc.ts_s * 1e9)
    rng = np.random.default_rng(7)
    info = bag_info(short_bag)
    dst = tmp_path / "late"
    with BagWriter(dst, custom_data=info["custom_data"]) as w:
        for t in info["topics"]:
            w.add_topic(t["name"], t["type"], t["offered_qos_profiles"])
        for m in open_bag(short_bag, raw=True):
            log = m.log_time_ns
            if 100 * ns <= log <= 130 * ns:
                log = 131 * ns + 3 * ns // 10  # a 0.3 s stall: samples 100..130 handled at once
            else:
                log += int(rng.integers(0, 4 * ns))  # up to four samples of latency, different per message
            w.write(m.topic, m.message, log)
    back = bag_to_result(dst)
    assert back.meta["gaps"] == {} and back.meta["status"] == "completed", back.meta
    assert_same_result(back, orig)


def test_a_truncated_bag_still_converts(short_run, short_bag, tmp_path):
    sc, orig = short_run
    bag = tmp_path / "cut"
    bag.mkdir()
    shutil.copy(Path(short_bag) / "metadata.yaml", bag)
    (src,) = Path(short_bag).glob("*.mcap")
    data = src.read_bytes()
    (bag / src.name).write_bytes(data[: int(len(data) * 0.6)])
    back = bag_to_result(bag)
    T = back.q.shape[0]
    assert 10 < T < orig.q.shape[0]
    assert back.meta["status"] == "incomplete" and "did not close" in back.meta["message"]
    ok = np.isfinite(back.q[..., 0])
    assert np.array_equal(back.q[..., :2][ok], orig.q[:T, ..., :2][ok])


def test_a_bag_without_scenario_needs_one(short_run, short_bag, tmp_path):
    sc, orig = short_run
    bag = copy_bag_without(short_bag, tmp_path / "noscen", lambda topic, t: topic == "/mixed_coord/scenario")
    with pytest.raises(ConfigError, match="records no /mixed_coord/scenario"):
        bag_to_result(bag)
    assert_same_result(bag_to_result(bag, scenario=sc), orig)


def test_result_to_bag_refuses_another_scenario(short_run, tmp_path):
    sc, orig = short_run
    other = load_scenario(
        "paper",
        {
            "time.steps": 300,
            "perturbations": [],
            "robots.types": "u-u-u",
            "robots.initial_offsets_m": [[0, 0]] * 3,
            "reference.formation": {"kind": "line"},
            "communication.topology": "complete",
        },
    )
    with pytest.raises(ConfigError, match="3 robots"):
        result_to_bag(orig, other, tmp_path / "x")
    fewer = load_scenario("paper", {"time.steps": 200, "perturbations": []})
    with pytest.raises(ConfigError, match="time grid"):
        result_to_bag(orig, fewer, tmp_path / "y")


def test_world_frame_sharing_round_trip(tmp_path):
    """Bags carry what robots share (R(θ) e for unicycles with world-frame sharing); the Result gets e back."""
    import numpy as np

    from mixed_coord.bag.convert import bag_to_result, result_to_bag
    from mixed_coord.bag.reader import open_bag
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.core.step import shared_errors
    from mixed_coord.sim.engine import simulate

    sc = load_scenario(
        "paper",
        {
            "time.steps": 120,
            "perturbations": [],
            "coupling.sharing": "world-frame",
            "robots.types": "u-o-u-o",
            "communication.tau_s": 0.02,
        },
    )
    r = simulate(sc)
    result_to_bag(r, sc, tmp_path / "b")
    sent = shared_errors(r.e, r.q[..., 2], sc.body_frame[None, :], sc.sharing)
    n = 0
    for msg in open_bag(tmp_path / "b", ["/robot_1/tracking_error", "/robot_2/tracking_error"]):
        te = msg.message
        assert (te.e_x, te.e_y) == tuple(sent[te.sample_index, te.robot_id - 1])
        n += 1
    assert n == 2 * 121
    assert not np.allclose(sent[..., 0, :], r.e[..., 0, :2])  # the rotation is not the identity here
    back = bag_to_result(tmp_path / "b")
    np.testing.assert_allclose(back.e, r.e, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.received, r.received)


def test_bag_markers_give_back_the_view_and_draw(short_run, short_bag, tmp_path):
    """bag_markers: the array at (or before) a sample as plain markers, equal to core.markers' own for the
    Result's poses (from_message inverts the messages); plotting.scene_figure draws them."""
    from mixed_coord.core import markers as mk
    from mixed_coord.plotting import scene_figure

    sc, orig = short_run
    k, got = bag_markers(short_bag, 57)
    assert k == 50
    want = {
        (x.ns, x.id): x
        for x in mk.scene_markers(
            sc.models,
            orig.q[k],
            orig.q_ref[k],
            orig.e[k],
            [()] * sc.m,
            sc.topology.links,
            [mk.DELAYED] * len(sc.topology.links),
            0.5,
        )
    }
    assert [(x.ns, x.id) for x in got] == list(want)
    for x in got:
        w = want[x.ns, x.id]
        assert (x.type, x.text, x.lifetime_s) == (w.type, w.text, w.lifetime_s)
        if x.ns in ("robots", "references", "errors"):
            assert (x.x, x.y, x.z) == pytest.approx((w.x, w.y, w.z), abs=1e-12)
            assert math.remainder(x.theta - w.theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        if x.ns == "links":
            np.testing.assert_allclose(x.points, w.points, rtol=0, atol=1e-12)
    assert bag_markers(short_bag)[0] == orig.q.shape[0] - 1
    with pytest.raises(ConfigError):
        bag_markers(short_bag, -1)
    (png,) = scene_figure(got, tmp_path / "view.png", title="t = 0.5 s")
    assert png.stat().st_size > 10_000
