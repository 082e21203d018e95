"""robot_node: one robot (plant + controller) as a ROS 2 node.

It moves messages in and out of :class:`~mixed_coord.core.agent.RobotAgent`,
the same object the in-process engine runs; it contains no control
arithmetic. Robot i (1-based, parameter ``robot_id``) publishes

- ``/robot_<i>/tracking_error`` (mixed_coord_msgs/TrackingError): sample k's
  *shared* error ``RobotAgent.shared(e_k)`` in the frame the scenario's
  sharing mode implies (as-measured, the default: e_x, e_y exactly as its own
  law uses them, body frame ``robot_<i>/base_link`` / FRAME_BODY for a
  unicycle, world frame ``map`` / FRAME_WORLD for an omni robot; world-frame
  sharing: always ``map``), e_theta as measured. The relay forwards these
  numbers unchanged, so receivers get exactly what the in-process engine
  passes through its delay line;
- ``/robot_<i>/reference`` (geometry_msgs/PoseStamped, ``map``): the reference pose at t_k;
- ``/robot_<i>/odom`` (nav_msgs/Odometry, ``map`` -> ``robot_<i>/base_link``): the pose
  at t_k, twist = the body twist (u, s, r) held from t_k (zero at k = N);
- ``/robot_<i>/cmd_vel`` (geometry_msgs/Twist): that body twist;
- ``/robot_<i>/coupling`` (geometry_msgs/Vector3Stamped): (c_x, c_y) in the frame of its own law;
- ``/lockstep/step_done`` (StepDone, lock-step only) once sample k is finished;
- ``/robot_<i>/link_stats`` (LinkStats, one per neighbour, plus ``sender = 0`` for
  everything from non-neighbours): its receive counters.

It subscribes ``/robot_<i>/neighbour_errors`` (NeighbourErrors from the
relay) and, in lock-step mode, ``/clock``. Every entry is validated
(:mod:`mixed_coord.nodes.validation`) and then offered to the core
:class:`~mixed_coord.core.delay.Inbox`, which keeps the newest sample per
neighbour and drops duplicates and stale samples.

Lock-step sample k: on /clock = t_k measure e_k, publish tracking_error and
reference; wait for the relay's NeighbourErrors for sample k (the
"deliveries complete" marker) *and* for every entry that is due at k
(neighbour j's sample k - d_ij, so a stray marker cannot make it compute
early); then command, publish cmd_vel, coupling and odom, advance, and
acknowledge with StepDone. At k = N it only measures and publishes.

Real-time sample k (every Ts on CLOCK_MONOTONIC from ``start_time_ns``):
measure, publish, command with whatever neighbour values are held (none: no
term), advance. A tick that starts more than Ts/2 late is an overrun; ticks
that were missed altogether are overruns too, and the previous command is
held through them (zero-order hold). A node that starts after sample 0
(restarted, or started late) joins at the current sample from its reference
pose, i.e. with zero error. ``stale_after_s`` > 0 drops held neighbour values
older than that in real time (default 0: keep the last value, as the spec
says; lock-step always keeps it).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ..core.agent import RobotAgent
from ..core.delay import Inbox
from ..core.topics import CLOCK_TOPIC, robot_topic
from .base import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, BadParameter, GraphNode, run_node
from .messages import (Clock, LinkStats, NeighbourErrors, Odometry, PoseStamped, StepDone, TrackingError, Twist,
                       Vector3Stamped, cmd_vel_msg, coupling_msg, link_stats_msg, odom_msg, pose_msg, stamp_ns,
                       step_done_msg, tracking_error_msg)
from .names import STEP_DONE_TOPIC, robot_link_stats_topic, sample_of_ns
from .qos import DATA, STATS
from .validation import EntryChecker, own_frame, sent_frame

ZERO_TWIST = np.zeros(3)


class RobotNode(GraphNode):
    def __init__(self):
        super().__init__("robot_node")
        self.robot_id = self.param("robot_id", 0, "this robot's number, 1..m (robot_<i> in topic names)")
        self.stale_after_s = self.param("stale_after_s", 0.0, "real-time mode: drop held neighbour values older "
                                        "than this (s); 0 keeps the last value for ever (the spec's semantics; "
                                        "lock-step always does)")
        if not 1 <= self.robot_id <= self.m:
            raise BadParameter("robot_id", self.robot_id, f"must be a robot of the scenario, 1..{self.m}",
                               f"node {self.get_name()}")
        if not self.stale_after_s >= 0:
            raise BadParameter("stale_after_s", self.stale_after_s, "must be >= 0 s", f"node {self.get_name()}")
        i = self.index = self.robot_id - 1
        sc = self.sc
        self.agent = RobotAgent(sc, i)
        self.neighbours = list(self.agent.neighbours)
        self.delay = {j: int(sc.link_delay_steps[sc.topology.link_index(i, j)]) for j in self.neighbours}
        self.checker = EntryChecker(sc, self.delay)
        self.inbox = Inbox(self.neighbours)
        self.frame, self.frame_id = sent_frame(sc, i)
        self.law_frame_id = own_frame(sc, i)[1]

        r = self.robot_id
        self.pub_te = self.create_publisher(TrackingError, robot_topic(r, "tracking_error"), DATA)
        self.pub_ref = self.create_publisher(PoseStamped, robot_topic(r, "reference"), DATA)
        self.pub_odom = self.create_publisher(Odometry, robot_topic(r, "odom"), DATA)
        self.pub_cmd = self.create_publisher(Twist, robot_topic(r, "cmd_vel"), DATA)
        self.pub_coupling = self.create_publisher(Vector3Stamped, robot_topic(r, "coupling"), DATA)
        self.pub_stats = self.create_publisher(LinkStats, robot_link_stats_topic(r), STATS)
        self.sub_ne = self.loop.subscribe(NeighbourErrors, robot_topic(r, "neighbour_errors"), self.on_neighbours,
                                          DATA)
        if not self.realtime:
            self.pub_done = self.create_publisher(StepDone, STEP_DONE_TOPIC, DATA)
            self.sub_clock = self.loop.subscribe(Clock, CLOCK_TOPIC, self.on_clock, DATA)

        self.seq = 0
        self.k_next = 0          # next sample to measure
        self.pending = None      # (k, e_k) measured, waiting for its deliveries (lock-step)
        self.markers = set()     # lock-step: samples whose NeighbourErrors marker arrived
        self.done = False
        self.error = None
        self.last_cmd = None
        self.joined_at = None
        self.delivered = {j: 0 for j in self.neighbours}
        self.dropped = {j: 0 for j in self.neighbours}
        self.last_delay = {j: 0.0 for j in self.neighbours}
        self.rejected_by = {}    # claimed sender id (1-based) -> count
        self.messages = 0
        self.stray_markers = 0
        self.late = self.skipped = 0

    # --- receiving -------------------------------------------------------

    def current_k(self) -> int:
        if self.realtime:
            return self.ticker.k_now()
        return self.pending[0] if self.pending is not None else self.k_next - 1

    def on_neighbours(self, msg) -> None:
        self.messages += 1
        now_k = self.current_k()
        mine = msg.receiver == self.robot_id
        for te in msg.errors:
            if not mine:
                self.checker.count("foreign")
                reason = "foreign"
            else:
                reason = self.checker.check(te.robot_id, te.sample_index, te.e_x, te.e_y, te.e_theta, te.frame,
                                            te.header.frame_id, now_k)
            if reason is not None:
                self.inbox.reject()
                self.rejected_by[te.robot_id] = self.rejected_by.get(te.robot_id, 0) + 1
                continue
            j = te.robot_id - 1
            if self.inbox.offer(j, te.sample_index, np.array([te.e_x, te.e_y])):
                self.delivered[j] += 1
                self.last_delay[j] = (msg.sample_index - te.sample_index) * self.ts
            else:
                self.dropped[j] += 1
        if not mine or self.realtime:
            return
        if self.pending is not None and msg.sample_index == self.pending[0]:
            self.markers.add(msg.sample_index)
            self._try_command()
        elif msg.sample_index > now_k:
            self.markers.add(msg.sample_index)  # early; only counts together with the due entries
        else:
            self.stray_markers += 1

    def on_clock(self, msg) -> None:
        k = sample_of_ns(stamp_ns(msg.clock), self.ts)
        if self.pending is not None or k < self.k_next or self.done:
            return  # a repeated tick of a sample already under way or finished
        if k > self.k_next:
            self.error = f"/clock jumped to sample {k} while sample {self.k_next} was expected"
            return
        self._measure(k)

    # --- one sample --------------------------------------------------------

    def _measure(self, k: int):
        a = self.agent
        e = a.measure(k)
        r = self.robot_id
        self.pub_ref.publish(pose_msg(k, self.ts, a.q_ref[k]))
        self.pub_te.publish(tracking_error_msg(r, self.seq, k, self.ts, self.frame, self.frame_id, a.shared(e), e[2]))
        self.seq += 1
        if k == self.N:
            self.pub_odom.publish(odom_msg(r, k, self.ts, a.q, ZERO_TWIST))
            self.publish_stats(k)
            if not self.realtime:
                self.pub_done.publish(step_done_msg(r, self.get_name(), k, self.ts))
            self.k_next = k + 1
            self.done = True
            return None
        self.pending = (k, e)
        if not self.realtime:
            self._try_command()
        return e

    def _due_complete(self, k: int) -> bool:
        for j in self.neighbours:
            ks = k - self.delay[j]
            if ks >= 0:
                got = self.inbox.latest(j)
                if got is None or got[0] < ks:
                    return False
        return True

    def _held(self, k: int) -> dict:
        held = {}
        for j in self.neighbours:
            got = self.inbox.latest(j)
            if got is None:
                continue
            if self.realtime and self.stale_after_s > 0 and (k - got[0]) * self.ts > self.stale_after_s:
                continue
            held[j] = got[1]
        return held

    def _try_command(self) -> None:
        k, _ = self.pending
        if k in self.markers and self._due_complete(k):
            self._command()

    def _command(self) -> None:
        k, e = self.pending
        a, r = self.agent, self.robot_id
        cmd = a.command(k, e, self._held(k))
        self.pub_cmd.publish(cmd_vel_msg(cmd.twist))
        self.pub_coupling.publish(coupling_msg(k, self.ts, self.law_frame_id, cmd.coupling))
        self.pub_odom.publish(odom_msg(r, k, self.ts, a.q, cmd.twist))
        a.advance(cmd)
        self.last_cmd = cmd
        self.pending = None
        self.k_next = k + 1
        if not self.realtime:
            self.markers = {n for n in self.markers if n > k}
            self.pub_done.publish(step_done_msg(r, self.get_name(), k, self.ts))

    # --- statistics --------------------------------------------------------

    def publish_stats(self, k: int) -> None:
        r = self.robot_id
        for j in self.neighbours:
            self.pub_stats.publish(link_stats_msg(k, self.ts, r, j + 1, self.delivered[j], self.dropped[j],
                                                  self.rejected_by.get(j + 1, 0), self.last_delay[j]))
        others = sum(n for s, n in self.rejected_by.items() if s - 1 not in self.delay)
        self.pub_stats.publish(link_stats_msg(k, self.ts, r, 0, 0, 0, others, 0.0))

    def stats(self) -> dict:
        return {"robot_id": self.robot_id, "mode": self.mode, "samples": self.k_next,
                "accepted": self.inbox.accepted, "dropped": self.inbox.dropped, "rejected": self.inbox.rejected,
                "rejected_reasons": dict(self.checker.counts), "messages": self.messages,
                "stray_markers": self.stray_markers, "overruns": self.late + self.skipped, "late_ticks": self.late,
                "skipped_ticks": self.skipped, "joined_at": self.joined_at,
                "delivered_by_sender": {str(j + 1): n for j, n in self.delivered.items()},
                "rejected_by_sender": {str(s): n for s, n in sorted(self.rejected_by.items())}}

    # --- main loops --------------------------------------------------------

    def run(self) -> int:
        try:
            status = self._run_realtime() if self.realtime else self._run_lockstep()
        finally:
            self.print_stats(self.stats())
        return status

    def _matched(self):
        return [
            ("the relay and the supervisor on tracking_error",
             lambda: self.pub_te.get_subscription_count() >= 2),
            ("the supervisor on odom", lambda: self.pub_odom.get_subscription_count() >= 1),
            ("the supervisor on reference", lambda: self.pub_ref.get_subscription_count() >= 1),
            ("the supervisor on cmd_vel", lambda: self.pub_cmd.get_subscription_count() >= 1),
            ("the supervisor on coupling", lambda: self.pub_coupling.get_subscription_count() >= 1),
            ("the supervisor on step_done", lambda: self.pub_done.get_subscription_count() >= 1),
            ("the relay's neighbour_errors", lambda: self.sub_ne.get_publisher_count() >= 1),
            ("the supervisor's /clock", lambda: self.sub_clock.get_publisher_count() >= 1),
        ]

    def _run_lockstep(self) -> int:
        log = self.get_logger()
        missing = self.wait_matched(self._matched(), self.timeout_s)
        if missing:
            log.error(f"gave up after {self.timeout_s:g} s waiting for: {'; '.join(missing)}")
            return EXIT_FAILED if self.loop.ok() else EXIT_INTERRUPTED
        self.announce_ready(self.robot_id)
        last, progress = time.monotonic(), (self.k_next, self.pending is None)
        while not self.done:
            if not self.loop.spin_once(0.5):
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
                what = (f"/clock for sample {self.k_next}" if self.pending is None
                        else f"the relay's deliveries for sample {self.pending[0]}")
                log.error(f"no progress for {self.timeout_s:g} s: waiting for {what}")
                return EXIT_FAILED
        # Stay until the supervisor has seen everything (it says so on /lockstep/finished).
        self.loop.spin_until(lambda: self.finished, self.timeout_s)
        return EXIT_OK if self.loop.ok() or self.finished else EXIT_INTERRUPTED

    def _run_realtime(self) -> int:
        log = self.get_logger()
        t = self.ticker
        next_k = None
        stats_every = max(1, int(round(1.0 / self.ts)))
        while not self.done and not self.finished:
            now = time.monotonic_ns()
            if next_k is None:
                kn = t.k_now(now)
                if kn < 0:
                    if not self.loop.spin_once((t.deadline_ns(0) - now) / 1e9):
                        return EXIT_INTERRUPTED
                    continue
                if kn > self.N:
                    log.warning("started after the end of the run; nothing to do")
                    return EXIT_OK
                next_k = self.joined_at = kn
                if kn > 0:
                    self.agent.q = np.array(self.agent.q_ref[kn], dtype=float)
                    log.info(f"joined at sample {kn}: starting from the reference pose (zero error)")
            deadline = t.deadline_ns(next_k)
            if now < deadline:
                if not self.loop.spin_once((deadline - now) / 1e9):
                    return EXIT_INTERRUPTED
                continue
            kn = min(t.k_now(now), self.N)
            if kn > next_k:
                self.skipped += kn - next_k
                for _ in range(next_k, kn):
                    if self.last_cmd is not None:
                        self.agent.advance(self.last_cmd)  # zero-order hold through the missed ticks
                next_k = kn
            if now - t.deadline_ns(next_k) > t.ts_ns // 2:
                self.late += 1
            if self._measure(next_k) is not None:
                self._command()
            if next_k % stats_every == 0 and next_k < self.N:
                self.publish_stats(next_k)
            next_k += 1
            if not self.loop.spin_once(0.0):
                return EXIT_INTERRUPTED
        self.loop.spin_until(lambda: self.finished, self.timeout_s)
        return EXIT_OK if self.loop.ok() or self.finished else EXIT_INTERRUPTED


def main(args=None) -> int:
    return run_node(RobotNode, args)


if __name__ == "__main__":
    sys.exit(main())
