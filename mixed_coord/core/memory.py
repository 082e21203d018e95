"""Memory (and disk) a command will need, estimated from the scenario's sizes before anything large is allocated.

Every entry point whose arrays grow with the run checks here first: the scenario builder (before
the reference tables), the reference engine (:func:`~mixed_coord.sim.engine.simulate`), the batched
engine (:func:`~mixed_coord.sim.batched.simulate_batch`), the study runner, ``analyze``, ``tune`` and
``launch`` (its node processes, and the bag on disk). An :class:`Estimate` is a list of named parts in
bytes; :func:`check` adds :data:`ALLOCATOR_SLACK` and refuses one above :data:`SAFETY_FRACTION` of the
memory available with a :class:`~mixed_coord.core.errors.ConfigError` naming the field, the estimate
with its parts and the limit, which the command line prints as one line and exit status 2.

What is available (:func:`memory_limit`): ``MemAvailable`` of ``/proc/meminfo`` (what the kernel can
hand out without swapping), or less where the process's cgroup leaves less room; the free physical
pages of :func:`os.sysconf` where there is no ``/proc``. The environment variable
:data:`MEMORY_LIMIT_ENV` (``MIXED_COORD_MEMORY_LIMIT``: bytes, or a number with a suffix K, M, G or
T, powers of 1024, e.g. ``2G``, ``512M``) takes its place. Each check compares what is still to be
allocated with what is available at that moment, so checks made one after another add up.

The formulas, in bytes (T = N + 1 samples, m robots, L directed links, G the largest number of
neighbours, D the largest delay in samples, B members of a batch, F = 8 bytes a float64). Their
constants were measured (tracemalloc, and the resident set's high-water mark) on the paper scenario
and its variants; the tests hold the estimates between 1 and 2 times the measured peaks.

- Scenario tables: reference F T (8m + 1) (t, q_ref, q̇_ref, v_ref, ω_ref); while building it
  F T (12m + 4) more (F T (23m + 4) with path-frame offsets); with jitter or loss the channel
  realisation 2 F L N (arrival, src), F N (3L + 8) while it is drawn.
- Reference-engine run: the Result F (T (9m + 1) + N (8m + 2L)) (q, e, q_ref, t; inputs, twists,
  coupling, received), each agent's reference as Python floats :data:`PY_REFERENCE_BYTES` T m, and
  :data:`MESSAGE_BYTES` per message in flight, Σ_l min(d_l + 1, N).
- Batched engine: histories F B (9m T + (8m + 2mG) N) plus B member Results; with jitter or loss
  the held-sample tables 12 B m G N (int32: the plan's, a gathered copy and the transposed one);
  the delay ring 2 F (D + 1) B m; reference chunks F C (6Bm + 8Rm + 6RP + PB) (C rows of R
  references, P pairs); the members' realisations not drawn yet.
- Study: the largest batch per worker times ``--jobs``; with one job the realisations the study's
  scenarios keep; with several, a copy of each batch's reference tables per worker.
- Analysis (``analyze``, ``tune``): see :func:`analysis_estimate` and :func:`tune_estimate`.
- Launch: m + 2 node processes, each :data:`NODE_PROCESS_BYTES` plus the scenario tables, or the
  bag's conversion into a Result afterwards, whichever is larger; on disk the bag,
  (250 + 1400 m + 40 L) / 4 + 16 (2 + 6m) bytes per sample (zstd chunks, assumed 4× smaller than the
  messages; the graph tests' bags compress 8×), and ``result.npz``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError

#: The environment variable that replaces the machine's available memory (bytes, or ``2G``, ``512M``).
MEMORY_LIMIT_ENV = "MIXED_COORD_MEMORY_LIMIT"
#: An estimate above this share of the available memory is refused.
SAFETY_FRACTION = 0.8
#: A bag estimate above this share of the output folder's free disk space is refused.
DISK_FRACTION = 0.9
F = 8
#: What the allocator holds beyond the bytes asked for (fragmentation, pages; measured up to 8 %), a share.
ALLOCATOR_SLACK = 0.15
#: A RobotAgent's reference as Python floats (lists of q_ref, q̇_ref, v_ref, ω_ref), per sample and robot.
PY_REFERENCE_BYTES = 520
#: One message in a DelayLine heap: (arrival, k, counter, (e_x, e_y)).
MESSAGE_BYTES = 220
#: One node process (Python, rclpy, Fast DDS, numpy) before its scenario: 74 MiB measured.
NODE_PROCESS_BYTES = 96 * 2**20
#: One scenario object (its normalised data, topology, channels) besides its tables.
SCENARIO_OBJECT_BASE, SCENARIO_OBJECT_PER_ROBOT, SCENARIO_OBJECT_PER_LINK = 4096, 1024, 512

_UNITS = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}
_SIZE = re.compile(r"(\d+(?:\.\d*)?|\.\d+)\s*([kmgt]?)(?:i?b)?", re.IGNORECASE)


@dataclass(frozen=True)
class Limit:
    """Bytes that may be used, and where the number came from (for messages)."""

    nbytes: int
    origin: str


@dataclass(frozen=True)
class Estimate:
    """What something will allocate: ``parts`` is a tuple of (label, bytes); ``what`` names it ('the run')."""

    what: str
    parts: tuple = ()

    @property
    def total(self) -> int:
        return int(sum(n for _, n in self.parts))

    def plus(self, label: str, nbytes: float) -> Estimate:
        """This estimate with one more part (parts of no bytes are left out)."""
        n = int(math.ceil(nbytes))
        return self if n <= 0 else Estimate(self.what, self.parts + ((label, n),))

    def merged(self, other: Estimate, prefix: str = "") -> Estimate:
        out = self
        for label, n in other.parts:
            out = out.plus(prefix + label, n)
        return out

    def describe(self) -> str:
        """'38.4 GiB (Result arrays 19.2 GiB, reference tables 12.8 GiB, ...)', largest parts first."""
        parts = sorted(self.parts, key=lambda p: -p[1])
        shown = [f"{label} {format_bytes(n)}" for label, n in parts[:6]]
        if len(parts) > 6:
            shown.append(f"{len(parts) - 6} smaller parts {format_bytes(sum(n for _, n in parts[6:]))}")
        return f"{format_bytes(self.total)} ({', '.join(shown)})" if shown else format_bytes(self.total)


def format_bytes(n: float) -> str:
    """Bytes in binary units with three significant digits: '38.4 GiB', '512 MiB', '900 B'."""
    n = float(n)
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"


# ---------------------------------------------------------------- what is available


def parse_size(text, field: str = MEMORY_LIMIT_ENV, source: str = "environment") -> int:
    """'2G', '512M', '1.5GiB', '1048576' -> bytes (K, M, G, T are powers of 1024); > 0."""
    s = str(text).strip()
    mt = _SIZE.fullmatch(s)
    n = float(mt.group(1)) * _UNITS[mt.group(2).lower()] if mt else 0.0
    if not (mt and math.isfinite(n) and n >= 1):
        raise ConfigError(
            field,
            text,
            "must be a size: bytes, or a number with a suffix K, M, G or T (powers of 1024), e.g. 2G or 512M",
            source,
        )
    return int(n)


def _meminfo_available(path: str = "/proc/meminfo") -> int | None:
    try:
        with open(path) as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _stat_value(path: Path, key: str) -> int:
    try:
        for line in path.read_text().splitlines():
            k, _, v = line.partition(" ")
            if k == key and v.strip().isdigit():
                return int(v)
    except OSError:
        pass
    return 0


def _cgroup_room(root: str = "/sys/fs/cgroup", self_cgroup: str = "/proc/self/cgroup") -> int | None:
    """Limit − usage (less reclaimable inactive file cache) of this process's memory cgroup, None if unlimited."""
    try:
        lines = Path(self_cgroup).read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        _, ctrl, rel = (line.split(":", 2) + ["", ""])[:3]
        if ctrl == "":
            files, stat = ("memory.max", "memory.current"), "inactive_file"
            bases = [Path(root + rel), Path(root)]
        elif "memory" in ctrl.split(","):
            files, stat = ("memory.limit_in_bytes", "memory.usage_in_bytes"), "total_inactive_file"
            bases = [Path(root) / "memory" / rel.lstrip("/"), Path(root) / "memory"]
        else:
            continue
        for base in bases:
            lim, use = _read_int(base / files[0]), _read_int(base / files[1])
            if lim is not None and use is not None and lim < 2**60:
                return max(0, lim - max(0, use - _stat_value(base / "memory.stat", stat)))
    return None


