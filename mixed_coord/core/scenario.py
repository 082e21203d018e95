"""Scenario files: every number of the study as a typed, validated field.

A scenario is YAML with a ``schema_version``; every field has a default (the
paper study's value, paper-study.md), so a file only needs what it changes.
It is validated once, here, into a frozen :class:`Scenario`; everything
downstream trusts it. ``mixed-coord scenario show paper`` prints the full
preset, which ``mixed-coord run FILE`` accepts unchanged.

The fields themselves (type, default, check, description) are declared once,
in :mod:`.fields`; :func:`scenario_from_dict` runs their checks in order and
builds the :class:`Scenario` from the results by keyword.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from .channels import Channels
from .errors import ConfigError
from .fields import (  # noqa: F401
    DEFAULTS,
    FIELDS,
    PAPER_OFFSETS_M,
    SCHEMA,
    SCHEMA_VERSION,
    SECTIONS,
    Perturbation,
    _model_defaults,
    normalised,
    parse_types,
)
from .fleet_reference import FleetReference, fleet_reference
from .formations import Formation
from .io import read_yaml
from .memory import check_scenario_tables
from .models import MODELS
from .references import Path
from .resources import builtin_scenarios
from .schema import Resolution, check_keys, join, to_plain
from .topology import Topology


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
        return _shared_reference(
            self.path, self.formation, tuple(bool(b) for b in self.body_frame), self.ts_s, self.steps, self.omni_heading
        )

    @property
    def metric_pairs(self) -> np.ndarray:
        """(P, 2) robot pairs (i < j, 0-based) that P_T^form sums over."""
        from .metrics import pair_indices

        if self.formation_pairs == "all":
            return pair_indices(self.m)
        return np.array(self.topology.edges(), dtype=np.int64).reshape(-1, 2)

    def with_channel_seed(self, seed: int) -> Scenario:
        """This scenario with ``communication.seed = seed`` (another channel realisation), without validating
        everything again: the same as loading it with that override."""
        import dataclasses

        data = copy.deepcopy(self.data)
        data["communication"]["seed"] = int(seed)
        return dataclasses.replace(self, channels=dataclasses.replace(self.channels, seed=int(seed)), data=data)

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


def scenario_from_dict(raw: Any, source: str | None = None, base_dir: FsPath | None = None) -> Scenario:
    """Validate a scenario mapping (missing parts take the paper's defaults)."""
    try:
        return _build(raw, base_dir)
    except ConfigError as exc:
        raise (exc.with_source(source) if source else exc) from None


def _build(raw, base_dir) -> Scenario:
    if raw is None:
        raw = {}
    check_keys(raw, SECTIONS, "")
    if set(DEFAULTS["models"]) != set(MODELS):  # a model registered after this module was imported (a plug-in)
        DEFAULTS["models"] = _model_defaults()
    if "schema_version" in raw:  # the version first: another version's file is told so, not its unknown keys
        FIELDS["schema_version"].check(raw["schema_version"], "schema_version", None)
    for sec in SECTIONS:
        if sec in raw and isinstance(DEFAULTS[sec], dict):
            check_keys(raw[sec], DEFAULTS[sec], sec)
    for sec in ("models", "gains"):  # sections of mappings, merged key by key
        for k, v in (raw.get(sec) or {}).items():
            if v is not None:
                check_keys(v, DEFAULTS[sec][k], join(sec, k))
    res = Resolution(raw, _deep_merge(DEFAULTS, raw), base_dir)
    for item in SCHEMA:  # every field's check, in order; each result becomes a Scenario attribute
        item.resolve(res)
    v = res.values
    # Normalised, fully explicit data (topology inline) for `scenario show` and Result metadata.
    data = to_plain(normalised(res.data, res))

    # Refuse tables that would not fit before building them (the reference below, the realisation later).
    check_scenario_tables(
        v["steps"], len(v["types"]), len(v["topology"].links), v["channels"].random, v["formation"].frame == "path"
    )
    sc = Scenario(**v, data=data)
    ref = sc.reference  # validates the references (a non-holonomic robot's reference speed must stay > 0)
    for i, mo in enumerate(sc.models):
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

            raise ConfigError(
                "scenario",
                spec,
                f"no such file, and not a built-in scenario (built-in: {', '.join(shipped) or 'none'})",
                hint=suggest(spec, shipped),
            )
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
