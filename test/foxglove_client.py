"""A minimal Foxglove WebSocket protocol client for the live-view tests (websockets + rosbags, no foxglove-sdk).

It speaks the protocol as a Foxglove app does, so the tests check the wire and
not the SDK's own view of it:

- opens the WebSocket offering the subprotocols in :data:`SUBPROTOCOLS` and
  records which one the server chose (foxglove-sdk 0.30 answers
  ``foxglove.sdk.v1`` and refuses a handshake offering only the older
  ``foxglove.websocket.v1``);
- reads the JSON ops ``serverInfo``, ``advertise``, ``unadvertise`` and
  ``status``;
- sends ``subscribe`` (``{"op": "subscribe", "subscriptions": [{"id", "channelId"}]}``);
- reads the binary frames: message data (opcode 0x01: uint32 subscription
  id, uint64 log time in ns, payload), time (0x02: uint64 ns) and playback
  state (0x05: uint8 status, uint64 current time, float32 speed, uint8
  did_seek, uint32 length + request id), little-endian;
- sends playback control requests (binary opcode 0x03: uint8 command
  0 play / 1 pause, float32 speed, uint8 had_seek, uint64 seek time,
  uint32 length + request id);
- decodes a payload with its channel's advertised schema only: the
  ``ros2msg`` text is registered with rosbags' ``get_types_from_msg`` into an
  otherwise empty typestore and the CDR read with ``deserialize_cdr``.

Every wait is bounded.
"""

from __future__ import annotations

import json
import math
import struct
import time
from collections import defaultdict

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
OP_MESSAGE_DATA, OP_TIME, OP_PLAYBACK_STATE = 0x01, 0x02, 0x05
OP_PLAYBACK_CONTROL = 0x03
PLAY, PAUSE = 0, 1
STATUS = {0: "Playing", 1: "Paused", 2: "Buffering", 3: "Ended"}
UNKNOWN_CHANNEL = "Unknown channel ID: "


