"""``mixed-coord study NAME|FILE``: run a sweep (resumable), and for the paper study its report."""

from __future__ import annotations

from pathlib import Path

from ..core.errors import ConfigError
from .common import number_type


def add_arguments(p) -> None:
    p.add_argument("study", help="built-in study name (paper, beyond) or a study YAML file")
    p.add_argument("--out", type=Path, help="output folder (default: study-<name>/); rerunning resumes it")
    p.add_argument("--jobs", type=_positive_int, default=1, help="local worker processes (default 1)")
    p.add_argument(
        "--cluster",
        metavar="ADDRESS",
        default=None,
        help="run the batches (and the beyond report's delay margins) on a Dask cluster: "
        "tcp://scheduler:8786, or local:N to start N local worker processes (needs the 'cluster' "
        "extra); results are those of a local run, bit for bit",
    )
    p.add_argument(
        "--batch-size",
        type=_positive_int,
        default=None,
        help="runs advanced together by the batched engine and recorded together (default 49)",
    )
    p.add_argument(
        "--engine",
        choices=("batched", "numba", "reference"),
        default="batched",
        help="batched (numpy, default), numba (the optional compiled kernel: pip install "
        "'mixed_coord[fast]'), or reference (the readable oracle loop)",
    )
    p.add_argument(
        "--ros",
        action="store_true",
        help="also run grid points through the ROS 2 graph (lock-step) "
        "and record the largest difference from the in-process run",
    )
    p.add_argument(
        "--ros-sample",
        type=_positive_int,
        metavar="K",
        help="with --ros: only K grid points, spread evenly over the grid (default: all)",
    )
    p.add_argument("--no-report", action="store_true", help="skip figures and REPORT.md")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


_positive_int = number_type("an integer >= 1", minimum=1, integer=True)


def run(args) -> int:
    from ..study.runner import run_study
    from ..study.spec import load_study

    if args.engine == "numba":
        from ..sim.kernel import available

        if not available():
            raise ConfigError(
                "--engine",
                "numba",
                "needs the optional 'fast' extra (pip install 'mixed_coord[fast]'); use --engine batched",
                "--engine",
            )
    if args.cluster:
        from ..study.pool import check_cluster

        check_cluster(args.cluster)
    study = load_study(args.study)
    out = args.out or Path(f"study-{study.name}")
    rows = run_study(
        study,
        out,
        jobs=args.jobs,
        batch_size=args.batch_size,
        engine=args.engine,
        progress=not args.quiet,
        cluster=args.cluster,
    )
    ros_checks = None
    if args.ros:
        from ..study.ros_check import ros_check

        ros_checks = ros_check(study, out, rows, args.ros_sample, progress=not args.quiet)
    failed = [r for r in rows if r["metrics"].get("status") != "completed"]
    print(f"{len(rows)} runs in {out}/results.csv" + (f" ({len(failed)} diverged)" if failed else ""))
    if study.report == "paper" and not args.no_report:
        from ..study.paper import claims_table, write_paper_report

        rep = write_paper_report(study, out, rows, ros_checks)
        print(f"figures and REPORT.md in {out}/")
        print(claims_table(rep["claims"]))
    if study.report == "beyond" and not args.no_report:
        from ..study.beyond import claims_matrix, write_beyond_report

        rep = write_beyond_report(study, out, rows, jobs=args.jobs, cluster=args.cluster)
        print(f"figures, margins.json and REPORT.md in {out}/")
        print(claims_matrix(rep["claims"]))
    if ros_checks:
        worst = max(c["max_abs_diff"] for c in ros_checks)
        print(
            f"ROS 2 graph, {len(ros_checks)} grid points: largest difference from in-process {worst:.3g} "
            f"(details in {out}/ros_check.json, bags in {out}/ros/)"
        )
    return 0


__all__ = ["ConfigError"]
