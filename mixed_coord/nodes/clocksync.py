"""One sample clock for a graph spread over several machines: the start instant on the system clock, and each
node's check of its clock against the supervisor's before it starts.

Real time, every node ticks at ``start + k Ts``. The supervisor announces the start instant on
``/realtime/start`` in its *system clock* (CLOCK_REALTIME, ``time.time_ns()``), the clock that NTP or PTP keeps
the same on every machine; each node maps it once, on receipt, onto its own CLOCK_MONOTONIC
(:meth:`ClockSync.to_monotonic`) and ticks on that, which runs at the disciplined rate but never steps. On one
machine the two clocks differ by a constant, so the mapping changes nothing there; across machines the ticks of
two nodes are as far apart as their system clocks, and this module measures that.

The check (:meth:`ClockSync.check`, a step machine run by ``GraphNode.begin_realtime`` before a node says it is
ready): an NTP-style exchange with the supervisor over the fleet's ``clock_sync/request`` and
``clock_sync/reply`` (sensor_msgs/TimeReference, reliable, volatile). Round i: the node stamps the request
with t1 on its clock; the supervisor stamps its receipt t2 and its reply t3 on its own; the node takes the
reply at t4. Then (RFC 5905, section 8)

    offset = ((t1 - t2) + (t4 - t3)) / 2        this node's clock minus the supervisor's
    delay  = (t4 - t1) - (t3 - t2)              the round trip without the supervisor's own time

and the round of the smallest delay is kept (``clock_sync_rounds`` rounds, default 8): its offset is off by at
most half its delay, whatever the asymmetry of the two ways. The node logs the offset, prints it with its
final counters (``clock_offset_s``, ``clock_round_trip_s``, ``clock_rounds``), and publishes it on the fleet's
``diagnostics`` (diagnostic_msgs/DiagnosticArray, one status ``<node>: clock offset``, transient local); the
supervisor collects every node's report into ``graph_status.json`` (``clock_offsets``). A node whose offset is
beyond ``max_clock_offset_s`` (default 5 ms; 0: report only) by more than half the round trip (so beyond it
whatever the asymmetry; a loaded machine lengthens round trips, not offsets) refuses to start: it says why
(log, diagnostics at level ERROR), exits with status 1, and the supervisor ends the run as failed with that message.

Fault injection: ``fault_clock_offset_s`` (default 0) adds a fixed offset to every reading of this node's
system clock, in the exchange and in the mapping of the start instant, as if its machine's clock were off by
that much; set it for one node with a parameters file (``/robot_3/robot_3: ros__parameters:
{fault_clock_offset_s: 0.05}``).

Lock-step runs need no common clock (the barrier orders every sample), so nothing here runs in lock-step.
"""

from __future__ import annotations

import socket
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import TimeReference

from ..core.topics import SUPERVISOR_NODE
from .messages import stamp, stamp_ns
from .qos import DATA, LATCHED, LATCHED_READER, delivered

#: readings of a clock pair taken for one offset; the tightest is kept
PAIR_TRIES = 5
#: a pair read within this long is tight enough to stop trying (ns)
PAIR_TIGHT_NS = 20_000


