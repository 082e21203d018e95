"""``mixed-coord launch``: run a scenario on the ROS 2 graph, one process per node.

Writes the resolved scenario into the output folder, starts ``robot_node``
(one per robot), ``delay_relay`` and ``supervisor`` as separate processes in
a private ROS domain with localhost-only discovery (unless told otherwise),
waits for the supervisor, stops every node (SIGINT, then SIGTERM, then
SIGKILL, each after a bounded wait; Ctrl-C does the same), converts the
recorded bag into a Result and writes, in ``--out DIR``:

- ``scenario.yaml``: the resolved scenario every node loaded;
- ``bag/``: the rosbag2 (MCAP) recording;
- ``result.npz``, ``summary.json``: as ``mixed-coord run`` writes them, the
  summary with a ``graph`` section (status, samples/s, gaps, node counters);
- ``graph_status.json``: the supervisor's verdict; ``graph.json``: the
  command line, pid and exit status of every node (a node can be restarted
  by hand with the same command); ``logs/<node>.log``: each node's output.

Exit status (:data:`EXIT_TEXT`): 0 the run completed with every sample of
every robot; 3 a real-time run that ran to its end with samples missing
(a robot that was not running, or whose messages were lost: P_T^form is
taken over the samples where every robot is present, and the summary says
how many those are and which are missing); 1 it failed (a node stopped
answering in lock-step, divergence, no verdict); 2 bad input; 130
interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

from ..core.errors import ConfigError, quote
from ..core.io import atomic_write_text, jsonable
from ..core.topics import RELAY_NODE, SUPERVISOR_NODE, fleet_namespace, plant_node_name, robot_node_name, robot_ns
from ..live import add_server_arguments
from . import parts
from .common import add_scenario_arguments, namespace_type, number_type, scenario_from_args
from .composition import (
    COMPOSED_ROBOTS_PER_CORE,
    add_composition_argument,
    check_memory,
    check_processes,
    compose,
    default_robots_per_process,
    process_count,
)
from .dds import (  # noqa: F401 (re-exported: the graph's environment is part of launch's interface)
    EXTRA_PARTICIPANTS,
    HEARTBEAT_S,
    LEASE_S,
    MAX_PARTICIPANT_IDS,
    TRANSPORTS,
    UDP_TRANSPORT_ID,
    add_discovery_profile,
    discovery_profile_xml,
    graph_env,
)
from .run import format_table, summary_for

DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
EXIT_OK, EXIT_FAILED, EXIT_INCOMPLETE, EXIT_INTERRUPTED = 0, 1, 3, 130
#: what each exit status of ``launch`` means (the README's table)
EXIT_TEXT = {
    EXIT_OK: "completed: every sample of every robot is in the bag and the metrics",
    EXIT_FAILED: "failed: a node stopped answering (lock-step), the run diverged, or there is no verdict",
    2: "bad input: nothing was started",
    EXIT_INCOMPLETE: "incomplete (real time): the run ended with samples missing; P_T^form is taken over "
    "the samples where every robot is present",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C, SIGTERM): every node was stopped",
}
MODES = ("lockstep", "realtime")


def _params_file(text: str) -> Path:
    p = Path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"invalid value {quote(text)}: no such file")
    return p.resolve()


def add_arguments(p) -> None:
    add_scenario_arguments(p)
    p.add_argument(
        "--mode",
        choices=MODES,
        default="lockstep",
        help="lockstep (default): simulated time on /clock, one barrier per sample, the same numbers as "
        "'mixed-coord run'; realtime: every node ticks at Ts on the machine's monotonic clock",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default runs/<scenario>-<mode>); must not hold a bag already",
    )
    p.add_argument(
        "--timeout",
        type=_positive,
        default=10.0,
        metavar="S",
        help="lock-step: a node that does not answer within S seconds ends the run as failed (default 10)",
    )
    p.add_argument(
        "--startup-timeout",
        type=_positive,
        default=None,
        metavar="S",
        help="how long the nodes may take to start and discover each other (default 60 s, or "
        "2 s per node for graphs of more than 28 robots: 64 robots start in ~60 s on 2 cores)",
    )
    p.add_argument(
        "--start-delay",
        type=_nonneg,
        default=0.0,
        metavar="S",
        help="real-time: sample 0 starts no earlier than S seconds after launch (default 0); it starts "
        "once every node is ready, and the supervisor announces the instant on /realtime/start",
    )
    p.add_argument(
        "--stale-after",
        type=_nonneg,
        default=0.0,
        metavar="S",
        help="real-time: robots drop held neighbour values older than S seconds (default 0: keep the last "
        "one, as lock-step always does)",
    )
    p.add_argument(
        "--viz-every",
        type=_viz_every,
        default=1,
        metavar="N",
        help="robots publish odom, reference, cmd_vel and coupling at every N-th sample only (default 1: "
        "every sample; 0: never); the bag records every sample whatever N is",
    )
    p.add_argument(
        "--discovery-range",
        choices=DISCOVERY_RANGES,
        default=None,
        help="ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default LOCALHOST, or the environment's)",
    )
    p.add_argument(
        "--max-robots",
        type=_robots,
        default=None,
        metavar="N",
        help=f"refuse graphs of more than N robots (default {ROBOTS_PER_CORE} per CPU core with one process "
        f"per robot, whose larger graphs do not reliably finish starting; {COMPOSED_ROBOTS_PER_CORE} per core "
        "composed)",
    )
    add_composition_argument(p, _robots)
    p.add_argument(
        "--transport",
        choices=TRANSPORTS,
        default="udp",
        help="under localhost discovery: udp (default) loopback UDP only; shm: rmw_fastrtps's localhost "
        "transports, Fast DDS shared memory included (its /dev/shm port locks time out when many nodes "
        "start on a loaded machine)",
    )
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID, else a free one from 10..99)",
    )
    p.add_argument(
        "--namespace",
        type=namespace_type,
        default=None,
        metavar="NS",
        help="run the whole fleet under this namespace (robot i's topics /NS/robot_<i>/..., the graph's "
        "/NS/clock, /NS/formation/metrics ...): fleets in different namespaces share a domain "
        "without seeing each other (default: none)",
    )
    p.add_argument(
        "--split",
        action="store_true",
        help="run each robot as a plant_node (a simulated robot driver: cmd_vel in, odom out) and a "
        "controller_node (the tracking law and coupling driving it) instead of one robot_node",
    )
    p.add_argument(
        "--plant",
        choices=("internal", "external"),
        default="internal",
        help="external: start only the controllers, for robots that already publish odometry on "
        "/robot_<i>/odom and take cmd_vel (real robots, another simulator); implies --split",
    )
    p.add_argument(
        "--odom-rate",
        type=_rate_hz,
        default=50.0,
        metavar="HZ",
        help="--split, real time: the plant nodes' odometry rate (default 50 Hz)",
    )
    p.add_argument(
        "--pose-latency",
        type=_nonneg,
        default=0.0,
        metavar="S",
        help="--split, real time: the plant nodes deliver each pose this long after its stamp",
    )
    p.add_argument(
        "--pose-timeout",
        type=_positive,
        default=0.5,
        metavar="S",
        help="--split: a pose older than this at a tick is lost localisation (zero command)",
    )
    p.add_argument(
        "--pose-source",
        choices=("odom", "pose", "tf"),
        help="--plant external: the controllers' pose_source: odom (default), pose (PoseStamped) or tf (map -> "
        "robot_<i>/base_link on /tf, whose base_link the graph then leaves to the robots); pose, tf: real time",
    )
    p.add_argument(
        "--params-file",
        type=_params_file,
        default=None,
        metavar="FILE",
        help="a ROS parameters YAML file given to every node (--ros-args --params-file), e.g. a "
        "robot's gains.k_x; its values override the launch's",
    )
    p.add_argument(
        "--live",
        action="store_true",
        help="stream the graph's topics to Foxglove while it runs (a Foxglove WebSocket server, "
        "ws://127.0.0.1:8765; needs the 'live' extra, foxglove-sdk; see docs/live-view.md)",
    )
    add_server_arguments(p, "--live's Foxglove WebSocket server")
    parts.add_multi_host_arguments(p)  # --part, --peers, --discovery-server, --address, --max-clock-offset
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")


def _robots(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}")
    return n


def _viz_every(text: str) -> int:
    import argparse

    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0, got {text!r}")
    return n


_positive = number_type("a finite number of seconds > 0", strict=True)
_rate_hz = number_type("a finite rate in Hz > 0", strict=True)
_nonneg = number_type("a finite number of seconds >= 0")


#: how many nodes start at once (processes.start_in_waves), and how long one may take to be built
START_WAVE, NODE_UP_TIMEOUT_S = 6, 30.0
#: how long the other nodes may take to end by themselves once the supervisor has (each ends on its
#: /lockstep/finished; a process's teardown on a loaded machine takes seconds); then they are stopped
END_GRACE_S = 10.0

#: the default graph-size limit of launch (robots per CPU core; measured on a 2-core machine, see README)
ROBOTS_PER_CORE = 16


def node_commands(sc_path: Path, bag: Path, status: Path, m: int, mode: str, start_time_ns: int, args) -> dict:
    """Node name -> argv (``python -m mixed_coord.nodes.<module> --ros-args ...``)."""
    prefix = fleet_namespace(getattr(args, "namespace", None))
    params_file = getattr(args, "params_file", None)

    def ros(module, name, ns, **params):
        argv = [sys.executable, "-m", f"mixed_coord.nodes.{module}", "--ros-args", "-r", f"__node:={name}"]
        if ns != "/":
            argv += ["-r", f"__ns:={ns}"]
        for k, v in params.items():
            argv += ["-p", f"{k}:={_param(v)}"]
        if params_file is not None:  # after -p: the file's values win, as `ros2 run ... --params-file` does
            argv += ["--params-file", str(params_file)]
        return argv

    node_timeout = max(args.timeout, args.startup_timeout) + 10.0
    common = {
        "scenario": str(sc_path),
        "mode": mode,
        "start_time_ns": int(start_time_ns),
        "timeout_s": float(node_timeout),
        "max_clock_offset_s": float(getattr(args, "max_clock_offset", 0.005)),
    }
    plant = getattr(args, "plant", "internal")
    split = bool(getattr(args, "split", False)) or plant == "external"
    robot = dict(stale_after_s=float(args.stale_after), viz_every=int(getattr(args, "viz_every", 1)), **common)
    if split:  # controller_node per robot (named robot_<i>: the graph's robot), the plant its own node or outside
        source = getattr(args, "pose_source", None) or (
            "odom" if plant == "external" or mode == "realtime" else "plant_state"
        )
        robot.update(pose_source=source, pose_timeout_s=float(getattr(args, "pose_timeout", 0.5)))
    cmds = {}
    for i in range(1, m + 1):
        ns = prefix.rstrip("/") + robot_ns(i)
        cmds[robot_node_name(i)] = ros(
            "controller_node" if split else "robot_node", robot_node_name(i), ns, robot_id=i, **robot
        )
        if split and plant != "external":
            cmds[plant_node_name(i)] = ros(
                "plant_node",
                plant_node_name(i),
                ns,
                robot_id=i,
                scenario=str(sc_path),
                mode=mode,
                odom_rate_hz=float(getattr(args, "odom_rate", 50.0)),
                pose_latency_s=float(getattr(args, "pose_latency", 0.0)),
            )
    cmds[RELAY_NODE] = ros("delay_relay", RELAY_NODE, prefix, **common)
    cmds[SUPERVISOR_NODE] = ros(
        "supervisor",
        SUPERVISOR_NODE,
        prefix,
        **common,
        bag_path=str(bag),
        status_path=str(status),
        step_timeout_s=float(args.timeout),
        startup_timeout_s=float(args.startup_timeout),
        # the echo rule: robots localised on /tf own their base_link; the graph broadcasts their reference only
        **({"tf_pose_robots": "all"} if split and getattr(args, "pose_source", None) == "tf" else {}),
    )
    return cmds


def check_pose_source(args) -> None:
    """--pose-source is for outside robots (plant nodes publish odom); pose and tf need real time, as
    controller_node refuses them in lock-step."""
    src, external = getattr(args, "pose_source", None), args.plant == "external"
    if src is not None and not (external and (src == "odom" or args.mode == "realtime")):
        need = "--mode realtime (lock-step needs the pose of every sample from a plant)" if external else ""
        raise ConfigError("--pose-source", src, f"needs {need or '--plant external (plant nodes publish odom)'}")


def _param(v) -> str:
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        # ROS parses parameter values as YAML: quote what would not stay a string.
        return json.dumps(v) if any(c in v for c in ":#{}[],&*!|>'\"%@`") or v.strip() != v else v
    return str(v)


class _Interrupted:
    def __init__(self):
        self.signal = None

    def __call__(self, signum, frame):
        self.signal = signum


def max_robots(cores: int | None = None, composed: bool = False) -> int:
    """The largest graph ``launch`` starts by default: :data:`ROBOTS_PER_CORE` robots per core with one
    process per robot, :data:`~.composition.COMPOSED_ROBOTS_PER_CORE` composed."""
    per_core = COMPOSED_ROBOTS_PER_CORE if composed else ROBOTS_PER_CORE
    return per_core * max(1, cores if cores is not None else (os.cpu_count() or 1))


def check_graph_size(m: int, limit: int | None = None, robots_per_process: int = 1) -> None:
    """Refuse (ConfigError) a graph of more than ``limit`` (default :func:`max_robots`) robots."""
    cores = os.cpu_count() or 1
    if limit is not None:
        if m > limit:
            raise ConfigError("robots.types", f"{m} robots", f"--max-robots allows at most {limit}", "launch")
        return
    if robots_per_process > 1:
        limit = max_robots(cores, composed=True)
        if m > limit:
            raise ConfigError(
                "robots.types",
                f"{m} robots",
                f"composed graphs of more than {COMPOSED_ROBOTS_PER_CORE} robots per core ({limit} on this "
                f"machine's {cores}) were not measured to finish; run at most that many robots, or raise the "
                "limit with --max-robots N at your own risk",
                "launch",
            )
        return
    limit = max_robots(cores)
    if m > limit:
        raise ConfigError(
            "robots.types",
            f"{m} robots",
            f"with one process per robot (--robots-per-process 1), graphs of more "
            f"than {ROBOTS_PER_CORE} robots per core ({limit} on this machine's {cores}) do not "
            "reliably finish starting (the nodes' start-up and DDS discovery of every endpoint "
            "outgrow the cores); run at most that many robots, compose them (--robots-per-process K), "
            "or raise the limit with --max-robots N at your own risk",
            "launch",
        )


def run(args) -> int:
    from ..nodes.processes import NodeProcess, start_in_waves, stop_all

    if args.live or args.port is not None or args.host is not None:
        from ..live.process import check_live_options

        check_live_options(args)  # before anything is written or started
    sc = scenario_from_args(args)
    part, net = parts.parse_parts(args.part, sc.m), parts.network_plan(args)  # several machines: share, discovery
    split = bool(args.split) or args.plant == "external"
    per = args.robots_per_process
    per = args.robots_per_process = default_robots_per_process(sc.m, mode=args.mode) if per is None else min(per, sc.m)
    check_graph_size(len(part.robots) if part else sc.m, args.max_robots, per)
    check_processes(sc.m, per, split, args.plant != "external")
    check_pose_source(args)
    if args.startup_timeout is None:  # several machines: launchers started by hand, one after the other
        args.startup_timeout = max(parts.MULTI_HOST_STARTUP_S if part or net else 60.0, 2.0 * (sc.m + 2))
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}-{args.mode}"
    # the processes' memory and the bag's disk space, before anything is written or started
    check_memory(sc, out, per, split, args.plant != "external")
    bag = out / "bag"
    if bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
        raise ConfigError(
            "--out", str(out), "already holds a recorded bag (bag/); choose a new folder or remove it", "--out"
        )
    out.mkdir(parents=True, exist_ok=True)
    out = out.resolve()
    bag, status_path = out / "bag", out / "graph_status.json"
    status_path.unlink(missing_ok=True)
    sc_path = out / "scenario.yaml"
    atomic_write_text(sc_path, sc.to_yaml())
    env = graph_env(args)
    net = parts.network_env(env, out, net, process_count(sc.m, per, split, args.plant != "external"))  # UDP, peers
    add_discovery_profile(env, out, process_count(sc.m, per, split, args.plant != "external"), args.transport)
    from ..live.process import start_bridge

    live = start_bridge(out, env, args) if args.live else None  # before the nodes; stopped after them
    start_ns = time.monotonic_ns() + int(args.start_delay * 1e9) if args.mode == "realtime" and args.start_delay else 0
    cmds = node_commands(sc_path, bag, status_path, sc.m, args.mode, start_ns, args)
    # the supervisor and the relay first (every robot waits for them), then the robots, a few at a time
    procs = parts.compose_part(compose, cmds, sc.m, per, part, net)  # and a discovery server hosted here
    nodes = [NodeProcess(n, argv, out / "logs" / f"{n}.log", members) for n, argv, members in procs]

    stop = _Interrupted()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    try:
        start_in_waves(nodes, env, START_WAVE, NODE_UP_TIMEOUT_S, stop=lambda: stop.signal is not None)
        _write_graph(out, nodes, env, args.mode, start_ns)
        print(
            f"launched {sum(len(n.node_names) for n in nodes)} nodes in {len(nodes)} processes ({args.mode}, "
            f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
            f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}); logs in {out / 'logs'}",
            file=sys.stderr,
            flush=True,
        )
        running = parts.still_running(nodes)  # the supervisor; in a part without the core, the part's own nodes
        deadline = None
        if args.mode == "realtime":
            deadline = t0 + args.start_delay + sc.steps * sc.ts_s + args.startup_timeout + 30.0
        while running() and stop.signal is None:
            if deadline is not None and time.monotonic() > deadline:
                break
            time.sleep(0.05)
    finally:
        # nodes that had died before the end (killed, crashed, failed in a container): the supervisor only sees
        # silence
        died = {
            name: n.node_status(name)
            for n in nodes
            if n.name != SUPERVISOR_NODE
            for name in n.node_names
            if n.node_status(name) not in (None, 0)
        }
        stop_all(nodes, grace_s=0.0 if stop.signal is not None else END_GRACE_S)
        if live is not None:
            live.stop()
        for s, h in old.items():
            signal.signal(s, h)
        _write_graph(out, nodes, env, args.mode, start_ns)
    wall = time.monotonic() - t0
    if stop.signal is not None:
        print(
            f"mixed-coord launch: interrupted ({signal.Signals(stop.signal).name}); all nodes stopped", file=sys.stderr
        )
        return EXIT_INTERRUPTED
    if part is not None and not part.core:
        return parts.finish_part(part, out, nodes, wall, args.json)
    return _finish(sc, args, out, bag, status_path, nodes, wall, died)


def _write_graph(out: Path, nodes, env: dict, mode: str, start_ns: int) -> None:
    keys = (
        "ROS_DOMAIN_ID",
        "ROS_AUTOMATIC_DISCOVERY_RANGE",
        "RMW_IMPLEMENTATION",
        "AMENT_PREFIX_PATH",
        "FASTRTPS_DEFAULT_PROFILES_FILE",
    )
    doc = {
        "mode": mode,
        "start_time_ns": start_ns,
        "env": {k: env.get(k) for k in keys},
        "nodes": [
            {
                "name": n.name,
                "pid": n.pid,
                "returncode": n.returncode,
                "argv": n.argv,
                "log": str(n.log_path),
                "signals": n.signals_sent,
                **({"members": n.members} if n.members else {}),
            }
            for n in nodes
        ],
    }
    atomic_write_text(out / "graph.json", json.dumps(doc, indent=2) + "\n")


def _exit_text(rc: int) -> str:
    if rc < 0:
        try:
            return f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"was killed by signal {-rc}"
    return f"exited with status {rc}"


def _finish(sc, args, out: Path, bag: Path, status_path: Path, nodes, wall: float, died: dict) -> int:
    from ..bag.convert import bag_to_result

    try:
        graph = json.loads(status_path.read_text())
    except (OSError, ValueError):
        sup = next(n for n in nodes if n.name == SUPERVISOR_NODE)
        graph = {
            "status": "failed",
            "message": f"the supervisor exited ({sup.returncode}) without a verdict; see {sup.log_path}",
        }
    graph["launch_wall_s"] = wall
    graph["died"] = died
    pid_of = {name: n.pid for n in nodes for name in n.node_names}
    died_text = "; ".join(f"{name} (pid {pid_of[name]}) {_exit_text(rc)} before the end" for name, rc in died.items())
    if died:
        graph["message"] = (graph.get("message") or "") + " [" + died_text + "]"
    graph["nodes"] = {
        name: {"pid": n.pid, "returncode": n.node_status(name), "stats": n.stats(name), "process": n.name}
        for n in nodes
        for name in n.node_names
    }
    graph["robots_per_process"] = args.robots_per_process
    result = None
    try:
        result = bag_to_result(bag, sc)
    except ConfigError as exc:
        graph["message"] = (graph.get("message") or "") + f" (no result: {exc})"
    if result is not None:
        meta = dict(result.meta)
        if graph.get("status") in ("failed", "diverged", "interrupted"):
            meta["status"] = graph["status"]
            meta["message"] = "; ".join(x for x in (graph.get("message"), meta.get("message")) if x)
        elif died:  # why samples are missing
            meta["message"] = "; ".join(x for x in (meta.get("message"), died_text) if x)
        result = type(result)(
            **{
                k: getattr(result, k)
                for k in ("t", "q", "q_ref", "e", "inputs", "twists", "coupling", "received", "links")
            },
            meta=meta,
        )
        result.save(out / "result.npz")
        s = summary_for(sc, result)
    else:
        s = {
            "scenario": sc.name,
            "types": sc.type_string,
            "topology": sc.topology.name,
            "formation": sc.formation.name,
            "tau_s": sc.tau_s,
            "engine": f"ros-{args.mode}",
            "status": graph.get("status", "failed"),
            "message": graph.get("message", ""),
        }
    s["graph"] = graph
    atomic_write_text(out / "summary.json", json.dumps(jsonable(s), indent=2) + "\n")
    if args.json:
        print(json.dumps(jsonable(s), indent=2))
    elif result is not None:
        print(format_table(sc, s))
    rate = graph.get("samples_per_s")
    print(
        f"graph: {graph.get('status')} ({args.mode}), {graph.get('samples', 0)} samples"
        + (f" at {rate:.0f} samples/s" if rate else "")
        + (f"; {graph['message']}" if graph.get("message") else ""),
        file=sys.stderr,
    )
    print(f"wrote {out}/result.npz, summary.json, scenario.yaml, bag/", file=sys.stderr)
    return exit_status(graph.get("status"), s.get("status") if result is not None else None)


def exit_status(graph_status, result_status) -> int:
    """launch's exit status (:data:`EXIT_TEXT`) from the supervisor's verdict and the bag's Result status."""
    if result_status is None or graph_status not in ("completed", "incomplete"):
        return EXIT_FAILED
    if result_status in ("failed", "diverged"):
        return EXIT_FAILED
    return EXIT_OK if graph_status == "completed" and result_status == "completed" else EXIT_INCOMPLETE
