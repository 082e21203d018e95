"""Reading the few fields the supervisor needs straight from CDR bytes (no rclpy).

``rclpy.serialization.deserialize_message`` builds the whole Python message
(an Odometry with its two 36-element covariances) at ~0.1 ms a message; the
supervisor needs a stamp and a handful of doubles from each of ~7 m messages
per sample, so it reads them here with ``struct`` instead. Plain CDR (XCDR1,
encapsulation ``00 01`` little endian or ``00 00`` big endian): primitives
aligned to their size, counted from the end of the 4-byte encapsulation
header; strings are a uint32 length (with the NUL) and the bytes. The tests
check these readers against ``deserialize_message``.
"""

from __future__ import annotations

import math
import struct

_HDR = 4  # encapsulation header


def _fmt(raw) -> str:
    if raw[0] != 0 or raw[1] not in (0, 1):
        raise ValueError(f"not plain CDR (encapsulation {bytes(raw[:2]).hex()})")
    return "<" if raw[1] == 1 else ">"


def _align(off: int, n: int) -> int:
    r = (off - _HDR) % n
    return off + (n - r if r else 0)


def _skip_string(raw, off: int, e: str) -> int:
    off = _align(off, 4)
    (n,) = struct.unpack_from(e + "I", raw, off)
    return off + 4 + n


def _after_header(raw, e: str) -> int:
    """Offset just after a std_msgs/Header (stamp sec, nanosec, frame_id) at the start."""
    return _skip_string(raw, _HDR + 8, e)


def stamp_ns(raw) -> int:
    """header.stamp (ns) of a message that starts with a std_msgs/Header."""
    sec, nsec = struct.unpack_from(_fmt(raw) + "iI", raw, _HDR)
    return sec * 1_000_000_000 + nsec


def odom_pose(raw) -> tuple[float, float, float]:
    """(x, y, θ) of a nav_msgs/Odometry, θ = 2 atan2(q_z, q_w) (planar quaternion)."""
    e = _fmt(raw)
    off = _skip_string(raw, _after_header(raw, e), e)  # child_frame_id
    off = _align(off, 8)
    x, y, _z, _qx, _qy, qz, qw = struct.unpack_from(e + "7d", raw, off)
    return x, y, 2.0 * math.atan2(qz, qw)


def tracking_error_values(raw) -> tuple[int, float, float, float]:
    """(sample_index, e_x, e_y, e_theta) of a mixed_coord_msgs/TrackingError."""
    e = _fmt(raw)
    off = _align(_after_header(raw, e), 4) + 4  # robot_id
    off = _align(off, 8)
    _seq, k, ex, ey, eth = struct.unpack_from(e + "QQ3d", raw, off)
    return k, ex, ey, eth


def vector3_stamped(raw) -> tuple[float, float, float]:
    """(x, y, z) of a geometry_msgs/Vector3Stamped."""
    e = _fmt(raw)
    off = _align(_after_header(raw, e), 8)
    return struct.unpack_from(e + "3d", raw, off)


# --- writing -----------------------------------------------------------------
#
# The nodes publish pre-serialised CDR (rclpy's ``Publisher.publish`` takes bytes): filling a Python
# message and letting rclpy convert and serialise it costs ~40 us a message, one ``struct.pack`` of a
# layout fixed per node (its frame ids do not change) ~2 us. The bytes are those
# ``serialize_message`` gives for the same values (the tests compare them).

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian, no options
_SIZE = {"B": 1, "I": 4, "i": 4, "Q": 8, "d": 8, "f": 4}


def _string_field(text: str) -> tuple[int, bytes]:
    b = text.encode("utf-8") + b"\x00"
    return len(b), b


