"""Child process of the graph tests: outside robots localised on tf, as a driver and a localiser would be.

    python tf_robot.py SCENARIO NAMESPACE DURATION_S TF_HZ [--blackout I:T0:T1] [--nan I:T]

For every robot i of the scenario (frames ``<prefix>robot_<i>/odom`` and ``<prefix>robot_<i>/base_link``,
prefix from NAMESPACE as the graph makes it): subscribes geometry_msgs/TwistStamped on
``NAMESPACE/robot_<i>/cmd_vel``, integrates the latest command exactly (zero-order hold, its own clock)
from the scenario's initial pose, publishes once on /tf_static (latched, as tf2's static broadcaster)
``map -> <prefix>robot_<i>/odom``, a localiser's offset of its own for each robot, and on /tf at TF_HZ
``<prefix>robot_<i>/odom -> <prefix>robot_<i>/base_link``, the pose in that odom frame (the ground truth
composed with the inverse offset), stamped with the time of the pose. ``--blackout I:T0:T1``: robot I
publishes no transform from T0 to T1 s after its first command; ``--nan I:T``: at T s robot I publishes
one transform with a NaN translation. It watches ``NAMESPACE/diagnostics`` and /tf (every transform of a
robot's base_link from another parent than its odom frame, in a message of the graph's, one with reference
frames, is an echo). It takes every message that has arrived at once, every 2 ms, and runs ahead of the
graph's processes where the system allows (nice -5): a robot's driver does not share its CPU with them.

Prints ``READY``, then at the end (DURATION_S or SIGINT) one JSON line: every robot's commands (stamp ns,
u, s, r, the ROS time it arrived), ground truth (per robot: ROS stamp ns, CLOCK_MONOTONIC ns, x, y, θ in
``map`` at every stamp it published), the marks (blackout start and end, the NaN), the diagnostics seen
(stamp, name, level, message), the echoes and the number of the graph's messages (with reference frames)
seen on /tf. Exits 0.
"""

import json
import math
import os
import sys
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TransformStamped, TwistStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from tf2_msgs.msg import TFMessage

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from mixed_coord.core.scenario import load_scenario  # noqa: E402
from mixed_coord.core.step import advance  # noqa: E402
from mixed_coord.core.topics import body_frame, frame_prefix  # noqa: E402

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
STATIC = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def offset(i):
    """map -> odom of robot i (0-based): (x, y, θ), a localiser's correction of a drifted odometry."""
    return (0.8 - 0.3 * i, -0.6 + 0.25 * i, 0.5 + 0.4 * i)


def in_odom(q, off):
    """The pose q (map) in the odom frame at ``off`` (map): inv(T_map_odom) T_map_base."""
    c, s = math.cos(off[2]), math.sin(off[2])
    dx, dy = q[0] - off[0], q[1] - off[1]
    return (c * dx + s * dy, -s * dx + c * dy, q[2] - off[2])


def transform(parent, child, t_ns, x, y, th):
    m = TransformStamped()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    m.header.frame_id, m.child_frame_id = parent, child
    m.transform.translation.x, m.transform.translation.y = x, y
    m.transform.rotation.z, m.transform.rotation.w = math.sin(th / 2), math.cos(th / 2)
    return m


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
    try:  # a robot's driver and localiser run on the robot: keep this process ahead of the graph's, where allowed
        os.nice(-5)
    except OSError:
        pass
    prefix = frame_prefix(ns or "/")
    odom = [f"{prefix}robot_{i + 1}/odom" for i in range(sc.m)]
    base = [body_frame(i + 1, prefix) for i in range(sc.m)]
    rclpy.init()
    node = rclpy.create_node("tf_robots")
    clock = node.get_clock()
    q = [list(map(float, p)) for p in sc.initial_state()]
    twist = [(0.0, 0.0, 0.0)] * sc.m
    t_state = [None] * sc.m
    cmds = [[] for _ in range(sc.m)]
    truth = [[] for _ in range(sc.m)]
    first_cmd = [None] * sc.m
    diags, marks = [], {}
    seen = {"echoes": [], "references": 0}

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
            cmds[i].append((s.sec * 1_000_000_000 + s.nanosec, *twist[i], t))
            if first_cmd[i] is None:
                first_cmd[i] = t

        return cb

    def on_tf(raw):
        # raw bytes, decoded only where a message holds a reference frame (the graph's) and a base_link: this
        # process's own transforms (odom -> base_link, never a reference) then cost next to nothing
        if b"/reference\x00" not in raw:
            return
        seen["references"] += 1
        if b"/base_link\x00" in raw:
            for ts in deserialize_message(raw, TFMessage).transforms:
                child = ts.child_frame_id
                if child in base and ts.header.frame_id != odom[base.index(child)]:
                    seen["echoes"].append((ts.header.frame_id, child))

    subs = [
        node.create_subscription(TwistStamped, f"{ns}/robot_{i + 1}/cmd_vel", on_cmd(i), RELIABLE) for i in range(sc.m)
    ]
    subs.append(node.create_subscription(TFMessage, "/tf", on_tf, RELIABLE, raw=True))
    subs.append(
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
    )
    pub_tf = node.create_publisher(TFMessage, "/tf", RELIABLE)
    pub_static = node.create_publisher(TFMessage, "/tf_static", STATIC)
    pub_static.publish(TFMessage(transforms=[transform("map", odom[i], 0, *offset(i)) for i in range(sc.m)]))

    def tick(t):
        out = []
        for i in range(sc.m):
            step_to(i, t)
            if i in blackout and first_cmd[i] is not None:
                a, b = blackout[i]
                rel = (t - first_cmd[i]) / 1e9
                if a <= rel < b:
                    marks.setdefault(f"blackout_start_{i + 1}", t)
                    continue
                if rel >= b and f"blackout_start_{i + 1}" in marks:
                    marks.setdefault(f"blackout_end_{i + 1}", t)
            x, y, th = in_odom(q[i], offset(i))
            if i in nan and first_cmd[i] is not None and "nan" not in marks and t - first_cmd[i] > nan[i] * 1e9:
                x = math.nan
                marks["nan"] = t
            else:
                truth[i].append((t, time.monotonic_ns(), *q[i]))
            out.append(transform(odom[i], base[i], t, x, y, th))
        pub_tf.publish(TFMessage(transforms=out))

    print("READY", flush=True)
    period = int(1e9 / hz)
    t_next = now_ns()
    end = time.monotonic() + duration_s
    try:
        while time.monotonic() < end and rclpy.ok():
            # every message that has arrived, taken at once (rclpy's spin_once runs one callback per call and
            # its wait set costs more than the callback: on a loaded machine the commands would queue up), then
            # a short sleep: a command is applied at most 2 ms after it arrives
            for sub in subs:
                take, cb = sub.handle.take_message, sub.callback
                with sub.handle:
                    while (taken := take(sub.msg_type, sub.raw)) is not None:
                        cb(taken[0])
            t = now_ns()
            if t >= t_next:
                t_next = max(t_next + period, t - period)  # after a stall: on, without a burst of catch-up ticks
                tick(t)
            else:
                time.sleep(min(0.002, (t_next - t) / 1e9))
    except (KeyboardInterrupt, Exception):  # SIGINT shut the context down: report what was seen
        pass
    doc = {"commands": cmds, "truth": truth, "marks": marks, "diagnostics": diags, **seen}
    print(json.dumps(doc), flush=True)
    node.destroy_node()
    if rclpy.ok():
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
