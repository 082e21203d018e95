"""The scenario's fields, each declared once: type, default, check and description.

:data:`SCHEMA` lists every field of a scenario file (:class:`~.schema.Field`)
and the attributes built from several of them (:class:`~.schema.Derived`), in
the order they are checked: a check may use what was resolved before it (the
fleet size m from ``robots.types``, the sampling time, the models, the
topology). From it come the defaults (:data:`DEFAULTS`, the paper study's
values), the validation and keyword construction of
:class:`~.scenario.Scenario`, and the field table of docs/scenario-fields.md::

    python -m mixed_coord.core.fields > docs/scenario-fields.md

The ``models`` section comes from the robot-model registry (each model's
dataclass fields, checked by the model itself); paths, formations,
topologies and coupling laws are named from their registries.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from .channels import (
    JITTER_KINDS,
    LOSS_KINDS,
    STALE_POLICIES,
)
from .delay import delay_samples
from .errors import ConfigError, quote, suggest
from .formations import FORMATIONS, formation_from_config
from .laws import COUPLINGS, OMNI_INJECTIONS, SHARING_MODES
from .models import MODELS, type_letters
from .references import PATHS, path_from_config
from .schema import (
    Check,
    Derived,
    Field,
    Resolution,
    assign,
    build_dataclass,
    check_keys,
    choice,
    defaults_of,
    join,
    lookup,
    markdown_table,
    nonneg,
    number,
    one_of,
    param_docs,
    positive,
    positive_int,
    to_plain,
    vector,
    yaml_inline,
)
from .topology import TOPOLOGIES

SCHEMA_VERSION = 1

PAPER_OFFSETS_M = ((0.1, -0.1), (-0.1, 0.1), (0.1, 0.1), (-0.1, -0.1))

#: The file's sections, in file order.
SECTIONS = (
    "schema_version",
    "name",
    "robots",
    "models",
    "time",
    "reference",
    "gains",
    "coupling",
    "communication",
    "perturbations",
    "safety",
    "metrics",
)


from .derived import (  # noqa: E402, F401 (the scenario's derived parts; Perturbation is re-exported)
    Perturbation,
    _channels,
    _link_keys,
    _link_taus,
    _m,
    _perturbation,
    _perturbations,
    _resolve_topology,
    _window_hint,
)

# ---------------------------------------------------------------- checks


def _version(v, path, res):
    if v != SCHEMA_VERSION:
        raise ConfigError(path, v, f"this version reads schema_version {SCHEMA_VERSION}")
    return v


def _name(v, path, res):
    if not isinstance(v, str) or not v:
        raise ConfigError(path, v, "must be a non-empty string")
    return v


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
            if isinstance(value, str):
                raise ConfigError(
                    field,
                    value,
                    f"robot {n + 1}'s type {quote(it)} is unknown; allowed: "
                    f"{', '.join(allowed)}, joined by '-' (e.g. 'u-o-o-u')",
                    hint=suggest(str(it), allowed),
                )
            raise ConfigError(
                f"{field}[{n}]",
                it,
                f"unknown robot type; allowed: {', '.join(allowed)}",
                hint=suggest(str(it), allowed),
            )
        out.append(name)
    return tuple(out)


def _models(v, path, res):
    """Build the model of every type in use (the others' parameters are only key-checked)."""
    types = res.values["types"]
    proto = {t: build_dataclass(MODELS.get(t), v[t], join(path, t)) for t in sorted(set(types))}
    return tuple(proto[t] for t in types)


def _offsets_given(v, res):
    """The file's offsets; a file that gives none for m != 4 robots gets the paper's four, repeated."""
    m = _m(res)
    if res.raw.get("robots", {}).get("initial_offsets_m") is None and m != 4:
        return [list(PAPER_OFFSETS_M[i % 4]) for i in range(m)]
    return v


def _offsets(v, path, res):
    m, offs = _m(res), _offsets_given(v, res)
    if not isinstance(offs, (list, tuple)) or len(offs) != m:
        raise ConfigError(path, offs, f"must be a list of {m} [dx, dy] offsets (one per robot)")
    return tuple(vector(o, join(path, i), 2) for i, o in enumerate(offs))


def _heading(v, path, res):
    m = _m(res)
    if v == "reference":
        return None
    if isinstance(v, (list, tuple)) and len(v) == m:
        return vector(v, path, m)
    raise ConfigError(path, v, f"must be 'reference' or a list of {m} headings in rad")


def _gains(cfg, field, res=None):
    cfg = check_keys(cfg, ("k_x", "k_y", "k_theta"), field)
    return tuple(number(cfg[k], join(field, k), positive=True) for k in ("k_x", "k_y", "k_theta"))


def _law(v, path, res):
    COUPLINGS.get(v, path)
    return v


def _injection(v, path, res):
    injection = choice(v, path, OMNI_INJECTIONS)
    for i, mo in enumerate(res.values["models"]):
        if mo.holonomic and injection not in mo.injections:
            raise ConfigError(
                path, injection, f"robot {i + 1} is a {mo.name}, whose law takes: {', '.join(mo.injections)}"
            )
    return injection


# ---------------------------------------------------------------- registry-derived documentation


def _listed(names) -> str:
    return ", ".join(f"`{n}`" for n in names)


def _by_holonomy(holonomic: bool) -> str:
    return ", ".join(n for n in MODELS if MODELS.get(n).holonomic == holonomic)


def _yaml_type(annotation: str) -> str:
    words = {"float": "number", "int": "integer", "str": "string", "bool": "bool", "tuple": "list", "None": "null"}
    return " or ".join(words.get(a.strip(), a.strip()) for a in str(annotation).split("|"))


_UNITS = {"m": "m", "rad": "rad", "mps": "m/s", "radps": "rad/s", "s": "s"}


def _named(param: str) -> str:
    """'wheel_radius_m' -> 'Wheel radius (m).': the description a parameter's name gives."""
    *words, unit = param.split("_")
    if unit not in _UNITS or not words:
        return param.replace("_", " ").capitalize() + "."
    return " ".join(words).capitalize() + f" ({_UNITS[unit]})."


def _model_rows(f: Field) -> list:
    rows = []
    for name in MODELS:
        cls = MODELS.get(name)
        docs = param_docs(cls)
        for p in dataclasses.fields(cls):
            if p.init:
                doc = re.sub(r"\bNone\b", "null", docs.get(p.name) or _named(p.name))
                rows.append(
                    (
                        f"{f.path}.{name}.{p.name}",
                        _yaml_type(p.type),
                        p.default,
                        f"checked by `{cls.__name__}` for robots of this model",
                        doc,
                    )
                )
    return rows


def _path_kinds() -> str:
    return "; ".join(
        f"`{k}` `{yaml_inline({p.name: p.default for p in dataclasses.fields(PATHS.get(k)) if p.init})}`" for k in PATHS
    )


def _model_defaults() -> dict:
    """Every registered model's parameters, defaults from its dataclass."""
    return {name: {p.name: p.default for p in dataclasses.fields(MODELS.get(name)) if p.init} for name in MODELS}


# ---------------------------------------------------------------- the fields, in the order they are checked

SCHEMA = (
    Field(
        "schema_version",
        "integer",
        SCHEMA_VERSION,
        "The file format's version.",
        Check(_version, str(SCHEMA_VERSION)),
        shown=lambda v, r: SCHEMA_VERSION,
    ),
    Field(
        "name",
        "string",
        "paper",
        "The scenario's name, in run summaries, result metadata and bags.",
        Check(_name, "non-empty string"),
        attr="name",
    ),
    Field(
        "robots.types",
        "string or list",
        "o-u-u-o",
        "The model of each robot 1..m (the fleet size m is its length): letters joined by '-' or a list of "
        "model names or letters; the normalised scenario writes letters.",
        Check(
            lambda v, p, r: parse_types(v, p),
            ", ".join(f"`{letter}` {name}" for letter, name in sorted(type_letters().items())),
        ),
        attr="types",
        shown=lambda v, r: "-".join(MODELS.get(t).type_letter for t in r.values["types"]),
    ),
    # time and the models before the initial state: the checks' order, which decides the error a file with
    # several mistakes gets
    Field(
        "time.ts_s",
        "number",
        0.01,
        "Sampling time Ts (s): inputs are held over each sample (zero-order hold) and the motion is "
        "integrated exactly.",
        positive,
        attr="ts_s",
    ),
    Field(
        "time.steps",
        "integer",
        6000,
        "Number of steps N: states at t_0..t_N, inputs at t_0..t_{N-1}; the run lasts N·Ts (its tables must "
        "fit in memory).",
        positive_int,
        attr="steps",
    ),
    Field(
        "models",
        "mapping",
        _model_defaults(),
        "Every registered robot model's parameters (its dataclass fields and defaults).",
        Check(_models, "checked by the model"),
        attr="models",
        rows=_model_rows,
    ),
    Field(
        "robots.initial_offsets_m",
        "list of m [dx, dy]",
        [list(o) for o in PAPER_OFFSETS_M],
        "Offset o_i (m) of robot i's initial position from its reference position p_i(0); a file that gives "
        "none for m ≠ 4 robots repeats these four.",
        Check(_offsets, "m pairs of finite numbers"),
        attr="initial_offsets_m",
        shown=_offsets_given,
    ),
    Field(
        "robots.initial_heading",
        "string or list",
        "reference",
        "Initial headings θ_i(0) (rad); `reference` starts each robot at its reference heading θ_r,i(0).",
        Check(_heading, "`reference` or a list of m numbers"),
        attr="initial_heading",
    ),
    Field(
        "reference.path",
        "mapping {kind, ...}",
        {"kind": "figure_eight", "a_m": 2.0, "b_m": 1.0, "period_s": 60.0, "center_m": [0.0, 0.0]},
        "The formation centre's path c(t), positions in m, times in s (analytic derivatives to the third); "
        "a file's path replaces the default whole, the parameters it leaves out take its kind's defaults.",
        Check(
            lambda v, p, r: path_from_config(check_keys(v, list(v) if isinstance(v, dict) else (), p), p),
            "`kind` and its parameters: " + _path_kinds(),
        ),
        attr="path",
        shown=lambda v, r: {"kind": r.values["path"].kind, **to_plain(r.values["path"])},
    ),
    Field(
        "reference.formation",
        "mapping {kind, ...} or name",
        {"kind": "triangle"},
        "The robots' references around the centre path: offsets (m, world or path frame) and time lags (s) "
        "per robot; replaced whole like the path (`triangle` is the spec's, m = 4).",
        Check(lambda v, p, r: formation_from_config(v, _m(r), p), "`kind`: " + _listed(FORMATIONS.names())),
        attr="formation",
    ),
    Field(
        "reference.omni_heading",
        "string",
        "zero",
        "Reference heading of the holonomic robots: `zero` (θ_r = 0, the spec) or `path` (the path's "
        "heading, θ̇_r = ω_r); non-holonomic robots always follow the path's heading.",
        one_of(("zero", "path")),
        attr="omni_heading",
    ),
    Field(
        "gains.unicycle",
        "mapping {k_x, k_y, k_theta}",
        {"k_x": 0.4, "k_y": 100.0, "k_theta": 0.5},
        "Gains of the unicycle tracking law (paper eq. 4), v = v_r cos e_θ + k_x e_x + c_x, "
        f"ω = ω_r + k_y v_r e_y sinc(e_θ) + k_θ e_θ + c_y; used by the non-holonomic models ({_by_holonomy(False)}).",
        Check(_gains, "each > 0"),
        attr="unicycle_gains",
    ),
    Field(
        "gains.omni",
        "mapping {k_x, k_y, k_theta}",
        {"k_x": 2.0, "k_y": 1.0, "k_theta": 1.0},
        "Gains K = diag(k_x, k_y, k_θ) of the task-space tracking law (paper eq. 5), q̇ = q̇_r + K e + (c_x, c_y, 0) "
        f"on the world-frame error; used by the holonomic models ({_by_holonomy(True)}).",
        Check(_gains, "each > 0"),
        attr="omni_gains",
    ),
    Field(
        "coupling.law",
        "string",
        "paper",
        "Each link's coupling term, per axis a ∈ {x, y} (e_a the receiver's error, ê_a the neighbour's latest "
        "received one): `paper` k_a ê_a (e_a − ê_a)/√(1 + e_a² + ê_a²) (as printed), `consensus` k_a (e_a − ê_a), "
        "`consensus-saturated` k_a s tanh((e_a − ê_a)/s).",
        Check(_law, _listed(COUPLINGS.names())),
        attr="coupling_law",
    ),
    Field(
        "coupling.sharing",
        "string",
        "as-measured",
        "What robots send: `as-measured` (the paper: the (e_x, e_y) each robot's law uses, body frame for a "
        "non-holonomic robot, world frame for a holonomic one) or `world-frame` (world-frame position errors, "
        "which a non-holonomic receiver turns into its body frame).",
        one_of(SHARING_MODES),
        attr="sharing",
    ),
    Field(
        "coupling.omni_injection",
        "string",
        "task-space",
        "Where a holonomic robot adds the coupling term: `task-space` (to the task-space velocity, the form the "
        "proof uses) or `wheel` (to the wheel speeds, eq. 5 as printed).",
        Check(
            _injection,
            _listed(OMNI_INJECTIONS)
            + "; per model: "
            + "; ".join(f"{n} {', '.join(MODELS.get(n).injections)}" for n in MODELS if MODELS.get(n).holonomic),
        ),
        attr="omni_injection",
    ),
    Field("coupling.k_x", "number", 0.06, "Coupling gain k_x of every topology edge or link that gives none.", nonneg),
    Field("coupling.k_y", "number", 10.0, "Coupling gain k_y of every topology edge or link that gives none.", nonneg),
    Derived("coupling_gains", lambda r: (r.checked["coupling.k_x"], r.checked["coupling.k_y"])),
    Field(
        "coupling.saturation_m",
        "number",
        0.1,
        "s (m) of `consensus-saturated`: each link's term is bounded by k_a·s.",
        positive,
        attr="coupling_saturation_m",
    ),
    Field(
        "communication.topology",
        "string or mapping",
        "complete",
        "The communication graph: directed links (receiver i uses sender j's error) and their gains; the "
        "normalised scenario writes it inline.",
        Check(
            lambda v, p, r: _resolve_topology(v, _m(r), r.values["coupling_gains"], r.base_dir),
            "a name (" + _listed(TOPOLOGIES.names()) + "), a topology file (.yaml, relative to the scenario "
            "file, then config/, then the working directory) or an inline mapping {robots, edges, links}",
        ),
        attr="topology",
        shown=lambda v, r: r.values["topology"].to_dict(),
    ),
    Field(
        "communication.tau_s",
        "number",
        0.0,
        "Delay τ (s) of every link; a receiver counts it in whole samples, d = ⌈τ/Ts⌉ (robust to rounding).",
        nonneg,
        attr="tau_s",
    ),
    Field(
        "communication.link_tau_s",
        "list",
        [],
        "Per-link delays (s), overriding tau_s on the links named.",
        Check(
            lambda v, p, r: _link_taus(v, r.values["topology"], r.values["tau_s"]),
            "`{between: [i, j], tau_s}` (both directions) or `{to: i, from: j, tau_s}`, tau_s >= 0, "
            "on links of the topology",
        ),
        attr="link_tau_s",
        shown=lambda v, r: v or [],
    ),
    Derived("link_delay_steps", lambda r: tuple(delay_samples(x, r.values["ts_s"]) for x in r.values["link_tau_s"])),
    # the channel fields are checked together, into `channels`
    Field(
        "communication.jitter",
        "null or mapping",
        None,
        "Extra delay J >= 0 (s) of every message: `uniform` J ~ U[0, max_s], `shifted-exponential` "
        "J = shift_s + Exp(mean_s), `trace` measured delays (a list, or a file from `mixed-coord bag trace`) drawn "
        "at random (order: sample) or in order from a seeded start (order: replay; per_link: each link's own).",
        allowed="null or `kind`: " + _listed(JITTER_KINDS),
    ),
    Field(
        "communication.loss",
        "null or mapping",
        None,
        "Message loss on every link: `bernoulli` loses each message with probability p; `gilbert-elliott` is a "
        "two-state chain (good -> bad with p_good_bad, bad -> good with p_bad_good) losing with loss_good "
        "(default 0) or loss_bad (default 1).",
        allowed="null or `kind`: " + _listed(LOSS_KINDS) + "; probabilities in [0, 1]",
    ),
    Field(
        "communication.reordering",
        "bool",
        True,
        "true: a message may overtake an earlier one; false: every link is FIFO.",
        allowed="true, false",
    ),
    Field(
        "communication.seed",
        "integer",
        0,
        "Seeds every link's jitter and loss (link l: child l of numpy's SeedSequence(seed).spawn(links)); the "
        "same seed gives the same deliveries in every engine.",
        allowed="integer >= 0",
    ),
    Field(
        "communication.stale",
        "mapping {policy, max_age_s}",
        {"policy": "hold", "max_age_s": None},
        "What a receiver does with the value it holds: `hold` uses it whatever its age (the paper), "
        "`drop-after-age` takes no term from that neighbour once it is older than max_age_s (s, in whole "
        "samples), `predict` assumes the neighbour moved as its reference since.",
        allowed="`policy`: " + _listed(STALE_POLICIES) + "; max_age_s >= 0 with drop-after-age only",
    ),
    Field(
        "communication.link_channels",
        "list",
        [],
        "Per-link jitter and loss, overriding communication.jitter and loss on the links named.",
        allowed="`{between: [i, j] | to: i, from: j, jitter, loss}` on links of the topology",
    ),
    Derived(
        "channels",
        lambda r: _channels(
            r.data["communication"],
            r.values["topology"],
            r.values["link_tau_s"],
            r.values["ts_s"],
            r.values["steps"],
            r.base_dir,
        ),
    ),
    Field(
        "perturbations",
        "list",
        [
            {"kind": "drive-away", "robot": 2, "start_step": 1500, "stop_step": 1700, "twist": [0.5, 0.0, 0.0]},
            {"kind": "drive-away", "robot": 4, "start_step": 3500, "stop_step": 3700, "twist": [0.5, 0.0, 0.0]},
        ],
        "Disturbances of one robot over steps [start_step, stop_step): `drive-away` applies the fixed body "
        "twist (u, s, r) (m/s, m/s, rad/s; a unicycle's s must be 0) instead of its law, still measuring and "
        "sharing; `push` adds the world-frame velocity (ẋ, ẏ) (m/s) to its motion.",
        Check(
            _perturbations,
            "`{kind: drive-away, robot, start_step, stop_step, twist}` or `{kind: push, robot, "
            "start_step, stop_step, velocity_mps}`; robot 1..m, 0 <= start_step < stop_step <= N",
        ),
        attr="perturbations",
    ),
    Field(
        "safety.max_error_m",
        "number",
        100.0,
        "A position error (m) above this stops the run as diverged.",
        positive,
        attr="max_error_m",
    ),
    Field(
        "metrics.formation_pairs",
        "string",
        "all",
        "The robot pairs the formation metric P_T^form sums over: `all` (every pair, the spec) or `edges` "
        "(the communication graph's edges: O(edges), for large fleets).",
        one_of(("all", "edges")),
        attr="formation_pairs",
    ),
)

FIELDS = {f.path: f for f in SCHEMA if isinstance(f, Field)}

#: Defaults: the paper study. A scenario file overrides any part.
DEFAULTS: dict[str, Any] = defaults_of(SCHEMA, SECTIONS)


def normalised(data: dict, res: Resolution) -> dict:
    """``data`` with every field written as the normalised scenario writes it (types as letters, topology inline)."""
    for f in FIELDS.values():
        if f.shown is not None:
            assign(data, f.path, f.shown(lookup(data, f.path), res))
    return data


def field_table() -> str:
    """docs/scenario-fields.md: every field's path, type, default, what it allows and what it means."""
    return (
        "# Scenario fields\n\n"
        "<!-- Generated from mixed_coord/core/fields.py: `python -m mixed_coord.core.fields > "
        "docs/scenario-fields.md` (or `mixed-coord scenario fields`); test/core/test_fields.py checks that it "
        "is current. -->\n\n"
        "Every field of a scenario file, with its default (the paper study's value: a file only needs what "
        "it changes). Robots are numbered 1..m; m is the length of `robots.types`. "
        "`reference.path` and `reference.formation` replace their defaults whole; every other section is "
        "merged field by field. See [scenarios.md](scenarios.md) for the format and examples.\n\n"
        + markdown_table(SCHEMA, SECTIONS)
    )


if __name__ == "__main__":
    print(field_table(), end="")
