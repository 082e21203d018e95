"""plant_node: one simulated robot driven over cmd_vel, as a robot driver is.

The node runs as a child process in a robot namespace of a private ROS
domain; the test drives it with an rclpy node of its own (a private context
in this process): TwistStamped / Twist commands out, Odometry and PlantState
in. (1) lock-step: the states equal step.advance applied in-process to the
same twists, bit for bit; (2) real time: odom at about odom_rate_hz, the pose
the exact ZOH solution over the plant's own stamps; (3) the watchdog stops the
robot when the commands stop, a later command resumes it; (4) malformed,
non-finite, lateral and wrong-sample commands are refused, counted, and
change nothing; (5) a command over the model's limits is limited; bad
parameters exit with status 2 naming the parameter.

Every wait is bounded; the plant is stopped by its pid (SIGINT).
"""

import json
import math
import sys
import time

import pytest

from graph_util import write_scenario
from rosutil import ChildProcess

pytestmark = pytest.mark.ros

NS = "/fleet_t/robot_{}"
# robot 1 unicycle (v_max 0.5 m/s), 2 omni3, 3 car-like (steering rate limited), 4 mecanum
OVERRIDES = {
    "robots.types": "u-o-c-m",
    "time.steps": 200,
    "perturbations": [],
    "models.unicycle.v_max_mps": 0.5,
    "models.carlike.steering_rate_max_radps": 1.0,
}
START_S = 30.0  # bound on the plant's start-up and discovery (a loaded machine)
REPLY_S = 10.0  # bound on one lock-step round trip


@pytest.fixture
def scenario(tmp_path):
    return write_scenario(tmp_path / "scenario.yaml", OVERRIDES)


def start_plant(env, scenario, robot, *params):
    argv = [
        sys.executable,
        "-m",
        "mixed_coord.nodes.plant_node",
        "--ros-args",
        "-r",
        f"__ns:={NS.format(robot)}",
        "-p",
        f"scenario:={scenario}",
        "-p",
        f"robot_id:={robot}",
    ]
    for p in params:
        argv += ["-p", p]
    return ChildProcess(argv, env=env, name=f"plant_node robot_{robot}")


def stop_and_stats(plant) -> dict:
    rc = plant.stop()
    assert rc == 0, plant.describe()
    lines = [ln for ln in plant.stdout().splitlines() if ln.startswith("MIXED_COORD_STATS ")]
    assert len(lines) == 1, plant.describe()
    return json.loads(lines[0].split(" ", 1)[1])


class Driver:
    """The controller's side: a cmd_vel publisher, odom and plant_state subscribers, in the robot's namespace."""

    def __init__(self, ctx, robot, lockstep, stamped=True):
        import rclpy
        from geometry_msgs.msg import Twist, TwistStamped
        from mixed_coord_msgs.msg import PlantState
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node = rclpy.create_node("plant_driver", namespace=NS.format(robot), context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.stamped = stamped
        self.msg_type = TwistStamped if stamped else Twist
        out = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        # transient local in lock-step (the state at t_0 comes from the plant's history); volatile in real
        # time, where the plant's writers are volatile
        dur = DurabilityPolicy.TRANSIENT_LOCAL if lockstep else DurabilityPolicy.VOLATILE
        inp = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=dur
        )
        self.pub = self.node.create_publisher(self.msg_type, "cmd_vel", out)
        self.states, self.odoms = [], []
        self.sub_state = self.node.create_subscription(PlantState, "plant_state", self.states.append, inp)
        self.sub_odom = self.node.create_subscription(Odometry, "odom", self.odoms.append, inp)

    def spin_until(self, predicate, timeout_s):
        deadline = time.monotonic() + timeout_s
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0:
                return bool(predicate())
            self.ex.spin_once(timeout_sec=min(0.02, left))
        return True

    def spin_for(self, duration_s):
        self.spin_until(lambda: False, duration_s)

    def matched(self, timeout_s=START_S):
        return self.spin_until(
            lambda: (
                self.pub.get_subscription_count() >= 1
                and self.sub_state.get_publisher_count() >= 1
                and self.sub_odom.get_publisher_count() >= 1
            ),
            timeout_s,
        )

    def command(self, twist, k=None, ts=None, stamp_ns=None):
        """Publish (u, s, r), stamped t_k (or stamp_ns) where the type has a header; returns the message."""
        msg = self.msg_type()
        tw = msg.twist if self.stamped else msg
        tw.linear.x, tw.linear.y, tw.angular.z = (float(v) for v in twist)
        if self.stamped:
            if stamp_ns is None:
                stamp_ns = int(round(k * ts * 1e9)) if k is not None else time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            msg.header.frame_id = self.node.get_namespace().strip("/").rsplit("/", 1)[-1] + "/base_link"
        self.pub.publish(msg)
        return msg

    def close(self):
        self.ex.remove_node(self.node)
        self.ex.shutdown(timeout_sec=0.0)
        self.node.destroy_node()


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def pose(st):
    return (st.x, st.y, st.theta)


