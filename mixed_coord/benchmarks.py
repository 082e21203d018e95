"""Benchmarks behind ``mixed-coord bench``: medians of repeated, side-by-side measurements.

Speed is measured here, never in tests. Every figure is a median of at least
``reps`` repetitions; compile and start-up times are reported separately;
ratios are taken between figures measured in the same run.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _timed(fn, reps: int) -> list[float]:
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def fleet_scenario(m: int, topology: str, steps: int, pairs: str = "all"):
    """The paper scenario scaled to m robots (types alternate u, o; a grid formation)."""
    from .core.scenario import load_scenario

    types = "-".join("uo"[i % 2] for i in range(m))
    over = {
        "robots.types": types,
        "communication.topology": topology,
        "time.steps": steps,
        "reference.formation": {"kind": "grid", "spacing_m": 0.5} if m != 4 else {"kind": "triangle"},
        "robots.initial_offsets_m": [[0.1 * ((-1) ** i), -0.1 * ((-1) ** (i // 2))] for i in range(m)],
        "perturbations": [
            {
                "kind": "drive-away",
                "robot": 2,
                "start_step": steps // 4,
                "stop_step": steps // 4 + steps // 30 + 1,
                "twist": [0.5, 0.0, 0.0],
            }
        ],
    }
    if pairs != "all":
        over["metrics.formation_pairs"] = pairs
    return load_scenario("paper", over)


def bench_reference(reps: int, steps: int) -> dict:
    from .sim.engine import simulate

    sc = fleet_scenario(4, "complete", steps)
    times = _timed(lambda: simulate(sc), reps)
    med = statistics.median(times)
    return {
        "engine": "reference",
        "B": 1,
        "m": 4,
        "topology": "complete",
        "steps": steps,
        "seconds": times,
        "median_s": med,
        "robot_steps_per_s": 4 * steps / med,
    }


def bench_batched(
    B: int, m: int, topology: str, steps: int, reps: int, kernel: str = "numpy", pairs: str = "all"
) -> dict:
    from .sim.batched import simulate_batch

    sc = fleet_scenario(m, topology, steps, pairs)
    scs = [sc] * B
    setup = time.perf_counter()
    if kernel == "numba":
        simulate_batch(scs[:1], kernel="numba")  # compile (or load from the cache)
    setup = time.perf_counter() - setup
    times = _timed(lambda: simulate_batch(scs, kernel=kernel), reps)
    med = statistics.median(times)
    return {
        "engine": f"batched-{kernel}",
        "B": B,
        "m": m,
        "topology": topology,
        "pairs": pairs,
        "steps": steps,
        "setup_s": setup,
        "seconds": times,
        "median_s": med,
        "robot_steps_per_s": B * m * steps / med,
    }


def bench_paper_study(reps: int, kernel: str = "numpy") -> dict:
    from .sim.batched import simulate_batch
    from .study.spec import load_study

    t0 = time.perf_counter()
    study = load_study("paper")
    load = time.perf_counter() - t0
    scs = list(study.scenarios)
    if kernel == "numba":
        simulate_batch(scs[:1], kernel="numba")
    times = _timed(lambda: simulate_batch(scs, kernel=kernel), reps)
    med = statistics.median(times)
    return {
        "engine": f"batched-{kernel}",
        "what": "paper study, 196 runs x 6000 steps, metrics only",
        "load_and_validate_s": load,
        "seconds": times,
        "median_s": med,
        "robot_steps_per_s": 196 * 4 * 6000 / med,
    }


def peer_irsim(steps: int, reps: int) -> dict | None:
    """Run bench/peers/run_irsim.sh (its own venv with IR-SIM) if the script is there."""
    script = Path(__file__).resolve().parents[1] / "bench" / "peers" / "run_irsim.sh"
    if not script.is_file():
        return None
    p = subprocess.run(
        ["bash", str(script), "--steps", str(steps), "--reps", str(reps)], capture_output=True, text=True, timeout=1800
    )
    if p.returncode != 0:
        return {"tool": "ir-sim", "error": (p.stderr or p.stdout).strip().splitlines()[-1:]}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    return json.loads(lines[-1]) if lines else {"tool": "ir-sim", "error": "no JSON output"}


def machine() -> dict:
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "processor": platform.processor() or platform.machine(),
    }


def engine_benchmarks(quick: bool = False, on_result=None) -> list[dict]:
    """The in-process engines' figures: the reference engine, the batched engine (numpy, and numba where it is
    installed) over the sizes below, and the paper study; ``on_result`` is called with each as it is taken."""
    from .sim.kernel import available as numba_available

    reps = 3 if quick else 5
    steps = 300 if quick else 1000
    out: list[dict] = []

    def put(r):
        out.append(r)
        if on_result is not None:
            on_result(r)

    put(bench_reference(reps, steps))
    kernels = ["numpy"] + (["numba"] if numba_available() else [])
    sizes = [
        (1, 4, "complete"),
        (196, 4, "complete"),
        (10000, 4, "complete"),
        (1, 64, "ring"),
        (196, 64, "ring"),
        (1, 64, "complete"),
        (1, 1024, "ring"),
        (1, 1024, "complete"),
    ]
    if quick:
        sizes = [(1, 4, "complete"), (196, 4, "complete"), (1, 64, "ring"), (1, 1024, "ring")]
    for kernel in kernels:
        for B, m, topo in sizes:
            n = steps if B * m <= 4096 else max(50, steps // 10)
            # P_T^form over all m(m-1)/2 pairs is O(m^2) by definition; large fleets use the graph's edges.
            if m < 1024:
                put(bench_batched(B, m, topo, n, reps, kernel))
            if m >= 64 and topo == "ring":
                put(bench_batched(B, m, topo, n, reps, kernel, pairs="edges"))
            elif m >= 1024:
                put(bench_batched(B, m, topo, n, reps, kernel, pairs="edges"))
        put(bench_paper_study(reps if not quick else 1, kernel))
    return out


def case_key(r: dict) -> tuple:
    """What names a benchmark case: its engine and size (the paper study by ``what``)."""
    return (r["engine"], r.get("B"), r.get("m"), r.get("topology"), r.get("pairs"), r.get("what"))


def merge_processes(runs: list[list[dict]]) -> list[dict]:
    """One entry per case from the same cases timed in several processes: ``median_s`` the median of the
    processes' medians, ``process_medians_s`` each process's, ``seconds`` every repetition. On a VM a process's
    memory layout can shift its speed by up to a factor of two while repetitions inside it agree, so a
    comparison of two trees wants the median over processes, not over one process's repetitions."""
    merged: dict = {}
    for run in runs:
        for r in run:
            merged.setdefault(case_key(r), []).append(r)
    out = []
    for rs in merged.values():
        meds = [r["median_s"] for r in rs]
        med = statistics.median(meds)
        e = dict(rs[0])
        e.update(
            seconds=[t for r in rs for t in r["seconds"]],
            process_medians_s=meds,
            median_s=med,
            robot_steps_per_s=rs[0]["robot_steps_per_s"] * rs[0]["median_s"] / med,
        )
        out.append(e)
    return out


