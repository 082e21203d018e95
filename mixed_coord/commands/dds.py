"""The graph's environment: ROS domain and discovery, and the Fast DDS profile that keeps it on this host.

:func:`graph_env` is the environment every node of ``mixed-coord launch`` gets; :func:`discovery_profile_xml`
the profile written for localhost-only discovery (UDPv4 on 127.0.0.1 only, unicast locators, non-blocking
sends, short writer heartbeats, a long lease), :func:`add_discovery_profile` writes it for a launch.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..core.errors import ConfigError
from ..core.io import atomic_write_text


def graph_env(args, base=None) -> dict:
    """The environment of the node processes: private domain, discovery range, the venv as ament prefix."""
    from ..nodes.processes import pick_domain

    env = dict(os.environ if base is None else base)
    if args.domain_id is not None:
        if not 0 <= args.domain_id <= 232:
            raise ConfigError("--domain-id", args.domain_id, "must be a ROS domain id in 0..232", "--domain-id")
        env["ROS_DOMAIN_ID"] = str(args.domain_id)
    elif not env.get("ROS_DOMAIN_ID"):
        env["ROS_DOMAIN_ID"] = str(pick_domain(os.getpid()))
    if args.discovery_range:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = args.discovery_range
    else:
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST":
        env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy in favour of the range
    if not env.get("AMENT_PREFIX_PATH"):
        env["AMENT_PREFIX_PATH"] = sys.prefix  # a venv with the ROS wheels is its own prefix
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


#: RTPS well-known ports (RTPS 2.2, 9.6.1.1): PB + DG d + d1 + PG p is participant p's unicast discovery port
_PB, _DG, _PG, _D1 = 7400, 250, 2, 10
#: participant ids one domain's ports leave room for (PG p must stay below DG)
MAX_PARTICIPANT_IDS = 120
#: participant lease (s) of the generated profile (see discovery_profile_xml)
LEASE_S = 120
#: reliable writers' heartbeat period (s) in the generated profile (see discovery_profile_xml)
HEARTBEAT_S = 0.05
#: the transport of the generated profile
UDP_TRANSPORT_ID = "mixed_coord_udp_loopback"
TRANSPORTS = ("udp", "shm")
#: the loopback transport's socket buffers (bytes; Linux grants up to net.core.rmem_max / wmem_max): a
#: container of a hundred robots writes a hundred records to the supervisor at once, which the default
#: 208 KiB receive buffer drops
SOCKET_BUFFER_BYTES = 2**21
#: discovery ports beyond the graph's own participants, for outside tools (listeners, rviz, bag replay)
EXTRA_PARTICIPANTS = 16


def _duration_xml(seconds: float) -> str:
    """A Fast DDS XML duration: whole seconds and the nanoseconds below one second (nanosec < 10^9)."""
    sec, nsec = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return f"<sec>{sec}</sec><nanosec>{nsec}</nanosec>"


def discovery_profile_xml(domain: int, participants: int, shared_memory: bool = False) -> str:
    """A Fast DDS profile for a graph on this host: initial peers 127.0.0.1 at the discovery port of
    every participant id 0..participants-1 of ``domain``; unless ``shared_memory``, one UDPv4
    transport on 127.0.0.1 and nothing else (every socket bound to the loopback address).

    Peers: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps turns multicast off and gives
    each participant 127.0.0.1 as its only initial peer, without a port, on a UDP transport with
    ``maxInitialPeersRange = 32``: a participant announces itself only to the discovery ports of
    participant ids 0..31. Two participants whose ids are both 32 or more never announce to each
    other (SPDP does not relay), so a graph of more than 32 processes does not connect. Peers with
    explicit ports are not subject to that range, so discovery stays on this host, unicast only, and
    reaches every participant id the launch can produce.

    Transport: under LOCALHOST, rmw_fastrtps (Jazzy) sets its own transports, UDP on 127.0.0.1 *and*
    Fast DDS's shared-memory transport. Each participant of the latter takes a port lock in /dev/shm
    with a 2 s timeout; when dozens of processes start at once on a loaded machine the lock times out
    and is broken: participants then hang in their creation or listen on a port the others no longer
    write to (seen: 64 robots on 2 cores, "Failed init_port ...: open_and_lock_file failed", then a
    third of the robots invisible to the supervisor), and killed nodes leave files in /dev/shm. This
    profile is therefore used with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, under which rmw_fastrtps
    applies the profile as it is: the unicast locators, the one transport and its interface whitelist
    are 127.0.0.1, no multicast locator is set, so nothing is sent to or heard from another host
    (:func:`add_discovery_profile`). ``shared_memory``: the peers only, for LOCALHOST's transports.

    Sending does not block (``non_blocking_send``): a UDP datagram sent over loopback stays charged to
    the sending socket until the receiver reads it, so a receiver that does not read for a while (a
    node that is starting, or stalled) fills the sender's buffer and a blocking send would stall the
    sender, whichever node it was writing to (seen: a robot stalled for seconds while a restarted
    relay came up). A datagram that cannot be sent now is dropped and, on reliable topics, resent.

    Socket buffers: :data:`SOCKET_BUFFER_BYTES` each way instead of the system's 208 KiB: a container of
    a hundred robots (``launch --robots-per-process``) writes a hundred sample records to the supervisor
    at once, and a datagram its full receive buffer drops waits for a resend (seen: 256 robots in two
    containers, a record missing for 10 s).

    Writers: heartbeat every :data:`HEARTBEAT_S` instead of Fast DDS's 3 s. Over UDP a datagram that a
    busy receiver's socket buffer drops is resent once the writer's heartbeat makes the reader ask for
    it; the reader delivers a writer's samples in order, so with 3 s heartbeats one lost datagram
    holds that robot's later samples back by up to 3 s (seen: a robot's samples reaching the
    supervisor 2 s late on a loaded machine).

    Lease: :data:`LEASE_S` instead of Fast DDS's 20 s. While dozens of processes start on a few cores, a
    participant's announcements (every 3 s) can come more than 20 s apart, and the others then drop it
    with all its endpoints (a live node "no longer in the ROS graph", seen with 64 robots on 2 cores).
    The graph's nodes detect a dead peer by their own timeouts, not by the lease.
    """
    n = max(1, min(int(participants), MAX_PARTICIPANT_IDS))
    peers = "\n".join(
        f"            <locator><udpv4><address>127.0.0.1</address>"
        f"<port>{_PB + _DG * domain + _D1 + _PG * p}</port></udpv4></locator>"
        for p in range(n)
    )
    loopback = "<locator><udpv4><address>127.0.0.1</address></udpv4></locator>"
    transports = (
        ""
        if shared_memory
        else f"""
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>{UDP_TRANSPORT_ID}</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <non_blocking_send>true</non_blocking_send>
        <sendBufferSize>{SOCKET_BUFFER_BYTES}</sendBufferSize>
        <receiveBufferSize>{SOCKET_BUFFER_BYTES}</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>"""
    )
    use = (
        ""
        if shared_memory
        else f"""
        <userTransports><transport_id>{UDP_TRANSPORT_ID}</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <defaultUnicastLocatorList>{loopback}</defaultUnicastLocatorList>"""
    )
    meta = (
        ""
        if shared_memory
        else f"""
          <metatrafficUnicastLocatorList>{loopback}</metatrafficUnicastLocatorList>"""
    )
    kind = "shared memory and UDP" if shared_memory else "UDP on 127.0.0.1 only"
    hb = _duration_xml(HEARTBEAT_S)
    writer = (
        ""
        if shared_memory
        else f"""
    <data_writer profile_name="mixed_coord_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>{hb}</heartbeatPeriod>
      </times>
    </data_writer>"""
    )
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by mixed-coord launch: this host only ({kind}),
     discovery reaching participant ids 0..{n - 1} of domain {domain} -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>{transports}
    <participant profile_name="mixed_coord_localhost_discovery" is_default_profile="true">
      <rtps>{use}
        <builtin>
          <discovery_config>
            <leaseDuration><sec>{LEASE_S}</sec></leaseDuration>
          </discovery_config>{meta}
          <initialPeersList>
{peers}
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>{writer}
  </profiles>
</dds>
"""


