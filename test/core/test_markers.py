"""The fleet's view as plain data (core.markers): frames, link states, glyphs, ids and counts.

Independent references: hand-computed frame names, states and geometry (the
arrow's middle on the robot, the link arrow's shaft along the sender ->
receiver direction and to its right), non-unit sampling times.
"""

import math

import numpy as np
import pytest

from mixed_coord.core import markers as mk
from mixed_coord.core.scenario import load_scenario


@pytest.fixture(scope="module")
def sc():
    return load_scenario(
        "paper", {"time.steps": 50, "perturbations": [], "robots.types": "u-o-m-c", "communication.topology": "ring"}
    )


def test_frames_and_transforms_of_a_fleet():
    q = [(1.0, 2.0, 0.5), (-1.5, 0.25, 4.0)]
    qr = [(1.1, 2.1, 0.4), (-1.4, 0.2, 3.9)]
    body, ref = mk.robot_frames(2, "fleet_a/")
    assert body == ["fleet_a/robot_1/base_link", "fleet_a/robot_2/base_link"]
    assert ref == ["fleet_a/robot_1/reference", "fleet_a/robot_2/reference"]
    assert mk.robot_frames(1) == (["robot_1/base_link"], ["robot_1/reference"])
    tfs = mk.transforms(q, qr, body, ref)
    assert [(t.parent, t.child) for t in tfs] == [("map", body[0]), ("map", body[1]), ("map", ref[0]), ("map", ref[1])]
    assert [(t.x, t.y, t.theta) for t in tfs] == q + qr
    # robot 2's poses come in its driver's odometry frame: map -> odom (identity), odom -> base_link
    tfs = mk.transforms(q, qr, body, ref, pose_frames=["map", "fleet_a/robot_2/odom"])
    assert [(t.parent, t.child) for t in tfs] == [
        ("map", body[0]),
        ("map", "fleet_a/robot_2/odom"),
        ("fleet_a/robot_2/odom", body[1]),
        ("map", ref[0]),
        ("map", ref[1]),
    ]
    assert tfs[1][2:] == (0.0, 0.0, 0.0) and tfs[2][2:] == q[1]
    live = mk.transforms(q, qr, body, ref, pose_frames=["map", "fleet_a/robot_2/odom"], driver_edges=False)
    assert [(t.parent, t.child) for t in live] == [
        ("map", body[0]),
        ("map", "fleet_a/robot_2/odom"),
        ("map", ref[0]),
        ("map", ref[1]),
    ]


@pytest.mark.parametrize(
    "k,held,delay,policy,max_age,want",
    [
        (10, -1, 0, "hold", None, mk.LOST),  # nothing held yet
        (10, 10, 0, "hold", None, mk.FRESH),  # this very sample
        (10, 9, 0, "hold", None, mk.DELAYED),  # d + 1 (the slack)
        (10, 8, 0, "hold", None, mk.STALE),
        (10, 7, 3, "hold", None, mk.DELAYED),  # d = 3: exactly the nominal delay
        (10, 6, 3, "hold", None, mk.DELAYED),  # d + 1
        (10, 5, 3, "hold", None, mk.STALE),  # d + 2
        (10, 5, 3, "drop-after-age", 5, mk.STALE),  # age 5 <= max_age: kept, but stale
        (10, 4, 3, "drop-after-age", 5, mk.LOST),  # age 6 > max_age: the policy drops it
        (10, 4, 3, "predict", None, mk.STALE),
    ],
)
def test_link_state(k, held, delay, policy, max_age, want):
    assert mk.link_state(k, held, delay, policy, max_age) == want


def test_link_states_of_every_link():
    assert mk.link_states(20, [20, 18, -1, 2], [0, 2, 1, 1]) == [mk.FRESH, mk.DELAYED, mk.LOST, mk.STALE]
    assert mk.LINK_STATES[mk.FRESH] == "fresh" and mk.LINK_STATES[mk.LOST] == "lost"


def test_rates_lifetimes_and_trails_with_a_non_unit_sampling_time():
    ts = 0.004
    assert mk.viz_every(ts, 10.0) == 25 and mk.viz_every(ts, 1000.0) == 1 and mk.viz_every(ts, 0.0) == 0
    assert [k for k in range(120) if mk.viz_sample(k, 25, 119)] == [0, 25, 50, 75, 100, 119]
    assert not any(mk.viz_sample(k, 0, 119) for k in range(120))
    assert mk.marker_lifetime_s(ts, 25) == 0.5  # 3 periods = 0.3 s < the minimum
    assert mk.marker_lifetime_s(0.05, 10) == pytest.approx(1.5)  # 3 periods of 0.5 s
    # trail points every 0.1 s over 2 s: 21 points
    assert mk.trail_every(ts, 25) == 1 and mk.trail_length(ts, 25) == 21
    assert mk.trail_every(0.01, 2) == 5 and mk.trail_length(0.01, 2) == 21


def _markers(sc, q, qr, e, states=None, trails=None):
    links = sc.topology.links
    states = [mk.DELAYED] * len(links) if states is None else states
    trails = [[mk.trail_point(x, y) for x, y in [(0.0, 0.0), (p[0], p[1])]] for p in q] if trails is None else trails
    return mk.scene_markers(sc.models, q, qr, e, trails, links, states, lifetime_s=0.7)


