"""ROS names shared by the nodes, the bag tools and the orchestrator (plain strings, no rclpy).

Robots are numbered from 1 in every ROS name and message (``/robot_1/odom``);
the core's arrays are 0-based. Frames follow REP-103 / REP-105: the world
frame is ``map``, robot i's body frame ``robot_<i>/base_link``.
"""

from __future__ import annotations

WORLD_FRAME = "map"

ODOM_TYPE = "nav_msgs/msg/Odometry"
CMD_VEL_TYPE = "geometry_msgs/msg/TwistStamped"
REFERENCE_TYPE = "geometry_msgs/msg/PoseStamped"
COUPLING_TYPE = "geometry_msgs/msg/Vector3Stamped"
TRACKING_ERROR_TYPE = "mixed_coord_msgs/msg/TrackingError"
NEIGHBOUR_ERRORS_TYPE = "mixed_coord_msgs/msg/NeighbourErrors"
METRICS_TYPE = "mixed_coord_msgs/msg/FormationMetrics"
STEP_DONE_TYPE = "mixed_coord_msgs/msg/StepDone"
LINK_STATS_TYPE = "mixed_coord_msgs/msg/LinkStats"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"

METRICS_TOPIC = "/formation/metrics"
CLOCK_TOPIC = "/clock"


def robot_ns(robot: int) -> str:
    """Namespace of robot ``robot`` (1-based): ``/robot_<i>``."""
    return f"/robot_{robot}"


def body_frame(robot: int) -> str:
    """Body frame id of robot ``robot`` (1-based): ``robot_<i>/base_link``."""
    return f"robot_{robot}/base_link"


def robot_topic(robot: int, name: str) -> str:
    """``/robot_<i>/<name>`` for name in odom, cmd_vel, reference, tracking_error, neighbour_errors, coupling."""
    return f"{robot_ns(robot)}/{name}"


#: per-robot topic name -> message type
ROBOT_TOPICS = {
    "odom": ODOM_TYPE,
    "cmd_vel": CMD_VEL_TYPE,
    "reference": REFERENCE_TYPE,
    "coupling": COUPLING_TYPE,
    "tracking_error": TRACKING_ERROR_TYPE,
    "neighbour_errors": NEIGHBOUR_ERRORS_TYPE,
}


def stamp_of(t_s: float) -> tuple[int, int]:
    """(sec, nanosec) of a sample time t_k = k Ts, rounded to the nearest nanosecond."""
    ns = int(round(t_s * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def sample_time_ns(k: int, ts_s: float) -> int:
    """t_k in integer nanoseconds (the bag's log time of sample k)."""
    return int(round(k * ts_s * 1e9))
