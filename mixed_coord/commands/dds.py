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
#: discovery ports beyond the graph's own participants, for outside tools (listeners, rviz, bag replay)
EXTRA_PARTICIPANTS = 16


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
    ms = int(HEARTBEAT_S * 1e9)
    writer = (
        ""
        if shared_memory
        else f"""
    <data_writer profile_name="mixed_coord_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>{ms}</nanosec></heartbeatPeriod>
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
