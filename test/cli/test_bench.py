"""``mixed-coord bench --processes N``: the engines timed in N fresh processes, merged per case."""

import json
import statistics

import pytest

from mixed_coord.benchmarks import case_key, merge_processes
from mixed_coord.cli import main


def _case(engine, median_s, seconds, B=1, m=4, **kw):
    rate = B * m * 100 / median_s
    return {"engine": engine, "B": B, "m": m, "median_s": median_s, "seconds": seconds, "robot_steps_per_s": rate, **kw}


def test_merge_takes_the_median_of_the_processes_medians_per_case():
    runs = [
        [_case("reference", 0.10, [0.09, 0.10, 0.11]), _case("batched-numpy", 0.02, [0.02], B=196)],
        [_case("reference", 0.30, [0.30, 0.31, 0.29]), _case("batched-numpy", 0.05, [0.05], B=196)],
        [_case("reference", 0.12, [0.12, 0.12, 0.13]), _case("batched-numpy", 0.01, [0.01], B=196)],
    ]
    ref, bat = merge_processes(runs)
    assert ref["engine"] == "reference" and ref["process_medians_s"] == [0.10, 0.30, 0.12]
    assert ref["median_s"] == 0.12 and ref["seconds"] == [0.09, 0.10, 0.11, 0.30, 0.31, 0.29, 0.12, 0.12, 0.13]
    assert ref["robot_steps_per_s"] == pytest.approx(400 / 0.12, rel=1e-12)
    assert bat["B"] == 196 and bat["median_s"] == 0.02 and bat["robot_steps_per_s"] == pytest.approx(196 * 400 / 0.02)
    # cases are told apart by every field that names them, not by the engine alone
    one = [_case("batched-numpy", 0.1, [0.1], pairs="all"), _case("batched-numpy", 0.2, [0.2], pairs="edges")]
    two = merge_processes([one])
    assert [c["median_s"] for c in two] == [0.1, 0.2]


def test_bench_in_two_processes_reports_every_case_of_one(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bench", "--quick", "--no-ros", "--processes", "2", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.count("engines: process ") == 2 and "processes' medians" in text
    data = json.loads(out.read_text())
    assert data["processes"] == 2
    rows = [r for r in data["results"] if "median_s" in r]
    names = {case_key(r) for r in rows}
    assert len(names) == len(rows) and ("reference", 1, 4, "complete", None, None) in names
    assert any(r["engine"] == "batched-numpy" and r.get("what") for r in rows)  # the paper study
    for r in rows:
        assert len(r["process_medians_s"]) == 2
        assert r["median_s"] == statistics.median(r["process_medians_s"])
        assert min(r["process_medians_s"]) <= r["median_s"] <= max(r["process_medians_s"])


def test_zero_processes_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--processes", "0"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--processes: invalid value '0': must be an integer >= 1" in err and "Traceback" not in err