def memory_limit(environ=None) -> Limit | None:
    """The memory available now: :data:`MEMORY_LIMIT_ENV` if set, else MemAvailable (or the cgroup's room,
    if less), else os.sysconf's free pages; None where none can be read (then nothing is refused)."""
    env = os.environ if environ is None else environ
    text = env.get(MEMORY_LIMIT_ENV)
    if text is not None and str(text).strip():
        return Limit(parse_size(text), f"{MEMORY_LIMIT_ENV}={str(text).strip()}")
    avail, origin = _meminfo_available(), "MemAvailable in /proc/meminfo"
    if avail is None:
        try:
            avail, origin = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "free pages (os.sysconf)"
        except (ValueError, OSError, AttributeError):
            avail = None
    room = _cgroup_room()
    if room is not None and (avail is None or room < avail):
        avail, origin = room, "the memory cgroup's limit less its usage"
    return Limit(int(avail), origin) if avail is not None else None


def available_bytes(environ=None) -> int | None:
    """Bytes available now (:func:`memory_limit`), None where unknown."""
    lim = memory_limit(environ)
    return None if lim is None else lim.nbytes


def free_disk(folder) -> Limit:
    """Free space of the file system that holds ``folder`` (its nearest existing parent)."""
    p = Path(folder).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return Limit(int(shutil.disk_usage(p).free), f"free disk space at {p}")


