"""The ``mixed-coord`` command line.

Sub-commands live in small modules under :mod:`mixed_coord.commands`, each
with ``add_arguments(parser)`` and ``run(args) -> int``; they are imported
only when used, so ``mixed-coord run`` never imports rclpy or matplotlib.

Exit status: 0 success, 1 a run failed (diverged, a node stopped answering),
2 bad input (one message naming the file or option, the field, the value and
what is allowed; no traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .core.errors import ConfigError

#: sub-command -> (module, help)
COMMANDS = {
    "run": ("mixed_coord.commands.run", "run a scenario in-process and print its summary"),
    "scenario": ("mixed_coord.commands.scenario", "show or list scenarios"),
    "launch": ("mixed_coord.commands.launch", "run a scenario on the ROS 2 graph (one process per node)"),
    "bag": ("mixed_coord.commands.bag", "inspect, analyze, replay or export bags (rosbag2 / MCAP)"),
    "view": ("mixed_coord.commands.view", "play a bag in Foxglove (WebSocket server with playback controls)"),
    "study": ("mixed_coord.commands.study", "run a study (a sweep of scenarios), resumable; the paper study"),
    "plot": ("mixed_coord.commands.plot", "plot a run (result.npz or bag)"),
    "animate": ("mixed_coord.commands.animate", "animate a run into a GIF or MP4"),
    "bench": ("mixed_coord.commands.bench", "measure engine and ROS graph speed (medians, side by side)"),
    "analyze": (
        "mixed_coord.commands.analyze",
        "analyze a scenario: V and φ, linearised loop, delay margins, sensitivity",
    ),
    "tune": ("mixed_coord.commands.tune", "choose coupling gains minimising mean P_T^form over perturbation cases"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # exit 2 with one line, as argparse does, plus the usage
        self.print_usage(sys.stderr)
        self.exit(2, f"mixed-coord: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="mixed-coord",
        description="Coordinated trajectory tracking of mixed wheeled-robot "
        "fleets: in-process simulation, ROS 2 graph, study and bag tools.",
    )
    parser.add_argument("--version", action="version", version=f"mixed-coord {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (mod, help_) in COMMANDS.items():
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(_module=mod)
        importlib.import_module(mod).add_arguments(p)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except ConfigError as exc:
        print(f"mixed-coord: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mixed-coord: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and friends: stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