def offset_from_monotonic_ns(read_ns=time.time_ns, tries: int = PAIR_TRIES) -> int:
    """``read_ns()`` minus CLOCK_MONOTONIC, in ns, from the tightest of up to ``tries`` readings of ``read_ns``
    bracketed by two of the monotonic clock (the midpoint of the bracket against the reading). One unbracketed
    pair of readings puts whatever ran between them into the offset: a process preempted there (a loaded
    machine) would be off by the preemption for the rest of the run, in every tick it maps."""
    best = None
    for _ in range(max(1, tries)):
        m0 = time.monotonic_ns()
        r = read_ns()
        m1 = time.monotonic_ns()
        if best is None or m1 - m0 < best[0]:
            best = (m1 - m0, r - (m0 + (m1 - m0) // 2))
        if m1 - m0 <= PAIR_TIGHT_NS:
            break
    return best[1]


CLOCK_REQUEST_TOPIC = "/clock_sync/request"
CLOCK_REPLY_TOPIC = "/clock_sync/reply"
DIAGNOSTICS_TOPIC = "/diagnostics"
#: the name of a node's clock status on the diagnostics ends with this
STATUS_SUFFIX = ": clock offset"
#: default bound of a node's clock offset from the supervisor's (s)
MAX_CLOCK_OFFSET_S = 0.005
ROUNDS = 8
#: how long a node waits for one reply before it counts the round as lost (s)
ROUND_TIMEOUT_S = 1.0
#: how long a node that refuses to start stays for the supervisor to take its refusal, s
REFUSAL_WAIT_S = 5.0


def ntp_round(t1: int, t2: int, t3: int, t4: int) -> tuple[int, int]:
    """(offset, delay) in ns of one exchange: offset = the client's clock minus the server's, delay = the
    round trip less the server's time between receipt t2 and reply t3 (t1, t4 on the client's clock)."""
    return ((t1 - t2) + (t4 - t3)) // 2, (t4 - t1) - (t3 - t2)


def best_round(rounds) -> tuple[int, int]:
    """(offset, delay) of the round of the smallest delay among ``rounds`` of (t1, t2, t3, t4)."""
    return min((ntp_round(*r) for r in rounds), key=lambda od: od[1])


class ClockSync:
    """A node's clock: its parameters, its system clock reading, the check (client) or the answers (server).

    Parameters (declared on ``node``, a GraphNode): ``max_clock_offset_s``, ``clock_sync_rounds``,
    ``fault_clock_offset_s`` (see the module docstring).
    """

    def __init__(self, node):
        self.node = node
        self.max_offset_s = node.param(
            "max_clock_offset_s",
            MAX_CLOCK_OFFSET_S,
            "real time: refuse to start if this node's clock is further than this from the supervisor's "
            "(s, measured by an NTP-style exchange before the start); 0: measure and report only",
            lo=0.0,
        )
        self.rounds = node.param(
            "clock_sync_rounds", ROUNDS, "real time: exchanges of the clock check (the fastest one counts)", lo=1
        )
        self.fault_offset_s = node.param(
            "fault_clock_offset_s",
            0.0,
            "fault injection: add this many seconds to every reading of this node's system clock (as if its "
            "machine's clock were off by that much); 0 in any real run",
        )
        self.fault_offset_ns = int(round(self.fault_offset_s * 1e9))
        self.result = None  # the check's outcome (client): offset, round trip, rounds
        self.offsets = {}  # the supervisor: node name -> its report
        self._refusal = None  # the supervisor: (node, message) of the first node that refused
        self.refused = None  # a node: why it refused to start
        self._sent, self._replies = {}, {}
        self._pub_req = self._sub_reply = self._pub_diag = None

    # --- the clock -----------------------------------------------------------------------------------------

    def now_ns(self) -> int:
        """This node's reading of its system clock (CLOCK_REALTIME, plus the injected fault)."""
        return time.time_ns() + self.fault_offset_ns

    def to_monotonic(self, system_ns: int) -> int:
        """The CLOCK_MONOTONIC time of this machine at which its system clock reads ``system_ns``."""
        return int(system_ns) - offset_from_monotonic_ns(self.now_ns)

    def to_system(self, monotonic_ns: int) -> int:
        """The system clock's reading at this machine's CLOCK_MONOTONIC time ``monotonic_ns``."""
        return int(monotonic_ns) + offset_from_monotonic_ns(self.now_ns)

    @property
    def tolerance_ns(self) -> int:
        """How early a genuine message can look by another node's clock: the bound, or (report only) what was
        measured plus its uncertainty."""
        if self.max_offset_s > 0:
            return int(self.max_offset_s * 1e9)
        r = self.result or {}
        return int((abs(r.get("clock_offset_s", 0.0)) + r.get("clock_round_trip_s", 0.0) / 2) * 1e9)

    def stats(self) -> dict:
        """The check's outcome for the node's final counters ({} before or without one)."""
        return dict(self.result or {})

    # --- a node: the check -----------------------------------------------------------------------------------

    def setup_client(self) -> None:
        """The endpoints of the check (real time, every node but the supervisor): built with the node."""
        node = self.node
        self._pub_req = node.create_publisher(TimeReference, node.fleet_topic(CLOCK_REQUEST_TOPIC), DATA)
        self._sub_reply = node.loop.subscribe(TimeReference, node.fleet_topic(CLOCK_REPLY_TOPIC), self._on_reply, DATA)
        self._pub_diag = node.create_publisher(DiagnosticArray, node.fleet_topic(DIAGNOSTICS_TOPIC), LATCHED)

    def _on_reply(self, msg) -> None:
        t4 = self.now_ns()
        if msg.source != self.node.get_name() or not msg.header.frame_id.isdigit():
            return
        seq = int(msg.header.frame_id)
        if seq in self._sent and seq not in self._replies:
            self._replies[seq] = (self._sent[seq], stamp_ns(msg.time_ref), stamp_ns(msg.header.stamp), t4)

    def check(self):
        """``yield from`` it: measure this node's offset from the supervisor's clock; True if it may start."""
        node, loop = self.node, self.node.loop
        log = node.get_logger()
        matched = yield from loop.until(
            lambda: (
                not loop.ok()
                or node.finished
                or (self._pub_req.get_subscription_count() >= 1 and self._sub_reply.get_publisher_count() >= 1)
            ),
            node.timeout_s,
        )
        if not loop.ok() or node.finished:  # shut down, or the supervisor ended the run meanwhile
            return False
        if matched:
            for seq in range(int(self.rounds)):
                msg = TimeReference()
                msg.header.frame_id, msg.source = str(seq), node.get_name()
                self._sent[seq] = t1 = self.now_ns()
                msg.header.stamp = stamp(t1)
                self._pub_req.publish(msg)
                if not (yield from loop.until(lambda s=seq: s in self._replies, ROUND_TIMEOUT_S, 0.01)):
                    if not loop.ok():
                        return False
        if not self._replies:
            return (
                yield from self._refuse(
                    f"refusing to start: no answer from the {SUPERVISOR_NODE}'s clock on "
                    f"{node.fleet_topic(CLOCK_REQUEST_TOPIC)} within {node.timeout_s:g} s"
                )
            )
        offset, delay = best_round(self._replies.values())
        self.result = {
            "clock_offset_s": offset / 1e9,
            "clock_round_trip_s": delay / 1e9,
            "clock_rounds": len(self._replies),
            "max_clock_offset_s": float(self.max_offset_s),
        }
        text = (
            f"clock offset from the {SUPERVISOR_NODE}'s: {offset / 1e6:+.3f} ms (round trip {delay / 1e6:.3f} ms, "
            f"fastest of {len(self._replies)} exchanges)"
        )
        # refused only where the offset is past the bound whatever the asymmetry of the exchange: the true offset
        # lies within half the round trip of the measured one (a loaded machine lengthens round trips, not offsets)
        if self.max_offset_s > 0 and abs(offset) - delay / 2 > self.max_offset_s * 1e9:
            return (
                yield from self._refuse(
                    f"refusing to start: {text}, more than max_clock_offset_s = {self.max_offset_s:g} s allows; "
                    "synchronise the machines' clocks (NTP, PTP) or raise --max-clock-offset"
                )
            )
        log.info(text)
        self._publish_status(DiagnosticStatus.OK, text)
        return True

    def _refuse(self, text: str):
        """``yield from`` it: log and publish a refusal, then stay (at most :data:`REFUSAL_WAIT_S`) until the
        supervisor has it (a latched message that no reader took dies with its writer); False."""
        self.refused = text
        self.node.get_logger().error(text)
        self._publish_status(DiagnosticStatus.ERROR, text)
        pub, peak = self._pub_diag, [0]
        yield from self.node.loop.until(lambda: delivered(pub, peak, 1), REFUSAL_WAIT_S, 0.01)
        return False

    def _publish_status(self, level, text: str) -> None:
        st = DiagnosticStatus()
        st.level, st.name, st.message = level, self.node.get_name() + STATUS_SUFFIX, text
        st.hardware_id = socket.gethostname()
        st.values = [KeyValue(key=k, value=repr(v)) for k, v in (self.result or {}).items()]
        arr = DiagnosticArray()
        arr.header.stamp = stamp(self.now_ns())
        arr.status = [st]
        self._pub_diag.publish(arr)

    # --- the supervisor: the answers -------------------------------------------------------------------------

    def serve(self):
        """Answer the nodes' clock checks and collect their reports (the supervisor, real time); returns the
        request subscription (for the supervisor to wake on)."""
        node = self.node
        self._pub_reply = node.create_publisher(TimeReference, node.fleet_topic(CLOCK_REPLY_TOPIC), DATA)
        node.loop.subscribe(DiagnosticArray, node.fleet_topic(DIAGNOSTICS_TOPIC), self._on_status, LATCHED_READER)
        return node.loop.subscribe(TimeReference, node.fleet_topic(CLOCK_REQUEST_TOPIC), self._on_request, DATA)

    def _on_request(self, msg) -> None:
        t2 = self.now_ns()
        reply = TimeReference()
        reply.header.frame_id, reply.source = msg.header.frame_id, msg.source
        reply.time_ref = stamp(t2)
        reply.header.stamp = stamp(self.now_ns())  # t3
        self._pub_reply.publish(reply)

    def _on_status(self, arr) -> None:
        for st in arr.status:
            if not st.name.endswith(STATUS_SUFFIX):
                continue
            name = st.name[: -len(STATUS_SUFFIX)]
            values = {kv.key: _number(kv.value) for kv in st.values}
            self.offsets[name] = {"level": int.from_bytes(st.level, "little"), "message": st.message, **values}
            if st.level == DiagnosticStatus.ERROR and self._refusal is None:
                self._refusal = (name, st.message)

    def refusal(self):
        """("failed", message) once a node has refused to start (the supervisor), else None."""
        if self._refusal is None:
            return None
        name, text = self._refusal
        return "failed", f"{name} {text}"


def _number(text: str):
    try:
        return float(text)
    except ValueError:
        return text
