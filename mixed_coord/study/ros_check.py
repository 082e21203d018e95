"""``study --ros``: grid points through the full ROS 2 graph (lock-step), compared with the in-process run.

Each chosen grid point is written as a scenario file and launched with
``mixed-coord launch FILE --mode lockstep --out DIR`` in a child process (its
own private ROS domain, localhost discovery); its bag and Result stay in
``<study folder>/ros/run_<n>/``. The largest difference from the in-process
reference engine over every state, error and P_T^form is recorded.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..core.errors import ConfigError
from ..core.io import atomic_write_text
from ..core.metrics import p_form


def pick(n_runs: int, k: int | None) -> list[int]:
    """K grid points spread evenly over the grid (all if K is None or >= n)."""
    if k is None or k >= n_runs:
        return list(range(n_runs))
    return sorted({int(round(x)) for x in np.linspace(0, n_runs - 1, k)})


def state_difference(a, b) -> float:
    """Largest |difference| of positions, headings (mod 2π) and errors of two Results (inf if shapes differ)."""
    if a.q.shape != b.q.shape:
        return float("inf")
    dq = np.abs(a.q[..., :2] - b.q[..., :2]).max()
    dth = np.abs(np.angle(np.exp(1j * (a.q[..., 2] - b.q[..., 2])))).max()
    de = np.abs(a.e[..., :2] - b.e[..., :2]).max()
    deth = np.abs(np.angle(np.exp(1j * (a.e[..., 2] - b.e[..., 2])))).max()
    return float(max(dq, dth, de, deth))


def ros_check(
    study, out: Path, rows: list[dict], sample: int | None, progress: bool = True, timeout_s: float = 900.0
) -> list[dict]:
    from ..sim.engine import simulate
    from ..sim.result import Result
    from .runner import Progress

    chosen = pick(len(study.runs), sample)
    bar = Progress("ros check", len(chosen), 0, progress)
    checks = []
    for idx in chosen:
        run = study.runs[idx]
        sc = study.scenarios[idx]
        d = Path(out) / "ros" / f"run_{idx}"
        d.mkdir(parents=True, exist_ok=True)
        f = d / "scenario_in.yaml"
        atomic_write_text(f, sc.to_yaml())
        cmd = [sys.executable, "-m", "mixed_coord.cli", "launch", str(f), "--mode", "lockstep", "--out", str(d)]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        if p.returncode != 0 or not (d / "result.npz").is_file():
            tail = (p.stderr or p.stdout).strip().splitlines()[-3:]
            raise ConfigError(
                "--ros", f"run {idx}", f"the ROS 2 graph run failed (exit {p.returncode}): " + " | ".join(tail)
            )
        ros = Result.load(d / "result.npz")
        ref = simulate(sc)
        p_in, p_ros = p_form(ref.q, ref.q_ref, sc.metric_pairs), p_form(ros.q, ros.q_ref, sc.metric_pairs)
        diff = max(state_difference(ref, ros), abs(p_in - p_ros))
        bag = next((str(x.relative_to(out)) for x in sorted(d.iterdir()) if (x / "metadata.yaml").is_file()), "")
        checks.append(
            {
                "run": idx,
                **{k: run.columns.get(k) for k in ("formation", "types", "topology", "tau")},
                "p_in_process": p_in,
                "p_ros": p_ros,
                "max_abs_diff": diff,
                "bag": bag,
            }
        )
        bar.update(1)
    atomic_write_text(Path(out) / "ros_check.json", json.dumps(checks, indent=2) + "\n")
    return checks
