"""CDR bytes of the fleet's view: tf2_msgs/TFMessage and visualization_msgs/MarkerArray (no rclpy).

The content is :mod:`mixed_coord.core.markers`' plain data (:class:`~mixed_coord.core.markers.Transform`,
:class:`~mixed_coord.core.markers.Marker`); this module only lays it out as CDR, as
:mod:`mixed_coord.nodes.cdr` does for the graph's other messages: one ``struct.pack`` per message
(transforms) or per marker, layouts cached by what makes them differ (frame ids; a marker's namespace,
point count, text length and alignment). The tests compare the bytes with ``serialize_message``.
"""

from __future__ import annotations

import math
from itertools import chain

from .cdr import CDR_LE, _sec_nsec, _string_field, cdr_struct

# --- tf2_msgs/TFMessage ------------------------------------------------------------------------------------------


class TFEncoder:
    """TFMessage of a fixed list of (parent, child) frame pairs: ``encode(t_ns, poses)`` with ``poses`` the
    (x, y, θ) of each pair (translation (x, y, 0), rotation θ about z), every transform stamped t_ns."""

    def __init__(self, pairs):
        self.pairs = tuple((str(p), str(c)) for p, c in pairs)
        self.frames = [(_string_field(p), _string_field(c)) for p, c in self.pairs]
        tokens = ["I"]
        for (np_, _), (nc, _) in self.frames:
            tokens += ["i", "I", ("str", np_), ("str", nc)] + ["d"] * 7
        self.s = cdr_struct(tokens)

    def encode(self, t_ns: int, poses) -> bytes:
        sec, nsec = _sec_nsec(t_ns)
        values = [len(self.pairs)]
        for (fp, fc), (x, y, th) in zip(self.frames, poses):
            half = 0.5 * th
            values += (sec, nsec, *fp, *fc, x, y, 0.0, 0.0, 0.0, math.sin(half), math.cos(half))
        return CDR_LE + self.s.pack(*values)


def tf_cdr(t_ns: int, transforms, cache: dict | None = None) -> bytes:
    """TFMessage of :class:`~mixed_coord.core.markers.Transform` values stamped t_ns; ``cache`` (a dict kept
    by the caller) holds one :class:`TFEncoder` per list of frame pairs."""
    pairs = tuple((t.parent, t.child) for t in transforms)
    enc = cache.get(pairs) if cache is not None else None
    if enc is None:
        enc = TFEncoder(pairs)
        if cache is not None:
            cache[pairs] = enc
    return enc.encode(t_ns, [(t.x, t.y, t.theta) for t in transforms])


# --- visualization_msgs/MarkerArray ---------------------------------------------------------------------------------

_EMPTY = _string_field("")
_CACHE_MAX = 512


def _marker_tokens(n_frame: int, n_ns: int, n_points: int, n_colors: int, n_text: int) -> list:
    """The field codes of a visualization_msgs/Marker (ROS 2 Jazzy) with these string lengths and points."""
    empty = ("str", 1)
    return (
        ["i", "I", ("str", n_frame), ("str", n_ns), "i", "i", "i"]  # header, ns, id, type, action
        + ["d"] * 7
        + ["d"] * 3
        + ["f"] * 4  # pose, scale, color
        + ["i", "I", "B"]  # lifetime, frame_locked
        + ["I"]
        + ["d"] * (3 * n_points)  # points
        + ["I"]
        + ["f"] * (4 * n_colors)  # colors
        + [empty]  # texture_resource
        + ["i", "I", empty, empty, "I"]  # texture (CompressedImage)
        + ["I"]  # uv_coordinates (none)
        + [("str", n_text), empty]  # text, mesh_resource
        + [empty, "I", "B"]
    )  # mesh_file, mesh_use_embedded_materials


#: the fields of a Marker after its text that never change here (mesh_resource, mesh_file, embedded materials)
_TAIL = (*_EMPTY, *_EMPTY, 0, 0)
#: between colors and text: texture_resource, texture (stamp, frame, format, data), uv_coordinates
_MIDDLE = (*_EMPTY, 0, 0, *_EMPTY, *_EMPTY, 0, 0)


class MarkerArrayEncoder:
    """MarkerArray of :class:`~mixed_coord.core.markers.Marker` values (action ADD, frame ``frame_id``),
    every marker stamped t_ns: ``encode(t_ns, markers)``. One ``struct.pack`` per array, its layout cached
    by the markers' namespaces, point and colour counts and text lengths."""

    def __init__(self, frame_id: str = "map"):
        self.frame = _string_field(frame_id)
        self._structs: dict = {}
        self._strings: dict = {}
        self._life: dict = {}

    def _string(self, text: str) -> tuple:
        b = self._strings.get(text)
        if b is None:
            if len(self._strings) > 4 * _CACHE_MAX:
                self._strings.clear()
            b = self._strings[text] = _string_field(text)
        return b

    def encode(self, t_ns: int, markers) -> bytes:
        sec, nsec = _sec_nsec(t_ns)
        frame = self.frame
        values = [len(markers)]
        shape = []
        for mk in markers:
            ns, text = self._string(mk.ns), self._string(mk.text)
            pts, cols = mk.points, mk.colors
            shape.append((ns[0], len(pts), len(cols), text[0]))
            half = 0.5 * mk.theta
            life = self._life.get(mk.lifetime_s)
            if life is None:
                life = self._life[mk.lifetime_s] = _sec_nsec(int(round(mk.lifetime_s * 1e9)))
            values += (
                sec,
                nsec,
                *frame,
                *ns,
                mk.id,
                mk.type,
                0,
                mk.x,
                mk.y,
                mk.z,
                0.0,
                0.0,
                math.sin(half),
                math.cos(half),
                *mk.scale,
                *mk.color,
                *life,
                0,
                len(pts),
            )
            values += chain.from_iterable(pts)
            values.append(len(cols))
            values += chain.from_iterable(cols)
            values += _MIDDLE
            values += text
            values += _TAIL
        key = tuple(shape)
        s = self._structs.get(key)
        if s is None:
            if len(self._structs) > _CACHE_MAX:
                self._structs.clear()
            tokens = ["I"]
            for n_ns, n_points, n_colors, n_text in shape:
                tokens += _marker_tokens(frame[0], n_ns, n_points, n_colors, n_text)
            s = self._structs[key] = cdr_struct(tokens)
        return CDR_LE + s.pack(*values)