def twist_of(st):
    return tuple(float(v) for v in st.twist)


def advance(q, twist, h):
    """The in-process step (what RobotAgent.advance does, floats)."""
    from mixed_coord.core import step

    x, y, th = step.advance(q[0], q[1], q[2], twist, h)
    return float(x), float(y), float(th + 0.0)


def feasible_twists(model, n):
    """n body twists the robot's model can produce within its limits (what a controller would send)."""
    out = []
    for k in range(n):
        a, b = math.sin(0.3 * k), math.cos(0.2 * k)
        if model.name == "carlike":  # (v, delta) -> twist: delta from 0 (the initial steering), < 0.005 rad a sample
            out.append(tuple(float(v) for v in model.twist_of((0.3 + 0.1 * a, 0.15 * math.sin(0.03 * k)))))
        elif model.holonomic:
            out.append((0.2 + 0.1 * a, -0.15 * b, 0.5 * a * b))
        else:
            out.append((0.3 + 0.1 * a, 0.0, 0.8 * b))
    return out


# --- (1) lock-step: bit for bit -------------------------------------------------------------------------------


@pytest.mark.parametrize("robot", [1, 2, 3])  # unicycle (limits on), omni3 (lateral speed), car-like (stateful)
def test_lockstep_states_equal_the_in_process_step_bit_for_bit(graph_env, rclpy_ctx, scenario, robot):
    from mixed_coord.core.scenario import load_scenario

    sc = load_scenario(str(scenario))
    model, ts = sc.models[robot - 1], sc.ts_s
    twists = feasible_twists(model, 50)
    with start_plant(graph_env, scenario, robot, "mode:=lockstep") as plant:
        drv = Driver(rclpy_ctx, robot, lockstep=True)
        try:
            assert drv.matched(), plant.describe()
            assert drv.spin_until(lambda: len(drv.states) >= 1, START_S), plant.describe()
            for k, tw in enumerate(twists):
                drv.command(tw, k, ts)
                assert drv.spin_until(lambda k=k: len(drv.states) >= k + 2, REPLY_S), (k, plant.describe())
            drv.spin_until(lambda: len(drv.odoms) >= len(twists) + 1, REPLY_S)
            drv.spin_for(0.1)
        finally:
            drv.close()
        stats = stop_and_stats(plant)
    q = tuple(float(v) for v in sc.initial_state()[robot - 1])
    states = drv.states
    assert [s.sample_index for s in states] == list(range(51))
    assert states[0].robot_id == robot and states[0].header.frame_id == "map"
    assert pose(states[0]) == q and twist_of(states[0]) == (0.0, 0.0, 0.0)
    for k, tw in enumerate(twists):
        q = advance(q, tw, ts)
        st = states[k + 1]
        assert stamp_ns(st) == int(round((k + 1) * ts * 1e9))
        assert pose(st) == q, k  # bit for bit, the unwrapped heading included
        assert twist_of(st) == tw, k  # the controller's twist, integrated unchanged
    odoms = drv.odoms
    assert len(odoms) == 51
    # in /fleet_t/robot_<i> the body frame carries the fleet's prefix
    assert odoms[-1].header.frame_id == "map" and odoms[-1].child_frame_id == f"fleet_t/robot_{robot}/base_link"
    assert (odoms[-1].pose.pose.position.x, odoms[-1].pose.pose.position.y) == q[:2]
    yaw = 2.0 * math.atan2(odoms[-1].pose.pose.orientation.z, odoms[-1].pose.pose.orientation.w)
    assert abs(math.remainder(yaw - q[2], 2 * math.pi)) < 1e-12
    assert stats["commands_accepted"] == 50 and stats["commands_limited"] == 0, stats
    assert sum(stats["commands_refused"].values()) == 0, stats


# --- (4), (5) refused and limited commands (lock-step: exact) ----------------------------------------------------


