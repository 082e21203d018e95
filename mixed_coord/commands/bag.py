"""``mixed-coord bag info|analyze|replay|export|trace``: inspect, analyze, replay and write bags.

- ``info BAG [--json]``: topics, types, counts, time span; says whether the
  bag was closed by its writer or recovered;
- ``analyze BAG [--json] [--scenario S]``: every metric recomputed from the
  bag, next to what its ``/formation/metrics`` recorded;
- ``replay BAG [--rate R] [--topics T ...]``: republish on the ROS 2 graph
  (imports rclpy; the others do not);
- ``export RESULT.npz [--scenario S] --out BAGDIR``: an in-process Result as
  the bag the ROS graph records (opens in Foxglove);
- ``trace BAG --out FILE``: the measured per-link delays of a recorded run, as a
  trace file that ``communication.jitter: {kind: trace, file: FILE}`` replays.

A missing or unreadable bag is a ConfigError: one line, exit status 2.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..core.errors import ConfigError
from ..core.io import jsonable
from .common import namespace_type, number_type


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    info = sub.add_parser("info", help="topics, types, message counts and time span of a bag")
    info.add_argument("bag", metavar="BAG", help="a rosbag2 folder (metadata.yaml + .mcap) or an .mcap file")
    info.add_argument("--json", action="store_true", help="print JSON instead of a table")

    an = sub.add_parser(
        "analyze", help="recompute every metric from a bag and compare with its recorded /formation/metrics"
    )
    an.add_argument("bag", metavar="BAG")
    an.add_argument("--scenario", help="scenario name or file to use instead of the one the bag records")
    an.add_argument("--json", action="store_true", help="print JSON instead of a table")

    rp = sub.add_parser("replay", help="republish a bag's topics on the ROS 2 graph with the recorded timing")
    rp.add_argument("bag", metavar="BAG")
    rp.add_argument("--rate", type=_rate, default=1.0, help="playback speed factor (default 1; 2 is twice as fast)")
    rp.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics (default: all)")
    rp.add_argument(
        "--start-delay",
        type=_seconds,
        default=0.5,
        metavar="S",
        help="pause for discovery after creating the publishers (default 0.5 s)",
    )
    rp.add_argument(
        "--namespace",
        type=namespace_type,
        default=None,
        metavar="NS",
        help="publish under this fleet namespace (/NS/robot_1/odom ...; default: as recorded)",
    )
    rp.add_argument(
        "--wait-for-subscribers",
        type=_seconds,
        default=0.0,
        metavar="S",
        help="first wait up to S seconds until every replayed topic has a subscriber",
    )

    ex = sub.add_parser("export", help="write an in-process Result (result.npz) as a bag")
    ex.add_argument("result", metavar="RESULT.npz", help="a Result written by `mixed-coord run --out`")
    ex.add_argument("--scenario", help="scenario name or file of the run (default: the one stored in the Result)")
    ex.add_argument("--out", required=True, type=Path, metavar="BAGDIR", help="the new bag folder")

    tr = sub.add_parser("trace", help="save a bag's measured per-link delays as a trace file a scenario can replay")
    tr.add_argument("bag", metavar="BAG")
    tr.add_argument("--out", required=True, type=Path, metavar="FILE", help="the trace file to write (YAML)")


_rate = number_type("a finite speed factor > 0", strict=True)
_seconds = number_type("a finite time in s >= 0")


def run(args) -> int:
    return {"info": _info, "analyze": _analyze, "replay": _replay, "export": _export, "trace": _trace}[args.action](
        args
    )


def _info(args) -> int:
    from ..bag.reader import bag_info, format_info

    info = bag_info(args.bag)
    print(json.dumps(jsonable(info), indent=2) if args.json else format_info(info))
    return 0


def _analyze(args) -> int:
    from ..bag.analyze import analyze_bag, format_analysis
    from ..core.scenario import load_scenario

    sc = load_scenario(args.scenario) if args.scenario else None
    report = analyze_bag(args.bag, sc)
    print(json.dumps(jsonable(report), indent=2) if args.json else format_analysis(report))
    return 0 if report["status"] == "completed" else 1


def _replay(args) -> int:
    from ..bag.replay import replay

    out = replay(
        args.bag,
        rate=args.rate,
        topics=args.topics,
        start_delay_s=args.start_delay,
        namespace=args.namespace,
        wait_for_subscribers_s=args.wait_for_subscribers,
        log=lambda s: print(s, flush=True),
    )
    for topic, why in out["skipped"].items():
        print(f"skipped {topic}: {why}", file=sys.stderr)
    print(
        f"published {out['published']} messages on {len(out['topics'])} topics over {out['publish_span_s']:.3f} s "
        f"(bag duration {out['bag_duration_s']:.3f} s, rate {args.rate:g})"
    )
    return 0


def _export(args) -> int:
    from ..bag.convert import result_to_bag
    from ..core.scenario import load_scenario, scenario_from_dict
    from ..sim.result import Result

    result = Result.load(args.result)
    if args.scenario:
        sc = load_scenario(args.scenario)
    else:
        if "scenario" not in result.meta:
            raise ConfigError(
                "--scenario", None, "the Result stores no scenario: name it with --scenario", str(args.result)
            )
        sc = scenario_from_dict(result.meta["scenario"], source=f"{args.result} (meta.scenario)")
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError("--out", str(out), "exists and is not an empty folder; a bag is never overwritten")
    path = result_to_bag(result, sc, out)
    from ..bag.reader import bag_info

    info = bag_info(path)
    print(f"wrote {path}: {info['message_count']} messages on {len(info['topics'])} topics, {info['duration_s']:.6g} s")
    return 0


def _trace(args) -> int:
    from ..bag.trace import delay_trace, write_trace

    trace = delay_trace(args.bag)
    path = write_trace(trace, args.out)
    print(
        f"wrote {path}: {trace['count']} delays on {len(trace['links'])} links; median "
        f"{trace['median_s'] * 1e3:.3f} ms, 95th percentile {trace['p95_s'] * 1e3:.3f} ms, "
        f"max {trace['max_s'] * 1e3:.3f} ms"
    )
    return 0
