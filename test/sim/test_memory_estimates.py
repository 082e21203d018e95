"""The engines' memory estimates (mixed_coord.core.memory) against the memory they really take.

The reference is measured, not computed: each case runs in a fresh process (memory_child.py) whose
resident high-water mark is reset just before the engine call, so the peak is what the call itself
made resident (arrays, Python objects and the allocator's slack). The estimate must not be below it
nor above twice it; the Result part must equal the arrays' own sizes.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mixed_coord.core import memory
from mixed_coord.core.errors import ConfigError
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.batched import simulate_batch
from mixed_coord.sim.engine import simulate

CHILD = Path(__file__).with_name("memory_child.py")


def measured(spec: dict) -> dict:
    p = subprocess.run([sys.executable, str(CHILD), json.dumps(spec)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.mark.parametrize(
    "spec",
    [
        # `mixed-coord run`'s default: the batched engine with histories, one member of 20000 steps
        {"engine": "batched", "histories": True, "overrides": {"time.steps": 20000}},
        # the reference engine with a delay longer than the run: every message stays in flight
        {"engine": "reference", "overrides": {"time.steps": 20000, "communication.tau_s": 300.0, "perturbations": []}},
        # metrics only, eight members with lossy links: realisations and held-sample tables dominate
        {
            "engine": "batched",
            "members": 8,
            "overrides": {"time.steps": 20000, "communication.loss": {"kind": "bernoulli", "p": 0.1}},
        },
        # analyze's linearisation over an open path: Jacobian blocks at every one of the 4000 samples
        {
            "engine": "analyze",
            "skip": ["theorems", "margin", "check", "sensitivity"],
            "overrides": {
                "time.steps": 4000,
                "perturbations": [],
                "reference.path": {"kind": "line", "start_m": [0.0, 0.0], "velocity_mps": [0.3, 0.1]},
            },
        },
    ],
    ids=["batched-histories", "reference-long-delay", "batched-metrics-lossy", "analyze-linear-open-path"],
)
def test_estimates_are_between_the_measured_peak_and_twice_it(spec):
    d = measured(spec)
    assert set(d["status"]) == {"completed"}
    assert d["peak"] <= d["estimate"] <= 2 * d["peak"], d
    if spec.get("histories"):
        assert d["parts"]["member Results"] == d["result_nbytes"]
    if spec["engine"] == "reference":
        assert d["parts"]["Result arrays"] == d["result_nbytes"]


def test_a_realisation_drawn_once_is_not_counted_again():
    scs = [
        load_scenario(
            "paper", {"time.steps": 1000, "perturbations": [], "communication.loss": {"kind": "bernoulli", "p": 0.1}}
        )
    ]
    assert "channel realisations" in dict(memory.check_batch(scs).parts)
    simulate_batch(scs)
    assert "channel realisations" not in dict(memory.check_batch(scs).parts)


def test_an_engine_refuses_before_allocating_and_names_the_field(monkeypatch):
    sc = load_scenario("paper", {"time.steps": 20000})
    need = min(memory.check_reference_run(sc).total, memory.check_batch([sc], histories=True).total)
    monkeypatch.setenv(memory.MEMORY_LIMIT_ENV, str(need))  # 80 % of it may be used: too little
    with pytest.raises(ConfigError) as exc:
        simulate(sc)
    assert exc.value.field == "time.steps" and exc.value.value == 20000
    with pytest.raises(ConfigError) as exc:
        simulate_batch([sc], histories=True)
    assert exc.value.field == "time.steps" and "the run needs about" in str(exc.value)
    # a very long delay makes the delay ring the largest part: the refusal names the delay
    sc = load_scenario("paper", {"time.steps": 6000, "communication.tau_s": 1.0e5})
    monkeypatch.setenv(memory.MEMORY_LIMIT_ENV, "200M")
    with pytest.raises(ConfigError) as exc:
        simulate_batch([sc])
    assert exc.value.field == "communication.tau_s" and exc.value.value == 1.0e5
    assert "delay ring 610 MiB" in str(exc.value)
