"""Running a study: batched, spread over worker processes, appended as runs finish, resumable.

Output folder layout::

    study.json    the study's fingerprint (a changed study file in the same folder is refused)
    runs.jsonl    the journal: one JSON line per finished run, fsync'ed as written
    results.csv   one row per run, rewritten atomically from the journal after every batch

A rerun with the same folder skips the runs in the journal, so an
interrupted sweep loses at most the batches in flight; a torn last journal
line (a killed writer) is dropped.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import itertools
import json
import os
import sys
import time
from pathlib import Path

from ..core.errors import ConfigError, quote
from ..core.io import atomic_write_text, jsonable
from ..core.memory import check_study
from .spec import Study

DEFAULT_BATCH = 49


def metric_rows(scenarios, engine: str = "batched") -> list[dict]:
    """Every metric of each scenario (same m and steps), one dict per run: a study's ``metrics`` rows, from the
    engine of that name (:data:`mixed_coord.sim.engines.ENGINES`).

    (:func:`mixed_coord.analysis.runs.p_form_batch` gives only P_T^form and status, as arrays.)
    """
    from ..sim.engines import engine as named_engine

    scenarios = list(scenarios)
    bm = named_engine(engine)(scenarios)
    out = []
    for b, sc in enumerate(scenarios):
        row = {"p_form": float(bm.p_form[b]), "status": bm.status[b], "samples": int(bm.samples[b])}
        if bm.message[b]:
            row["message"] = bm.message[b]
        _per_robot(row, sc, bm.rms_position_error_m[b], bm.max_position_error_m[b], bm.resettling_time_s[b])
        out.append(row)
    return out


def _per_robot(row, sc, rms, mx, rs):
    for i in range(sc.m):
        row[f"rms_error_{i + 1}_m"] = float(rms[i])
    for i in range(sc.m):
        row[f"max_error_{i + 1}_m"] = float(mx[i])
    for n, p in enumerate(sc.perturbations):
        row[f"settle_{n + 1}_robot{p.robot + 1}_s"] = jsonable(float(rs[n, p.robot]))
        row[f"settle_{n + 1}_fleet_max_s"] = jsonable(float(max(rs[n])))


def _uncached(obj):
    """The frozen dataclass ``obj`` without what it caches beside its fields (a shallow copy; ``obj`` itself when
    it caches nothing)."""
    names = {f.name for f in dataclasses.fields(obj)}
    cached = [k for k in obj.__dict__ if k not in names]
    if not cached:
        return obj
    out = copy.copy(obj)
    for k in cached:
        del out.__dict__[k]
    return out


def shippable(sc):
    """A scenario as a task sends it to a worker process: its description without the tables it caches (the
    reference, ~1.5 MB at 6000 steps, and a channel realisation), a few kB. The worker rebuilds them, the
    reference from its per-process cache, bit for bit the same."""
    out = _uncached(sc)
    channels = _uncached(sc.channels)
    if channels is not sc.channels:
        out = copy.copy(out) if out is sc else out
        out.__dict__["channels"] = channels
    return out


def _worker(args):
    scenarios, engine = args
    rows = metric_rows(scenarios, engine)
    for sc in scenarios:  # a run's channel realisation is not needed again (kept, a large sweep would fill memory)
        sc.channels.__dict__.pop("realisation", None)
    return rows


class Journal:
    """The append-only record of finished runs."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: dict[str, dict] = {}
        if path.exists():
            data = path.read_bytes()
            good = 0
            for line in data.splitlines(keepends=True):
                if not line.endswith(b"\n"):
                    break
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    break
                self.rows.setdefault(rec["run_id"], rec)
                good += len(line)
            if good != len(data):  # a torn last line from a killed writer
                with open(path, "r+b") as fh:
                    fh.truncate(good)

    def append(self, records: list[dict]) -> None:
        with open(self.path, "ab") as fh:
            for rec in records:
                if rec["run_id"] in self.rows:
                    continue
                fh.write((json.dumps(rec, allow_nan=False) + "\n").encode())
                self.rows[rec["run_id"]] = rec
            fh.flush()
            os.fsync(fh.fileno())


def results_csv(study: Study, rows: list[dict]) -> str:
    """results.csv text: the study's columns, then the metrics, floats at full precision (repr)."""
    return ResultsTable(study).text({r["run_id"]: r for r in rows})


class ResultsTable:
    """results.csv of a growing journal, its rows kept rendered: each rewrite renders only the runs recorded since
    the last one (all of them again only when a new metric column appears), so rewriting it after every batch costs
    the study's size, not its size times its batches."""

    def __init__(self, study: Study):
        self.study = study
        self.metric_cols: list[str] = []
        self.lines: dict[str, tuple[int, str]] = {}
        self.seen = 0

    def text(self, rows: dict) -> str:
        """The file for ``rows`` (run_id -> journal record, insertion-ordered, only ever appended to)."""
        fresh = list(itertools.islice(rows.values(), self.seen, None))
        self.seen = len(rows)
        known = len(self.metric_cols)
        for r in fresh:
            for k in r["metrics"]:
                if k not in self.metric_cols and k != "message":
                    self.metric_cols.append(k)
        if len(self.metric_cols) != known:  # a new column: every row again, under the new header
            self.lines.clear()
            fresh = list(rows.values())
        for r in fresh:
            self.lines[r["run_id"]] = (r["index"], self._line(r))
        head = self._render(["run", "run_id", *self.study.columns, *self.metric_cols, "message"])
        return head + "".join(line for _, line in sorted(self.lines.values()))

    def _line(self, r: dict) -> str:
        vals = [r["index"], r["run_id"]] + [r["columns"].get(c, "") for c in self.study.columns]
        vals += [r["metrics"].get(c, "") for c in self.metric_cols] + [r["metrics"].get("message", "")]
        return self._render([repr(v) if isinstance(v, float) else ("" if v is None else v) for v in vals])

    @staticmethod
    def _render(values: list) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(values)
        return buf.getvalue()


