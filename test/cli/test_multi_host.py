"""launch over several machines, the parts without ROS: --part parsing and refusals, the multi-host Fast DDS
profile, the RTPS ports, and the clock check's arithmetic against hand-computed exchanges."""

import xml.etree.ElementTree as ET

import pytest

from mixed_coord.cli import main
from mixed_coord.commands.dds import network_profile_xml, parse_peers, parse_server, rtps_ports
from mixed_coord.commands.parts import parse_parts
from mixed_coord.core.errors import ConfigError

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"
GRAPH = ["supervisor", "delay_relay", "robot_1", "plant_1", "robot_2", "robot_3", "plant_3", "robot_4"]


def test_parts_select_their_nodes_and_add_up():
    a = parse_parts(["core+robots=1-2"], 4)
    b = parse_parts(["robots=3", "robots=4"], 4)
    assert (a.core, a.robots, b.core, b.robots) == (True, (1, 2), False, (3, 4))
    assert a.node_names(GRAPH) == ["supervisor", "delay_relay", "robot_1", "plant_1", "robot_2"]
    assert b.node_names(GRAPH) == ["robot_3", "plant_3", "robot_4"]
    assert sorted(a.node_names(GRAPH) + b.node_names(GRAPH)) == sorted(GRAPH)
    assert parse_parts(["core", "robots=4,1-2"], 4).describe() == "core + robots 1-2, 4"
    assert parse_parts(None, 4) is None and parse_parts([], 4) is None


@pytest.mark.parametrize(
    "spec, why",
    [
        ("", "a part cannot be empty"),
        ("robots=", "robots= names no robot; give robot numbers 1..4"),
        ("robots=5", "robot 5 is not in the scenario, whose robots are 1..4"),
        ("robots=0-2", "robot 0 is not in the scenario"),
        ("robots=1,1-2", "names robot 1 twice"),
        ("robots=3-1", "range 3-1 runs backwards; write 1-3"),
        ("robots=1,,2", "an empty entry is not a robot number"),
        ("robots=x", "'x' is not a robot number or range A-B"),
        ("core+core", "names core twice"),
        ("core=1", "core takes no value"),
        ("cores", "did you mean 'core'?"),
    ],
)
def test_bad_parts_are_refused_with_the_field_and_the_value(spec, why):
    with pytest.raises(ConfigError) as exc:
        parse_parts([spec], 4)
    text = str(exc.value)
    assert text.startswith(f"launch: --part: invalid value {spec!r}; ") and why in text, text


def test_launch_refuses_bad_parts_and_peers_with_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    cases = [
        (["--part", "robots=7"], "--part: invalid value 'robots=7'; robot 7 is not in the scenario"),
        (["--part", "core"], "--domain-id: invalid value None; every launcher of a graph in parts must use"),
        (["--peers", "10.0.0.300", "--domain-id", "7"], "--peers: invalid value '10.0.0.300'; must be an IPv4"),
        (["--peers", "127.0.0.1", "--discovery-server", "127.0.0.1", "--domain-id", "7"], "cannot go with --peers"),
        (["--peers", "127.0.0.1", "--transport", "shm", "--domain-id", "7"], "UDP only"),
        (["--discovery-server", "127.0.0.1:80", "--domain-id", "7"], "PORT must be a UDP port in 1024..65535"),
        (["--address", "127.0.0.1"], "--address: invalid value '127.0.0.1'; only goes with --peers"),
    ]
    for n, (args, want) in enumerate(cases):
        out = tmp_path / f"run{n}"
        assert main(["launch", "paper", "--out", str(out), *args]) == 2, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("mixed-coord: error: ") and want in err[0], (args, err)
        assert not out.exists(), args  # refused before anything is written


def test_peers_and_server_parse():
    assert parse_peers("198.18.0.1, 198.18.0.2,198.18.0.1") == ("198.18.0.1", "198.18.0.2")
    assert parse_server("198.18.0.1") == ("198.18.0.1", 11811)
    assert parse_server("198.18.0.1:12000") == ("198.18.0.1", 12000)


