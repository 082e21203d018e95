import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from mixed_coord.cli import main
from mixed_coord.core.metrics import p_form
from mixed_coord.core.resources import config_dir
from mixed_coord.core.scenario import load_scenario
from mixed_coord.sim.engine import simulate
from mixed_coord.sim.result import Result

SHORT = [
    "--set",
    "time.steps=400",
    "--set",
    "perturbations=[{kind: drive-away, robot: 2, start_step: 100, stop_step: 150, twist: [0.5, 0, 0]}]",
]


def test_run_prints_table_and_writes_result_and_summary(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(
        [
            "run",
            "--types",
            "u-o-o-u",
            "--topology",
            "ring",
            "--formation",
            "platoon",
            "--tau",
            "0.005",
            "--out",
            str(out),
            *SHORT,
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "P_T^form = " in text and "types u-o-o-u, topology ring, formation platoon, tau 0.005 s" in text
    summary = json.loads((out / "summary.json").read_text())
    sc = load_scenario(
        "paper",
        {
            "robots.types": "u-o-o-u",
            "communication.topology": "ring",
            "reference.formation": {"kind": "platoon"},
            "communication.tau_s": 0.005,
            "time.steps": 400,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 100, "stop_step": 150, "twist": [0.5, 0, 0]}
            ],
        },
    )
    r = simulate(sc)
    assert math.isclose(summary["p_form"], p_form(r.q, r.q_ref), rel_tol=1e-12)
    assert summary["engine"] == "batched"
    assert summary["types"] == "u-o-o-u" and summary["status"] == "completed"
    assert len(summary["rms_position_error_m"]) == 4 and summary["resettling_time_s"][0]["robot"] == 2
    assert np.allclose(Result.load(out / "result.npz").q, r.q, atol=1e-12, rtol=0)
    assert (
        main(
            [
                "run",
                "--types",
                "u-o-o-u",
                "--topology",
                "ring",
                "--formation",
                "platoon",
                "--tau",
                "0.005",
                "--engine",
                "reference",
                "--json",
                *SHORT,
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["p_form"] == p_form(r.q, r.q_ref)
    assert load_scenario(str(out / "scenario.yaml")).data == sc.data


def test_scenario_show_output_runs_unchanged(tmp_path, capsys):
    assert main(["scenario", "show", "paper"]) == 0
    f = tmp_path / "shown.yaml"
    f.write_text(capsys.readouterr().out)
    assert main(["run", str(f), "--json"]) == 0
    from_show = json.loads(capsys.readouterr().out)["p_form"]
    assert main(["run", "paper", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["p_form"] == from_show


@pytest.mark.parametrize(
    "argv, expect",
    [
        (["run", "--tau", "-0.01"], "--tau: invalid value '-0.01'"),
        (["run", "--tau", "abc"], "--tau: invalid value 'abc'"),
        (["run", "--types", "u-x-o-o"], "--types: robots.types: invalid value 'u-x-o-o'"),
        (["run", "--types", "u-o-o"], "robots.initial_offsets_m"),
        (["run", "--topology", "rign"], "did you mean 'ring'"),
        (["run", "--formation", "triangel"], "did you mean 'triangle'"),
        (["run", "--set", "time.ts_s=0"], "--set time.ts_s: time.ts_s: invalid value 0; must be > 0"),
        (["run", "--set", "time.steps=-5"], "time.steps: invalid value -5; must be > 0"),
        (["run", "--set", "gains.unicycle.k_x=.nan"], "must be finite"),
        (["run", "--set", "nonsense"], "must be FIELD=VALUE"),
        (["run", "no-such-scenario"], "not a built-in scenario"),
        (["scenario", "show", "nope.yaml"], "cannot be read"),
    ],
)
def test_bad_options_exit_2_with_one_clear_message(argv, expect, capsys):
    with pytest.raises(SystemExit) if expect.startswith("--tau: invalid value") else _nullcontext() as ctx:
        rc = main(argv)
    if ctx is not None and hasattr(ctx, "value"):
        rc = ctx.value.code
    err = capsys.readouterr().err
    assert rc == 2
    assert expect in err, err
    assert "Traceback" not in err


class _nullcontext:
    def __enter__(self):
        return None

    def __exit__(self, *a):
        return False


@pytest.mark.parametrize(
    "content, expect",
    [
        ("time: {ts_s: 0.01\n", "not valid YAML at line"),
        ("time:\n  ts_s: -1\n", "time.ts_s: invalid value -1"),
        ("models:\n  omni3: {alpha_rad: 0}\n", "models.omni3.alpha_rad: invalid value 0"),
        ("communication:\n  topology: {robots: 4, edges: [[1, 9]]}\n", "must name a robot 1..4"),
        ("robots:\n  typs: u-u-u-u\n", "did you mean 'types'"),
    ],
)
def test_bad_files_through_a_real_process(tmp_path, content, expect):
    f = tmp_path / "bad.yaml"
    f.write_text(content)
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "run", str(f)], capture_output=True, text=True, timeout=60
    )
    assert p.returncode == 2
    assert expect in p.stderr and str(f) in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_diverged_run_exits_1_and_keeps_the_partial_result(tmp_path, capsys):
    out = tmp_path / "d"
    rc = main(
        [
            "run",
            "--set",
            "gains.omni.k_x=250",
            "--set",
            "perturbations=[]",
            "--set",
            "time.steps=300",
            "--out",
            str(out),
        ]
    )
    assert rc == 1
    text = capsys.readouterr().out
    assert "diverged" in text and "robot 1 diverged at t = " in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged" and math.isfinite(summary["p_form"])
    assert Result.load(out / "result.npz").q.shape[0] < 301


def test_help_and_unknown_command(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_run_coupling_and_loss_options(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(
        [
            "run",
            "--coupling",
            "consensus-saturated",
            "--loss",
            "0.25",
            "--tau",
            "0.02",
            "--engine",
            "reference",
            "--out",
            str(out),
            *SHORT,
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "coupling consensus-saturated, loss bernoulli" in text
    sc = load_scenario(
        "paper",
        {
            "coupling.law": "consensus-saturated",
            "communication.tau_s": 0.02,
            "communication.loss": {"kind": "bernoulli", "p": 0.25},
            "time.steps": 400,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 100, "stop_step": 150, "twist": [0.5, 0, 0]}
            ],
        },
    )
    ref = simulate(sc)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["coupling_law"] == "consensus-saturated"
    assert math.isclose(summary["p_form"], p_form(ref.q, ref.q_ref), rel_tol=1e-12)
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "run", "--coupling", "synchron"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "--coupling: coupling.law: invalid value 'synchron'" in p.stderr
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "run", "--loss", "1.5"], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 2 and "--loss: invalid value '1.5': must be a probability in [0, 1]" in p.stderr


def test_set_reads_yaml_1_2_exponent_floats(capsys):
    # PyYAML's YAML 1.1 reads '5e-3' as a string ("must be a number"); --set reads YAML 1.2 floats.
    assert main(["run", "--set", "communication.tau_s=5e-3", *SHORT, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    sc = load_scenario(
        "paper",
        {
            "communication.tau_s": 0.005,
            "time.steps": 400,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 100, "stop_step": 150, "twist": [0.5, 0, 0]}
            ],
        },
    )
    r = simulate(sc)
    assert summary["tau_s"] == 0.005 and summary["p_form"] == p_form(r.q, r.q_ref)


def _passwd_like(n):
    lines, i = [], 0
    while sum(len(x) + 1 for x in lines) < n:
        lines.append(f"user{i}:x:{1000 + i}:{1000 + i}:User {i}:/home/user{i}:/bin/bash")
        i += 1
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "content",
    [
        _passwd_like(5000),  # one long plain scalar
        "lorem ipsum dolor sit amet " * 190,  # prose
        "? " + "k" * 5000 + "\n: 1\nrobots: 4\n",  # a mapping with a 5000-character key
        "robots: 4\nedges: [" + "[1, 2], " * 700 + "\n",  # malformed YAML
    ],
    ids=["passwd", "prose", "long-key", "malformed"],
)
def test_a_long_non_topology_file_gives_one_short_line(tmp_path, content):
    f = tmp_path / "topo.txt"
    f.write_text(content)
    assert len(content) >= 5000
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "run", "--topology", str(f)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and p.stdout == ""
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and len(lines[0].replace(str(f), "FILE")) < 300, p.stderr  # tmp paths vary in length
    assert lines[0].startswith(f"mixed-coord: error: {f}: ") and "Traceback" not in p.stderr


def test_a_shortened_paper_run_says_how_to_proceed_and_the_hint_works(capsys):
    paper = str(config_dir() / "paper.yaml")
    assert main(["run", paper, "--set", "time.steps=1000"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "perturbations[0].start_step: invalid value [1500, 1700]" in err and "<= 1000" in err
    suggested = re.findall(r"--set '([^']*)'", err)
    assert suggested[0] == "perturbations=[]" and len(suggested) == 2
    for value in suggested:  # every suggestion, as printed, gives a run that completes
        assert main(["run", paper, "--set", "time.steps=1000", "--set", value, "--json"]) == 0, value
        summary = json.loads(capsys.readouterr().out)
        assert summary["status"] == "completed" and summary["samples"] == 1001
    # The moved drive-away really is in the run: robot 2 goes off, so its error exceeds the unperturbed one.
    sc = load_scenario(paper, {"time.steps": 1000, "perturbations": []})
    moved = load_scenario(
        paper,
        {
            "time.steps": 1000,
            "perturbations": [
                {"kind": "drive-away", "robot": 2, "start_step": 250, "stop_step": 450, "twist": [0.5, 0.0, 0.0]}
            ],
        },
    )
    assert load_scenario(paper, {"time.steps": 1000, "perturbations": yaml_value(suggested[1])}) == moved
    assert p_form(simulate(moved).q, moved.reference.q_ref) > p_form(simulate(sc).q, sc.reference.q_ref)


def yaml_value(assignment):
    from mixed_coord.core.io import load_yaml

    return load_yaml(assignment.split("=", 1)[1])


def test_launch_refuses_a_graph_larger_than_the_limit_before_starting_anything(tmp_path):
    from mixed_coord.commands.launch import ROBOTS_PER_CORE, max_robots

    assert max_robots(2) == 2 * ROBOTS_PER_CORE == 32 and max_robots(0) == ROBOTS_PER_CORE
    out = tmp_path / "run"
    want = "robots.types: invalid value '4 robots'; --max-robots allows at most 3"
    p = subprocess.run(
        [sys.executable, "-m", "mixed_coord.cli", "launch", "paper", "--out", str(out), "--max-robots", "3"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [f"mixed-coord: error: launch: {want}"], p.stderr
    assert not out.exists()  # refused up front: no folder, no node
    # one process per robot: 16 robots per core; composed (the default above 4 robots): 128 per core
    for m, layout, text in (
        (max_robots() + 1, ["--robots-per-process", "1"], "with one process per robot (--robots-per-process 1)"),
        (max_robots(composed=True) + 1, [], "composed graphs of more than 128 robots per core"),
    ):
        offs = "[" + ", ".join("[0.0, 0.0]" for _ in range(m)) + "]"
        p = subprocess.run(
            [
                sys.executable,
                "-m",
                "mixed_coord.cli",
                "launch",
                "paper",
                "--types",
                "-".join("u" for _ in range(m)),
                "--topology",
                "ring",
                "--set",
                f"robots.initial_offsets_m={offs}",
                "--set",
                "reference.formation={kind: grid, spacing_m: 0.5}",
                "--set",
                "perturbations=[]",
                "--out",
                str(out),
                *layout,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == 2 and f"invalid value '{m} robots'; {text}" in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()
