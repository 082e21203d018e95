"""The batched engine's in-place forms and exact shortcuts equal the core's functions bit for bit."""

import numpy as np
import pytest

from mixed_coord.core import step
from mixed_coord.core.geometry import sinc, wrap_angle, zoh_components
from mixed_coord.core.laws import paper_coupling
from mixed_coord.core.metrics import SETTLE_TOLERANCE_M
from mixed_coord.sim.inplace import ErrorBuffers, ZohBuffers, measure_into, paper_coupling_into, wrap_into, zoh_into
from mixed_coord.sim.metrics import settle_threshold

RNG = np.random.default_rng(7)


def spread(n, lo=-6, hi=3):
    """Values of many magnitudes and both signs, with some exact zeros."""
    v = RNG.standard_normal(n) * 10.0 ** RNG.integers(lo, hi, n)
    v[RNG.random(n) < 0.05] = 0.0
    return v


def same(a, b):
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


@pytest.mark.parametrize("n_body", [0, 1, 37, 100])
def test_measure_into_is_core_step_measure(n_body):
    n = 100
    x, y, xr, yr = (spread(n, -3, 2) for _ in range(4))
    th = np.concatenate(
        [RNG.uniform(-4, 4, n - 10), [0.0, np.pi, -np.pi, 3 * np.pi, 1e3, -50.0, 7.0, 2e-9, -7.0, 6.283185307179586]]
    )
    thr = RNG.uniform(-4, 4, n)
    E = np.empty((3, n))
    ok = measure_into(E, np.stack([xr, yr, thr]), np.stack([x, y, th]), n_body, ErrorBuffers(n, n_body))
    body = np.arange(n) < n_body
    want = step.measure(body, x, y, th, xr, yr, thr)
    assert all(same(E[c], want[c]) for c in range(3))
    assert ok == bool(np.all(np.abs(np.pi - (thr - th)) < 2 * np.pi))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_wrap_into_is_wrap_angle_with_and_without_its_shortcut():
    a = np.concatenate(
        [
            RNG.uniform(-10, 10, 5000),
            [
                np.pi,
                -np.pi,
                0.0,
                -0.0,
                2 * np.pi,
                -2 * np.pi,
                3 * np.pi,
                np.nextafter(np.pi, 4),
                np.nextafter(-np.pi, -4),
            ],
        ]
    )
    for part in (a, a[np.abs(np.pi - a) < 2 * np.pi], np.append(a, np.nan), np.append(a, np.inf)):
        got = part.copy()
        wrap_into(got, ErrorBuffers(part.size, 0))
        assert same(got, wrap_angle(part))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("scalar_h", [True, False])
def test_zoh_into_is_zoh_components(scalar_h):
    n = 2000
    x, y = spread(n, -3, 2), spread(n, -3, 2)
    th = RNG.uniform(-20, 20, n)
    u, s, r = spread(n, -4, 2), spread(n, -4, 2), spread(n, -8, 3)
    h = 0.01 if scalar_h else RNG.choice([0.005, 0.01, 0.02, 0.1], n)
    Q = np.stack([x, y, th])
    zoh_into(Q, np.stack([u, s, r]), h, 0.5 * h, ZohBuffers(n))
    want = zoh_components(x, y, th, u, s, r, h)
    assert all(same(Q[c], want[c]) for c in range(3))
    # with a push, as core.step.advance adds it
    push = (spread(n, -2, 1), spread(n, -2, 1))
    Q = np.stack([x, y, th])
    zoh_into(Q, np.stack([u, s, r]), h, 0.5 * h, ZohBuffers(n))
    np.add(Q[0:2], np.stack(push) * h, out=Q[0:2])
    want = step.advance(x, y, th, (u, s, r), h, push)
    assert all(same(Q[c], want[c]) for c in range(3))


def test_paper_coupling_into_is_paper_coupling():
    e = RNG.standard_normal((2, 1, 50)) * 10.0 ** RNG.integers(-6, 3, (2, 1, 50))
    enb = RNG.standard_normal((2, 3, 50)) * 10.0 ** RNG.integers(-6, 3, (2, 3, 50))
    for k in (np.array([0.06, 10.0])[:, None, None], RNG.uniform(0, 2, (2, 3, 50))):
        got = paper_coupling_into(e, enb, k, np.empty((2, 3, 50)), np.empty((2, 3, 50)), np.empty((2, 1, 50)))
        assert np.array_equal(got, paper_coupling(e, enb, k))


def test_sinc_shortcut_and_the_settling_threshold():
    z = np.concatenate([[0.0, -0.0, 5e-324, -1e-310], RNG.uniform(-4, 4, 10000), RNG.uniform(-1e-9, 1e-9, 1000)])
    with np.errstate(all="ignore"):
        assert np.array_equal(np.fmin(np.sin(z) / z, 1.0), sinc(z))
    v = settle_threshold(SETTLE_TOLERANCE_M)
    assert np.sqrt(v) <= SETTLE_TOLERANCE_M < np.sqrt(np.nextafter(v, np.inf))


def test_the_link_sum_adds_in_neighbour_order():
    """One reduction over the link axis adds links in order, left to right, as core.step.coupling sums them."""
    t = RNG.standard_normal((2, 7, 300)) * 10.0 ** RNG.integers(-8, 8, (2, 7, 300))
    want = 0.0 + t[:, 0]
    for g in range(1, 7):
        want = want + t[:, g]
    assert np.array_equal(np.add.reduce(t, axis=1), want)
