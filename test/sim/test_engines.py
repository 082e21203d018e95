"""ENGINES: one signature for every in-process engine; names validated once; the callers go through it."""

import numpy as np
import pytest

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engines import ENGINES, engine
from mixed_coord.sim.metrics import BatchMetrics
from mixed_coord.sim.result import Result

QUICK = {
    "time.steps": 300,
    "perturbations": [{"kind": "drive-away", "robot": 2, "start_step": 60, "stop_step": 90, "twist": [0.5, 0.0, 0.0]}],
}


def test_every_engine_has_one_signature():
    assert set(ENGINES) == {"reference", "batched", "numba"}
    scs = [load_scenario("paper", QUICK), load_scenario("paper", {**QUICK, "communication.tau_s": 0.005})]
    got = {}
    for name in ("reference", "batched", "numba"):
        if name == "numba":
            pytest.importorskip("numba")
        eng = engine(name)
        assert eng is ENGINES[name] and eng.name == name
        res = eng(scs, histories=True)
        assert len(res) == 2 and all(isinstance(r, Result) and r.completed for r in res)
        got[name] = eng(scs)
        assert isinstance(got[name], BatchMetrics) and got[name].p_form.shape == (2,)
        assert got[name].rms_position_error_m.shape == (2, 4) and list(got[name].samples) == [301, 301]
    for name in ("batched", "numba"):
        a, b = got["reference"], got[name]
        assert a.status == b.status
        assert np.allclose(a.p_form, b.p_form, rtol=1e-12, atol=0)
        assert np.allclose(a.rms_position_error_m, b.rms_position_error_m, rtol=1e-12, atol=0)
        assert np.allclose(a.max_position_error_m, b.max_position_error_m, rtol=1e-12, atol=0)
        for x, y in zip(a.resettling_time_s, b.resettling_time_s):
            assert np.allclose(x, y, rtol=1e-12, atol=1e-12, equal_nan=True)


@pytest.mark.parametrize("name", ["numpy", "", None, "Batched"])
def test_an_unknown_engine_is_refused_naming_the_field_and_the_names(name):
    with pytest.raises(ConfigError) as exc:
        engine(name, "--engine")
    assert exc.value.field == "--engine" and exc.value.value == name
    assert "reference, batched, numba" in str(exc.value)


def test_the_numba_engine_refuses_models_before_running():
    pytest.importorskip("numba")
    sc = load_scenario("paper", {"robots.types": "o-u-m-u", "perturbations": [], "time.steps": 50})
    with pytest.raises(ConfigError) as exc:
        ENGINES["numba"].check([sc])
    assert exc.value.field == "robots.types" and "robot 3 is a mecanum" in str(exc.value)
    ENGINES["batched"].check([sc])
    assert ENGINES["batched"]([sc]).status == ["completed"]


def test_callers_route_through_the_engines(monkeypatch, tmp_path):
    """run, studies, analysis and tune call ENGINES (a stand-in engine sees every call)."""
    from mixed_coord.analysis.runs import p_form_batch
    from mixed_coord.commands.run import simulate_with
    from mixed_coord.sim import engines
    from mixed_coord.study.runner import metric_rows

    calls = []
    real = ENGINES["batched"]

    def spy(scenarios, histories=False):
        calls.append((len(scenarios), histories))
        return real(scenarios, histories)

    monkeypatch.setitem(engines.ENGINES, "batched", engines.Engine("batched", spy))
    sc = load_scenario("paper", QUICK)
    assert simulate_with(sc, "batched").completed
    assert metric_rows([sc, sc], "batched")[0]["status"] == "completed"
    assert p_form_batch([sc], "auto").engine == "batched"
    assert calls == [(1, True), (2, False), (1, False)]
    with pytest.raises(ConfigError) as exc:
        simulate_with(sc, "fast")
    assert exc.value.field == "--engine"
    with pytest.raises(ConfigError):
        metric_rows([sc], "fast")