def add_discovery_profile(env: dict, out: Path, nodes: int, transport: str = "udp") -> Path | None:
    """Under localhost-only discovery (and unless the caller brought a Fast DDS profile of their own) write
    ``out/fastdds_discovery.xml`` (:func:`discovery_profile_xml`, covering the graph's ``nodes`` participants
    plus :data:`EXTRA_PARTICIPANTS`) and point FASTRTPS_DEFAULT_PROFILES_FILE at it (the name Fast DDS 2.x,
    Jazzy's, reads); returns its path. ``transport`` "udp" (default): loopback UDP only, and the nodes'
    ROS_AUTOMATIC_DISCOVERY_RANGE becomes SUBNET so that rmw_fastrtps applies the profile's transport (it
    stays on 127.0.0.1 all the same); "shm": LOCALHOST's own transports, shared memory included."""
    if (
        env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST"
        or env.get("FASTRTPS_DEFAULT_PROFILES_FILE")
        or env.get("RMW_IMPLEMENTATION") != "rmw_fastrtps_cpp"
    ):
        return None
    path = out / "fastdds_discovery.xml"
    atomic_write_text(
        path,
        discovery_profile_xml(
            int(env["ROS_DOMAIN_ID"]), max(32, nodes + EXTRA_PARTICIPANTS), shared_memory=transport == "shm"
        ),
    )
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    if transport != "shm":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # the profile's own transport: see discovery_profile_xml
    return path


