"""`bag trace`: measured per-link delays of a recorded run, saved and replayed as a jitter trace."""

import subprocess
import sys

import numpy as np
import yaml

from mixed_coord.bag.convert import bag_to_result, result_to_bag
from mixed_coord.bag.trace import delay_trace
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engine import simulate

JITTERED = {
    "time.steps": 200,
    "perturbations": [],
    "communication.tau_s": 0.02,
    "communication.jitter": {"kind": "uniform", "max_s": 0.04},
    "communication.seed": 3,
    "communication.loss": {"kind": "bernoulli", "p": 0.2},
}


def test_constant_delay_trace(short_run, short_bag):
    sc, _ = short_run
    tr = delay_trace(short_bag)
    assert np.allclose(tr["delays_s"], 0.03, atol=1e-9)
    assert sorted(tr["links"]) == sorted(f"{r + 1}<-{s + 1}" for r, s in sc.topology.links)


def test_jittered_run_round_trips_and_its_trace_is_the_realisation(tmp_path):
    sc = load_scenario("paper", JITTERED)
    res = simulate(sc)
    bag = result_to_bag(res, sc, tmp_path / "jit")
    back = bag_to_result(bag)
    assert np.array_equal(np.isnan(back.received), np.isnan(res.received))
    ok = np.isfinite(res.received)
    assert np.array_equal(back.received[ok], res.received[ok])
    tr = delay_trace(bag)
    real = sc.channels.realisation
    for n, (r, s) in enumerate(sc.topology.links):
        src = real.src[n, : sc.steps]
        held = sorted(set(src[src >= 0].tolist()))
        want = [(real.arrival[n, k] - k) * sc.ts_s for k in held]
        assert np.allclose(tr["links"][f"{r + 1}<-{s + 1}"], want, atol=1e-9)


def test_trace_cli_writes_a_file_a_scenario_replays(tmp_path, short_bag):
    out = tmp_path / "trace.yaml"
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "bag", "trace", str(short_bag), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert "median 30.000 ms" in p.stdout
    data = yaml.safe_load(out.read_text())
    assert np.allclose(data["delays_s"], 0.03)
    sc = load_scenario(
        "paper", {"time.steps": 100, "perturbations": [], "communication.jitter": {"kind": "trace", "file": str(out)}}
    )
    assert sc.channels.random
    assert (sc.channels.realisation.arrival - np.arange(100) == 3).all()
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "mixed_coord.cli",
            "run",
            "paper",
            "--set",
            f"communication.jitter={{kind: trace, file: {tmp_path / 'nope.yaml'}}}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "communication.jitter.file" in bad.stderr and "Traceback" not in bad.stderr


def test_per_link_trace_replays_each_links_own_delays(tmp_path):
    sc = load_scenario("paper", {**JITTERED, "communication.loss": None})
    bag = result_to_bag(simulate(sc), sc, tmp_path / "jit")
    tr = delay_trace(bag)
    from mixed_coord.bag.trace import write_trace

    f = write_trace(tr, tmp_path / "t.yaml")
    rp = load_scenario(
        "paper",
        {
            "time.steps": 200,
            "perturbations": [],
            "communication.jitter": {"kind": "trace", "file": str(f), "per_link": True, "order": "sample"},
        },
    )
    real = rp.channels.realisation
    for n, (r, s) in enumerate(rp.topology.links):
        own = {int(round(x / 0.01)) for x in tr["links"][f"{r + 1}<-{s + 1}"]}
        assert set((real.arrival[n] - np.arange(200)).tolist()) <= own
    ring = load_scenario(
        "paper",
        {
            "time.steps": 50,
            "perturbations": [],
            "communication.topology": "ring",
            "communication.jitter": {"kind": "trace", "file": str(f), "per_link": True},
        },
    )
    assert ring.channels.random
    import pytest

    from mixed_coord.core.errors import ConfigError

    f2 = tmp_path / "few.yaml"
    f2.write_text("delays_s: [0.01]\nlinks: {'1<-2': [0.01]}\n")
    with pytest.raises(ConfigError, match="no delays for link"):
        load_scenario(
            "paper", {"time.steps": 50, "communication.jitter": {"kind": "trace", "file": str(f2), "per_link": True}}
        )
