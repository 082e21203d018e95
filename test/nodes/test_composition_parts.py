"""How launch groups nodes into containers, and a container's command line (no ROS graph)."""

import sys

import pytest

from mixed_coord.commands.composition import (
    CONTAINER_MODULE,
    check_processes,
    compose,
    default_robots_per_process,
    process_count,
)
from mixed_coord.core.errors import ConfigError


def _cmds(m: int, split: bool = False) -> dict:
    def own(module, name, i=None):
        extra = ["-p", f"robot_id:={i}"] if i else []
        return [sys.executable, "-m", f"mixed_coord.nodes.{module}", "--ros-args", "-r", f"__node:={name}", *extra]

    cmds = {}
    for i in range(1, m + 1):
        cmds[f"robot_{i}"] = own("controller_node" if split else "robot_node", f"robot_{i}", i)
        if split:
            cmds[f"plant_{i}"] = own("plant_node", f"plant_{i}", i)
    cmds["delay_relay"] = own("delay_relay", "delay_relay")
    cmds["supervisor"] = own("supervisor", "supervisor")
    return cmds


def test_robots_are_grouped_k_to_a_container_with_their_own_command_lines():
    from mixed_coord.nodes.container import parse_specs

    cmds = _cmds(5)
    procs = compose(cmds, 5, 2)
    assert [p[0] for p in procs] == ["supervisor", "delay_relay", "robots_1-2", "robots_3-4", "robots_5"]
    assert procs[0][1] == cmds["supervisor"] and procs[0][2] == []
    for _name, argv, members in procs[2:]:
        assert argv[:3] == [sys.executable, "-m", CONTAINER_MODULE]
        specs = parse_specs(argv[3:])
        # each member gets exactly the ROS arguments of its own process
        assert specs == [("robot_node", cmds[n][3:]) for n in members]
    assert [p[2] for p in procs[2:]] == [["robot_1", "robot_2"], ["robot_3", "robot_4"], ["robot_5"]]
    separate = ["supervisor", "delay_relay"] + [f"robot_{i}" for i in range(1, 6)]
    assert compose(cmds, 5, 1) == [(n, cmds[n], []) for n in separate]


def test_split_robots_keep_their_plant_and_controller_together():
    from mixed_coord.nodes.container import parse_specs

    procs = compose(_cmds(3, split=True), 3, 3)
    (name, argv, members) = procs[2]
    assert name == "robots_1-3" and members == ["plant_1", "robot_1", "plant_2", "robot_2", "plant_3", "robot_3"]
    assert [m for m, _ in parse_specs(argv[3:])] == ["plant_node", "controller_node"] * 3


def test_default_layout_and_process_counts():
    assert default_robots_per_process(4, 2) == 1 and default_robots_per_process(16, 2) == 8
    assert default_robots_per_process(5, 2) == 3 and default_robots_per_process(256, 2) == 128
    assert default_robots_per_process(32, 2, "realtime") == 8 and default_robots_per_process(12, 2, "realtime") == 6
    assert process_count(16, 1, False) == 18 and process_count(16, 1, True) == 34 and process_count(16, 8, True) == 4
    with pytest.raises(ConfigError, match=r"make 130 processes, more than the 120 .*--robots-per-process 2 or more"):
        check_processes(128, 1, False)


@pytest.mark.parametrize(
    "argv, why",
    [
        ([], "give at least one MODULE"),
        (["robot_node", "-p", "x:=1"], "must be followed by --ros-args"),
        (["teleop", "--ros-args", "--"], "must be one of robot_node, controller_node"),
    ],
)
def test_a_bad_container_command_line_is_refused(argv, why):
    from mixed_coord.nodes.container import parse_specs

    with pytest.raises(ConfigError, match=why):
        parse_specs(argv)
