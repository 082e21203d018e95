"""supervisor: records the run into a bag, computes the formation metrics, and (lock-step) keeps time.

It subscribes, as raw CDR (``raw=True``, written into the bag unchanged), every robot's
tracking_error and link_stats, the relay's link_stats and the robots' sample records
(``/mixed_coord/sample_records``, mixed_coord_msgs/SampleRecord: each robot's pose, reference, twist and
coupling of one sample and the neighbour_errors it received, which go into the bag as the robot's odom,
reference, cmd_vel, coupling and neighbour_errors); it publishes and records ``/clock``
(rosgraph_msgs/Clock), ``/formation/metrics`` (FormationMetrics, from the core
:class:`~mixed_coord.core.metrics.MetricsAccumulator` once a sample is complete), ``/tf``
(tf2_msgs/TFMessage, every sample: ``map -> <prefix>robot_<i>/base_link``, live only for robots not in
``tf_pose_robots``, and ``map -> <prefix>robot_<i>/reference``) and ``markers`` (MarkerArray at
``viz_rate_hz``), both from :class:`~mixed_coord.nodes.view.FleetView` once a sample is finalised, and
records the scenario YAML on ``/mixed_coord/scenario``. The bag's custom data name the engine, the final status and
its message; ``status_path`` gets the same as JSON plus timing, gaps and the names of nodes that
stopped answering. Taking one record per robot and sample instead of six messages is what keeps the
supervisor off the graph's critical path.

Lock-step (the clock master): after every node has announced on ``/lockstep/ready`` that its
endpoints are matched, it publishes t_0 on /clock; once it has every robot's tracking error and record
of sample k it publishes t_{k+1} (the robots may then measure up to k + 1 + LOCKSTEP_WINDOW), computes
the metrics of k and runs the divergence check (the reference engine's rule; after a divergence at k
nothing later is recorded). Log times are t_k. If sample k is not complete within ``step_timeout_s``
the run ends as failed, naming what is missing: a robot without its tracking error stopped answering;
all errors in but no ``/lockstep/relay_done`` for k: the relay; otherwise the robots without a record. At the end (any
status) it publishes ``/lockstep/finished`` and, in either mode, stays (at most 5 s) until every node has it.

Real-time: once every node is ready (bounded by ``startup_timeout_s``) it announces the start instant on
``/realtime/start`` and in ``graph_start.json`` next to the status file (GraphNode.announce_start); then it
ticks at Ts like every node, publishes /clock, records with wall-clock log times (receive time: it wakes on the
sample records, and a robot's tracking error, published just before its record, is taken with it; the MCAP
publish time is the nominal wall time of the message's sample, start + k Ts, the sample a record names for its
parts; every message is attributed to its sample by its stamp, never by when it was handled here).
Sample k is finalised (metrics, divergence check) once every robot has reported it or has gone on to a later
sample: a robot publishes its samples in order (reliable, transient local: a late-matched recorder still gets
them), so a robot that reported k + 1 will never report k. A robot that reports nothing more counts as missing at k
once other robots have reported samples ``collect_lag_s`` later than k (or the last one), or, if no robot reports,
5 ``collect_lag_s`` after k's tick; whatever of a sample arrives after it was finalised is not recorded but counted
(``late_messages``), so the bag and the metrics hold the same samples. Gaps are noted per robot (the sample ranges
whose odom or tracking error never came); the metrics are taken over the samples where every robot reported. The
run ends once sample N is finalised: ``completed`` if nothing is missing, else ``incomplete`` with the gaps.

What is kept of each sample and the rules above (who is blamed, when a sample is settled, the gap
ranges) are in :mod:`mixed_coord.nodes.samples` (ROS-free); this module is the ROS side.

Exit status: 0 completed or incomplete, 1 failed or diverged, 130 interrupted.
"""

from __future__ import annotations

import json
import math
import struct
import sys
import time
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message