def test_refused_commands_change_nothing_and_limits_apply(graph_env, rclpy_ctx, scenario):
    from rclpy.serialization import serialize_message

    from mixed_coord.core.scenario import load_scenario

    sc = load_scenario(str(scenario))
    model, ts = sc.models[0], sc.ts_s  # robot 1: a unicycle, v_max 0.5 m/s
    with start_plant(graph_env, scenario, 1, "mode:=lockstep") as plant:
        drv = Driver(rclpy_ctx, 1, lockstep=True)
        try:
            assert drv.matched(), plant.describe()
            assert drv.spin_until(lambda: len(drv.states) >= 1, START_S), plant.describe()
            drv.command((0.2, 0.0, 0.1), 0, ts)
            assert drv.spin_until(lambda: len(drv.states) >= 2, REPLY_S), plant.describe()
            drv.command((math.nan, 0.0, 0.0), 1, ts)  # non-finite
            drv.command((0.2, 0.0, math.inf), 1, ts)  # non-finite
            drv.command((0.2, 0.1, 0.0), 1, ts)  # lateral: a unicycle cannot move sideways
            drv.command((0.2, 0.0, 0.1), 5, ts)  # wrong sample (not the next one)
            drv.command((0.2, 0.0, 0.1), 0, ts)  # wrong sample (already done)
            good = drv.msg_type()
            good.twist.linear.x = 0.2
            drv.pub.publish(serialize_message(good)[:-8])  # malformed: a truncated TwistStamped
            drv.command((1.0, 0.0, 0.2), 1, ts)  # over v_max: limited to (0.5, 0, 0.1)
            assert drv.spin_until(lambda: len(drv.states) >= 3, REPLY_S), plant.describe()
            drv.spin_for(0.3)  # nothing else may come
        finally:
            drv.close()
        stats = stop_and_stats(plant)
    states = drv.states
    assert [s.sample_index for s in states] == [0, 1, 2]
    q1 = advance(tuple(float(v) for v in sc.initial_state()[0]), (0.2, 0.0, 0.1), ts)
    assert pose(states[1]) == q1
    limited = tuple(float(v) for v in model.twist_of(model.limit(model.input_of(1.0, 0.0, 0.2), (0.2, 0.1), ts)))
    assert limited == pytest.approx((0.5, 0.0, 0.1), abs=1e-15)
    assert twist_of(states[2]) == limited
    assert pose(states[2]) == advance(q1, limited, ts)  # the refused commands moved nothing
    assert stats["commands_refused"] == {"malformed": 1, "non-finite": 2, "lateral": 1, "wrong-sample": 2}, stats
    assert stats["commands_accepted"] == 2 and stats["commands_limited"] == 1, stats


# --- (2) real time: rate and exact ZOH --------------------------------------------------------------------------


def test_realtime_odom_rate_and_exact_zoh_over_the_plants_stamps(graph_env, rclpy_ctx, scenario):
    rate_hz, twist = 50.0, (0.3, 0.0, 0.4)
    # the watchdog well out of the way (it has its own test): a stalled test process must not stop the robot
    with start_plant(
        graph_env,
        scenario,
        1,
        "mode:=realtime",
        f"odom_rate_hz:={rate_hz}",
        "cmd_vel_timeout_s:=5.0",
        "cmd_type:=twist",
    ) as plant:
        drv = Driver(rclpy_ctx, 1, lockstep=False, stamped=False)
        try:
            assert drv.matched(), plant.describe()
            assert drv.spin_until(lambda: len(drv.states) >= 3, START_S), plant.describe()
            t0 = time.monotonic()
            while time.monotonic() - t0 < 2.0:  # 20 Hz, the controller's own rate
                drv.command(twist)
                drv.spin_for(0.05)
            drv.spin_for(0.1)
        finally:
            drv.close()
        stats = stop_and_stats(plant)
    states = drv.states
    assert [s.sample_index for s in states] == list(range(states[0].sample_index, states[0].sample_index + len(states)))
    moving = [s for s in states if twist_of(s) == twist]
    assert len(moving) >= 10, [twist_of(s) for s in states]
    # odom's own rate over the commanded window, on its own stamps (generous: a loaded 2-core machine)
    span_s = (stamp_ns(moving[-1]) - stamp_ns(moving[0])) * 1e-9
    rate = (len(moving) - 1) / span_s
    assert 0.3 * rate_hz < rate < 1.5 * rate_hz, (rate, span_s)
    # the moving states are one run of consecutive states, and each is the exact ZOH solution of the one
    # before over the interval between their stamps; the last, of the first over the whole interval
    idx = [states.index(s) for s in moving]
    assert idx == list(range(idx[0], idx[0] + len(idx)))
    for a, b in zip(moving, moving[1:]):
        exact = advance(pose(a), twist, (stamp_ns(b) - stamp_ns(a)) * 1e-9)
        assert max(abs(p - e) for p, e in zip(pose(b), exact)) < 1e-9
    exact = advance(pose(moving[0]), twist, (stamp_ns(moving[-1]) - stamp_ns(moving[0])) * 1e-9)
    assert max(abs(p - e) for p, e in zip(pose(moving[-1]), exact)) < 1e-9
    # odom carries the same pose (no noise) and twist at the same stamps
    by_stamp = {stamp_ns(s): s for s in states}
    for o in drv.odoms:
        st = by_stamp.get(stamp_ns(o))
        if st is not None:
            assert (o.pose.pose.position.x, o.pose.pose.position.y) == (st.x, st.y)
            assert (o.twist.twist.linear.x, o.twist.twist.linear.y, o.twist.twist.angular.z) == twist_of(st)
    assert stats["commands_accepted"] >= 10 and sum(stats["commands_refused"].values()) == 0, stats
    assert stats["odom_published"] >= len(drv.odoms) > 0, stats