def check(
    estimate: Estimate,
    limit: Limit | None = None,
    field: str = "time.steps",
    value=None,
    source: str | None = None,
    hint: str | None = "use fewer steps or robots",
    fraction: float = SAFETY_FRACTION,
    resource: str = "available",
) -> Estimate:
    """Refuse ``estimate`` above ``fraction`` of ``limit`` (default :func:`memory_limit`) with a ConfigError.

    The estimate gets :data:`ALLOCATOR_SLACK` more (a part of its own; not for disk). The message:
    ``FIELD: invalid value V; the run needs about 38.4 GiB (parts) but 19.5 GiB are available
    (MemAvailable in /proc/meminfo) and at most 80 % of it may be used (hint)``.
    Returns the estimate (with the slack) when it fits.
    """
    if resource == "available":
        estimate = estimate.plus("allocator slack", ALLOCATOR_SLACK * estimate.total)
    lim = memory_limit() if limit is None else limit
    if lim is None or estimate.total <= fraction * lim.nbytes:
        return estimate
    raise ConfigError(
        field,
        value,
        f"{estimate.what} needs about {estimate.describe()} but "
        f"{format_bytes(lim.nbytes)} are {resource} ({lim.origin}) and at most "
        f"{fraction * 100:.0f} % of it may be used",
        source,
        hint,
    )


# ---------------------------------------------------------------- estimators (sizes -> bytes)


def reference_tables_bytes(T: int, m: int) -> int:
    """Bytes a fleet reference of T samples keeps: t (T,), q_ref, q̇_ref (T, m, 3), v_ref, ω_ref (T, m)."""
    return F * T * (8 * m + 1)