def read_results_csv(path) -> list[dict]:
    """results.csv -> list of dicts with numbers parsed (full precision)."""
    out = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            d = {}
            for k, v in row.items():
                try:
                    d[k] = int(v) if v.lstrip("-").isdigit() else float(v)
                except ValueError:
                    d[k] = v
            out.append(d)
    return out


class Progress:
    """A plain progress bar on stderr (a line per update when stderr is not a terminal)."""

    def __init__(self, label: str, total: int, done: int = 0, enabled: bool = True):
        self.label, self.total, self.done, self.enabled = label, total, done, enabled
        self.t0 = time.monotonic()
        self.tty = sys.stderr.isatty()
        self.update(0)

    def update(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        width = 30
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
        msg = f"{self.label} [{bar}] {self.done}/{self.total} runs  {time.monotonic() - self.t0:.1f} s"
        sys.stderr.write(("\r" + msg) if self.tty else (msg + "\n"))
        if self.tty and self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def prepare_dir(study: Study, out: Path) -> Journal:
    """Create or check the output folder; refuse a folder that holds a different study."""
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "study.json"
    if meta.exists():
        try:
            old = json.loads(meta.read_text())
        except json.JSONDecodeError:
            old = {}
        if old.get("fingerprint") != study.fingerprint:
            raise ConfigError(
                "--out",
                str(out),
                f"this folder holds results of a different study ({quote(old.get('name', '?'))} from "
                f"{old.get('source', '?')}, fingerprint {str(old.get('fingerprint', '?'))[:12]}); "
                "the study file or its base scenario changed since: use another --out folder or "
                "remove this one",
            )
    else:
        atomic_write_text(
            meta,
            json.dumps(
                {
                    "name": study.name,
                    "source": study.source,
                    "fingerprint": study.fingerprint,
                    "runs": len(study.runs),
                    "study": study.data,
                },
                indent=2,
                default=str,
            )
            + "\n",
        )
    return Journal(out / "runs.jsonl")


def _batches(study: Study, runs, size: int) -> list[list]:
    """Runs grouped by (m, steps, pairs), the batched engine's constraint, in batches of at most ``size``."""
    groups: dict[tuple, list] = {}
    for r in runs:
        sc = study.scenarios[r.index]
        groups.setdefault((sc.m, sc.steps, sc.metric_pairs.tobytes()), []).append(r)
    return [g[i : i + size] for g in groups.values() for i in range(0, len(g), size)]


def run_study(
    study: Study,
    out: Path,
    jobs: int = 1,
    batch_size: int | None = None,
    engine: str = "batched",
    progress: bool = True,
    cluster: str | None = None,
) -> list[dict]:
    """Run every pending grid point of ``study`` into ``out``; returns the journal rows (sorted).

    The batches run in this process, in ``jobs`` local worker processes, or on the Dask cluster
    ``cluster`` (:mod:`mixed_coord.study.pool`); this process alone writes the journal and results.csv.
    """
    from ..sim.engines import engine as named_engine

    eng = named_engine(engine)  # an unknown engine, or runs it cannot do, refused before writing
    eng.check([study.scenarios[r.index] for r in study.runs])
    out = Path(out)
    size = batch_size or DEFAULT_BATCH
    # Refuse a study that would not fit in memory before writing anything (every run counted, done or not).
    local = int(cluster.split(":")[1]) if cluster and cluster.startswith("local:") else (1 if cluster else jobs)
    check_study(
        [[study.scenarios[r.index] for r in b] for b in _batches(study, study.runs, size)], local, engine, study.source
    )
    from .pool import open_pool

    with open_pool(jobs, cluster) as pool:  # a cluster is reached (or refused) before anything is written
        return _run(study, out, pool, size, engine, progress)


def _run(study: Study, out: Path, pool, size: int, engine: str, progress: bool) -> list[dict]:
    journal = prepare_dir(study, out)
    pending = [r for r in study.runs if r.run_id not in journal.rows]
    bar = Progress(f"study {study.name}", len(study.runs), len(study.runs) - len(pending), progress)
    batches = _batches(study, pending, size)
    table = ResultsTable(study)

    def record(batch, metrics):
        recs = [
            {
                "run_id": r.run_id,
                "index": r.index,
                "columns": r.columns,
                "overrides": r.overrides,
                "metrics": {k: jsonable(v) for k, v in mtr.items()},
            }
            for r, mtr in zip(batch, metrics)
        ]
        journal.append(recs)
        atomic_write_text(out / "results.csv", table.text(journal.rows))
        bar.update(len(batch))

    pack = shippable if pool.ships else (lambda sc: sc)  # a task's pickle: the runs' descriptions, not their tables
    work = [([pack(study.scenarios[r.index]) for r in b], engine) for b in batches]
    for i, metrics in pool.as_completed(_worker, work):
        record(batches[i], metrics)
    if not (out / "results.csv").exists():
        atomic_write_text(out / "results.csv", table.text(journal.rows))
    return sorted(journal.rows.values(), key=lambda r: r["index"])
