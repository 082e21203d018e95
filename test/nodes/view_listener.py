"""Child process of the view tests: a plain rclpy subscriber of /tf and a fleet's markers, as a viewer is.

    python view_listener.py OUT_JSON DURATION_S IDLE_S TF_TOPIC MARKERS_TOPIC

Subscribes tf2_msgs/TFMessage on TF_TOPIC and visualization_msgs/MarkerArray
on MARKERS_TOPIC (reliable, volatile, keep last 1000, as rviz's TF listener
and a marker display), prints ``READY``, then collects every message until
DURATION_S has passed, or IDLE_S after the last one once both topics
delivered. Writes OUT_JSON: ``{"tf": [[stamp_ns, [[parent, child, x, y, z,
qx, qy, qz, qw], ...]], ...], "markers": [[stamp_ns, [[frame_id, ns, id,
type, action, lifetime_ns, x, y, z, qz, qw, points, colors, text], ...]],
...]}``. Exits 0 once both topics delivered, 3 otherwise.
"""

import json
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def main(argv):
    out, duration_s, idle_s, tf_topic, markers_topic = argv[0], float(argv[1]), float(argv[2]), argv[3], argv[4]
    rclpy.init()
    node = rclpy.create_node("view_listener")
    got = {"tf": [], "markers": []}
    last = [None]

    def on_tf(msg):
        last[0] = time.monotonic()
        t = msg.transforms
        got["tf"].append(
            [
                _ns(t[0].header.stamp) if t else None,
                [
                    [
                        x.header.frame_id,
                        x.child_frame_id,
                        x.transform.translation.x,
                        x.transform.translation.y,
                        x.transform.translation.z,
                        x.transform.rotation.x,
                        x.transform.rotation.y,
                        x.transform.rotation.z,
                        x.transform.rotation.w,
                    ]
                    for x in t
                ],
            ]
        )

    def on_markers(msg):
        last[0] = time.monotonic()
        ms = msg.markers
        got["markers"].append(
            [
                _ns(ms[0].header.stamp) if ms else None,
                [
                    [
                        x.header.frame_id,
                        x.ns,
                        x.id,
                        x.type,
                        x.action,
                        _ns(x.lifetime),
                        x.pose.position.x,
                        x.pose.position.y,
                        x.pose.position.z,
                        x.pose.orientation.z,
                        x.pose.orientation.w,
                        [[p.x, p.y] for p in x.points],
                        [[c.r, c.g, c.b, c.a] for c in x.colors],
                        x.text,
                    ]
                    for x in ms
                ],
            ]
        )

    node.create_subscription(TFMessage, tf_topic, on_tf, QOS)
    node.create_subscription(MarkerArray, markers_topic, on_markers, QOS)
    print("READY", flush=True)
    deadline = time.monotonic() + duration_s
    try:
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            if got["tf"] and got["markers"] and time.monotonic() - last[0] > idle_s:
                break
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    with open(out, "w") as fh:
        json.dump(got, fh)
    print(f"tf {len(got['tf'])} markers {len(got['markers'])}", flush=True)
    return 0 if got["tf"] and got["markers"] else 3


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
