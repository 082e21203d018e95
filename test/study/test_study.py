import json
import math
import signal
import subprocess
import sys
import time

import pytest
import yaml

from mixed_coord.cli import main
from mixed_coord.core.metrics import p_form
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engine import simulate
from mixed_coord.study.claims import check_claims, spearman, verdict_of
from mixed_coord.study.runner import Journal, read_results_csv
from mixed_coord.study.spec import load_study
from spec_oracle import run as oracle_run

PERT = [{"kind": "drive-away", "robot": 2, "start_step": 50, "stop_step": 120, "twist": [0.5, 0.0, 0.0]}]


def small_study(tmp_path, steps=300, taus=(0.0, 0.03), name="small"):
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump({"time": {"steps": steps}, "perturbations": PERT}))
    st = tmp_path / f"{name}.yaml"
    st.write_text(
        yaml.safe_dump(
            {
                "schema_version": 1,
                "name": name,
                "base": "base.yaml",
                "axes": [
                    {"field": "robots.types", "column": "types", "values": ["u-o-o-u", "o-o-o-o"]},
                    {"field": "communication.topology", "column": "topology", "values": ["ring", "none", "star"]},
                    {"field": "communication.tau_s", "column": "tau", "values": list(taus)},
                ],
            }
        )
    )
    return st


def test_product_study_rows_equal_the_reference_engine(tmp_path):
    st = small_study(tmp_path)
    out = tmp_path / "out"
    assert main(["study", str(st), "--out", str(out), "--quiet", "--batch-size", "5", "--jobs", "2"]) == 0
    rows = read_results_csv(out / "results.csv")
    assert [r["run"] for r in rows] == list(range(12))
    for r in rows[::3]:
        sc = load_scenario(
            str(tmp_path / "base.yaml"),
            {"robots.types": r["types"], "communication.topology": r["topology"], "communication.tau_s": r["tau"]},
        )
        ref = simulate(sc)
        assert math.isclose(r["p_form"], p_form(ref.q, ref.q_ref), rel_tol=1e-12)
        assert r["status"] == "completed" and r["samples"] == 301


def test_a_killed_sweep_resumes_without_losing_or_duplicating_rows(tmp_path):
    st = small_study(tmp_path, steps=1500, taus=(0.0, 0.01, 0.03, 0.05))
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "mixed_coord.cli",
        "study",
        str(st),
        "--out",
        str(out),
        "--quiet",
        "--batch-size",
        "1",
        "--engine",
        "reference",
    ]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            j = out / "runs.jsonl"
            if j.exists() and j.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the sweep wrote nothing within 120 s")
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    done_before = Journal(out / "runs.jsonl").rows
    assert 3 <= len(done_before) < 24
    with open(out / "runs.jsonl", "ab") as fh:  # a torn line, as from a writer killed mid-write
        fh.write(b'{"run_id": "abc", "ind')
    assert main(["study", str(st), "--out", str(out), "--quiet", "--batch-size", "8"]) == 0
    rows = read_results_csv(out / "results.csv")
    assert sorted(r["run"] for r in rows) == list(range(24))
    assert len({r["run_id"] for r in rows}) == 24
    fresh = tmp_path / "fresh"
    assert main(["study", str(st), "--out", str(fresh), "--quiet"]) == 0
    want = {r["run_id"]: r["p_form"] for r in read_results_csv(fresh / "results.csv")}
    for r in rows:
        assert math.isclose(r["p_form"], want[r["run_id"]], rel_tol=1e-12)
    for rid, rec in done_before.items():  # finished rows were kept as they were
        assert rec["metrics"]["p_form"] == next(r["p_form"] for r in rows if r["run_id"] == rid)