def test_rtps_ports_follow_the_formula():
    # domain 42, 5 participants: PB + DG d + 10 + 2p = 7400 + 10500 + 10 + 2p
    p = rtps_ports(42, 5)
    assert p["discovery_unicast"] == (17910, 17918) and p["user_unicast"] == (17911, 17919)
    assert p["unique_flows"] == (7000, 7399)


def test_peers_profile_is_unicast_udp_on_one_address():
    root = ET.fromstring(network_profile_xml(42, 3, "198.18.0.2", ("198.18.0.1", "198.18.0.2")))
    assert [t.text for t in root.iter(f"{NS}type")] == ["UDPv4"]
    assert [a.text for w in root.iter(f"{NS}interfaceWhiteList") for a in w] == ["198.18.0.2"]
    assert [e.text for e in root.iter(f"{NS}useBuiltinTransports")] == ["false"]
    assert [e.text for e in root.iter(f"{NS}discoveryProtocol")] == ["SIMPLE"]
    peers = [
        (loc.find(f"{NS}udpv4/{NS}address").text, int(loc.find(f"{NS}udpv4/{NS}port").text))
        for loc in root.find(f".//{NS}initialPeersList")
    ]
    assert peers == [(a, 17910 + 2 * i) for a in ("198.18.0.1", "198.18.0.2") for i in range(3)]
    meta = root.find(f".//{NS}metatrafficUnicastLocatorList")
    assert [e.text for e in meta.iter(f"{NS}address")] == ["198.18.0.2"] and meta.find(f".//{NS}port") is None
    assert not list(root.iter(f"{NS}metatrafficMulticastLocatorList"))


def test_discovery_server_profiles():
    client = ET.fromstring(network_profile_xml(42, 3, "198.18.0.2", (), ("198.18.0.1", 11811), "client"))
    server = ET.fromstring(network_profile_xml(42, 3, "198.18.0.1", (), ("198.18.0.1", 11811), "server"))
    assert [e.text for e in client.iter(f"{NS}discoveryProtocol")] == ["CLIENT"]
    remote = client.find(f".//{NS}RemoteServer")
    assert remote.get("prefix") == server.find(f".//{NS}prefix").text == "44.53.00.5f.45.50.52.4f.53.49.4d.41"
    assert remote.find(f".//{NS}address").text == "198.18.0.1" and remote.find(f".//{NS}port").text == "11811"
    assert [e.text for e in server.iter(f"{NS}discoveryProtocol")] == ["SERVER"]
    meta = server.find(f".//{NS}metatrafficUnicastLocatorList")
    assert (meta.find(f".//{NS}address").text, meta.find(f".//{NS}port").text) == ("198.18.0.1", "11811")
    assert client.find(f".//{NS}initialPeersList") is None


def test_ntp_round_against_hand_computed_exchanges():
    from mixed_coord.commands.parts import MAX_CLOCK_OFFSET_S
    from mixed_coord.nodes.clocksync import MAX_CLOCK_OFFSET_S as NODE_DEFAULT
    from mixed_coord.nodes.clocksync import best_round, ntp_round

    assert MAX_CLOCK_OFFSET_S == NODE_DEFAULT  # launch's default is the nodes'

    # client 7 ms ahead of the server; 0.3 ms there, 0.5 ms back, 0.2 ms in the server:
    # t1 = T + 7, t2 = T + 0.3, t3 = t2 + 0.2, t4 = T + 0.3 + 0.2 + 0.5 + 7 (ms, in ns)
    ms = 1_000_000
    t1, t2 = 1000 * ms + 7 * ms, 1000 * ms + ms * 3 // 10
    t3, t4 = t2 + 2 * ms // 10, 1000 * ms + 10 * ms // 10 + 7 * ms
    offset, delay = ntp_round(t1, t2, t3, t4)
    assert delay == 8 * ms // 10  # 0.3 + 0.5
    assert offset == 7 * ms + (5 - 3) * ms // 20  # off by half the asymmetry: 0.1 ms
    # the fastest round wins, whatever its order
    slow = (t1, t2 + 9 * ms, t3 + 9 * ms, t4 + 10 * ms)
    assert best_round([slow, (t1, t2, t3, t4)]) == (offset, delay)
