"""Speed of the ROS 2 graph for ``mixed-coord bench``: lock-step samples per second (no rclpy here).

Each repetition is one ``mixed-coord launch`` of the paper scenario in a
child process (its own free ROS domain, localhost discovery) into a
temporary folder; the rate is the supervisor's: samples completed over the
wall time from /clock t_0 to the last sample (start-up and shutdown are
reported apart as ``setup_s``, the rest of the launch's wall time).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..core.topics import ROBOT_NODE_PREFIX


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
    steps: int, m: int = 4, mode: str = "lockstep", timeout_s: float = 900.0, scenario: str = "paper"
) -> dict:
    """One launch of ``scenario`` scaled to m robots with ``steps`` steps; its summary's graph section,
    plus ``launch_s`` (the launch's whole wall time)."""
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
        ]
        t0 = time.monotonic()
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        launch_s = time.monotonic() - t0
        try:
            graph = json.loads((out / "summary.json").read_text())["graph"]
        except (OSError, ValueError, KeyError):
            tail = " | ".join((p.stderr or p.stdout).strip().splitlines()[-3:])
            raise RuntimeError(f"launch failed (exit {p.returncode}): {tail}") from None
    if p.returncode != 0:
        raise RuntimeError(f"launch failed (exit {p.returncode}): {graph.get('message')}")
    return {**graph, "launch_s": launch_s}


def lockstep_rate(steps: int, timeout_s: float = 900.0, scenario: str = "paper", m: int = 4) -> dict:
    """One lock-step launch; its graph status plus ``launch_s``."""
    return launch_graph(steps, m, "lockstep", timeout_s, scenario)


def overrun_rate(graph: dict) -> float:
    """Share of the robots' ticks that started more than Ts/2 late or were missed (real-time mode)."""
    robots = [
        n["stats"]
        for name, n in graph.get("nodes", {}).items()
        if name.startswith(ROBOT_NODE_PREFIX) and n.get("stats")
    ]
    ticks = sum(max(int(st.get("samples", 0)), 1) for st in robots)
    return sum(int(st.get("overruns", 0)) for st in robots) / ticks if ticks else float("nan")


def ros_benchmarks(quick: bool, reps: int, log=print) -> list[dict]:
    """Lock-step samples/s for 4, 16 and 64 robots (or the largest graph launch starts on this machine, if
    smaller: 32 on 2 cores); real-time overrun rates at Ts = 0.01 s for 4 and 16."""
    from ..commands.launch import max_robots

    out = []
    plan = [
        (4, 600 if quick else 6000, 1 if quick else max(1, reps)),
        (16, 300, 1 if quick else 3),
        (min(64, max_robots()), 100, 1),
    ]
    if quick:
        plan = plan[:2]
    for m, steps, n in plan:
        rates, walls, setups = [], [], []
        for r in range(n):
            try:
                g = lockstep_rate(steps, m=m)
            except (RuntimeError, subprocess.TimeoutExpired) as exc:
                log(f"ROS lock-step benchmark (m={m}) failed: {exc}")
                out.append({"engine": "ros-lockstep", "m": m, "error": str(exc)})
                break
            rates.append(g["samples_per_s"])
            walls.append(g["wall_s"])
            setups.append(g["launch_s"] - g["wall_s"])
            log(f"ros-lockstep m={m} {steps} steps: {g['samples_per_s']:.0f} samples/s ({r + 1}/{n})")
        if rates:
            rate = statistics.median(rates)
            out.append(
                {
                    "engine": "ros-lockstep",
                    "B": 1,
                    "m": m,
                    "topology": "complete" if m == 4 else "ring",
                    "steps": steps,
                    "samples_per_s": rate,
                    "robot_steps_per_s": rate * m,
                    "median_s": statistics.median(walls),
                    "seconds": walls,
                    "setup_s": statistics.median(setups),
                }
            )
    for m in (4, 16):
        steps = 300 if quick else 1000
        try:
            g = launch_graph(steps, m, "realtime")
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            log(f"ROS real-time benchmark (m={m}) failed: {exc}")
            out.append({"engine": "ros-realtime", "m": m, "error": str(exc)})
            continue
        rate = overrun_rate(g)
        log(f"ros-realtime m={m} {steps} steps at Ts = 0.01 s: overruns {rate:.2%} of robot ticks")
        out.append(
            {
                "engine": "ros-realtime",
                "m": m,
                "steps": steps,
                "ts_s": 0.01,
                "overrun_rate": rate,
                "gaps": g.get("gaps"),
                "launch_s": g["launch_s"],
            }
        )
    return out
