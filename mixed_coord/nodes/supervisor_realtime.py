"""The supervisor's real-time run: the start announcement, the ticks, when a sample is settled."""

from __future__ import annotations

import json
import time
from pathlib import Path

from ..core.io import atomic_write_text
from ..core.metrics import gaps_text
from ..core.topics import (
    RELAY_ID,
    RELAY_NODE,
    robot_node_name,
)
from .clocksync import offset_from_monotonic_ns
from .samples import settled


class RealtimeSupervision:
    """The real-time half of :class:`~mixed_coord.nodes.supervisor.Supervisor` (a mixin of it)."""

    def _start_realtime(self):
        """``yield from`` it: wait (bounded by startup_timeout_s) for every node to be ready, then announce the
        start; False on shutdown."""
        names = {r: robot_node_name(r) for r in range(1, self.m + 1)}
        names[RELAY_ID] = RELAY_NODE
        # a node whose clock is too far from this one's refuses to start (clocksync): the run fails at once
        yield from self.loop.until(
            lambda: set(names) <= self.ready or self.clock.refusal() is not None, self.startup_timeout_s
        )
        if not self.loop.ok() or self.clock.refusal() is not None:
            return False
        absent = [names[n] for n in names if n not in self.ready]
        start = self.announce_start(self.start_time_ns)
        self.wall_start_ns = start + offset_from_monotonic_ns()
        atomic_write_text(
            Path(self.status_path).with_name("graph_start.json"),
            json.dumps(
                {"start_time_ns": start, "start_time_system_ns": self.clock.to_system(start), "not_ready": absent}
            )
            + "\n",
        )
        log = self.get_logger()
        if absent:
            log.warning(f"starting after {self.startup_timeout_s:g} s without {', '.join(absent)} (not ready)")
        log.info(f"real-time run starts at {start} ns (CLOCK_MONOTONIC; {self.clock.to_system(start)} ns system clock)")
        return True

    def _run_realtime(self):
        if not (yield from self._start_realtime()):
            return (yield from self._end(*(self.clock.refusal() or ("interrupted", "stopped before the start"))))
        t = self.ticker
        wait = self.loop.wait
        next_k = None
        self.t_start = time.monotonic()
        while True:
            now = time.monotonic_ns()
            kn = t.k_now(now)
            if next_k is None:
                if kn < 0:
                    if not (yield wait((t.deadline_ns(0) - now) / 1e9)):
                        return (yield from self._end("interrupted", "stopped before the start"))
                    continue
                next_k = kn
            deadline = t.deadline_ns(next_k)
            if now < deadline:
                # woken by the robots' records only (each robot's tracking error comes just before its
                # record and is taken with it), not by every message
                if not (yield wait((deadline - now) / 1e9, self.wake_on)):
                    return (yield from self._end("interrupted", f"interrupted at sample {next_k}"))
                continue
            next_k = t.catch_up(next_k, kn, now)
            self.k = min(next_k, self.N)
            if next_k <= self.N:
                self.sample(next_k)
                self.publish_clock(next_k)
            # take what has queued up before judging samples complete (matters after a stall)
            if not (yield wait(0.0)):
                return (yield from self._end("interrupted", f"interrupted at sample {next_k}"))
            now = time.monotonic_ns()
            for k in range(self.finalised + 1, self.N + 1):
                if not self._settled(k, now):
                    break
                if not self.finalise(k):
                    return (yield from self._end())
            if self.finalised >= self.N:
                self.status = "incomplete" if self.gaps else "completed"
                if self.gaps:
                    self.message = "missing samples: " + gaps_text(self.gaps)
                return (yield from self._end())
            next_k += 1
            self.write_pending()
            self.bag.maybe_flush()
            if not (yield wait(0.0)):
                return (yield from self._end("interrupted", f"interrupted at sample {next_k}"))

    def _settled(self, k: int, now_ns: int) -> bool:
        """Real time: whether sample k can be finalised at ``now_ns`` (see the module's docstring)."""
        return settled(
            self.sample(k),
            k,
            self.N,
            self.newest_te,
            self.newest_record,
            now_ns - self.ticker.deadline_ns(k),
            self.lag_ns,
            self.lag_samples,
        )

    # --- the end -----------------------------------------------------------
