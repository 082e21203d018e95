"""What the three nodes share: parameters, the scenario, the time modes, readiness, exit.

Exit status of every node: 0 finished, 1 the run failed (a peer stopped
answering, a protocol error), 2 bad parameters or scenario, 130 stopped by
SIGINT / SIGTERM before the end.
"""

from __future__ import annotations

import contextvars
import faulthandler
import json
import os
import re
import resource
import sys
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from ..core.errors import ConfigError
from ..core.scenario import load_scenario
from ..core.topics import (
    FINISHED_TOPIC,
    MODES,
    READY_TOPIC,
    START_MARGIN_S,
    START_TOPIC,
    STATS_PREFIX,
    SUPERVISOR_NODE,
    UP_LINE,
    frame_prefix,
)
from .clocksync import ClockSync
from .events_hub import make_hub
from .loop import WaitLoop
from .messages import StepDone, step_done_msg
from .processes import EXIT_PREFIX
from .qos import LATCHED

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: a ticker before the start is announced: sample 0 lies this far ahead (no sample has begun)
_NOT_STARTED_NS = 10**18
#: a node that finds the run under way waits at most this long for its endpoints before it joins
_JOIN_GRACE_NS = 10_000_000_000
#: ``NODE@SAMPLE[,NODE@SAMPLE ...]``: node NODE raises :class:`InjectedFault` as it reaches that sample (fault
#: injection for the graph tests: a node failing alone inside a process it shares)
FAULT_ENV = "MIXED_COORD_FAULT"
#: the rclpy Node arguments of the nodes being built (a container's per-node --ros-args), and the scenarios
#: already loaded in this process (path -> Scenario): set by :func:`run_nodes` around each construction
_BUILD = contextvars.ContextVar("mixed_coord_node_build", default=None)
#: how often a process looks for parameter service requests to its nodes (s)
_SERVICE_PERIOD_S = 0.05
#: a process whose teardown (DDS entities, rclpy's shutdown, the interpreter's exit) has taken this long after
#: its nodes ended writes every thread's stack to its log, once: where it hangs (the launcher stops it after
#: END_GRACE_S, 10 s)
TEARDOWN_DUMP_S = 8.0


class InjectedFault(RuntimeError):
    """Raised by a node that :data:`FAULT_ENV` names, at its sample."""


def node_options() -> dict:
    """Keyword arguments of ``rclpy.node.Node`` for the node being built: its own command line in a container
    (``cli_args``, not the process's global arguments), nothing for a node that has the process to itself."""
    build = _BUILD.get()
    return dict(build["node"]) if build else {}


def fault_sample(name: str) -> int | None:
    """The sample at which node ``name`` is to fail (:data:`FAULT_ENV`), or None."""
    for item in os.environ.get(FAULT_ENV, "").split(","):
        who, _, k = item.strip().partition("@")
        if who == name and k.strip().lstrip("-").isdigit():
            return int(k)
    return None


def cached_scenario(path: str):
    """The scenario at ``path``, loaded once per process (every node of a container reads the same file)."""
    build = _BUILD.get()
    cache = build["scenarios"] if build else None
    if cache is None:
        return load_scenario(path)
    if path not in cache:
        cache[path] = load_scenario(path)
    return cache[path]


class BadParameter(ConfigError):
    pass


def _exception_reason(exc, name: str) -> tuple:
    """(value, reason) of rclpy's refusal of a parameter value (outside its range, of another type)."""
    text = str(exc.args[0]) if exc.args else str(exc)
    m = re.match(r"Invalid parameter value \((.*)\) for parameter\. Reason: (.*?)(: " + re.escape(name) + ")?$", text)
    return (m.group(1), m.group(2)) if m else (None, text)


