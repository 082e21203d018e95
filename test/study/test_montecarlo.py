"""Monte Carlo studies: replicate expansion, the 95 % t interval, claims judged with intervals."""

import math

import numpy as np
import pytest

from mixed_coord.core.errors import ConfigError
from mixed_coord.study.montecarlo import claims_with_intervals, grid_means, mean_ci, t975
from mixed_coord.study.spec import load_study

STUDY = """schema_version: 1
name: mc
base: paper
mode: product
{extra}
axes:
  - {{field: time.steps, column: steps, values: [200]}}
  - {{field: perturbations, column: perturbed, values: [[]], labels: [none]}}
  - {{field: communication.loss, column: loss, values: [{{kind: bernoulli, p: 0.3}}], labels: [0.3]}}
  - {{field: communication.topology, column: topology, values: [complete, ring]}}
"""


def study(tmp_path, extra):
    p = tmp_path / "mc.yaml"
    p.write_text(STUDY.format(extra=extra))
    return load_study(str(p))


def test_t_quantiles_and_the_interval_by_hand():
    assert t975(1) == 12.706 and t975(9) == 2.262 and t975(30) == 2.042
    assert abs(t975(99) - 1.9842) < 5e-4 and abs(t975(10_000) - 1.9602) < 5e-4
    m, lo, hi = mean_ci([1.0, 2.0, 3.0, 4.0])
    h = 3.182 * math.sqrt(5 / 3) / 2  # s = sqrt(5/3), n = 4
    assert m == 2.5 and abs(lo - (2.5 - h)) < 1e-12 and abs(hi - (2.5 + h)) < 1e-12
    assert mean_ci([0.3]) == (0.3, 0.3, 0.3)
    assert mean_ci([1.0, math.inf]) == (math.inf, math.inf, math.inf)


def test_replicates_expand_every_grid_point_with_its_seed(tmp_path):
    s = study(tmp_path, "replicates: 3")
    assert len(s.runs) == 6 and s.columns[-2:] == ("replicate", "seed")
    assert [(r.columns["topology"], r.columns["replicate"], r.columns["seed"]) for r in s.runs] == [
        ("complete", 0, 0),
        ("complete", 1, 1),
        ("complete", 2, 2),
        ("ring", 0, 0),
        ("ring", 1, 1),
        ("ring", 2, 2),
    ]
    for r, sc in zip(s.runs, s.scenarios):  # a derived replicate is the scenario loaded with its seed
        full = s.scenario(r)
        assert sc.channels == full.channels and sc.data == full.data
        assert np.array_equal(sc.channels.realisation.arrival, full.channels.realisation.arrival)
    assert not np.array_equal(s.scenarios[0].channels.realisation.arrival, s.scenarios[1].channels.realisation.arrival)
    assert [r.columns["seed"] for r in study(tmp_path, "seeds: [7, 11]").runs] == [7, 11, 7, 11]


@pytest.mark.parametrize(
    "extra,field,text",
    [
        ("replicates: 0", "replicates", "must be an integer, 1 <= replicates <= 100000"),
        ("seeds: [1, 1]", "seeds", "must not repeat a seed"),
        ("seeds: [1, 2]\nreplicates: 3", "replicates", "must equal the number of seeds (2)"),
        ("seeds: [-1]", "seeds", "must be a non-empty list of integers >= 0"),
    ],
)
def test_bad_replicates_are_refused_naming_the_field(tmp_path, extra, field, text):
    with pytest.raises(ConfigError) as exc:
        study(tmp_path, extra)
    assert exc.value.field == field and text in str(exc.value)


def _rows(p):
    """Rows of a tiny paper-like grid: p[(formation, types, topology, tau)] -> list of P per replicate."""
    out = []
    for (f, ty, to, tau), vals in p.items():
        for r, v in enumerate(vals):
            out.append(
                {
                    "formation": f,
                    "types": ty,
                    "topology": to,
                    "tau": tau,
                    "replicate": r,
                    "seed": r,
                    "p_form": v,
                    "status": "completed",
                }
            )
    return out


def test_claims_get_intervals_flips_and_not_significant_cases():
    tops = ["complete", "ring", "none"]
    types = ["u-u-u-u", "o-o-o-o", "u-o-o-u"]
    p = {}
    for ty in types:
        for tau in (0.0, 0.005):
            p[("triangle", ty, "complete", tau)] = [1.0, 1.0, 1.0, 1.0]
            p[("triangle", ty, "none", tau)] = [2.0, 2.1, 1.9, 2.0]
            # ring beats complete in one realisation of one case: that case is not significant
            p[("triangle", ty, "ring", tau)] = [1.5, 1.5, 1.5, 0.9] if ty == "u-o-o-u" else [1.5] * 4
    rows = _rows(p)
    means = grid_means(rows, ["formation", "types", "topology", "tau", "replicate", "seed"])
    assert len(means) == 18 and all(m["replicates"] == 4 for m in means)
    ring = next(m for m in means if m["types"] == "u-o-o-u" and m["topology"] == "ring" and m["tau"] == 0.0)
    assert abs(ring["p_form"] - 1.35) < 1e-12 and ring["p_form_lo"] < 1.0 < ring["p_form_hi"]
    claims = claims_with_intervals(
        rows, ["formation", "types", "topology", "tau", "replicate", "seed"], ["triangle"], types, tops, [0.0, 0.005]
    )
    c1 = claims[0]
    assert c1.support == 1.0 and c1.verdict == "reproduced"  # at the means complete is always best
    assert c1.agreement == [1.0, 1.0, 0.75] and c1.not_significant == [2]
    lo, hi = c1.support_ci
    assert lo < 0.75 <= hi and c1.flips  # 2 of 3 in one realisation: partly
