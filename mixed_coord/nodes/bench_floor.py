"""The lock-step graph's message pattern with nodes that do nothing else: what DDS and rclpy alone cost.

``mixed-coord bench`` runs it beside the graph (docs/performance.md, Composition): a supervisor, a relay
and containers of K robots, each a process with one rclpy context, exchange per sample exactly the
messages of a lock-step sample of the graph, on the graph's topics, message types, QoS profiles and
localhost Fast DDS profile, with payloads of the graph's sizes (the paper scenario's bag: tracking error
88 bytes, neighbour errors 165, a sample record with one delivery 341, /clock 12, relay_done 52):

- the supervisor publishes ``/clock`` t_k;
- each container, on t_k, publishes every robot's ``tracking_error`` (read by the relay and the
  supervisor);
- the relay, once it has the m errors of k, publishes every robot's ``neighbour_errors`` and its
  ``lockstep/relay_done``;
- each container, on a robot's neighbour errors, publishes that robot's ``sample_records`` message;
- the supervisor, once it has the m records of k (waking on the records only, as the graph's does),
  publishes t_{k+1}.

Each process first waits until its writers and readers have matched all their peers and says READY; the
supervisor publishes t_0 when the driver has every READY (the graph's start-up checks). No node decodes,
checks, computes or records anything, and every loop is the leanest rclpy offers (one
wait set, raw takes). So the samples/s it reaches bound the graph's from above on the same machine: the
graph's nodes do all of this and their own work besides. Each process reports the messages it took and
its CPU time; the driver checks the counts (every message of every sample arrived) and reports samples/s
and the CPU per sample of each role.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

#: payload bytes per message (CDR with its header): the graph's, from the paper scenario's bag
SIZES = {"clock": 12, "tracking_error": 88, "neighbour_errors": 165, "record": 341, "done": 52}
_ROLES = ("supervisor", "relay", "container")


def _payload(kind: str, k: int) -> bytes:
    """A CDR-sized message of sample k: encapsulation header, k, zeros."""
    return b"\x00\x01\x00\x00" + int(k).to_bytes(4, "little") + bytes(SIZES[kind] - 8)


def _k(raw) -> int:
    return int.from_bytes(bytes(raw[4:8]), "little")


def _tally(counts: dict, key) -> int:
    """One more of ``key`` in ``counts``; how many now."""
    counts[key] = counts.get(key, 0) + 1
    return counts[key]


def _role(argv: list[str]) -> None:
    """One process of the pattern (``python -m mixed_coord.nodes.bench_floor ROLE [FIRST LAST]``); its counts and
    CPU time as one JSON line on stdout."""
    import rclpy
    from mixed_coord_msgs.msg import NeighbourErrors, SampleRecord, StepDone, TrackingError
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rosgraph_msgs.msg import Clock

    from ..core.topics import CLOCK_TOPIC, RELAY_DONE_TOPIC, SAMPLE_RECORD_TOPIC, robot_topic
    from .base import process_cpu_s
    from .qos import DATA, DATA_DEPTH, HISTORY, history

    m, steps, containers = (int(os.environ[f"MIXED_COORD_FLOOR_{v}"]) for v in ("M", "STEPS", "CONTAINERS"))
    timeout_s = float(os.environ.get("MIXED_COORD_FLOOR_TIMEOUT_S", "120"))
    role = argv[0]
    rclpy.init(args=[])
    node = rclpy.create_node(f"floor_{role}_{'_'.join(argv[1:])}" if argv[1:] else f"floor_{role}")
    subs, counts = [], {}
    state = {"done": False}

    matched = []  # (endpoint, how many it must have matched): this process's share of the graph's start-up checks

    def subscribe(msg_type, topic, callback, qos, wake=True, writers=1):
        sub = node.create_subscription(msg_type, topic, callback, qos, raw=True)
        subs.append((sub, wake))
        matched.append((f"{topic} (reader)", sub.get_publisher_count, writers))

    def publisher(msg_type, topic, qos, readers=1):
        pub = node.create_publisher(msg_type, topic, qos)
        matched.append((f"{topic} (writer)", pub.get_subscription_count, readers))
        return pub

    def count(name):
        _tally(counts, name)

    if role == "supervisor":
        clock = publisher(Clock, CLOCK_TOPIC, DATA, containers)
        records = {}

        def on_record(raw):
            count("record")
            _tally(records, _k(raw))

        subscribe(SampleRecord, SAMPLE_RECORD_TOPIC, on_record, history(DATA_DEPTH * m), writers=containers)
        for r in range(1, m + 1):
            subscribe(
                TrackingError, robot_topic(r, "tracking_error"), lambda raw: count("tracking_error"), HISTORY, False
            )
        subscribe(StepDone, RELAY_DONE_TOPIC, lambda raw: count("done"), DATA, False)
    elif role == "relay":
        pubs = [publisher(NeighbourErrors, robot_topic(r, "neighbour_errors"), DATA) for r in range(1, m + 1)]
        done = publisher(StepDone, RELAY_DONE_TOPIC, DATA)
        have = {}

        def on_error(raw):
            count("tracking_error")
            k = _k(raw)
            if _tally(have, k) == m:
                del have[k]
                msg = _payload("neighbour_errors", k)
                for pub in pubs:
                    pub.publish(msg)
                done.publish(_payload("done", k))
                state["done"] = k == steps

        for r in range(1, m + 1):
            subscribe(TrackingError, robot_topic(r, "tracking_error"), on_error, DATA)
    else:
        first, last = int(argv[1]), int(argv[2])
        errors = [  # read by the relay and the supervisor
            publisher(TrackingError, robot_topic(r, "tracking_error"), HISTORY, 2) for r in range(first, last + 1)
        ]
        record = publisher(SampleRecord, SAMPLE_RECORD_TOPIC, HISTORY)

        def on_clock(raw):
            count("clock")
            msg = _payload("tracking_error", _k(raw))
            for pub in errors:
                pub.publish(msg)

        def on_neighbours(raw):
            count("neighbour_errors")
            k = _k(raw)
            record.publish(_payload("record", k))
            state["done"] = k == steps and counts["neighbour_errors"] == (steps + 1) * (last - first + 1)

        subscribe(Clock, CLOCK_TOPIC, on_clock, DATA)
        for r in range(first, last + 1):
            subscribe(NeighbourErrors, robot_topic(r, "neighbour_errors"), on_neighbours, DATA)

    ws = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, node.context.handle)
    entries = [(sub.handle, sub, wake) for sub, wake in subs]

    def spin(timeout_ns: int) -> None:
        ws.clear_entities()
        for handle, _, wake in entries:
            if wake:
                ws.add_subscription(handle)
        ws.wait(timeout_ns)
        for handle, sub, _ in entries:  # woken: take everything that has arrived, as the graph's loop does
            with handle:
                while (taken := handle.take_message(sub.msg_type, True)) is not None:
                    sub.callback(taken[0])

    deadline = time.monotonic() + timeout_s
    out = {"role": role}
    # Start-up as the graph's: every endpoint of this process matched with all of its peers (writers and
    # readers both, since a reliable reader drops what a writer it has not matched yet sends), then READY on
    # stdout; the supervisor starts sample 0 when the driver, having every other process's READY, says GO.
    while (unmatched := [w for w, n_of, n in matched if n_of() < n]) and time.monotonic() < deadline:
        spin(50_000_000)
    if not unmatched:
        print("READY", flush=True)
        if role == "supervisor" and sys.stdin.readline().strip() != "GO":
            unmatched = ["the driver's GO (another process was not ready)"]
    if unmatched:
        out["unmatched"] = unmatched
    elif role == "supervisor":
        cpu0, t0 = process_cpu_s(), time.monotonic()
        for k in range(steps + 1):
            clock.publish(_payload("clock", k))
            while records.get(k, 0) < m and time.monotonic() < deadline:
                spin(100_000_000)
            if records.pop(k, 0) < m:
                break
        else:
            out["wall_s"] = time.monotonic() - t0
        out["cpu_s"] = process_cpu_s() - cpu0
        spin(200_000_000)  # the last relay_done and tracking errors
    else:
        cpu0 = None
        while not state["done"] and time.monotonic() < deadline:
            spin(100_000_000)
            if cpu0 is None:
                cpu0 = process_cpu_s()
        out["cpu_s"] = process_cpu_s() - (cpu0 or process_cpu_s())
    out["counts"] = counts
    print(json.dumps(out), flush=True)
    time.sleep(0.5)  # reliable writers' last messages
    # Exit without destroying the node: Fast DDS's writers, whose readers in the other processes of the
    # pattern may be gone already, can spin for minutes in their destruction (seen: 64 robots, a container
    # at 90 % CPU in destroy_node). Nothing is left behind: the transport is UDP only, no shared memory.
    sys.stdout.flush()
    os._exit(0)


class _Lines:
    """A child's stdout read by a thread: its lines, and ``ready`` set at its first line (READY, or its report
    if it did not match) or at its end."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self.thread.start()

    def _read(self, stream) -> None:
        try:
            for line in stream:
                self.lines.append(line.strip())
                self.ready.set()
        finally:
            stream.close()
            self.ready.set()