# --- several machines: explicit peers or a discovery server, UDP only, no multicast ---------------------------

#: the GUID prefix of the graph's discovery server (Fast DDS's server id 0, the prefix `fastdds discovery -i 0`
#: takes), which every client names
SERVER_PREFIX = "44.53.00.5f.45.50.52.4f.53.49.4d.41"
#: the discovery server's default UDP port (Fast DDS's)
SERVER_PORT = 11811
#: the transport of the multi-host profile
NETWORK_TRANSPORT_ID = "mixed_coord_udp_network"
#: unique network flows (a port per endpoint that asks for one) take ports from PB - 400 up to PB (Fast DDS)
_UNIQUE_FLOW_SPAN = 400


def parse_address(text: str, option: str) -> str:
    """An IPv4 address (ConfigError naming ``option`` otherwise)."""
    import ipaddress

    try:
        addr = ipaddress.IPv4Address(str(text).strip())
    except ValueError:
        raise ConfigError(option, text, "must be an IPv4 address such as 192.168.1.10", "launch") from None
    if addr.is_multicast or addr.is_unspecified:
        raise ConfigError(option, text, "must be a unicast address of a machine (not multicast, not 0.0.0.0)", "launch")
    return str(addr)


def parse_peers(text: str) -> tuple[str, ...]:
    """``--peers ADDR[,ADDR...]``: the machines' addresses, in order, without repeats."""
    items = [t for t in str(text).split(",")]
    if not any(t.strip() for t in items):
        raise ConfigError(
            "--peers", text, "names no address; give ADDR[,ADDR...], e.g. 192.168.1.10,192.168.1.11", "launch"
        )
    out = []
    for t in items:
        if not t.strip():
            raise ConfigError("--peers", text, "has an empty entry; give ADDR[,ADDR...]", "launch")
        a = parse_address(t, "--peers")
        if a not in out:
            out.append(a)
    return tuple(out)


def parse_server(text: str) -> tuple[str, int]:
    """``--discovery-server ADDR[:PORT]`` (PORT default :data:`SERVER_PORT`)."""
    host, sep, port = str(text).strip().partition(":")
    addr = parse_address(host, "--discovery-server")
    if not sep:
        return addr, SERVER_PORT
    if not port.isdigit() or not 1024 <= int(port) <= 65535:
        raise ConfigError("--discovery-server", text, "PORT must be a UDP port in 1024..65535", "launch")
    return addr, int(port)


