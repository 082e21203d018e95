"""Child process of the graph tests: outside robots, as a driver or another simulator would be.

    python fake_robot.py SCENARIO NAMESPACE DURATION_S ODOM_HZ [--blackout I:T0:T1] [--nan I:T]

For every robot i of the scenario, in NAMESPACE/robot_<i>: subscribes
geometry_msgs/TwistStamped on ``cmd_vel``, integrates the latest command
exactly (zero-order hold, its own clock), publishes nav_msgs/Odometry on
``odom`` at ODOM_HZ (best effort, as many drivers do) stamped with the time
of the pose. ``--blackout I:T0:T1``: robot I publishes no odometry from T0
to T1 s after its first command; ``--nan I:T``: at T s robot I publishes one
odometry with a NaN position. It watches ``NAMESPACE/diagnostics``. Prints
``READY``, then at the end one JSON line: every robot's commands (ROS time
stamp ns, u, s, r), the times its blackout began and ended and the stamp
of its last odometry before the blackout, the diagnostics seen (header
stamp, name, level, message), when DURATION_S has passed or on SIGINT.
Exits 0.
"""

import json
import math
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from mixed_coord.core.scenario import load_scenario  # noqa: E402
from mixed_coord.core.step import advance  # noqa: E402

BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)


def main(argv) -> int:
    sc = load_scenario(argv[0])
    ns, duration_s, hz = argv[1].rstrip("/"), float(argv[2]), float(argv[3])
    blackout, nan = {}, {}
    rest = argv[4:]
    for flag, val in zip(rest[::2], rest[1::2]):
        parts = val.split(":")
        if flag == "--blackout":
            blackout[int(parts[0]) - 1] = (float(parts[1]), float(parts[2]))
        elif flag == "--nan":
            nan[int(parts[0]) - 1] = float(parts[1])
    rclpy.init()
    node = rclpy.create_node("fake_robots")
    clock = node.get_clock()
    q = [list(map(float, p)) for p in sc.initial_state()]
    twist = [(0.0, 0.0, 0.0)] * sc.m
    t_state = [None] * sc.m
    cmds = [[] for _ in range(sc.m)]
    first_cmd = [None] * sc.m
    diags = []
    marks = {}

    def now_ns():
        return clock.now().nanoseconds

    def step_to(i, t):
        if t_state[i] is not None and t > t_state[i]:
            q[i] = list(advance(q[i][0], q[i][1], q[i][2], twist[i], (t - t_state[i]) / 1e9))
        t_state[i] = t

    def on_cmd(i):
        def cb(msg):
            t = now_ns()
            step_to(i, t)
            tw = msg.twist
            twist[i] = (tw.linear.x, tw.linear.y, tw.angular.z)
            s = msg.header.stamp
            cmds[i].append((s.sec * 1_000_000_000 + s.nanosec, *twist[i]))
            if first_cmd[i] is None:
                first_cmd[i] = t

        return cb

    pubs = []
    for i in range(sc.m):
        base = f"{ns}/robot_{i + 1}"
        node.create_subscription(TwistStamped, f"{base}/cmd_vel", on_cmd(i), RELIABLE)
        pubs.append(node.create_publisher(Odometry, f"{base}/odom", BEST_EFFORT))
    node.create_subscription(
        DiagnosticArray,
        f"{ns}/diagnostics",
        lambda m: diags.extend(
            (
                m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                s.name,
                int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
                s.message,
            )
            for s in m.status
        ),
        RELIABLE,
    )

    def publish(i, t):
        step_to(i, t)
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t, 1_000_000_000)
        m.header.frame_id = "map"
        m.child_frame_id = f"robot_{i + 1}/base_link"
        x, y, th = q[i]
        if i in nan and first_cmd[i] is not None and "nan" not in marks and t - first_cmd[i] > nan[i] * 1e9:
            x = math.nan
            marks["nan"] = t
        m.pose.pose.position.x, m.pose.pose.position.y = x, y
        m.pose.pose.orientation.z, m.pose.pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
        m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z = twist[i]
        pubs[i].publish(m)

    print("READY", flush=True)
    period = int(1e9 / hz)
    t_next = now_ns()
    end = time.monotonic() + duration_s
    try:
        run(node, sc, now_ns, t_next, period, end, blackout, first_cmd, marks, step_to, publish)
    except (KeyboardInterrupt, Exception):  # SIGINT shut the context down: report what was seen
        pass
    print(json.dumps({"commands": cmds, "marks": marks, "diagnostics": diags}), flush=True)
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    return 0


def _take_all(node) -> None:
    """Every message that has arrived, taken at once (rclpy's spin_once runs one callback per call and its wait
    set costs more than the callback: on a loaded machine the commands would queue up)."""
    for sub in node.subscriptions:
        take, cb = sub.handle.take_message, sub.callback
        with sub.handle:
            while (taken := take(sub.msg_type, sub.raw)) is not None:
                cb(taken[0])


def run(node, sc, now_ns, t_next, period, end, blackout, first_cmd, marks, step_to, publish):
    last_pub = [None] * sc.m
    while time.monotonic() < end and rclpy.ok():
        _take_all(node)
        t = now_ns()
        if t < t_next:
            time.sleep(min(0.002, (t_next - t) / 1e9))  # a command is applied at most 2 ms after it arrives
            continue
        t_next = max(t_next + period, t - period)  # after a stall: on, without a burst of catch-up ticks
        for i in range(sc.m):
            if i in blackout and first_cmd[i] is not None:
                a, b = blackout[i]
                rel = (t - first_cmd[i]) / 1e9
                if a <= rel < b:
                    marks.setdefault(f"blackout_start_{i + 1}", t)
                    marks.setdefault(f"last_pose_{i + 1}", last_pub[i])
                    step_to(i, t)
                    continue
                if rel >= b and f"blackout_start_{i + 1}" in marks:
                    marks.setdefault(f"blackout_end_{i + 1}", t)
            publish(i, t)
            last_pub[i] = t


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
