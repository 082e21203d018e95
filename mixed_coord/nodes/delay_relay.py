"""delay_relay: the communication channel, holding each tracking error for its link's delay.

It subscribes every robot's ``/robot_<j>/tracking_error`` and puts each
sample into the core :class:`~mixed_coord.core.delay.DelayLine` (links from
``scenario.topology.links``, delay d_ij = ``scenario.link_delay_steps`` in
samples, d = ⌈τ/Ts⌉), then publishes to each receiver i the samples whose
arrival has come as one ``/robot_<i>/neighbour_errors`` (NeighbourErrors,
each entry the sender's TrackingError forwarded unchanged: the numbers are
those the sender's ``RobotAgent.shared`` produced, so no conversion happens
here).

Input is validated (:mod:`mixed_coord.nodes.validation`: finite, the
``robot_id`` matches the topic, the frame matches the sharing mode, not from
the future); duplicates and samples older than the newest seen from that
sender are dropped. Both are counted and reported in LinkStats on
``/delay_relay/link_stats`` (per link; ``rejected`` counts the sender's
refused messages, the same number on each of its links) and on exit.

Lock-step: once all m errors of sample k are in, push them into the line,
pop the arrivals at k and publish exactly one NeighbourErrors per receiver
for sample k, empty or not (the receiver's "deliveries complete" marker).
Nothing is published for k = N (robots only measure then).

Real-time: the relay keeps its own sample clock (CLOCK_MONOTONIC from the
announced start, like every node). A sample sampled at t_k is released at
the first moment both it has been received and the relay's clock has
reached sample k + d: at once on receipt if that sample has passed (τ = 0:
immediately; the errors that are ready together are taken first and released
in one NeighbourErrors per receiver), otherwise at the relay's tick k + d. So the delay is in whole
samples of a shared clock, as in the spec, plus the transport latency;
NeighbourErrors are published only when something is released. A relay
restarted mid-run starts with an empty line at the current sample.
"""

from __future__ import annotations

import struct
import sys
import time

from ..core.delay import DelayLine
from ..core.topics import (
    LOCKSTEP_WINDOW,
    RELAY_DONE_TOPIC,
    RELAY_ID,
    RELAY_LINK_STATS_TOPIC,
    RELAY_NODE,
    SUPERVISOR_NODE,
    robot_node_name,
    robot_topic,
    sample_time_ns,
)
from . import cdr
from .base import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, GraphNode, run_node
from .messages import LinkStats, NeighbourErrors, StepDone, TrackingError, link_stats_msg
from .qos import DATA, STATS
from .validation import EntryChecker