def is_local_address(addr: str) -> bool:
    """Whether ``addr`` is an address of this machine (a UDP socket can be bound to it)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((addr, 0))
        except OSError:
            return False
    return True


def route_address(target: str) -> str | None:
    """The address of this machine from which it reaches ``target`` (the kernel's choice for a UDP socket
    connected there: nothing is sent), or None (no route, or only loopback)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect((target, 9))
            addr = s.getsockname()[0]
        except OSError:
            return None
    return None if addr.startswith("127.") or addr == "0.0.0.0" else addr


def network_plan(args) -> dict | None:
    """Check the multi-host options (``--peers``, ``--discovery-server``, ``--address``) before anything is
    written; None without them, else {address, peers, server (addr, port) or None, local_server (bool)}.

    This machine's address is ``--address``, else the one of ``--peers`` (or the discovery server's address)
    that belongs to this machine, so that every machine can be given the same ``--peers``, else the address
    from which this machine reaches the first of them (:func:`route_address`)."""
    peers = getattr(args, "peers", None)
    server_text = getattr(args, "discovery_server", None)
    address = getattr(args, "address", None)
    if (peers or server_text or getattr(args, "part", None)) and (
        getattr(args, "domain_id", None) is None and not os.environ.get("ROS_DOMAIN_ID")
    ):
        raise ConfigError(
            "--domain-id",
            None,
            "every launcher of a graph in parts must use the same ROS domain: give --domain-id N (or ROS_DOMAIN_ID)",
            "launch",
        )
    if not peers and not server_text:
        if address:
            raise ConfigError("--address", address, "only goes with --peers or --discovery-server", "launch")
        return None
    if peers and server_text:
        raise ConfigError(
            "--discovery-server", server_text, "cannot go with --peers: choose one way of discovery", "launch"
        )
    if getattr(args, "discovery_range", None):
        raise ConfigError(
            "--discovery-range", args.discovery_range, "does not apply with --peers or --discovery-server", "launch"
        )
    if getattr(args, "transport", "udp") != "udp":
        raise ConfigError(
            "--transport", args.transport, "across machines the graph runs on UDP only (--transport udp)", "launch"
        )
    peer_list = parse_peers(peers) if peers else ()
    server = parse_server(server_text) if server_text else None
    candidates = list(peer_list) + ([server[0]] if server else [])
    if address:
        address = parse_address(address, "--address")
        if not is_local_address(address):
            raise ConfigError("--address", address, "is not an address of this machine", "launch")
    else:
        address = next((a for a in candidates if is_local_address(a)), None) or route_address(candidates[0])
        if address is None:
            what = "--peers" if peers else "--discovery-server"
            raise ConfigError(
                what,
                peers or server_text,
                "names no address of this machine; give this machine's own address with --address ADDR",
                "launch",
            )
    return {
        "address": address,
        "peers": peer_list,
        "server": server,
        "local_server": server is not None and server[0] == address,
    }


def rtps_ports(domain: int, participants: int) -> dict:
    """The UDP ports a graph's participants listen on (RTPS 9.6.1.1, Fast DDS's defaults): per participant id
    p < ``participants``, discovery PB + DG d + 10 + 2p and user data PB + DG d + 11 + 2p; plus the range
    of unique network flows (PB - 400 .. PB - 1). {name: (first, last)}."""
    base = _PB + _DG * int(domain)
    n = max(1, int(participants))
    return {
        "discovery_unicast": (base + _D1, base + _D1 + _PG * (n - 1)),
        "user_unicast": (base + _D1 + 1, base + _D1 + 1 + _PG * (n - 1)),
        "unique_flows": (_PB - _UNIQUE_FLOW_SPAN, _PB - 1),
    }


