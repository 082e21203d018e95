"""Channels: seeded per-link jitter and loss, FIFO vs reordering, held-sample table, stale-data policies."""

import numpy as np
import pytest

from mixed_coord.core.agent import RobotAgent
from mixed_coord.core.channels import Jitter, Loss, delays_to_samples, held_source
from mixed_coord.core.delay import DelayLine, Inbox, delay_samples
from mixed_coord.core.errors import ConfigError
from mixed_coord.core.scenario import load_scenario

JIT = {"kind": "uniform", "max_s": 0.05}


def sc(**over):
    base = {"time.steps": 400, "perturbations": []}
    base.update({k.replace("__", "."): v for k, v in over.items()})
    return load_scenario("paper", base)


def test_vectorised_delay_rule_equals_the_scalar_one():
    vals = [0.0, 1e-9, 0.005, 0.01, 0.07, 0.0700000001, 0.15, 0.5, 0.0299999999999]
    assert delays_to_samples(np.array(vals), 0.01).tolist() == [delay_samples(v, 0.01) for v in vals]


def test_constant_channel_is_the_constant_delay():
    s = sc(communication__tau_s=0.05)
    assert not s.channels.random
    r = s.channels.realisation
    assert (r.arrival == np.arange(400) + 5).all()
    assert r.src[:, :5].max() == -1 and (r.src[:, 5:] == np.arange(395)).all()


def test_same_seed_same_realisation_other_seed_other():
    a = sc(communication__jitter=JIT, communication__loss={"kind": "bernoulli", "p": 0.2}).channels.realisation
    b = sc(communication__jitter=JIT, communication__loss={"kind": "bernoulli", "p": 0.2}).channels.realisation
    c = sc(
        communication__jitter=JIT, communication__loss={"kind": "bernoulli", "p": 0.2}, communication__seed=1
    ).channels.realisation
    assert np.array_equal(a.arrival, b.arrival) and np.array_equal(a.src, b.src)
    assert not np.array_equal(a.arrival, c.arrival)
    # links differ from each other (each has its own spawned stream)
    assert not np.array_equal(a.arrival[0], a.arrival[1])


def test_seeding_follows_seedsequence_spawn():
    s = sc(communication__jitter=JIT, communication__seed=7)
    child = np.random.SeedSequence(7).spawn(len(s.topology.links))[3]
    s_jit, _ = child.spawn(2)
    J = np.random.default_rng(s_jit).uniform(0.0, 0.05, 400)
    assert (s.channels.realisation.arrival[3] == np.arange(400) + delays_to_samples(J, 0.01)).all()


def test_bernoulli_loss_rate_and_gilbert_elliott_bursts():
    rng = np.random.default_rng(0)
    lost = Loss("bernoulli", p=0.3).draw(rng, 200000)
    assert abs(lost.mean() - 0.3) < 0.005
    ge = Loss("gilbert-elliott", p_good_bad=0.02, p_bad_good=0.2)
    lost = ge.draw(np.random.default_rng(1), 200000)
    assert abs(lost.mean() - ge.mean_loss) < 0.01 and abs(ge.mean_loss - 0.02 / 0.22) < 1e-12
    # bursty: mean run length of losses ~ 1 / p_bad_good = 5 (a Bernoulli process of that rate gives ~1.1)
    edges = np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0]))
    runs = edges[1::2] - edges[::2]
    assert 4.5 < runs.mean() < 5.5


def test_jitter_kinds_draw_what_they_say():
    rng = np.random.default_rng(2)
    u = Jitter("uniform", max_s=0.02).draw(rng, 100000)
    assert u.min() >= 0 and u.max() <= 0.02 and abs(u.mean() - 0.01) < 2e-4
    e = Jitter("shifted-exponential", shift_s=0.01, mean_s=0.03).draw(rng, 100000)
    assert e.min() >= 0.01 and abs(e.mean() - 0.04) < 1e-3
    tr = Jitter("trace", delays_s=(0.01, 0.02, 0.03), order="replay").draw(rng, 7)
    start = int(round(tr[0] / 0.01)) - 1
    assert np.allclose(tr, [(0.01, 0.02, 0.03)[(start + i) % 3] for i in range(7)])


