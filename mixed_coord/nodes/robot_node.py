"""robot_node: one robot (plant + controller) as a ROS 2 node.

It moves messages in and out of :class:`~mixed_coord.core.agent.RobotAgent`,
the same object the in-process engine runs; it contains no control
arithmetic. Robot i (1-based, parameter ``robot_id``) publishes (in a fleet's namespace every robot frame carries
the fleet's prefix, ``fleet_a/robot_<i>/base_link``)

- ``/robot_<i>/tracking_error`` (mixed_coord_msgs/TrackingError): sample k's
  *shared* error ``RobotAgent.shared(e_k)`` in the frame the scenario's
  sharing mode implies (as-measured, the default: e_x, e_y exactly as its own
  law uses them, body frame ``robot_<i>/base_link`` / FRAME_BODY for a
  non-holonomic model, world frame ``map`` / FRAME_WORLD for a holonomic one; world-frame
  sharing: always ``map``), e_theta as measured. The relay forwards these
  numbers unchanged, so receivers get exactly what the in-process engine
  passes through its delay line;
- ``/robot_<i>/reference`` (geometry_msgs/PoseStamped, ``map``): the reference pose at t_k;
- ``/robot_<i>/odom`` (nav_msgs/Odometry, ``map`` -> ``robot_<i>/base_link``): the pose
  at t_k, twist = the body twist (u, s, r) held from t_k (zero at k = N);
- ``/robot_<i>/cmd_vel`` (geometry_msgs/TwistStamped, ``robot_<i>/base_link``, stamped t_k): that body twist;
- ``/robot_<i>/coupling`` (geometry_msgs/Vector3Stamped): (c_x, c_y) in the frame of its own law;
- ``/mixed_coord/sample_records`` (mixed_coord_msgs/SampleRecord, see :mod:`mixed_coord.nodes.records`): sample
  k's pose, reference, twist and coupling and the deliveries received since the last record, for the
  supervisor's bag, /tf and markers; in lock-step also the acknowledgement that sample k is finished. The
  four visualisation topics above are published at every ``viz_every``-th sample (default every sample);
  the record always carries every sample;
- ``/robot_<i>/link_stats`` (LinkStats, one per neighbour, plus ``sender = 0`` for
  everything from non-neighbours): its receive counters.

It subscribes ``/robot_<i>/neighbour_errors`` (NeighbourErrors from the
relay) and, in lock-step mode, ``/clock``. Every entry is validated
(:mod:`mixed_coord.nodes.validation`) and then offered to the core
:class:`~mixed_coord.core.delay.Inbox`, which keeps the newest sample per
neighbour and drops duplicates and stale samples.

Lock-step sample k: measure e_k (once /clock = t_c with k <= c + LOCKSTEP_WINDOW: the supervisor
trails the robots by a bounded number of samples), publish tracking_error; wait for the relay's
NeighbourErrors for sample k (the "deliveries complete" marker) *and* for every entry that is due at k
(neighbour j's sample k - d_ij, so a stray marker cannot make it compute early); then command, publish
cmd_vel, coupling and odom, advance, publish the sample record, and go on with k + 1. At k = N it only
measures and publishes. Messages are written as CDR bytes (:mod:`mixed_coord.nodes.cdr`), and
deliveries read from them, without building rclpy message objects.

Real-time sample k (every Ts on CLOCK_MONOTONIC from the start the supervisor announces):
take the deliveries that have arrived (the node sleeps to the tick rather
than waking for each), measure, publish, command with whatever neighbour
values are held (none: no term), advance. A tick that starts more than Ts/2 late is an overrun; ticks
that were missed altogether are overruns too: the previous command is
held through them (zero-order hold) and each of their samples is still measured and published
(late, with the held command), so a robot that runs produces every sample. A node that starts after sample 0
(restarted, or started late) joins at the current sample from its reference
pose, i.e. with zero error. ``stale_after_s`` > 0 drops held neighbour values
older than that in real time (default 0: keep the last value, as the spec
says; lock-step always keeps it).
"""

from __future__ import annotations

import math
import struct
import sys
import time