# --- (3) real time: the watchdog --------------------------------------------------------------------------------


def test_watchdog_stops_the_robot_when_commands_stop_and_a_command_resumes(graph_env, rclpy_ctx, scenario):
    timeout_s, twist = 0.3, (0.3, 0.0, -0.2)
    with start_plant(
        graph_env,
        scenario,
        1,
        "mode:=realtime",
        "odom_rate_hz:=50.0",
        f"cmd_vel_timeout_s:={timeout_s}",
        "pose_noise_m:=0.01",
        "heading_noise_rad:=0.01",
        "noise_seed:=7",
    ) as plant:
        drv = Driver(rclpy_ctx, 1, lockstep=False)
        try:
            assert drv.matched(), plant.describe()
            assert drv.spin_until(lambda: len(drv.states) >= 3, START_S), plant.describe()
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.0:
                last_sent_ns = time.time_ns()  # CLOCK_REALTIME, the plant's ROS (system) clock
                drv.command(twist, stamp_ns=last_sent_ns)
                drv.spin_for(0.05)
            n_sent = len(drv.states)

            def stopped():
                return any(twist_of(s) == (0.0, 0.0, 0.0) and stamp_ns(s) > last_sent_ns for s in drv.states[n_sent:])

            assert drv.spin_until(stopped, timeout_s + 10.0), plant.describe()
            # stays stopped: ten states more at least (0.2 s at 50 Hz; however long a stalled machine takes)
            n_stop = len(drv.states)
            assert drv.spin_until(lambda: len(drv.states) >= n_stop + 10, 10.0), plant.describe()
            drv.spin_for(0.1)
            resume_from = len(drv.states)
            drv.command(twist)
            assert drv.spin_until(lambda: any(twist_of(s) == twist for s in drv.states[resume_from:]), REPLY_S)
            drv.spin_for(0.1)
        finally:
            drv.close()
        stats = stop_and_stats(plant)
    states = drv.states
    # the stop: the state after the last one that moved under the commands sent before the pause
    stop_at = 1 + max(i for i, s in enumerate(states[:resume_from]) if twist_of(s) == twist)
    first_stop = states[stop_at]
    # it stopped no earlier than the last command's arrival + timeout, and not long after (generous slack)
    lag_s = (stamp_ns(first_stop) - last_sent_ns) * 1e-9
    assert timeout_s - 1e-3 <= lag_s < timeout_s + 3.0, lag_s
    stopped_states = states[stop_at:resume_from]
    assert len(stopped_states) >= 5
    assert all(pose(s) == pose(first_stop) and twist_of(s) == (0.0, 0.0, 0.0) for s in stopped_states)
    # odom: zero twist while stopped; its pose is noisy (around the exact, noise-free plant_state)
    by_stamp = {stamp_ns(s): s for s in stopped_states}
    noisy = [(o, by_stamp[stamp_ns(o)]) for o in drv.odoms if stamp_ns(o) in by_stamp]
    assert len(noisy) >= 5
    for o, st in noisy:
        assert (o.twist.twist.linear.x, o.twist.twist.angular.z) == (0.0, 0.0)
        assert abs(o.pose.pose.position.x - st.x) < 0.1 and abs(o.pose.pose.position.y - st.y) < 0.1
        assert o.pose.covariance[0] == pytest.approx(1e-4)
    assert len({o.pose.pose.position.x for o, _ in noisy}) == len(noisy)  # fresh noise each message
    assert stats["watchdog_stops"] >= 1, stats


# --- bad parameters ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "params, name",
    [
        (["mode:=fast"], "mode"),
        (["odom_rate_hz:=-1.0"], "odom_rate_hz"),
        (["robot_id:=9"], "robot_id"),
        (["mode:=lockstep", "cmd_type:=twist"], "cmd_type"),
    ],
)
def test_bad_parameter_exits_2_naming_it(graph_env, scenario, params, name):
    with start_plant(graph_env, scenario, 1, *params) as plant:
        rc = plant.wait(60)
        err = plant.stderr()
        assert rc == 2, plant.describe()
    assert f"{name}: invalid value" in err and err.count("error:") == 1, err