class Ticker:
    """Real-time sample clock: sample k starts at ``start_ns + k Ts`` on CLOCK_MONOTONIC.

    Every process on the machine reads the same CLOCK_MONOTONIC, so nodes
    given the same start instant (the supervisor's announcement on
    ``/realtime/start``) agree on k without exchanging a message
    (``time.monotonic_ns()`` in Python). Across machines the start instant is announced on the system clock
    and mapped onto each machine's CLOCK_MONOTONIC (:mod:`~mixed_coord.nodes.clocksync`); ``early_ns`` is how
    far another node's clock may be ahead, for :meth:`k_checked`.
    """

    def __init__(self, start_ns: int, ts_s: float, early_ns: int = 0):
        self.start_ns = int(start_ns)
        self.ts_ns = int(round(ts_s * 1e9))
        self.early_ns = int(early_ns)
        self.late = 0  # ticks started more than Ts/2 after their deadline
        self.skipped = 0  # ticks passed over because a later one was already due

    def deadline_ns(self, k: int) -> int:
        return self.start_ns + k * self.ts_ns

    def catch_up(self, next_k: int, k_now: int, now_ns: int) -> int:
        """The tick to run at ``now_ns`` when ``next_k`` is due and ``k_now`` has begun: skips the ticks
        already passed (counted in ``skipped``) and counts a start more than Ts/2 late in ``late``."""
        if k_now > next_k:
            self.skipped += k_now - next_k
            next_k = k_now
        if now_ns - self.deadline_ns(next_k) > self.ts_ns // 2:
            self.late += 1
        return next_k

    @property
    def overruns(self) -> int:
        return self.late + self.skipped

    def k_now(self, now_ns: int | None = None) -> int:
        """The current sample (−1 before the start)."""
        now_ns = time.monotonic_ns() if now_ns is None else now_ns
        return (now_ns - self.start_ns) // self.ts_ns if now_ns >= self.start_ns else -1

    def k_checked(self) -> int:
        """The newest sample a genuine message can be of now: the current one by a clock ``early_ns`` ahead
        (what the "future" check of a delivery compares with)."""
        return self.k_now(time.monotonic_ns() + self.early_ns)


