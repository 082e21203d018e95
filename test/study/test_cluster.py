"""Sweeps on a Dask cluster: results equal to local workers bit for bit, a worker killed mid-sweep costs
only its batch (on a running cluster and on a local one), an interrupted sweep resumes, an unreachable scheduler
is one line and exit 2, a task carries the runs' descriptions and not their tables."""

import os
import pickle
import signal
import subprocess
import sys
import threading
import time

import cloudpickle
import numpy as np
from distributed import Client, LocalCluster

from mixed_coord.study.pool import open_pool
from mixed_coord.study.runner import _worker, run_study, shippable
from mixed_coord.study.spec import load_study

STUDY = """schema_version: 1
name: cluster-test
base: paper
mode: product
axes:
  - {field: time.steps, column: steps, values: [STEPS]}
  - {field: perturbations, column: perturbed, values: [[{kind: drive-away, robot: 2, start_step: 100,
     stop_step: 150, twist: [0.5, 0.0, 0.0]}]], labels: [yes]}
  - {field: robots.types, column: types, values: [o-o-o-o, u-u-u-u, u-o-o-u, o-u-u-o]}
  - {field: communication.topology, column: topology, values: [complete, ring, star, none]}
  - {field: communication.loss, column: loss, values: [none, {kind: bernoulli, p: 0.2}], labels: [0.0, 0.2]}
"""


def study_file(tmp_path, steps=400):
    p = tmp_path / "study.yaml"
    p.write_text(STUDY.replace("STEPS", str(steps)))
    return load_study(str(p))


def test_local_cluster_equals_local_workers_bit_for_bit(tmp_path):
    study = study_file(tmp_path)
    run_study(study, tmp_path / "jobs", jobs=2, batch_size=4, progress=False)
    run_study(study, tmp_path / "dask", batch_size=4, progress=False, cluster="local:2")
    a = (tmp_path / "jobs" / "results.csv").read_text()
    assert a == (tmp_path / "dask" / "results.csv").read_text()
    assert len(a.splitlines()) == 1 + len(study.runs) == 33


def test_a_worker_killed_mid_sweep_costs_only_its_batch(tmp_path):
    study = study_file(tmp_path, steps=3000)
    run_study(study, tmp_path / "local", batch_size=2, progress=False)
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None)
    client = Client(cluster)
    try:
        pids = list(client.run(os.getpid).values())
        journal = tmp_path / "dask" / "runs.jsonl"
        killed = []

        def kill_after_first_batch():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                if journal.exists() and journal.read_bytes().count(b"\n") >= 2:
                    os.kill(pids[0], signal.SIGKILL)  # a worker this test started, mid-sweep
                    killed.append(pids[0])
                    return
                time.sleep(0.01)

        t = threading.Thread(target=kill_after_first_batch)
        t.start()
        run_study(study, tmp_path / "dask", batch_size=2, progress=False, cluster=cluster.scheduler_address)
        t.join(timeout=10)
        assert killed, "the sweep finished before a worker could be killed"
        lines = journal.read_text().splitlines()
        assert len(lines) == len(study.runs) == len({line.split('"run_id": "')[1][:12] for line in lines})
        assert (tmp_path / "dask" / "results.csv").read_text() == (tmp_path / "local" / "results.csv").read_text()
    finally:
        client.close()
        cluster.close()


def test_an_interrupted_cluster_sweep_resumes(tmp_path):
    study = study_file(tmp_path)
    run_study(study, tmp_path / "full", batch_size=4, progress=False)
    out = tmp_path / "resumed"
    run_study(study, out, batch_size=4, progress=False, cluster="local:2")
    journal = out / "runs.jsonl"
    kept = b"".join(journal.read_bytes().splitlines(keepends=True)[:12]) + b'{"run_id": "torn'  # killed writer
    journal.write_bytes(kept)
    (out / "results.csv").unlink()
    rows = run_study(study, out, batch_size=4, progress=False, cluster="local:2")
    assert len(rows) == len(study.runs)
    assert journal.read_bytes().startswith(kept[: kept.rindex(b"\n") + 1])  # finished runs were not rerun
    assert (out / "results.csv").read_text() == (tmp_path / "full" / "results.csv").read_text()


def test_an_unreachable_scheduler_is_one_line_and_exit_2_before_anything_is_written(tmp_path):
    out = tmp_path / "out"
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "mixed_coord.cli",
            "study",
            "paper",
            "--out",
            str(out),
            "--cluster",
            "tcp://127.0.0.1:9",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "--cluster: invalid value 'tcp://127.0.0.1:9'; no Dask scheduler answered at" in err[0]
    assert not out.exists()
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "study", "paper", "--cluster", "local:0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and "local:N starts N worker processes, 1 <= N <= 256" in p.stderr


def test_tune_on_a_local_cluster_finds_what_it_finds_alone():
    from mixed_coord.analysis.sensitivity import tune
    from mixed_coord.core.scenario import load_scenario

    sc = load_scenario(
        "paper",
        {
            "time.steps": 300,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 50, "stop_step": 80, "twist": [0.5, 0.0, 0.0]}
            ],
        },
    )
    alone = tune(sc, points=3, rounds=1)
    with open_pool(cluster="local:2") as pool:
        spread = tune(sc, points=3, rounds=1, pool=pool)
    assert spread["history"] == alone["history"] and spread["best"] == alone["best"]


def test_a_task_carries_the_runs_descriptions_and_the_worker_rebuilds_their_tables(tmp_path):
    study = study_file(tmp_path, steps=3000)
    batch = list(study.scenarios[:8])
    for sc in batch:
        sc.channels.realisation  # noqa: B018 (a realisation drawn here is not shipped either)
    full, small = pickle.dumps(batch), pickle.dumps([shippable(sc) for sc in batch])
    assert len(full) > 1_000_000 and len(small) < 8 * 20_000, (len(full), len(small))
    back = pickle.loads(small)
    for sc, b in zip(batch, back):
        assert b == sc and "reference" not in b.__dict__ and "realisation" not in b.channels.__dict__
        for k in ("t", "q_ref", "qdot_ref", "v_ref", "omega_ref"):
            assert np.array_equal(getattr(b.reference, k), getattr(sc.reference, k))
        assert np.array_equal(b.channels.realisation.arrival, sc.channels.realisation.arrival)
    assert _worker((back, "batched")) == _worker((batch, "batched"))


def _square_or_die(args):
    """x², except that the first task of x = 0 kills the worker process running it."""
    marker, x = args
    if x == 0 and not os.path.exists(marker):
        with open(marker, "w") as fh:
            fh.write(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return os.getpid(), x * x


def test_a_worker_of_a_local_cluster_that_dies_is_replaced_and_its_task_runs_again(tmp_path):
    marker = tmp_path / "died"
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers need not import this file
    try:
        with open_pool(cluster="local:2") as pool:
            got = dict(pool.as_completed(_square_or_die, [(str(marker), x) for x in range(6)]))
            again = pool.map(_square_or_die, [(str(marker), x) for x in range(4)])  # both workers still serve
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    dead = int(marker.read_text())
    assert sorted(got) == list(range(6)) and all(got[x][1] == x * x for x in range(6))
    assert got[0][0] != dead and dead not in {pid for pid, _ in again}
    assert [sq for _, sq in again] == [0, 1, 4, 9]
