"""Child process of the graph tests: records the plants' exact states, as an outside ROS tool would.

    python state_recorder.py DURATION_S ROBOTS [NAMESPACE]

Subscribes ``<NAMESPACE>/robot_<i>/plant_state`` (mixed_coord_msgs/PlantState) for i = 1..ROBOTS, reliable,
keep last 100000 (nothing the plants publish in a test run is dropped from its history), prints ``READY``,
and on SIGINT (or once DURATION_S passes) prints one JSON line: robot -> its states as
``[stamp_ns, x, y, theta, u, s, r]`` in the order they arrived, then exits 0.
"""

import json
import signal
import sys
import time

import rclpy
from mixed_coord_msgs.msg import PlantState
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000, reliability=ReliabilityPolicy.RELIABLE)


def main(argv):
    duration_s, robots = float(argv[0]), int(argv[1])
    ns = argv[2].rstrip("/") if len(argv) > 2 else ""
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("state_recorder")
    states = {i: [] for i in range(1, robots + 1)}

    def callback_for(i):
        def cb(m):
            t = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            states[i].append([t, m.x, m.y, m.theta, *map(float, m.twist)])

        return cb

    for i in states:
        node.create_subscription(PlantState, f"{ns}/robot_{i}/plant_state", callback_for(i), QOS)
    print("READY", flush=True)
    deadline = time.monotonic() + duration_s
    try:
        while not stop and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(states), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