def network_profile_xml(
    domain: int, participants: int, address: str, peers=(), server=None, role: str = "client"
) -> str:
    """A Fast DDS profile for a graph over several machines: one UDPv4 transport bound to this machine's
    ``address`` (interface whitelist, unicast locators; no shared memory, no multicast locator), and either
    initial peers at the discovery port of every participant id 0..participants-1 of each of ``peers``
    (SIMPLE discovery, unicast only) or, with ``server`` = (addr, port), discovery through that Fast DDS
    discovery server: ``role`` "client" (every node) or "server" (the server itself, listening there).
    Heartbeats, lease and non-blocking sends as :func:`discovery_profile_xml`.

    Multicast: the nodes run with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, under which rmw_fastrtps applies
    the profile as it is (under SUBNET it adds the SPDP multicast locator 239.255.0.1 to the initial peers;
    seen on a veth); with the metatraffic unicast locator set, Fast DDS opens no multicast receiver.
    """
    n = max(1, min(int(participants), MAX_PARTICIPANT_IDS))
    here = f"<locator><udpv4><address>{address}</address></udpv4></locator>"
    if server is None:
        peers_xml = "\n".join(
            f"            <locator><udpv4><address>{p}</address>"
            f"<port>{_PB + _DG * domain + _D1 + _PG * i}</port></udpv4></locator>"
            for p in peers
            for i in range(n)
        )
        disc = f"""
          <metatrafficUnicastLocatorList>{here}</metatrafficUnicastLocatorList>
          <initialPeersList>
{peers_xml}
          </initialPeersList>"""
        protocol, prefix, servers, what = "SIMPLE", "", "", f"peers {', '.join(peers)}"
    else:
        s_addr, s_port = server
        s_loc = f"<locator><udpv4><address>{s_addr}</address><port>{s_port}</port></udpv4></locator>"
        servers, meta = "", here
        if role == "server":
            protocol, what = "SERVER", f"discovery server at {s_addr}:{s_port}"
            prefix, meta = f"\n        <prefix>{SERVER_PREFIX}</prefix>", s_loc
        else:
            protocol, prefix, what = "CLIENT", "", f"client of the discovery server at {s_addr}:{s_port}"
            servers = f"""
            <discoveryServersList>
              <RemoteServer prefix="{SERVER_PREFIX}">
                <metatrafficUnicastLocatorList>{s_loc}</metatrafficUnicastLocatorList>
              </RemoteServer>
            </discoveryServersList>"""
        disc = f"""
          <metatrafficUnicastLocatorList>{meta}</metatrafficUnicastLocatorList>"""
    hb = _duration_xml(HEARTBEAT_S)
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by mixed-coord launch: several machines, UDP on {address} only, {what}; domain {domain} -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>{NETWORK_TRANSPORT_ID}</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>{address}</address></interfaceWhiteList>
        <non_blocking_send>true</non_blocking_send>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="mixed_coord_network" is_default_profile="true">
      <rtps>{prefix}
        <userTransports><transport_id>{NETWORK_TRANSPORT_ID}</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <defaultUnicastLocatorList>{here}</defaultUnicastLocatorList>
        <builtin>
          <discovery_config>
            <discoveryProtocol>{protocol}</discoveryProtocol>{servers}
            <leaseDuration><sec>{LEASE_S}</sec></leaseDuration>
          </discovery_config>{disc}
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="mixed_coord_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>{hb}</heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
"""


def add_network_profile(env: dict, out: Path, plan: dict, nodes: int) -> dict:
    """Write the multi-host profile (:func:`network_profile_xml`) as ``out/fastdds_network.xml`` (and, for a
    discovery server on this machine, ``out/fastdds_server.xml``), point FASTRTPS_DEFAULT_PROFILES_FILE at it
    and set ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (the profile as it is, no multicast); returns
    ``plan`` with the paths (``profile``, ``server_profile`` or None) and the ports (:func:`rtps_ports`)."""
    domain = int(env["ROS_DOMAIN_ID"])
    participants = nodes + EXTRA_PARTICIPANTS
    path = out / "fastdds_network.xml"
    atomic_write_text(
        path, network_profile_xml(domain, participants, plan["address"], plan["peers"], plan["server"], "client")
    )
    server_path = None
    if plan["local_server"]:
        server_path = out / "fastdds_server.xml"
        atomic_write_text(
            server_path, network_profile_xml(domain, participants, plan["address"], (), plan["server"], "server")
        )
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    env.pop("ROS_STATIC_PEERS", None)  # the profile holds the peers
    return dict(
        plan,
        profile=str(path),
        server_profile=str(server_path) if server_path else None,
        ports=rtps_ports(domain, participants),
    )