class GraphNode(Node):
    """A node of the graph: declares the common parameters and loads the scenario.

    Parameters (ROS parameters, read-only, declared with descriptions):
    ``scenario`` (path to a scenario YAML), ``mode`` (lockstep | realtime),
    ``start_time_ns`` (real-time mode: the earliest CLOCK_MONOTONIC time of sample 0, ns),
    ``timeout_s`` (how long to wait for the graph before giving up).

    Real time starts like lock-step: each node announces on ``/lockstep/ready``
    once its endpoints are matched; the supervisor, once every node is ready (or
    its start-up timeout has passed), announces the start instant on
    ``/realtime/start`` (no earlier than ``start_time_ns``, and
    :data:`~mixed_coord.core.topics.START_MARGIN_S` after the announcement), and
    every node ticks from that instant (:meth:`begin_realtime`). A node that
    starts when the run is under way gets the announcement (transient local)
    and joins at the current sample. So a slow start-up (a loaded machine)
    postpones the run instead of losing its first samples.
    """

    def __init__(self, name: str, default_timeout_s: float = 30.0, robot_level: bool = False):
        super().__init__(name, **node_options())
        # The fleet's namespace: a robot node lives in <fleet>/robot_<i>, the relay and the supervisor in
        # <fleet> ('/' by default). Topics of the whole graph are <fleet>/<name> (fleet_topic).
        ns = self.get_namespace()
        self.fleet = (ns.rsplit("/", 1)[0] or "/") if robot_level else ns
        #: the fleet's frame prefix: '' at '/', 'fleet_a/' in /fleet_a (robot frames fleet_a/robot_1/base_link)
        self.frame_prefix = frame_prefix(self.fleet)
        self._dynamic: dict = {}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.scenario_path = self.param(
            "scenario", "", "path to the scenario YAML file (as written by 'mixed-coord launch' into its output folder)"
        )
        self.mode = self.param(
            "mode",
            "lockstep",
            "time mode: 'lockstep' (simulated time on /clock, one "
            "barrier per sample, results identical to 'mixed-coord run') or 'realtime' (each "
            "node ticks at Ts on CLOCK_MONOTONIC from start_time_ns)",
        )
        self.start_time_ns = self.param(
            "start_time_ns",
            0,
            "real-time mode: the earliest CLOCK_MONOTONIC time "
            "of sample 0 in ns (time.monotonic_ns()); the supervisor starts the run "
            "there, or once every node is ready if that is later; 0: once every node "
            "is ready",
        )
        self.timeout_s = self.param(
            "timeout_s",
            float(default_timeout_s),
            "seconds without progress after which this node gives up and exits with status 1",
        )
        if self.mode not in MODES:
            raise BadParameter("mode", self.mode, f"must be one of {', '.join(MODES)}", f"node {name}")
        if not self.scenario_path:
            raise BadParameter("scenario", "", "a scenario YAML file is required (-p scenario:=FILE)", f"node {name}")
        if not self.timeout_s > 0:
            raise BadParameter("timeout_s", self.timeout_s, "must be > 0 s", f"node {name}")
        self.sc = cached_scenario(self.scenario_path)
        self.fault_at = fault_sample(self.get_name())
        self.ts = self.sc.ts_s
        self.N = self.sc.steps
        self.m = self.sc.m
        self.realtime = self.mode == "realtime"
        # real time: no sample has begun until the start is announced (begin_realtime)
        self.ticker = Ticker(time.monotonic_ns() + _NOT_STARTED_NS, self.ts)
        self.start_ns = None
        self.first_k = None
        self.loop = WaitLoop(self)
        self._cpu_at_run = None
        self.clock = ClockSync(self)  # real time: the start instant across machines, the clock check
        if self.realtime and name != SUPERVISOR_NODE:  # the supervisor answers the others' checks instead
            self.clock.setup_client()
        self.finished = False
        self._ready_pub = self.create_publisher(StepDone, self.fleet_topic(READY_TOPIC), LATCHED)
        self.loop.subscribe(StepDone, self.fleet_topic(FINISHED_TOPIC), self._on_finished, LATCHED)
        if self.realtime:
            self._start_pub = None
            self.loop.subscribe(StepDone, self.fleet_topic(START_TOPIC), self._on_start, LATCHED)

    def fleet_topic(self, topic: str) -> str:
        """A graph topic's name (``/clock``, ``/robot_2/tracking_error``) inside this node's fleet namespace."""
        return topic if self.fleet == "/" else self.fleet + topic

    def param(self, name: str, default, description: str, *, lo=None, hi=None, check=None, apply=None):
        """Declare a ROS parameter (with its description and, for numbers, its range) and return its value.

        Read-only unless ``apply`` is given: then it may change at run time through the parameter
        services (``ros2 param set``); ``check(value)`` returns None or the reason a value is refused, and
        ``apply(value)`` takes an accepted one.
        """
        desc = ParameterDescriptor(description=description, read_only=apply is None)
        if lo is not None or hi is not None:
            if isinstance(default, bool) or not isinstance(default, (int, float)):
                raise TypeError(f"parameter {name}: a range needs a numeric default")
            if isinstance(default, int):
                desc.integer_range = [
                    IntegerRange(
                        from_value=int(lo if lo is not None else -(2**63)),
                        to_value=int(hi if hi is not None else 2**63 - 1),
                    )
                ]
            else:
                desc.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(lo if lo is not None else -1e308),
                        to_value=float(hi if hi is not None else 1e308),
                    )
                ]
        try:
            value = self.declare_parameter(name, default, desc).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            value, reason = _exception_reason(exc, name)
            if "out of range" in reason:
                reason = (
                    "must be >= " + repr(lo)
                    if hi is None
                    else "must be <= " + repr(hi)
                    if lo is None
                    else f"must be in [{lo!r}, {hi!r}]"
                )
            raise BadParameter(name, value, reason, f"node {self.get_name()}") from None
        if check is not None and (reason := check(value)) is not None:
            raise BadParameter(name, value, reason, f"node {self.get_name()}")
        if apply is not None:
            self._dynamic[name] = (check, apply)
        return value

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Validate parameter changes (ranges are checked by rclpy, read-only ones refused by it)."""
        for p in params:
            entry = self._dynamic.get(p.name)
            if entry is None:
                continue
            check = entry[0]
            reason = check(p.value) if check is not None else None
            if reason is not None:
                return SetParametersResult(successful=False, reason=f"{p.name} = {p.value!r}: {reason}")
        for p in params:
            entry = self._dynamic.get(p.name)
            if entry is not None:
                entry[1](p.value)
        return SetParametersResult(successful=True)

    def _on_finished(self, msg) -> None:
        self.finished = True

    def _on_start(self, msg) -> None:
        # announced on the supervisor's system clock: the same instant on this machine's CLOCK_MONOTONIC
        self._set_start(self.clock.to_monotonic(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec))

    def _set_start(self, start_ns: int) -> None:
        if self.start_ns is not None:
            return
        self.start_ns = int(start_ns)
        self.ticker = Ticker(self.start_ns, self.ts, self.clock.tolerance_ns)
        # told before sample 0 began: this node runs from sample 0 even if it wakes late for it (the ticks
        # it missed are caught up); told later (started when the run was under way): it joins where it is
        self.first_k = 0 if time.monotonic_ns() < self.start_ns else None

    def begin_realtime(self, node_id: int, checks):
        """Real time, before the first tick (``yield from`` it): wait for ``checks`` (endpoints matched;
        bounded by timeout_s, and only briefly once the run is under way), announce readiness, wait for the
        start instant.

        False if no start was announced within timeout_s (or on shutdown).
        """

        def under_way():
            return self.start_ns is not None and time.monotonic_ns() > self.start_ns + _JOIN_GRACE_NS

        def failing():
            return [what for what, fn in checks if not fn()]

        # the supervisor may end the run before it starts (a node refused to start: clocksync)
        yield from self.loop.until(lambda: not failing() or under_way() or self.finished, self.timeout_s)
        if failing() and not under_way() and not self.finished:
            self.get_logger().warning(f"starting without: {'; '.join(failing())}")
        if self.finished or not (yield from self.clock.check()):  # this node's clock against the supervisor's
            if self.finished and self.clock.refused is None:  # (a node that refused has said why)
                self.get_logger().error("the supervisor ended the run before it started")
            return False
        self.announce_ready(node_id)
        yield from self.loop.until(lambda: self.start_ns is not None or self.finished, self.timeout_s)
        if self.start_ns is None:
            if self.finished:
                self.get_logger().error("the supervisor ended the run before it started")
            elif self.loop.ok():
                self.get_logger().error(f"no start announced on {START_TOPIC} within {self.timeout_s:g} s")
            return False
        return True

    def announce_start(self, earliest_ns: int) -> int:
        """The supervisor: announce sample 0 at max(earliest_ns, now + START_MARGIN_S) and use it; returns it."""
        start = max(int(earliest_ns), time.monotonic_ns() + int(START_MARGIN_S * 1e9))
        if self._start_pub is None:
            self._start_pub = self.create_publisher(StepDone, self.fleet_topic(START_TOPIC), LATCHED)
        msg = step_done_msg(0xFFFFFFFF, self.get_name(), 0, self.ts)
        # on the system clock, which synchronised machines share (each node maps it onto its CLOCK_MONOTONIC)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.clock.to_system(start), 1_000_000_000)
        self._start_pub.publish(msg)
        self._mark_run_cpu()
        self._set_start(start)
        return start

    def stopped_status(self) -> int:
        """The exit status of a node stopped by a shutdown in the middle of a step (:mod:`.loop`): 0 after the
        end of run, else 130, as :meth:`wait_finished` gives."""
        return EXIT_OK if self.finished else EXIT_INTERRUPTED

    def wait_finished(self):
        """After its last sample (``yield from`` it): wait (bounded by timeout_s) for the supervisor's end of
        run; the exit status."""
        yield from self.loop.until(lambda: self.finished, self.timeout_s)
        return EXIT_OK if self.loop.ok() or self.finished else EXIT_INTERRUPTED

    def announce_ready(self, node_id: int) -> None:
        self._mark_run_cpu()
        self._ready_pub.publish(step_done_msg(node_id, self.get_name(), 0, self.ts))

    def wait_matched(self, checks, timeout_s: float):
        """``yield from`` it: wait until every check ``(what, fn)`` has ``fn() is True``; returns the ``what``
        still failing."""

        def failing():
            return [what for what, fn in checks if not fn()]

        yield from self.loop.until(lambda: not failing(), timeout_s, 0.1)
        self._mark_run_cpu()
        return failing()

    def _mark_run_cpu(self) -> None:
        """Note the process's CPU time as the run begins: ``cpu_run_s`` in the stats is what it used since."""
        if self._cpu_at_run is None:
            self._cpu_at_run = process_cpu_s()

    def check_fault(self, k: int) -> None:
        """Fault injection (:data:`FAULT_ENV`): raise at sample ``k`` if this node is named for it."""
        if k == self.fault_at:
            raise InjectedFault(f"fault injected into {self.get_name()} at sample {k} ({FAULT_ENV})")

    def print_stats(self, stats: dict) -> None:
        """The node's final counters, one JSON line on stdout (the orchestrator collects them)."""
        ru = resource.getrusage(resource.RUSAGE_SELF)  # every thread of the process, DDS's included
        cpu = {"cpu_user_s": ru.ru_utime, "cpu_sys_s": ru.ru_stime}
        if self._cpu_at_run is not None:
            cpu["cpu_run_s"] = process_cpu_s() - self._cpu_at_run
        doc = {"node": self.get_name(), **stats, **self.clock.stats(), **cpu, "node_name": self.get_name()}
        print(STATS_PREFIX + json.dumps(doc, sort_keys=True), flush=True)


