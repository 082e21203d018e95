"""Shared fixtures of the bag tests: one short mixed run with delay and a drive-away, and its bag."""

import pytest

SHORT_OVERRIDES = {
    "time.steps": 300,
    "perturbations": [{"kind": "drive-away", "robot": 2, "start_step": 50, "stop_step": 120, "twist": [0.5, 0, 0]}],
    "communication.tau_s": 0.03,
}


@pytest.fixture(scope="session")
def short_run():
    """(scenario, Result): paper types o-u-u-o, complete graph, tau = 0.03 s (d = 3), 300 steps."""
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.engine import simulate

    sc = load_scenario("paper", SHORT_OVERRIDES)
    return sc, simulate(sc)


@pytest.fixture(scope="session")
def short_bag(short_run, tmp_path_factory):
    """The bag result_to_bag writes for :func:`short_run` (read-only for the tests)."""
    from mixed_coord.bag.convert import result_to_bag

    sc, result = short_run
    return result_to_bag(result, sc, tmp_path_factory.mktemp("bags") / "short")
