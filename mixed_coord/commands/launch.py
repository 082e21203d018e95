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
from .common import add_scenario_arguments, namespace_type, number_type, scenario_from_args
from .run import format_table, summary_for

DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
EXIT_OK, EXIT_FAILED, EXIT_INCOMPLETE, EXIT_INTERRUPTED = 0, 1, 3, 130
#: what each exit status of ``launch`` means (the README's table)
EXIT_TEXT = {EXIT_OK: "completed: every sample of every robot is in the bag and the metrics",
             EXIT_FAILED: "failed: a node stopped answering (lock-step), the run diverged, or there is no verdict",
             2: "bad input: nothing was started",
             EXIT_INCOMPLETE: "incomplete (real time): the run ended with samples missing; P_T^form is taken over "
                              "the samples where every robot is present",
             EXIT_INTERRUPTED: "interrupted (Ctrl-C, SIGTERM): every node was stopped"}
MODES = ("lockstep", "realtime")


def _params_file(text: str) -> Path:
    p = Path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"invalid value {quote(text)}: no such file")
    return p.resolve()


def add_arguments(p) -> None:
    add_scenario_arguments(p)
    p.add_argument("--mode", choices=MODES, default="lockstep",
                   help="lockstep (default): simulated time on /clock, one barrier per sample, the same numbers as "
                   "'mixed-coord run'; realtime: every node ticks at Ts on the machine's monotonic clock")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default runs/<scenario>-<mode>); must not hold a bag already")
    p.add_argument("--timeout", type=_positive, default=10.0, metavar="S",
                   help="lock-step: a node that does not answer within S seconds ends the run as failed "
                   "(default 10)")
    p.add_argument("--startup-timeout", type=_positive, default=None, metavar="S",
                   help="how long the nodes may take to start and discover each other (default 60 s, or "
                   "2 s per node for graphs of more than 28 robots: 64 robots start in ~60 s on 2 cores)")
    p.add_argument("--start-delay", type=_nonneg, default=0.0, metavar="S",
                   help="real-time: sample 0 starts no earlier than S seconds after launch (default 0); it starts "
                   "once every node is ready, and the supervisor announces the instant on /realtime/start")
    p.add_argument("--stale-after", type=_nonneg, default=0.0, metavar="S",
                   help="real-time: robots drop held neighbour values older than S seconds (default 0: keep the last "
                   "one, as lock-step always does)")
    p.add_argument("--viz-every", type=_viz_every, default=1, metavar="N",
                   help="robots publish odom, reference, cmd_vel and coupling at every N-th sample only (default 1: "
                   "every sample; 0: never); the bag records every sample whatever N is")
    p.add_argument("--discovery-range", choices=DISCOVERY_RANGES, default=None,
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE of the nodes (default LOCALHOST, or the environment's)")
    p.add_argument("--max-robots", type=_robots, default=None, metavar="N",
                   help=f"refuse graphs of more than N robots (default {ROBOTS_PER_CORE} per CPU core: larger graphs "
                   "of one process per robot do not reliably finish starting)")
    p.add_argument("--transport", choices=TRANSPORTS, default="udp",
                   help="under localhost discovery: udp (default) loopback UDP only; shm: rmw_fastrtps's localhost "
                   "transports, Fast DDS shared memory included (its /dev/shm port locks time out when many nodes "
                   "start on a loaded machine)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID of the graph (default: $ROS_DOMAIN_ID, else a free one from 10..99)")
    p.add_argument("--namespace", type=namespace_type, default=None, metavar="NS",
                   help="run the whole fleet under this namespace (robot i's topics /NS/robot_<i>/..., the graph's "
                        "/NS/clock, /NS/formation/metrics ...): fleets in different namespaces share a domain "
                        "without seeing each other (default: none)")
    p.add_argument("--split", action="store_true",
                   help="run each robot as a plant_node (a simulated robot driver: cmd_vel in, odom out) and a "
                        "controller_node (the tracking law and coupling driving it) instead of one robot_node")
    p.add_argument("--plant", choices=("internal", "external"), default="internal",
                   help="external: start only the controllers, for robots that already publish odometry on "
                        "/robot_<i>/odom and take cmd_vel (real robots, another simulator); implies --split")
    p.add_argument("--odom-rate", type=_rate_hz, default=50.0, metavar="HZ",
                   help="--split, real time: the plant nodes' odometry rate (default 50 Hz)")
    p.add_argument("--pose-latency", type=_nonneg, default=0.0, metavar="S",
                   help="--split, real time: the plant nodes deliver each pose this long after its stamp")
    p.add_argument("--pose-timeout", type=_positive, default=0.5, metavar="S",
                   help="--split: a pose older than this at a tick is lost localisation (zero command)")
    p.add_argument("--params-file", type=_params_file, default=None, metavar="FILE",
                   help="a ROS parameters YAML file given to every node (--ros-args --params-file), e.g. a "
                        "robot's gains.k_x; its values override the launch's")
    p.add_argument("--live", action="store_true",
                   help="stream the graph's topics to Foxglove while it runs (a Foxglove WebSocket server, "
                        "ws://127.0.0.1:8765; needs the 'live' extra, foxglove-sdk; see docs/live-view.md)")
    add_server_arguments(p, "--live's Foxglove WebSocket server")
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


def graph_env(args, base=None) -> dict:
    """The environment of the node processes: private domain, discovery range, the venv as ament prefix."""
    from ..nodes.processes import pick_domain

    env = dict(os.environ if base is None else base)
    if args.domain_id is not None:
        if not 0 <= args.domain_id <= 232:
            raise ConfigError("--domain-id", args.domain_id, "must be a ROS domain id in 0..232", "--domain-id")
        env["ROS_DOMAIN_ID"] = str(args.domain_id)
    elif not env.get("ROS_DOMAIN_ID"):
        env["ROS_DOMAIN_ID"] = str(pick_domain(os.getpid()))
    if args.discovery_range:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = args.discovery_range
    else:
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST":
        env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy in favour of the range
    if not env.get("AMENT_PREFIX_PATH"):
        env["AMENT_PREFIX_PATH"] = sys.prefix  # a venv with the ROS wheels is its own prefix
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


#: the default graph-size limit of launch (robots per CPU core; measured on a 2-core machine, see README)
ROBOTS_PER_CORE = 16
#: how many nodes start at once (processes.start_in_waves), and how long one may take to be built
START_WAVE, NODE_UP_TIMEOUT_S = 6, 30.0
#: RTPS well-known ports (RTPS 2.2, 9.6.1.1): PB + DG d + d1 + PG p is participant p's unicast discovery port
_PB, _DG, _PG, _D1 = 7400, 250, 2, 10
#: participant ids one domain's ports leave room for (PG p must stay below DG)
MAX_PARTICIPANT_IDS = 120
#: participant lease (s) of the generated profile (see discovery_profile_xml)
LEASE_S = 120
#: reliable writers' heartbeat period (s) in the generated profile (see discovery_profile_xml)
HEARTBEAT_S = 0.05
#: the transport of the generated profile
UDP_TRANSPORT_ID = "mixed_coord_udp_loopback"
TRANSPORTS = ("udp", "shm")
#: discovery ports beyond the graph's own participants, for outside tools (listeners, rviz, bag replay)
EXTRA_PARTICIPANTS = 16


def discovery_profile_xml(domain: int, participants: int, shared_memory: bool = False) -> str:
    """A Fast DDS profile for a graph on this host: initial peers 127.0.0.1 at the discovery port of
    every participant id 0..participants-1 of ``domain``; unless ``shared_memory``, one UDPv4
    transport on 127.0.0.1 and nothing else (every socket bound to the loopback address).

    Peers: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps turns multicast off and gives
    each participant 127.0.0.1 as its only initial peer, without a port, on a UDP transport with
    ``maxInitialPeersRange = 32``: a participant announces itself only to the discovery ports of
    participant ids 0..31. Two participants whose ids are both 32 or more never announce to each
    other (SPDP does not relay), so a graph of more than 32 processes does not connect. Peers with
    explicit ports are not subject to that range, so discovery stays on this host, unicast only, and
    reaches every participant id the launch can produce.

    Transport: under LOCALHOST, rmw_fastrtps (Jazzy) sets its own transports, UDP on 127.0.0.1 *and*
    Fast DDS's shared-memory transport. Each participant of the latter takes a port lock in /dev/shm
    with a 2 s timeout; when dozens of processes start at once on a loaded machine the lock times out
    and is broken: participants then hang in their creation or listen on a port the others no longer
    write to (seen: 64 robots on 2 cores, "Failed init_port ...: open_and_lock_file failed", then a
    third of the robots invisible to the supervisor), and killed nodes leave files in /dev/shm. This
    profile is therefore used with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, under which rmw_fastrtps
    applies the profile as it is: the unicast locators, the one transport and its interface whitelist
    are 127.0.0.1, no multicast locator is set, so nothing is sent to or heard from another host
    (:func:`add_discovery_profile`). ``shared_memory``: the peers only, for LOCALHOST's transports.

    Sending does not block (``non_blocking_send``): a UDP datagram sent over loopback stays charged to
    the sending socket until the receiver reads it, so a receiver that does not read for a while (a
    node that is starting, or stalled) fills the sender's buffer and a blocking send would stall the
    sender, whichever node it was writing to (seen: a robot stalled for seconds while a restarted
    relay came up). A datagram that cannot be sent now is dropped and, on reliable topics, resent.

    Writers: heartbeat every :data:`HEARTBEAT_S` instead of Fast DDS's 3 s. Over UDP a datagram that a
    busy receiver's socket buffer drops is resent once the writer's heartbeat makes the reader ask for
    it; the reader delivers a writer's samples in order, so with 3 s heartbeats one lost datagram
    holds that robot's later samples back by up to 3 s (seen: a robot's samples reaching the
    supervisor 2 s late on a loaded machine).

    Lease: :data:`LEASE_S` instead of Fast DDS's 20 s. While dozens of processes start on a few cores, a
    participant's announcements (every 3 s) can come more than 20 s apart, and the others then drop it
    with all its endpoints (a live node "no longer in the ROS graph", seen with 64 robots on 2 cores).
    The graph's nodes detect a dead peer by their own timeouts, not by the lease.
    """
    n = max(1, min(int(participants), MAX_PARTICIPANT_IDS))
    peers = "\n".join(f"            <locator><udpv4><address>127.0.0.1</address>"
                      f"<port>{_PB + _DG * domain + _D1 + _PG * p}</port></udpv4></locator>" for p in range(n))
    loopback = "<locator><udpv4><address>127.0.0.1</address></udpv4></locator>"
    transports = "" if shared_memory else f"""
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>{UDP_TRANSPORT_ID}</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <non_blocking_send>true</non_blocking_send>
      </transport_descriptor>
    </transport_descriptors>"""
    use = "" if shared_memory else f"""
        <userTransports><transport_id>{UDP_TRANSPORT_ID}</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <defaultUnicastLocatorList>{loopback}</defaultUnicastLocatorList>"""
    meta = "" if shared_memory else f"""
          <metatrafficUnicastLocatorList>{loopback}</metatrafficUnicastLocatorList>"""
    kind = "shared memory and UDP" if shared_memory else "UDP on 127.0.0.1 only"
    ms = int(HEARTBEAT_S * 1e9)
    writer = "" if shared_memory else f"""
    <data_writer profile_name="mixed_coord_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>{ms}</nanosec></heartbeatPeriod>
      </times>
    </data_writer>"""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by mixed-coord launch: this host only ({kind}), discovery reaching participant ids 0..{n - 1} of domain {domain} -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>{transports}
    <participant profile_name="mixed_coord_localhost_discovery" is_default_profile="true">
      <rtps>{use}
        <builtin>
          <discovery_config>
            <leaseDuration><sec>{LEASE_S}</sec></leaseDuration>
          </discovery_config>{meta}
          <initialPeersList>
{peers}
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>{writer}
  </profiles>
</dds>
"""


def add_discovery_profile(env: dict, out: Path, nodes: int, transport: str = "udp") -> Path | None:
    """Under localhost-only discovery (and unless the caller brought a Fast DDS profile of their own) write
    ``out/fastdds_discovery.xml`` (:func:`discovery_profile_xml`, covering the graph's ``nodes`` participants
    plus :data:`EXTRA_PARTICIPANTS`) and point FASTRTPS_DEFAULT_PROFILES_FILE at it (the name Fast DDS 2.x,
    Jazzy's, reads); returns its path. ``transport`` "udp" (default): loopback UDP only, and the nodes'
    ROS_AUTOMATIC_DISCOVERY_RANGE becomes SUBNET so that rmw_fastrtps applies the profile's transport (it
    stays on 127.0.0.1 all the same); "shm": LOCALHOST's own transports, shared memory included."""
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST" or env.get("FASTRTPS_DEFAULT_PROFILES_FILE") \
            or env.get("RMW_IMPLEMENTATION") != "rmw_fastrtps_cpp":
        return None
    path = out / "fastdds_discovery.xml"
    atomic_write_text(path, discovery_profile_xml(int(env["ROS_DOMAIN_ID"]), max(32, nodes + EXTRA_PARTICIPANTS),
                                                  shared_memory=transport == "shm"))
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    if transport != "shm":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # the profile's own transport: see discovery_profile_xml
    return path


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
    common = {"scenario": str(sc_path), "mode": mode, "start_time_ns": int(start_time_ns),
              "timeout_s": float(node_timeout)}
    plant = getattr(args, "plant", "internal")
    split = bool(getattr(args, "split", False)) or plant == "external"
    robot = dict(stale_after_s=float(args.stale_after), viz_every=int(getattr(args, "viz_every", 1)), **common)
    if split:  # controller_node per robot (named robot_<i>: the graph's robot), the plant its own node or outside
        source = "odom" if plant == "external" or mode == "realtime" else "plant_state"
        robot.update(pose_source=source, pose_timeout_s=float(getattr(args, "pose_timeout", 0.5)))
    cmds = {}
    for i in range(1, m + 1):
        ns = prefix.rstrip("/") + robot_ns(i)
        cmds[robot_node_name(i)] = ros("controller_node" if split else "robot_node", robot_node_name(i), ns,
                                       robot_id=i, **robot)
        if split and plant != "external":
            cmds[plant_node_name(i)] = ros("plant_node", plant_node_name(i), ns, robot_id=i, scenario=str(sc_path),
                                           mode=mode, odom_rate_hz=float(getattr(args, "odom_rate", 50.0)),
                                           pose_latency_s=float(getattr(args, "pose_latency", 0.0)))
    cmds[RELAY_NODE] = ros("delay_relay", RELAY_NODE, prefix, **common)
    cmds[SUPERVISOR_NODE] = ros("supervisor", SUPERVISOR_NODE, prefix, **common, bag_path=str(bag),
                                status_path=str(status),
                                step_timeout_s=float(args.timeout), startup_timeout_s=float(args.startup_timeout))
    return cmds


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


def max_robots(cores: int | None = None) -> int:
    """The largest graph ``launch`` starts by default: :data:`ROBOTS_PER_CORE` robots per core."""
    return ROBOTS_PER_CORE * max(1, cores if cores is not None else (os.cpu_count() or 1))


def check_graph_size(m: int, limit: int | None = None) -> None:
    """Refuse (ConfigError) a graph of more than ``limit`` (default :func:`max_robots`) robots."""
    cores = os.cpu_count() or 1
    if limit is not None:
        if m > limit:
            raise ConfigError("robots.types", f"{m} robots", f"--max-robots allows at most {limit}", "launch")
        return
    limit = max_robots(cores)
    if m > limit:
        raise ConfigError("robots.types", f"{m} robots", f"launch runs one process per robot, and graphs of more "
                          f"than {ROBOTS_PER_CORE} robots per core ({limit} on this machine's {cores}) do not "
                          "reliably finish starting (the nodes' start-up and DDS discovery of every endpoint "
                          "outgrow the cores); run at most that many robots, or raise the limit with "
                          "--max-robots N at your own risk", "launch")


def run(args) -> int:
    from ..nodes.processes import NodeProcess, start_in_waves, stop_all

    if args.live or args.port is not None or args.host is not None:
        from ..live.process import check_live_options

        check_live_options(args)  # before anything is written or started
    sc = scenario_from_args(args)
    check_graph_size(sc.m, args.max_robots)
    if args.startup_timeout is None:
        args.startup_timeout = max(60.0, 2.0 * (sc.m + 2))
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}-{args.mode}"
    from ..core.memory import check_launch

    check_launch(sc, out)  # the nodes' memory and the bag's disk space, before anything is written or started
    bag = out / "bag"
    if bag.exists() and (not bag.is_dir() or any(bag.iterdir())):
        raise ConfigError("--out", str(out), "already holds a recorded bag (bag/); choose a new folder or remove it",
                          "--out")
    out.mkdir(parents=True, exist_ok=True)
    out = out.resolve()
    bag, status_path = out / "bag", out / "graph_status.json"
    status_path.unlink(missing_ok=True)
    sc_path = out / "scenario.yaml"
    atomic_write_text(sc_path, sc.to_yaml())
    env = graph_env(args)
    add_discovery_profile(env, out, 2 * sc.m + 2 if args.split or args.plant == "external" else sc.m + 2,
                          args.transport)
    from ..live.process import start_bridge

    live = start_bridge(out, env, args) if args.live else None  # before the nodes; stopped after them
    start_ns = time.monotonic_ns() + int(args.start_delay * 1e9) if args.mode == "realtime" and args.start_delay else 0
    cmds = node_commands(sc_path, bag, status_path, sc.m, args.mode, start_ns, args)
    # the supervisor and the relay first (every robot waits for them), then the robots, a few at a time
    order = [SUPERVISOR_NODE, RELAY_NODE] + [n for n in cmds if n not in (SUPERVISOR_NODE, RELAY_NODE)]
    nodes = [NodeProcess(name, cmds[name], out / "logs" / f"{name}.log") for name in order]
    by_name = {n.name: n for n in nodes}

    stop = _Interrupted()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    t0 = time.monotonic()
    try:
        start_in_waves(nodes, env, START_WAVE, NODE_UP_TIMEOUT_S, stop=lambda: stop.signal is not None)
        _write_graph(out, nodes, env, args.mode, start_ns)
        print(f"launched {len(nodes)} nodes ({args.mode}, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
              f"discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}); logs in {out / 'logs'}", file=sys.stderr, flush=True)
        sup = by_name[SUPERVISOR_NODE]
        deadline = None
        if args.mode == "realtime":
            deadline = t0 + args.start_delay + sc.steps * sc.ts_s + args.startup_timeout + 30.0
        while sup.running() and stop.signal is None:
            if deadline is not None and time.monotonic() > deadline:
                break
            time.sleep(0.05)
    finally:
        # nodes that had died before the end (killed, crashed): the supervisor only sees silence
        died = {n.name: n.returncode for n in nodes if n.name != SUPERVISOR_NODE and n.returncode not in (None, 0)}
        stop_all(nodes, grace_s=0.0 if stop.signal is not None else 3.0)
        if live is not None:
            live.stop()
        for s, h in old.items():
            signal.signal(s, h)
        _write_graph(out, nodes, env, args.mode, start_ns)
    wall = time.monotonic() - t0
    if stop.signal is not None:
        print(f"mixed-coord launch: interrupted ({signal.Signals(stop.signal).name}); all nodes stopped",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    return _finish(sc, args, out, bag, status_path, nodes, wall, died)


def _write_graph(out: Path, nodes, env: dict, mode: str, start_ns: int) -> None:
    keys = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION", "AMENT_PREFIX_PATH",
            "FASTRTPS_DEFAULT_PROFILES_FILE")
    doc = {"mode": mode, "start_time_ns": start_ns, "env": {k: env.get(k) for k in keys},
           "nodes": [{"name": n.name, "pid": n.pid, "returncode": n.returncode, "argv": n.argv,
                      "log": str(n.log_path), "signals": n.signals_sent} for n in nodes]}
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
        graph = {"status": "failed", "message": f"the supervisor exited ({sup.returncode}) without a verdict; "
                 f"see {sup.log_path}"}
    graph["launch_wall_s"] = wall
    graph["died"] = died
    died_text = "; ".join(f"{name} (pid {next(n.pid for n in nodes if n.name == name)}) {_exit_text(rc)} before "
                          "the end" for name, rc in died.items())
    if died:
        graph["message"] = (graph.get("message") or "") + " [" + died_text + "]"
    graph["nodes"] = {n.name: {"pid": n.pid, "returncode": n.returncode, "stats": n.stats()} for n in nodes}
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
        result = type(result)(**{k: getattr(result, k) for k in ("t", "q", "q_ref", "e", "inputs", "twists",
                                                                "coupling", "received", "links")}, meta=meta)
        result.save(out / "result.npz")
        s = summary_for(sc, result)
    else:
        s = {"scenario": sc.name, "types": sc.type_string, "topology": sc.topology.name,
             "formation": sc.formation.name, "tau_s": sc.tau_s, "engine": f"ros-{args.mode}",
             "status": graph.get("status", "failed"), "message": graph.get("message", "")}
    s["graph"] = graph
    atomic_write_text(out / "summary.json", json.dumps(jsonable(s), indent=2) + "\n")
    if args.json:
        print(json.dumps(jsonable(s), indent=2))
    elif result is not None:
        print(format_table(sc, s))
    rate = graph.get("samples_per_s")
    print(f"graph: {graph.get('status')} ({args.mode}), {graph.get('samples', 0)} samples"
          + (f" at {rate:.0f} samples/s" if rate else "")
          + (f"; {graph['message']}" if graph.get("message") else ""), file=sys.stderr)
    print(f"wrote {out}/result.npz, summary.json, scenario.yaml, bag/", file=sys.stderr)
    return exit_status(graph.get("status"), s.get("status") if result is not None else None)


def exit_status(graph_status, result_status) -> int:
    """launch's exit status (:data:`EXIT_TEXT`) from the supervisor's verdict and the bag's Result status."""
    if result_status is None or graph_status not in ("completed", "incomplete"):
        return EXIT_FAILED
    if result_status in ("failed", "diverged"):
        return EXIT_FAILED
    return EXIT_OK if graph_status == "completed" and result_status == "completed" else EXIT_INCOMPLETE
