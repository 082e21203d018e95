"""The robots' sample records (mixed_coord_msgs/SampleRecord) as CDR bytes, both ways (no rclpy).

One message per robot and sample carries to the supervisor what it records of that robot besides the
tracking error (which it takes from its topic, to tell a silent robot from a silent relay): the pose,
reference, twist and coupling of the sample and every NeighbourErrors the robot received since its
previous record. :class:`RecordEncoder` writes one (robot side), :func:`read_record` reads one and
:class:`RecordParts` turns it into the bag messages it stands for (supervisor side). The layouts are cached
by what makes them differ (string lengths), as :mod:`mixed_coord.nodes.cdr` does for the other messages.

CDR aligns to the start of the body, so a NeighbourErrors nested at a body offset that is 0 modulo 8 has
exactly the bytes of the message on its own (after its encapsulation header); at 4 modulo 8 the padding
before its 8-byte fields differs. Both ends use that: the robot copies the bytes it received where the
offset allows and re-lays them out otherwise, and so does the supervisor for the bag.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from .cdr import (
    _HDR,
    _TE_TAIL,
    CDR_LE,
    Entry,
    OdomEncoder,
    PoseEncoder,
    TwistStampedEncoder,
    Vector3StampedEncoder,
    _align,
    _fmt,
    _read_string,
    _read_te,
    _sec_nsec,
    _string_field,
    cdr_struct,
)

_NE_HEADS: dict = {}
_NE_LAYOUTS: dict = {}
_LAYOUTS_MAX = 4096
_U32 = struct.Struct("<I")


def _ne_head(n: int, phase: int) -> struct.Struct:
    """Struct of a NeighbourErrors up to its entry count, with an n-byte frame id, at body phase 0 or 4."""
    s = _NE_HEADS.get((n, phase))
    if s is None:
        s = _NE_HEADS[(n, phase)] = cdr_struct(["i", "I", ("str", n), "I", "Q", "I"], start=phase)
    return s


def _ne_struct(key) -> struct.Struct:
    """Struct of a whole NeighbourErrors of layout ``key`` = (phase, frame id bytes, entries' frame id bytes)."""
    s = _NE_LAYOUTS.get(key)
    if s is None:
        phase, nf, lens = key
        tokens = ["i", "I", ("str", nf), "I", "Q", "I"]
        for n in lens:
            tokens += ["i", "I", ("str", n), *_TE_TAIL]
        if len(_NE_LAYOUTS) > _LAYOUTS_MAX:
            _NE_LAYOUTS.clear()
        s = _NE_LAYOUTS[key] = cdr_struct(tokens, start=phase)
    return s


def _ne_layout(raw, off: int) -> tuple:
    """(layout key, end offset) of the little-endian NeighbourErrors at absolute offset ``off`` (4-aligned):
    the string lengths, walked without decoding anything."""
    unpack = _U32.unpack_from
    (nf,) = unpack(raw, off + 8)
    p = off + 12 + nf
    p += -(p - _HDR) % 4 + 4  # receiver
    p += -(p - _HDR) % 8  # sample_index
    (n,) = unpack(raw, p + 8)
    p += 12
    if nf < 1 or n > (len(raw) - p) // 24:
        raise ValueError("bad NeighbourErrors")
    lens = []
    for _ in range(n):
        p += -(p - _HDR) % 4
        (ns,) = unpack(raw, p + 8)
        if ns < 1:
            raise ValueError("bad CDR string")
        lens.append(ns)
        p += 12 + ns
        p += -(p - _HDR) % 4 + 4  # robot_id
        p += -(p - _HDR) % 8 + 41  # sequence, sample_index, e_x, e_y, e_theta, frame
    if p > len(raw):
        raise ValueError("NeighbourErrors cut off")
    return ((off - _HDR) % 8, nf, tuple(lens)), p


def _ne_fields(v) -> tuple:
    """(stamp_ns, frame_id, receiver, sample_index, entries) from the values of a NeighbourErrors struct."""
    entries = []
    for j in range(7, 7 + 11 * v[6], 11):
        entries.append(
            (
                v[j] * 1_000_000_000 + v[j + 1],
                v[j + 3][:-1].decode("utf-8"),
                v[j + 4],
                v[j + 5],
                v[j + 6],
                v[j + 7],
                v[j + 8],
                v[j + 9],
                v[j + 10],
            )
        )
    return (v[0] * 1_000_000_000 + v[1], v[3][:-1].decode("utf-8"), v[4], v[5], entries)


def read_neighbour_errors(raw, off: int = _HDR, e: str = "<") -> tuple[tuple, int]:
    """((stamp_ns, frame_id, receiver, sample_index, [TrackingError fields, ...]), end offset) of a
    NeighbourErrors starting at ``off`` (absolute, after 4-alignment), e.g. nested in a record."""
    off = _align(off, 4)
    if e == "<":
        key, end = _ne_layout(raw, off)
        return _ne_fields(_ne_struct(key).unpack_from(raw, off)), end
    sec, nsec = struct.unpack_from(e + "iI", raw, off)
    frame_id, off = _read_string(raw, off + 8, e)
    off = _align(off, 4)
    (receiver,) = struct.unpack_from(e + "I", raw, off)
    off = _align(off + 4, 8)
    k, n = struct.unpack_from(e + "QI", raw, off)
    off += 12
    if n > (len(raw) - off) // 24:
        raise ValueError("bad NeighbourErrors length")
    entries = []
    for _ in range(n):
        te, off = _read_te(raw, off, e)
        entries.append(te)
    return (sec * 1_000_000_000 + nsec, frame_id, receiver, k, entries), off


def neighbour_errors_body(fields, phase: int = 0) -> bytes:
    """CDR body (no encapsulation header) of a NeighbourErrors ``(stamp_ns, frame_id, receiver,
    sample_index, entries)`` that starts at a body offset ``phase`` (0 or 4) modulo 8;
    ``CDR_LE + neighbour_errors_body(fields)`` is the message on its own."""
    stamp, frame_id, receiver, k, entries = fields
    n, fb = _string_field(frame_id)
    head = _ne_head(n, phase)
    parts = [head.pack(*_sec_nsec(stamp), n, fb, receiver, k, len(entries))]
    off = phase + head.size
    for te in entries:
        pad = -off % 4
        if pad:
            parts.append(bytes(pad))
            off += pad
        b = Entry(te).cdr(off % 8)
        parts.append(b)
        off += len(b)
    return b"".join(parts)


class Delivery:
    """A NeighbourErrors as received, with its fields (:func:`read_neighbour_errors`), to be copied into a
    record: its own bytes where the record's alignment equals the message's, else re-laid out."""

    __slots__ = ("raw", "fields", "end", "key", "values")

    def __init__(self, raw, fields, end: int, key=None, values=None):
        self.raw, self.fields, self.end, self.key, self.values = raw, fields, end, key, values

    @classmethod
    def parse(cls, raw) -> Delivery:
        e = _fmt(raw)
        if e != "<":
            fields, end = read_neighbour_errors(raw, _HDR, e)
            return cls(None, fields, end)
        key, end = _ne_layout(raw, _HDR)
        values = _ne_struct(key).unpack_from(raw, _HDR)
        return cls(raw, _ne_fields(values), end, key, values)

    def body(self, phase: int) -> bytes:
        """The CDR of the message nested at a body offset ``phase`` (0 or 4) modulo 8."""
        if self.key is None:
            return neighbour_errors_body(self.fields, phase)
        if phase == self.key[0]:
            return bytes(self.raw[_HDR : self.end])
        return _ne_struct((phase,) + self.key[1:]).pack(*self.values)


_REC_HEADS: dict = {}
_STRINGS: dict = {}


def _record_head(n1: int, n2: int, n3: int) -> struct.Struct:
    """Struct of a SampleRecord up to its count of deliveries, with frame ids of n1, n2, n3 bytes (with NUL)."""
    s = _REC_HEADS.get((n1, n2, n3))
    if s is None:
        if len(_REC_HEADS) > _LAYOUTS_MAX:
            _REC_HEADS.clear()
        s = _REC_HEADS[(n1, n2, n3)] = cdr_struct(
            ["i", "I", ("str", n1), "I", "Q", ("str", n2), ("str", n3)] + ["d"] * 6 + ["B"] + ["d"] * 5 + ["I"]
        )
    return s


def _text(b: bytes) -> str:
    """A CDR string's bytes (with the NUL) as text; the few frame ids of a graph are decoded once."""
    t = _STRINGS.get(b)
    if t is None:
        if len(_STRINGS) > _LAYOUTS_MAX:
            _STRINGS.clear()
        t = _STRINGS[b] = b[:-1].decode("utf-8")
    return t


class RecordEncoder:
    """mixed_coord_msgs/SampleRecord of one robot, with fixed frame ids:
    ``encode(t_ns, robot, k, pose, reference, commanded, twist, coupling, received)`` -> CDR bytes, with
    ``received`` a sequence of :class:`Delivery`."""

    def __init__(self, frame_id: str, child_frame_id: str, coupling_frame_id: str):
        self.frame_ids = (frame_id, child_frame_id, coupling_frame_id)
        f1, f2, f3 = (_string_field(f) for f in self.frame_ids)
        self.f1, self.f23 = f1, f2 + f3
        self.s = _record_head(f1[0], f2[0], f3[0])

    def encode(self, t_ns, robot, k, pose, reference, commanded, twist, coupling, received=()) -> bytes:
        head = self.s.pack(
            *_sec_nsec(t_ns),
            *self.f1,
            robot,
            k,
            *self.f23,
            *pose,
            *reference,
            commanded,
            *twist,
            *coupling,
            len(received),
        )
        if not received:
            return CDR_LE + head
        parts = [CDR_LE, head]
        off = self.s.size
        for d in received:
            pad = -off % 4
            if pad:
                parts.append(bytes(pad))
                off += pad
            b = d.body(off % 8)
            parts.append(b)
            off += len(b)
        return b"".join(parts)


class Record(NamedTuple):
    """A SampleRecord as the supervisor reads it; ``received``: (fields, the NeighbourErrors' own CDR bytes)."""

    robot_id: int
    sample_index: int
    stamp_ns: int
    frame_id: str
    child_frame_id: str
    coupling_frame_id: str
    pose: tuple
    reference: tuple
    commanded: bool
    twist: tuple
    coupling: tuple
    received: list


def read_record(raw) -> Record:
    """Every field of a mixed_coord_msgs/SampleRecord (little endian, as the robots write it)."""
    if bytes(raw[:2]) != CDR_LE[:2]:
        raise ValueError("a sample record is little-endian plain CDR")
    unpack = _U32.unpack_from
    (n1,) = unpack(raw, _HDR + 8)
    p = _HDR + 12 + n1
    p += -(p - _HDR) % 4 + 4  # robot_id
    p += -(p - _HDR) % 8 + 8  # sample_index
    (n2,) = unpack(raw, p)
    p += 4 + n2
    p += -(p - _HDR) % 4
    (n3,) = unpack(raw, p)
    if n1 < 1 or n2 < 1 or n3 < 1:
        raise ValueError("bad CDR string")
    head = _record_head(n1, n2, n3)
    v = head.unpack_from(raw, _HDR)
    off = _HDR + head.size
    n = v[-1]
    if n > (len(raw) - off) // 32:  # the smallest NeighbourErrors
        raise ValueError("bad SampleRecord length")
    received = []
    for _ in range(n):
        off = _align(off, 4)
        key, end = _ne_layout(raw, off)
        values = _ne_struct(key).unpack_from(raw, off)
        # the message on its own starts at body offset 0: the same bytes if nested at phase 0
        own = bytes(raw[off:end]) if key[0] == 0 else _ne_struct((0,) + key[1:]).pack(*values)
        received.append((_ne_fields(values), CDR_LE + own))
        off = end
    return Record(
        v[4],
        v[5],
        v[0] * 1_000_000_000 + v[1],
        _text(v[3]),
        _text(v[7]),
        _text(v[9]),
        v[10:13],
        v[13:16],
        bool(v[16]),
        v[17:20],
        v[20:22],
        received,
    )


class RecordParts:
    """The bag messages one robot's records stand for: reference and odom and, when commanded, cmd_vel and
    coupling, the CDR the robot publishes on those topics (encoders rebuilt when its frames change)."""

    def __init__(self):
        self.frames = None

    def encode(self, rec: Record) -> tuple:
        """(reference, odom, cmd_vel or None, coupling or None) of record ``rec``."""
        frames = (rec.frame_id, rec.child_frame_id, rec.coupling_frame_id)
        if frames != self.frames:
            self.frames = frames
            self.ref, self.odom = PoseEncoder(frames[0]), OdomEncoder(frames[0], frames[1])
            self.cmd, self.coupling = TwistStampedEncoder(frames[1]), Vector3StampedEncoder(frames[2])
        t = rec.stamp_ns
        x, y, th = rec.pose
        xr, yr, thr = rec.reference
        u, sv, w = rec.twist
        ref = self.ref.encode(t, xr, yr, math.sin(0.5 * thr), math.cos(0.5 * thr))
        odom = self.odom.encode(t, x, y, math.sin(0.5 * th), math.cos(0.5 * th), u, sv, w)
        if not rec.commanded:
            return ref, odom, None, None
        return ref, odom, self.cmd.encode(t, u, sv, w), self.coupling.encode(t, rec.coupling[0], rec.coupling[1], 0.0)
