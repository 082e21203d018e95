"""Republish a bag's topics on a live ROS 2 graph with their recorded timing (``ros2 bag play`` for our bags).

The messages are published as the recorded CDR bytes: rclpy's
``Publisher.publish`` accepts ``bytes`` (it calls ``publish_raw``), so
nothing is decoded or re-encoded. Each topic gets a publisher of its
recorded type (the Python message class, ``pkg.msg.Name``, supplies the type
support) with the recorded offered QoS (reliability, durability, history
depth). This is the only module of :mod:`mixed_coord.bag` that imports rclpy,
and only inside :func:`replay`.
"""

from __future__ import annotations

import importlib
import math
import time

from ..core.errors import ConfigError
from ..core.topics import TF_TOPIC, fleet_namespace
from .reader import bag_info, open_bag

#: topics that stay where they are under ``namespace``: the TF tree is global (its frames carry a fleet's prefix)
GLOBAL_TOPICS = (TF_TOPIC, "/tf_static")


def replayed_name(topic: str, namespace: str | None) -> str:
    """Where ``topic`` of a bag is republished under a fleet ``namespace`` (``/fleet_b/robot_1/odom``; /tf stays)."""
    prefix = fleet_namespace(namespace)
    return topic if prefix == "/" or topic in GLOBAL_TOPICS else prefix + topic


def message_class(msgtype: str):
    """The rosidl Python class of ``pkg/msg/Name``; ImportError/AttributeError if it is not installed."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def qos_from_profiles(profiles):
    """An rclpy QoSProfile from recorded offered profiles (rosbag2 v9 mappings); the first one counts."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    p = profiles[0] if profiles else {}
    history = HistoryPolicy.KEEP_ALL if p.get("history") == "keep_all" else HistoryPolicy.KEEP_LAST
    depth = max(int(p.get("depth") or 0), 10)
    reliability = ReliabilityPolicy.BEST_EFFORT if p.get("reliability") == "best_effort" else ReliabilityPolicy.RELIABLE
    durability = (
        DurabilityPolicy.TRANSIENT_LOCAL if p.get("durability") == "transient_local" else DurabilityPolicy.VOLATILE
    )
    return QoSProfile(history=history, depth=depth, reliability=reliability, durability=durability)


def replay(
    path,
    rate: float = 1.0,
    topics=None,
    *,
    start_delay_s: float = 0.5,
    wait_for_subscribers_s: float = 0.0,
    node_name: str = "mixed_coord_bag_replay",
    namespace: str | None = None,
    log=None,
) -> dict:
    """Publish a bag's messages again, spaced by their log-time differences divided by ``rate``.

    Parameters
    ----------
    path : str or Path
        The bag (finished or recovered).
    namespace : str, optional
        Publish every topic under this namespace (a fleet's, e.g. ``fleet_a``: ``/fleet_a/robot_1/odom``,
        ``/fleet_a/markers``), except ``/tf``, which is global (the frames are as recorded); a bag names its
        topics as in a fleet at '/'.
    rate : float
        Playback speed factor (> 0): 2 plays twice as fast.
    topics : iterable of str, optional
        Only these topics (each must be in the bag).
    start_delay_s : float
        Pause after the publishers are created, for discovery (messages sent
        before a subscriber has matched are not delivered to it).
    wait_for_subscribers_s : float
        Before that, wait up to this long until every replayed topic has a subscriber.
    node_name : str
    log : callable, optional
        Called with one line of progress text (the command line prints it).

    Returns
    -------
    dict
        ``published`` (total), ``topics`` (topic -> published), ``skipped``
        (topic -> why: a type without an installed Python class),
        ``publish_span_s`` (first to last publish; at least the span of the
        replayed log times divided by ``rate``), ``bag_duration_s``.

    Notes
    -----
    Uses its own rclpy context (private to this call) and the environment's
    ROS_DOMAIN_ID and discovery settings. /clock, when replayed, carries the
    recorded sim time; the node itself runs on wall time.
    """
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ConfigError("--rate", rate, "must be a playback speed factor > 0")
    info = bag_info(path)
    known = {t["name"]: t for t in info["topics"]}
    if topics is None:
        chosen = list(known)
    else:
        chosen = list(dict.fromkeys(topics))
        missing = [t for t in chosen if t not in known]
        if missing:
            raise ConfigError("--topics", missing, f"not in the bag; its topics: {', '.join(known)}")
    classes, skipped = {}, {}
    for t in chosen:
        try:
            classes[t] = message_class(known[t]["type"])
        except (ImportError, AttributeError, ValueError) as exc:
            if topics is not None:
                raise ConfigError(
                    "--topics",
                    t,
                    f"its type {known[t]['type']} has no installed Python message "
                    f"class ({exc.__class__.__name__}: {exc})",
                ) from None
            skipped[t] = f"no Python message class for {known[t]['type']}"

    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration

    context = Context()
    rclpy.init(context=context)
    node = None
    counts = {t: 0 for t in classes}
    first = last = None
    try:
        node = rclpy.create_node(node_name, context=context)
        pubs = {
            t: node.create_publisher(
                cls, replayed_name(t, namespace), qos_from_profiles(known[t]["offered_qos_profiles"])
            )
            for t, cls in classes.items()
        }
        if wait_for_subscribers_s > 0:
            deadline = time.monotonic() + wait_for_subscribers_s
            while time.monotonic() < deadline and any(p.get_subscription_count() < 1 for p in pubs.values()):
                time.sleep(0.02)
        time.sleep(max(0.0, start_delay_s))
        if log:
            log(f"replaying {len(pubs)} topics of {path} at rate {rate:g}")
        t_log0 = None
        for msg in open_bag(path, topics=list(pubs), raw=True):
            if t_log0 is None:  # the schedule starts with the first message, not with opening the bag
                t_log0, first = msg.log_time_ns, time.monotonic()
            wait = first + (msg.log_time_ns - t_log0) * 1e-9 / rate - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            pubs[msg.topic].publish(bytes(msg.message))
            last = time.monotonic()
            counts[msg.topic] += 1
        for p in pubs.values():  # let reliable readers fetch the tail before the publishers go
            p.wait_for_all_acked(Duration(seconds=2.0))
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return {
        "published": sum(counts.values()),
        "topics": counts,
        "skipped": skipped,
        "publish_span_s": (last - first) if first is not None else 0.0,
        "bag_duration_s": info["duration_s"],
    }
