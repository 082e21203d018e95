"""The derived parts of a scenario, built from their fields: perturbations, the topology, per-link delays and
channels (:mod:`mixed_coord.core.fields` declares the fields and calls these)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path as FsPath

from .channels import (
    Channels,
    LinkChannel,
    parse_jitter,
    parse_loss,
    parse_stale,
)
from .errors import ConfigError, quote, suggest
from .resources import config_dir
from .schema import (
    check_keys,
    choice,
    join,
    number,
    vector,
)
from .topology import TOPOLOGIES, Topology, generate, load_topology_file, topology_from_dict


def _m(res) -> int:
    return len(res.values["types"])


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


def _resolve_topology(spec, m: int, default_gains, base_dir: FsPath | None) -> Topology:
    field = "communication.topology"
    if isinstance(spec, dict):
        return topology_from_dict(spec, default_gains, m, field)
    if not isinstance(spec, str) or not spec:
        raise ConfigError(field, spec, "must be a topology name, a topology file path, or an inline mapping")
    if spec in TOPOLOGIES:
        return generate(spec, m, default_gains, field)
    if spec.endswith((".yaml", ".yml")) or "/" in spec:
        cands = (
            [FsPath(spec)]
            if FsPath(spec).is_absolute()
            else [d / spec for d in ([base_dir] if base_dir else []) + [config_dir(), FsPath.cwd()]]
        )
        for c in cands:
            if c.is_file():
                return load_topology_file(c, default_gains, m)
        raise ConfigError(field, spec, f"no such topology file (looked in: {', '.join(str(c.parent) for c in cands)})")
    raise ConfigError(
        field,
        spec,
        f"unknown topology; named topologies: {', '.join(TOPOLOGIES.names())}, or give a path to a topology .yaml file",
        hint=suggest(spec, TOPOLOGIES.names()),
    )


def _link_taus(cfg, topo: Topology, tau_s: float) -> tuple:
    taus = [tau_s] * len(topo.links)
    entries = cfg if cfg is not None else []
    if not isinstance(entries, list):
        raise ConfigError(
            "communication.link_tau_s",
            entries,
            "must be a list of {between: [i, j], tau_s: s} or {to: i, from: j, tau_s: s}",
        )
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
    per = [
        LinkChannel(t, jit.for_link(f"{r + 1}<-{s + 1}", "communication.jitter"), loss)
        for t, (r, s) in zip(link_tau, topo.links)
    ]
    entries = com.get("link_channels") or []
    if not isinstance(entries, list):
        raise ConfigError(
            "communication.link_channels",
            entries,
            "must be a list of {between: [i, j] | to: i, from: j, jitter: ..., loss: ...}",
        )
    for n, e in enumerate(entries):
        f = join("communication.link_channels", n)
        for idx in _link_keys(e, f, topo, ("jitter", "loss")):
            lc = per[idx]
            r, s = topo.links[idx]
            per[idx] = LinkChannel(
                lc.tau_s,
                parse_jitter(e["jitter"], join(f, "jitter"), base_dir).for_link(f"{r + 1}<-{s + 1}", join(f, "jitter"))
                if "jitter" in e
                else lc.jitter,
                parse_loss(e["loss"], join(f, "loss")) if "loss" in e else lc.loss,
            )
    reorder = com.get("reordering", True)
    if not isinstance(reorder, bool):
        raise ConfigError("communication.reordering", reorder, "must be true or false")
    seed = number(com.get("seed", 0), "communication.seed", integer=True, nonneg=True)
    policy, age = parse_stale(com.get("stale"), ts)
    return Channels(tuple(per), reorder, int(seed), policy, age, ts, steps)


def _perturbations(perts, path, res):
    perts = perts or []
    if not isinstance(perts, list):
        raise ConfigError(path, perts, "must be a list of perturbations")
    v = res.values
    return tuple(_perturbation(p, n, _m(res), v["steps"], v["models"]) for n, p in enumerate(perts))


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
        raise ConfigError(
            join(f, "start_step" if not 0 <= start < steps else "stop_step"),
            [start, stop],
            f"the window [start_step, stop_step) must lie inside the run, 0 <= start < stop <= {steps}",
            hint=_window_hint(kind, robot, key, motion, stop - start, steps),
        )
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
    moved = (
        f"{{kind: {kind}, robot: {robot}, start_step: {start}, stop_step: {stop}, "
        f"{key}: [{', '.join(repr(x) for x in motion)}]}}"
    )
    return (
        f"remove the perturbations with --set 'perturbations=[]', or replace the list with windows inside "
        f"the run, e.g. --set 'perturbations=[{moved}]'"
    )
