"""``mixed-coord run``: run a scenario in-process and print its summary."""

from __future__ import annotations

import json
from pathlib import Path

from ..core.io import atomic_write_text, jsonable
from ..core.metrics import robot_table, summarize
from .common import add_scenario_arguments, scenario_from_args

#: the engines `run` offers (of mixed_coord.sim.engines.ENGINES; numba computes metrics only)
ENGINES = ("batched", "reference")


def add_arguments(p) -> None:
    add_scenario_arguments(p)
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="batched",
        help="in-process engine: batched (default, arrays) or reference (the readable oracle loop)",
    )
    p.add_argument("--out", type=Path, help="folder for result.npz, summary.json and scenario.yaml")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")


def summary_for(sc, result) -> dict:
    s = summarize(result, sc.perturbations, sc.ts_s, sc.metric_pairs)
    head = {
        "scenario": sc.name,
        "types": sc.type_string,
        "topology": sc.topology.name,
        "formation": sc.formation.name,
        "tau_s": sc.tau_s,
        "coupling_law": sc.coupling_law,
        "channel": channel_text(sc),
        "engine": result.meta.get("engine"),
    }
    return {**head, **s}


def channel_text(sc) -> str:
    """'' for the paper's channel (constant delays, hold), else e.g. 'jitter uniform, loss bernoulli, stale predict'."""
    ch = sc.channels
    kinds = lambda attr: sorted({getattr(lc, attr).kind for lc in ch.links} - {"none"})  # noqa: E731
    parts = [f"{name} {'/'.join(k)}" for name, k in (("jitter", kinds("jitter")), ("loss", kinds("loss"))) if k]
    if ch.random and not ch.reordering:
        parts.append("FIFO links")
    if ch.stale_policy != "hold":
        parts.append(f"stale {ch.stale_policy}")
    return ", ".join(parts)


def format_table(sc, s: dict) -> str:
    law = f", coupling {s['coupling_law']}" if s.get("coupling_law", "paper") != "paper" else ""
    ch = f", {s['channel']}" if s.get("channel") else ""
    lines = [
        f"scenario {s['scenario']}: types {s['types']}, topology {s['topology']}, formation {s['formation']}, "
        f"tau {s['tau_s']:g} s{law}{ch}, {sc.steps} steps of {sc.ts_s:g} s",
        f"P_T^form = {s['p_form']:.12g} m   ({s['status']})",
    ]
    if s.get("complete_samples", s.get("samples")) != s.get("samples"):
        lines.append(f"  over the {s['complete_samples']} of {s['samples']} samples where every robot is present")
    if s.get("message"):
        lines.append(f"  {s['message']}")
    lines += robot_table(s, sc.types)
    return "\n".join(lines)


def simulate_with(sc, engine: str = "batched"):
    """One scenario through the chosen in-process engine (:data:`mixed_coord.sim.engines.ENGINES`) -> Result."""
    from ..sim.engines import engine as named_engine

    return named_engine(engine, "--engine")([sc], histories=True)[0]


def run(args) -> int:
    sc = scenario_from_args(args)
    result = simulate_with(sc, args.engine)
    s = summary_for(sc, result)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        result.save(out / "result.npz")
        atomic_write_text(out / "scenario.yaml", sc.to_yaml())
        atomic_write_text(out / "summary.json", json.dumps(jsonable(s), indent=2) + "\n")
    print(json.dumps(jsonable(s), indent=2) if args.json else format_table(sc, s))
    if args.out:
        print(f"wrote {args.out}/result.npz, summary.json, scenario.yaml")
    return 0 if result.completed else 1
