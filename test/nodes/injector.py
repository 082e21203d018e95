"""Child process of the graph tests: malformed and foreign deliveries on robot 1's neighbour_errors.

    python injector.py DURATION_S

For a scenario where robot 1's only neighbour is robot 2, a unicycle, with
as-measured sharing (robot 2 sends in ``robot_2/base_link``), it publishes
on /robot_1/neighbour_errors every 20 ms one NeighbourErrors (receiver 1,
sample 0) with four bad entries, each wrong in exactly one way:

- robot 2, e_x = NaN                                   -> non-finite
- robot 2, in ``map`` / FRAME_WORLD                    -> frame
- robot 3 (not a neighbour of robot 1), well formed    -> foreign
- robot 2, well formed, sample 10**9                   -> future

and one message addressed to receiver 2 (-> foreign). It also republishes
every delivery the relay makes to robot 1 once more (a duplicate). Prints
``READY`` once publishing; runs until DURATION_S or SIGINT.
"""

import math
import sys
import time
from pathlib import Path

import rclpy
from mixed_coord_msgs.msg import NeighbourErrors, TrackingError
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
TOPIC = "/robot_1/neighbour_errors"
MARK = "injected"  # header.frame_id of everything this process publishes (the relay's is empty)


def entry(robot, k, ex, ey, frame, frame_id):
    te = TrackingError()
    te.header.frame_id = frame_id
    te.robot_id, te.sample_index, te.e_x, te.e_y, te.e_theta, te.frame = robot, k, ex, ey, 0.0, frame
    return te


def bad_messages():
    body2 = (TrackingError.FRAME_BODY, "robot_2/base_link")
    m = NeighbourErrors()
    m.header.frame_id = MARK
    m.receiver, m.sample_index = 1, 0
    m.errors = [
        entry(2, 0, math.nan, 0.0, *body2),
        entry(2, 0, 0.01, 0.02, TrackingError.FRAME_WORLD, "map"),
        entry(3, 0, 0.01, 0.02, TrackingError.FRAME_BODY, "robot_3/base_link"),
        entry(2, 10**9, 0.01, 0.02, *body2),
    ]
    other = NeighbourErrors()
    other.header.frame_id = MARK
    other.receiver, other.sample_index = 2, 0
    other.errors = [entry(1, 0, 0.01, 0.02, TrackingError.FRAME_WORLD, "map")]
    return [m, other]


def main(argv):
    duration_s = float(argv[0])
    rclpy.init()
    node = rclpy.create_node("injector")
    pub = node.create_publisher(NeighbourErrors, TOPIC, QOS)
    counts = {"bad": 0, "duplicates": 0}

    def duplicate(msg):
        if msg.header.frame_id != MARK and msg.errors:
            msg.header.frame_id = MARK
            pub.publish(msg)
            counts["duplicates"] += 1

    node.create_subscription(NeighbourErrors, TOPIC, duplicate, QOS)
    bad = bad_messages()
    print("READY", flush=True)
    deadline = time.monotonic() + duration_s
    next_bad = time.monotonic()
    try:
        while rclpy.ok() and time.monotonic() < deadline:
            now = time.monotonic()
            if now >= next_bad:  # by the clock: its own messages wake spin_once too
                for m in bad:
                    pub.publish(m)
                counts["bad"] += 1
                next_bad = now + 0.02
            rclpy.spin_once(node, timeout_sec=max(0.0, next_bad - time.monotonic()))
    except Exception:
        if rclpy.ok():
            raise
    finally:
        print(f"published {counts}", flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main(sys.argv[1:]))
