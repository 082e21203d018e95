"""The scenario's fields are declared once (mixed_coord/core/fields.py): the defaults, the Scenario's attributes and
docs/scenario-fields.md all come from that one list."""

import dataclasses
import pathlib
import subprocess
import sys

import pytest

from mixed_coord.core.errors import ConfigError
from mixed_coord.core.fields import DEFAULTS, FIELDS, SCHEMA, SECTIONS, field_table
from mixed_coord.core.models import MODELS
from mixed_coord.core.scenario import Scenario, load_scenario, scenario_from_dict
from mixed_coord.core.schema import Derived, Field, lookup, param_docs

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "scenario-fields.md"
REGENERATE = "python -m mixed_coord.core.fields > docs/scenario-fields.md"


def test_the_committed_field_table_is_the_generated_one():
    assert DOC.read_text(encoding="utf-8") == field_table(), f"docs/scenario-fields.md is stale: run {REGENERATE}"


def test_the_module_and_the_command_print_the_table(capsys):
    p = subprocess.run([sys.executable, "-m", "mixed_coord.core.fields"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    assert p.stdout == field_table()
    from mixed_coord.cli import main

    assert main(["scenario", "fields"]) == 0
    assert capsys.readouterr().out == field_table()


def test_every_scenario_attribute_comes_from_exactly_one_declaration():
    made = [item.attr for item in SCHEMA if item.attr]
    assert len(made) == len(set(made)), "an attribute declared twice"
    init = [f.name for f in dataclasses.fields(Scenario) if f.init and f.name not in ("data", "source")]
    assert sorted(made) == sorted(init)


def test_defaults_are_the_declared_ones_in_file_order():
    assert tuple(DEFAULTS) == SECTIONS
    for path, f in FIELDS.items():
        assert lookup(DEFAULTS, path) == f.default, path

    # every key of the normalised paper scenario is a declared field (or inside one)
    def leaves(d, prefix=""):
        for k, v in d.items():
            p = f"{prefix}.{k}" if prefix else k
            yield from (leaves(v, p) if isinstance(v, dict) and p not in FIELDS else [p])

    for p in leaves(load_scenario("paper").data):
        assert any(p == f or p.startswith(f + ".") for f in FIELDS), p


def test_a_derived_step_comes_after_what_it_reads():
    order = [item.attr if isinstance(item, Derived) else item.path for item in SCHEMA]
    assert order.index("coupling_gains") > order.index("coupling.k_y")
    assert order.index("communication.topology") > order.index("coupling_gains")
    assert order.index("channels") > order.index("communication.link_channels")


def test_every_row_is_documented_and_every_model_parameter_has_one():
    rows = [r for item in SCHEMA if isinstance(item, Field) for r in item.table_rows()]
    for path, typ, _default, allowed, doc in rows:
        assert typ and allowed and len(doc) > 15, path
    paths = {r[0] for r in rows}
    for name in MODELS:
        for p in dataclasses.fields(MODELS.get(name)):
            if p.init:
                assert f"models.{name}.{p.name}" in paths


def test_param_docs_reads_numpy_parameters():
    class C:
        """Summary.

        Parameters
        ----------
        a_m : float
            The a (m).
        b_s, c_s : float
            Two times.
        d : int

        Returns
        -------
        x : int
        """

    assert param_docs(C) == {"a_m": "The a (m).", "b_s": "b_s, c_s: Two times.", "c_s": "b_s, c_s: Two times.", "d": ""}


@pytest.mark.parametrize(
    "raw, field",
    [
        # checks run in declaration order: the time and the models before the initial offsets and headings
        ({"time": {"ts_s": -1}, "robots": {"initial_offsets_m": [[0, 0]]}}, "time.ts_s"),
        ({"models": {"omni3": {"L_m": -1}}, "robots": {"initial_heading": "x"}}, "models.omni3.L_m"),
        # unknown keys anywhere before any value; the version before both
        ({"time": {"ts_s": -1}, "gains": {"omni": {"k_th": 1}}}, "gains.omni.k_th"),
        ({"schema_version": 2, "time": {"x": 1}}, "schema_version"),
    ],
)
def test_several_mistakes_report_the_first_checked(raw, field):
    with pytest.raises(ConfigError) as exc:
        scenario_from_dict(raw)
    assert exc.value.field == field
