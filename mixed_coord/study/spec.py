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
    replicates: 100                # optional, Monte Carlo: every grid point over 100 channel realisations
    seeds: [...]                   # optional: their communication.seed values (default: the base seed + 0..N-1)
    report: paper                  # optional: the paper study's figures and claims

With ``replicates`` (or ``seeds``) every grid point runs once per seed, as
runs with the extra columns ``replicate`` (0..N-1) and ``seed``; results.csv
keeps every replicate, and the reports take means with 95 % confidence
intervals (:mod:`mixed_coord.study.montecarlo`).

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


#: the most replicates a study may ask for per grid point
MAX_REPLICATES = 100_000


def _seeds(d: dict, base_raw: dict):
    """The channel seeds of a Monte Carlo study (``replicates`` and/or ``seeds``), or None."""
    if "replicates" not in d and "seeds" not in d:
        return None
    if "seeds" in d:
        seeds = d["seeds"]
        if (
            not isinstance(seeds, list)
            or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
        ):
            raise ConfigError("seeds", seeds, "must be a non-empty list of integers >= 0 (communication.seed values)")
        if len(set(seeds)) != len(seeds):
            raise ConfigError("seeds", seeds, "must not repeat a seed (each is one channel realisation)")
        if "replicates" in d and d["replicates"] != len(seeds):
            raise ConfigError(
                "replicates", d["replicates"], f"must equal the number of seeds ({len(seeds)}), or be left out"
            )
        return tuple(seeds)
    n = d["replicates"]
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_REPLICATES:
        raise ConfigError("replicates", n, f"must be an integer, 1 <= replicates <= {MAX_REPLICATES}")
    base = (base_raw.get("communication") or {}).get("seed", 0)
    base = base if isinstance(base, int) and not isinstance(base, bool) and base >= 0 else 0
    return tuple(base + r for r in range(n))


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

            raise ConfigError(
                "study",
                spec,
                f"no such file, and not a built-in study (built-in: {', '.join(shipped) or 'none'})",
                hint=suggest(spec, shipped),
            )
    raw = read_yaml(p)
    try:
        return _build(raw, p)
    except ConfigError as exc:
        raise exc.with_source(str(p)) from None


def _build(raw, path: Path) -> Study:
    d = check_keys(
        raw,
        ("schema_version", "name", "base", "mode", "axes", "runs", "replicates", "seeds", "report"),
        "",
        required=("base",),
    )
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
            a = check_keys(
                a, ("field", "column", "values", "labels", "ids", "id_column"), f, required=("field", "values")
            )
            vals = a["values"]
            if not isinstance(vals, list) or not vals:
                raise ConfigError(join(f, "values"), vals, "must be a non-empty list")
            for key in ("labels", "ids"):
                if key in a and (not isinstance(a[key], list) or len(a[key]) != len(vals)):
                    raise ConfigError(join(f, key), a[key], f"must be a list of {len(vals)} entries, one per value")
            if "ids" in a and "id_column" not in a:
                raise ConfigError(join(f, "id_column"), None, "is required with ids")
            axes.append(
                Axis(
                    str(a["field"]),
                    str(a.get("column", a["field"])),
                    tuple(vals),
                    tuple(a["labels"]) if "labels" in a else None,
                    tuple(a["ids"]) if "ids" in a else None,
                    a.get("id_column"),
                )
            )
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
    seeds = _seeds(d, base_raw)
    if seeds is not None:  # Monte Carlo: every grid point once per channel realisation
        runs = [
            (len(seeds) * idx + r, {**over, "communication.seed": s}, {**cols, "replicate": r, "seed": s})
            for idx, over, cols in runs
            for r, s in enumerate(seeds)
        ]
        columns += ["replicate", "seed"]
    study_data = {
        "name": d.get("name", path.stem),
        "mode": mode,
        "base": base,
        "report": report,
        "runs": [o for _, o, _ in runs],
        "columns": columns,
    }
    if seeds is not None:
        study_data["seeds"] = list(seeds)
    specs = []
    for idx, over, cols in runs:
        rid = hashlib.sha256(json.dumps(over, sort_keys=True).encode()).hexdigest()[:12]
        specs.append(RunSpec(idx, rid, over, cols))
    if len({s.run_id for s in specs}) != len(specs):
        raise ConfigError(
            "runs" if mode == "list" else "axes", "duplicate grid points", "every run must differ from every other"
        )
    fp_src = json.dumps({"study": study_data, "base": base_raw}, sort_keys=True, default=str)
    study = Study(
        str(study_data["name"]),
        str(path),
        base_raw,
        base_dir,
        tuple(specs),
        tuple(columns),
        report,
        hashlib.sha256(fp_src.encode()).hexdigest(),
        study_data,
    )
    # Validate every grid point before anything runs; the references they hold must fit together too.
    limit, held, scenarios = memory_limit(), {}, []
    first: dict = {}  # Monte Carlo: a grid point is validated once, its replicates differ only in the seed
    for s in specs:
        if seeds is not None:
            point = json.dumps({k: v for k, v in s.overrides.items() if k != "communication.seed"}, sort_keys=True)
            if point in first:
                sc = first[point].with_channel_seed(s.overrides["communication.seed"])
            else:
                sc = first[point] = study.scenario(s)
        else:
            sc = study.scenario(s)
        held.setdefault(id(sc.reference.q_ref), reference_tables_bytes(sc.steps + 1, sc.m))
        refs = Estimate("holding every grid point's reference").plus(
            f"{len(held)} distinct references", sum(held.values())
        )
        check(
            refs,
            limit,
            "runs" if mode == "list" else "axes",
            f"{len(specs)} grid points",
            hint="use fewer grid points or steps",
        )
        scenarios.append(sc)
    return dataclasses.replace(study, scenarios=tuple(scenarios))