def cdr_struct(tokens, start: int = 0) -> struct.Struct:
    """A little-endian ``struct.Struct`` of a CDR body (after the encapsulation header).

    ``tokens``: primitive codes ``B I i Q d f`` (aligned to their size) or ``("str", n)`` for a string
    of n bytes with its NUL (packed as a uint32 length and ``n`` bytes: pass both). ``start``: the
    body offset the packed bytes will start at (alignment counts from the body's start).
    """
    fmt, off = ["<"], start
    for t in tokens:
        if isinstance(t, tuple):
            size, code, n = 4, "I", t[1]
        else:
            size, code, n = _SIZE[t], t, 0
        pad = -off % size
        fmt.append("x" * pad + code)
        off += pad + size
        if n:
            fmt.append(f"{n}s")
            off += n
    return struct.Struct("".join(fmt))


def _sec_nsec(t_ns: int) -> tuple[int, int]:
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


_ZEROS36 = (0.0,) * 36


class PoseEncoder:
    """geometry_msgs/PoseStamped with a fixed frame id: ``encode(t_ns, x, y, qz, qw)`` -> CDR bytes."""

    def __init__(self, frame_id: str):
        self.frame = _string_field(frame_id)
        self.s = cdr_struct(["i", "I", ("str", self.frame[0])] + ["d"] * 7)

    def encode(self, t_ns: int, x: float, y: float, qz: float, qw: float) -> bytes:
        return CDR_LE + self.s.pack(*_sec_nsec(t_ns), *self.frame, x, y, 0.0, 0.0, 0.0, qz, qw)


class OdomEncoder:
    """nav_msgs/Odometry (zero covariances): ``encode(t_ns, x, y, qz, qw, u, s, r)`` -> CDR bytes."""

    def __init__(self, frame_id: str, child_frame_id: str):
        self.frames = _string_field(frame_id) + _string_field(child_frame_id)
        self.s = cdr_struct(["i", "I", ("str", self.frames[0]), ("str", self.frames[2])] + ["d"] * 85)

    def encode(self, t_ns, x, y, qz, qw, u, s, r) -> bytes:
        return CDR_LE + self.s.pack(
            *_sec_nsec(t_ns), *self.frames, x, y, 0.0, 0.0, 0.0, qz, qw, *_ZEROS36, u, s, 0.0, 0.0, 0.0, r, *_ZEROS36
        )


class TwistStampedEncoder:
    """geometry_msgs/TwistStamped with a fixed frame id: ``encode(t_ns, u, s, r)``, linear (u, s, 0), angular
    (0, 0, r)."""

    def __init__(self, frame_id: str):
        self.frame = _string_field(frame_id)
        self.s = cdr_struct(["i", "I", ("str", self.frame[0])] + ["d"] * 6)

    def encode(self, t_ns: int, u: float, s: float, r: float) -> bytes:
        return CDR_LE + self.s.pack(*_sec_nsec(t_ns), *self.frame, u, s, 0.0, 0.0, 0.0, r)


class Vector3StampedEncoder:
    """geometry_msgs/Vector3Stamped with a fixed frame id: ``encode(t_ns, x, y, z)``."""

    def __init__(self, frame_id: str):
        self.frame = _string_field(frame_id)
        self.s = cdr_struct(["i", "I", ("str", self.frame[0]), "d", "d", "d"])

    def encode(self, t_ns: int, x: float, y: float, z: float) -> bytes:
        return CDR_LE + self.s.pack(*_sec_nsec(t_ns), *self.frame, x, y, z)


_TE_TAIL = ("I", "Q", "Q", "d", "d", "d", "B")  # robot_id, sequence, sample_index, e_x, e_y, e_theta, frame


class TrackingErrorEncoder:
    """mixed_coord_msgs/TrackingError with a fixed frame id: ``encode(t_ns, robot, seq, k, ex, ey, eth, frame)``."""

    def __init__(self, frame_id: str):
        self.frame_id = _string_field(frame_id)
        self.s = cdr_struct(["i", "I", ("str", self.frame_id[0]), *_TE_TAIL])

    def encode(self, t_ns, robot, seq, k, ex, ey, eth, frame) -> bytes:
        return CDR_LE + self.s.pack(*_sec_nsec(t_ns), *self.frame_id, robot, seq, k, ex, ey, eth, frame)