def test_a_changed_study_in_an_existing_folder_is_refused(tmp_path, capsys):
    st = small_study(tmp_path, steps=150)
    out = tmp_path / "out"
    assert main(["study", str(st), "--out", str(out), "--quiet"]) == 0
    data = yaml.safe_load(st.read_text())
    data["axes"][2]["values"] = [0.0, 0.02]
    st.write_text(yaml.safe_dump(data))
    capsys.readouterr()
    assert main(["study", str(st), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "holds results of a different study" in err and "--out" in err
    assert len(read_results_csv(out / "results.csv")) == 12  # nothing lost


def test_list_studies_and_bad_study_files(tmp_path, capsys):
    (tmp_path / "l.yaml").write_text(
        yaml.safe_dump(
            {
                "base": "paper",
                "mode": "list",
                "runs": [
                    {"time.steps": 100, "perturbations": [], "communication.tau_s": 0.0},
                    {"time.steps": 100, "perturbations": [], "gains.unicycle.k_x": 0.8},
                ],
            }
        )
    )
    st = load_study(str(tmp_path / "l.yaml"))
    assert len(st.runs) == 2 and set(st.columns) == {
        "time.steps",
        "perturbations",
        "communication.tau_s",
        "gains.unicycle.k_x",
    }
    (tmp_path / "bad.yaml").write_text(
        yaml.safe_dump({"base": "paper", "axes": [{"field": "time.steps", "values": [100, -5]}], "perturbations": []})
    )
    assert main(["study", str(tmp_path / "bad.yaml")]) == 2
    assert "perturbations: invalid value []; unknown key" in capsys.readouterr().err
    (tmp_path / "bad2.yaml").write_text(
        yaml.safe_dump({"base": "paper", "axes": [{"field": "communication.tau_s", "values": [0.0, -1.0]}]})
    )
    assert main(["study", str(tmp_path / "bad2.yaml")]) == 2
    err = capsys.readouterr().err
    assert "(run 1)" in err and "communication.tau_s" in err and ">= 0" in err
    assert main(["study", "no-such-study"]) == 2


def test_study_grid_values_in_exponent_form(tmp_path):
    # '5e-3' is a YAML 1.2 float (a string to PyYAML's YAML 1.1 loader).
    (tmp_path / "e.yaml").write_text(
        "base: paper\naxes:\n  - field: communication.tau_s\n"
        "    values: [0.0, 5e-3, 1E-2]\n  - field: time.steps\n    values: [4e3]\n"
    )
    st = load_study(str(tmp_path / "e.yaml"))
    assert [r.overrides["communication.tau_s"] for r in st.runs] == [0.0, 0.005, 0.01]
    assert [sc.tau_s for sc in st.scenarios] == [0.0, 0.005, 0.01]
    assert [sc.link_delay_steps[0] for sc in st.scenarios] == [0, 1, 1] and st.scenarios[1].steps == 4000


def _grid(pf):
    rows = []
    for (f, ty, to, tau), p in pf.items():
        rows.append({"formation": f, "types": ty, "topology": to, "tau": tau, "p_form": p})
    return rows


TYPES = ["o-o-o-o", "u-u-u-u", "u-o-o-o"]
TOPOS = ["complete", "ring", "star", "none"]
EDGES = {"complete": 6, "ring": 4, "star": 3, "none": 0}


def test_claims_are_reproduced_on_numbers_that_follow_them():
    pf = {}
    for ty in TYPES:
        hom = ty in ("o-o-o-o", "u-u-u-u")
        for to in TOPOS:
            p0 = 1.0 - 0.1 * EDGES[to] + (0.2 if hom else 0.0)
            pf[("triangle", ty, to, 0.0)] = p0
            pf[("triangle", ty, to, 0.005)] = pf.get(("triangle", ty, "none", 0.0), 1.0 + (0.2 if hom else 0)) * 1.01
    claims = check_claims(_grid(pf), ["triangle"], TYPES, TOPOS, (0.0, 0.005))
    assert [c.verdict for c in claims] == ["reproduced"] * 4


def test_claims_are_not_reproduced_on_numbers_that_contradict_them():
    pf = {}
    for ty in TYPES:
        hom = ty in ("o-o-o-o", "u-u-u-u")
        for to in TOPOS:
            p0 = 1.0 + 0.1 * EDGES[to] - (0.2 if hom else 0.0)
            pf[("triangle", ty, to, 0.0)] = p0
            pf[("triangle", ty, to, 0.005)] = p0 * 1.001
    claims = check_claims(_grid(pf), ["triangle"], TYPES, TOPOS, (0.0, 0.005))
    assert [c.verdict for c in claims] == ["not reproduced"] * 4
    assert claims[0].support == 0 and claims[1].support == 0


def test_verdict_thresholds_and_spearman():
    assert (verdict_of(0.75), verdict_of(0.74), verdict_of(0.4), verdict_of(0.39)) == (
        "reproduced",
        "partly",
        "partly",
        "not reproduced",
    )
    assert spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert spearman([6, 4, 3, 3, 0], [1, 2, 3, 3, 5]) == pytest.approx(-1.0)


def test_the_paper_study_end_to_end(tmp_path, capsys):
    out = tmp_path / "study-paper"
    assert main(["study", "paper", "--out", str(out), "--quiet", "--jobs", "2"]) == 0
    text = capsys.readouterr().out
    rows = read_results_csv(out / "results.csv")
    assert len(rows) == 196 and len({r["run_id"] for r in rows}) == 196
    assert {(r["type_id"], r["topology_id"]) for r in rows} == {(a, b) for a in range(1, 8) for b in range(1, 8)}
    for idx in (0, 77, 150, 195):
        r = rows[idx]
        want, _ = oracle_run(r["types"], r["topology"], r["formation"], r["tau"])
        assert math.isclose(r["p_form"], want, rel_tol=1e-9), r
    report = (out / "REPORT.md").read_text()
    for n in range(1, 5):
        assert f"### Claim {n}:" in report
    verdicts = [line for line in text.splitlines() if line[:2] in ("1.", "2.", "3.", "4.")]
    assert len(verdicts) == 4 and all(("reproduced" in v or "partly" in v) for v in verdicts)
    for name in (
        "fig3_trajectories",
        "fig4_pform_delay_free",
        "fig5_6_slices",
        "fig7_pform_delayed",
        "fig_delay_change",
        "fig_time_series",
    ):
        assert (out / f"{name}.png").stat().st_size > 10_000 and (out / f"{name}.svg").exists()
    # A rerun finds every run done and only rewrites the report.
    assert main(["study", "paper", "--out", str(out), "--quiet", "--no-report"]) == 0
    assert read_results_csv(out / "results.csv") == rows


def test_plot_and_animate_commands(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "--set", "time.steps=200", "--set", "perturbations=[]", "--out", str(out)]) == 0
    assert main(["plot", str(out / "result.npz"), "--out", str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").stat().st_size > 10_000
    assert main(["animate", str(out / "result.npz"), "--out", str(tmp_path / "a.gif"), "--quiet", "--speed", "1"]) == 0
    from PIL import Image

    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames >= 10
    capsys.readouterr()
    assert main(["animate", str(out / "result.npz"), "--out", str(tmp_path / "a.avi")]) == 2
    assert "must end in .gif or .mp4" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "missing.npz")]) == 2


