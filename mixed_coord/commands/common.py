"""Options shared by sub-commands that take a scenario."""

from __future__ import annotations

import argparse
import math
import re

from ..core.errors import ConfigError, quote
from ..core.scenario import Scenario, load_scenario

#: option -> dotted scenario field it overrides
SCENARIO_OPTIONS = {
    "types": "robots.types",
    "topology": "communication.topology",
    "formation": "reference.formation",
    "tau": "communication.tau_s",
    "coupling": "coupling.law",
    "loss": "communication.loss",
}


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario", nargs="?", default="paper", help="built-in scenario name (default: paper) or a scenario YAML file"
    )
    from ..core.models import type_letters

    letters = ", ".join(f"'{k}' {v}" for k, v in sorted(type_letters().items(), key=lambda kv: kv[1]))
    p.add_argument("--types", help=f"robot types, robot 1 first, e.g. u-o-m-c ({letters})")
    p.add_argument(
        "--topology",
        help="communication topology: complete, path, ring, star, pairs, cross-pairs, none, or a topology YAML file",
    )
    p.add_argument("--formation", help="formation preset: triangle, platoon, line, wedge, circle, grid")
    p.add_argument("--tau", type=_tau, help="uniform communication delay tau in s (>= 0)")
    p.add_argument("--coupling", metavar="LAW", help="coupling law: paper, consensus, consensus-saturated")
    p.add_argument("--loss", type=_prob, metavar="P", help="Bernoulli message loss probability on every link")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override any scenario field, e.g. --set time.steps=1000 (value parsed as YAML)",
    )


def number_type(what: str, minimum: float = 0.0, strict: bool = False, integer: bool = False):
    """An argparse ``type=`` for a finite number >= minimum (> minimum if ``strict``), named ``what`` in errors."""

    def parse(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"invalid value {quote(text)}: must be {what}") from None
        if not (math.isfinite(v) and (v > minimum if strict else v >= minimum)):
            raise argparse.ArgumentTypeError(f"invalid value {quote(text)}: must be {what}")
        return v

    return parse


def namespace_type(text: str) -> str:
    """--namespace: a ROS namespace (letters, digits, '_', segments joined by '/', no segment starting with a
    digit)."""
    if not re.fullmatch(r"/?[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*", text):
        raise argparse.ArgumentTypeError(
            f"invalid value {quote(text)}: must be a ROS namespace such as fleet_a "
            "or site/fleet_a (letters, digits and '_', each part starting with a "
            "letter)"
        )
    return text


_tau = number_type("a finite delay in s, >= 0")


def _prob(text: str) -> float:
    v = number_type("a probability in [0, 1]")(text)
    if v > 1:
        raise argparse.ArgumentTypeError(f"invalid value {quote(text)}: must be a probability in [0, 1]")
    return v


def overrides_from_args(args) -> tuple[dict, dict]:
    """(dotted overrides, dotted field -> option name) from the parsed options."""
    import yaml

    from ..core.io import load_yaml

    over, origin = {}, {}
    for opt, dotted in SCENARIO_OPTIONS.items():
        val = getattr(args, opt, None)
        if val is None:
            continue
        if opt == "formation":
            val = {"kind": val}
        if opt == "loss":
            val = {"kind": "bernoulli", "p": val}
        over[dotted] = val
        origin[dotted] = f"--{opt}"
    for item in getattr(args, "set", []) or []:
        if "=" not in item:
            raise ConfigError("--set", item, "must be FIELD=VALUE, e.g. time.steps=1000", "--set")
        k, v = item.split("=", 1)
        try:
            over[k.strip()] = load_yaml(v)
        except yaml.YAMLError:
            raise ConfigError(k.strip(), v, "the value must parse as YAML", "--set") from None
        origin[k.strip()] = f"--set {k.strip()}"
    return over, origin


def scenario_from_args(args) -> Scenario:
    """Load the scenario named on the command line with its options applied.

    An error in an overridden field names the option rather than the file.
    """
    over, origin = overrides_from_args(args)
    try:
        return load_scenario(args.scenario, over)
    except ConfigError as exc:
        for dotted, opt in origin.items():
            if exc.field == dotted or exc.field.startswith(dotted + ".") or exc.field.startswith(dotted + "["):
                raise ConfigError(exc.field, exc.value, exc.allowed, opt, exc.hint) from None
        raise
