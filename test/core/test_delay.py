import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mixed_coord.core.delay import DelayLine, Inbox, delay_samples
from mixed_coord.core.errors import ConfigError
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engine import simulate


def test_delay_samples_is_a_robust_ceiling():
    assert delay_samples(0.0, 0.01) == 0
    assert delay_samples(0.005, 0.01) == 1
    assert delay_samples(1e-12, 0.01) == 1
    assert delay_samples(0.01, 0.01) == 1
    assert delay_samples(0.03, 0.01) == 3  # 0.03 / 0.01 = 2.9999999999999996
    assert delay_samples(0.07, 0.01) == 7  # 0.07 / 0.01 = 7.000000000000001
    assert delay_samples(0.0301, 0.01) == 4
    with pytest.raises(ConfigError, match="tau_s"):
        delay_samples(-0.01, 0.01)


@given(st.integers(0, 500))
def test_delay_samples_of_whole_multiples(n):
    assert delay_samples(n * 0.01, 0.01) == n


def test_delay_line_releases_at_arrival_and_inbox_keeps_newest():
    line = DelayLine([(0, 1), (1, 0)], [2, 0])
    box = Inbox([1])
    for k in range(5):
        line.send(1, k, f"v{k}")
        for link, ks, val in line.pop_arrivals(k):
            if link == 0:
                box.offer(1, ks, val)
        held = box.latest(1)
        if k < 2:
            assert held is None  # nothing yet: no coupling term
        else:
            assert held == (k - 2, f"v{k - 2}")
    # Reordered (jittered) messages: the newest by sample index wins, older ones are dropped.
    line2 = DelayLine([(0, 1)], [0])
    line2.send_at(0, 5, 6, "new")
    line2.send_at(0, 4, 7, "old")
    box2 = Inbox([1])
    for k in range(6, 9):
        for _, ks, val in line2.pop_arrivals(k):
            box2.offer(1, ks, val)
    assert box2.latest(1) == (5, "new") and box2.dropped == 1


def test_inbox_rejects_strangers_and_duplicates():
    box = Inbox([0, 2])
    assert box.offer(0, 3, "a")
    assert not box.offer(0, 3, "dup")
    assert not box.offer(0, 2, "stale")
    assert not box.offer(1, 9, "stranger")
    assert box.latest(0) == (3, "a") and box.dropped == 2 and box.rejected == 1


def _received_against_sent(r, d_per_link):
    shared = r.e[:, :, :2]  # as-measured sharing sends (e_x, e_y)
    for n, (_recv, send) in enumerate(r.links):
        d = d_per_link[n]
        for k in range(r.received.shape[0]):
            got = r.received[k, n]
            if k < d:
                assert np.all(np.isnan(got)), (n, k)
            else:
                assert np.array_equal(got, shared[k - d, send]), (n, k)


@pytest.mark.parametrize("tau, d", [(0.0, 0), (0.005, 1), (0.03, 3)])
def test_engine_uses_the_sample_k_minus_d(tau, d):
    sc = load_scenario(
        "paper", {"communication.tau_s": tau, "time.steps": 60, "communication.topology": "ring", "perturbations": []}
    )
    r = simulate(sc)
    _received_against_sent(r, [d] * len(r.links))


def test_per_link_delays():
    sc = load_scenario(
        "paper",
        {
            "time.steps": 40,
            "communication.topology": "path",
            "perturbations": [],
            "communication.link_tau_s": [{"between": [1, 2], "tau_s": 0.05}, {"to": 3, "from": 2, "tau_s": 0.02}],
        },
    )
    r = simulate(sc)
    links = [tuple(x) for x in r.links]
    want = {(0, 1): 5, (1, 0): 5, (2, 1): 2, (1, 2): 0, (2, 3): 0, (3, 2): 0}
    _received_against_sent(r, [want[lk] for lk in links])
