"""``launch --part``: which share of the graph this launcher starts, when the graph's parts run on several machines.

A part is written ``ITEM[+ITEM...]`` and ``--part`` may be given several times (the items add up):

- ``core``: the supervisor (the bag, the metrics, ``/clock`` in lock-step, the real-time start) and the
  delay relay;
- ``robots=LIST``: the robots of LIST, a comma-separated list of robot numbers (1-based, as in
  ``robot_<i>``) and ranges ``A-B`` (``robots=1,3-4``); with ``--split`` a robot's plant node goes with
  its controller.

``--part core+robots=1-2`` on one machine and ``--part robots=3-4`` on another run the whole graph of
four robots. Each launcher checks only its own part (a robot named twice, a robot the scenario does
not have, an empty or malformed list); that every robot runs exactly once over all the machines is for
the person starting them to see to: a robot started nowhere is a robot the supervisor waits for (lock-step)
or misses (real time), a robot started twice is two writers of one robot's topics.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..core.errors import ConfigError, quote, suggest
from ..core.topics import RELAY_NODE, SUPERVISOR_NODE
from .dds import add_network_profile, network_plan  # noqa: F401 (launch's way to them)

#: the items of a part
ITEMS = ("core", "robots")
_RANGE = re.compile(r"^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$")
_FORM = "a part is core, robots=LIST (LIST: robot numbers and ranges, e.g. 1,3-4) or both joined by '+'"


@dataclass(frozen=True)
class Part:
    """The nodes one launcher starts: the core (supervisor and relay) or not, and robots (1-based, sorted)."""

    core: bool
    robots: tuple[int, ...]

    def describe(self) -> str:
        """``core + robots 1, 3-4``: what the part holds, for messages and graph.json."""
        items = ["core"] if self.core else []
        if self.robots:
            items.append("robots " + _ranges(self.robots))
        return " + ".join(items)

    def has_robot(self, robot: int) -> bool:
        return robot in self.robots

    def node_names(self, names) -> list:
        """The names among a whole graph's ``names`` (``node_commands``) that this part starts."""
        keep = []
        for name in names:
            if name in (SUPERVISOR_NODE, RELAY_NODE):
                if self.core:
                    keep.append(name)
            elif _robot_of(name) in self.robots:
                keep.append(name)
        return keep


def whole(m: int) -> Part:
    """The whole graph of ``m`` robots (what a launch without ``--part`` starts)."""
    return Part(True, tuple(range(1, m + 1)))


def parse_parts(specs, m: int) -> Part | None:
    """The part of the ``--part`` values ``specs`` (None or empty: None, the whole graph), for a scenario of
    ``m`` robots; ConfigError (field ``--part``) for a malformed, empty or out-of-range part."""
    if not specs:
        return None
    core = False
    robots: list[int] = []
    for spec in specs:
        text = str(spec)
        if not text.strip():
            raise ConfigError("--part", text, "a part cannot be empty; " + _FORM, "launch")
        for item in text.split("+"):
            name, eq, value = item.strip().partition("=")
            name = name.strip()
            if name == "core" and not eq:
                if core:
                    raise ConfigError("--part", text, "names core twice", "launch")
                core = True
            elif name == "robots" and eq:
                for r in _robot_list(value, text, m):
                    if r in robots:
                        raise ConfigError("--part", text, f"names robot {r} twice", "launch")
                    robots.append(r)
            elif name in ITEMS:
                need = "takes no value" if name == "core" else "needs a list: robots=1,3-4"
                raise ConfigError("--part", text, f"{name} {need}; " + _FORM, "launch")
            else:
                raise ConfigError("--part", text, _FORM, "launch", suggest(name, ITEMS))
    return Part(core, tuple(sorted(robots)))


def _robot_list(value: str, spec: str, m: int) -> list[int]:
    if not value.strip():
        raise ConfigError(
            "--part", spec, f"robots= names no robot; give robot numbers 1..{m}, e.g. robots=1,3-4", "launch"
        )
    out = []
    for piece in value.split(","):
        match = _RANGE.match(piece)
        if match is None:
            raise ConfigError(
                "--part",
                spec,
                f"{quote(piece.strip()) if piece.strip() else 'an empty entry'} is not a robot number or range A-B; "
                f"robots are 1..{m}",
                "launch",
            )
        a = int(match.group(1))
        b = int(match.group(2)) if match.group(2) is not None else a
        if b < a:
            raise ConfigError("--part", spec, f"range {a}-{b} runs backwards; write {b}-{a}", "launch")
        for r in (a, b):
            if not 1 <= r <= m:
                raise ConfigError(
                    "--part", spec, f"robot {r} is not in the scenario, whose robots are 1..{m}", "launch"
                )
        out.extend(range(a, b + 1))
    return out


def _robot_of(name: str) -> int | None:
    """The robot number of a robot's node name (``robot_3``, ``plant_3``), else None."""
    head, _, tail = name.rpartition("_")
    return int(tail) if head in ("robot", "plant") and tail.isdigit() else None


def _ranges(robots) -> str:
    """``1, 3-4`` for (1, 3, 4)."""
    out, run = [], []
    for r in robots:
        if run and r == run[-1] + 1:
            run.append(r)
            continue
        if run:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [r]
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ", ".join(out)


#: the nodes' default bound of their clock offset from the supervisor's (s; nodes.clocksync's, a test checks)
MAX_CLOCK_OFFSET_S = 0.005
#: the default start-up timeout of a launch over several machines (launchers started by hand, one after the other)
MULTI_HOST_STARTUP_S = 300.0


