"""Runs, studies, analyses and launches that would not fit in memory (or on disk) are refused up front:
exit status 2, one line naming the field, the estimate and the limit, nothing written or started."""

import os
import subprocess
import sys

import pytest

from mixed_coord.cli import main
from mixed_coord.core import memory

ENV = memory.MEMORY_LIMIT_ENV


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("mixed-coord: error: ")
    return err[0]


def test_two_hundred_million_steps_are_refused_at_once_against_the_machine():
    # The machine's own limit (the variable unset); on a machine with more memory than this needs, more steps.
    steps = 200_000_000
    while memory.scenario_estimate(steps, 4, 12).total <= memory.SAFETY_FRACTION * (memory.available_bytes() or 0):
        steps *= 10
    env = {k: v for k, v in os.environ.items() if k != ENV}
    # The timeout bounds the wait: refused before any table is built, the command ends in about a second.
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "run", "--set", f"time.steps={steps}"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and p.stdout == "", p.stderr
    msg = lines[0]
    assert msg.startswith(
        f"mixed-coord: error: --set time.steps: time.steps: invalid value {steps}; building the scenario needs about "
    )
    assert "reference tables " in msg and " GiB are available (" in msg and "at most 80 % of it" in msg
    assert ENV not in msg


def test_run_refused_under_a_small_limit_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(ENV, "50M")
    out = tmp_path / "o"
    assert main(["run", "--set", "time.steps=200000", "--out", str(out)]) == 2
    msg = one_error_line(capsys)
    assert "time.steps: invalid value 200000; building the scenario needs about" in msg
    assert "but 50 MiB are available (MIXED_COORD_MEMORY_LIMIT=50M)" in msg and "(use fewer steps or robots)" in msg
    assert not out.exists()
    # the engine's own check: tables that fit, a Result and histories that do not
    monkeypatch.setenv(ENV, "30M")
    assert main(["run", "--set", "time.steps=20000", "--out", str(out)]) == 2
    msg = one_error_line(capsys)
    assert "time.steps: invalid value 20000; the run needs about" in msg and "member Results" in msg
    assert not out.exists()


def test_a_bad_limit_is_one_line_naming_the_variable(monkeypatch, capsys):
    monkeypatch.setenv(ENV, "lots")
    assert main(["run", "--set", "time.steps=400", "--set", "perturbations=[]"]) == 2
    assert one_error_line(capsys) == (
        "mixed-coord: error: environment: MIXED_COORD_MEMORY_LIMIT: invalid value "
        "'lots'; must be a size: bytes, or a number with a suffix K, M, G or T "
        "(powers of 1024), e.g. 2G or 512M"
    )


def test_a_study_with_a_huge_grid_point_is_refused_before_its_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(ENV, "50M")
    f = tmp_path / "big.yaml"
    f.write_text(
        "schema_version: 1\nname: big\nbase: paper\naxes:\n  - field: time.steps\n    values: [6000, 200000]\n"
    )
    out = tmp_path / "o"
    assert main(["study", str(f), "--out", str(out), "--quiet"]) == 2
    msg = one_error_line(capsys)
    assert f"{f} (run 1): time.steps: invalid value 200000; building the scenario needs about" in msg
    assert not out.exists()


