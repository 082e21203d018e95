"""Speed of the ROS 2 graph for ``mixed-coord bench``: lock-step samples per second, start-up time and
real-time overruns, one process per robot and composed side by side (no rclpy here), and beside each
composed layout the same message pattern with nodes that do nothing else (:mod:`.bench_floor`).

Each repetition is one ``mixed-coord launch`` of the paper scenario scaled to m robots in a child
process (its own free ROS domain, localhost discovery) into a temporary folder; the rate is the
supervisor's: samples completed over the wall time from /clock t_0 to the last sample. ``start_s`` is the
time from the launch's start until the supervisor logs that every node is ready (lock-step), ``setup_s``
the rest of the launch's wall time (start-up, shutdown, the bag's conversion). The layouts compared
(``--robots-per-process`` 1 and the launch's default) alternate run by run, so a machine whose load
changes meanwhile affects both alike; every figure is the median of its runs, with the load average
seen at each run.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..core.topics import ROBOT_NODE_PREFIX
from .bench_floor import floor_rate

#: the supervisor's log line once every node is ready (lock-step)
_READY_TEXT = "are ready; running"


def fleet_overrides(m: int) -> list[str]:
    """``--set`` options scaling the paper scenario to m robots (a ring, a grid formation, no perturbation)."""
    if m == 4:
        return ["--set", "perturbations=[]"]
    offs = "[" + ", ".join("[0.1, -0.1]" if i % 2 else "[-0.1, 0.1]" for i in range(m)) + "]"
    return [
        "--types",
        "-".join("uo"[i % 2] for i in range(m)),
        "--topology",
        "ring",
        "--set",
        "reference.formation={kind: grid, spacing_m: 0.5}",
        "--set",
        f"robots.initial_offsets_m={offs}",
        "--set",
        "perturbations=[]",
    ]


def launch_graph(
    steps: int,
    m: int = 4,
    mode: str = "lockstep",
    timeout_s: float = 900.0,
    scenario: str = "paper",
    robots_per_process: int | None = None,
    extra=(),
) -> dict:
    """One launch of ``scenario`` scaled to m robots with ``steps`` steps (``robots_per_process``: launch's
    ``--robots-per-process``, None its default; ``extra``: more launch options); its summary's graph
    section, plus ``launch_s`` (the launch's whole wall time), ``start_s`` (lock-step: until every node was
    ready) and ``load`` (the 1-minute load average as it ended)."""
    with tempfile.TemporaryDirectory(prefix="mixed-coord-bench-") as tmp:
        out = Path(tmp) / "run"
        cmd = [
            sys.executable,
            "-m",
            "mixed_coord.cli",
            "launch",
            scenario,
            "--mode",
            mode,
            "--set",
            f"time.steps={steps}",
            *fleet_overrides(m),
            "--out",
            str(out),
            "--timeout",
            "60",
            *(["--robots-per-process", str(robots_per_process)] if robots_per_process else []),
            *extra,
        ]
        t0 = time.monotonic()
        start_s = None
        with open(Path(tmp) / "launch.log", "w+") as log:
            p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            sup = out / "logs" / "supervisor.log"
            try:
                while p.poll() is None:
                    if time.monotonic() - t0 > timeout_s:
                        p.kill()
                        p.wait()
                        raise subprocess.TimeoutExpired(cmd, timeout_s)
                    if start_s is None and mode == "lockstep" and _READY_TEXT in _read(sup):
                        start_s = time.monotonic() - t0
                    time.sleep(0.05)
            finally:
                if p.poll() is None:  # pragma: no cover - interrupted
                    p.kill()
                    p.wait()
            launch_s = time.monotonic() - t0
            log.seek(0)
            text = log.read()
        try:
            graph = json.loads((out / "summary.json").read_text())["graph"]
        except (OSError, ValueError, KeyError):
            tail = " | ".join(text.strip().splitlines()[-3:])
            raise RuntimeError(f"launch failed (exit {p.returncode}): {tail}") from None
    if p.returncode != 0:
        raise RuntimeError(f"launch failed (exit {p.returncode}): {graph.get('message')}")
    return {**graph, "launch_s": launch_s, "start_s": start_s, "load": os.getloadavg()[0]}


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


def lockstep_rate(steps: int, timeout_s: float = 900.0, scenario: str = "paper", m: int = 4) -> dict:
    """One lock-step launch; its graph status plus ``launch_s``."""
    return launch_graph(steps, m, "lockstep", timeout_s, scenario)


def overrun_rate(graph: dict, counter: str = "overruns") -> float:
    """Share of the robots' ticks that started more than Ts/2 late or were missed (real-time mode); with
    ``counter="late_commands"``, the share whose command came more than Ts/2 after the tick's deadline."""
    robots = [
        n["stats"]
        for name, n in graph.get("nodes", {}).items()
        if name.startswith(ROBOT_NODE_PREFIX) and n.get("stats")
    ]
    ticks = sum(max(int(st.get("samples", 0)), 1) for st in robots)
    return sum(int(st.get(counter, 0)) for st in robots) / ticks if ticks else float("nan")