class StepDoneEncoder:
    """mixed_coord_msgs/StepDone (empty frame id) of one node: ``encode(t_ns, k)``."""

    def __init__(self, node_id: int, node_name: str):
        self.frame, self.name, self.node_id = _string_field(""), _string_field(node_name), node_id
        self.s = cdr_struct(["i", "I", ("str", 1), "I", ("str", self.name[0]), "Q"])

    def encode(self, t_ns: int, k: int) -> bytes:
        return CDR_LE + self.s.pack(*_sec_nsec(t_ns), *self.frame, self.node_id, *self.name, k)


class FormationMetricsEncoder:
    """mixed_coord_msgs/FormationMetrics with a fixed frame id and pair list:
    ``encode(t_ns, k, p_form, pair_distance_errors, lyapunov_v, coupling_power, samples)``."""

    def __init__(self, frame_id: str, pair_i, pair_j):
        self.frame = _string_field(frame_id)
        self.pair_i, self.pair_j = [int(a) for a in pair_i], [int(b) for b in pair_j]
        n = len(self.pair_i)
        self.n = n
        self.s = cdr_struct(
            [
                "i",
                "I",
                ("str", self.frame[0]),
                "Q",
                "d",
                "I",
                *["I"] * n,
                "I",
                *["I"] * n,
                "I",
                *["d"] * n,
                "d",
                "d",
                "I",
            ]
        )
        self.pairs = (n, *self.pair_i, n, *self.pair_j, n)

    def encode(self, t_ns, k, p_form, deltas, lyapunov_v, coupling_power, samples) -> bytes:
        return CDR_LE + self.s.pack(
            *_sec_nsec(t_ns), *self.frame, k, p_form, *self.pairs, *deltas, lyapunov_v, coupling_power, samples
        )


_CLOCK = struct.Struct("<iI")


def clock_cdr(t_ns: int) -> bytes:
    """rosgraph_msgs/Clock at t_ns."""
    return CDR_LE + _CLOCK.pack(*_sec_nsec(t_ns))


# A TrackingError as read back: the fields the relay forwards and the receivers check.
#: (stamp_ns, frame_id, robot_id, sequence, sample_index, e_x, e_y, e_theta, frame)
TE_FIELDS = ("stamp_ns", "frame_id", "robot_id", "sequence", "sample_index", "e_x", "e_y", "e_theta", "frame")


def _read_string(raw, off: int, e: str) -> tuple[str, int]:
    off = _align(off, 4)
    (n,) = struct.unpack_from(e + "I", raw, off)
    if n < 1 or off + 4 + n > len(raw):
        raise ValueError("bad CDR string")
    return bytes(raw[off + 4 : off + 3 + n]).decode("utf-8"), off + 4 + n


def _read_te(raw, off: int, e: str) -> tuple[tuple, int]:
    off = _align(off, 4)
    sec, nsec = struct.unpack_from(e + "iI", raw, off)
    frame_id, off = _read_string(raw, off + 8, e)
    off = _align(off, 4)
    (robot,) = struct.unpack_from(e + "I", raw, off)
    off = _align(off + 4, 8)
    seq, k, ex, ey, eth = struct.unpack_from(e + "QQ3d", raw, off)
    off += 40
    (frame,) = struct.unpack_from(e + "B", raw, off)
    return (sec * 1_000_000_000 + nsec, frame_id, robot, seq, k, ex, ey, eth, frame), off + 1


def tracking_error(raw) -> tuple:
    """Every field of a mixed_coord_msgs/TrackingError, in the order of :data:`TE_FIELDS`."""
    return _read_te(raw, _HDR, _fmt(raw))[0]


def neighbour_errors(raw) -> tuple[int, int, int, list]:
    """(stamp_ns, receiver, sample_index, [TrackingError fields, ...]) of a mixed_coord_msgs/NeighbourErrors."""
    e = _fmt(raw)
    sec, nsec = struct.unpack_from(e + "iI", raw, _HDR)
    off = _skip_string(raw, _HDR + 8, e)
    off = _align(off, 4)
    (receiver,) = struct.unpack_from(e + "I", raw, off)
    off = _align(off + 4, 8)
    (k,) = struct.unpack_from(e + "Q", raw, off)
    (n,) = struct.unpack_from(e + "I", raw, off + 8)
    off += 12
    if n > (len(raw) - off) // 24:
        raise ValueError("bad NeighbourErrors length")
    entries = []
    for _ in range(n):
        te, off = _read_te(raw, off, e)
        entries.append(te)
    return sec * 1_000_000_000 + nsec, receiver, k, entries