def add_multi_host_arguments(p) -> None:
    """``launch``'s options for a graph over several machines (docs/multi-host.md)."""
    from .common import number_type

    p.add_argument(
        "--part",
        action="append",
        default=None,
        metavar="PART",
        help="start only this share of the graph (may be repeated): core (supervisor and relay), "
        "robots=LIST (e.g. robots=1,3-4), or both joined by '+' (core+robots=1-2); the other machines "
        "start the rest (default: the whole graph)",
    )
    p.add_argument(
        "--peers",
        default=None,
        metavar="ADDR[,ADDR...]",
        help="discovery across machines by explicit peers (unicast UDP, no multicast, no shared memory): the "
        "IPv4 addresses of every machine of the graph, the same list on each (needs --domain-id)",
    )
    p.add_argument(
        "--discovery-server",
        default=None,
        metavar="ADDR[:PORT]",
        help="discovery across machines through a Fast DDS discovery server at ADDR:PORT (default port 11811), "
        "started by the launcher of the machine whose address ADDR is (needs --domain-id)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --peers or --discovery-server: this machine's address for the graph (default: the one of "
        "those addresses that belongs to this machine)",
    )
    p.add_argument(
        "--max-clock-offset",
        type=number_type("a finite number of seconds >= 0"),
        default=MAX_CLOCK_OFFSET_S,
        metavar="S",
        help="real time: a node whose clock is further than S seconds from the supervisor's refuses to start "
        f"(default {MAX_CLOCK_OFFSET_S:g}; 0: measure and report only)",
    )


def compose_part(compose, cmds: dict, m: int, k: int, part: Part | None, net: dict | None = None) -> list:
    """``compose(cmds, m, k)`` (the processes of the whole graph: ``(name, argv, members)``) cut to ``part``'s
    nodes (None: all), with the discovery server first if this machine hosts it (``net``, network_plan's)."""
    if part is None:
        procs = compose(cmds, m, k)
    else:
        keep = set(part.node_names(cmds))
        own = {n: a for n, a in cmds.items() if n in keep or n in (SUPERVISOR_NODE, RELAY_NODE)}
        procs = [(n, argv, members) for n, argv, members in compose(own, m, k) if members or n in keep]
    return part_processes(procs, net)


#: the process name and module of the graph's Fast DDS discovery server (on the machine whose address it has)
DISCOVERY_SERVER, DISCOVERY_MODULE = "discovery_server", "mixed_coord.nodes.discovery_server"


def part_processes(procs: list, net: dict | None) -> list:
    """``procs`` (``(name, argv, members)``), with the discovery server first if this machine hosts it."""
    import sys

    if net is not None and net.get("server_profile"):
        return [(DISCOVERY_SERVER, [sys.executable, "-m", DISCOVERY_MODULE, net["server_profile"]], []), *procs]
    return procs


def network_env(env: dict, out, net: dict | None, nodes: int) -> dict | None:
    """Several machines (``net``, :func:`~.dds.network_plan`'s): the multi-host Fast DDS profile into ``env``
    (:func:`~.dds.add_network_profile`, after which the localhost profile is not written); None: nothing."""
    return None if net is None else add_network_profile(env, out, net, nodes)


def still_running(nodes):
    """What the launcher waits on: the supervisor, or (a part without the core) any of the part's own nodes
    (the discovery server aside), until it has reported its exit status (the supervisor has closed the bag and
    written the status by then). A process whose nodes have all reported is tearing down: the launcher's end
    grace and stop bound that, so a DDS teardown that hangs cannot hold the launch for ever."""
    sup = next((n for n in nodes if n.name == SUPERVISOR_NODE), None)
    waited = [sup] if sup is not None else [n for n in nodes if n.name != DISCOVERY_SERVER]
    return lambda: any(n.running() and any(n.node_status(x) is None for x in n.node_names) for n in waited)


def last_error(log_path) -> str:
    """The last line of a node's log that says why it failed (an error or a refusal), or ''."""
    try:
        lines = open(log_path, encoding="utf-8", errors="replace").read().splitlines()
    except OSError:
        return ""
    for line in reversed(lines):
        if "ERROR" in line or line.startswith("error:") or "refusing" in line:
            return line.strip()
    return ""


def finish_part(part: Part, out, nodes, wall: float, as_json: bool) -> int:
    """The end of a launch of a part without the supervisor: ``part.json`` (each node's exit status and
    counters, the failures with the line that says why), one line on stderr; 0 if every node exited 0,
    else 1. The bag, the metrics and the verdict are the core's launcher's."""
    import json
    import sys

    from ..core.io import atomic_write_text, jsonable

    doc = {"part": part.describe(), "wall_s": wall, "nodes": {}, "failed": {}}
    for n in (n for n in nodes if n.name != DISCOVERY_SERVER):
        for name in n.node_names:
            status = n.node_status(name)
            doc["nodes"][name] = {"pid": n.pid, "returncode": status, "stats": n.stats(name), "process": n.name}
            if status not in (0, None) or n.returncode not in (0, None):
                doc["failed"][name] = {"returncode": status, "why": last_error(n.log_path)}
    doc["status"] = "failed" if doc["failed"] else "completed"
    atomic_write_text(out / "part.json", json.dumps(jsonable(doc), indent=2) + "\n")
    if as_json:
        print(json.dumps(jsonable(doc), indent=2))
    why = "; ".join(f"{name} exited with status {f['returncode']}: {f['why']}" for name, f in doc["failed"].items())
    print(
        f"part {part.describe()}: {doc['status']}" + (f"; {why}" if why else "") + f"; wrote {out}/part.json",
        file=sys.stderr,
    )
    return 1 if doc["failed"] else 0
