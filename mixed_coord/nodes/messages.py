"""Filling the graph's messages from core values, and reading them back (no arithmetic).

Conventions (REP-103 / REP-105): world frame ``map``, robot i's body frame
``robot_<i>/base_link``; header stamps are the sample time t_k = k Ts
(simulation time, the time /clock carries), in both time modes.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped
from mixed_coord_msgs.msg import FormationMetrics, LinkStats, NeighbourErrors, SampleRecord, StepDone, TrackingError
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from ..core.topics import WORLD_FRAME, body_frame, sample_time_ns

__all__ = [
    "Clock",
    "FormationMetrics",
    "LinkStats",
    "MarkerArray",
    "NeighbourErrors",
    "Odometry",
    "PoseStamped",
    "SampleRecord",
    "StepDone",
    "TFMessage",
    "TrackingError",
    "TwistStamped",
    "Vector3Stamped",
    "clock_msg",
    "coupling_msg",
    "cmd_vel_msg",
    "link_stats_msg",
    "odom_msg",
    "pose_msg",
    "stamp",
    "stamp_ns",
    "step_done_msg",
    "tracking_error_msg",
    "yaw_of",
]


def stamp(t_ns: int) -> Time:
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def stamp_ns(t: Time) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def _set_pose(pose, q) -> None:
    # Planar pose: quaternion of a rotation by θ about z.
    pose.position.x = float(q[0])
    pose.position.y = float(q[1])
    pose.position.z = 0.0
    half = 0.5 * float(q[2])
    pose.orientation.x = 0.0
    pose.orientation.y = 0.0
    pose.orientation.z = math.sin(half)
    pose.orientation.w = math.cos(half)


def yaw_of(orientation) -> float:
    """θ of a planar quaternion (rad, in (−π, π]; equal to the pose's θ modulo 2π)."""
    return 2.0 * math.atan2(orientation.z, orientation.w)


def odom_msg(robot: int, k: int, ts_s: float, q, twist) -> Odometry:
    """Pose q_k (3,) in ``map`` and the body twist (u, s, r) (3,) held from t_k, in ``robot_<i>/base_link``."""
    msg = Odometry()
    msg.header.stamp = stamp(sample_time_ns(k, ts_s))
    msg.header.frame_id = WORLD_FRAME
    msg.child_frame_id = body_frame(robot)
    _set_pose(msg.pose.pose, q)
    msg.twist.twist.linear.x = float(twist[0])
    msg.twist.twist.linear.y = float(twist[1])
    msg.twist.twist.angular.z = float(twist[2])
    return msg


def pose_msg(k: int, ts_s: float, q) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp(sample_time_ns(k, ts_s))
    msg.header.frame_id = WORLD_FRAME
    _set_pose(msg.pose, q)
    return msg


def cmd_vel_msg(robot: int, k: int, ts_s: float, twist) -> TwistStamped:
    """Body twist (u, s, r) applied from t_k, in ``robot_<i>/base_link``: linear.x = u, linear.y = s,
    angular.z = r."""
    msg = TwistStamped()
    msg.header.stamp = stamp(sample_time_ns(k, ts_s))
    msg.header.frame_id = body_frame(robot)
    msg.twist.linear.x = float(twist[0])
    msg.twist.linear.y = float(twist[1])
    msg.twist.angular.z = float(twist[2])
    return msg


def coupling_msg(k: int, ts_s: float, frame_id: str, c) -> Vector3Stamped:
    """(c_x, c_y) in the frame of the robot's own law (x, y; z = 0)."""
    msg = Vector3Stamped()
    msg.header.stamp = stamp(sample_time_ns(k, ts_s))
    msg.header.frame_id = frame_id
    msg.vector.x = float(c[0])
    msg.vector.y = float(c[1])
    msg.vector.z = 0.0
    return msg


def tracking_error_msg(
    robot: int, seq: int, k: int, ts_s: float, frame: int, frame_id: str, shared, e_theta
) -> TrackingError:
    msg = TrackingError()
    msg.header.stamp = stamp(sample_time_ns(k, ts_s))
    msg.header.frame_id = frame_id
    msg.robot_id = robot
    msg.sequence = seq
    msg.sample_index = k
    msg.e_x = float(shared[0])
    msg.e_y = float(shared[1])
    msg.e_theta = float(e_theta)
    msg.frame = frame
    return msg


def step_done_msg(node_id: int, node_name: str, k: int, ts_s: float) -> StepDone:
    msg = StepDone()
    msg.header.stamp = stamp(sample_time_ns(k, ts_s))
    msg.node_id = node_id
    msg.node_name = node_name
    msg.sample_index = k
    return msg


def clock_msg(k: int, ts_s: float) -> Clock:
    return Clock(clock=stamp(sample_time_ns(k, ts_s)))


def link_stats_msg(
    k: int, ts_s: float, receiver: int, sender: int, delivered: int, dropped: int, rejected: int, last_delay_s: float
) -> LinkStats:
    msg = LinkStats()
    msg.header.stamp = stamp(sample_time_ns(max(k, 0), ts_s))
    msg.receiver = receiver
    msg.sender = sender
    msg.delivered = delivered
    msg.dropped = dropped
    msg.rejected = rejected
    msg.last_delay_s = float(last_delay_s)
    return msg