def expected_counts(m: int, first_last: tuple[int, int] | None, role: str, steps: int) -> dict:
    """The messages a role takes in a run of ``steps`` steps (samples 0..steps) of m robots."""
    n = steps + 1
    if role == "supervisor":
        return {"record": m * n, "tracking_error": m * n, "done": n}
    if role == "relay":
        return {"tracking_error": m * n}
    first, last = first_last
    return {"clock": n, "neighbour_errors": (last - first + 1) * n}


def floor_rate(
    m: int,
    robots_per_process: int,
    steps: int,
    timeout_s: float = 300.0,
    domain: int | None = None,
    late: tuple[str, float] | None = None,
) -> dict:
    """One run of the pattern for m robots, K to a process, in the environment a launch gives its nodes
    (:func:`~mixed_coord.commands.dds.graph_env`: ROS domain ``domain``, default the caller's or a free one;
    localhost-only discovery with the generated profile): samples/s, CPU per sample (ms) per role and in all,
    and whether every message of every sample arrived (``complete``). ``late`` = (role, seconds): that role's
    processes start that long after the others (the pattern starts when every endpoint is matched, whatever the
    order). RuntimeError if a process reports nothing or its endpoints did not match within ``timeout_s``."""
    from types import SimpleNamespace

    from ..commands.dds import add_discovery_profile, graph_env

    k = max(1, int(robots_per_process))
    groups = [(a, min(a + k - 1, m)) for a in range(1, m + 1, k)]
    with tempfile.TemporaryDirectory(prefix="mixed-coord-floor-") as tmp:
        env = graph_env(SimpleNamespace(domain_id=domain, discovery_range=None))  # a launch's environment
        env.update(
            MIXED_COORD_FLOOR_M=str(m),
            MIXED_COORD_FLOOR_STEPS=str(steps),
            MIXED_COORD_FLOOR_CONTAINERS=str(len(groups)),
            MIXED_COORD_FLOOR_TIMEOUT_S=str(timeout_s),
        )
        add_discovery_profile(env, Path(tmp), len(groups) + 2)
        roles = [["relay"], *(["container", str(a), str(b)] for a, b in groups), ["supervisor"]]
        procs, readers = [None] * len(roles), [None] * len(roles)

        def start(i: int) -> None:
            procs[i] = subprocess.Popen(
                [sys.executable, "-m", "mixed_coord.nodes.bench_floor", *roles[i]],
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                stdin=subprocess.PIPE if roles[i][0] == "supervisor" else subprocess.DEVNULL,
                text=True,
            )
            readers[i] = _Lines(procs[i].stdout)

        delayed = [i for i, argv in enumerate(roles) if late is not None and argv[0] == late[0]]
        try:
            for i in range(len(roles)):
                if i not in delayed:
                    start(i)
            if delayed:  # ``late``: that role's processes last, late[1] s after the others
                time.sleep(late[1])
            for i in delayed:
                start(i)
            end = time.monotonic() + timeout_s + 30
            go = all(r.ready.wait(max(0.0, end - time.monotonic())) and "READY" in r.lines for r in readers[:-1])
            sup = procs[-1]
            try:  # GO, or nothing: a supervisor whose stdin closes ends without a sample
                sup.stdin.write("GO\n" if go else "")
                sup.stdin.close()
            except OSError:  # it has ended already
                pass
            for p in procs:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            for r in readers:
                r.thread.join(timeout=5.0)
        finally:
            for p in procs:  # only the processes started here, by their handles
                if p is not None and p.poll() is None:
                    p.kill()
                    p.wait()
    docs = []
    for argv, r in zip(roles, readers):
        lines = [ln for ln in r.lines if ln.startswith("{")]
        if not lines:
            raise RuntimeError(f"floor benchmark: the {' '.join(argv)} process reported nothing")
        docs.append(json.loads(lines[-1]))
    unmatched = [f"{' '.join(a)}: {'; '.join(d['unmatched'])}" for a, d in zip(roles, docs) if "unmatched" in d]
    if unmatched:
        raise RuntimeError(f"floor benchmark: not matched after {timeout_s:g} s: {' | '.join(unmatched)}")
    complete = all(
        d["counts"] == expected_counts(m, (int(a[1]), int(a[2])) if a[0] == "container" else None, a[0], steps)
        for a, d in zip(roles, docs)
    )
    sup = docs[-1]
    n = steps + 1
    per_role = {
        "supervisor": sup["cpu_s"],
        "relay": docs[0]["cpu_s"],
        "containers": sum(d["cpu_s"] for d in docs[1:-1]),
    }
    return {
        "complete": complete and "wall_s" in sup,
        "samples_per_s": n / sup["wall_s"] if "wall_s" in sup else None,
        "cpu_ms_per_sample": {r: 1000 * v / n for r, v in per_role.items()},
        "cpu_ms_per_sample_all": 1000 * sum(per_role.values()) / n,
        "counts": [d["counts"] for d in docs],
    }


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] in _ROLES:
        _role(sys.argv[1:])
    else:
        print(
            "usage: python -m mixed_coord.nodes.bench_floor supervisor | relay | container FIRST LAST", file=sys.stderr
        )
        sys.exit(2)