def ros_benchmarks(quick: bool, reps: int, log=print) -> list[dict]:
    """The graph's figures (docs/performance.md): lock-step samples/s of 4 robots; of 16 robots with one
    process per robot and composed (launch's default), alternated; the start-up time and rate of 64 robots
    and whether 256 robots complete a 600-sample run (composed; more robots than launch starts one process
    each for); real-time overruns at Ts = 0.01 s of 16 and 32 robots, one process each and composed."""
    from ..commands.composition import default_robots_per_process
    from ..commands.launch import max_robots

    out = []
    separate_max = max_robots()
    lockstep = [(4, 600 if quick else 6000, 1 if quick else max(1, reps), (1,))]
    lockstep.append((16, 300 if quick else 600, 1 if quick else 3, (1, default_robots_per_process(16))))
    if not quick:
        lockstep += [(64, 300, 3, (default_robots_per_process(64),)), (256, 600, 1, (default_robots_per_process(256),))]
    for m, steps, n, layouts in lockstep:
        layouts = tuple(k for k in dict.fromkeys(layouts) if k > 1 or m <= separate_max)
        runs = {k: [] for k in layouts}
        floors = {k: [] for k in layouts if k > 1 or m <= 4}  # the pattern alone (bench_floor), same layout
        for r in range(n):
            for k in layouts:  # alternated: the machine's load changes affect every layout alike
                try:
                    g = launch_graph(steps, m=m, robots_per_process=k, timeout_s=1800.0)
                except (RuntimeError, subprocess.TimeoutExpired) as exc:
                    log(f"ROS lock-step benchmark (m={m}, K={k}) failed: {exc}")
                    runs[k].append({"error": str(exc)})
                else:
                    runs[k].append(g)
                    log(
                        f"ros-lockstep m={m} K={k} {steps} steps: {g['samples_per_s']:.0f} samples/s, ready after "
                        f"{g['start_s'] or float('nan'):.1f} s, load {g['load']:.2f} ({r + 1}/{n})"
                    )
                if k not in floors:
                    continue
                try:
                    f = floor_rate(m, k, steps)
                except (RuntimeError, subprocess.TimeoutExpired) as exc:
                    log(f"ROS floor benchmark (m={m}, K={k}) failed: {exc}")
                    floors[k].append({"error": str(exc)})
                    continue
                floors[k].append(f)
                log(
                    f"ros-floor m={m} K={k} {steps} steps: {f['samples_per_s'] or float('nan'):.0f} samples/s, "
                    f"{f['cpu_ms_per_sample_all']:.2f} ms CPU per sample, complete {f['complete']} ({r + 1}/{n})"
                )
        for k, fs in floors.items():
            out.append(_floor_entry(m, k, steps, fs))
        for k, gs in runs.items():
            e = _lockstep_entry(m, k, steps, gs)
            out.append(e)
            if "error" not in e:
                log(
                    f"ros-lockstep m={m} K={k}: median {e['samples_per_s']:.0f} samples/s, ready after median "
                    f"{e['start_s'] or float('nan'):.1f} s (max {e['start_max_s'] or float('nan'):.1f} s), "
                    f"{e['failed']} of {e['runs']} runs failed, load {e['load']}"
                )
    rt = [default_robots_per_process(m, mode="realtime") for m in (16, 32)]
    realtime = [(4, (1,)), (16, (1, rt[0])), (32, (1, rt[1]))]
    for m, layouts in realtime[: 2 if quick else 3]:
        steps = 300 if quick else 1000
        for k in dict.fromkeys(layouts):
            try:
                g = launch_graph(steps, m, "realtime", robots_per_process=k)
            except (RuntimeError, subprocess.TimeoutExpired) as exc:
                log(f"ROS real-time benchmark (m={m}, K={k}) failed: {exc}")
                out.append({"engine": "ros-realtime", "m": m, "robots_per_process": k, "error": str(exc)})
                continue
            rate, late = overrun_rate(g), overrun_rate(g, "late_commands")
            log(
                f"ros-realtime m={m} K={k} {steps} steps at Ts = 0.01 s: overruns {rate:.2%} of robot ticks, "
                f"commands later than Ts/2 {late:.2%}"
            )
            out.append(
                {
                    "engine": "ros-realtime",
                    "m": m,
                    "robots_per_process": k,
                    "steps": steps,
                    "ts_s": 0.01,
                    "overrun_rate": rate,
                    "late_command_rate": late,
                    "gaps": g.get("gaps"),
                    "launch_s": g["launch_s"],
                    "load": g["load"],
                }
            )
    return out


