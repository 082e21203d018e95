"""Child process of the graph tests: a plain rclpy subscriber, as an outside ROS tool would be.

    python topic_listener.py DURATION_S TOPIC=PKG/msg/TYPE [TOPIC=PKG/msg/TYPE ...]

Subscribes every topic best-effort, keep last 10 (what rviz or plotjuggler
use; compatible with the graph's reliable writers), prints ``READY``, then
for the first message of each topic one JSON line ``{"topic", "type",
"msg"}`` with the type taken from the received object's class. Exits 0 once
every topic delivered, 3 if DURATION_S passes first.
"""

import importlib
import json
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # test/, for rosutil
from rosutil import message_to_dict  # noqa: E402

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


def message_class(type_name):
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def type_name_of(msg):
    package = type(msg).__module__.split(".")[0]
    return f"{package}/msg/{type(msg).__name__}"


def main(argv):
    duration_s = float(argv[0])
    wanted = dict(item.split("=", 1) for item in argv[1:])
    rclpy.init()
    node = rclpy.create_node("topic_listener")
    got = {}

    def callback_for(topic):
        def cb(msg):
            if topic not in got:
                got[topic] = msg
                print(json.dumps({"topic": topic, "type": type_name_of(msg), "msg": message_to_dict(msg)}), flush=True)

        return cb

    for topic, type_name in wanted.items():
        node.create_subscription(message_class(type_name), topic, callback_for(topic), QOS)
    print("READY", flush=True)
    deadline = time.monotonic() + duration_s
    try:
        while len(got) < len(wanted) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if len(got) < len(wanted):
        print(f"nothing on {sorted(set(wanted) - set(got))} within {duration_s} s", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
