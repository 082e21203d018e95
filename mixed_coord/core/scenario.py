"""Scenario files: every number of the study as a typed, validated field.

A scenario is YAML with a ``schema_version``; every field has a default (the
paper study's value, paper-study.md), so a file only needs what it changes.
It is validated once, here, into a frozen :class:`Scenario`; everything
downstream trusts it. ``mixed-coord scenario show paper`` prints the full
preset, which ``mixed-coord run FILE`` accepts unchanged.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from .channels import Channels, LinkChannel, parse_jitter, parse_loss, parse_stale
from .delay import delay_samples
from .errors import ConfigError, quote
from .fleet_reference import FleetReference, fleet_reference
from .formations import Formation, formation_from_config
from .io import read_yaml
from .laws import COUPLINGS, OMNI_INJECTIONS, SHARING_MODES
from .memory import check_scenario_tables
from .models import MODELS, type_letters
from .references import Path, path_from_config
from .resources import builtin_scenarios, config_dir
from .schema import build_dataclass, check_keys, choice, join, number, to_plain, vector
from .topology import Topology, generate, load_topology_file, topology_from_dict, TOPOLOGIES

SCHEMA_VERSION = 1

PAPER_OFFSETS_M = ((0.1, -0.1), (-0.1, 0.1), (0.1, 0.1), (-0.1, -0.1))

#: Defaults: the paper study (paper-study.md). A scenario file overrides any part.
DEFAULTS: dict[str, Any] = {
    "schema_version": SCHEMA_VERSION,
    "name": "paper",
    "robots": {"types": "o-u-u-o", "initial_offsets_m": [list(o) for o in PAPER_OFFSETS_M],
               "initial_heading": "reference"},
    # every registered model's parameters, defaults from its dataclass
    "models": {name: {f.name: f.default for f in dataclasses.fields(MODELS.get(name)) if f.init}
               for name in MODELS},
    "time": {"ts_s": 0.01, "steps": 6000},
    "reference": {"path": {"kind": "figure_eight", "a_m": 2.0, "b_m": 1.0, "period_s": 60.0,
                           "center_m": [0.0, 0.0]},
                  "formation": {"kind": "triangle"}, "omni_heading": "zero"},
    "gains": {"unicycle": {"k_x": 0.4, "k_y": 100.0, "k_theta": 0.5},
              "omni": {"k_x": 2.0, "k_y": 1.0, "k_theta": 1.0}},
    "coupling": {"law": "paper", "sharing": "as-measured", "omni_injection": "task-space",
                 "k_x": 0.06, "k_y": 10.0, "saturation_m": 0.1},
    "communication": {"topology": "complete", "tau_s": 0.0, "link_tau_s": [], "jitter": None, "loss": None,
                      "reordering": True, "seed": 0, "stale": {"policy": "hold", "max_age_s": None},
                      "link_channels": []},
    "perturbations": [
        {"kind": "drive-away", "robot": 2, "start_step": 1500, "stop_step": 1700, "twist": [0.5, 0.0, 0.0]},
        {"kind": "drive-away", "robot": 4, "start_step": 3500, "stop_step": 3700, "twist": [0.5, 0.0, 0.0]},
    ],
    "safety": {"max_error_m": 100.0},
    "metrics": {"formation_pairs": "all"},
}

_SECTIONS = tuple(DEFAULTS)


@dataclass(frozen=True)
class Perturbation:
    """A disturbance of one robot over steps k ∈ [start_step, stop_step).

    ``drive-away``: the robot ignores its law and applies the fixed body twist
    ``twist`` = (u, s, r) (a unicycle's s must be 0); it keeps measuring and sharing.
    ``push``: the world-frame velocity ``velocity_mps`` = (ẋ, ẏ) is added to its motion.
    """

    kind: str
    robot: int  # 0-based
    start_step: int
    stop_step: int
    twist: tuple = (0.0, 0.0, 0.0)
    velocity_mps: tuple = (0.0, 0.0)

    def active(self, k: int) -> bool:
        return self.start_step <= k < self.stop_step


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Robots are 0-based here, 1-based in files and messages.

    Attributes
    ----------
    types : tuple of str, length m
        Registered model names per robot ('unicycle', 'omni3', ...).
    models : tuple of RobotModel, length m
    ts_s, steps : float, int
        Sampling time Ts (s) and number of steps N (states at t_0..t_N).
    path, formation, omni_heading
        The reference.
    unicycle_gains, omni_gains : (k_x, k_y, k_θ)
        The gains of the unicycle-family law (non-holonomic models) and of the
        task-space law (holonomic models); :meth:`law_gains` picks a robot's.
    coupling_law, sharing, omni_injection : str
    coupling_saturation_m : float
        s of ``consensus-saturated`` (each link's term is bounded by k·s).
    channels : Channels
        Per-link jitter and loss, reordering, seed and stale-data policy
        (``channels.realisation`` gives every message's arrival sample).
    topology : Topology
    link_delay_steps : tuple of int
        Delay d of each topology link in samples.
    perturbations : tuple of Perturbation
    initial_offsets_m : tuple of (dx, dy)
    initial_heading : tuple of float or None
        Initial headings (rad); None means each robot's θ_r(0).
    max_error_m : float
        A position error above this stops the run (divergence).
    formation_pairs : {'all', 'edges'}
        Pairs P_T^form sums over: every pair (the spec) or the communication
        graph's edges (O(edges), for large fleets).
    data : dict
        The full normalised mapping (topology inline), as ``scenario show`` prints it.
    """

    name: str
    types: tuple
    models: tuple
    ts_s: float
    steps: int
    path: Path
    formation: Formation
    omni_heading: str
    unicycle_gains: tuple
    omni_gains: tuple
    coupling_law: str
    sharing: str
    omni_injection: str
    coupling_gains: tuple
    topology: Topology
    tau_s: float
    link_tau_s: tuple
    link_delay_steps: tuple
    perturbations: tuple
    initial_offsets_m: tuple
    initial_heading: tuple | None
    max_error_m: float
    formation_pairs: str
    coupling_saturation_m: float
    channels: Channels
    data: dict = field(repr=False, compare=False)
    source: str | None = field(default=None, compare=False)

    @property
    def m(self) -> int:
        return len(self.types)

    @property
    def body_frame(self) -> np.ndarray:
        """(m,) bool: robots whose errors are in their body frame (non-holonomic models)."""
        return np.array([not mo.holonomic for mo in self.models])

    def law_gains(self, i: int) -> tuple:
        """(k_x, k_y, k_θ) of robot i's tracking law (by its model's ``gains_section``)."""
        return self.omni_gains if self.models[i].holonomic else self.unicycle_gains

    @property
    def type_string(self) -> str:
        """Types as the spec writes them, e.g. 'o-u-u-o'."""
        return "-".join(MODELS.get(t).type_letter for t in self.types)

    @property
    def times(self) -> np.ndarray:
        """(N + 1,) sample times t_k = k Ts."""
        return np.arange(self.steps + 1) * self.ts_s

    @cached_property
    def reference(self) -> FleetReference:
        """The fleet's reference (read-only arrays, shared by scenarios that differ only elsewhere)."""
        return _shared_reference(self.path, self.formation, tuple(bool(b) for b in self.body_frame), self.ts_s,
                                 self.steps, self.omni_heading)

    @property
    def metric_pairs(self) -> np.ndarray:
        """(P, 2) robot pairs (i < j, 0-based) that P_T^form sums over."""
        from .metrics import pair_indices

        if self.formation_pairs == "all":
            return pair_indices(self.m)
        return np.array(self.topology.edges(), dtype=np.int64).reshape(-1, 2)

    def initial_state(self) -> np.ndarray:
        """(m, 3) initial poses: p_i(0) + o_i, heading θ_r,i(0) (or the given headings)."""
        ref = self.reference.q_ref[0]
        q0 = ref.copy()
        q0[:, :2] = ref[:, :2] + np.asarray(self.initial_offsets_m, float)
        if self.initial_heading is not None:
            q0[:, 2] = np.asarray(self.initial_heading, float)
        return q0

    def to_yaml(self) -> str:
        import yaml

        return yaml.safe_dump(self.data, sort_keys=False, default_flow_style=None, width=100)


@lru_cache(maxsize=32)
def _shared_reference(path, formation, body_frame, ts_s, steps, omni_heading) -> FleetReference:
    # A pure memo: studies build thousands of scenarios over a handful of distinct references.
    ref = fleet_reference(path, formation, body_frame, np.arange(steps + 1) * ts_s, omni_heading)
    for a in (ref.t, ref.q_ref, ref.qdot_ref, ref.v_ref, ref.omega_ref):
        a.flags.writeable = False
    return ref


def _deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and k not in ("formation", "path"):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def parse_types(value, field: str = "robots.types") -> tuple:
    """'o-u-u-o', ['omni3', 'unicycle', ...] or ['o', 'u', ...] -> registered model names."""
    if isinstance(value, str):
        items = value.split("-")
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise ConfigError(field, value, "must be a type string like 'u-o-o-u' or a list of model names")
    if not items or items == [""]:
        raise ConfigError(field, value, "must name at least one robot")
    out = []
    for n, it in enumerate(items):
        letters = type_letters()
        name = letters.get(it, it) if isinstance(it, str) else it
        if name not in MODELS:
            allowed = sorted(set(letters) | set(MODELS.names()))
            from .errors import suggest

            if isinstance(value, str):
                raise ConfigError(field, value, f"robot {n + 1}'s type {quote(it)} is unknown; allowed: "
                                  f"{', '.join(allowed)}, joined by '-' (e.g. 'u-o-o-u')", hint=suggest(str(it), allowed))
            raise ConfigError(f"{field}[{n}]", it, f"unknown robot type; allowed: {', '.join(allowed)}",
                              hint=suggest(str(it), allowed))
        out.append(name)
    return tuple(out)


def _perturbation(p, n: int, m: int, steps: int, models) -> Perturbation:
    f = join("perturbations", n)
    kind = p.get("kind") if isinstance(p, dict) else None
    choice(kind, join(f, "kind"), ("drive-away", "push"))
    keys = ("kind", "robot", "start_step", "stop_step") + (("twist",) if kind == "drive-away" else ("velocity_mps",))
    check_keys(p, keys, f, required=keys)
    robot = number(p["robot"], join(f, "robot"), integer=True)
    if not 1 <= robot <= m:
        raise ConfigError(join(f, "robot"), robot, f"must name a robot 1..{m}")
    start = number(p["start_step"], join(f, "start_step"), integer=True)
    stop = number(p["stop_step"], join(f, "stop_step"), integer=True)
    if kind == "drive-away":
        key, motion = "twist", vector(p["twist"], join(f, "twist"), 3)
        model = models[robot - 1]
        try:
            model.check_twist(motion, join(f, "twist"))
        except ConfigError as exc:
            raise ConfigError(exc.field, list(motion), f"robot {robot} is a {model.name}: {exc.allowed}") from None
    else:
        key, motion = "velocity_mps", vector(p["velocity_mps"], join(f, "velocity_mps"), 2)
    if not (0 <= start < stop <= steps):
        raise ConfigError(join(f, "start_step" if not 0 <= start < steps else "stop_step"), [start, stop],
                          f"the window [start_step, stop_step) must lie inside the run, 0 <= start < stop <= {steps}",
                          hint=_window_hint(kind, robot, key, motion, stop - start, steps))
    if kind == "drive-away":
        return Perturbation(kind, robot - 1, start, stop, twist=motion)
    return Perturbation(kind, robot - 1, start, stop, velocity_mps=motion)


def _window_hint(kind: str, robot: int, key: str, motion: tuple, length: int, steps: int) -> str:
    """How to proceed when a perturbation lies outside the run (e.g. the paper's after ``time.steps=1000``).

    ``--set`` replaces a whole value (it has no list indices), so the example gives
    the whole list: this perturbation moved to start a quarter into the run.
    """
    start = steps // 4
    stop = start + max(1, min(length, steps - start))
    moved = (f"{{kind: {kind}, robot: {robot}, start_step: {start}, stop_step: {stop}, "
             f"{key}: [{', '.join(repr(x) for x in motion)}]}}")
    return (f"remove the perturbations with --set 'perturbations=[]', or replace the list with windows inside "
            f"the run, e.g. --set 'perturbations=[{moved}]'")


def _gains(cfg, field):
    cfg = check_keys(cfg, ("k_x", "k_y", "k_theta"), field)
    return tuple(number(cfg[k], join(field, k), positive=True) for k in ("k_x", "k_y", "k_theta"))


def _resolve_topology(spec, m: int, default_gains, base_dir: FsPath | None) -> Topology:
    field = "communication.topology"
    if isinstance(spec, dict):
        return topology_from_dict(spec, default_gains, m, field)
    if not isinstance(spec, str) or not spec:
        raise ConfigError(field, spec, "must be a topology name, a topology file path, or an inline mapping")
    if spec in TOPOLOGIES:
        return generate(spec, m, default_gains, field)
    if spec.endswith((".yaml", ".yml")) or "/" in spec:
        cands = [FsPath(spec)] if FsPath(spec).is_absolute() else \
            [d / spec for d in ([base_dir] if base_dir else []) + [config_dir(), FsPath.cwd()]]
        for c in cands:
            if c.is_file():
                return load_topology_file(c, default_gains, m)
        raise ConfigError(field, spec, f"no such topology file (looked in: {', '.join(str(c.parent) for c in cands)})")
    from .errors import suggest

    raise ConfigError(field, spec, f"unknown topology; named topologies: {', '.join(TOPOLOGIES.names())}, "
                      "or give a path to a topology .yaml file", hint=suggest(spec, TOPOLOGIES.names()))


def _link_taus(cfg, topo: Topology, tau_s: float) -> tuple:
    taus = [tau_s] * len(topo.links)
    entries = cfg if cfg is not None else []
    if not isinstance(entries, list):
        raise ConfigError("communication.link_tau_s", entries, "must be a list of {between: [i, j], tau_s: s} "
                          "or {to: i, from: j, tau_s: s}")
    for n, e in enumerate(entries):
        f = join("communication.link_tau_s", n)
        idx = _link_keys(e, f, topo, ("tau_s",), "{between: [i, j], tau_s: s} or {to: i, from: j, tau_s: s}")
        tau = number(e["tau_s"], join(f, "tau_s"), nonneg=True)
        for li in idx:
            taus[li] = tau
    return tuple(taus)


def _link_keys(e, f: str, topo: Topology, extra: tuple, form: str | None = None) -> list:
    """Directed links named by a per-link entry {between: [i, j]} or {to: i, from: j} (1-based) -> link indices.

    ``extra``: the entry's other keys; all required when ``form`` (the entry's shape, for messages) is given.
    """
    if not isinstance(e, dict):
        raise ConfigError(f, e, f"must be {form or '{between: [i, j], ...} or {to: i, from: j, ...}'}")
    need = extra if form else ()
    if "between" in e:
        check_keys(e, ("between",) + extra, f, required=("between",) + need)
        pair = e["between"]
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ConfigError(join(f, "between"), pair, "must be two robot numbers [i, j]")
        dirs = [(pair[0], pair[1]), (pair[1], pair[0])]
    else:
        check_keys(e, ("to", "from") + extra, f, required=("to", "from") + need)
        dirs = [(e["to"], e["from"])]
    out = []
    for r, s in dirs:
        for v in (r, s):
            number(v, f, integer=True)
        key = (int(r) - 1, int(s) - 1)
        if key not in topo.links:
            raise ConfigError(f, [int(r), int(s)], f"there is no link {s} -> {r} in topology {quote(topo.name)}")
        out.append(topo.link_index(*key))
    return out


def _channels(com: dict, topo: Topology, link_tau: tuple, ts: float, steps: int, base_dir) -> Channels:
    jit = parse_jitter(com.get("jitter"), "communication.jitter", base_dir)
    loss = parse_loss(com.get("loss"), "communication.loss")
    per = [LinkChannel(t, jit.for_link(f"{r + 1}<-{s + 1}", "communication.jitter"), loss)
           for t, (r, s) in zip(link_tau, topo.links)]
    entries = com.get("link_channels") or []
    if not isinstance(entries, list):
        raise ConfigError("communication.link_channels", entries, "must be a list of {between: [i, j] | to: i, "
                          "from: j, jitter: ..., loss: ...}")
    for n, e in enumerate(entries):
        f = join("communication.link_channels", n)
        for idx in _link_keys(e, f, topo, ("jitter", "loss")):
            lc = per[idx]
            r, s = topo.links[idx]
            per[idx] = LinkChannel(lc.tau_s, parse_jitter(e["jitter"], join(f, "jitter"), base_dir).for_link(
                                       f"{r + 1}<-{s + 1}", join(f, "jitter")) if "jitter" in e else lc.jitter,
                                   parse_loss(e["loss"], join(f, "loss")) if "loss" in e else lc.loss)
    reorder = com.get("reordering", True)
    if not isinstance(reorder, bool):
        raise ConfigError("communication.reordering", reorder, "must be true or false")
    seed = number(com.get("seed", 0), "communication.seed", integer=True, nonneg=True)
    policy, age = parse_stale(com.get("stale"), ts)
    return Channels(tuple(per), reorder, int(seed), policy, age, ts, steps)


def scenario_from_dict(raw: Any, source: str | None = None, base_dir: FsPath | None = None) -> Scenario:
    """Validate a scenario mapping (missing parts take the paper's defaults)."""
    try:
        return _build(raw, base_dir)
    except ConfigError as exc:
        raise exc.with_source(source) if source else exc


def _build(raw, base_dir) -> Scenario:
    if raw is None:
        raw = {}
    check_keys(raw, _SECTIONS, "")
    if "schema_version" in raw and raw["schema_version"] != SCHEMA_VERSION:
        raise ConfigError("schema_version", raw["schema_version"], f"this version reads schema_version {SCHEMA_VERSION}")
    for sec in ("robots", "models", "time", "reference", "gains", "coupling", "communication", "safety", "metrics"):
        if sec in raw:
            check_keys(raw[sec], DEFAULTS[sec], sec)
    for sec in ("models", "gains"):
        for k, v in (raw.get(sec) or {}).items():
            if v is not None:
                check_keys(v, DEFAULTS[sec][k], join(sec, k))
    d = _deep_merge(DEFAULTS, raw)
    name = d["name"]
    if not isinstance(name, str) or not name:
        raise ConfigError("name", name, "must be a non-empty string")

    types = parse_types(d["robots"]["types"])
    m = len(types)
    time = d["time"]
    ts = number(time["ts_s"], "time.ts_s", positive=True)
    steps = number(time["steps"], "time.steps", integer=True, positive=True)

    proto = {t: build_dataclass(MODELS.get(t), d["models"][t], join("models", t)) for t in sorted(set(types))}
    models = tuple(proto[t] for t in types)

    offs = d["robots"]["initial_offsets_m"]
    if raw.get("robots", {}).get("initial_offsets_m") is None and m != 4:
        offs = [list(PAPER_OFFSETS_M[i % 4]) for i in range(m)]
        d["robots"]["initial_offsets_m"] = offs
    if not isinstance(offs, (list, tuple)) or len(offs) != m:
        raise ConfigError("robots.initial_offsets_m", offs, f"must be a list of {m} [dx, dy] offsets (one per robot)")
    offsets = tuple(vector(o, join("robots.initial_offsets_m", i), 2) for i, o in enumerate(offs))
    head = d["robots"]["initial_heading"]
    if head == "reference":
        heading = None
    elif isinstance(head, (list, tuple)) and len(head) == m:
        heading = vector(head, "robots.initial_heading", m)
    else:
        raise ConfigError("robots.initial_heading", head, f"must be 'reference' or a list of {m} headings in rad")

    ref = d["reference"]
    path = path_from_config(check_keys(ref["path"], list(ref["path"]), "reference.path"))
    formation = formation_from_config(ref["formation"], m)
    omni_heading = choice(ref["omni_heading"], "reference.omni_heading", ("zero", "path"))

    ug = _gains(d["gains"]["unicycle"], "gains.unicycle")
    og = _gains(d["gains"]["omni"], "gains.omni")

    cp = d["coupling"]
    law = cp["law"]
    COUPLINGS.get(law, "coupling.law")
    sharing = choice(cp["sharing"], "coupling.sharing", SHARING_MODES)
    injection = choice(cp["omni_injection"], "coupling.omni_injection", OMNI_INJECTIONS)
    for i, mo in enumerate(models):
        if mo.holonomic and injection not in mo.injections:
            raise ConfigError("coupling.omni_injection", injection,
                              f"robot {i + 1} is a {mo.name}, whose law takes: {', '.join(mo.injections)}")
    kxy = (number(cp["k_x"], "coupling.k_x", nonneg=True), number(cp["k_y"], "coupling.k_y", nonneg=True))
    sat = number(cp["saturation_m"], "coupling.saturation_m", positive=True)

    com = d["communication"]
    topo = _resolve_topology(com["topology"], m, kxy, base_dir)
    tau = number(com["tau_s"], "communication.tau_s", nonneg=True)
    link_tau = _link_taus(com.get("link_tau_s"), topo, tau)
    delays = tuple(delay_samples(x, ts) for x in link_tau)
    channels = _channels(com, topo, link_tau, ts, steps, base_dir)

    perts = d["perturbations"] or []
    if not isinstance(perts, list):
        raise ConfigError("perturbations", perts, "must be a list of perturbations")
    perturbations = tuple(_perturbation(p, n, m, steps, models) for n, p in enumerate(perts))

    safety = d["safety"]
    max_err = number(safety["max_error_m"], "safety.max_error_m", positive=True)
    formation_pairs = choice(d["metrics"]["formation_pairs"], "metrics.formation_pairs", ("all", "edges"))

    # Normalised, fully explicit data (topology inline) for `scenario show` and Result metadata.
    d["schema_version"] = SCHEMA_VERSION
    d["robots"]["types"] = "-".join(MODELS.get(t).type_letter for t in types)
    d["reference"]["path"] = {"kind": path.kind, **to_plain(path)}
    d["communication"]["topology"] = topo.to_dict()
    d["communication"]["link_tau_s"] = com.get("link_tau_s") or []
    d = to_plain(d)

    # Refuse tables that would not fit before building them (the reference below, the realisation later).
    check_scenario_tables(steps, m, len(topo.links), channels.random, formation.frame == "path")
    sc = Scenario(name, types, models, ts, steps, path, formation, omni_heading, ug, og, law, sharing, injection,
                  kxy, topo, tau, link_tau, delays, perturbations, offsets, heading, max_err, formation_pairs, sat,
                  channels, d)
    ref = sc.reference  # validates the references (a non-holonomic robot's reference speed must stay > 0)
    for i, mo in enumerate(models):
        mo.check_reference(i, ref.t, ref.v_ref[:, i], ref.omega_ref[:, i])
    return sc


def set_dotted(raw: dict, dotted: str, value: Any) -> dict:
    """Return a copy of ``raw`` with ``a.b.c`` set to ``value`` (creating sections)."""
    out = copy.deepcopy(raw) if raw else {}
    node = out
    parts = dotted.split(".")
    for p in parts[:-1]:
        if not isinstance(node.get(p), dict):
            node[p] = {}
        node = node[p]
    node[parts[-1]] = value
    return out


def resolve_source(spec: str | None) -> tuple[dict, str, FsPath | None]:
    """A scenario name ('paper') or file path -> (raw mapping, source label, base folder)."""
    spec = spec or "paper"
    p = FsPath(spec)
    if not p.exists():
        shipped = builtin_scenarios()
        if spec in shipped:
            p = shipped[spec]
        elif not spec.endswith((".yaml", ".yml")) and "/" not in spec:
            from .errors import suggest

            raise ConfigError("scenario", spec, f"no such file, and not a built-in scenario "
                              f"(built-in: {', '.join(shipped) or 'none'})", hint=suggest(spec, shipped))
    raw = read_yaml(p)
    if raw is not None and not isinstance(raw, dict):
        raise ConfigError("", raw, "a scenario file must be a YAML mapping of sections", str(p))
    return raw or {}, str(p), p.parent


def load_scenario(spec: str | None = None, overrides: dict[str, Any] | None = None) -> Scenario:
    """Load a scenario by built-in name or path, with dotted-path overrides applied before validation."""
    raw, source, base = resolve_source(spec)
    for k, v in (overrides or {}).items():
        raw = set_dotted(raw, k, v)
    return scenario_from_dict(raw, source, base)