def realisation_bytes(L: int, N: int) -> int:
    """Bytes a channel realisation keeps: arrival and src (L, N) int64."""
    return 2 * F * L * N


def scenario_estimate(N: int, m: int, L: int, random: bool = False, path_frame: bool = False) -> Estimate:
    """The scenario's own tables: its reference and, with jitter or loss, its channel realisation."""
    T = N + 1
    work = F * T * ((23 if path_frame else 12) * m + 4)
    est = Estimate("building the scenario").plus("reference tables", reference_tables_bytes(T, m))
    if random:
        est = est.plus("channel realisation", realisation_bytes(L, N))
        work = max(work, F * N * (3 * L + 8))
    return est.plus("working space while building them", work)


def result_bytes(T: int, m: int, L: int) -> int:
    """A Result of T samples: t, q, q_ref, e (T, ...) and inputs, twists, coupling, received (T − 1, ...)."""
    return F * (T * (9 * m + 1) + (T - 1) * (8 * m + 2 * L))


def reference_run_estimate(N: int, m: int, L: int, delays=(), realisation: bool = False) -> Estimate:
    """One reference-engine run; ``delays``: each link's largest delay in samples; ``realisation``: still to draw."""
    T = N + 1
    in_flight = sum(min(int(d) + 1, N) for d in delays) if delays else 0
    est = (
        Estimate("the run")
        .plus("Result arrays", result_bytes(T, m, L))
        .plus("reference as Python floats", PY_REFERENCE_BYTES * T * m)
        .plus("messages in flight", MESSAGE_BYTES * in_flight)
    )
    if realisation:
        est = est.plus("channel realisation", realisation_bytes(L, N) + F * N * (3 * L + 8))
    return est


