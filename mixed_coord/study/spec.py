"""Study files: a base scenario and the axes to sweep, as a product grid or an explicit list.

Format (YAML)::

    schema_version: 1
    name: my-sweep
    base: paper                    # built-in scenario name or file (relative to this one)
    mode: product                  # or 'list'
    axes:                          # mode: product
      - field: communication.tau_s # any dotted scenario field
        column: tau                # results.csv column (default: the field)
        values: [0.0, 0.005, 0.05]
        labels: [...]              # optional: what the column shows instead of the value
        ids: [...]                 # optional: ids written to id_column
        id_column: tau_id
    runs:                          # mode: list: one mapping of dotted fields -> values per run
      - {communication.tau_s: 0.0, robots.types: u-u-o-o}
    report: paper                  # optional: the paper study's figures and claims

Every run is validated (as a scenario) before anything runs, so a bad grid
point is refused up front with the run's number and field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

from ..core.errors import ConfigError
from ..core.io import read_yaml
from ..core.memory import Estimate, check, memory_limit, reference_tables_bytes
from ..core.resources import config_dir
from ..core.scenario import Scenario, resolve_source, scenario_from_dict, set_dotted
from ..core.schema import check_keys, choice, join

STUDY_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Axis:
    field: str
    column: str
    values: tuple
    labels: tuple | None = None
    ids: tuple | None = None
    id_column: str | None = None


@dataclass(frozen=True)
class RunSpec:
    """One grid point: its index, its overrides and the columns it writes."""

    index: int
    run_id: str
    overrides: dict
    columns: dict


@dataclass(frozen=True)
class Study:
    name: str
    source: str
    base_raw: dict
    base_dir: Path | None
    runs: tuple
    columns: tuple
    report: str | None
    fingerprint: str
    data: dict
    scenarios: tuple = ()

    def scenario(self, run: RunSpec) -> Scenario:
        raw = self.base_raw
        for k, v in run.overrides.items():
            raw = set_dotted(raw, k, v)
        return scenario_from_dict(raw, f"{self.source} (run {run.index})", self.base_dir)


def _label(v):
    if isinstance(v, dict):
        return v.get("kind", json.dumps(v, sort_keys=True))
    return v


def builtin_studies() -> dict[str, Path]:
    return {p.stem: p for p in sorted((config_dir() / "studies").glob("*.yaml"))}


def load_study(spec: str) -> Study:
    """Load and validate a study file (or a built-in study name)."""
    p = Path(spec)
    if not p.exists():
        shipped = builtin_studies()
        if spec in shipped:
            p = shipped[spec]
        else:
            from ..core.errors import suggest

            raise ConfigError("study", spec, f"no such file, and not a built-in study "
                              f"(built-in: {', '.join(shipped) or 'none'})", hint=suggest(spec, shipped))
    raw = read_yaml(p)
    try:
        return _build(raw, p)
    except ConfigError as exc:
        raise exc.with_source(str(p))


def _build(raw, path: Path) -> Study:
    d = check_keys(raw, ("schema_version", "name", "base", "mode", "axes", "runs", "report"), "",
                   required=("base",))
    if d.get("schema_version", STUDY_SCHEMA_VERSION) != STUDY_SCHEMA_VERSION:
        raise ConfigError("schema_version", d["schema_version"], f"this version reads {STUDY_SCHEMA_VERSION}")
    mode = choice(d.get("mode", "product"), "mode", ("product", "list"))
    report = d.get("report")
    if report is not None:
        choice(report, "report", ("paper", "beyond"))
    base = d["base"]
    if not isinstance(base, str):
        raise ConfigError("base", base, "must be a scenario name or file path")
    cand = path.parent / base
    base_raw, base_src, base_dir = resolve_source(str(cand) if cand.is_file() else base)
    runs, columns = [], []
    if mode == "product":
        axes_raw = d.get("axes")
        if not isinstance(axes_raw, list) or not axes_raw:
            raise ConfigError("axes", axes_raw, "a product study needs a non-empty list of axes")
        axes = []
        for n, a in enumerate(axes_raw):
            f = join("axes", n)
            a = check_keys(a, ("field", "column", "values", "labels", "ids", "id_column"), f,
                           required=("field", "values"))
            vals = a["values"]
            if not isinstance(vals, list) or not vals:
                raise ConfigError(join(f, "values"), vals, "must be a non-empty list")
            for key in ("labels", "ids"):
                if key in a and (not isinstance(a[key], list) or len(a[key]) != len(vals)):
                    raise ConfigError(join(f, key), a[key], f"must be a list of {len(vals)} entries, one per value")
            if "ids" in a and "id_column" not in a:
                raise ConfigError(join(f, "id_column"), None, "is required with ids")
            axes.append(Axis(str(a["field"]), str(a.get("column", a["field"])), tuple(vals),
                             tuple(a["labels"]) if "labels" in a else None,
                             tuple(a["ids"]) if "ids" in a else None, a.get("id_column")))
        for ax in axes:
            columns.append(ax.column)
            if ax.id_column:
                columns.append(ax.id_column)
        for idx, combo in enumerate(itertools.product(*[range(len(ax.values)) for ax in axes])):
            over, cols = {}, {}
            for ax, j in zip(axes, combo):
                over[ax.field] = ax.values[j]
                cols[ax.column] = ax.labels[j] if ax.labels else _label(ax.values[j])
                if ax.id_column:
                    cols[ax.id_column] = ax.ids[j]
            runs.append((idx, over, cols))
    else:
        lst = d.get("runs")
        if not isinstance(lst, list) or not lst:
            raise ConfigError("runs", lst, "a list study needs a non-empty list of runs")
        for idx, r in enumerate(lst):
            if not isinstance(r, dict) or not r:
                raise ConfigError(join("runs", idx), r, "must be a mapping of dotted scenario fields to values")
            for k in r:
                if k not in columns:
                    columns.append(k)
            runs.append((idx, dict(r), {k: _label(v) for k, v in r.items()}))
    study_data = {"name": d.get("name", path.stem), "mode": mode, "base": base, "report": report,
                  "runs": [o for _, o, _ in runs], "columns": columns}
    specs = []
    for idx, over, cols in runs:
        rid = hashlib.sha256(json.dumps(over, sort_keys=True).encode()).hexdigest()[:12]
        specs.append(RunSpec(idx, rid, over, cols))
    if len({s.run_id for s in specs}) != len(specs):
        raise ConfigError("runs" if mode == "list" else "axes", "duplicate grid points",
                          "every run must differ from every other")
    fp_src = json.dumps({"study": study_data, "base": base_raw}, sort_keys=True, default=str)
    study = Study(str(study_data["name"]), str(path), base_raw, base_dir, tuple(specs), tuple(columns), report,
                  hashlib.sha256(fp_src.encode()).hexdigest(), study_data)
    # Validate every grid point before anything runs; the references they hold must fit together too.
    limit, held, scenarios = memory_limit(), {}, []
    for s in specs:
        sc = study.scenario(s)
        held.setdefault(id(sc.reference.q_ref), reference_tables_bytes(sc.steps + 1, sc.m))
        refs = Estimate("holding every grid point's reference").plus(f"{len(held)} distinct references",
                                                                    sum(held.values()))
        check(refs, limit, "runs" if mode == "list" else "axes", f"{len(specs)} grid points",
              hint="use fewer grid points or steps")
        scenarios.append(sc)
    return dataclasses.replace(study, scenarios=tuple(scenarios))
