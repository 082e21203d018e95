"""A robot model is a plug-in: one class registered from outside runs through the scenario loader, the
reference and batched engines and the linearisation without an edit anywhere else."""

import subprocess
import sys

PLUGIN = '''
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from mixed_coord.core.models import MODELS, Unicycle


@MODELS.register("slowcycle")
@dataclass(frozen=True)
class SlowCycle(Unicycle):
    """A unicycle under another name and letter, with a parameter of its own (its models section)."""

    speed_scale: float = 1.0
    name: ClassVar[str] = "slowcycle"
    type_letter: ClassVar[str] = "s"


from mixed_coord.analysis.linear import StepMap, frozen_blocks
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.batched import simulate_batch
from mixed_coord.sim.engine import simulate

over = {"time.steps": 400, "perturbations": [{"kind": "drive-away", "robot": 2, "start_step": 100,
                                              "stop_step": 150, "twist": [0.5, 0.0, 0.0]}],
        "communication.tau_s": 0.02}
a = load_scenario("paper", {**over, "robots.types": "o-s-s-o"})
b = load_scenario("paper", {**over, "robots.types": "o-u-u-o"})
assert a.data["models"]["slowcycle"] == {**b.data["models"]["unicycle"], "speed_scale": 1.0}
assert a.data["robots"]["types"] == "o-s-s-o" and a.types[1] == "slowcycle"
ra, rb = simulate(a), simulate(b)
assert np.array_equal(ra.q, rb.q) and np.array_equal(ra.inputs, rb.inputs)
ba = simulate_batch([a], histories=True)[0]
assert np.array_equal(ba.q, rb.q)
ja, jb = frozen_blocks(StepMap(a), 50), frozen_blocks(StepMap(b), 50)
assert np.array_equal(ja.A, jb.A)
print("PLUGIN OK", ra.meta["types"])
'''


def test_a_model_registered_from_outside_runs_in_every_engine():
    p = subprocess.run([sys.executable, "-c", PLUGIN], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "PLUGIN OK ['omni3', 'slowcycle', 'slowcycle', 'omni3']" in p.stdout
