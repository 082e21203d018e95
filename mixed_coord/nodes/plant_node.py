"""plant_node: one simulated robot that behaves like a robot driver.

A plain rclpy node (no supervisor, no graph plumbing): it subscribes a body
twist on ``cmd_vel``, applies the robot model's input limits, integrates the
pose exactly (zero-order hold, :func:`mixed_coord.core.step.advance`) and
publishes ``odom`` and ``plant_state``. Every topic name is relative, so the
node lives in its robot's namespace::

    plant_node --ros-args -r __ns:=/fleet_a/robot_1 -p scenario:=run/scenario.yaml -p robot_id:=1

The scenario file gives the robot's model (its input limits), the sampling
time Ts and the initial pose.

Topics (relative names)
-----------------------
``cmd_vel`` (in)
    geometry_msgs/TwistStamped (``cmd_type: twist_stamped``, the default) or
    geometry_msgs/Twist (``cmd_type: twist``): the body twist (u, s, r) =
    (linear.x, linear.y, angular.z). Reliable, volatile; keep last 10 in real
    time (rclcpp's system default, what ros2_controllers use), 1000 in
    lock-step (no command may be lost there). Read as CDR bytes: a command
    that does not parse is refused as ``malformed``; one with a non-finite
    component as ``non-finite``; one with linear.y != 0 for a non-holonomic
    model (unicycle, car-like) as ``lateral``; in lock-step one for another
    sample than the next as ``wrong-sample``. A refused command is counted
    (and logged once per reason) and never integrated; it does not feed the
    watchdog. linear.z and angular.x/y are ignored (planar robot).
``odom`` (out)
    nav_msgs/Odometry, ``frame_id`` (default ``map``) ->
    ``child_frame_id`` (default ``robot_<i>/base_link``, ``fleet_a/robot_<i>/base_link`` in namespace
    ``/fleet_a/robot_<i>``): the pose at the
    header stamp (plus Gaussian noise of std ``pose_noise_m`` on x and y and
    ``heading_noise_rad`` on θ where set, with those variances in the pose
    covariance), twist = the body twist the plant holds from that instant on.
``plant_state`` (out)
    mixed_coord_msgs/PlantState, one per odom message, with the same stamp:
    the exact state (unwrapped heading, never noisy) and the held twist.

Real-time QoS of ``odom`` and ``plant_state``: reliable, volatile, keep last
1000 (:data:`~mixed_coord.nodes.qos.DATA`); in lock-step reliable,
transient local, keep last 1000 (:data:`~mixed_coord.nodes.qos.HISTORY`), so
a controller that matches late still gets the state at t_0.

Command limits
--------------
inputs = model.input_of(u, s, r); limited = model.limit(inputs, prev, Ts)
(where the model has limits). If limited equals inputs and the model's twist
of those inputs equals the received twist (both up to 1e-12 relative: the
twist -> input -> twist round trip rounds), the *received* twist is integrated
unchanged, so a command the controller already limited integrates bit for bit
as in the in-process engine; otherwise ``model.twist_of(limited)`` (counted
as ``commands_limited``). ``prev`` (the limited input) is kept for the car-like
steering-rate limit.

Time modes (parameter ``mode``)
-------------------------------
``realtime`` (default): a command is applied when it arrives (its header
stamp, if any, is not used: a driver acts on what it receives). On each
arrival and each odom publication the state is advanced from its time to
the node clock's now under the twist held since (one exact ZOH step per
piece, so exact for any interval). odom is published at ``odom_rate_hz`` on
a timer of the node's own clock (not aligned with the controller's ticks),
stamped with the time of the state it carries. Watchdog: no valid command
for ``cmd_vel_timeout_s`` (0: never) -> the twist becomes zero at exactly
last command + cmd_vel_timeout_s (the state is advanced to that instant
under the old twist first), counted in ``watchdog_stops``; the next valid
command resumes.

``lockstep``: command-driven, for exact equality with the in-process engine.
At start the node publishes the state at t_0 (odom + plant_state, sample 0).
A command stamped t_k (sample index k = round(stamp / Ts)) for the next
sample k is integrated over exactly one Ts by one :func:`step.advance` call,
and the state at t_{k+1} is published (odom + plant_state, sample k + 1,
stamp (k+1) Ts, twist = the twist just applied, which the plant goes on
holding). A command for any other sample is refused (``wrong-sample``). The
watchdog does not apply (time only moves with the commands); lock-step needs
``cmd_type: twist_stamped``.

At exit (SIGINT / SIGTERM) the node prints its counters as one JSON line
prefixed ``MIXED_COORD_STATS`` like the graph's nodes: commands accepted,
refused by reason, limited, watchdog stops, odom and plant states published.
Exit status: 0 when stopped (a plant has no end of run of its own), 2 bad
parameters or scenario (one line naming the parameter, its value and what is
allowed).
"""

