"""Every ROS name of mixed_coord, for the nodes, the bag tools and the orchestrator (plain strings, no rclpy).

One place for the topic names and their message types, the frame names, the
node names, and the graph's own plumbing (lock-step barrier and real-time
start topics, node ids, the lines nodes print for the orchestrator).

Robots are numbered from 1 in every ROS name and message (``/robot_1/odom``);
the core's arrays are 0-based. Frames follow REP-103 / REP-105: the world
frame is ``map``, robot i's body frame ``robot_<i>/base_link``; in a fleet
namespace ``/fleet_a`` every robot frame carries the fleet's prefix
(``fleet_a/robot_<i>/base_link``, :func:`frame_prefix`) so that fleets share
one TF tree, while ``map`` is common to all.
"""

from __future__ import annotations

# --- frames -------------------------------------------------------------------------------------------------------

WORLD_FRAME = "map"

# --- data topics (recorded in every bag) and their message types --------------------------------------------------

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

SCENARIO_TYPE = "std_msgs/msg/String"
SAMPLE_RECORD_TYPE = "mixed_coord_msgs/msg/SampleRecord"
TF_TYPE = "tf2_msgs/msg/TFMessage"
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"

METRICS_TOPIC = "/formation/metrics"
CLOCK_TOPIC = "/clock"
#: the scenario YAML (std_msgs/String, transient local), once at t = 0: what a bag replays or converts with
SCENARIO_TOPIC = "/mixed_coord/scenario"
#: the transforms of every robot (TFMessage): always the absolute /tf, whatever the fleet's namespace (fleets
#: share one TF tree; their frames carry the fleet's prefix)
TF_TOPIC = "/tf"
#: the fleet's view (MarkerArray, frame ``map``): a graph topic, <fleet>/markers
MARKERS_TOPIC = "/markers"


#: what every robot's namespace starts with
ROBOT_NS_PREFIX = "/robot_"


def robot_ns(robot: int) -> str:
    """Namespace of robot ``robot`` (1-based): ``/robot_<i>``."""
    return f"{ROBOT_NS_PREFIX}{robot}"


def fleet_namespace(name: str | None) -> str:
    """The namespace of a fleet ('fleet_a', '/fleet_a' or None) as an absolute name: '/fleet_a', or '/'."""
    if not name:
        return "/"
    return "/" + name.strip("/")


def frame_prefix(fleet: str | None) -> str:
    """The prefix of a fleet's robot frames: '' for the fleet at '/', 'fleet_a/' for '/fleet_a' (no leading slash,
    as tf2 frame ids have none)."""
    ns = fleet_namespace(fleet).strip("/")
    return f"{ns}/" if ns else ""


def body_frame(robot: int, prefix: str = "") -> str:
    """Body frame id of robot ``robot`` (1-based): ``<prefix>robot_<i>/base_link`` (REP-105's base_link)."""
    return f"{prefix}robot_{robot}/base_link"


def reference_frame(robot: int, prefix: str = "") -> str:
    """Frame of robot ``robot``'s reference pose on /tf: ``<prefix>robot_<i>/reference`` (a child of ``map``)."""
    return f"{prefix}robot_{robot}/reference"


def robot_topic(robot: int, name: str) -> str:
    """``/robot_<i>/<name>`` for name in odom, cmd_vel, reference, tracking_error, neighbour_errors, coupling."""
    return f"{robot_ns(robot)}/{name}"


def parse_robot_topic(topic: str) -> tuple[int, str] | None:
    """(robot, name) of a topic ``/robot_<i>/<name>`` (robot 1-based, as written), or None for any other topic."""
    parts = topic.split("/")
    if len(parts) != 3 or parts[0] or not ("/" + parts[1]).startswith(ROBOT_NS_PREFIX):
        return None
    try:
        return int(parts[1][len(ROBOT_NS_PREFIX) - 1 :]), parts[2]
    except ValueError:
        return None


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


def sample_of_ns(t_ns: int, ts_s: float) -> int:
    """Sample index k of a stamp t_k = k Ts given in integer nanoseconds (nearest sample)."""
    return int(round(t_ns / (ts_s * 1e9)))


# --- node names ---------------------------------------------------------------------------------------------------

RELAY_NODE = "delay_relay"
SUPERVISOR_NODE = "supervisor"
#: robot_node's own name before ``mixed-coord launch`` renames it ``robot_<i>`` (``-r __node:=robot_<i>``)
ROBOT_NODE = "robot_node"
#: what every robot's node name starts with
ROBOT_NODE_PREFIX = "robot_"


def robot_node_name(robot: int) -> str:
    """ROS node name of robot ``robot`` (1-based): ``robot_<i>``."""
    return f"{ROBOT_NODE_PREFIX}{robot}"


def plant_node_name(robot: int) -> str:
    """ROS node name of robot ``robot``'s simulated plant in a split graph: ``plant_<i>``."""
    return f"plant_{robot}"


# --- the graph's own plumbing: topics only the graph uses, node ids, what nodes print --------------------------

#: StepDone.node_id of the relay and the supervisor (robots use 1..m)
RELAY_ID = 0
SUPERVISOR_ID = 0xFFFFFFFF

#: each node announces, once all its endpoints are matched, that it is ready
#: for sample 0 (StepDone, transient local, one per node)
READY_TOPIC = "/lockstep/ready"
#: every robot's sample records for the supervisor (mixed_coord_msgs/SampleRecord: the robot's pose,
#: reference, twist and coupling of one sample and the deliveries it received); in lock-step a robot's
#: record of sample k is also its acknowledgement that it has finished k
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


def robot_link_stats_topic(robot: int) -> str:
    """``/robot_<i>/link_stats``: robot i's receive counters per incoming link (LinkStats)."""
    return robot_topic(robot, "link_stats")


#: the line prefix under which every node prints its final counters as JSON
STATS_PREFIX = "MIXED_COORD_STATS "
#: the line every node prints once it is built (its DDS participant and endpoints exist)
UP_LINE = "MIXED_COORD_UP"

#: the graph's time modes
MODES = ("lockstep", "realtime")
