"""The live bridge: a running graph's topics on a Foxglove WebSocket server, as they are.

``python -m mixed_coord.live.bridge [--host H] [--port P] [--namespace NS]
[--info-file FILE]`` (``mixed-coord launch --live`` starts it as a process of
its own, in the graph's ROS domain, and stops it after the nodes).

- Discovery: every :data:`DISCOVER_S` the node lists the graph's topics
  (``get_topic_names_and_types``): all of them, or with ``--namespace`` those
  under the fleet's namespace plus ``/tf`` and ``/tf_static``. Each new topic
  becomes one Foxglove channel: ``message_encoding`` ``cdr``, schema
  ``ros2msg`` with the type's definition text
  (:func:`mixed_coord.live.schemas.ros2msg_schema`, the bag writer's own).
  A topic whose type has no schema or no installed Python message class (the
  type support a subscription needs) is skipped, with one line saying why.
- Subscriptions: a topic is subscribed only while at least one Foxglove
  client is subscribed to its channel (checked every :data:`SYNC_S`), raw
  (``raw=True``: the serialized CDR, never decoded), best effort, volatile,
  keep last :data:`DEPTH`: a best-effort reader matches the graph's reliable
  writers without ever asking them to resend or wait, so the bridge cannot
  slow the graph; when it falls behind it loses old samples, not new ones.
- Each message is logged to its channel with the publisher's source
  timestamp (wall clock, ns) as its log time, the time a Foxglove client
  shows.

It prints :data:`mixed_coord.core.topics.UP_LINE` and the
:data:`mixed_coord.live.LIVE_LINE` JSON (url, host, port, pid) once it
listens, and its counters (messages forwarded per topic, topics skipped)
as a ``MIXED_COORD_STATS`` line when it stops (SIGINT or SIGTERM). A server
that cannot listen (port in use, bad address) prints one ``error:`` line and
exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

from ..core.topics import STATS_PREFIX, UP_LINE, fleet_namespace
from . import DEFAULT_HOST, DEFAULT_PORT, announce, port_type, server_info

NODE_NAME = "foxglove_live"
#: seconds between topic discoveries
DISCOVER_S = 0.5
#: seconds between checks of which channels have Foxglove subscribers
SYNC_S = 0.05
#: keep-last depth of the bridge's subscriptions
DEPTH = 5
#: topics streamed whatever the fleet namespace (tf is global by convention)
GLOBAL_TOPICS = ("/tf", "/tf_static")


def bridge_qos():
    """Best effort, volatile, keep last :data:`DEPTH`: matches reliable and best-effort writers, never slows them."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def wanted(topic: str, prefix: str) -> bool:
    """Whether the bridge streams ``topic`` for a fleet under ``prefix`` ('/' or '/NS')."""
    return prefix == "/" or topic.startswith(prefix.rstrip("/") + "/") or topic in GLOBAL_TOPICS


class _Stream:
    """One bridged topic: its Foxglove channel, message class and (while wanted) its raw subscription."""

    __slots__ = ("topic", "msgtype", "msg_class", "channel", "subscription", "count")

    def __init__(self, topic, msgtype, msg_class, channel):
        self.topic, self.msgtype, self.msg_class, self.channel = topic, msgtype, msg_class, channel
        self.subscription = None
        self.count = 0

    def forward(self, data, info=None) -> None:
        stamp = info.get("source_timestamp") if isinstance(info, dict) else None
        self.channel.log(bytes(data), log_time=int(stamp) if stamp else time.time_ns())
        self.count += 1


def make_bridge_node(context, foxglove_context, namespace: str | None = None, log=print):
    """The bridge's rclpy node on ``context``, logging into ``foxglove_context``'s channels.

    Returns
    -------
    rclpy.node.Node
        With ``streams`` (topic -> stream) and ``skipped`` (topic -> reason).
    """
    import foxglove
    from rclpy.node import Node

    from ..bag.replay import message_class
    from ..bag.types import make_typestore
    from .schemas import ros2msg_schema

    class LiveBridge(Node):
        def __init__(self):
            super().__init__(NODE_NAME, context=context)
            self.prefix = fleet_namespace(namespace)
            self.streams: dict = {}
            self.skipped: dict = {}
            self._store = make_typestore()
            self._qos = bridge_qos()
            self.create_timer(DISCOVER_S, self.discover)
            self.create_timer(SYNC_S, self.sync)

        def discover(self) -> None:
            for topic, types in self.get_topic_names_and_types():
                if topic in self.streams or topic in self.skipped or not wanted(topic, self.prefix):
                    continue
                self._add(topic, types)

        def _add(self, topic: str, types: list) -> None:
            msgtype = types[0]
            why = None
            if len(types) > 1:
                why = f"published with {len(types)} types ({', '.join(types)})"
            schema = None if why else ros2msg_schema(self._store, msgtype)
            if why is None and schema is None:
                why = f"no message definition known for {msgtype}"
            cls = None
            if why is None:
                try:
                    cls = message_class(msgtype)
                except (ImportError, AttributeError, ValueError) as exc:
                    why = f"no Python message class for {msgtype} ({exc.__class__.__name__}: {exc})"
            if why is not None:
                self.skipped[topic] = why
                log(f"live: {topic} not streamed: {why}")
                return
            channel = foxglove.Channel(
                topic,
                message_encoding="cdr",
                context=foxglove_context,
                schema=foxglove.Schema(name=msgtype, encoding="ros2msg", data=schema.encode("utf-8")),
            )
            self.streams[topic] = _Stream(topic, msgtype, cls, channel)

        def sync(self) -> None:
            for s in self.streams.values():
                want = s.channel.has_sinks()
                if want and s.subscription is None:
                    s.subscription = self.create_subscription(s.msg_class, s.topic, s.forward, self._qos, raw=True)
                elif not want and s.subscription is not None:
                    self.destroy_subscription(s.subscription)
                    s.subscription = None

    return LiveBridge()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mixed_coord.live.bridge", description="stream a running ROS 2 graph's topics to Foxglove"
    )
    p.add_argument("--host", default=DEFAULT_HOST)
    p.add_argument("--port", type=port_type, default=DEFAULT_PORT)
    p.add_argument("--namespace", default=None, help="only the topics of this fleet (plus /tf, /tf_static)")
    p.add_argument("--info-file", type=Path, default=None, help="write url, host, port and pid here as JSON")
    return p


def main(argv=None) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    from . import require_foxglove

    args = _parser().parse_args(remove_ros_args(sys.argv if argv is None else ["bridge", *argv])[1:])
    foxglove = require_foxglove("the live bridge")
    fox_ctx = foxglove.Context()
    try:
        server = foxglove.start_server(
            name=f"mixed_coord live ({fleet_namespace(args.namespace)})",
            host=args.host,
            port=args.port,
            context=fox_ctx,
        )
    except RuntimeError as exc:
        print(f"error: the live view cannot listen on {args.host}:{args.port}: {exc}", file=sys.stderr, flush=True)
        return 2
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    stop = {"signal": None}

    def on_signal(signum, frame):
        stop["signal"] = signum

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)
    node = make_bridge_node(context, fox_ctx, args.namespace, log=lambda line: print(line, flush=True))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    print(UP_LINE, flush=True)
    announce(server_info(server, args.host, namespace=fleet_namespace(args.namespace)), args.info_file)
    try:
        while stop["signal"] is None and context.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        server.stop()
        stats = {"forwarded": {t: s.count for t, s in node.streams.items()}, "skipped": dict(node.skipped)}
        executor.shutdown()
        node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
        print(STATS_PREFIX + json.dumps(stats), flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
