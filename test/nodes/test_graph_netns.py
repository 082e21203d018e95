"""One graph over three machines: network namespaces joined by a bridge (test/nodes/netns_lab.py).

Machine a runs ``launch --part core`` (relay and supervisor, the bag), b ``--part robots=1-2``, c
``--part robots=3-4``, each its own launcher started a second after the other, over one ROS domain, with
discovery by explicit peers (lock-step) or through a discovery server on a (real time), UDP only on each
machine's own address: no shared memory, no multicast, so every message between machines crosses a veth
(the tests check each veth's byte counters and the profiles). Lock-step equals the in-process engine bit for
bit; real time completes with its link statistics and every node's clock offset; a node whose clock is past
the bound refuses to start and the run fails with its message.

Needs root and ``ip netns`` (CI has both): without them the tests fail with the reason, they are not skipped.
Every process started in a namespace is stopped by its pid and the namespaces are removed, whatever happens.
"""

import sys
import time
import xml.etree.ElementTree as ET

import pytest

from graph_util import LaunchChild, assert_equals_simulate, read_json, write_scenario
from netns_lab import ADDRESSES, NetnsError, NetnsLab
from rosutil import private_domain

pytestmark = pytest.mark.ros

PARTS = {"a": "core", "b": "robots=1-2", "c": "robots=3-4"}
LAUNCH_TIMEOUT_S = 300
SCENARIO = {
    "time.steps": 250,
    "robots.types": "o-u-u-o",
    "communication.topology": "ring",
    "communication.tau_s": 0.02,
    "perturbations": [{"kind": "drive-away", "robot": 3, "start_step": 60, "stop_step": 140, "twist": [0.5, 0.0, 0.0]}],
}
NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


@pytest.fixture
def lab():
    try:
        lab = NetnsLab.create()
    except NetnsError as exc:
        pytest.fail(f"the multi-host graph tests need network namespaces: {exc} (run them as root)")
    try:
        yield lab
    finally:
        lab.destroy()
        assert lab.remaining() == [], lab.remaining()


def _env(ros_env, domain: int) -> dict:
    env = dict(ros_env, ROS_DOMAIN_ID=str(domain))
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)  # the launcher sets it for its profile
    return env


def _run_parts(lab, tmp_path, env, scenario, *args, extra=None):
    """Start the three launchers (a first, then b and c a second apart); {machine: (rc, LaunchChild)}."""
    children = {}
    for m, part in PARTS.items():
        out = tmp_path / m
        argv = [sys.executable, "-m", "mixed_coord.cli", "launch", scenario, "--out", out, "--part", part, *args]
        argv += (extra or {}).get(m, [])
        children[m] = LaunchChild(out, lab.run(m, argv, env, name=f"launch {part} on {m}"))
        time.sleep(1.0)
    done = {}
    try:
        for m, child in children.items():
            done[m] = (child.wait(LAUNCH_TIMEOUT_S), child)
    finally:
        for child in children.values():
            child.close()
    return done


def _describe(done) -> str:
    return "\n".join(child.describe() for _, child in done.values())


def _check_profile(path, address):
    """The profile the launcher wrote: one UDPv4 transport whitelisted to this machine's address, the builtin
    transports (shared memory) off, unicast locators only."""
    root = ET.parse(path).getroot()
    kinds = [t.text for t in root.iter(f"{NS}type")]
    assert kinds == ["UDPv4"], kinds
    white = [a.text for w in root.iter(f"{NS}interfaceWhiteList") for a in w]
    assert white == [address], white
    assert [e.text for e in root.iter(f"{NS}useBuiltinTransports")] == ["false"]
    assert not list(root.iter(f"{NS}metatrafficMulticastLocatorList"))
    assert not list(root.iter(f"{NS}multicastLocatorList"))


def test_lockstep_over_three_machines_equals_simulate(lab, ros_env, tmp_path):
    scenario = write_scenario(tmp_path / "input.yaml", SCENARIO)
    env = _env(ros_env, private_domain())
    before = {m: lab.link_bytes(m) for m in PARTS}
    peers = ",".join(ADDRESSES.values())
    done = _run_parts(lab, tmp_path, env, scenario, "--domain-id", env["ROS_DOMAIN_ID"], "--peers", peers)
    assert {m: rc for m, (rc, _) in done.items()} == {"a": 0, "b": 0, "c": 0}, _describe(done)
    # the core's launcher has the bag; its Result equals the in-process reference engine bit for bit
    assert_equals_simulate(tmp_path / "a")
    for m in ("b", "c"):
        doc = read_json(tmp_path / m / "part.json")
        assert doc["status"] == "completed" and doc["failed"] == {}, doc
        assert sorted(doc["nodes"]) == (["robot_1", "robot_2"] if m == "b" else ["robot_3", "robot_4"])
    # every message between machines crossed the veths: each machine sent and received well over what its
    # robots' 251 samples of records and errors take
    for m in PARTS:
        rx, tx = (a - b for a, b in zip(lab.link_bytes(m), before[m]))
        assert rx > 100_000 and tx > 100_000, (m, rx, tx)
        _check_profile(tmp_path / m / "fastdds_network.xml", ADDRESSES[m])
    assert not (tmp_path / "b" / "bag").exists() or not any((tmp_path / "b" / "bag").iterdir())