from ..core import topics as tp
from ..core.errors import SimulationDiverged
from ..core.io import atomic_write_text
from ..core.markers import VIZ_RATE_HZ
from ..core.metrics import MetricsAccumulator, settle_windows
from ..core.topics import (
    FINISHED_TOPIC,
    LOCKSTEP_WINDOW,
    READY_TOPIC,
    RELAY_DONE_TOPIC,
    RELAY_ID,
    RELAY_LINK_STATS_TOPIC,
    RELAY_NODE,
    ROBOT_NODE_PREFIX,
    SAMPLE_RECORD_TOPIC,
    SCENARIO_TOPIC,
    SCENARIO_TYPE,
    SUPERVISOR_ID,
    SUPERVISOR_NODE,
    robot_link_stats_topic,
    robot_node_name,
    sample_of_ns,
)
from ..sim.engine import check_error
from . import cdr, records
from .base import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, BadParameter, GraphNode, run_node
from .messages import (
    Clock,
    FormationMetrics,
    LinkStats,
    MarkerArray,
    SampleRecord,
    StepDone,
    TFMessage,
    TrackingError,
    step_done_msg,
)
from .qos import DATA, DATA_DEPTH, HISTORY, LATCHED, STATS, VIEW, VIEW_DEPTH, delivered, history, latched
from .recorder import open_recorder, qos_yaml
from .samples import RECORD_PARTS, Sample, add_gap, blame
from .view import FleetView, tf_pose_robots

#: topics the supervisor subscribes per robot (raw CDR, recorded unchanged)
_MSG = {"tracking_error": TrackingError}
from .supervisor_realtime import RealtimeSupervision  # noqa: E402


