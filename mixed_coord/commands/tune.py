"""``mixed-coord tune``: coupling gains (k_x, k_y) minimising the mean P_T^form over perturbation cases."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..core.errors import ConfigError
from ..core.io import atomic_write_text, jsonable
from .analyze import _int, _names
from .common import add_scenario_arguments, number_type, scenario_from_args

_jobs = number_type("an integer >= 1", minimum=1, integer=True)


def add_arguments(p) -> None:
    add_scenario_arguments(p)
    p.add_argument("--law", default=None, help="coupling law to tune (default: the scenario's)")
    p.add_argument(
        "--cases",
        default="own,push",
        metavar="KIND,...",
        help="perturbation cases: own (the scenario's perturbations), push (each robot pushed in "
        "+x, -x, +y, -y); default own,push",
    )
    p.add_argument("--points", default="6", metavar="N", help="coarse grid points per gain (log spaced; default 6)")
    p.add_argument("--rounds", default="2", metavar="N", help="local refinement rounds (default 2)")
    p.add_argument("--kx-range", default="1e-3,1e2", metavar="LO,HI", help="k_x search range (default 1e-3,1e2)")
    p.add_argument("--ky-range", default="1e-3,1e2", metavar="LO,HI", help="k_y search range (default 1e-3,1e2)")
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the result as JSON (atomically)")
    p.add_argument("--jobs", type=_jobs, default=1, help="local worker processes for the runs (default 1)")
    p.add_argument(
        "--cluster",
        metavar="ADDRESS",
        default=None,
        help="spread the runs over a Dask cluster: tcp://scheduler:8786, or local:N (the 'cluster' extra)",
    )


def _range(text, field):
    parts = str(text).split(",")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise ConfigError(field, text, "must be LO,HI with 0 < LO < HI, e.g. 1e-3,1e2") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ConfigError(field, text, "must be LO,HI with 0 < LO < HI, e.g. 1e-3,1e2")
    return lo, hi


def run(args) -> int:
    from ..analysis.sensitivity import CASE_KINDS, tune
    from ..core.laws import COUPLINGS

    if args.law is not None:
        COUPLINGS.get(args.law, "--law")
    kinds = _names(args.cases, "--cases", CASE_KINDS)
    if not kinds:
        raise ConfigError("--cases", args.cases, f"name at least one of: {', '.join(CASE_KINDS)}")
    points, rounds = _int(args.points, "--points", 2), _int(args.rounds, "--rounds", 0)
    kxr, kyr = _range(args.kx_range, "--kx-range"), _range(args.ky_range, "--ky-range")
    sc = scenario_from_args(args)

    def say(msg):
        print(f"[tune] {msg}", file=sys.stderr, flush=True)

    from ..study.pool import check_cluster, open_pool

    if args.cluster:
        check_cluster(args.cluster)
    with open_pool(args.jobs, args.cluster) as pool:
        r = tune(
            sc,
            args.law,
            kinds,
            kx_range=kxr,
            ky_range=kyr,
            points=points,
            rounds=rounds,
            progress=say,
            pool=pool if (args.cluster or args.jobs > 1) else None,
        )
    if r["note"]:
        say(r["note"])
    b, u, o = r["best"], r["uncoupled"], r["own"]
    lines = [
        f"scenario {sc.name}: types {sc.type_string}, topology {sc.topology.name}, law {r['law']}, "
        f"{sc.steps} steps; {len(r['cases'])} cases ({', '.join(kinds)}), {r['evaluations']} runs "
        f"(engine {r['engine']})",
        f"chosen gains:      k_x = {b['k_x']:.6g}, k_y = {b['k_y']:.6g}   mean P_T^form = {b['mean_p_form']:.9g} m",
        f"no coupling (k=0): mean P_T^form = {u['mean_p_form']:.9g} m",
        f"scenario's gains:  k_x = {o['k_x']:.6g}, k_y = {o['k_y']:.6g}   mean P_T^form = {o['mean_p_form']:.9g} m",
    ]
    if r["gain_ratio"] is not None:
        lines.append(
            f"chosen / no coupling = {r['gain_ratio']:.6g} ({r['improvement_pct']:+.3f} % lower mean P_T^form)"
            if r["improvement_pct"] >= 0
            else f"chosen / no coupling = {r['gain_ratio']:.6g}"
        )
    if b["k_x"] == 0.0 and b["k_y"] == 0.0:
        lines.append("no grid point beat no coupling: the chosen gains are k = 0")
    print("\n".join(lines))
    if args.json:
        atomic_write_text(args.json, json.dumps(jsonable(r, skip_private=True), indent=2) + "\n")
    return 0
