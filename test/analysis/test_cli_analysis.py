"""`mixed-coord analyze` and `mixed-coord tune` on the command line: output, JSON, exit codes and messages."""

import json

import numpy as np
import pytest

from mixed_coord.cli import main

SHORT = [
    "--set",
    "time.steps=300",
    "--set",
    "perturbations=[{kind: drive-away, robot: 2, start_step: 100, stop_step: 150, twist: [0.5, 0, 0]}]",
]


def test_analyze_prints_report_and_writes_json(tmp_path, capsys):
    out = tmp_path / "a.json"
    rc = main(
        [
            "analyze",
            *SHORT,
            "--grid",
            "3",
            "--max-delay",
            "5",
            "--laws",
            "paper,consensus",
            "--check-steps",
            "300",
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "Theorem 1's identity" in text and "HOLDS" in text and "Theorem 2's identity" in text and "FAILS" in text
    assert (
        "monodromy" in text
        and "frozen time (extra information" in text
        and "Delay margin" in text
        and "drive-away or push at 0.5 m/s" in text
    )
    data = json.loads(out.read_text())
    assert data["theorems"]["theorem1"]["holds"] is True
    assert [m["law"] for m in data["margins"]] == ["paper", "consensus"]
    assert len(data["linear"]["rho"]) == 3 and data["linear"]["rho_max"] < 1.0
    rows = data["sensitivity"]["rows"]
    # paper types o-u-u-o: drive-aways ±x for all four robots, ±y for the two omni robots; pushes ±x, ±y for all
    assert len(rows) == 4 * 2 + 2 * 2 + 16
    assert {(r["robot"], r["direction"]) for r in rows if r["kind"] == "drive-away"} == {
        (i, d) for i in (1, 2, 3, 4) for d in ("+x", "-x")
    } | {(i, d) for i in (1, 4) for d in ("+y", "-y")}
    assert not list(tmp_path.glob(".*tmp"))


def test_analyze_out_writes_report_and_figures(tmp_path, capsys):
    rc = main(["analyze", *SHORT, "--grid", "2", "--skip", "margin,sensitivity", "--out", str(tmp_path / "o")])
    assert rc == 0
    names = {p.name for p in (tmp_path / "o").iterdir()}
    assert {"report.txt", "analysis.json", "analysis_energy.png", "analysis_rho.png"} <= names


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["analyze", "--max-delay", "-1"], "--max-delay: invalid value -1; must be an integer >= 0"),
        (["analyze", "--grid", "x"], "--grid: invalid value 'x'; must be an integer >= 1"),
        (["analyze", "--laws", "consensos"], "--laws: invalid value 'consensos'; allowed: consensus"),
        (["analyze", "--skip", "margins"], "--skip: invalid value 'margins'; allowed: theorems, linear, margin"),
        (["tune", "--law", "bogus"], "--law: invalid value 'bogus'; allowed coupling laws"),
        (["tune", "--cases", "pull"], "--cases: invalid value 'pull'; allowed: own, push"),
        (["tune", "--kx-range", "5,1"], "--kx-range: invalid value '5,1'; must be LO,HI with 0 < LO < HI"),
        (["tune", "--points", "1"], "--points: invalid value 1; must be an integer >= 2"),
        (["analyze", "--set", "coupling.law=nope"], "coupling.law: invalid value 'nope'"),
    ],
)
def test_bad_options_exit_2_with_one_message(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mixed-coord: error: ") and needle in err[0]


def test_tune_reports_gains_and_comparison(tmp_path, capsys):
    out = tmp_path / "t.json"
    rc = main(["tune", *SHORT, "--points", "2", "--rounds", "1", "--cases", "push", "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "chosen gains:" in text and "no coupling (k=0)" in text and "scenario's gains:" in text
    data = json.loads(out.read_text())
    assert data["best"]["mean_p_form"] <= data["uncoupled"]["mean_p_form"]
    assert len(data["cases"]) == 16


def test_tune_runs_every_law_batched_equal_to_the_reference_engine():
    from mixed_coord.analysis.runs import p_form_batch
    from mixed_coord.core.scenario import load_scenario

    scs = [
        load_scenario(
            "paper", {"time.steps": 60, "perturbations": [], "coupling.law": law, "communication.tau_s": 0.02}
        )
        for law in ("paper", "consensus", "consensus-saturated")
    ]
    a, b = p_form_batch(scs), p_form_batch(scs, engine="reference")
    assert a.engine == "batched" and b.engine == "reference"
    assert np.allclose(a.p_form, b.p_form, rtol=1e-12, atol=0) and len(set(a.p_form.tolist())) == 3