class FoxgloveClient:
    """One connection to a Foxglove WebSocket server.

    Attributes
    ----------
    subprotocol : str
    server_info : dict or None
        The ``serverInfo`` op.
    channels : dict
        Channel id -> the advertised channel (id, topic, encoding, schemaName, schema, schemaEncoding).
    messages : dict
        Topic -> list of (log_time_ns, payload bytes), in arrival order.
    times : list of int
        Time frames (ns).
    states : list of dict
        Playback states: status, current_time, speed, did_seek, request_id.
    statuses : list of dict
        ``status`` ops.
    closed : bool
        The server closed the connection.
    refused : list of int
        Channel ids whose subscription the server refused as unknown (sent again by the next :meth:`subscribe`).
    """

    def __init__(self, url: str, timeout_s: float = 10.0):
        from websockets.sync.client import connect

        # entered as a context manager: websockets >= 17.1 warns on a bare connect(), older ones allow both
        self._connect = connect(url, subprotocols=list(SUBPROTOCOLS), open_timeout=timeout_s, max_size=None)
        self.ws = self._connect.__enter__()
        self.subprotocol = self.ws.subprotocol
        self.server_info = None
        self.channels: dict = {}
        self.messages = defaultdict(list)
        self.times: list = []
        self.states: list = []
        self.statuses: list = []
        self.refused: list = []
        self.closed = False
        self._subs: dict = {}  # subscription id -> channel id
        self._next_sub = 1
        self._stores: dict = {}

    # -- receiving -----------------------------------------------------------------------------------------------

    def poll(self, timeout_s: float = 0.1) -> bool:
        """Receive and dispatch one frame; False if none came within ``timeout_s``."""
        from websockets.exceptions import ConnectionClosed

        if self.closed:
            return False
        try:
            frame = self.ws.recv(timeout=timeout_s)
        except TimeoutError:
            return False
        except ConnectionClosed:  # the server stopped (a launch at its end)
            self.closed = True
            return False
        if isinstance(frame, str):
            self._on_json(json.loads(frame))
        else:
            self._on_binary(bytes(frame))
        return True

    def _on_json(self, msg: dict) -> None:
        op = msg.get("op")
        if op == "serverInfo":
            self.server_info = msg
        elif op == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch
        elif op == "unadvertise":
            for cid in msg["channelIds"]:
                self.channels.pop(cid, None)
        elif op == "status":
            self.statuses.append(msg)
            # foxglove-sdk 0.30 can refuse a subscription sent within milliseconds of the channel's advertise
            # ("Unknown channel ID: N", a race in the server); forget it, so the next subscribe() sends it again
            text = str(msg.get("message", ""))
            if text.startswith(UNKNOWN_CHANNEL):
                try:
                    cid = int(text[len(UNKNOWN_CHANNEL) :])
                except ValueError:
                    return
                self.refused.append(cid)
                self._subs = {s: c for s, c in self._subs.items() if c != cid}

    def _on_binary(self, data: bytes) -> None:
        op = data[0]
        if op == OP_MESSAGE_DATA:
            sub, log_time = struct.unpack_from("<IQ", data, 1)
            ch = self.channels.get(self._subs.get(sub))
            if ch is not None:
                self.messages[ch["topic"]].append((log_time, data[13:]))
        elif op == OP_TIME:
            self.times.append(struct.unpack_from("<Q", data, 1)[0])
        elif op == OP_PLAYBACK_STATE:
            status, current, speed, did_seek, n = struct.unpack_from("<BQfBI", data, 1)
            rid = data[19 : 19 + n].decode()
            self.states.append(
                {
                    "status": STATUS.get(status, status),
                    "current_time": current,
                    "speed": speed,
                    "did_seek": bool(did_seek),
                    "request_id": rid,
                }
            )

    def wait_for(self, predicate, timeout_s: float) -> bool:
        """Receive frames until ``predicate()`` is true or ``timeout_s`` has passed; returns its last value."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() >= deadline or self.closed:
                return bool(predicate())
            self.poll(min(0.1, max(0.0, deadline - time.monotonic())))
        return True

    def drain(self, seconds: float) -> None:
        """Receive whatever comes for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not self.closed:
            self.poll(min(0.05, max(0.0, deadline - time.monotonic())))

    # -- channels and subscriptions ----------------------------------------------------------------------------

    def channel(self, topic: str) -> dict | None:
        return next((c for c in self.channels.values() if c["topic"] == topic), None)

    def topics_of_type(self, schema_name: str) -> list:
        return sorted(c["topic"] for c in self.channels.values() if c.get("schemaName") == schema_name)

    def subscribed(self, topic: str) -> bool:
        return any(self.channels.get(cid, {}).get("topic") == topic for cid in self._subs.values())

    def subscribe(self, topics) -> list:
        """Subscribe (one ``subscribe`` op) to the advertised channels of ``topics`` not subscribed yet."""
        subs = []
        if self.closed:
            return subs
        for topic in topics:
            ch = self.channel(topic)
            if ch is None or self.subscribed(topic):
                continue
            sid, self._next_sub = self._next_sub, self._next_sub + 1
            self._subs[sid] = ch["id"]
            subs.append({"id": sid, "channelId": ch["id"]})
        if subs:
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        return [s["id"] for s in subs]

    def unsubscribe_all(self) -> None:
        if self._subs:
            self.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": sorted(self._subs)}))
            self._subs.clear()

    def playback(self, command: int, speed: float = 1.0, seek_ns: int | None = None, request_id: str = "") -> None:
        """Send a playback control request (play or pause, speed, optional seek to ``seek_ns``)."""
        rid = request_id.encode()
        self.ws.send(
            bytes([OP_PLAYBACK_CONTROL])
            + struct.pack("<BfBQI", command, speed, seek_ns is not None, seek_ns or 0, len(rid))
            + rid
        )

    def state_for(self, request_id: str) -> dict | None:
        return next((s for s in self.states if s["request_id"] == request_id), None)

    # -- decoding ------------------------------------------------------------------------------------------------

    def decode(self, topic: str, payload: bytes):
        """The rosbags message of ``payload``, decoded with ``topic``'s advertised ``ros2msg`` schema alone."""
        ch = self.channel(topic)
        assert ch is not None, f"{topic} was not advertised"
        assert ch["encoding"] == "cdr" and ch.get("schemaEncoding") == "ros2msg", ch
        name = ch["schemaName"]
        store = self._stores.get(ch["id"])
        if store is None:
            from rosbags.typesys import Stores, get_types_from_msg, get_typestore

            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(ch["schema"], name))
            self._stores[ch["id"]] = store
        return store.deserialize_cdr(payload, name)

    def last(self, topic: str):
        """The last message received on ``topic``, decoded (None if none came)."""
        got = self.messages.get(topic)
        return self.decode(topic, got[-1][1]) if got else None

    def close(self) -> None:
        try:
            self._connect.__exit__(None, None, None)
        except Exception:  # noqa: BLE001 - the server may be gone already
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


# --- assertions shared by the live-view tests ---------------------------------------------------------------------


def assert_tf_and_markers(
    c: FoxgloveClient,
    markers,
    exact_odom: bool,
    odom_topic: str = "/robot_1/odom",
    body_frame: str = "robot_1/base_link",
    world_frame: str = "map",
) -> None:
    """/tf holds robot 1's body frame in the world frame; each MarkerArray decodes to stamped, framed markers.
    With ``exact_odom`` (a bag), the transform of robot 1 equals its odometry pose at the same stamp."""
    odom = {}
    for _, payload in c.messages.get(odom_topic, []):
        o = c.decode(odom_topic, payload)
        odom[(o.header.stamp.sec, o.header.stamp.nanosec)] = o.pose.pose.position
    found = 0
    for _, payload in c.messages["/tf"]:
        for tf in c.decode("/tf", payload).transforms:
            if tf.child_frame_id != body_frame:
                continue
            assert tf.header.frame_id == world_frame
            tr = tf.transform.translation
            assert all(math.isfinite(v) for v in (tr.x, tr.y, tr.z))
            q = tf.transform.rotation
            assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, rel_tol=1e-9)
            p = odom.get((tf.header.stamp.sec, tf.header.stamp.nanosec))
            if exact_odom and p is not None:
                assert (tr.x, tr.y) == (p.x, p.y)
            found += 1
    assert found, "no transform of robot_1/base_link on /tf"
    for topic in markers:
        arr = c.last(topic)
        assert len(arr.markers) >= 1
        assert all(m.header.frame_id for m in arr.markers)
