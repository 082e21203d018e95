"""How ``mixed-coord launch`` puts the graph's nodes into processes (no rclpy).

With ``--robots-per-process K`` the robots are taken in order, K at a time,
and each group runs in one container process
(:mod:`mixed_coord.nodes.container`): its robot nodes (with ``--split``, each
robot's controller and plant node) with the very command lines they would
have in processes of their own. The supervisor and the delay relay always
have a process each. K = 1 is one process per node.
"""

from __future__ import annotations

import math
import os
import sys

from ..core.errors import ConfigError
from ..core.topics import RELAY_NODE, SUPERVISOR_NODE, plant_node_name, robot_node_name
from .dds import MAX_PARTICIPANT_IDS

#: graphs larger than this run composed by default: robots per process = ceil(m / cores) above it
#: (measured on a 2-core machine, docs/performance.md)
SEPARATE_UP_TO = 4
#: real time: at most this many robots to a container by default (measured at Ts = 0.01 s on 2 cores, 32 robots:
#: 16 to a container overran more ticks than one process each, 8 fewer; docs/performance.md)
REALTIME_PER_PROCESS = 8
#: the default graph-size limit of a composed launch (robots per CPU core; docs/performance.md)
COMPOSED_ROBOTS_PER_CORE = 128
CONTAINER_MODULE = "mixed_coord.nodes.container"
#: what one robot node adds to a container's memory (its rclpy entities and DDS endpoints; measured: 64 robots
#: in two containers, docs/performance.md)
NODE_IN_CONTAINER_BYTES = 4 * 2**20


def add_composition_argument(p, robots_type) -> None:
    """``--robots-per-process K`` of ``launch``."""
    p.add_argument(
        "--robots-per-process",
        type=robots_type,
        default=None,
        metavar="K",
        help="run the robot nodes K to a process (a container: one rclpy context, one loop; with --split "
        f"each robot's controller and plant together); 1: a process per node (default: 1 up to "
        f"{SEPARATE_UP_TO} robots, else the robots spread over one process per CPU core, in real time at "
        f"most {REALTIME_PER_PROCESS} to a process)",
    )


def default_robots_per_process(m: int, cores: int | None = None, mode: str = "lockstep") -> int:
    """The default of ``--robots-per-process``: 1 (a process per robot) for graphs of at most
    :data:`SEPARATE_UP_TO` robots, else the robots spread over one container per CPU core; in real time at
    most :data:`REALTIME_PER_PROCESS` to a container (a container runs its robots' ticks one after the
    other)."""
    cores = max(1, cores if cores is not None else (os.cpu_count() or 1))
    if m <= SEPARATE_UP_TO:
        return 1
    k = math.ceil(m / cores)
    return min(k, REALTIME_PER_PROCESS) if mode == "realtime" else k


def process_count(m: int, k: int, split: bool, plant_internal: bool = True) -> int:
    """How many processes (DDS participants) the launch starts."""
    if k <= 1:
        return (2 * m if split and plant_internal else m) + 2
    return math.ceil(m / k) + 2


def check_processes(m: int, k: int, split: bool, plant_internal: bool = True) -> None:
    """Refuse (ConfigError) a layout with more processes than the discovery profile reaches."""
    n = process_count(m, k, split, plant_internal)
    if n > MAX_PARTICIPANT_IDS:
        need = math.ceil(m / (MAX_PARTICIPANT_IDS - 2))
        raise ConfigError(
            "--robots-per-process",
            k,
            f"{m} robots at {k} per process make {n} processes, more than the {MAX_PARTICIPANT_IDS} DDS "
            f"participants one domain's ports leave room for; use --robots-per-process {need} or more",
            "launch",
        )


def check_memory(sc, out, k: int, split: bool, plant_internal: bool = True):
    """``launch``'s memory and disk check (:func:`mixed_coord.core.memory.check_launch`) for K robots per
    process: one interpreter and one copy of the scenario per process, plus what each hosted node holds
    (:data:`NODE_IN_CONTAINER_BYTES`)."""
    from ..core import memory as mem

    if k <= 1:
        return mem.check_launch(sc, out)
    n_proc = process_count(sc.m, k, split, plant_internal)
    nodes = sc.m * (2 if split and plant_internal else 1)
    L, T = len(sc.topology.links), sc.steps + 1
    tables = mem.scenario_estimate(sc.steps, sc.m, L, sc.channels.random, sc.formation.frame == "path").total
    est = (
        mem.Estimate("the launch")
        .plus(f"{n_proc} processes' interpreters", n_proc * mem.NODE_PROCESS_BYTES)
        .plus(f"{nodes} composed nodes", nodes * NODE_IN_CONTAINER_BYTES)
        .plus(f"{n_proc} copies of the scenario tables", n_proc * tables)
        .plus("robots' references as Python floats", mem.PY_REFERENCE_BYTES * T * sc.m)
    )
    m = sc.m
    convert = (  # the bag's conversion afterwards, as core's launch estimate has it
        mem.Estimate("the launch")
        .plus("the Result read from the bag", mem.result_bytes(T, m, L) + mem.F * T * 9 * m)
        .plus("deliveries read from the bag", T * (156 * m + 172 * L + 40 * m))
    )
    est = mem.check(est if est.total >= convert.total else convert, None, "time.steps", sc.steps, "launch")
    mem.check(
        mem.bag_estimate(sc.steps, sc.m, L),
        mem.free_disk(out),
        "time.steps",
        sc.steps,
        "launch",
        hint="use fewer steps, or an --out folder on a disk with more room",
        fraction=mem.DISK_FRACTION,
        resource="free",
    )
    return est


def group_name(first: int, last: int) -> str:
    return f"robots_{first}" if first == last else f"robots_{first}-{last}"


def compose(cmds: dict, m: int, k: int) -> list[tuple[str, list, list]]:
    """``(process name, argv, member node names)`` per process: ``cmds`` (node name -> the argv of its own
    process, ``python -m mixed_coord.nodes.<module> --ros-args ...``) grouped K robots to a container,
    the supervisor and the relay first (every robot waits for them)."""
    out = [(n, cmds[n], []) for n in (SUPERVISOR_NODE, RELAY_NODE)]
    if k <= 1:
        return out + [(n, argv, []) for n, argv in cmds.items() if n not in (SUPERVISOR_NODE, RELAY_NODE)]
    for first in range(1, m + 1, k):
        last = min(m, first + k - 1)
        argv, members = [sys.executable, "-m", CONTAINER_MODULE], []
        for i in range(first, last + 1):
            for name in (plant_node_name(i), robot_node_name(i)):  # a plant before the controller it drives
                if name in cmds:
                    own = cmds[name]
                    argv += [own[2].rsplit(".", 1)[1], *own[3:], "--"]
                    members.append(name)
        out.append((group_name(first, last), argv, members))
    return out