def _floor_entry(m: int, k: int, steps: int, runs: list) -> dict:
    """The median of the floor runs (:func:`~mixed_coord.nodes.bench_floor.floor_rate`) of one layout."""
    good = [f for f in runs if f.get("complete")]
    entry = {"engine": "ros-floor", "m": m, "robots_per_process": k, "steps": steps, "runs": len(runs)}
    if not good:
        return {**entry, "error": next((f["error"] for f in runs if "error" in f), "no run completed")}
    roles = good[0]["cpu_ms_per_sample"]
    return {
        **entry,
        "B": 1,
        "topology": "complete" if m == 4 else "ring",
        "samples_per_s": statistics.median(f["samples_per_s"] for f in good),
        "rates": [f["samples_per_s"] for f in good],
        "cpu_ms_per_sample": {r: statistics.median(f["cpu_ms_per_sample"][r] for f in good) for r in roles},
        "cpu_ms_per_sample_all": statistics.median(f["cpu_ms_per_sample_all"] for f in good),
        "failed": len(runs) - len(good),
    }


def _lockstep_entry(m: int, k: int, steps: int, runs: list) -> dict:
    good = [g for g in runs if "error" not in g]
    entry = {"engine": "ros-lockstep", "m": m, "robots_per_process": k, "steps": steps, "runs": len(runs)}
    if not good:
        return {**entry, "error": runs[-1]["error"] if runs else "not run"}
    rate = statistics.median(g["samples_per_s"] for g in good)
    starts = [g["start_s"] for g in good if g["start_s"] is not None]
    cpu = [c for c in map(graph_cpu_ms_per_sample, good) if c is not None]
    entry.update(
        B=1,
        topology="complete" if m == 4 else "ring",
        samples_per_s=rate,
        robot_steps_per_s=rate * m,
        median_s=statistics.median(g["wall_s"] for g in good),
        seconds=[g["wall_s"] for g in good],
        setup_s=statistics.median(g["launch_s"] - g["wall_s"] for g in good),
        start_s=statistics.median(starts) if starts else None,
        start_max_s=max(starts) if starts else None,
        failed=len(runs) - len(good),
        load=[g["load"] for g in runs if "load" in g],
    )
    if cpu:
        entry["cpu_ms_per_sample_all"] = statistics.median(cpu)
    return entry


def graph_cpu_ms_per_sample(graph: dict) -> float | None:
    """The CPU (ms) that all the graph's processes used per sample while it ran: each process's ``cpu_run_s``
    once (a container's nodes report their process's), over the samples; None without counters."""
    per_pid = {}
    for node in graph.get("nodes", {}).values():
        stats = node.get("stats") or {}
        if "cpu_run_s" in stats:
            per_pid[node.get("pid")] = stats["cpu_run_s"]
    samples = graph.get("samples") or 0
    return 1000.0 * sum(per_pid.values()) / samples if per_pid and samples else None
