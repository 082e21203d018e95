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


def lockstep_rate(steps: int, timeout_s: float = 900.0, scenario: str = "paper") -> dict:
    """One lock-step launch of ``scenario`` with ``steps`` steps; its graph status plus ``launch_s``."""
    with tempfile.TemporaryDirectory(prefix="mixed-coord-bench-") as tmp:
        out = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "mixed_coord.cli", "launch", scenario, "--set", f"time.steps={steps}",
               "--set", "perturbations=[]", "--out", str(out)]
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


def ros_benchmarks(quick: bool, reps: int, log=print) -> list[dict]:
    """Lock-step samples/s of the 4-robot paper scenario (600 steps when ``quick``, else all 6000)."""
    steps = 600 if quick else 6000
    n = 1 if quick else max(1, reps)
    rates, walls, setups = [], [], []
    for r in range(n):
        try:
            g = lockstep_rate(steps)
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            log(f"ROS lock-step benchmark failed: {exc}")
            return [{"engine": "ros-lockstep", "error": str(exc)}]
        rates.append(g["samples_per_s"])
        walls.append(g["wall_s"])
        setups.append(g["launch_s"] - g["wall_s"])
        log(f"ros-lockstep paper {steps} steps: {g['samples_per_s']:.0f} samples/s ({r + 1}/{n})")
    rate = statistics.median(rates)
    return [{"engine": "ros-lockstep", "B": 1, "m": 4, "topology": "complete", "steps": steps,
             "samples_per_s": rate, "robot_steps_per_s": rate * 4, "median_s": statistics.median(walls),
             "seconds": walls, "setup_s": statistics.median(setups)}]