from ..core.agent import RobotAgent
from ..core.delay import Inbox
from ..core.topics import (
    CLOCK_TOPIC,
    LOCKSTEP_WINDOW,
    ROBOT_NODE,
    SAMPLE_RECORD_TOPIC,
    SUPERVISOR_NODE,
    WORLD_FRAME,
    body_frame,
    robot_topic,
    sample_of_ns,
    sample_time_ns,
)
from . import cdr, records
from .base import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, BadParameter, GraphNode, run_node
from .messages import (
    Clock,
    LinkStats,
    NeighbourErrors,
    Odometry,
    PoseStamped,
    SampleRecord,
    TrackingError,
    TwistStamped,
    Vector3Stamped,
    link_stats_msg,
)
from .qos import DATA, HISTORY, STATS
from .validation import EntryChecker, own_frame, sent_frame

ZERO_TWIST = (0.0, 0.0, 0.0)
#: how often a robot looks up whether its visualisation topics have readers (s)
VIZ_READERS_S = 0.25
_ZERO2 = (0.0, 0.0)


def _positive(v):
    return None if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else "must be a finite number > 0"


class RobotNode(GraphNode):
    def __init__(self, name: str = ROBOT_NODE):
        super().__init__(name, robot_level=True)
        self.robot_id = self.param("robot_id", 0, "this robot's number, 1..m (robot_<i> in topic names)", lo=0)
        self.stale_after_s = self.param(
            "stale_after_s",
            0.0,
            "real-time mode: drop held neighbour values older "
            "than this (s); 0 keeps the last value for ever (the spec's semantics; "
            "lock-step always does); may change at run time",
            lo=0.0,
            apply=lambda v: setattr(self, "stale_after_s", float(v)),
        )
        if not 1 <= self.robot_id <= self.m:
            raise BadParameter(
                "robot_id", self.robot_id, f"must be a robot of the scenario, 1..{self.m}", f"node {self.get_name()}"
            )
        self.viz_every = self.param(
            "viz_every",
            1,
            "publish odom, reference, cmd_vel and coupling at every n-th "
            "sample only (1: every sample, the default; 0: never); the supervisor records "
            "every sample whatever n is, and tracking_error is always published",
            lo=0,
        )
        if not self.viz_every >= 0:
            raise BadParameter("viz_every", self.viz_every, "must be >= 0", f"node {self.get_name()}")
        if not self.stale_after_s >= 0:
            raise BadParameter("stale_after_s", self.stale_after_s, "must be >= 0 s", f"node {self.get_name()}")
        i = self.index = self.robot_id - 1
        sc = self.sc
        self.agent = RobotAgent(sc, i)
        # the tracking law's gains: the scenario's, changeable at run time (real time; a lock-step run that
        # changes them no longer equals the in-process engine)
        for a, key in enumerate(("k_x", "k_y", "k_theta")):
            self.param(
                f"gains.{key}",
                float(self.agent.law_gains[a]),
                f"{key} of this robot's tracking law (gains.{sc.models[i].gains_section}.{key} of the "
                "scenario by default); may change at run time",
                lo=0.0,
                check=_positive,
                apply=lambda v, a=a: self.agent.set_law_gain(a, float(v)),
            )
        self.neighbours = list(self.agent.neighbours)
        self.delay = {j: int(sc.link_delay_steps[sc.topology.link_index(i, j)]) for j in self.neighbours}
        # With jitter or loss: the sample each link holds at every k (the channel realisation's src table).
        self.src = (
            {j: sc.channels.realisation.src[sc.topology.link_index(i, j)] for j in self.neighbours}
            if sc.channels.random
            else None
        )
        prefix = self.frame_prefix
        self.checker = EntryChecker(sc, self.delay, prefix)
        self.inbox = Inbox(self.neighbours)
        self.frame, self.frame_id = sent_frame(sc, i, prefix)
        self.law_frame_id = own_frame(sc, i, prefix)[1]
        # the frame of the poses and the robot's body frame (a controller_node takes its driver's)
        self.pose_frame_id = WORLD_FRAME
        self.child_frame_id = body_frame(self.robot_id, prefix)
        self.enc_te = cdr.TrackingErrorEncoder(self.frame_id)
        self.enc_pose = cdr.PoseEncoder(WORLD_FRAME)
        self.enc_odom = cdr.OdomEncoder(WORLD_FRAME, self.child_frame_id)
        self.enc_coupling = cdr.Vector3StampedEncoder(self.law_frame_id)
        self.enc_cmd = cdr.TwistStampedEncoder(self.child_frame_id)
        self._enc_record = None
        self._readers_at, self._readers = 0.0, {}
        self.ref_q = None  # reference pose of the sample being worked on (it goes into the record)
        self.received = []  # deliveries (records.Delivery) not yet forwarded in a record

        own = self.own_topic
        self.pub_te = self.create_publisher(TrackingError, own("tracking_error"), HISTORY)
        self.pub_ref = self.create_publisher(PoseStamped, own("reference"), DATA)
        self.pub_odom = self.create_publisher(Odometry, own("odom"), DATA)
        self.pub_cmd = self.create_publisher(TwistStamped, own("cmd_vel"), DATA)
        self.pub_coupling = self.create_publisher(Vector3Stamped, own("coupling"), DATA)
        self.pub_stats = self.create_publisher(LinkStats, own("link_stats"), STATS)
        self.pub_record = self.create_publisher(SampleRecord, self.fleet_topic(SAMPLE_RECORD_TOPIC), HISTORY)
        self.sub_ne = self.loop.subscribe(NeighbourErrors, own("neighbour_errors"), self.on_neighbours, DATA, raw=True)
        if not self.realtime:
            self.sub_clock = self.loop.subscribe(Clock, self.fleet_topic(CLOCK_TOPIC), self.on_clock, DATA, raw=True)

        self.seq = 0
        self.k_next = 0  # next sample to measure
        self.pending = None  # (k, e_k) measured, waiting for its deliveries (lock-step)
        self.clock_k = -1  # lock-step: the newest sample on /clock
        self.markers = set()  # lock-step: samples whose NeighbourErrors marker arrived
        self.done = False
        self.error = None
        self.last_cmd = None
        self.joined_at = None
        self.delivered = {j: 0 for j in self.neighbours}
        self.dropped = {j: 0 for j in self.neighbours}
        self.last_delay = {j: 0.0 for j in self.neighbours}
        self.rejected_by = {}  # claimed sender id (1-based) -> count
        self.messages = 0
        self.viz_samples = 0  # samples published on the visualisation topics
        self.stray_markers = 0
        self.late_commands = 0  # real time: commands applied more than Ts/2 after their tick's deadline

    def own_topic(self, name: str) -> str:
        """One of this robot's topics: relative to the node's namespace (<fleet>/robot_<i>), or
        ``/robot_<i>/<name>`` for a node started without a namespace."""
        return name if self.get_namespace() != "/" else robot_topic(self.robot_id, name)

    # --- receiving -------------------------------------------------------

    def current_k(self) -> int:
        if self.realtime:
            return self.ticker.k_checked()  # the relay's clock may be ahead of this machine's
        return self.pending[0] if self.pending is not None else self.k_next - 1

    def on_neighbours(self, raw) -> None:
        self.messages += 1
        now_k = self.current_k()
        try:
            delivery = records.Delivery.parse(raw)
        except (ValueError, struct.error, UnicodeDecodeError):
            self.checker.count("malformed")  # not forwarded: a record holds only messages that decode
            self.inbox.reject()
            return
        self.received.append(delivery)  # forwarded to the supervisor's bag as received, whatever it holds
        _stamp, _frame, receiver, k_msg, entries = delivery.fields
        mine = receiver == self.robot_id
        for _t, frame_id, sender, _seq, ks, ex, ey, eth, frame in entries:
            if not mine:
                self.checker.count("foreign")
                reason = "foreign"
            else:
                reason = self.checker.check(sender, ks, ex, ey, eth, frame, frame_id, now_k)
            if reason is not None:
                self.inbox.reject()
                self.rejected_by[sender] = self.rejected_by.get(sender, 0) + 1
                continue
            j = sender - 1
            if self.inbox.offer(j, ks, (ex, ey)):
                self.delivered[j] += 1
                self.last_delay[j] = (k_msg - ks) * self.ts
            else:
                self.dropped[j] += 1
        if not mine or self.realtime:
            return
        if self.pending is not None and k_msg == self.pending[0]:
            self.markers.add(k_msg)
            self._step()
        elif k_msg > now_k:
            self.markers.add(k_msg)  # early; only counts together with the due entries
        else:
            self.stray_markers += 1

    def on_clock(self, raw) -> None:
        k = sample_of_ns(cdr.stamp_ns(raw), self.ts)
        if k <= self.clock_k:
            return  # a repeated tick
        if k > self.k_next:  # the supervisor has every robot's record of k - 1: not this robot's
            self.error = f"{CLOCK_TOPIC} jumped to sample {k} while sample {self.k_next} was the next to measure"
            return
        self.clock_k = k
        self._step()

    def _step(self) -> None:
        """Lock-step: measure the next sample while the window allows it (/clock = t_c lets a robot
        measure up to sample c + LOCKSTEP_WINDOW) and command it once its deliveries are complete."""
        while not self.done and self.error is None:
            if self.pending is not None:
                k = self.pending[0]
                if not (k in self.markers and self._due_complete(k)):
                    return
                self._command()
            elif self.k_next <= self.clock_k + LOCKSTEP_WINDOW and self._pose_ready(self.k_next):
                self._measure(self.k_next)
            else:
                return

    # --- one sample --------------------------------------------------------

    def _viz(self, k: int) -> bool:
        """Whether the visualisation topics (odom, reference, cmd_vel, coupling) get sample k."""
        n = self.viz_every
        return n == 1 or (n > 1 and k % n == 0)

    @staticmethod
    def _pose(q) -> tuple[float, float, float, float]:
        """(x, y, q_z, q_w) of a planar pose (3,): the quaternion of a rotation by θ about z."""
        half = 0.5 * float(q[2])
        return float(q[0]), float(q[1]), math.sin(half), math.cos(half)

    # --- the plant: hooks a controller of an outside robot replaces (controller_node) -----------------

    def _pose_ready(self, k: int) -> bool:
        """Lock-step: whether the robot's pose at t_k is known (this node's own plant: always)."""
        return True

    def _observe(self, k: int) -> None:
        """Make ``agent.q`` the robot's pose at t_k (this node's own plant: it already is)."""

    def _decide(self, k: int, e):
        """The command of sample k: the law with the held neighbour values."""
        return self.agent.command(k, e, self._held(k))

    def _actuate(self, k: int, cmd, held: bool) -> None:
        """Apply sample k's command: this node's own plant integrates it over the sample."""
        self.agent.advance(cmd)

    def _publish_viz(self, twist, coupling, odom) -> None:
        readers = self._viz_readers()
        if readers[self.pub_cmd]:
            self.pub_cmd.publish(twist)
        if readers[self.pub_coupling]:
            self.pub_coupling.publish(coupling)
        if readers[self.pub_odom]:
            self.pub_odom.publish(odom)

    def _viz_readers(self) -> dict:
        """Visualisation publisher -> whether a reader is matched (looked up every VIZ_READERS_S): a volatile
        topic's message that no reader is matched for reaches no one, so it is neither encoded nor sent."""
        now = time.monotonic()
        if now >= self._readers_at:
            self._readers_at = now + VIZ_READERS_S
            pubs = (self.pub_ref, self.pub_odom, self.pub_cmd, self.pub_coupling)
            self._readers = {p: p.get_subscription_count() > 0 for p in pubs}
            self._readers[None] = any(self._readers.values())
        return self._readers

    def _measure(self, k: int):
        if k == self.fault_at:
            self.check_fault(k)
        a = self.agent
        self._observe(k)
        e = a.measure(k)
        r = self.robot_id
        t_ns = sample_time_ns(k, self.ts)
        shared = a.shared(e)
        self.pub_te.publish(self.enc_te.encode(t_ns, r, self.seq, k, shared[0], shared[1], e[2], self.frame))
        self.seq += 1
        self.ref_q = ref = a.reference_pose(k)
        viz = self._viz(k)
        if viz:
            self.viz_samples += 1
            if self._viz_readers()[self.pub_ref]:
                self.pub_ref.publish(self.enc_pose.encode(t_ns, *self._pose(ref)))
        if k == self.N:
            if viz and self._viz_readers()[self.pub_odom]:
                self.pub_odom.publish(self.enc_odom.encode(t_ns, *self._pose(a.q), *ZERO_TWIST))
            self._publish_record(k, t_ns, a.q, False, ZERO_TWIST, _ZERO2)
            self.publish_stats(k)
            self.k_next = k + 1
            self.done = True
            return None
        self.pending = (k, e)
        return e

    def _due_complete(self, k: int) -> bool:
        for j in self.neighbours:
            ks = k - self.delay[j] if self.src is None else (int(self.src[j][k]) if k < self.src[j].size else -1)
            if ks >= 0:
                got = self.inbox.latest(j)
                if got is None or got[0] < ks:
                    return False
        return True

    def _held(self, k: int) -> dict:
        # The scenario's stale-data policy (core: RobotAgent.held_values), then, in real time, stale_after_s.
        held = self.agent.held_values(k, self.inbox)
        if self.realtime and self.stale_after_s > 0:
            held = {j: v for j, v in held.items() if not (k - self.inbox.latest(j)[0]) * self.ts > self.stale_after_s}
        return held

    def _command(self, held=None) -> None:
        """Command the pending sample by the law, or (``held``, a real-time tick that was missed) hold that
        command through it: the plant moves on under it, and the sample is published all the same."""
        k, e = self.pending
        a = self.agent
        cmd = self._decide(k, e) if held is None else held
        t_ns = sample_time_ns(k, self.ts)
        u, sv, w = cmd.twist  # floats (RobotAgent works on Python floats)
        q = a.q
        if self._viz(k) and self._viz_readers()[None]:
            self._publish_viz(
                self.enc_cmd.encode(t_ns, u, sv, w),
                self.enc_coupling.encode(t_ns, cmd.coupling[0], cmd.coupling[1], 0.0),
                self.enc_odom.encode(t_ns, *self._pose(q), u, sv, w),
            )
        self._actuate(k, cmd, held is not None)
        self.last_cmd = cmd
        self.pending = None
        self.k_next = k + 1
        if not self.realtime:
            self.markers = {n for n in self.markers if n > k}
        # the record is the lock-step acknowledgement of sample k: it comes after everything else of it
        self._publish_record(k, t_ns, q, True, cmd.twist, cmd.coupling)

    def _record_encoder(self) -> records.RecordEncoder:
        enc = self._enc_record
        if enc is None or enc.frame_ids[:2] != (self.pose_frame_id, self.child_frame_id):
            enc = self._enc_record = records.RecordEncoder(self.pose_frame_id, self.child_frame_id, self.law_frame_id)
        return enc

    def _publish_record(self, k: int, t_ns: int, q, commanded: bool, twist, coupling) -> None:
        """Sample k's record for the supervisor (pose q at t_k, the reference, the command and coupling),
        with the deliveries received since the previous one."""
        received, self.received = self.received, []
        self.pub_record.publish(
            self._record_encoder().encode(
                t_ns, self.robot_id, k, q, self.ref_q, commanded, twist, coupling[:2], received
            )
        )

    # --- statistics --------------------------------------------------------

    def publish_stats(self, k: int) -> None:
        r = self.robot_id
        for j in self.neighbours:
            self.pub_stats.publish(
                link_stats_msg(
                    k,
                    self.ts,
                    r,
                    j + 1,
                    self.delivered[j],
                    self.dropped[j],
                    self.rejected_by.get(j + 1, 0),
                    self.last_delay[j],
                )
            )
        others = sum(n for s, n in self.rejected_by.items() if s - 1 not in self.delay)
        self.pub_stats.publish(link_stats_msg(k, self.ts, r, 0, 0, 0, others, 0.0))

    def stats(self) -> dict:
        return {
            "robot_id": self.robot_id,
            "mode": self.mode,
            "samples": self.k_next,
            "accepted": self.inbox.accepted,
            "dropped": self.inbox.dropped,
            "rejected": self.inbox.rejected,
            "rejected_reasons": dict(self.checker.counts),
            "messages": self.messages,
            "stray_markers": self.stray_markers,
            "viz_samples": self.viz_samples,
            "overruns": self.ticker.overruns,
            "late_ticks": self.ticker.late,
            "skipped_ticks": self.ticker.skipped,
            "late_commands": self.late_commands,
            "joined_at": self.joined_at,
            "delivered_by_sender": {str(j + 1): n for j, n in self.delivered.items()},
            "rejected_by_sender": {str(s): n for s, n in sorted(self.rejected_by.items())},
        }

    # --- main loops --------------------------------------------------------

    def steps(self):
        """The node's step machine (:mod:`~mixed_coord.nodes.loop`): the run in real time or lock-step; returns
        the exit status."""
        try:
            status = yield from (self._run_realtime() if self.realtime else self._run_lockstep())
        finally:
            self.print_stats(self.stats())
        return status

    def _matched(self):
        checks = [
            ("the relay and the supervisor on tracking_error", lambda: self.pub_te.get_subscription_count() >= 2),
            ("the supervisor on the sample records", lambda: self.pub_record.get_subscription_count() >= 1),
            ("the relay's neighbour_errors", lambda: self.sub_ne.get_publisher_count() >= 1),
        ]
        if not self.realtime:
            checks.append((f"the {SUPERVISOR_NODE}'s {CLOCK_TOPIC}", lambda: self.sub_clock.get_publisher_count() >= 1))
        return checks

    def _run_lockstep(self) -> int:
        log = self.get_logger()
        missing = yield from self.wait_matched(self._matched(), self.timeout_s)
        if missing:
            log.error(f"gave up after {self.timeout_s:g} s waiting for: {'; '.join(missing)}")
            return EXIT_FAILED if self.loop.ok() else EXIT_INTERRUPTED
        self.announce_ready(self.robot_id)
        last, progress = time.monotonic(), (self.k_next, self.pending is None)
        wake_ne = [self.sub_ne]
        wait = self.loop.wait
        while not self.done:
            # Waiting for a sample's deliveries, only they can let it go on: /clock (which only gates
            # measuring) is taken with them instead of waking this thread once more per sample.
            if not (yield wait(0.5, wake_ne if self.pending is not None else None)):
                return EXIT_INTERRUPTED
            if self.error:
                log.error(self.error)
                return EXIT_FAILED
            if self.finished:
                log.warning(f"the supervisor ended the run at sample {self.k_next}")
                return EXIT_OK
            now = time.monotonic()
            state = (self.k_next, self.pending is None)
            if state != progress:
                last, progress = now, state
            elif now - last > self.timeout_s:
                what = (
                    f"{CLOCK_TOPIC} for sample {self.k_next}"
                    if self.pending is None
                    else f"the relay's deliveries for sample {self.pending[0]}"
                )
                log.error(f"no progress for {self.timeout_s:g} s: waiting for {what}")
                return EXIT_FAILED
        # Stay until the supervisor has seen everything (it says so on /lockstep/finished).
        return (yield from self.wait_finished())

    def _run_realtime(self) -> int:
        log = self.get_logger()
        if not (yield from self.begin_realtime(self.robot_id, self._matched())):
            return EXIT_FAILED if self.loop.ok() else EXIT_INTERRUPTED
        t = self.ticker
        next_k = None
        stats_every = max(1, int(round(1.0 / self.ts)))
        wait = self.loop.wait
        while not self.done and not self.finished:
            now = time.monotonic_ns()
            if next_k is None:
                kn = t.k_now(now)
                if kn < 0:
                    if not (yield wait((t.deadline_ns(0) - now) / 1e9)):
                        return EXIT_INTERRUPTED
                    continue
                if kn > self.N:
                    log.warning("started after the end of the run; nothing to do")
                    return EXIT_OK
                next_k = self.joined_at = kn if self.first_k is None else self.first_k
                if next_k > 0:
                    self.agent.q = self.agent.reference_pose(next_k)
                    log.info(f"joined at sample {next_k}: starting from the reference pose (zero error)")
            deadline = t.deadline_ns(next_k)
            if now < deadline:
                # sleep to the tick and take whatever has arrived then: the neighbours' values are only
                # used at the tick, so they do not each wake this thread
                if not (yield wait((deadline - now) / 1e9, ())):
                    return EXIT_INTERRUPTED
                continue
            kn = min(t.k_now(now), self.N)
            k_due = next_k
            next_k = t.catch_up(next_k, kn, now)
            for k in range(k_due, next_k):
                # Ticks missed (this process did not run in time): the plant went on under the previous
                # command (zero-order hold), so each of those samples is measured and published late with
                # that command, and the record stays complete.
                if self._measure(k) is not None:
                    self._command(held=self.last_cmd)
            if self._measure(next_k) is not None:
                self._command()
                if time.monotonic_ns() - t.deadline_ns(next_k) > t.ts_ns // 2:
                    self.late_commands += 1
            if next_k % stats_every == 0 and next_k < self.N:
                self.publish_stats(next_k)
            next_k += 1
            if not (yield wait(0.0)):
                return EXIT_INTERRUPTED
        return (yield from self.wait_finished())


def main(args=None) -> int:
    return run_node(RobotNode, args)


if __name__ == "__main__":
    sys.exit(main())