@pytest.mark.ros
def test_study_ros_check_runs_grid_points_through_the_graph(tmp_path, capsys):
    st = small_study(tmp_path, steps=200, taus=(0.0, 0.03))
    out = tmp_path / "out"
    assert main(["study", str(st), "--out", str(out), "--quiet", "--ros", "--ros-sample", "2"]) == 0
    checks = json.loads((out / "ros_check.json").read_text())
    assert [c["run"] for c in checks] == [0, 11]
    for c in checks:
        assert c["max_abs_diff"] <= 1e-12 and math.isclose(c["p_ros"], c["p_in_process"], rel_tol=1e-12)
        assert (out / c["bag"] / "metadata.yaml").is_file()
    assert "largest difference from in-process" in capsys.readouterr().out


def test_results_csv_rewritten_batch_by_batch_equals_one_written_at_once(tmp_path):
    """The runner re-renders only new rows (all of them when a metric column first appears); the file it writes
    after every batch is the one written from the whole journal, by an independent writer."""
    import csv
    import io

    from mixed_coord.study.runner import ResultsTable

    study = load_study(str(small_study(tmp_path)))

    def by_hand(rows):  # the format: study columns, metric columns in order of first appearance, message last
        cols = []
        for r in rows:
            cols += [k for k in r["metrics"] if k not in cols and k != "message"]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["run", "run_id", *study.columns, *cols, "message"])
        for r in sorted(rows, key=lambda r: r["index"]):
            vals = [r["index"], r["run_id"], *(r["columns"].get(c, "") for c in study.columns)]
            vals += [r["metrics"].get(c, "") for c in cols] + [r["metrics"].get("message", "")]
            w.writerow([repr(v) if isinstance(v, float) else ("" if v is None else v) for v in vals])
        return buf.getvalue()

    runs = list(reversed(study.runs))  # recorded out of order, as batches finish
    recs = []
    for n, r in enumerate(runs):
        metrics = {"p_form": 0.1 * n + 1 / 3, "status": "completed", "samples": 301}
        if n >= 5:  # a column that appears only in later batches, and a message
            metrics["settle_1_fleet_max_s"] = None if n == 7 else 2.0 / (n + 1)
        if n == 9:
            metrics = {"message": 'diverged, "robot 2"', **metrics, "status": "diverged"}
        recs.append({"run_id": r.run_id, "index": r.index, "columns": r.columns, "metrics": metrics})
    table, journal = ResultsTable(study), {}
    for a in range(0, len(recs), 4):
        journal.update({rec["run_id"]: rec for rec in recs[a : a + 4]})
        assert table.text(journal) == by_hand(list(journal.values()))
    assert len(by_hand(recs).splitlines()) == 1 + len(study.runs) == 13