class DelayRelay(GraphNode):
    def __init__(self):
        super().__init__(RELAY_NODE)
        sc, m = self.sc, self.m
        self.links = list(sc.topology.links)
        self.link_delay = list(sc.link_delay_steps)
        # Jitter and loss: every message's arrival sample from the scenario's seeded channel realisation, the
        # same table the in-process engines use (core.channels), so deliveries are identical in lock-step.
        self.line = DelayLine(
            self.links, self.link_delay, arrivals=sc.channels.realisation.arrival if sc.channels.random else None
        )
        # Lock-step: a robot may measure up to LOCKSTEP_WINDOW samples ahead of the one assembled here (it
        # cannot in a regular run, but a stray "deliveries complete" marker can release it early); those
        # samples wait in the buffer. Anything later is from the future.
        ahead = 0 if self.realtime else LOCKSTEP_WINDOW
        self.checker = EntryChecker(sc, {j: -ahead for j in range(m)}, self.frame_prefix)
        ft = self.fleet_topic
        self.subs = [
            self.loop.subscribe(
                TrackingError, ft(robot_topic(j + 1, "tracking_error")), self._receiver_for(j + 1), DATA, raw=True
            )
            for j in range(m)
        ]
        self.pubs = [
            self.create_publisher(NeighbourErrors, ft(robot_topic(i + 1, "neighbour_errors")), DATA) for i in range(m)
        ]
        self.pub_stats = self.create_publisher(LinkStats, ft(RELAY_LINK_STATS_TOPIC), STATS)
        if not self.realtime:
            self.pub_done = self.create_publisher(StepDone, ft(RELAY_DONE_TOPIC), DATA)
            self.enc_done = cdr.StepDoneEncoder(RELAY_ID, RELAY_NODE)
        self.k = 0  # lock-step: the sample being assembled
        self.buffer = {}  # lock-step: sample -> {sender: TrackingError}
        self.newest = [-1] * m  # newest sample seen per sender
        self.rejected = [0] * m  # per sender (claimed by the topic)
        self.stale = [0] * m
        self.delivered = [0] * len(self.links)
        self.last_delay = [0.0] * len(self.links)
        self.published = 0
        self.done = False
        self.release_due = False  # real time: something was put into the line since the last release

    def _receiver_for(self, topic_robot: int):
        return lambda msg: self.on_error(topic_robot, msg)

    def now_k(self) -> int:
        return self.ticker.k_now() if self.realtime else self.k

    def on_error(self, topic_robot: int, raw) -> None:
        """A TrackingError (raw CDR) on robot ``topic_robot``'s topic; kept as its field tuple
        (:data:`cdr.TE_FIELDS`), which is forwarded unchanged."""
        j = topic_robot - 1
        try:
            msg = cdr.tracking_error(raw)
        except (ValueError, struct.error, UnicodeDecodeError):
            self.checker.count("malformed")
            self.rejected[j] += 1
            return
        _t, frame_id, robot_id, _seq, ks, ex, ey, eth, frame = msg
        if robot_id != topic_robot:
            self.checker.count("foreign")
            self.rejected[j] += 1
            return
        now_k = self.ticker.k_checked() if self.realtime else self.k  # another machine's clock may be ahead
        if self.checker.check(robot_id, ks, ex, ey, eth, frame, frame_id, now_k) is not None:
            self.rejected[j] += 1
            return
        if ks <= self.newest[j]:
            self.stale[j] += 1
            return
        self.newest[j] = ks
        msg = cdr.Entry(msg)  # encoded once for all its receivers
        if self.realtime:
            if ks < self.N:
                self.line.send(j, ks, msg)
            self.release_due = True  # released once the messages that are ready now are all taken
            return
        self.buffer.setdefault(ks, {})[j] = msg
        while len(self.buffer.get(self.k, ())) == self.m and not self.done:
            self._complete(self.k)

    def _complete(self, k: int) -> None:
        got = self.buffer.pop(k)
        if k >= self.N:
            self.done = True
            self.k = k + 1
            self.publish_stats()  # before the supervisor closes its bag
            return
        for j in range(self.m):
            self.line.send(j, k, got[j])
        self._publish(k, self.line.pop_arrivals(k), every_receiver=True)
        self.pub_done.publish(self.enc_done.encode(sample_time_ns(k, self.ts), k))
        self.k = k + 1

    def _release(self, now_k: int) -> None:
        if now_k >= 0:
            self._publish(now_k, self.line.pop_arrivals(now_k), every_receiver=False)

    def _publish(self, k: int, arrivals, every_receiver: bool) -> None:
        per = [[] for _ in range(self.m)]
        wall_ns = time.monotonic_ns()
        for link, ks, msg in arrivals:
            per[self.links[link][0]].append(msg)
            self.delivered[link] += 1
            if self.realtime:
                self.last_delay[link] = (wall_ns - self.ticker.deadline_ns(ks)) / 1e9
            else:
                self.last_delay[link] = (k - ks) * self.ts
        t_ns = sample_time_ns(k, self.ts)
        encode = cdr.neighbour_errors_entries_cdr
        for i, entries in enumerate(per):
            if entries or every_receiver:
                self.pubs[i].publish(encode(t_ns, i + 1, k, entries))
                self.published += 1

    def publish_stats(self) -> None:
        k = self.now_k()
        for n, (r, s) in enumerate(self.links):
            self.pub_stats.publish(
                link_stats_msg(k, self.ts, r + 1, s + 1, self.delivered[n], 0, self.rejected[s], self.last_delay[n])
            )

    def stats(self) -> dict:
        return {
            "mode": self.mode,
            "samples": self.k if not self.realtime else None,
            "published": self.published,
            "rejected_by_sender": {str(j + 1): n for j, n in enumerate(self.rejected)},
            "rejected_reasons": dict(self.checker.counts),
            "stale_by_sender": {str(j + 1): n for j, n in enumerate(self.stale)},
            "delivered_by_link": {f"{s + 1}->{r + 1}": n for (r, s), n in zip(self.links, self.delivered)},
            "in_flight": self.line.in_flight(),
            "overruns": self.ticker.overruns,
            "late_ticks": self.ticker.late,
            "skipped_ticks": self.ticker.skipped,
        }

    def steps(self):
        """The node's step machine (:mod:`~mixed_coord.nodes.loop`); returns the exit status."""
        try:
            status = yield from (self._run_realtime() if self.realtime else self._run_lockstep())
        finally:
            self.print_stats(self.stats())
        return status

    def _matched(self):
        checks = [
            (f"{robot_node_name(j + 1)}'s tracking_error", (lambda s: lambda: s.get_publisher_count() >= 1)(s))  # noqa: B023
            for j, s in enumerate(self.subs)
        ]
        checks += [
            (f"{robot_node_name(i + 1)} on neighbour_errors", (lambda p: lambda: p.get_subscription_count() >= 1)(p))  # noqa: B023
            for i, p in enumerate(self.pubs)
        ]
        if not self.realtime:
            checks.append(
                (f"the {SUPERVISOR_NODE} on {RELAY_DONE_TOPIC}", lambda: self.pub_done.get_subscription_count() >= 1)
            )
        return checks

    def _run_lockstep(self) -> int:
        log = self.get_logger()
        checks = self._matched()
        missing = yield from self.wait_matched(checks, self.timeout_s)
        if missing:
            log.error(f"gave up after {self.timeout_s:g} s waiting for: {'; '.join(missing)}")
            return EXIT_FAILED if self.loop.ok() else EXIT_INTERRUPTED
        self.announce_ready(RELAY_ID)
        last, k = time.monotonic(), self.k
        while not self.done:
            if not (yield self.loop.wait(0.5)):
                return EXIT_INTERRUPTED
            if self.finished:
                log.warning(f"the supervisor ended the run at sample {self.k}")
                return EXIT_OK
            now = time.monotonic()
            if self.k != k:
                last, k = now, self.k
            elif now - last > self.timeout_s:
                have = self.buffer.get(self.k, {})
                missing = [robot_node_name(j + 1) for j in range(self.m) if j not in have]
                log.error(
                    f"no progress for {self.timeout_s:g} s: waiting for the tracking_error of "
                    f"{', '.join(missing)} for sample {self.k}"
                )
                return EXIT_FAILED
        return (yield from self.wait_finished())

    def _spin(self, timeout_ns: int):
        """Real time (``yield from`` it): wait for messages, take all that are ready, then release what has
        come due (one NeighbourErrors per receiver for all the errors taken together, not one per error)."""
        ok = yield self.loop.wait(timeout_ns / 1e9)
        if self.release_due:
            self.release_due = False
            self._release(self.ticker.k_now())
        return ok

    def _run_realtime(self) -> int:
        if not (yield from self.begin_realtime(RELAY_ID, self._matched())):
            return EXIT_FAILED if self.loop.ok() else EXIT_INTERRUPTED
        t = self.ticker
        stats_every = max(1, int(round(1.0 / self.ts)))
        next_k = None
        while not self.finished:
            now = time.monotonic_ns()
            kn = t.k_now(now)
            if next_k is None:
                if kn < 0:
                    if not (yield from self._spin(t.deadline_ns(0) - now)):
                        return EXIT_INTERRUPTED
                    continue
                next_k = kn if self.first_k is None else self.first_k
            deadline = t.deadline_ns(next_k)
            if now < deadline:
                if not (yield from self._spin(deadline - now)):
                    return EXIT_INTERRUPTED
                continue
            next_k = t.catch_up(next_k, kn, now)
            self.release_due = False
            self._release(next_k)
            if next_k % stats_every == 0:
                self.publish_stats()
            next_k += 1
            if next_k > self.N:
                break
            if not (yield from self._spin(0)):
                return EXIT_INTERRUPTED
        self.done = True
        if self.loop.ok():
            self.publish_stats()
        return (yield from self.wait_finished())


def main(args=None) -> int:
    return run_node(DelayRelay, args)


if __name__ == "__main__":
    sys.exit(main())
