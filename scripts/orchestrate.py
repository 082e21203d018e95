#!/usr/bin/env python3
"""Start, run and stop the mixed_coord ROS 2 graph: the same as ``mixed-coord launch``.

    scripts/orchestrate.py SCENARIO [--mode lockstep|realtime] [--out DIR] [--timeout S]
                           [--types ..] [--topology ..] [--formation ..] [--tau ..] [...]

See ``mixed-coord launch --help`` (mixed_coord/commands/launch.py) for every option.
"""

import sys

from mixed_coord.cli import main

if __name__ == "__main__":
    sys.exit(main(["launch", *sys.argv[1:]]))