def run_node(factory, args=None) -> int:
    """``main()`` of a node: a container of one (:func:`run_nodes`) that takes the process's arguments."""
    return run_nodes([(factory, None)], args)


def run_nodes(specs, args=None) -> int:
    """A process of nodes: init, build every node, drive them all with one loop
    (:func:`~mixed_coord.nodes.events_hub.make_hub`), shut down.

    ``specs``: ``(factory, cli_args)`` per node, ``cli_args`` the node's own ``--ros-args ...`` (None: the
    process's arguments ``args``, for a process of one node). Prints :data:`UP_LINE` once every node is built
    and, per node as it ends, ``MIXED_COORD_EXIT {"node": name, "status": s}``. The process's exit status:
    2 if a node could not be built (nothing runs), else 1 if a node failed, else 130 if one was
    interrupted, else 0.

    With ``MIXED_COORD_PROFILE_DIR`` set, the process runs under cProfile and writes
    ``<dir>/<first node's name>.prof`` (pstats) when it ends: how the speed figures of the
    README were traced to their causes. ``MIXED_COORD_PROFILE_TIMER=cpu`` times the process's own thread's
    CPU (``time.thread_time``) instead of wall time: on a machine with fewer cores than processes a wall
    clock profile charges a call for the time other processes ran meanwhile (a publish that wakes a
    subscriber on the only free core looks slow).
    """
    prof_dir = os.environ.get("MIXED_COORD_PROFILE_DIR")
    if not prof_dir:
        return _run_nodes(specs, args)
    import cProfile

    timer = os.environ.get("MIXED_COORD_PROFILE_TIMER", "wall")
    prof = cProfile.Profile(time.thread_time) if timer == "cpu" else cProfile.Profile()
    holder = []
    try:
        return prof.runcall(_run_nodes, specs, args, holder)
    finally:
        name = holder[0] if holder else f"node-{os.getpid()}"
        Path(prof_dir).mkdir(parents=True, exist_ok=True)
        prof.dump_stats(str(Path(prof_dir) / f"{name}.prof"))