def run_benchmarks(
    quick: bool = False,
    peers: bool = False,
    ros: bool = True,
    log=print,
    engines: bool = True,
    cluster_studies=(),
    cluster_reps: int | None = None,
    processes: int = 1,
) -> dict:
    """All measurements; ``quick`` shrinks sizes and repetitions (for a smoke run); ``processes`` > 1 times the
    engines in that many fresh processes, one after the other (:func:`merge_processes`)."""
    reps = 3 if quick else 5
    out: dict = {"machine": machine(), "reps": reps, "processes": processes, "results": []}

    def add(r):
        out["results"].append(r)
        log(_line(r))

    if engines and processes > 1:
        runs = []
        for n in range(processes):
            runs.append(_in_child("engines", int(quick)))
            log(f"engines: process {n + 1} of {processes} done")
        for r in merge_processes(runs):
            add(r)
    elif engines:
        engine_benchmarks(quick, add)
    if peers:
        r = peer_irsim(6000 if not quick else 600, reps)
        if r:
            r["engine"] = "peer:ir-sim"
            add(r)
    if ros:
        try:
            from .nodes.bench import ros_benchmarks
        except ImportError as exc:  # the ROS graph is optional for the in-process figures
            log(f"ROS benchmarks skipped: {exc}")
        else:
            for r in ros_benchmarks(quick, reps, log):
                add(r)
    for spec in cluster_studies:
        add(bench_cluster(spec, cluster_reps or (1 if quick else 3), log=log))
    out["ratios"] = ratios(out["results"])
    for k, v in out["ratios"].items():
        log(f"ratio {k}: {v:.3g}")
    return out


