"""``mixed-coord analyze``: V and φ along a run, the linearised sampled loop (monodromy over the reference
period, frozen time as extra information), delay margins with their nonlinear check, and
perturbation-direction sensitivity (:mod:`mixed_coord.analysis`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..core.errors import ConfigError
from ..core.io import atomic_write_text, jsonable
from .common import add_scenario_arguments, scenario_from_args


def add_arguments(p) -> None:
    add_scenario_arguments(p)
    p.add_argument(
        "--max-delay",
        default="200",
        metavar="N",
        help="largest uniform delay (samples) the margin search scans (default 200)",
    )
    p.add_argument(
        "--grid",
        default="60",
        metavar="N",
        help="sample times of the frozen-time numbers and the small-gain bound (default 60); the margin "
        "itself uses the Jacobians at every sample of the reference period",
    )
    p.add_argument(
        "--laws",
        default="paper,consensus,consensus-saturated",
        metavar="LAW,...",
        help="coupling laws whose delay margin is computed (default: all three)",
    )
    p.add_argument(
        "--skip",
        default="",
        metavar="PART,...",
        help="parts to leave out: theorems, linear, margin, check, sensitivity",
    )
    p.add_argument(
        "--check-steps",
        default=None,
        metavar="N",
        help="samples of each nonlinear margin-check run (default: enough for e^8 growth or decay at "
        "lambda_max, in whole reference periods, at least 3, at most 36000 samples)",
    )
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the analysis as JSON (atomically)")
    p.add_argument("--out", type=Path, metavar="DIR", help="folder for report.txt, analysis.json and figures")


def _int(text, field, minimum):
    try:
        v = int(str(text))
    except ValueError:
        raise ConfigError(field, text, f"must be an integer >= {minimum}") from None
    if v < minimum:
        raise ConfigError(field, v, f"must be an integer >= {minimum}")
    return v


def _names(text, field, allowed):
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    from ..core.errors import suggest

    for t in items:
        if t not in allowed:
            raise ConfigError(field, t, f"allowed: {', '.join(allowed)} (comma-separated)", hint=suggest(t, allowed))
    return items


def options(args) -> dict:
    from ..analysis.analyze import SECTIONS
    from ..core.laws import COUPLINGS

    laws = _names(args.laws, "--laws", COUPLINGS.names())
    if not laws and "margin" not in _names(args.skip, "--skip", SECTIONS):
        raise ConfigError("--laws", args.laws, f"name at least one law: {', '.join(COUPLINGS.names())}")
    return {
        "max_delay": _int(args.max_delay, "--max-delay", 0),
        "grid": _int(args.grid, "--grid", 1),
        "laws": laws,
        "skip": tuple(_names(args.skip, "--skip", SECTIONS)),
        "check_steps": None if args.check_steps is None else _int(args.check_steps, "--check-steps", 8),
    }


def run(args) -> int:
    opts = options(args)
    sc = scenario_from_args(args)
    from ..analysis.analyze import analyze, report

    def say(msg):
        print(f"[analyze] {msg}", file=sys.stderr, flush=True)

    a = analyze(sc, progress=say, **opts)
    text = report(a)
    print(text)
    data = json.dumps(jsonable(a, skip_private=True), indent=2) + "\n"
    if args.json:
        atomic_write_text(args.json, data)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "report.txt", text + "\n")
        atomic_write_text(out / "analysis.json", data)
        from ..plotting import analysis_figures

        files = analysis_figures(a, out)
        print(f"wrote {out}/report.txt, analysis.json" + "".join(f", {f.name}" for f in files))
    return 0