class _Buffer:
    """Growing little-endian CDR body with alignment counted from the end of the encapsulation header."""

    __slots__ = ("b",)

    def __init__(self):
        self.b = bytearray(CDR_LE)

    def put(self, fmt: str, align: int, *values) -> None:
        pad = -(len(self.b) - _HDR) % align
        if pad:
            self.b += bytes(pad)
        self.b += struct.pack("<" + fmt, *values)

    def string(self, text: str) -> None:
        n, b = _string_field(text)
        self.put("I", 4, n)
        self.b += b


_TE_ENTRY_TOKENS = ("i", "I", None, *_TE_TAIL)
_entry_structs: dict = {}


def _entry_struct(n: int, phase: int) -> struct.Struct:
    """Struct of one NeighbourErrors entry (a TrackingError) with an n-byte frame id, starting at a body
    offset that is ``phase`` (0 or 4) modulo 8."""
    s = _entry_structs.get((n, phase))
    if s is None:
        tokens = [("str", n) if t is None else t for t in _TE_ENTRY_TOKENS]
        s = _entry_structs[(n, phase)] = cdr_struct(tokens, start=phase)
    return s


class Entry:
    """A TrackingError (field tuple, :data:`TE_FIELDS` order) to forward in NeighbourErrors, with its CDR
    for both alignments an entry can start at, encoded once however many receivers it goes to."""

    __slots__ = ("fields", "_cdr")

    def __init__(self, fields):
        self.fields = fields
        self._cdr = [None, None]

    def cdr(self, phase: int) -> bytes:
        """The entry's bytes when it starts at a body offset ``phase`` (0 or 4) modulo 8."""
        b = self._cdr[phase >> 2]
        if b is None:
            stamp, frame_id, robot, seq, ks, ex, ey, eth, frame = self.fields
            n, fb = _string_field(frame_id)
            b = self._cdr[phase >> 2] = _entry_struct(n, phase).pack(
                *_sec_nsec(stamp), n, fb, robot, seq, ks, ex, ey, eth, frame
            )
        return b


_NE_HEAD = cdr_struct(["i", "I", ("str", 1), "I", "Q", "I"])


def neighbour_errors_entries_cdr(t_ns: int, receiver: int, k: int, entries) -> bytes:
    """:func:`neighbour_errors_cdr` of :class:`Entry` objects (each entry encoded once and reused):
    the same bytes."""
    parts = [CDR_LE, _NE_HEAD.pack(*_sec_nsec(t_ns), 1, b"\x00", receiver, k, len(entries))]
    off = _NE_HEAD.size
    for entry in entries:
        pad = -off % 4
        if pad:
            parts.append(bytes(pad))
            off += pad
        b = entry.cdr(off % 8)
        parts.append(b)
        off += len(b)
    return b"".join(parts)


def neighbour_errors_cdr(t_ns: int, receiver: int, k: int, entries) -> bytes:
    """mixed_coord_msgs/NeighbourErrors (empty frame id) carrying ``entries`` (TrackingError field tuples,
    :data:`TE_FIELDS` order) unchanged."""
    w = _Buffer()
    w.put("iI", 4, *_sec_nsec(t_ns))
    w.string("")
    w.put("I", 4, receiver)
    w.put("QI", 8, k, len(entries))
    for stamp, frame_id, robot, seq, ks, ex, ey, eth, frame in entries:
        w.put("iI", 4, *_sec_nsec(stamp))
        w.string(frame_id)
        w.put("I", 4, robot)
        w.put("QQdddB", 8, seq, ks, ex, ey, eth, frame)
    return bytes(w.b)
