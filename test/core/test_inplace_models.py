"""Every registered model's in-place forms (control_into, twist_into) give its component forms' numbers bit for bit.

The batched engine runs a stacked model's law through ``step.command_into`` and its twist through ``twist_into``;
the reference engine and the nodes run ``control`` and ``twist_of`` on floats. Both must agree exactly, on inputs
that reach every branch: e_θ exactly 0 (sinc), tiny and large angles, negative zeros, a NaN error, per-slot gains,
every injection choice as a bool and as a per-slot array, and slots whose models differ.
"""

import dataclasses

import numpy as np
import pytest

from mixed_coord.core import step
from mixed_coord.core.models import MODELS
from mixed_coord.core.models.base import WORK_ROWS, Rows

N = 7


def _variants(cls):
    """Models of one class whose parameters differ from slot to slot (defaults scaled)."""
    base = cls()
    out = []
    for n in range(N):
        kw = {}
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            v = getattr(base, f.name)
            if isinstance(v, float) and not isinstance(v, bool) and f.name not in ("alpha_rad",):
                kw[f.name] = v * (1.0 + 0.1 * n)
        out.append(cls(**kw))
    return out


def _bits(a, n):
    """The bytes of a value broadcast to n slots (every NaN as one NaN: a NaN's sign is no number)."""
    a = np.broadcast_to(np.asarray(a, dtype=float), (n,))
    return np.where(np.isnan(a), np.nan, a).tobytes()


def _inputs(rng):
    e = [rng.normal(0, 0.3, N) for _ in range(3)]
    e[2][0] = 0.0  # sinc(0)
    e[2][1] = -0.0
    e[2][2] = 1e-300
    e[2][3] = np.pi
    e[0][4] = np.nan
    e[1][5] = -0.0
    ref = rng.normal(0, 1.0, (5, N))
    gains = (rng.uniform(0.5, 2.0, N), 1.5, rng.uniform(0.5, 2.0, N))
    c = (rng.normal(0, 0.1, N), rng.normal(0, 0.1, N))
    th = rng.uniform(-4, 4, N)
    th[6] = 0.0
    return tuple(e), ref, gains, c, th


@pytest.mark.parametrize("name", MODELS.names())
def test_control_into_equals_control_bit_for_bit(name):
    cls = MODELS.get(name)
    models = _variants(cls)
    stacked = cls.stacked(models)
    rng = np.random.default_rng(7)
    wheels = [True, False, np.arange(N) % 2 == 0] if "wheel" in cls.injections else [False]
    for trial in range(5):
        e, ref, gains, c, th = _inputs(rng)
        if trial == 0:
            prev = tuple(np.full(N, float(p)) for p in stacked.initial_input())
        else:
            prev = tuple(rng.normal(0, 0.2, N) for _ in cls.input_names)
        for wheel in wheels:
            with np.errstate(all="ignore"):
                want = stacked.control(e, ref, gains, c, th, wheel, prev)
                out = Rows(np.full((len(cls.input_names), N), 123.0))
                work = Rows(np.full((WORK_ROWS, N), -7.0))
                got = stacked.control_into(out, e, ref, gains, c, th, wheel, prev, work)
            assert len(got) == len(want) == len(cls.input_names)
            for a, (g, w) in enumerate(zip(got, want)):
                assert _bits(g, N) == _bits(w, N), (name, trial, wheel, a, g, w)
            # the core's step functions agree too (limits included)
            h = 0.01
            with np.errstate(all="ignore"):
                a1 = step.command(stacked, e, ref, gains, c, th, wheel, prev, h, stacked.has_limits)
                a2 = step.command_into(stacked, out, work, e, ref, gains, c, th, wheel, prev, h, stacked.has_limits)
            for g, w in zip(a2, a1):
                assert _bits(g, N) == _bits(w, N)
            # and one slot at a time on floats, as the reference engine runs it
            for s in range(N):
                es = tuple(float(x[s]) for x in e)
                with np.errstate(all="ignore"):
                    one = models[s].control(
                        es,
                        tuple(float(r) for r in ref[:, s]),
                        tuple(float(np.broadcast_to(gn, (N,))[s]) for gn in gains),
                        (float(c[0][s]), float(c[1][s])),
                        float(th[s]),
                        bool(np.broadcast_to(wheel, (N,))[s]),
                        tuple(float(p[s]) for p in prev),
                    )
                for g, w in zip(got, one):
                    assert _bits(np.asarray(g)[s], 1) == _bits(w, 1), (name, s)


@pytest.mark.parametrize("name", MODELS.names())
def test_twist_into_equals_twist_of_bit_for_bit(name):
    cls = MODELS.get(name)
    stacked = cls.stacked(_variants(cls))
    rng = np.random.default_rng(3)
    inp = tuple(rng.normal(0, 1.0, N) for _ in cls.input_names)
    U = Rows(np.full((3, N), 5.0))
    work = Rows(np.full((WORK_ROWS, N), 9.0))
    stacked.twist_into(U, inp, work)
    for row, w in zip(U.array, stacked.twist_of(inp)):
        assert row.tobytes() == _bits(w, N)


def test_the_engine_runs_the_in_place_forms():
    """The batched engine's control phase goes through control_into (a spy on the class sees every group call)."""
    from mixed_coord.core.models.unicycle import Unicycle
    from mixed_coord.core.scenario import load_scenario
    from mixed_coord.sim.batched import simulate_batch

    calls = []
    real = Unicycle.control_into

    def spy(self, *a, **k):
        calls.append(a[0].array.shape)
        return real(self, *a, **k)

    Unicycle.control_into = spy
    try:
        sc = load_scenario("paper", {"time.steps": 20, "perturbations": []})
        simulate_batch([sc] * 8)
    finally:
        Unicycle.control_into = real
    assert len(calls) == 20 and all(shape == (2, 16) for shape in calls)
