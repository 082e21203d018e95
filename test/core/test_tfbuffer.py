"""The TF buffer (core.tfbuffer) against an independent computation: 4x4 homogeneous matrices.

The reference builds each edge's matrix from its quaternion with the textbook rotation matrix, composes
chains by matrix products and inverses (numpy), and interpolates a rotation as R0 · exp(r · log(R0ᵀ R1))
(Rodrigues, axis and angle read off the matrix), never through the buffer's own quaternion algebra.
Non-unit translations and non-trivial rotations (30°, 1.1 rad, off-axis) so that a missing factor or a
reversed composition cannot hide.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mixed_coord.core.tfbuffer import LOOKUP_FAILURES, REFUSALS, TFBuffer, TransformError

S = 1_000_000_000  # ns per s


def quat(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return (*(math.sin(angle / 2) * a), math.cos(angle / 2))


def matrix(t, q):
    """4x4 homogeneous matrix of translation t and unit quaternion q = (x, y, z, w)."""
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m


def rodrigues(axis, angle):
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def interpolated(m0, m1, r):
    """The reference interpolation: translation linear, rotation R0 exp(r log(R0ᵀ R1))."""
    rel = m0[:3, :3].T @ m1[:3, :3]
    # sin(angle) * axis from the skew part, cos(angle) from the trace: atan2 of the two keeps small angles
    # (acos of the trace alone rounds every angle below ~1.5e-8 rad to 0)
    v = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]]) / 2
    angle = math.atan2(np.linalg.norm(v), (np.trace(rel) - 1) / 2)
    out = np.eye(4)
    out[:3, 3] = m0[:3, 3] + r * (m1[:3, 3] - m0[:3, 3])
    if angle == 0.0:
        out[:3, :3] = m0[:3, :3]
        return out
    out[:3, :3] = m0[:3, :3] @ rodrigues(v / np.linalg.norm(v), r * angle)
    return out


def test_the_reference_interpolation_keeps_rotations_too_small_for_acos():
    """Half of a 2e-9 rad turn about z is 1e-9 rad: the reference itself, against the closed form."""
    m = interpolated(matrix((0, 0, 0), quat((0, 0, 1), 0.0)), matrix((0, 0, 0), quat((0, 0, 1), 2e-9)), 0.5)
    assert m[1, 0] == pytest.approx(1e-9, rel=1e-6) and m[0, 1] == pytest.approx(-1e-9, rel=1e-6)


def as_matrix(lk):
    return matrix(lk.translation, lk.rotation)


def planar(lk):
    return lk.x, lk.y, lk.yaw


MAP_ODOM = ((1.25, -0.4, 0.0), quat((0, 0, 1), math.radians(30)))
ODOM_BASE = [
    (2 * S, (0.5, 0.2, 0.0), quat((0, 0, 1), 0.4)),
    (3 * S, (0.9, 0.7, 0.0), quat((0, 0, 1), 1.1)),
    (4 * S, (1.0, 1.3, 0.0), quat((0, 0, 1), 2.9)),
]


@pytest.fixture
def robot():
    """map -> robot_1/odom (static, a localiser's offset) -> robot_1/base_link (dynamic, the driver's odometry)."""
    buf = TFBuffer(buffer_s=10.0)
    assert buf.set_transform(("map", "robot_1/odom", 0, *MAP_ODOM), static=True) is None
    for s, t, q in ODOM_BASE:
        assert buf.set_transform(("robot_1/odom", "robot_1/base_link", s, t, q)) is None
    return buf


def test_a_chain_at_a_stamp_is_the_product_of_its_matrices(robot):
    lk = robot.lookup("map", "robot_1/base_link", 3 * S)
    want = matrix(*MAP_ODOM) @ matrix(*ODOM_BASE[1][1:])
    np.testing.assert_allclose(as_matrix(lk), want, rtol=0, atol=1e-14)
    assert lk.stamp_ns == 3 * S and not lk.static
    assert planar(lk) == pytest.approx((want[0, 3], want[1, 3], math.atan2(want[1, 0], want[0, 0])), abs=1e-14)
    # the reverse lookup is the inverse
    back = robot.lookup("robot_1/base_link", "map", 3 * S)
    np.testing.assert_allclose(as_matrix(back), np.linalg.inv(want), rtol=0, atol=1e-14)


def test_between_two_stamps_each_edge_is_interpolated(robot):
    at = 2 * S + 250_000_000  # a quarter of the way from 2 s to 3 s
    lk = robot.lookup("map", "robot_1/base_link", at)
    edge = interpolated(matrix(*ODOM_BASE[0][1:]), matrix(*ODOM_BASE[1][1:]), 0.25)
    np.testing.assert_allclose(as_matrix(lk), matrix(*MAP_ODOM) @ edge, rtol=0, atol=1e-13)
    assert lk.stamp_ns == at
    # planar: the heading is 30° + the interpolated yaw 0.4 + 0.25 (1.1 - 0.4)
    assert lk.yaw == pytest.approx(math.radians(30) + 0.4 + 0.25 * 0.7, abs=1e-13)


def test_later_than_the_newest_stamp_the_chain_is_at_its_newest_common_time(robot):
    lk = robot.lookup("map", "robot_1/base_link", 7 * S)
    assert lk.stamp_ns == 4 * S  # the newest pose not later than 7 s, unextrapolated
    np.testing.assert_allclose(as_matrix(lk), matrix(*MAP_ODOM) @ matrix(*ODOM_BASE[2][1:]), rtol=0, atol=1e-14)
    # two dynamic edges: the earlier of their newest stamps
    robot.set_transform(("world", "map", 1 * S, (0.0, 0.0, 0.0), quat((0, 0, 1), 0.2)))
    robot.set_transform(("world", "map", 3 * S + 500_000_000, (0.3, 0.0, 0.0), quat((0, 0, 1), 0.2)))
    lk = robot.lookup("world", "robot_1/base_link", 7 * S)
    assert lk.stamp_ns == 3 * S + 500_000_000
    edge_wm = interpolated(matrix((0, 0, 0), quat((0, 0, 1), 0.2)), matrix((0.3, 0, 0), quat((0, 0, 1), 0.2)), 1.0)
    edge_ob = interpolated(matrix(*ODOM_BASE[1][1:]), matrix(*ODOM_BASE[2][1:]), 0.5)
    np.testing.assert_allclose(as_matrix(lk), edge_wm @ matrix(*MAP_ODOM) @ edge_ob, rtol=0, atol=1e-13)


def test_static_chains_hold_at_every_time(robot):
    lk = robot.lookup("map", "robot_1/odom", 123)
    assert lk.static and lk.stamp_ns == 123
    np.testing.assert_allclose(as_matrix(lk), matrix(*MAP_ODOM), rtol=0, atol=1e-15)
    # a new static transform of a frame replaces the old one
    robot.set_transform(("map", "robot_1/odom", 0, (0.0, 2.0, 0.0), quat((0, 0, 1), -0.5)), static=True)
    np.testing.assert_allclose(
        as_matrix(robot.lookup("map", "robot_1/odom", 5)), matrix((0, 2, 0), quat((0, 0, 1), -0.5)), atol=1e-15
    )


def test_across_branches_through_the_common_ancestor():
    """robot_1/base_link in robot_2/odom: up to map and down again, inv(M_map_o2) M_map_o1 M_o1_b1."""
    buf = TFBuffer()
    q1, q2 = quat((0, 0, 1), 0.3), quat((0.2, -0.1, 1.0), -1.2)  # robot 2's odom frame slightly tilted
    buf.set_transform(("map", "robot_1/odom", 0, (1.0, 2.0, 0.0), q1), static=True)
    buf.set_transform(("map", "robot_2/odom", 0, (-0.5, 0.7, 0.1), q2), static=True)
    qb = quat((0, 0, 1), 2.2)
    buf.set_transform(("robot_1/odom", "robot_1/base_link", 5 * S, (0.3, -0.8, 0.0), qb))
    lk = buf.lookup("robot_2/odom", "robot_1/base_link", 5 * S)
    want = np.linalg.inv(matrix((-0.5, 0.7, 0.1), q2)) @ matrix((1.0, 2.0, 0.0), q1) @ matrix((0.3, -0.8, 0.0), qb)
    np.testing.assert_allclose(as_matrix(lk), want, rtol=0, atol=1e-14)


def _unit_quaternions():
    return st.tuples(*[st.floats(-1.0, 1.0) for _ in range(4)]).filter(lambda v: 0.2 < math.dist(v, (0,) * 4))


@settings(max_examples=60, deadline=None)
@given(
    chain=st.lists(
        st.tuples(
            st.tuples(*[st.floats(-5.0, 5.0) for _ in range(3)]),
            _unit_quaternions(),
            st.tuples(*[st.floats(-5.0, 5.0) for _ in range(3)]),
            _unit_quaternions(),
            st.booleans(),
        ),
        min_size=1,
        max_size=4,
    ),
    r=st.floats(0.0, 1.0),
)
def test_composition_and_interpolation_agree_with_matrices(chain, r):
    """A chain f0 -> f1 -> ... of static and dynamic edges (each dynamic one known at 1 s and 2 s), looked
    up at 1 s + r: the product of the matrices of the edges, each interpolated at that time."""
    buf = TFBuffer()
    want = np.eye(4)
    at = S + int(r * S)
    for n, (t0, q0, t1, q1, static) in enumerate(chain):
        q0 = tuple(np.asarray(q0) / np.linalg.norm(q0))
        q1 = tuple(np.asarray(q1) / np.linalg.norm(q1))
        parent, child = f"f{n}", f"f{n + 1}"
        if static:
            assert buf.set_transform((parent, child, 0, t0, q0), static=True) is None
            want = want @ matrix(t0, q0)
            continue
        rel = matrix((0, 0, 0), q0)[:3, :3].T @ matrix((0, 0, 0), q1)[:3, :3]
        assume(np.trace(rel) > -1.0 + 1e-6)  # not half a turn apart: the shorter way is ambiguous there
        assert buf.set_transform((parent, child, S, t0, q0)) is None
        assert buf.set_transform((parent, child, 2 * S, t1, q1)) is None
        want = want @ interpolated(matrix(t0, q0), matrix(t1, q1), (at - S) / S)
    lk = buf.lookup("f0", f"f{len(chain)}", at)
    np.testing.assert_allclose(as_matrix(lk), want, rtol=0, atol=1e-9)
    assert lk.yaw == pytest.approx(math.atan2(want[1, 0], want[0, 0]), abs=1e-9)
    np.testing.assert_allclose(as_matrix(buf.lookup(f"f{len(chain)}", "f0", at)), np.linalg.inv(want), atol=1e-9)


@pytest.mark.parametrize(
    "transform,static,reason",
    [
        (("map", "a", S, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), False, "non-finite"),
        (("map", "a", S, (0.0, 0.0, 0.0), (0.0, 0.0, math.inf, 1.0)), False, "non-finite"),
        (("map", "a", math.nan, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), False, "non-finite"),
        (("map", "a", S, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.1)), False, "quaternion"),
        (("map", "a", S, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)), True, "quaternion"),
        (("", "a", S, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), False, "frame"),
        (("a", "a", S, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), False, "frame"),
        (("map", "a", S, (0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), False, "frame"),
    ],
)
def test_malformed_transforms_are_refused_and_counted(transform, static, reason):
    buf = TFBuffer()
    assert buf.set_transform(transform, static) == reason
    assert buf.refused == {**dict.fromkeys(REFUSALS, 0), reason: 1}
    assert buf.frames() == set()  # nothing of it was kept


def test_a_nearly_unit_quaternion_is_normalised():
    buf = TFBuffer()
    q = (0.0, 0.0, math.sin(0.35), math.cos(0.35))
    assert buf.set_transform(("map", "a", S, (1.0, 0.0, 0.0), tuple(1.002 * c for c in q))) is None
    lk = buf.lookup("map", "a", S)
    assert math.dist(lk.rotation, q) < 1e-15 and lk.yaw == pytest.approx(0.7, abs=1e-15)


def test_one_parent_per_frame_repeated_and_old_stamps():
    buf = TFBuffer(buffer_s=1.0)
    ident = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    assert buf.set_transform(("odom", "base", 5 * S, *ident)) is None
    assert buf.set_transform(("map", "base", 5 * S + 1, *ident)) == "conflict"  # a second parent (an echo)
    assert buf.set_transform(("odom", "base", 6 * S, *ident), static=True) == "conflict"  # static of a dynamic
    assert buf.set_transform(("map", "odom", 0, *ident), static=True) is None
    assert buf.set_transform(("map", "odom", 6 * S, *ident)) == "conflict"  # dynamic of a static
    assert buf.set_transform(("odom", "base", 5 * S, *ident)) == "repeated"
    assert buf.set_transform(("odom", "base", 4 * S - 1, *ident)) == "old"  # more than 1 s before 5 s
    assert buf.set_transform(("odom", "base", 4 * S, *ident)) is None  # exactly 1 s before: kept
    assert buf.span_ns("base") == (4 * S, 5 * S)
    assert {k: v for k, v in buf.refused.items() if v} == {"conflict": 3, "repeated": 1, "old": 1}
    assert buf.lookup("/map", "/base", 5 * S).stamp_ns == 5 * S  # a leading slash is dropped, as tf2 does


def test_memory_is_bounded_by_the_window_and_the_caps():
    buf = TFBuffer(buffer_s=0.5, max_per_edge=20, max_frames=3)
    ident = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    for k in range(1000):  # 10 s at 100 Hz
        buf.set_transform(("odom", "base", k * 10_000_000, *ident))
    lo, hi = buf.span_ns("base")
    assert hi == 9_990_000_000 and hi - lo <= 500_000_000
    for k in range(1000):  # 1 ms apart: the window would hold 500, the cap keeps 20
        buf.set_transform(("odom", "fast", k * 1_000_000, *ident))
    lo, hi = buf.span_ns("fast")
    assert (lo, hi) == (980_000_000, 999_000_000)
    assert buf.set_transform(("odom", "third", 0, *ident)) is None
    assert buf.set_transform(("odom", "fourth", 0, *ident)) == "full"


def _fails(buf, target, source, at):
    with pytest.raises(TransformError) as exc:
        buf.lookup(target, source, at)
    assert exc.value.reason in LOOKUP_FAILURES
    return exc.value.reason, str(exc.value)


def test_lookups_without_an_answer_say_why(robot):
    assert _fails(robot, "map", "robot_2/base_link", S)[0] == "unknown-frame"
    robot.set_transform(("world", "robot_2/base_link", S, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    reason, text = _fails(robot, "map", "robot_2/base_link", S)
    assert reason == "disconnected" and "root 'world'" in text and "root 'map'" in text
    reason, text = _fails(robot, "map", "robot_1/base_link", 2 * S - 1)  # before the driver's first stamp
    assert reason == "no-data" and "robot_1/odom -> robot_1/base_link" in text
    # a second dynamic edge whose times do not overlap the driver's: map -> robot_1/odom of another tree
    buf = TFBuffer()
    ident = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    buf.set_transform(("map", "odom", 1 * S, *ident))
    buf.set_transform(("odom", "base", 3 * S, *ident))
    assert _fails(buf, "map", "base", 5 * S)[0] == "no-common-time"
    # a cycle of parents: a -> b -> a
    buf.set_transform(("a", "b", S, *ident))
    buf.set_transform(("b", "a", S, *ident))
    buf.set_transform(("a", "c", S, *ident))
    assert _fails(buf, "map", "c", S)[0] == "cycle"


def test_stamps_of_the_epoch_are_exact_nanoseconds():
    """ROS time in ns (~1.8e18) has more digits than a float: odd stamps are taken and interpolated exactly."""
    buf = TFBuffer()
    t0 = 1_797_705_748_045_056_257  # not a multiple of 256: float(t0) != t0
    q = quat((0, 0, 1), 0.0)
    assert buf.set_transform(("odom", "base", t0, (0.0, 0.0, 0.0), q)) is None
    assert buf.set_transform(("odom", "base", t0 + 20_000_001, (2.0, 0.0, 0.0), q)) is None
    lk = buf.lookup("odom", "base", t0 + 5_000_000)
    assert lk.stamp_ns == t0 + 5_000_000 and lk.x == pytest.approx(2.0 * 5_000_000 / 20_000_001, abs=1e-15)
    assert buf.lookup("odom", "base", t0 + 10**9).stamp_ns == t0 + 20_000_001


def test_buffer_length_is_checked():
    with pytest.raises(ValueError, match="buffer_s must be a finite number of seconds > 0, got 0"):
        TFBuffer(buffer_s=0)
