"""container: several nodes of the graph in one process, on one rclpy context, driven by one loop.

As a ROS 2 component container hosts components, this process builds any
number of the package's nodes, each with its own command line exactly as
it would get it in a process of its own (its name, namespace, parameters and
parameter files), and runs them all with one :class:`~mixed_coord.nodes.loop.Hub`::

    python -m mixed_coord.nodes.container \\
        robot_node --ros-args -r __node:=robot_1 -r __ns:=/robot_1 -p robot_id:=1 -p scenario:=S.yaml -- \\
        robot_node --ros-args -r __node:=robot_2 -r __ns:=/robot_2 -p robot_id:=2 -p scenario:=S.yaml --

Each node is ``MODULE --ros-args ... --``, MODULE one of :data:`NODE_CLASSES`
(``--`` ends a node's ROS arguments, as it ends ``--ros-args`` anywhere).
The nodes share one DDS participant; messages between them stay in the
process. Every node prints its own counters (``MIXED_COORD_STATS``) and exit
status (``MIXED_COORD_EXIT``); a node that fails is reported by name and
leaves the graph while the others go on (see :mod:`~mixed_coord.nodes.loop`).

Exit status: 2 if a node could not be built (bad parameters; none runs),
1 if a node failed, 130 if one was interrupted (SIGINT / SIGTERM), else 0.
"""

from __future__ import annotations

import importlib
import sys

from ..core.errors import ConfigError
from .base import EXIT_BAD_INPUT, run_nodes

#: the modules a container hosts -> their node class
NODE_CLASSES = {
    "robot_node": "RobotNode",
    "controller_node": "ControllerNode",
    "plant_node": "PlantNode",
    "delay_relay": "DelayRelay",
    "supervisor": "Supervisor",
}


def parse_specs(argv) -> list[tuple[str, list]]:
    """``[(module, ros_args)]`` of a container's command line (see the module docstring); ConfigError if it is
    not one."""
    specs, i = [], 0
    argv = list(argv)
    while i < len(argv):
        module = argv[i]
        if module not in NODE_CLASSES:
            raise ConfigError(
                "node", module, f"must be one of {', '.join(NODE_CLASSES)} followed by --ros-args ... --", "container"
            )
        if i + 1 >= len(argv) or argv[i + 1] != "--ros-args":
            raise ConfigError("node", module, "must be followed by --ros-args ... --", "container")
        j = i + 2
        while j < len(argv) and argv[j] != "--":
            j += 1
        specs.append((module, ["--ros-args", *argv[i + 2 : j]]))
        i = j + 1
    if not specs:
        raise ConfigError("node", "(none)", "give at least one MODULE --ros-args ... --", "container")
    return specs


def factory(module: str):
    """The node class of ``module`` (imported on demand: a container of robots loads no supervisor)."""
    return getattr(importlib.import_module(f"mixed_coord.nodes.{module}"), NODE_CLASSES[module])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        specs = parse_specs(argv)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT
    return run_nodes([(factory(module), ros_args) for module, ros_args in specs], args=[])


if __name__ == "__main__":
    sys.exit(main())
