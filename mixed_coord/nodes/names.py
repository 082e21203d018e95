"""Names and ids of the ROS graph's own plumbing (plain strings, no rclpy).

The data topics (``/robot_<i>/odom`` ...) and their types are in
:mod:`mixed_coord.core.topics`; this module adds the node names, the
lock-step barrier topics and the link-statistics topics that only the graph
uses.
"""

from __future__ import annotations

from ..core.topics import robot_topic

RELAY_NODE = "delay_relay"
SUPERVISOR_NODE = "supervisor"

#: StepDone.node_id of the relay and the supervisor (robots use 1..m)
RELAY_ID = 0
SUPERVISOR_ID = 0xFFFFFFFF

#: each node announces, once all its endpoints are matched, that it is ready
#: for sample 0 (StepDone, transient local, one per node)
READY_TOPIC = "/lockstep/ready"
#: every robot's sample records for the supervisor (std_msgs/UInt8MultiArray carrying the CDR of the
#: robot's reference, odom, cmd_vel and coupling of one sample; see :mod:`mixed_coord.nodes.cdr`); in
#: lock-step a robot's record of sample k is also its acknowledgement that it has finished k
SAMPLE_RECORD_TOPIC = "/mixed_coord/sample_records"
#: the relay's lock-step acknowledgement: it has published every delivery of sample k (StepDone); lets
#: the supervisor tell a dead relay from a dead robot when a sample stalls
RELAY_DONE_TOPIC = "/lockstep/relay_done"
#: lock-step window: once /clock carries t_c (the supervisor has every robot's record of sample c - 1)
#: a robot may measure samples up to c + LOCKSTEP_WINDOW. The robots keep in step with each other
#: through the relay (no robot commands sample k before every error of k is in), so the window
#: changes no number; it takes the supervisor (recording, metrics) off the robots' critical path
#: while bounding how far it trails them. 0 is a strict barrier per sample.
LOCKSTEP_WINDOW = 4
#: real time: the supervisor announces the start instant, once every node is ready (StepDone whose
#: header stamp is sample 0's time on CLOCK_MONOTONIC; transient local, so a node restarted mid-run gets it)
START_TOPIC = "/realtime/start"
#: real time: how long after the start announcement sample 0 begins, so every node has it in time
START_MARGIN_S = 0.5
#: the supervisor announces the end of the run (StepDone, transient local);
#: robots and relay exit cleanly when they see it
FINISHED_TOPIC = "/lockstep/finished"
#: the relay's per-link counters (LinkStats, transient local)
RELAY_LINK_STATS_TOPIC = "/delay_relay/link_stats"

#: the line prefix under which every node prints its final counters as JSON
STATS_PREFIX = "MIXED_COORD_STATS "
#: the line every node prints once it is built (its DDS participant and endpoints exist)
UP_LINE = "MIXED_COORD_UP"

MODES = ("lockstep", "realtime")


def robot_node_name(robot: int) -> str:
    """ROS node name of robot ``robot`` (1-based): ``robot_<i>``."""
    return f"robot_{robot}"


def robot_link_stats_topic(robot: int) -> str:
    """``/robot_<i>/link_stats``: robot i's receive counters per incoming link (LinkStats)."""
    return robot_topic(robot, "link_stats")


def sample_of_ns(t_ns: int, ts_s: float) -> int:
    """Sample index k of a stamp t_k = k Ts given in integer nanoseconds (nearest sample)."""
    return int(round(t_ns / (ts_s * 1e9)))