def test_fifo_without_reordering_and_overtaking_with_it():
    kw = dict(communication__jitter={"kind": "uniform", "max_s": 0.2})
    reo = sc(**kw).channels.realisation.arrival
    fifo = sc(communication__reordering=False, **kw).channels.realisation.arrival
    assert (np.diff(reo, axis=1) < 0).any()
    assert (np.diff(fifo, axis=1) >= 0).all()
    assert (fifo >= reo).all()


def test_held_source_is_the_newest_arrived_sample():
    arrival = np.array([[2, -1, 3, 3, 9, 5]])
    assert held_source(arrival, 8).tolist() == [[-1, -1, 0, 3, 3, 5, 5, 5]]


def test_held_table_equals_the_delay_line_and_inbox():
    s = sc(
        communication__jitter=JIT, communication__loss={"kind": "gilbert-elliott", "p_good_bad": 0.1, "p_bad_good": 0.3}
    )
    r = s.channels.realisation
    line = DelayLine(s.topology.links, s.link_delay_steps, arrivals=r.arrival)
    boxes = [Inbox(s.topology.neighbours(i)) for i in range(s.m)]
    for n in range(s.steps):
        for i in range(s.m):
            line.send(i, n, n)
        for link, ks, val in line.pop_arrivals(n):
            rcv, snd = s.topology.links[link]
            boxes[rcv].offer(snd, ks, val)
        for l, (rcv, snd) in enumerate(s.topology.links):
            got = boxes[rcv].latest(snd)
            assert (got[0] if got else -1) == r.src[l, n]
    assert sum(line.lost) == int((r.arrival < 0).sum()) > 0


def test_stale_policies():
    s = sc(robots__types="u-o-o-o", communication__stale={"policy": "drop-after-age", "max_age_s": 0.03})
    a = RobotAgent(s, 1)
    box = Inbox(a.neighbours)
    box.offer(0, 10, np.array([0.1, 0.2]))
    assert 0 in a.held_values(13, box) and a.held_values(14, box) == {}
    p = RobotAgent(sc(robots__types="u-o-o-o", communication__stale={"policy": "predict"}), 1)
    th = p.sc.reference.q_ref[:, 0, 2]
    got = p.held_values(200, box)[0]
    d = th[200] - th[10]
    assert np.allclose(got, [np.cos(d) * 0.1 + np.sin(d) * 0.2, -np.sin(d) * 0.1 + np.cos(d) * 0.2], atol=1e-15)
    assert abs(d) > 1e-3
    # an omni sender's world-frame error is held unchanged by predict
    box.offer(2, 10, np.array([0.1, 0.2]))
    assert np.array_equal(p.held_values(200, box)[2], [0.1, 0.2])


@pytest.mark.parametrize(
    "over, field",
    [
        ({"communication.jitter": {"kind": "gaussian"}}, "communication.jitter.kind"),
        ({"communication.jitter": {"kind": "uniform"}}, "communication.jitter"),
        ({"communication.loss": {"kind": "bernoulli", "p": 1.5}}, "communication.loss.p"),
        ({"communication.stale": {"policy": "drop-after-age"}}, "communication.stale.max_age_s"),
        ({"communication.reordering": "yes"}, "communication.reordering"),
        ({"communication.link_channels": [{"between": [1, 9], "loss": None}]}, "communication.link_channels[0]"),
        ({"communication.jitter": {"kind": "trace", "delays_s": []}}, "communication.jitter.delays_s"),
        ({"coupling.saturation_m": 0.0}, "coupling.saturation_m"),
    ],
)
def test_bad_channel_fields_are_named(over, field):
    with pytest.raises(ConfigError) as exc:
        load_scenario("paper", over)
    assert str(exc.value).startswith(field) or field in str(exc.value)


def test_per_link_override():
    s = sc(communication__link_channels=[{"to": 2, "from": 1, "loss": {"kind": "bernoulli", "p": 1.0}}])
    l = s.topology.link_index(1, 0)
    r = s.channels.realisation
    assert (r.arrival[l] == -1).all() and (np.delete(r.arrival, l, 0) >= 0).all()