def test_a_study_whose_grid_points_hold_too_many_references_together_is_refused(tmp_path, monkeypatch, capsys):
    # Thirty sampling times: thirty references of 20001 samples, 5.04 MiB each; any one fits, not all.
    monkeypatch.setenv(ENV, "30M")
    f = tmp_path / "ts.yaml"
    f.write_text(
        "schema_version: 1\nname: ts\nbase: paper\naxes:\n  - field: time.ts_s\n"
        f"    values: [{', '.join(str(0.01 + 1e-5 * i) for i in range(30))}]\n"
        "  - field: time.steps\n    values: [20000]\n"
    )
    assert main(["study", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    msg = one_error_line(capsys)
    assert msg.startswith(
        f"mixed-coord: error: {f}: axes: invalid value '30 grid points'; holding every grid "
        "point's reference needs about "
    )
    assert "5 distinct references 25.2 MiB" in msg and msg.endswith("(use fewer grid points or steps)")
    assert not (tmp_path / "o").exists()


def test_a_study_whose_batches_do_not_fit_is_refused_before_its_folder(tmp_path, monkeypatch, capsys):
    # Every grid point fits alone (16.6 MiB of tables); twenty lossy members in one batch do not.
    monkeypatch.setenv(ENV, "30M")
    f = tmp_path / "lossy.yaml"
    f.write_text(
        "schema_version: 1\nname: lossy\nbase: paper\naxes:\n  - field: coupling.k_x\n"
        f"    values: [{', '.join(str(0.01 * i) for i in range(1, 21))}]\n"
        "  - field: time.steps\n    values: [20000]\n"
        "  - field: communication.loss\n    values: [{kind: bernoulli, p: 0.1}]\n"
    )
    out = tmp_path / "o"
    assert main(["study", str(f), "--out", str(out), "--quiet"]) == 2
    msg = one_error_line(capsys)
    assert msg.startswith(f"mixed-coord: error: {f}: time.steps: invalid value 20000; the study needs about ")
    assert "held-sample tables" in msg and "channel realisations" in msg
    assert msg.endswith("(use fewer steps, a smaller --batch-size or fewer --jobs)")
    assert not out.exists()


def test_analyze_is_refused_by_the_scenario_or_by_its_own_estimate(monkeypatch, capsys):
    monkeypatch.setenv(ENV, "50M")
    assert main(["analyze", "--set", "time.steps=200000"]) == 2
    assert "time.steps: invalid value 200000; building the scenario needs" in one_error_line(capsys)
    monkeypatch.setenv(ENV, "30M")  # the tables fit (13 MiB), two theorem runs' Results do not
    assert main(["analyze", "--set", "time.steps=20000", "--skip", "linear,margin,check,sensitivity"]) == 2
    msg = one_error_line(capsys)
    assert "time.steps: invalid value 20000; the analysis needs about" in msg and "theorem runs' Results" in msg
    assert main(["analyze", "--set", "time.steps=20000"]) == 2  # all parts: the margin check runs are largest
    assert "margin check runs" in one_error_line(capsys)
    monkeypatch.setenv(ENV, "2G")
    assert main(["analyze", "--check-steps", "5000000", "--skip", "theorems,linear,sensitivity"]) == 2
    msg = one_error_line(capsys)
    assert "--check-steps: invalid value 5000000; the analysis needs about" in msg and "margin check runs" in msg
    monkeypatch.setenv(ENV, "1G")
    assert main(["analyze", "--grid", "1000000", "--set", "time.steps=200000", "--set", "perturbations=[]"]) == 2
    msg = one_error_line(capsys)
    assert "--grid: invalid value 1000000; the analysis needs about" in msg and "frozen-time blocks" in msg


def test_tune_with_too_many_grid_points_names_points(monkeypatch, capsys):
    monkeypatch.setenv(ENV, "50M")
    assert main(["tune", "--points", "30"]) == 2
    msg = one_error_line(capsys)
    assert "--points: invalid value 30; the tuning needs about" in msg and "scenario variants" in msg


def test_launch_is_refused_before_any_folder_or_node(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    monkeypatch.setenv(ENV, "50M")
    assert main(["launch", "--set", "time.steps=200000", "--out", str(out)]) == 2
    assert "time.steps: invalid value 200000; building the scenario needs" in one_error_line(capsys)
    assert not out.exists()
    # the tables fit, six node processes do not
    monkeypatch.setenv(ENV, "300M")
    assert main(["launch", "--set", "time.steps=400", "--set", "perturbations=[]", "--out", str(out)]) == 2
    msg = one_error_line(capsys)
    assert msg.startswith("mixed-coord: error: launch: time.steps: invalid value 400; the launch needs about ")
    assert "6 node processes' interpreters 576 MiB" in msg
    assert not out.exists()


def test_launch_is_refused_when_the_bag_would_not_fit_on_disk(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(ENV, "64G")
    out = tmp_path / "run"
    monkeypatch.setattr(memory, "free_disk", lambda folder: memory.Limit(2 * 2**20, f"free disk space at {folder}"))
    assert main(["launch", "--set", "time.steps=6000", "--out", str(out)]) == 2
    msg = one_error_line(capsys)
    assert msg.startswith(
        "mixed-coord: error: launch: time.steps: invalid value 6000; the launch's output needs about "
    )
    assert "bag " in msg and "result.npz " in msg and f"2 MiB are free (free disk space at {out})" in msg
    assert "at most 90 % of it" in msg and not out.exists()


@pytest.mark.parametrize("argv", [["run"], ["analyze", "--skip", "theorems,linear,margin,check"]])
def test_ordinary_commands_pass_the_checks_on_this_machine(argv, monkeypatch, capsys):
    monkeypatch.delenv(ENV, raising=False)
    assert main([*argv, "--set", "time.steps=800", "--set", "perturbations=[]"]) == 0
