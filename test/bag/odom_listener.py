"""Child process of the replay test: a plain rclpy subscriber of nav_msgs/Odometry.

    python odom_listener.py TOPIC COUNT TIMEOUT_S

Prints ``READY`` once subscribed, then collects messages until COUNT have
arrived or TIMEOUT_S has passed, prints each as one JSON line (stamp in ns,
frames, position, orientation z/w, body twist) and exits 0, or 3 if fewer
than COUNT arrived. Reliable, volatile, keep-last 1000: nothing is dropped
on this side.
"""

import json
import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def main(topic, count, timeout_s):
    rclpy.init()
    node = rclpy.create_node("odom_listener")
    got = []
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )
    node.create_subscription(Odometry, topic, got.append, qos)
    print("READY", flush=True)
    deadline = time.monotonic() + timeout_s
    try:
        while len(got) < count and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        for m in got:
            p, tw = m.pose.pose, m.twist.twist
            print(
                json.dumps(
                    {
                        "stamp_ns": m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                        "frame_id": m.header.frame_id,
                        "child_frame_id": m.child_frame_id,
                        "x": p.position.x,
                        "y": p.position.y,
                        "qz": p.orientation.z,
                        "qw": p.orientation.w,
                        "twist": [tw.linear.x, tw.linear.y, tw.angular.z],
                    }
                ),
                flush=True,
            )
        return 0 if len(got) >= count else 3
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], int(sys.argv[2]), float(sys.argv[3])))