class Supervisor(RealtimeSupervision, GraphNode):
    def __init__(self):
        super().__init__(SUPERVISOR_NODE)
        self.bag_path = self.param("bag_path", "", "folder of the rosbag2 (MCAP) bag to record; must not exist")
        self.status_path = self.param(
            "status_path",
            "",
            "where to write the run's final status as JSON (default: graph_status.json next to the bag)",
        )
        self.step_timeout_s = self.param(
            "step_timeout_s",
            10.0,
            "lock-step: a sample not complete after this "
            "long ends the run as failed, naming the node that stopped answering",
        )
        self.startup_timeout_s = self.param(
            "startup_timeout_s", 60.0, "lock-step: how long to wait for every node to become ready"
        )
        self.collect_lag_s = self.param(
            "collect_lag_s",
            2.0,
            "real-time: a robot that has not reported sample k "
            "counts as missing there once other robots have reported samples this "
            "much later (s; or, if none reports, 5 times this long after k's tick); "
            "what arrives of a sample after that is counted as late, not recorded",
        )
        if not self.bag_path:
            raise BadParameter("bag_path", "", "a bag folder is required (-p bag_path:=DIR)", "node supervisor")
        for name in ("step_timeout_s", "startup_timeout_s"):
            if not getattr(self, name) > 0:
                raise BadParameter(name, getattr(self, name), "must be > 0 s", "node supervisor")
        self.viz_rate_hz = self.param(
            "viz_rate_hz",
            VIZ_RATE_HZ,
            "markers (<fleet>/markers, and in the bag) at "
            "this rate of the run's time, Hz (and at the last sample); 0: no markers. "
            "/tf comes with every sample",
            lo=0.0,
        )
        if not self.collect_lag_s > 0:
            raise BadParameter("collect_lag_s", self.collect_lag_s, "must be > 0 s", "node supervisor")
        if not self.status_path:
            self.status_path = str(Path(self.bag_path).parent / "graph_status.json")
        sc, m = self.sc, self.m
        self.q_ref = sc.reference.q_ref
        self.metrics = MetricsAccumulator(m, self.ts, settle_windows(sc.perturbations, sc.steps), pairs=sc.metric_pairs)
        pairs = self.metrics.pairs
        self.pair_i, self.pair_j = [int(a) + 1 for a in pairs[:, 0]], [int(b) + 1 for b in pairs[:, 1]]
        self.engine = f"ros-{self.mode}"
        self.enc_metrics = cdr.FormationMetricsEncoder(tp.WORLD_FRAME, self.pair_i, self.pair_j)

        self.bag = open_recorder(
            self.bag_path,
            {"mixed_coord.engine": self.engine, "mixed_coord.status": "running", "mixed_coord.message": ""},
        )
        data_qos = qos_yaml(depth=DATA_DEPTH)
        # the graph's topics live in the fleet's namespace; the bag names them as in a fleet at '/', so a
        # bag of any fleet reads, converts and replays the same
        ft = self.fleet_topic
        self.bag.add_topic(SCENARIO_TOPIC, SCENARIO_TYPE, qos_yaml("transient_local", 1))
        self.h_clock = self.bag.add_topic(tp.CLOCK_TOPIC, tp.CLOCK_TYPE, data_qos)
        self.h_metrics = self.bag.add_topic(tp.METRICS_TOPIC, tp.METRICS_TYPE, data_qos)
        self.subs = {}
        self.handles = {}  # (robot index, topic name) -> bag topic handle
        for i in range(m):
            r = i + 1
            for name in tp.ROBOT_TOPICS:
                self.handles[(i, name)] = self.bag.add_topic(tp.robot_topic(r, name), tp.ROBOT_TOPICS[name], data_qos)
            for name, cls in _MSG.items():
                self.subs[(i, name)] = self.loop.subscribe(
                    cls, ft(tp.robot_topic(r, name)), self._raw_cb(i, name, self.handles[(i, name)]), HISTORY, raw=True
                )
            topic = robot_link_stats_topic(r)
            h = self.bag.add_topic(topic, tp.LINK_STATS_TYPE, qos_yaml("transient_local", 100))
            self.loop.subscribe(LinkStats, ft(topic), self._stats_cb(h), STATS, raw=True)
        self.relay_done = -1  # lock-step: the newest sample whose deliveries the relay has all published
        self.part_handles = [[self.handles[(i, name)] for name in RECORD_PARTS] for i in range(m)]
        self.record_parts = [records.RecordParts() for _ in range(m)]  # per robot: its records' bag messages
        self.view = FleetView(sc, self.frame_prefix, self.viz_rate_hz, tf_pose_robots(self, m))
        view_qos = qos_yaml(depth=VIEW_DEPTH)
        self.h_tf = self.bag.add_topic(tp.TF_TOPIC, tp.TF_TYPE, view_qos)
        self.h_markers = self.bag.add_topic(tp.MARKERS_TOPIC, tp.MARKERS_TYPE, view_qos) if self.view.every else None
        self.pub_tf = self.create_publisher(TFMessage, tp.TF_TOPIC, VIEW)  # /tf is global: frames carry the prefix
        self.pub_markers = self.create_publisher(MarkerArray, ft(tp.MARKERS_TOPIC), VIEW) if self.view.every else None
        h = self.bag.add_topic(RELAY_LINK_STATS_TOPIC, tp.LINK_STATS_TYPE, qos_yaml("transient_local", 100))
        self.loop.subscribe(LinkStats, ft(RELAY_LINK_STATS_TOPIC), self._stats_cb(h), STATS, raw=True)
        self.sub_record = self.loop.subscribe(
            SampleRecord, ft(SAMPLE_RECORD_TOPIC), self.on_record, history(DATA_DEPTH * m), raw=True
        )  # one topic, m writers
        # real time: the nodes' clock checks (clocksync) are answered at once, even while the run is under way
        self.wake_on = [self.sub_record] + ([self.clock.serve()] if self.realtime else [])
        self.pub_clock = self.create_publisher(Clock, ft(tp.CLOCK_TOPIC), DATA)
        self.pub_metrics = self.create_publisher(FormationMetrics, ft(tp.METRICS_TOPIC), DATA)
        self.pub_finished = self.create_publisher(StepDone, ft(FINISHED_TOPIC), LATCHED)
        self.ready = set()
        self.loop.subscribe(StepDone, ft(READY_TOPIC), self.on_ready, latched(max(100, 2 * (m + 2))))  # one each
        if not self.realtime:
            self.sub_relay_done = self.loop.subscribe(
                StepDone, ft(RELAY_DONE_TOPIC), self.on_relay_done, DATA, raw=True
            )

        self.k = 0
        self.to_write = []  # recorded messages not yet in the bag (written off the barrier's path)
        self.bad_records = 0
        self.record_limit = None  # after a divergence at k: nothing later is recorded
        # real time: wall-clock (time.time_ns) instant of sample 0, the bag's publish times are k Ts after it
        self.wall_start_ns = 0
        self.samples = {}  # k -> Sample (lock-step: the current one; real-time: not yet finalised)
        self.finalised = -1
        self.off_sample = 0  # lock-step: messages of another sample than the current one
        self.newest_record = [-1] * m  # real time: the newest sample of each robot's records
        self.newest_te = [-1] * m  # real time: ... and of its tracking errors (another topic)
        self.late = 0  # real time: messages of a sample already finalised (not recorded)
        self.lag_ns = int(self.collect_lag_s * 1e9)
        self.lag_samples = max(1, math.ceil(self.collect_lag_s / self.ts - 1e-9))
        self.stats_seen = 0
        self.gaps = {}  # robot (1-based) -> [[first, last], ...]
        self.status, self.message, self.missing_nodes = "running", "", []
        self.t_start = self.t_end = None

    # --- recording ---------------------------------------------------------

    def record(self, handle, raw, k: int) -> None:
        """Queue one message for the bag: log time t_k (lock-step) or the wall-clock receive time (real time)."""
        k = max(k, 0)
        if self.record_limit is not None and k > self.record_limit:
            return
        if self.realtime:
            self.to_write.append((handle, raw, time.time_ns(), self.wall_start_ns + k * self.ticker.ts_ns, k))
        else:
            t_k = tp.sample_time_ns(k, self.ts)
            self.to_write.append((handle, raw, t_k, t_k, k))

    def _raw_cb(self, i: int, name: str, handle):
        def cb(raw):
            self.on_data(i, name, handle, raw)

        return cb

    def _stats_cb(self, handle):
        def cb(raw):
            self.stats_seen += 1
            self.record(handle, raw, self.k)

        return cb

    def write_pending(self) -> None:
        """Put the messages received so far into the bag (lock-step: while the robots work on the next sample).

        Lock-step: messages of samples after the one being collected (robots run up to LOCKSTEP_WINDOW
        ahead) wait until it is theirs, so a bag cut short by a failure ends with one partial sample,
        the one that failed; they are dropped if the run ends first.
        """
        todo, self.to_write = self.to_write, []
        write = self.bag.write
        limit = None if self.realtime else self.k
        for item in todo:
            if limit is not None and item[4] > limit:
                self.to_write.append(item)
                continue
            write(*item[:4])

    def sample(self, k: int):
        """The Sample record of k if k is still being collected, else None."""
        s = self.samples.get(k)
        if s is None and self.finalised < k <= self.N and (self.realtime or k <= self.k + LOCKSTEP_WINDOW):
            s = self.samples[k] = Sample(self.m, k == self.N)
        return s

    def on_data(self, i: int, name: str, handle, raw) -> None:
        """A robot's tracking_error or the relay's neighbour_errors for it."""
        k = sample_of_ns(cdr.stamp_ns(raw), self.ts)
        if self.realtime:
            if k <= self.finalised:
                self.late += 1
                return
            if k > self.newest_te[i]:
                self.newest_te[i] = k
        self.record(handle, raw, k)
        s = self.sample(k)
        if s is None:
            self.off_sample += 1
            return
        if name == "tracking_error":
            s.e[i] = cdr.tracking_error_values(raw)[1:]  # (e_x, e_y, e_theta)
        s.mark(name, i)

    def on_record(self, raw) -> None:
        """A robot's sample record: its reference, odom, cmd_vel, coupling and deliveries, into the bag."""
        try:
            rec = records.read_record(raw)
        except (ValueError, struct.error, UnicodeDecodeError):
            self.bad_records += 1
            return
        i, k = rec.robot_id - 1, rec.sample_index
        if not 0 <= i < self.m:
            self.bad_records += 1
            return
        late = False
        if self.realtime:
            if k > self.newest_record[i]:
                self.newest_record[i] = k
            late = k <= self.finalised  # its deliveries are still recorded (at their own samples)
            if late:
                self.late += 1
        h_ref, h_odom, h_cmd, h_coupling, h_ne = self.part_handles[i]
        ne = []
        for fields, own in rec.received:  # a delivery: recorded at its own sample, as if taken from its topic
            kn = sample_of_ns(fields[0], self.ts)
            self.record(h_ne, own, kn)
            self.view.note_deliveries(i, kn, fields)
            ne.append(kn)
        for kn in ne:
            sn = self.sample(kn)
            if sn is not None:
                sn.mark("neighbour_errors", i)
        if late:
            return
        ref, odom, cmd, coupling = self.record_parts[i].encode(rec)
        self.view.set_frames(i, rec.frame_id, rec.child_frame_id)
        self.record(h_ref, ref, k)
        self.record(h_odom, odom, k)
        if cmd is not None:
            self.record(h_cmd, cmd, k)
            self.record(h_coupling, coupling, k)
        s = self.sample(k)
        if s is None:
            self.off_sample += 1
            return
        s.q[i], s.r[i] = rec.pose, rec.reference
        s.mark("reference", i)
        s.mark("odom", i)
        if rec.commanded:
            s.c[i] = rec.coupling
            s.mark("cmd_vel", i)
            s.mark("coupling", i)
        s.mark("record", i)

    def on_relay_done(self, raw) -> None:
        self.relay_done = max(self.relay_done, sample_of_ns(cdr.stamp_ns(raw), self.ts))

    def on_ready(self, msg) -> None:
        self.ready.add(int(msg.node_id))

    # --- one sample --------------------------------------------------------

    def publish_clock(self, k: int) -> None:
        raw = cdr.clock_cdr(tp.sample_time_ns(k, self.ts))
        self.pub_clock.publish(raw)
        self.record(self.h_clock, raw, k)

    def finalise(self, k: int) -> bool:
        """Metrics of sample k (if complete) and the divergence check; False if the run diverged."""
        s = self.samples.pop(k)
        self.finalised = k
        isfinite = math.isfinite
        ok = [isfinite(q[0]) and isfinite(e[0]) for q, e in zip(s.q, s.e)]
        if self.realtime:
            for i, good in enumerate(ok):
                if not good:
                    add_gap(self.gaps, i + 1, k)
        if all(ok):
            c = np.array(s.c) if k < self.N else None
            if c is not None and not np.isfinite(c).all():
                c = None
            self.metrics.update(k, np.array(s.q), self.q_ref[k], np.array(s.e), c)
            self.publish_metrics(k)
        self.publish_view(k, s)
        try:
            for i, good in enumerate(ok):
                if good:
                    check_error(self.sc, i, k, s.q[i], s.e[i])
        except SimulationDiverged as exc:
            self.status, self.message = "diverged", str(exc)
            return False
        return True

    def publish_view(self, k: int, s: Sample) -> None:
        """/tf of sample k and, at a visualised sample, the markers: published and recorded."""
        tf_live, tf_bag, markers = self.view.sample(k, s.q, s.r, s.e)
        self.pub_tf.publish(tf_live)
        self.record(self.h_tf, tf_bag, k)
        if markers is not None:
            self.pub_markers.publish(markers)
            self.record(self.h_markers, markers, k)

    def publish_metrics(self, k: int) -> None:
        a = self.metrics
        # CDR written directly (the bytes a FormationMetrics message serialises to), once for graph and bag
        raw = self.enc_metrics.encode(
            tp.sample_time_ns(k, self.ts),
            k,
            float(a.p_form()),
            a.last_delta.tolist(),
            float(a.last_v),
            float(a.last_phi),
            int(a.samples),
        )
        self.pub_metrics.publish(raw)
        self.record(self.h_metrics, raw, k)

    # --- lock-step ---------------------------------------------------------

    def _startup_checks(self):
        checks = []
        for (i, name), sub in self.subs.items():
            who = robot_node_name(i + 1) if name != "neighbour_errors" else RELAY_NODE
            checks.append(
                (f"{who} on {tp.robot_topic(i + 1, name)}", (lambda s: lambda: s.get_publisher_count() >= 1)(sub))
            )
        checks.append(
            (f"{self.m} robots on {tp.CLOCK_TOPIC}", lambda: self.pub_clock.get_subscription_count() >= self.m)
        )
        checks.append((f"{RELAY_NODE} on {RELAY_DONE_TOPIC}", lambda: self.sub_relay_done.get_publisher_count() >= 1))
        checks.append(
            (f"{self.m} robots on {SAMPLE_RECORD_TOPIC}", lambda: self.sub_record.get_publisher_count() >= self.m)
        )
        for r in range(1, self.m + 1):
            checks.append((f"{robot_node_name(r)} ready", (lambda r: lambda: r in self.ready)(r)))  # noqa: B023
        checks.append((f"{RELAY_NODE} ready", lambda: RELAY_ID in self.ready))
        return checks

    def blame(self, k: int) -> tuple[list, str]:
        """(names of the nodes that stopped answering, what is missing) at an incomplete sample k."""
        return blame(self.samples.get(k) or Sample(self.m, k == self.N), k, self.N, self.relay_done)

    def _absent_from_graph(self, names) -> list:
        try:
            present = set(self.get_node_names())
        except Exception:
            return []
        return [n for n in names if n not in present]

    def _fail(self, names, what: str, when: str) -> None:
        gone = self._absent_from_graph(names)
        note = f" ({', '.join(gone)} no longer in the ROS graph)" if gone else ""
        self.status = "failed"
        self.missing_nodes = list(names)
        self.message = f"{when}: {', '.join(names) or 'a node'} stopped answering: {what}{note}"

    def _run_lockstep(self) -> int:
        log = self.get_logger()
        checks = self._startup_checks()
        missing = yield from self.wait_matched(checks, self.startup_timeout_s)
        if not self.loop.ok():
            return (yield from self._end("interrupted", "stopped before the start"))
        if missing:
            nodes = sorted({w.split()[0] for w in missing if w.split()[0].startswith((ROBOT_NODE_PREFIX, RELAY_NODE))})
            self._fail(nodes, f"not ready after {self.startup_timeout_s:g} s: {'; '.join(missing)}", "lock-step start")
            return (yield from self._end())
        log.info(f"all {self.m} robots and the relay are ready; running {self.N} steps in lock-step")
        self.t_start = time.monotonic()
        k = self.k = 0
        self.sample(0)
        self.publish_clock(0)
        t_k = time.monotonic()
        wait = self.loop.wait
        while True:
            s = self.samples[k]
            if s.missing == 0:
                # t_{k+1} goes out first: the robots measure sample k+1 while sample k's metrics and
                # divergence check run here (if k diverged, nothing of k+1 is recorded)
                if k < self.N:
                    self.k = k + 1
                    self.sample(k + 1)
                    self.publish_clock(k + 1)
                    t_k = time.monotonic()
                if not self.finalise(k):
                    self.record_limit = k
                    self.to_write = [w for w in self.to_write if w[4] <= k]
                    return (yield from self._end())
                if k == self.N:
                    self.status = "completed"
                    return (yield from self._end())
                k += 1
                self.write_pending()
                continue
            left = self.step_timeout_s - (time.monotonic() - t_k)
            if left <= 0:
                yield wait(0.0)  # whatever is queued counts
                if s.missing == 0:
                    continue
                names, what = self.blame(k)
                self._fail(
                    names,
                    f"{what} within {self.step_timeout_s:g} s",
                    f"lock-step run stopped at sample {k} (t = {k * self.ts:g} s)",
                )
                return (yield from self._end())
            # A robot's sample record comes after everything else of its sample: wake on the records
            # alone, then take all that has arrived at once; only if something is still missing wait on
            # every topic.
            acked = all(s.have["record"])
            wake = None if acked else self.wake_on
            if not (yield wait(min(left, 0.5 if wake is not None else 0.002), wake)):
                return (yield from self._end("interrupted", f"interrupted at sample {k}"))

    # --- real-time ---------------------------------------------------------

    def steps(self):
        """The node's step machine (:mod:`~mixed_coord.nodes.loop`); returns the exit status."""
        self.record(self.bag.topics[SCENARIO_TOPIC], _string_cdr(self.sc.to_yaml()), 0)
        self.write_pending()
        try:
            return (yield from (self._run_realtime() if self.realtime else self._run_lockstep()))
        except GeneratorExit:
            if not self.bag.closed:  # closed from outside: close the bag without waiting for anything
                self._close("interrupted", "stopped")
            raise
        except BaseException as exc:
            if not self.bag.closed:
                if self.status == "running":
                    self.status, self.message = "failed", f"supervisor error: {exc!r}"
                self._close()
            raise

    def _end(self, status: str | None = None, message: str | None = None):
        """``yield from`` it: the end of the run (any status): /lockstep/finished, the robots' last link
        statistics, the bag closed, the status written; the exit status."""
        if status is not None:
            self.status = status
        if message is not None:
            self.message = message
        if self.status == "running":
            self.status = "failed"
        self.t_end = time.monotonic()
        if self.loop.ok():
            try:
                pub, want = self.pub_finished, self.m + 1 - len(self.missing_nodes)  # a refusing node waits too
                peak = [pub.get_subscription_count()]  # readers matched at any time since (a node that has it leaves)
                pub.publish(step_done_msg(SUPERVISOR_ID, self.get_name(), max(self.k, 0), self.ts))
                # The robots' final link statistics (published with their last sample) are recorded too.
                yield from self.loop.until(lambda: self.stats_seen >= self.m + 2 * len(self.sc.topology.links), 0.5)
                # every node ends on /lockstep/finished: it must reach them all (the robots and the relay not known
                # gone, even where discovery was slow) before this participant goes
                yield from self.loop.until(lambda: delivered(pub, peak, want), 5.0, 0.01)
            except Exception:
                pass
        return self._close()

    def _close(self, status: str | None = None, message: str | None = None) -> int:
        """Close the bag and write the status (no waiting); the exit status."""
        if status is not None and self.status == "running":
            self.status, self.message = status, message
        if self.status == "running":
            self.status = "failed"
        if self.t_end is None:
            self.t_end = time.monotonic()
        log = self.get_logger()
        {"completed": log.info, "incomplete": log.warning}.get(self.status, log.error)(
            f"run {self.status}" + (f": {self.message}" if self.message else "")
        )
        status = self.status_dict()
        if not self.bag.closed:
            self.write_pending()
            for key in ("status", "message"):
                self.bag.set_custom_data(f"mixed_coord.{key}", str(status[key]))
            self.bag.close()
        atomic_write_text(Path(self.status_path), json.dumps(status, indent=2) + "\n")
        self.print_stats(status)
        if self.status in ("completed", "incomplete"):
            return EXIT_OK
        return EXIT_INTERRUPTED if self.status == "interrupted" else EXIT_FAILED

    def status_dict(self) -> dict:
        wall = (self.t_end - self.t_start) if self.t_start is not None and self.t_end is not None else None
        done = self.finalised + 1
        out = {
            "status": self.status,
            "message": self.message,
            "mode": self.mode,
            "engine": self.engine,
            "samples": done,
            "steps": self.N,
            "robots": self.m,
            "wall_s": wall,
            "samples_per_s": (done / wall) if wall and not self.realtime else None,
            "p_form": self.metrics.p_form(),
            "missing_nodes": self.missing_nodes,
            "bag": str(self.bag_path),
            "tf_messages": self.view.tf_count,
            "marker_arrays": self.view.marker_count,
        }
        out["complete_samples"] = int(self.metrics.samples)
        if self.realtime:
            out.update(
                clock_offsets=self.clock.offsets,
                gaps={str(r): rs for r, rs in sorted(self.gaps.items())},
                missing_samples={str(r): sum(b - a + 1 for a, b in rs) for r, rs in sorted(self.gaps.items())},
                late_messages=self.late,
                overruns=self.ticker.overruns,
                late_ticks=self.ticker.late,
                skipped_ticks=self.ticker.skipped,
            )
        else:
            out["off_sample_messages"] = self.off_sample
        return out


def _string_cdr(text: str) -> bytes:
    from std_msgs.msg import String

    return serialize_message(String(data=text))


def main(args=None) -> int:
    return run_node(Supervisor, args)


if __name__ == "__main__":
    sys.exit(main())
