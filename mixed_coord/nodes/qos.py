"""QoS profiles of the graph's topics, one per kind of traffic.

- ``DATA``: every per-sample topic (odom, cmd_vel, reference, tracking_error,
  coupling, neighbour_errors, the sample records, /clock, /formation/metrics):
  reliable, volatile, keep-last with a deep history (1000). In lock-step at
  most a sample or two is ever in flight, so nothing is dropped between graph
  nodes; a bounded depth instead of KEEP_ALL keeps a slow external reliable
  subscriber from blocking the whole graph (it loses old samples instead).
  Best-effort subscribers (rviz, plotjuggler) are compatible with these
  reliable writers.
- ``HISTORY``: what the supervisor records of every robot at every sample (tracking_error, the sample
  records): as ``DATA`` but transient local, so a recorder that matches a robot late (a loaded machine,
  a robot restarted mid-run) still gets the samples published before (up to the depth). Volatile
  readers (the relay, outside tools) match it too and get no history.
- ``LATCHED``: announcements that late joiners must still see (ready,
  finished, link statistics): reliable, transient local, keep-last.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

DATA_DEPTH = 1000

DATA = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=DATA_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def history(depth: int = DATA_DEPTH) -> QoSProfile:
    """Reliable, transient-local, keep-last ``depth``: ``HISTORY``, or a reader of several writers (keep-last
    counts the reader's whole history: ``history(DATA_DEPTH * writers)`` keeps DATA_DEPTH of each)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


HISTORY = history()

#: a real-time controller's pose reader: best effort, keep last 10 (matches reliable and best-effort odometry
#: of any driver; an old pose is worth nothing once a newer one exists)
POSES_REALTIME = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def latched(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local, keep-last ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


LATCHED = latched(1)
#: readers of a latched topic with several writers (one message per writer):
#: keep-last applies to the reader's whole history, so it must hold all of them
LATCHED_READER = latched(100)
#: link statistics: one message per link on one topic, the latest of each kept
STATS = latched(100)

#: /tf and the markers: reliable, volatile, keep last 100 (tf2's broadcaster QoS; a viewer that falls behind
#: loses old samples, never blocks the graph)
VIEW_DEPTH = 100
VIEW = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=VIEW_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


#: ``Publisher.wait_for_all_acked`` without waiting: only ask
NO_WAIT = Duration(seconds=0)


def delivered(pub, peak: list, want: int) -> bool:
    """Whether ``want`` readers have matched ``pub`` at some time (``peak[0]``, the most seen, updated here: a
    reader that has the message may leave) and every reader matched now has acknowledged everything."""
    peak[0] = max(peak[0], pub.get_subscription_count())
    return peak[0] >= want and pub.wait_for_all_acked(NO_WAIT)