def bench_cluster(study_spec: str, reps: int, workers: int = 2, log=print) -> dict:
    """A study's wall time with ``--jobs workers`` and with ``--cluster local:workers``, alternated run by run, each
    run in a fresh process as a ``mixed-coord study`` command is (the study loaded and validated there first,
    untimed, the same for both; the local cluster started and closed inside the timed part); medians, their ratio,
    the CPU seconds of all the run's processes (a figure other load on the machine stretches far less than wall
    time) and the 1-minute load average at the start of every run. Then, apart, the local cluster's start-up and
    shut-down alone in fresh processes (part of every cluster run: what a sweep pays before its first batch)."""
    import shutil
    import tempfile

    from .study.spec import load_study

    study = load_study(study_spec)
    times: dict = {"jobs": [], "cluster": []}
    cpu: dict = {"jobs": [], "cluster": []}
    loads: list[float] = []
    tmp = Path(tempfile.mkdtemp(prefix="mixed-coord-bench-"))
    try:
        for n in range(reps):
            for how in ("jobs", "cluster"):
                out = tmp / f"{how}-{n}"
                loads.append(os.getloadavg()[0])
                res = _in_child("study", study_spec, str(out), how, workers)
                times[how].append(res["seconds"])
                cpu[how].append(res["cpu_s"])
                log(f"  {study.name} {how}: {times[how][-1]:.1f} s, {cpu[how][-1]:.1f} CPU s (load {loads[-1]:.2f})")
                shutil.rmtree(out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    start = [_in_child("start", workers) for _ in range(reps)]
    mj, mc = statistics.median(times["jobs"]), statistics.median(times["cluster"])
    return {
        "engine": "study-cluster",
        "study": study.name,
        "runs": len(study.runs),
        "workers": workers,
        "jobs_s": times["jobs"],
        "cluster_s": times["cluster"],
        "median_jobs_s": mj,
        "median_cluster_s": mc,
        "cluster_overhead": mc / mj - 1.0,
        "jobs_cpu_s": cpu["jobs"],
        "cluster_cpu_s": cpu["cluster"],
        "cluster_cpu_overhead": statistics.median(cpu["cluster"]) / statistics.median(cpu["jobs"]) - 1.0,
        "load_average": loads,
        "cluster_start_s": statistics.median(r["start_s"] for r in start),
        "cluster_close_s": statistics.median(r["close_s"] for r in start),
        "cluster_start_close_cpu_s": statistics.median(r["cpu_s"] for r in start),
    }


def _in_child(*args) -> dict:
    """:func:`_child` in a fresh interpreter: its one JSON line."""
    code = "import sys; from mixed_coord.benchmarks import _child; _child(sys.argv[1:])"
    p = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"benchmark child {args} failed: {(p.stderr or p.stdout).strip()[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def _child(argv: list[str]) -> None:
    """``engines QUICK``: :func:`engine_benchmarks`, its list as one JSON line. ``study SPEC OUT jobs|cluster N``:
    load SPEC, then time ``run_study`` into OUT; ``start N``: time opening a local cluster of N workers, and closing
    it. Prints one JSON line, with the CPU seconds of every process of the timed part."""
    if argv[0] == "engines":
        print(json.dumps(engine_benchmarks(quick=bool(int(argv[1])))))
        return
    from .study.pool import open_pool

    cpu0 = _cpu_s()
    if argv[0] == "study":
        from .study.runner import run_study
        from .study.spec import load_study

        spec, out, how, n = argv[1], Path(argv[2]), argv[3], int(argv[4])
        study = load_study(spec)
        cpu0, t0 = _cpu_s(), time.perf_counter()
        if how == "jobs":
            run_study(study, out, jobs=n, progress=False)
        else:
            run_study(study, out, progress=False, cluster=f"local:{n}")
        res = {"seconds": time.perf_counter() - t0}
    else:
        t0 = time.perf_counter()
        pool = open_pool(cluster=f"local:{int(argv[1])}")
        t1 = time.perf_counter()
        pool.__exit__(None, None, None)
        res = {"start_s": t1 - t0, "close_s": time.perf_counter() - t1}
    res["cpu_s"] = _cpu_s(stop_forkserver=True) - cpu0
    print(json.dumps(res))


def _cpu_s(stop_forkserver: bool = False) -> float:
    """User + system CPU seconds of this process and of its finished child processes. ``stop_forkserver``: first
    end the forkserver a local cluster's workers were forked from (it has reaped them), so that they count."""
    import resource
    from multiprocessing import forkserver

    stop = getattr(getattr(forkserver, "_forkserver", None), "_stop", None)
    if stop_forkserver and stop is not None:
        stop()
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _line(r: dict) -> str:
    if r.get("engine") == "study-cluster":
        return (
            f"study {r['study']} ({r['runs']} runs): --jobs {r['workers']} median {r['median_jobs_s']:.1f} s, "
            f"--cluster local:{r['workers']} median {r['median_cluster_s']:.1f} s, overhead "
            f"{r['cluster_overhead']:+.1%}, in CPU seconds {r['cluster_cpu_overhead']:+.1%} (load average "
            f"{min(r['load_average']):.2f}-{max(r['load_average']):.2f}); a local cluster alone: start-up "
            f"{r['cluster_start_s']:.2f} s, shut-down {r['cluster_close_s']:.2f} s, "
            f"{r['cluster_start_close_cpu_s']:.2f} CPU s"
        )
    if "error" in r:
        return f"{r.get('engine', r.get('tool'))}: error {r['error']}"
    if r.get("engine") == "ros-floor":
        cpu = ", ".join(f"{k} {v:.2f}" for k, v in r["cpu_ms_per_sample"].items())
        return (
            f"ros-floor m={r['m']} K={r['robots_per_process']}: the message pattern alone, median "
            f"{r['samples_per_s']:.0f} samples/s of {r['runs']} runs, CPU per sample "
            f"{r['cpu_ms_per_sample_all']:.2f} ms ({cpu})"
        )
    if "robot_steps_per_s" in r:
        sz = f"B={r.get('B', '-')} m={r.get('m', 4)} {r.get('topology', '')} {r.get('pairs', '')}".rstrip()
        extra = f", setup {r['setup_s']:.2f} s" if r.get("setup_s") else ""
        if r.get("cpu_ms_per_sample_all"):
            extra += f", CPU per sample {r['cpu_ms_per_sample_all']:.2f} ms"
        of = f"of {len(r.get('seconds', []))}"
        if r.get("process_medians_s"):
            pm = r["process_medians_s"]
            of = f"of {len(pm)} processes' medians, {min(pm):.3f}-{max(pm):.3f} s"
        return (
            f"{r['engine']:<16} {sz:<34} {r['robot_steps_per_s'] / 1e6:9.3f} M robot-steps/s "
            f"(median {r['median_s']:.3f} s {of}{extra})"
        )
    return f"{r.get('engine')}: {json.dumps({k: v for k, v in r.items() if k != 'engine'})}"


def ratios(results: list[dict]) -> dict:
    def rate(engine, B=None, m=None, topo=None, pairs="all"):
        for r in results:
            if (
                r.get("engine") == engine
                and (B is None or r.get("B") == B)
                and (m is None or r.get("m") == m)
                and (topo is None or r.get("topology") == topo)
                and r.get("pairs", "all") == pairs
                and "robot_steps_per_s" in r
            ):
                return r["robot_steps_per_s"]
        return None

    out = {}
    ref = rate("reference")
    for kernel in ("numpy", "numba"):
        e = f"batched-{kernel}"
        b196 = rate(e, 196, 4, "complete")
        if b196 and ref:
            out[f"{e} B=196 m=4 / reference"] = b196 / ref
        m4, m1024 = rate(e, 1, 4, "complete"), rate(e, 1, 1024, "ring", "edges")
        r64 = rate(e, 1, 64, "ring", "edges")
        if m1024 and r64:
            out[f"{e} per-robot cost m=1024 / m=64 (ring, edge pairs)"] = r64 / m1024
        if m1024 and m4:
            out[f"{e} per-robot cost m=1024 ring (edge pairs) / m=4 complete"] = m4 / m1024
        peer = rate("peer:ir-sim")
        if b196 and peer:
            out[f"{e} B=196 / ir-sim"] = b196 / peer
    if rate("batched-numba", 196, 4, "complete") and rate("batched-numpy", 196, 4, "complete"):
        out["numba / numpy (B=196 m=4)"] = rate("batched-numba", 196, 4, "complete") / rate(
            "batched-numpy", 196, 4, "complete"
        )
    for f in results:  # the graph against its message pattern with nodes that do nothing else
        if f.get("engine") != "ros-floor" or not f.get("samples_per_s"):
            continue
        m, k = f["m"], f["robots_per_process"]
        for g in results:
            if (
                g.get("engine") == "ros-lockstep"
                and g.get("samples_per_s")
                and (g["m"], g["robots_per_process"]) == (m, k)
            ):
                out[f"ros-lockstep m={m} K={k} / its message pattern alone (ros-floor)"] = (
                    g["samples_per_s"] / f["samples_per_s"]
                )
    return out


__all__ = ["run_benchmarks", "sys"]