def batched_estimate(
    B: int,
    N: int,
    m: int,
    G: int,
    L: int,
    D: int = 0,
    histories: bool = False,
    channels: bool = False,
    pending_realisations: int = 0,
    references: int = 1,
    pairs: int = 0,
    predict: bool = False,
    kernel: str = "numpy",
) -> Estimate:
    """One call of the batched engine over B members (see the module notes for each part); the compiled
    kernel (``kernel='numba'``, metrics only) stacks every reference, (R, T, m, 8), instead of chunks."""
    T, NS, Gp, R = N + 1, B * m, max(G, 1), max(references, 1)
    numba = kernel == "numba" and not histories
    est = Estimate("the batch" if B > 1 else "the run")
    if histories:
        est = est.plus("histories", F * B * (9 * m * T + (8 * m + 2 * m * Gp) * N))
        est = est.plus("member Results", B * result_bytes(T, m, L))
    if channels and G:
        est = est.plus("held-sample tables", (4 if numba else 12) * NS * Gp * N)
    if G:
        est = est.plus("delay ring", 2 * F * (D + 1) * NS)
    if pending_realisations:
        est = est.plus("channel realisations", pending_realisations * realisation_bytes(L, N) + F * N * (3 * L + 8))
    if predict:
        est = est.plus("reference headings", F * R * T * m)
    if numba:
        est = est.plus("reference stack", 2 * 8 * F * R * T * m + min(F * R * T * pairs, 6.4e7))
    C = max(1, min(T, int(1.2e6 // (48 * max(NS, 1))))) if not numba else 0
    est = est.plus("reference chunks", F * C * (6 * NS + 8 * R * m + 6 * R * pairs + pairs * B))
    return est.plus("per-step buffers", F * NS * (80 + 30 * Gp) + F * B * (m * Gp * 12 + 64))


def analysis_estimate(
    N: int,
    m: int,
    L: int,
    H: int,
    sections=("theorems", "linear", "margin", "check", "sensitivity"),
    delays=(),
    random: bool = False,
    predict: bool = False,
    check_steps: int = 0,
    sensitivity: Estimate | None = None,
    scan_bytes: int = 0,
    grid: int = 60,
) -> Estimate:
    """``analyze``: the largest of its phases (they run one after the other; the linear loop's blocks stay).

    H is the monodromy horizon (the reference period in samples, or N). Parts: the theorem runs (two
    reference-engine Results alive at once, one agent set, V and φ), the linearisation's Jacobian blocks
    A (H, 3m, 3m), E (H, 3m, 2L), S (H, 2m, 3m) with A', a product of A's size while A' is summed and one
    B_d (H, 3m, 2m) per distinct delay, the finite differences' chunks of 500 samples, a margin
    law's blocks again with the sender sums and the monodromy scan (``scan_bytes``), its nonlinear check
    (two runs of ``check_steps`` samples with their tables), and the sensitivity batch; the linearisation
    and each margin law also keep frozen-time blocks at ``grid`` samples.
    """
    T, Hc = N + 1, max(H, 1)
    blocks = F * Hc * (15 * m * m + 6 * m * L)
    n = 3 * m + 2 * L  # perturbed states; 2n columns per sample, 500 samples a chunk
    chunks = 18 * F * min(Hc, 500) * 2 * n * 3 * m
    frozen = min(max(int(grid), 1), max(N, 1)) * (F * (15 * m * m + 6 * m * L) + 400)
    est = Estimate("the analysis")
    theorems = linear = later = Estimate("")
    if "theorems" in sections:
        theorems = (
            theorems.plus("theorem runs' Results", 2 * result_bytes(T, m, L))
            .plus("reference as Python floats", PY_REFERENCE_BYTES * T * m)
            .plus("V and φ", 6 * F * T * m)
            .plus("messages in flight", MESSAGE_BYTES * L * min(max(list(delays) + [1]) + 1, N))
            .plus("channel realisations", 2 * realisation_bytes(L, N) if random else 0)
        )
    if "linear" in sections:
        nd = max(1, len({int(d) for d in delays} - {0}))
        linear = (
            linear.plus("Jacobian blocks", blocks + 2 * F * Hc * 9 * m * m + nd * F * Hc * 6 * m * m)
            .plus("finite-difference chunks", chunks)
            .plus("frozen-time blocks", frozen)
            .plus("predict rotations", 32 * Hc * L if predict else 0)
            .plus("reference over the period", reference_tables_bytes(H + 1, m) if H > N else 0)
        )
    options = []
    if "margin" in sections:
        mg = (
            Estimate("")
            .plus("margin blocks", blocks + F * Hc * 6 * m * m)
            .plus("monodromy scan", scan_bytes)
            .plus("margin finite-difference chunks", chunks)
            .plus("margin frozen-time blocks", frozen)
        )
        if "check" in sections and check_steps:
            Tc = check_steps + 1
            mg = mg.plus(
                "margin check runs",
                2 * (result_bytes(Tc, m, L) + reference_tables_bytes(Tc, m))
                + PY_REFERENCE_BYTES * Tc * m
                + F * Tc * (12 * m + 4),
            )
        options.append(mg)
    if "sensitivity" in sections and sensitivity is not None:
        options.append(Estimate("").merged(sensitivity, "sensitivity "))
    if options:
        later = max(options, key=lambda e: e.total)
    after = Estimate("").merged(linear).merged(later)
    return est.merged(theorems if theorems.total > after.total else after)


def tune_estimate(members: int, batch: Estimate, m: int, L: int, N: int, random: bool) -> Estimate:
    """``tune``: the scenario variants of its largest grid (all alive at once, with their realisations once
    drawn) and the batched engine over one chunk of them (``batch``, without the realisations)."""
    est = Estimate("the tuning").plus(
        "scenario variants",
        members * (SCENARIO_OBJECT_BASE + SCENARIO_OBJECT_PER_ROBOT * m + SCENARIO_OBJECT_PER_LINK * L),
    )
    if random:
        est = est.plus("channel realisations", members * realisation_bytes(L, N))
    return est.merged(batch)


def launch_estimate(N: int, m: int, L: int, random: bool = False, path_frame: bool = False) -> Estimate:
    """``launch``: m + 2 node processes holding the scenario, or the bag's conversion, whichever is larger."""
    T = N + 1
    tables = scenario_estimate(N, m, L, random, path_frame).total
    nodes = (
        Estimate("the launch")
        .plus(f"{m + 2} node processes' interpreters", (m + 2) * NODE_PROCESS_BYTES)
        .plus(f"{m + 2} copies of the scenario tables", (m + 2) * tables)
        .plus("robots' references as Python floats", PY_REFERENCE_BYTES * T * m)
    )
    convert = (
        Estimate("the launch")
        .plus("the Result read from the bag", result_bytes(T, m, L) + F * T * 9 * m)
        .plus("deliveries read from the bag", T * (156 * m + 172 * L + 40 * m))
    )
    return nodes if nodes.total >= convert.total else convert


def bag_estimate(N: int, m: int, L: int) -> Estimate:
    """Disk a launch writes: the bag (MCAP, zstd chunks) and result.npz."""
    T = N + 1
    per_sample = (250 + 1400 * m + 40 * L) / 4 + 16 * (2 + 6 * m)
    return Estimate("the launch's output").plus("bag", per_sample * T + 2**20).plus("result.npz", result_bytes(T, m, L))


# ---------------------------------------------------------------- the checks of the entry points


def _jitter_bound_s(jitter, N: int) -> float:
    if jitter.kind == "uniform":
        return jitter.max_s
    if jitter.kind == "shifted-exponential":  # P(the largest of N draws is above this) < e^-10
        return jitter.shift_s + jitter.mean_s * (math.log(max(N, 1)) + 10.0)
    if jitter.kind == "trace":
        return max(list(jitter.delays_s) + [v for _, d in jitter.per_link_s for v in d] + [0.0])
    return 0.0


def link_delays(sc) -> list:
    """Each link's largest delay in samples: the constant one, plus the jitter's bound with jitter."""
    ch = sc.channels
    if not ch.random:
        return [int(d) for d in sc.link_delay_steps]
    return [int(math.ceil((lc.tau_s + _jitter_bound_s(lc.jitter, sc.steps)) / sc.ts_s - 1e-9)) for lc in ch.links]


def max_neighbours(sc) -> int:
    """G: the largest number of links into one robot."""
    return max(Counter(r for r, _ in sc.topology.links).values(), default=0)


def _realisation_pending(sc) -> bool:
    return sc.channels.random and "realisation" not in vars(sc.channels)


def _field_for(sc, est: Estimate) -> tuple:
    """(field, value) the refusal names: communication.tau_s where the delays dominate, else time.steps."""
    big = max(est.parts, key=lambda p: p[1])[0] if est.parts else ""
    if big in ("delay ring", "messages in flight"):
        return "communication.tau_s", max(list(sc.link_tau_s) + [sc.tau_s])
    return "time.steps", sc.steps


def check_scenario_tables(
    steps: int, m: int, links: int, random: bool, path_frame: bool, limit: Limit | None = None
) -> Estimate:
    """The scenario builder's check, before its reference tables are built."""
    return check(scenario_estimate(steps, m, links, random, path_frame), limit, "time.steps", steps)


def check_reference_run(sc, limit: Limit | None = None) -> Estimate:
    """The reference engine's check, before it allocates the Result."""
    est = reference_run_estimate(sc.steps, sc.m, len(sc.topology.links), link_delays(sc), _realisation_pending(sc))
    field, value = _field_for(sc, est)
    return check(est, limit, field, value, hint="use fewer steps, robots or a shorter delay")


def batch_sizes(scenarios, histories: bool = False, kernel: str = "numpy") -> Estimate:
    """:func:`batched_estimate` of a list of scenarios (same m and N)."""
    scs = list(scenarios)
    first = scs[0]
    uniq = list({id(s): s for s in scs}.values())
    G = max((max_neighbours(s) for s in uniq), default=0)
    D = max((max(link_delays(s) + [0]) for s in uniq), default=0)
    refs = len({(s.path, s.formation, s.types, s.omni_heading, s.ts_s) for s in uniq})
    return batched_estimate(
        len(scs),
        first.steps,
        first.m,
        G,
        len(first.topology.links),
        D,
        histories,
        any(s.channels.random for s in uniq),
        sum(_realisation_pending(s) for s in uniq),
        refs,
        len(first.metric_pairs),
        any(s.channels.stale_policy == "predict" for s in uniq),
        kernel,
    )


def check_batch(scenarios, histories: bool = False, kernel: str = "numpy", limit: Limit | None = None) -> Estimate:
    """The batched engine's check, before its plan allocates anything."""
    scs = list(scenarios)
    if not scs:
        return Estimate("the batch")
    est = batch_sizes(scs, histories, kernel)
    field, value = _field_for(scs[0], est)
    return check(
        est,
        limit,
        field,
        value,
        hint="use fewer steps, robots or members" if len(scs) > 1 else "use fewer steps or robots",
    )


def study_estimate(batches, jobs: int = 1, engine: str = "batched") -> Estimate:
    """A study's runs, ``batches`` as the runner groups them (lists of scenarios): the largest batch per
    worker (``jobs`` of them at once, each with a copy of its batch's references), or with one job the
    largest batch plus the channel realisations the study's other scenarios keep once drawn."""
    worst, worst_batch = Estimate("the study"), []
    for b in batches:
        if engine == "reference":
            s = b[0]
            e = reference_run_estimate(s.steps, s.m, len(s.topology.links), link_delays(s), _realisation_pending(s))
        else:
            e = batch_sizes(b, kernel="numba" if engine == "numba" else "numpy")
        if jobs > 1:
            refs = {(s.path, s.formation, s.types, s.omni_heading, s.ts_s): s for s in b}
            e = e.plus("reference tables", sum(reference_tables_bytes(s.steps + 1, s.m) for s in refs.values()))
        if e.total > worst.total:
            worst, worst_batch = e, b
    workers = min(max(int(jobs), 1), max(len(batches), 1))
    if workers > 1:
        return Estimate("the study", tuple((f"{label} x {workers} workers", n * workers) for label, n in worst.parts))
    inside = {id(s) for s in worst_batch}
    kept = sum(
        realisation_bytes(len(s.topology.links), s.steps)
        for b in batches
        for s in b
        if id(s) not in inside and _realisation_pending(s)
    )
    return Estimate("the study", worst.parts).plus("channel realisations the study keeps", kept)


def check_study(
    batches, jobs: int = 1, engine: str = "batched", source: str | None = None, limit: Limit | None = None
) -> Estimate:
    """The study runner's check, after every grid point is validated and before any runs."""
    steps = max((s.steps for b in batches for s in b), default=0)
    return check(
        study_estimate(batches, jobs, engine),
        limit,
        "time.steps",
        steps,
        source,
        hint="use fewer steps, a smaller --batch-size or fewer --jobs",
    )


def check_launch(sc, out, limit: Limit | None = None, disk: Limit | None = None) -> Estimate:
    """``launch``: the node processes' memory, then the bag's and result.npz's size against the free disk."""
    L = len(sc.topology.links)
    hint = "use fewer steps or robots"
    est = check(
        launch_estimate(sc.steps, sc.m, L, sc.channels.random, sc.formation.frame == "path"),
        limit,
        "time.steps",
        sc.steps,
        "launch",
        hint,
    )
    check(
        bag_estimate(sc.steps, sc.m, L),
        disk or free_disk(out),
        "time.steps",
        sc.steps,
        "launch",
        hint="use fewer steps, or an --out folder on a disk with more room",
        fraction=DISK_FRACTION,
        resource="free",
    )
    return est
