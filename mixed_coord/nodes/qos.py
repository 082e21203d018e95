"""QoS profiles of the graph's topics, one per kind of traffic.

- ``DATA``: every per-sample topic (odom, cmd_vel, reference, tracking_error,
  coupling, neighbour_errors, the sample records, /clock, /formation/metrics):
  reliable, volatile, keep-last with a deep history (1000). In lock-step at
  most a sample or two is ever in flight, so nothing is dropped between graph
  nodes; a bounded depth instead of KEEP_ALL keeps a slow external reliable
  subscriber from blocking the whole graph (it loses old samples instead).
  Best-effort subscribers (rviz, plotjuggler) are compatible with these
  reliable writers.
- ``LATCHED``: announcements that late joiners must still see (ready,
  finished, link statistics): reliable, transient local, keep-last.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

DATA_DEPTH = 1000

DATA = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DATA_DEPTH,
                  reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def latched(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local, keep-last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


LATCHED = latched(1)
#: readers of a latched topic with several writers (one message per writer):
#: keep-last applies to the reader's whole history, so it must hold all of them
LATCHED_READER = latched(100)
#: link statistics: one message per link on one topic, the latest of each kept
STATS = latched(100)
