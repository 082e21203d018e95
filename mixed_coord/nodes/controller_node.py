"""controller_node: robot i's tracking law and coupling driving a robot that is not ours.

The same graph role as :mod:`~mixed_coord.nodes.robot_node` (it shares its
tracking error, takes its neighbours' from the relay, sends its sample records
to the supervisor), with the plant outside: the pose comes in from a topic and
the command goes out to the robot's driver. It runs the core's step through
:class:`~mixed_coord.core.agent.RobotAgent` and has no arithmetic of its own
beyond turning messages into poses.

Pose in (``pose_source``, on ``pose_topic``, relative to the node's namespace):

- ``odom`` (default): nav_msgs/Odometry, what a robot driver publishes; its
  twist (body frame, child frame) extrapolates the pose to the tick;
- ``pose``: geometry_msgs/PoseStamped (a motion-capture system), not extrapolated;
- ``plant_state``: mixed_coord_msgs/PlantState of a :mod:`~mixed_coord.nodes.plant_node`,
  the exact state (the unwrapped heading as a double), for lock-step runs that
  equal the in-process engines bit for bit;
- ``tf``: lookups of ``tf_parent_frame -> tf_child_frame`` (``map -> <prefix>robot_<i>/base_link``)
  through the transforms on ``/tf`` and ``/tf_static`` (absolute, as tf2's listener subscribes them;
  remap them with ``-r /tf:=...``), kept in a :class:`~mixed_coord.core.tfbuffer.TFBuffer` of
  ``tf_buffer_s`` seconds; the chain (e.g. ``map -> odom`` from a localiser, ``odom -> base_link`` from
  the driver) is composed at the newest time not later than the tick, each edge interpolated there; not
  extrapolated. A transform the buffer refuses (NaN, not a unit quaternion, a second parent, ...) is
  counted by reason (``poses_refused`` for the frames of the robot's chain, ``tf_refused`` for all); a
  lookup without an answer (unknown frame, disconnected tree, cycle, no data) is no pose at that tick,
  counted in ``tf_lookup_failed``. The graph must not broadcast this robot's base_link back (its
  localisation owns it): the supervisor's ``tf_pose_robots`` names the robot (``launch --pose-source tf``
  sets it), and a second parent of the frame that arrives anyway is refused (``conflict``).

Frames: the poses' frame (the odometry's ``header.frame_id``, ``map`` where it is
empty) is taken as the world frame, and the odometry's ``child_frame_id`` as
the robot's body frame (the command's frame); both go into the sample records,
so the bag's odometry names them and /tf links a driver's odometry frame F to
``map`` (``map -> F``, identity; the driver broadcasts ``F -> base_link``).

Stamps are honoured. Real time: tick k is at t_k on the node's clock (the
graph's start instant on CLOCK_MONOTONIC moved onto ROS time once, at the
first tick; its final counters print sample 0's tick on that clock as
``tick0_ros_ns``); the pose used is the newest one stamped no later than t_k,
extrapolated over t_k − stamp with its body twist by the exact ZOH step
(``extrapolate``). A pose older than ``pose_timeout_s`` is lost localisation:
the controller commands zero, says so on ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, level ERROR, once on the change and every
second while it lasts) and resumes when poses return (level OK). A pose that is
not finite, or from the future by more than one sample, is refused and
counted. Lock-step: sample k is measured once the pose stamped t_k has
arrived (``plant_state``: its sample index is k).

Command out (``cmd_type``, on ``cmd_topic``): geometry_msgs/TwistStamped
(default, what Jazzy's diff_drive_controller takes), geometry_msgs/Twist, or
``wheels``: std_msgs/Float64MultiArray of the model's wheel joint velocities
in rad/s (the forward_command_controller convention; unicycle, omni3 and
mecanum robots). The twist is in the body frame, linear.y for holonomic
robots. Every sample's command is published (``viz_every`` does not thin it).
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from std_msgs.msg import Float64MultiArray

from ..core.agent import Command
from ..core.step import advance
from ..core.tfbuffer import BUFFER_S, LOOKUP_FAILURES, REFUSALS, TFBuffer, TransformError
from ..core.topics import TF_TOPIC, WORLD_FRAME, sample_of_ns, sample_time_ns
from .base import BadParameter, run_node
from .clocksync import offset_from_monotonic_ns
from .messages import Odometry, TFMessage, TwistStamped
from .qos import DATA, HISTORY, POSES_REALTIME, VIEW, latched
from .robot_node import RobotNode, _positive

POSE_SOURCES = ("odom", "pose", "plant_state", "tf")
#: tf2's static transforms: latched (transient local), as tf2's StaticTransformBroadcaster offers them
TF_STATIC_TOPIC = "/tf_static"
CMD_TYPES = ("twist_stamped", "twist", "wheels")
CONTROLLER_NODE = "controller_node"
#: how many poses are kept to choose the newest one not later than a tick
POSE_BUFFER = 64


def yaw_of(q) -> float:
    """Heading (rad) of a quaternion (x, y, z, w): the rotation about z of a planar pose."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class ControllerNode(RobotNode):
    def __init__(self):
        super().__init__(CONTROLLER_NODE)
        where = f"node {self.get_name()}"
        self.pose_source = self.param(
            "pose_source",
            "odom",
            "where the pose comes from: 'odom' "
            "(nav_msgs/Odometry, extrapolated with its twist), 'pose' "
            "(geometry_msgs/PoseStamped, e.g. motion capture), 'plant_state' "
            "(mixed_coord_msgs/PlantState of a plant_node: exact, for lock-step) or 'tf' "
            "(lookups of tf_parent_frame -> tf_child_frame on /tf and /tf_static)",
        )
        if self.pose_source not in POSE_SOURCES:
            raise BadParameter("pose_source", self.pose_source, f"must be one of {', '.join(POSE_SOURCES)}", where)
        self.pose_topic = self.param(
            "pose_topic",
            TF_TOPIC if self.pose_source == "tf" else self.pose_source,
            "the pose topic (relative to the node's namespace unless it starts with '/'); pose_source tf: "
            "/tf (remap /tf and /tf_static as for any tf2 listener)",
        )
        if self.pose_source == "tf" and self.pose_topic != TF_TOPIC:
            raise BadParameter(
                "pose_topic",
                self.pose_topic,
                f"pose_source tf listens on {TF_TOPIC} and {TF_STATIC_TOPIC}, as tf2 does: leave pose_topic "
                f"unset and remap them instead (--ros-args -r {TF_TOPIC}:=NAME -r {TF_STATIC_TOPIC}:=NAME_static)",
                where,
            )
        self.tf_parent_frame = self.param(
            "tf_parent_frame", WORLD_FRAME, "pose_source tf: the frame the pose is looked up in (the target frame)"
        )
        self.tf_child_frame = self.param(
            "tf_child_frame",
            self.child_frame_id,
            "pose_source tf: the robot's frame whose pose is looked up (the source frame; default the robot's "
            "base_link as the graph names it, <prefix>robot_<i>/base_link)",
        )
        self.tf_buffer_s = self.param(
            "tf_buffer_s",
            BUFFER_S,
            "pose_source tf: how long (s) dynamic transforms are kept behind the newest of their edge",
            lo=0.0,
            check=_positive,
        )
        for name in ("tf_parent_frame", "tf_child_frame"):
            frame = getattr(self, name)
            if self.pose_source == "tf" and (not frame or frame.startswith("/")):
                raise BadParameter(name, frame, "must be a frame id: not empty, without a leading '/'", where)
        self.pose_timeout_s = self.param(
            "pose_timeout_s",
            0.5,
            "a pose older than this (s) at a tick is lost "
            "localisation: zero command and a diagnostic; may change at run time",
            lo=0.0,
            check=_positive,
            apply=lambda v: setattr(self, "pose_timeout_s", float(v)),
        )
        self.extrapolate = self.param(
            "extrapolate",
            True,
            "extrapolate an odometry pose to the tick with its body twist (exact ZOH step over t_k - stamp)",
        )
        self.cmd_type = self.param(
            "cmd_type",
            "twist_stamped",
            "command message: 'twist_stamped' "
            "(geometry_msgs/TwistStamped), 'twist' (geometry_msgs/Twist) or 'wheels' "
            "(std_msgs/Float64MultiArray of wheel joint velocities, rad/s)",
        )
        if self.cmd_type not in CMD_TYPES:
            raise BadParameter("cmd_type", self.cmd_type, f"must be one of {', '.join(CMD_TYPES)}", where)
        model = self.agent.model
        if self.cmd_type == "wheels" and not model.wheel_joints:
            raise BadParameter(
                "cmd_type",
                "wheels",
                f"robot {self.robot_id} is a {model.name}, which has no "
                "wheel-velocity command interface: use twist_stamped or twist",
                where,
            )
        self.cmd_topic = self.param(
            "cmd_topic",
            "wheel_controller/commands" if self.cmd_type == "wheels" else "cmd_vel",
            "the command topic (relative to the node's namespace unless it starts with '/')",
        )
        if not self.realtime and self.pose_source in ("pose", "tf"):
            # a tf lookup has no sample to wait for: it interpolates between whatever stamps were broadcast
            why = ": a tf lookup interpolates between the broadcasters' stamps" if self.pose_source == "tf" else ""
            raise BadParameter(
                "pose_source",
                self.pose_source,
                f"lock-step needs the pose of every sample from a plant (plant_state or odom){why}",
                where,
            )

        self.default_child_frame_id = self.child_frame_id
        self.poses = deque(maxlen=POSE_BUFFER)  # (stamp_ns, x, y, θ, twist or None), in arrival order
        self.pose_refused = {"non-finite": 0, "future": 0, "malformed": 0}
        self.poses_received = 0
        self.lost = False
        self.lost_ticks = 0
        self.lost_events = 0
        self._diag_next_ns = 0
        self._ros_offset_ns = None  # ROS time - CLOCK_MONOTONIC, fixed at the first tick
        self._announced = False  # lock-step: poses drive the steps once the graph may start
        self.tf = None
        if self.pose_source == "tf":
            self._setup_tf()
        elif self.pose_source == "plant_state":
            from mixed_coord_msgs.msg import PlantState

            cls, cb = PlantState, self._on_state
        elif self.pose_source == "odom":
            cls, cb = Odometry, self._on_odom
        else:
            cls, cb = PoseStamped, self._on_pose
        if self.tf is None:
            # lock-step: reliable and transient local (the plant's state at t_0 reaches a controller that
            # starts later); real time: best effort, keep last 10, which matches a driver's reliable or
            # best-effort odometry
            self.sub_pose = self.loop.subscribe(
                cls, self._topic(self.pose_topic), cb, POSES_REALTIME if self.realtime else HISTORY
            )
        if self.cmd_type == "wheels":
            self.pub_drive = self.create_publisher(Float64MultiArray, self._topic(self.cmd_topic), DATA)
        else:
            self.pub_drive = self.create_publisher(
                TwistStamped if self.cmd_type == "twist_stamped" else Twist, self._topic(self.cmd_topic), DATA
            )
        self.pub_diag = self.create_publisher(DiagnosticArray, self.fleet_topic("/diagnostics"), DATA)
        self._zero = Command(tuple(float(v) for v in model.input_of(0.0, 0.0, 0.0)), (0.0, 0.0, 0.0), (0.0, 0.0))

    def _topic(self, name: str) -> str:
        return name if name.startswith("/") else self.own_topic(name)

    # --- poses from tf -----------------------------------------------------------

    def _setup_tf(self) -> None:
        """pose_source tf: the buffer and tf2's two subscriptions (/tf: reliable, volatile, keep last 100, as
        tf2's listener; /tf_static: the same, transient local, so the latched static transforms reach a
        controller that starts after their broadcaster)."""
        self.tf = TFBuffer(self.tf_buffer_s)
        self.tf_refused = dict.fromkeys(("future", *REFUSALS), 0)  # every frame's
        self.tf_lookup_failed = dict.fromkeys(LOOKUP_FAILURES, 0)
        self.tf_transforms = 0  # accepted
        self.tf_error = ""  # why the last lookup failed
        self.tf_chain = {self.tf_child_frame, self.tf_parent_frame}  # the frames of the last lookup's chain
        for key in REFUSALS:
            self.pose_refused.setdefault(key, 0)
        self._frames(self.tf_parent_frame, self.tf_child_frame)
        self._warned = set()
        self.sub_pose = self.loop.subscribe(TFMessage, TF_TOPIC, self._on_tf, VIEW)
        self.sub_tf_static = self.loop.subscribe(
            TFMessage, TF_STATIC_TOPIC, lambda msg: self._on_tf(msg, True), latched(100)
        )

    def _on_tf(self, msg, static: bool = False) -> None:
        limit = self.get_clock().now().nanoseconds + int(self.ts * 1e9)
        for ts in msg.transforms:
            s, tr, ro = ts.header.stamp, ts.transform.translation, ts.transform.rotation
            stamp = s.sec * 1_000_000_000 + s.nanosec
            child = ts.child_frame_id.lstrip("/")
            if not static and stamp > limit:
                reason = "future"  # stamped more than a sample ahead of this node's clock
            else:
                reason = self.tf.set_transform(
                    (ts.header.frame_id, child, stamp, (tr.x, tr.y, tr.z), (ro.x, ro.y, ro.z, ro.w)), static
                )
            if reason is None:
                self.tf_transforms += 1
                continue
            self.tf_refused[reason] += 1
            if child in self.tf_chain:
                self.pose_refused[reason] += 1
                if reason not in self._warned and reason != "old":
                    self._warned.add(reason)
                    self.get_logger().warning(
                        f"refused a transform {ts.header.frame_id} -> {child} ({reason}); counted in "
                        "poses_refused"
                        + (
                            f": {child} has another parent (two broadcasters of one frame, or the graph's echo of it: "
                            "the supervisor's tf_pose_robots must name this robot)"
                            if reason == "conflict"
                            else ""
                        )
                    )

    def _tf_known(self) -> bool:
        try:
            self.tf.lookup(self.tf_parent_frame, self.tf_child_frame, 2**62)
        except TransformError:
            return False
        return True

    def _lookup_tf(self, t_k: int) -> None:
        """Look the robot's pose up at t_k; a pose found joins ``poses`` (its stamp t* <= t_k)."""
        try:
            lk = self.tf.lookup(self.tf_parent_frame, self.tf_child_frame, t_k)
        except TransformError as exc:
            self.tf_lookup_failed[exc.reason] += 1
            self.tf_error = f"{exc.reason}: {exc}"
            return
        self.tf_error = ""
        if not self.poses or self.poses[-1][0] != lk.stamp_ns:
            self.poses_received += 1
            self.poses.append((int(lk.stamp_ns), lk.x, lk.y, lk.yaw, None))
            self.tf_chain = set(self.tf.ancestors(self.tf_child_frame)) | set(self.tf.ancestors(self.tf_parent_frame))

    # --- poses in ------------------------------------------------------------

    def _store(self, stamp_ns: int, x, y, th, twist) -> None:
        vals = (x, y, th) + (tuple(twist) if twist is not None else ())
        if not all(math.isfinite(v) for v in vals):
            self.pose_refused["non-finite"] += 1
            return
        if self.realtime and stamp_ns > self.get_clock().now().nanoseconds + int(self.ts * 1e9):
            self.pose_refused["future"] += 1  # stamped more than a sample ahead of this node's clock
            return
        self.poses_received += 1
        self.poses.append(
            (
                int(stamp_ns),
                float(x),
                float(y),
                float(th),
                tuple(float(v) for v in twist) if twist is not None else None,
            )
        )
        if not self.realtime and self._announced:  # lock-step: the sample this pose completes may go on
            self._step()

    def announce_ready(self, node_id: int) -> None:
        super().announce_ready(node_id)
        self._announced = True

    def _frames(self, frame_id: str, child_frame_id: str = "") -> None:
        """The frames of the poses as the robot reports them (empty: the defaults, ``map`` and the graph's body
        frame); they go into the records, hence into the bag and /tf."""
        self.pose_frame_id = frame_id or WORLD_FRAME
        self.child_frame_id = child_frame_id or self.default_child_frame_id

    def _on_state(self, msg) -> None:
        s = msg.header.stamp
        self._frames(msg.header.frame_id)
        self._store(s.sec * 1_000_000_000 + s.nanosec, msg.x, msg.y, msg.theta, msg.twist)

    def _on_odom(self, msg) -> None:
        s, p, t = msg.header.stamp, msg.pose.pose, msg.twist.twist
        o = p.orientation
        self._frames(msg.header.frame_id, msg.child_frame_id)
        self._store(
            s.sec * 1_000_000_000 + s.nanosec,
            p.position.x,
            p.position.y,
            yaw_of((o.x, o.y, o.z, o.w)),
            (t.linear.x, t.linear.y, t.angular.z),
        )

    def _on_pose(self, msg) -> None:
        s, p = msg.header.stamp, msg.pose
        o = p.orientation
        self._frames(msg.header.frame_id)
        self._store(s.sec * 1_000_000_000 + s.nanosec, p.position.x, p.position.y, yaw_of((o.x, o.y, o.z, o.w)), None)

    def _pose_at_sample(self, k: int):
        want = sample_time_ns(k, self.ts)
        for p in reversed(self.poses):
            if sample_of_ns(p[0], self.ts) == k:
                return p
            if p[0] < want:
                break
        return None

    # --- the hooks of RobotNode ----------------------------------------------

    def _pose_ready(self, k: int) -> bool:
        return self._pose_at_sample(k) is not None

    def _set_pose(self, x, y, th) -> None:
        if self.pose_source != "plant_state":
            # a quaternion gives θ mod 2π: continue the heading the robot had (no jump of 2π)
            prev = self.agent.q[2]
            th = prev + math.remainder(th - prev, 2.0 * math.pi)
        self.agent.q = (x, y, th)

    def _tick_ros_ns(self, k: int) -> int:
        if self._ros_offset_ns is None:
            self._ros_offset_ns = offset_from_monotonic_ns(lambda: self.get_clock().now().nanoseconds)
        return self.ticker.deadline_ns(k) + self._ros_offset_ns

    def _observe(self, k: int) -> None:
        if not self.realtime:
            p = self._pose_at_sample(k)
            self._set_pose(p[1], p[2], p[3])
            return
        t_k = self._tick_ros_ns(k)
        if self.tf is not None:
            self._lookup_tf(t_k)
        newest = None
        for p in self.poses:
            if p[0] <= t_k and (newest is None or p[0] > newest[0]):
                newest = p
        age_s = (t_k - newest[0]) / 1e9 if newest is not None else math.inf
        lost = age_s > self.pose_timeout_s
        self._localisation(k, lost, age_s)
        if newest is None:
            return
        _, x, y, th, twist = newest
        if self.extrapolate and twist is not None and age_s > 0 and not lost:
            x, y, th = advance(x, y, th, twist, age_s)
        self._set_pose(x, y, th)

    def _decide(self, k: int, e):
        if self.lost:
            self.lost_ticks += 1
            return self._zero
        return super()._decide(k, e)

    def _actuate(self, k: int, cmd, held: bool) -> None:
        if held:
            return  # a missed tick: the robot is already driving the held command
        u, s, r = cmd.twist
        if self.cmd_type == "wheels":
            msg = Float64MultiArray()
            msg.data = [float(v) for v in self.agent.model.wheel_velocities(cmd.inp)]
            self.pub_drive.publish(msg)
            return
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.angular.z = float(u), float(s), float(r)
        if self.cmd_type == "twist":
            self.pub_drive.publish(tw)
            return
        msg = TwistStamped()
        t_ns = self._tick_ros_ns(k) if self.realtime else sample_time_ns(k, self.ts)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)
        msg.header.frame_id = self.enc_cmd_frame
        msg.twist = tw
        self.pub_drive.publish(msg)

    def _publish_viz(self, twist, coupling, odom) -> None:
        # the pose is the robot's own (its driver publishes odom); the command goes out in _actuate
        self.pub_coupling.publish(coupling)

    @property
    def enc_cmd_frame(self) -> str:
        """The command's frame: the robot's body frame (its odometry's child frame where it names one)."""
        return self.child_frame_id

    # --- localisation diagnostics ----------------------------------------------

    def _localisation(self, k: int, lost: bool, age_s: float) -> None:
        now = time.monotonic_ns()
        changed = lost != self.lost
        if changed and lost:
            self.lost_events += 1
        self.lost = lost
        if not (changed or (lost and now >= self._diag_next_ns)):
            return
        self._diag_next_ns = now + 1_000_000_000
        st = DiagnosticStatus()
        st.level = DiagnosticStatus.ERROR if lost else DiagnosticStatus.OK
        st.name = f"{self.get_namespace().rstrip('/')}/{self.get_name()}: localisation"
        st.hardware_id = f"robot_{self.robot_id}"
        age = "none yet" if math.isinf(age_s) else f"{age_s:.3f} s"
        st.message = (
            f"no pose for {age} (pose_timeout_s {self.pose_timeout_s:g}): commanding zero"
            if lost
            else "poses fresh: tracking"
        )
        st.values = [
            KeyValue(key="sample", value=str(k)),
            KeyValue(key="pose_age_s", value=age),
            KeyValue(key="pose_topic", value=self._topic(self.pose_topic)),
        ]
        if self.tf is not None:
            st.values.append(KeyValue(key="transform", value=f"{self.tf_parent_frame} -> {self.tf_child_frame}"))
            st.values.append(KeyValue(key="lookup", value=self.tf_error or "ok"))
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    # --- graph plumbing --------------------------------------------------------

    def _matched(self):
        checks = super()._matched()
        if self.tf is not None:  # ready once the robot can be localised (the latched statics may come late)
            checks.append((f"the transform {self.tf_parent_frame} -> {self.tf_child_frame} on /tf", self._tf_known))
        if not self.realtime:  # lock-step: the plant must be there to give sample 0
            checks.append(
                (
                    f"a pose publisher on {self._topic(self.pose_topic)}",
                    lambda: self.sub_pose.get_publisher_count() >= 1,
                )
            )
        return checks

    def stats(self) -> dict:
        out = super().stats()
        out.update(
            {
                "node": CONTROLLER_NODE,
                "pose_source": self.pose_source,
                "poses": self.poses_received,
                "poses_refused": dict(self.pose_refused),
                "lost_ticks": self.lost_ticks,
                "lost_events": self.lost_events,
                "tick0_ros_ns": None if self._ros_offset_ns is None else self._tick_ros_ns(0),
            }
        )
        if self.tf is not None:
            out.update(
                tf_transforms=self.tf_transforms,
                tf_refused=dict(self.tf_refused),
                tf_lookup_failed=dict(self.tf_lookup_failed),
                tf_frames=sorted(self.tf.frames()),
                tf_last_pose=list(self.poses[-1][:4]) if self.poses else None,
            )
        return out


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