def process_cpu_s() -> float:
    """This process's CPU time, every thread's (DDS's included), user and system, s."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _print_exit(node, status: int) -> None:
    print(EXIT_PREFIX + json.dumps({"node": node.get_name(), "status": int(status)}), flush=True)


def _run_nodes(specs, args=None, holder=None) -> int:
    rclpy.init(args=args)
    nodes, hub = [], None
    try:
        scenarios = {}
        try:
            for factory, cli_args in specs:
                opts = {} if cli_args is None else {"cli_args": list(cli_args), "use_global_arguments": False}
                token = _BUILD.set({"node": opts, "scenarios": scenarios})
                try:
                    nodes.append(factory())
                finally:
                    _BUILD.reset(token)
                if holder is not None and len(nodes) == 1:
                    holder.append(nodes[0].get_name())
            print(UP_LINE, flush=True)  # the orchestrator starts the next processes once this one is built
        except ConfigError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return EXIT_BAD_INPUT
        ended = []

        def on_exit(node, status):
            _print_exit(node, status)
            ended.append(node)
            if len(ended) == len(nodes):
                # the last one: what is left is the teardown. Armed to the process's end; the watchdog is a C
                # thread, so it runs while a DDS call holds the GIL
                faulthandler.dump_traceback_later(TEARDOWN_DUMP_S, exit=False, file=sys.stderr)

        hub = make_hub(nodes[0].context, _SERVICE_PERIOD_S, on_exit)
        results = hub.run(nodes)
        nodes = []  # the hub destroyed each node as it ended
        codes = set(results.values())
        if EXIT_FAILED in codes or None in codes:
            return EXIT_FAILED
        if EXIT_INTERRUPTED in codes:
            return EXIT_INTERRUPTED
        return max(codes) if codes else EXIT_OK
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        for node in nodes:
            try:
                node.loop.destroy()
                node.destroy_node()
            except Exception:
                pass
        if hub is not None:
            hub.destroy()
        rclpy.try_shutdown()