from __future__ import annotations

import json
import math
import re
import resource
import struct
import sys
import time

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped
from mixed_coord_msgs.msg import PlantState
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core import step
from ..core.topics import (
    FINISHED_TOPIC,
    MODES,
    START_TOPIC,
    STATS_PREFIX,
    WORLD_FRAME,
    body_frame,
    frame_prefix,
    sample_of_ns,
    sample_time_ns,
)
from .base import EXIT_OK, BadParameter, cached_scenario, node_options, run_node
from .clocksync import offset_from_monotonic_ns
from .loop import WaitLoop
from .messages import StepDone
from .plant_parts import _copy_odom, _floats, _same, parse_twist  # noqa: E402
from .qos import DATA, HISTORY, LATCHED

PLANT_NODE = "plant_node"
CMD_TYPES = ("twist_stamped", "twist")
#: why a command was refused (keys of the ``commands_refused`` counters)
REFUSALS = ("malformed", "non-finite", "lateral", "wrong-sample")
ZERO_TWIST = (0.0, 0.0, 0.0)

#: cmd_vel reader in real time: rclcpp's system default (reliable, keep last 10)
CMD_QOS_REALTIME = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)


class PlantNode(Node):
    def __init__(self):
        super().__init__(PLANT_NODE, **node_options())
        where = f"node {self.get_fully_qualified_name()}"
        self._where = where
        self.scenario_path = self._param(
            "scenario",
            "",
            "path to the scenario YAML file: the robot's model "
            "(its input limits), Ts and the initial pose come from it",
        )
        robot_id = self._param(
            "robot_id",
            0,
            "this robot's number, 1..m of the scenario; 0 (default): from the namespace's last part robot_<i>",
            0,
            1_000_000,
        )
        self.mode = self._param(
            "mode",
            "realtime",
            "'realtime' (apply each command on arrival, publish odom at "
            "odom_rate_hz on the node's clock) or 'lockstep' (one Ts per command stamped "
            "k Ts, then the state at t_(k+1))",
        )
        self.odom_rate_hz = self._param(
            "odom_rate_hz",
            50.0,
            "real time: odom / plant_state publication rate (Hz) on the node's own clock",
            0.1,
            1000.0,
        )
        self.cmd_timeout_s = self._param(
            "cmd_vel_timeout_s",
            0.5,
            "real time: no valid command for this long (s) "
            "-> the robot stops (zero twist), as ros2_controllers do; 0: never",
            0.0,
            3600.0,
        )
        self.cmd_type = self._param(
            "cmd_type",
            "twist_stamped",
            "message type of cmd_vel: 'twist_stamped' "
            "(geometry_msgs/TwistStamped) or 'twist' (geometry_msgs/Twist, real time only)",
        )
        self.pose_noise_m = self._param(
            "pose_noise_m",
            0.0,
            "std dev (m) of Gaussian noise added to x and y of "
            "the published odom pose (never to the state or to plant_state)",
            0.0,
            100.0,
        )
        self.heading_noise_rad = self._param(
            "heading_noise_rad",
            0.0,
            "std dev (rad) of Gaussian noise added to the published odom heading (never to the state)",
            0.0,
            math.pi,
        )
        self.noise_seed = self._param("noise_seed", 0, "seed of the pose noise", 0, 2**31 - 1)
        self.frame_id = self._param(
            "frame_id", WORLD_FRAME, "odom header.frame_id and plant_state's frame (the world frame)"
        )
        child = self._param(
            "child_frame_id",
            "",
            "odom child_frame_id; '' (default): robot_<i>/base_link "
            "(with the fleet's prefix in a fleet's namespace: fleet_a/robot_<i>/base_link)",
        )
        self.latency_s = self._param(
            "pose_latency_s",
            0.0,
            "real time: publish each odom / plant_state this long "
            "after the instant it is stamped with (a sensor's or network's latency)",
            0.0,
            10.0,
        )

        if self.mode not in MODES:
            raise BadParameter("mode", self.mode, f"must be one of {', '.join(MODES)}", where)
        if self.cmd_type not in CMD_TYPES:
            raise BadParameter("cmd_type", self.cmd_type, f"must be one of {', '.join(CMD_TYPES)}", where)
        self.lockstep = self.mode == "lockstep"
        if self.lockstep and self.cmd_type != "twist_stamped":
            raise BadParameter(
                "cmd_type",
                self.cmd_type,
                "lock-step needs the commands' stamps: use twist_stamped (or mode realtime)",
                where,
            )
        if not self.frame_id:
            raise BadParameter("frame_id", self.frame_id, "must not be empty", where)
        if not self.scenario_path:
            raise BadParameter("scenario", "", "a scenario YAML file is required (-p scenario:=FILE)", where)
        try:
            sc = cached_scenario(self.scenario_path)
        except OSError as exc:
            raise BadParameter(
                "scenario", self.scenario_path, f"cannot be read ({exc.strerror or exc})", where
            ) from None
        if robot_id == 0:
            m = re.fullmatch(r"robot_(\d+)", self.get_namespace().rstrip("/").rsplit("/", 1)[-1])
            if m is None:
                raise BadParameter(
                    "robot_id", 0, "give robot_id (1..m), or run the node in a namespace ending in robot_<i>", where
                )
            robot_id = int(m.group(1))
        if not 1 <= robot_id <= sc.m:
            raise BadParameter("robot_id", robot_id, f"must be a robot of the scenario, 1..{sc.m}", where)
        self.robot_id = robot_id
        # in a fleet's namespace (/fleet_a/robot_<i>) the body frame carries the fleet's prefix, as the graph's
        ns = self.get_namespace().rstrip("/")
        fleet = (ns.rsplit("/", 1)[0] or "/") if re.fullmatch(r".*/robot_\d+", ns) else "/"
        self.child_frame_id = child or body_frame(robot_id, frame_prefix(fleet))
        self.sc = sc
        self.ts = float(sc.ts_s)
        self.model = sc.models[robot_id - 1]
        self.holonomic = bool(self.model.holonomic)
        self.has_limits = bool(self.model.has_limits)
        self.prev = _floats(self.model.initial_input())
        self.x, self.y, self.th = _floats(sc.initial_state()[robot_id - 1])
        self.twist = ZERO_TWIST
        self.k = 0  # lock-step: the sample of the state; real time: states published
        self.t_ns = None  # time of the state (ns): t_k in lock-step, the node's clock in real time
        self.last_cmd_ns = None  # real time: arrival of the last valid command (None: watchdog not armed)
        self.timeout_ns = int(round(self.cmd_timeout_s * 1e9))
        noisy = self.pose_noise_m > 0 or self.heading_noise_rad > 0
        self.rng = np.random.default_rng(self.noise_seed) if noisy else None

        self.accepted = 0
        self.limited = 0
        self.refused = dict.fromkeys(REFUSALS, 0)
        self.watchdog_stops = 0
        self.odom_published = 0
        self.states_published = 0

        out_qos = HISTORY if self.lockstep else DATA
        self.pub_odom = self.create_publisher(Odometry, "odom", out_qos)
        self.pub_state = self.create_publisher(PlantState, "plant_state", out_qos)
        stamped = self.cmd_type == "twist_stamped"
        self._stamped = stamped
        self.loop = WaitLoop(self)
        self.sub_cmd = self.loop.subscribe(
            TwistStamped if stamped else Twist,
            "cmd_vel",
            self._on_cmd,
            DATA if self.lockstep else CMD_QOS_REALTIME,
            raw=True,
        )
        self._odom = Odometry()
        self._odom.header.frame_id = self.frame_id
        self._odom.child_frame_id = self.child_frame_id
        if noisy:
            cov = [0.0] * 36
            cov[0] = cov[7] = self.pose_noise_m**2
            cov[35] = self.heading_noise_rad**2
            self._odom.pose.covariance = cov
        # Push perturbations of this robot (a disturbance of the plant: its world velocity is added over the
        # window), in samples; real time maps them onto the node's clock from the graph's start instant.
        self.pushes = [
            (p.start_step, p.stop_step, tuple(float(v) for v in p.velocity_mps))
            for p in sc.perturbations
            if p.robot == robot_id - 1 and p.kind == "push"
        ]
        self.start_ros_ns = None
        self.finished = False
        self._outbox = []  # real time, with pose_latency_s: (due_ns, odom, state) not yet published
        # the graph's end of run and (real time) its start instant, in the fleet's namespace
        ns = self.get_namespace()
        fleet = "" if ns.rsplit("/", 1)[0] in ("", "/") else ns.rsplit("/", 1)[0]
        self.loop.subscribe(StepDone, fleet + FINISHED_TOPIC, self._on_finished, LATCHED)
        if not self.lockstep and self.pushes:
            self.loop.subscribe(StepDone, fleet + START_TOPIC, self._on_start, LATCHED)

    # --- parameters -----------------------------------------------------------

    def _param(self, name: str, default, description: str, lo=None, hi=None):
        """Declare a read-only parameter; its value, checked against its type and [lo, hi] (BadParameter)."""
        desc = ParameterDescriptor(description=description, read_only=True, dynamic_typing=True)
        kind = type(default)
        if lo is not None and kind is float:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif lo is not None and kind is int:
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        rng = f" in [{lo:g}, {hi:g}]" if lo is not None else ""
        what = {float: "a number", int: "an integer", str: "a string"}[kind] + rng
        try:
            value = self.declare_parameter(name, default, desc).value
        except InvalidParameterValueException:
            given = getattr(self, "_parameter_overrides", {}).get(name)
            raise BadParameter(
                name, given.value if given is not None else "?", f"must be {what}", self._where
            ) from None
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)  # -p odom_rate_hz:=50
        if not isinstance(value, kind) or isinstance(value, bool):
            raise BadParameter(name, value, f"must be {what}", self._where)
        if lo is not None and not (lo <= value <= hi):  # NaN fails too
            raise BadParameter(name, value, f"must be {what}", self._where)
        return value

    # --- commands ---------------------------------------------------------------

    def _refuse(self, reason: str, detail: str) -> None:
        self.refused[reason] += 1
        if self.refused[reason] == 1:
            self.get_logger().warning(f"refused a command ({reason}: {detail}); further ones are only counted")

    def _limit(self, u: float, s: float, r: float) -> tuple:
        """The twist to integrate for the command (u, s, r): the model's input limits (module docstring)."""
        if not self.has_limits:
            return (u, s, r)
        m = self.model
        inp = _floats(m.input_of(u, s, r))
        lim = _floats(m.limit(inp, self.prev, self.ts))
        self.prev = lim
        if _same(lim, inp) and _same(_floats(m.twist_of(inp)), (u, s, r)):
            return (u, s, r)
        self.limited += 1
        return _floats(m.twist_of(lim))

    def _on_finished(self, msg) -> None:
        self.finished = True  # the supervisor ended the run: this plant's robot is no longer driven

    def _on_start(self, msg) -> None:
        # sample 0's instant on CLOCK_MONOTONIC, moved onto this node's clock
        mono = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.start_ros_ns is None:
            self.start_ros_ns = mono + offset_from_monotonic_ns(lambda: self.get_clock().now().nanoseconds)

    def _push_lockstep(self, k: int) -> None:
        """Lock-step: a push active at sample k moves the robot by its velocity · Ts (as the in-process step)."""
        vx = vy = 0.0
        for a, b, (px, py) in self.pushes:
            if a <= k < b:
                vx, vy = vx + px, vy + py
        if vx or vy:
            self.x, self.y = self.x + vx * self.ts, self.y + vy * self.ts

    def _push_realtime(self, t0_ns: int, t1_ns: int) -> None:
        """Real time: every push window's velocity times its overlap with (t0, t1] (exact: a push moves the
        position only, whatever the body twist does)."""
        if self.start_ros_ns is None:
            return
        ts_ns = self.ts * 1e9
        for a, b, (px, py) in self.pushes:
            lo = max(t0_ns, self.start_ros_ns + a * ts_ns)
            hi = min(t1_ns, self.start_ros_ns + b * ts_ns)
            if hi > lo:
                dt = (hi - lo) * 1e-9
                self.x, self.y = self.x + px * dt, self.y + py * dt

    def _on_cmd(self, raw) -> None:
        now = self.get_clock().now().nanoseconds if not self.lockstep else None
        try:
            stamp, vals = parse_twist(raw, self._stamped)
        except (ValueError, struct.error) as exc:
            self._refuse("malformed", str(exc))
            return
        u, s, r = vals[0], vals[1], vals[5]
        if not all(math.isfinite(v) for v in vals):
            self._refuse("non-finite", f"twist {vals}")
            return
        if not self.holonomic and s != 0.0:
            self._refuse("lateral", f"linear.y = {s!r}, but a {self.model.name} cannot move sideways")
            return
        if self.lockstep:
            k = sample_of_ns(stamp, self.ts)
            if k != self.k:
                self._refuse(
                    "wrong-sample", f"stamped for sample {k} (t = {stamp / 1e9:.9g} s); the next is sample {self.k}"
                )
                return
        else:
            self._advance_to(now)
        u, s, r = float(u), float(s), float(r)
        self.twist = self._limit(u, s, r)
        self.accepted += 1
        if self.lockstep:
            self._integrate(self.ts)
            if self.pushes:
                self._push_lockstep(self.k)
            self.k += 1
            self.t_ns = sample_time_ns(self.k, self.ts)
            self._publish()
        else:
            self.last_cmd_ns = now

    # --- motion ---------------------------------------------------------------------

    def _integrate(self, h: float) -> None:
        """Advance the state by h seconds under the held twist: one exact ZOH step."""
        if self.twist == ZERO_TWIST or h <= 0.0:
            return
        x, y, th = step.advance(self.x, self.y, self.th, self.twist, h)
        self.x, self.y, self.th = float(x), float(y), float(th + 0.0)

    def _advance_to(self, t_ns: int) -> None:
        """Real time: the state at t_ns (the watchdog stops the robot on the way where it is due)."""
        if t_ns <= self.t_ns:
            return  # the clock went back: keep the state where it is
        if self.pushes:
            self._push_realtime(self.t_ns, t_ns)
        if self.last_cmd_ns is not None and self.timeout_ns > 0:
            stop_ns = self.last_cmd_ns + self.timeout_ns
            if stop_ns < t_ns:
                if stop_ns > self.t_ns:
                    self._integrate((stop_ns - self.t_ns) * 1e-9)
                    self.t_ns = stop_ns
                self.last_cmd_ns = None
                if self.twist != ZERO_TWIST:
                    self.watchdog_stops += 1
                    self.twist = ZERO_TWIST
        self._integrate((t_ns - self.t_ns) * 1e-9)
        self.t_ns = t_ns

    def _on_timer(self) -> None:
        self._advance_to(self.get_clock().now().nanoseconds)
        self._publish()

    def _flush(self) -> None:
        """Real time, with pose_latency_s: publish what is due."""
        now = self.get_clock().now().nanoseconds
        while self._outbox and self._outbox[0][0] <= now:
            _, odom, state = self._outbox.pop(0)
            self.pub_odom.publish(odom)
            self.pub_state.publish(state)

    # --- output ---------------------------------------------------------------------

    def _publish(self) -> None:
        t_ns = self.t_ns
        sec, nsec = divmod(t_ns, 1_000_000_000)
        u, s, r = self.twist
        x, y, th = self.x, self.y, self.th
        if self.rng is not None:
            nx, ny, nth = self.rng.standard_normal(3).tolist()
            x += self.pose_noise_m * nx
            y += self.pose_noise_m * ny
            th += self.heading_noise_rad * nth
        o = self._odom
        o.header.stamp.sec, o.header.stamp.nanosec = sec, nsec
        p = o.pose.pose
        p.position.x, p.position.y = x, y
        half = 0.5 * th
        p.orientation.z, p.orientation.w = math.sin(half), math.cos(half)
        o.twist.twist.linear.x, o.twist.twist.linear.y, o.twist.twist.angular.z = u, s, r
        self.odom_published += 1
        st = PlantState()
        st.header.stamp.sec, st.header.stamp.nanosec = sec, nsec
        st.header.frame_id = self.frame_id
        st.robot_id = self.robot_id
        st.sample_index = self.k
        st.x, st.y, st.theta = self.x, self.y, self.th
        st.twist = [u, s, r]
        if self.latency_s > 0 and not self.lockstep:
            # delivered late: the message keeps the stamp of the instant it describes
            self._outbox.append((t_ns + int(self.latency_s * 1e9), _copy_odom(o), st))
        else:
            self.pub_odom.publish(o)
            self.pub_state.publish(st)
        self.states_published += 1
        if not self.lockstep:
            self.k += 1

    # --- running --------------------------------------------------------------------

    def stats(self) -> dict:
        return {
            "robot_id": self.robot_id,
            "mode": self.mode,
            "model": self.model.name,
            "commands_accepted": self.accepted,
            "commands_refused": dict(self.refused),
            "commands_limited": self.limited,
            "watchdog_stops": self.watchdog_stops,
            "odom_published": self.odom_published,
            "plant_states_published": self.states_published,
            "state": [self.x, self.y, self.th],
            "state_stamp_ns": self.t_ns,
        }

    def print_stats(self) -> None:
        ru = resource.getrusage(resource.RUSAGE_SELF)
        doc = {"node": self.get_name(), **self.stats(), "cpu_user_s": ru.ru_utime, "cpu_sys_s": ru.ru_stime}
        print(STATS_PREFIX + json.dumps(doc, sort_keys=True), flush=True)

    @staticmethod
    def stopped_status() -> int:
        """A plant runs until it is stopped: stopped in the middle of a step (:mod:`.loop`), it ends as
        :meth:`steps` does on a stop, with 0."""
        return EXIT_OK

    def steps(self):
        """The node's step machine (:mod:`~mixed_coord.nodes.loop`): commands are handled as they arrive;
        in real time odom is published every 1 / odom_rate_hz (and, with pose_latency_s, what is due is
        published every eighth of the shorter of the latency and that period), on CLOCK_MONOTONIC, until the
        graph's end of run or a shutdown. Returns 0."""
        try:
            if self.lockstep:
                self.t_ns = sample_time_ns(0, self.ts)
                self._publish()  # the state at t_0 (transient local: a late controller still gets it)
                while not self.finished and (yield self.loop.wait(0.25)):
                    pass
                return EXIT_OK
            self.t_ns = self.get_clock().now().nanoseconds
            self._publish()
            period = int(1e9 / self.odom_rate_hz)
            flush = int(max(0.001, min(self.latency_s, 1.0 / self.odom_rate_hz) / 8) * 1e9)
            now = time.monotonic_ns()
            next_odom, next_flush = now + period, (now + flush if self.latency_s > 0 else None)
            while not self.finished:
                now = time.monotonic_ns()
                if now >= next_odom:
                    self._on_timer()
                    next_odom = _next_tick(next_odom, period, now)
                if next_flush is not None and now >= next_flush:
                    self._flush()
                    next_flush = _next_tick(next_flush, flush, now)
                due = next_odom if next_flush is None else min(next_odom, next_flush)
                if not (yield self.loop.wait(max(0, due - time.monotonic_ns()) / 1e9)):
                    break
        except KeyboardInterrupt:
            pass
        finally:
            self.print_stats()
        return EXIT_OK


def _next_tick(tick_ns: int, period_ns: int, now_ns: int) -> int:
    """The next tick of a periodic timer after ``now_ns`` (ticks it missed are skipped, as rcl's timers do)."""
    tick_ns += period_ns
    if tick_ns <= now_ns:
        tick_ns += ((now_ns - tick_ns) // period_ns + 1) * period_ns
    return tick_ns


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    sys.exit(main())
