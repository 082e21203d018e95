"""``mixed-coord bench [--quick] [--json FILE] [--peers] [--no-ros] [--processes N]``: speed, measured side by side."""

from __future__ import annotations

import json
from pathlib import Path

from .common import number_type

_positive_int = number_type("an integer >= 1", minimum=1, integer=True)


def add_arguments(p) -> None:
    p.add_argument("--quick", action="store_true", help="small sizes and 3 repetitions (a smoke run)")
    p.add_argument("--json", type=Path, help="also write every figure to this JSON file")
    p.add_argument(
        "--peers",
        action="store_true",
        help="also time IR-SIM on the same loop "
        "(bench/peers/run_irsim.sh: its own venv, installed from PyPI on first use)",
    )
    p.add_argument("--no-ros", action="store_true", help="skip the ROS 2 graph benchmarks")
    p.add_argument("--no-engines", action="store_true", help="skip the in-process engine benchmarks")
    p.add_argument(
        "--processes",
        type=_positive_int,
        metavar="N",
        default=1,
        help="time the engines in N fresh processes, one after the other, and report per case the median of "
        "their medians and their range (a process's memory layout can shift its speed; default 1: this process)",
    )
    p.add_argument(
        "--cluster",
        nargs="*",
        metavar="STUDY",
        default=None,
        help="also time these studies (default: paper and monte-carlo-20k) with --jobs 2 and with "
        "--cluster local:2, alternated, each run in a fresh process, and report the cluster's overhead "
        "(needs the 'cluster' extra; monte-carlo-20k is 20 000 runs)",
    )
    p.add_argument(
        "--cluster-reps",
        type=_positive_int,
        metavar="N",
        default=None,
        help="repetitions of each --cluster study and arm (default 3, 1 with --quick)",
    )


def run(args) -> int:
    from ..benchmarks import run_benchmarks
    from ..core.io import atomic_write_text

    studies = () if args.cluster is None else (args.cluster or ["paper", "monte-carlo-20k"])
    out = run_benchmarks(
        quick=args.quick,
        peers=args.peers,
        ros=not args.no_ros,
        engines=not args.no_engines,
        cluster_studies=studies,
        cluster_reps=args.cluster_reps,
        processes=args.processes,
    )
    if args.json:
        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