def test_realtime_over_three_machines_with_a_discovery_server(lab, ros_env, tmp_path):
    from mixed_coord.bag.reader import open_bag

    scenario = write_scenario(tmp_path / "input.yaml", dict(SCENARIO, **{"time.steps": 300}))
    env = _env(ros_env, private_domain())
    server = ADDRESSES["a"]
    done = _run_parts(
        lab,
        tmp_path,
        env,
        scenario,
        "--domain-id",
        env["ROS_DOMAIN_ID"],
        "--mode",
        "realtime",
        "--discovery-server",
        server,
    )
    assert {m: rc for m, (rc, _) in done.items()} == {"a": 0, "b": 0, "c": 0}, _describe(done)
    status = read_json(tmp_path / "a" / "graph_status.json")
    assert status["status"] == "completed" and status["gaps"] == {}, status
    # every node measured its clock against the supervisor's (one host: a few µs to a fraction of a ms)
    offsets = status["clock_offsets"]
    assert sorted(offsets) == ["delay_relay", "robot_1", "robot_2", "robot_3", "robot_4"], offsets
    for name, o in offsets.items():
        assert o["level"] == 0 and abs(o["clock_offset_s"]) <= o["max_clock_offset_s"] == 0.005, (name, o)
        assert 0 < o["clock_round_trip_s"] < 1.0 and o["clock_rounds"] == 8, (name, o)
    # the link statistics of every robot and of the relay are in the bag
    wanted = [f"/robot_{r}/link_stats" for r in range(1, 5)] + ["/delay_relay/link_stats"]
    counts = dict.fromkeys(wanted, 0)
    for msg in open_bag(tmp_path / "a" / "bag", topics=wanted, raw=True):
        counts[msg.topic] += 1
    assert all(n > 0 for n in counts.values()), counts
    # a's launcher ran the discovery server (a process of its own), the others are its clients
    assert (tmp_path / "a" / "fastdds_server.xml").exists() and (
        tmp_path / "a" / "logs" / "discovery_server.log"
    ).exists()
    for m in PARTS:
        root = ET.parse(tmp_path / m / "fastdds_network.xml").getroot()
        assert [e.text for e in root.iter(f"{NS}discoveryProtocol")] == ["CLIENT"]
        _check_profile(tmp_path / m / "fastdds_network.xml", ADDRESSES[m])


def test_node_past_the_clock_bound_refuses_to_start(lab, ros_env, tmp_path):
    scenario = write_scenario(tmp_path / "input.yaml", dict(SCENARIO, **{"time.steps": 300}))
    env = _env(ros_env, private_domain())
    params = tmp_path / "skew.yaml"
    # fault injection: robot 3's machine's clock 50 ms ahead (a parameter of robot 3's node only)
    params.write_text("/robot_3/robot_3:\n  ros__parameters:\n    fault_clock_offset_s: 0.05\n")
    peers = ",".join(ADDRESSES.values())
    done = _run_parts(
        lab,
        tmp_path,
        env,
        scenario,
        "--domain-id",
        env["ROS_DOMAIN_ID"],
        "--mode",
        "realtime",
        "--peers",
        peers,
        "--startup-timeout",
        90,
        extra={"c": ["--params-file", params]},
    )
    rc = {m: r for m, (r, _) in done.items()}
    assert rc["a"] == 1 and rc["c"] == 1, _describe(done)
    status = read_json(tmp_path / "a" / "graph_status.json")
    assert status["status"] == "failed", status
    assert status["message"].startswith("robot_3 refusing to start: clock offset from the supervisor's: +"), status
    assert "more than max_clock_offset_s = 0.005 s allows" in status["message"], status
    off = status["clock_offsets"]["robot_3"]
    # the measured offset is the injected one, to within the exchange's half round trip
    assert abs(off["clock_offset_s"] - 0.05) <= off["clock_round_trip_s"] / 2 + 1e-4, off
    part = read_json(tmp_path / "c" / "part.json")
    assert part["failed"]["robot_3"]["returncode"] == 1, part
    assert "refusing to start" in part["failed"]["robot_3"]["why"], part
    assert "refusing to start" in done["c"][1].describe()
    # the others were within the bound; they ended when the supervisor ended the run before it started
    for name in ("robot_1", "robot_2", "robot_4", "delay_relay"):
        assert status["clock_offsets"].get(name, {"level": 0})["level"] == 0, status["clock_offsets"]
