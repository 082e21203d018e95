"""The beyond study: the shipped file, a small beyond-style sweep with its report, computed verdicts and margins."""

import json
import math

import numpy as np
import yaml

from mixed_coord.cli import main
from mixed_coord.core.metrics import p_form
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engine import simulate
from mixed_coord.study.runner import read_results_csv
from mixed_coord.study.spec import load_study


def test_the_shipped_beyond_study_is_the_issue_grid():
    st = load_study("beyond")
    assert len(st.runs) == 2 * 7 * 7 * 2 * 5 * 3 and st.report == "beyond"
    cols = {c: sorted({r.columns[c] for r in st.runs}, key=str) for c in ("coupling", "tau", "loss")}
    assert cols["coupling"] == ["consensus", "paper"]
    assert sorted(cols["tau"]) == [0.0, 0.005, 0.05, 0.2, 0.5]  # 0, 0.5, 5, 20, 50 Ts
    assert sorted(cols["loss"]) == [0.0, 0.1, 0.3]
    sc = st.scenarios[
        [r.columns for r in st.runs].index(
            {
                "formation": "platoon",
                "types": "u-o-o-u",
                "type_id": 4,
                "topology": "ring",
                "topology_id": 3,
                "coupling": "consensus",
                "tau": 0.2,
                "loss": 0.3,
            }
        )
    ]
    assert sc.coupling_law == "consensus" and sc.link_delay_steps == (20,) * 8
    assert sc.channels.random and all(lc.loss.p == 0.3 for lc in sc.channels.links)


def small_beyond(tmp_path):
    base = tmp_path / "base.yaml"
    base.write_text(
        yaml.safe_dump(
            {
                "time": {"steps": 1000},
                "reference": {"path": {"kind": "circle", "radius_m": 1.5, "period_s": 10.0}},
                "perturbations": [
                    {"kind": "drive-away", "robot": 2, "start_step": 200, "stop_step": 260, "twist": [0.5, 0.0, 0.0]}
                ],
            }
        )
    )
    st = tmp_path / "small-beyond.yaml"
    st.write_text(
        yaml.safe_dump(
            {
                "schema_version": 1,
                "name": "small-beyond",
                "base": "base.yaml",
                "report": "beyond",
                "axes": [
                    {
                        "field": "reference.formation",
                        "column": "formation",
                        "values": [{"kind": "triangle"}],
                        "labels": ["triangle"],
                    },
                    {"field": "robots.types", "column": "types", "values": ["o-o-o-o", "u-u-u-u", "o-u-u-o"]},
                    {"field": "communication.topology", "column": "topology", "values": ["complete", "ring", "none"]},
                    {"field": "coupling.law", "column": "coupling", "values": ["paper", "consensus"]},
                    {"field": "communication.tau_s", "column": "tau", "values": [0.0, 0.005, 0.05]},
                    {
                        "field": "communication.loss",
                        "column": "loss",
                        "values": ["none", {"kind": "bernoulli", "p": 0.3}],
                        "labels": [0.0, 0.3],
                    },
                ],
            }
        )
    )
    return st


def test_small_beyond_study_report(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["study", str(small_beyond(tmp_path)), "--out", str(out), "--quiet", "--jobs", "2"]) == 0
    text = capsys.readouterr().out
    rows = read_results_csv(out / "results.csv")
    assert len(rows) == 3 * 3 * 2 * 3 * 2
    # one row, independently: the reference engine on the same grid point
    r = next(
        r
        for r in rows
        if r["types"] == "o-u-u-o"
        and r["topology"] == "ring"
        and r["coupling"] == "consensus"
        and r["tau"] == 0.05
        and r["loss"] == 0.3
    )
    st = load_study(str(tmp_path / "small-beyond.yaml"))
    sc = st.scenarios[r["run"]]
    assert sc.coupling_law == "consensus" and sc.channels.random
    ref = simulate(sc)
    assert math.isclose(r["p_form"], p_form(ref.q, ref.q_ref), rel_tol=1e-12)
    # the verdict of claim 1 for each coupling, recomputed from results.csv
    report = (out / "REPORT.md").read_text()
    for c in ("paper", "consensus"):
        best = 0
        for ty in ("o-o-o-o", "u-u-u-u", "o-u-u-o"):
            vals = {
                x["topology"]: x["p_form"]
                for x in rows
                if x["coupling"] == c and x["types"] == ty and x["tau"] == 0.0 and x["loss"] == 0.0
            }
            best += min(vals, key=vals.get) == "complete"
        assert f"complete is the best topology in {best} of 3 cases" in report
        assert f"### `{c}`, claim 4:" in report
    assert "1. with every robot communicating" in text and "consensus" in text.splitlines()[-5]
    stored = json.loads((out / "margins.json").read_text())
    assert stored["fingerprint"] == load_study(str(tmp_path / "small-beyond.yaml")).fingerprint
    margins = stored["margins"]
    assert {(m["coupling"], m["topology"]) for m in margins} == {
        (c, t) for c in ("paper", "consensus") for t in ("complete", "ring")
    }
    paper = [m for m in margins if m["coupling"] == "paper"]
    assert all(m["margin_samples"] is None for m in paper)  # vanishes to first order: no margin
    cons = [m for m in margins if m["coupling"] == "consensus"]
    assert all("separates" in m for m in cons)
    for name in ("fig_pform_vs_delay", "fig_pform_vs_loss", "fig_delay_margins"):
        assert (out / f"{name}.png").stat().st_size > 10_000
    assert np.isfinite([r["p_form"] for r in rows]).all()


def test_beyond_scenarios_load_from_the_preset():
    sc = load_scenario("paper", {"coupling.law": "consensus", "communication.loss": {"kind": "bernoulli", "p": 0.1}})
    assert sc.channels.realisation.arrival.shape == (12, 6000)