def test_markers_namespaces_ids_counts_and_glyphs(sc):
    m = sc.m
    q = np.array([(0.5, 0.0, 0.3), (-0.25, 0.43, 2.0), (-0.25, -0.43, -1.0), (0.0, 0.0, 3.5)])
    qr = q + 0.05
    e = [(0.003, -0.004, 0.02)] * m
    got = _markers(sc, q, qr, e)
    assert len(got) == 4 * m + 2
    assert [(x.ns, x.id) for x in got] == (
        [("robots", i) for i in range(1, m + 1)]
        + [("headings", 0)]
        + [("references", i) for i in range(1, m + 1)]
        + [("trails", i) for i in range(1, m + 1)]
        + [("errors", i) for i in range(1, m + 1)]
        + [("links", 0)]
    )
    assert all(x.lifetime_s == 0.7 for x in got)
    by = {(x.ns, x.id): x for x in got}
    # u-o-m-c: arrow, disc, disc, box
    assert [by["robots", i].type for i in range(1, 5)] == [mk.ARROW, mk.CYLINDER, mk.CYLINDER, mk.CUBE]
    for i in range(m):
        g = by["robots", i + 1]
        assert g.theta == q[i, 2]
        cx, cy = g.x, g.y
        if g.type == mk.ARROW:  # an arrow starts at its pose: its middle is on the robot
            cx += 0.5 * g.scale[0] * math.cos(g.theta)
            cy += 0.5 * g.scale[0] * math.sin(g.theta)
        assert (cx, cy) == pytest.approx(tuple(q[i, :2]), abs=1e-15)
        r = by["references", i + 1]
        assert r.type == mk.ARROW and r.theta == qr[i, 2] and r.color[3] < 1.0
        rx = r.x + 0.5 * r.scale[0] * math.cos(r.theta)
        ry = r.y + 0.5 * r.scale[0] * math.sin(r.theta)
        assert (rx, ry) == pytest.approx(tuple(qr[i, :2]), abs=1e-15)
        t = by["errors", i + 1]
        assert t.type == mk.TEXT_VIEW_FACING and (t.x, t.y) == tuple(q[i, :2])
        assert t.text == f"robot_{i + 1}: |e|     5.0 mm, e_theta   +1.1 deg"
        assert by["trails", i + 1].points[-1][:2] == tuple(q[i, :2])
    h = by["headings", 0]
    assert h.type == mk.LINE_LIST and len(h.points) == 2 * m
    for i in range(m):  # from the centre along the heading
        (x0, y0, _), (x1, y1, _) = h.points[2 * i], h.points[2 * i + 1]
        assert (x0, y0) == tuple(q[i, :2])
        assert math.atan2(y1 - y0, x1 - x0) == pytest.approx(math.remainder(q[i, 2], 2 * math.pi))


def test_link_arrows_run_from_sender_to_receiver_right_of_their_direction(sc):
    q = np.array([(0.5, 0.0, 0.0), (-0.25, 0.43, 0.0), (-0.25, -0.43, 0.0), (1.0, 1.0, 0.0)])
    links = sc.topology.links
    states = [n % 4 for n in range(len(links))]
    lk = _markers(sc, q, q, [(0.0, 0.0, 0.0)] * 4, states=states)[-1]
    assert lk.ns == "links" and lk.type == mk.LINE_LIST and len(lk.points) == 6 * len(links)
    assert lk.colors == tuple(c for n in range(len(links)) for c in [mk.LINK_COLOURS[states[n]]] * 6)
    segs = mk.link_segments(lk)
    assert len(segs) == len(links)

    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    for (r, s), (a, b, _) in zip(links, segs):
        d = q[r, :2] - q[s, :2]
        u = d / np.linalg.norm(d)
        v = np.subtract(b, a)
        assert np.dot(v, u) > 0 and abs(cross(u, v)) < 1e-12  # along sender -> receiver
        assert cross(u, np.subtract(a, q[s, :2])) == pytest.approx(-0.025)  # 2.5 cm to its right
    assert segs[0][2] == mk.LINK_COLOURS[states[0]]


def test_error_text_and_short_trails(sc):
    assert mk.error_text(3, (0.0, 0.0125, -math.pi / 2)) == "robot_3: |e|    12.5 mm, e_theta  -90.0 deg"
    assert len(mk.error_text(3, (1.5, 2.0, 0.1))) == len(mk.error_text(3, (0.0, 0.0, 0.0)))
    assert mk.error_text(1, (math.nan, 0.0, 0.0)) == "robot_1: no error"
    q = np.zeros((4, 3))
    got = _markers(sc, q, q, [(0.0, 0.0, 0.0)] * 4, trails=[(), (mk.trail_point(1.0, 2.0),), (), ()])
    trails = [x for x in got if x.ns == "trails"]
    assert trails[1].points == ((1.0, 2.0, 0.005),) * 2  # a LINE_STRIP needs two points
    assert trails[0].points == ((0.0, 0.0, 0.005),) * 2  # none yet: the robot's position
