"""Child process for ROS graph tests: publish or receive one message type.

    python msg_peer.py pub PKG/msg/TYPE TOPIC VALUES_JSON DURATION_S
    python msg_peer.py sub PKG/msg/TYPE TOPIC DURATION_S

``pub`` publishes the message filled from VALUES_JSON every 50 ms until
DURATION_S has passed (the test stops it earlier). ``sub`` prints
``READY`` once subscribed, then the first message it receives as one JSON
line, and exits 0; it exits 3 if nothing arrived within DURATION_S. Both
run in the environment the test gives them (private ROS_DOMAIN_ID,
localhost-only discovery).
"""

import importlib
import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rosutil import fill_message, message_to_dict

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def message_class(type_name):
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def publish(node, msg_type, topic, values, duration_s):
    publisher = node.create_publisher(msg_type, topic, QOS)
    msg = fill_message(msg_type(), values)
    deadline = time.monotonic() + duration_s
    while time.monotonic() < deadline:
        publisher.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.05)
    return 0


def receive(node, msg_type, topic, duration_s):
    received = []
    node.create_subscription(msg_type, topic, received.append, QOS)
    print("READY", flush=True)
    deadline = time.monotonic() + duration_s
    while not received and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if not received:
        print(f"nothing received on {topic} within {duration_s} s", file=sys.stderr)
        return 3
    print(json.dumps(message_to_dict(received[0])), flush=True)
    return 0


def main(argv):
    mode, type_name, topic, *rest = argv
    msg_type = message_class(type_name)
    rclpy.init()
    node = rclpy.create_node(f"msg_peer_{mode}")
    try:
        if mode == "pub":
            values, duration_s = json.loads(rest[0]), float(rest[1])
            return publish(node, msg_type, topic, values, duration_s)
        if mode == "sub":
            return receive(node, msg_type, topic, float(rest[0]))
        raise SystemExit(f"unknown mode {mode!r}")
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
