"""A transform tree over time, as tf2's buffer keeps it, for a controller's pose lookups (no ROS).

:class:`TFBuffer` takes transforms as plain tuples (the node turns tf2_msgs/TFMessage into them)::

    (parent, child, stamp_ns, (tx, ty, tz), (qx, qy, qz, qw))

the pose of ``child`` in ``parent`` (translation in m, rotation a unit quaternion) at ``stamp_ns``.

- Dynamic transforms (``/tf``) are kept per edge parent -> child for ``buffer_s`` seconds behind the
  newest stamp of that edge (tf2's cache time, 10 s by default), and at most ``max_per_edge`` of them
  (the oldest go first), so memory is bounded whatever arrives.
- Static transforms (``/tf_static``) hold at every time and are kept for ever; a new static transform of
  a frame replaces the old one.

:meth:`TFBuffer.lookup` ``(target, source, at_ns)`` gives the pose of ``source`` in ``target``: it walks
from both frames up to their common ancestor and composes the edges on the way,
T_target_source = T_ancestor_target⁻¹ · T_ancestor_source (e.g. ``map -> odom`` from a localiser or
static, then ``odom -> base_link`` from the driver). The time of the chain, t*, is

    t* = min(at_ns, newest stamp of every dynamic edge of the chain)

the newest time not later than ``at_ns`` at which every edge is known (a chain of static edges only:
t* = at_ns). Each dynamic edge is interpolated at t* between its two stamps around it, linearly in
translation and by slerp in rotation, as tf2's lookupTransform does (exact at a stamp). So where
``at_ns`` is later than an edge's newest stamp the lookup does not extrapolate: it returns the chain at
the newest common time, and ``at_ns - t*`` is the pose's age. (tf2 itself refuses a time later than the
newest common one; asked for time 0 it gives the newest common time.) The planar pose is x, y and the
yaw of the composed transform (its rotation about z; z, roll and pitch are dropped).

Refused transforms (:meth:`TFBuffer.set_transform` returns the reason, counted in ``refused``):

- ``frame``: an empty frame id, or a frame its own parent;
- ``non-finite``: a NaN or infinite translation, rotation or stamp;
- ``quaternion``: not a unit quaternion (|q|² more than 0.01 from 1, tf2's tolerance; accepted ones are
  normalised);
- ``conflict``: a second parent for a frame, or a dynamic transform of a static frame (or the reverse):
  a frame has one parent (tf2 would let the last broadcaster win, and the tree would flip between them);
- ``repeated``: the stamp an edge already holds (tf2's TF_REPEATED_DATA);
- ``old``: older than ``buffer_s`` behind the edge's newest stamp (tf2's TF_OLD_DATA);
- ``full``: a new frame beyond ``max_frames``.

Failed lookups raise :class:`TransformError` with one of :data:`LOOKUP_FAILURES` as its ``reason``:
an unknown frame, frames in disconnected trees, a cycle of parents, no transform of an edge at or before
``at_ns`` (``no-data``), or edges whose kept times do not overlap (``no-common-time``).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from typing import NamedTuple

REFUSALS = ("frame", "non-finite", "quaternion", "conflict", "repeated", "old", "full")
LOOKUP_FAILURES = ("unknown-frame", "disconnected", "cycle", "no-data", "no-common-time")
#: tf2's QUATERNION_NORMALIZATION_TOLERANCE on |q|² - 1
QUATERNION_TOLERANCE = 1e-2
#: tf2's default cache time (s)
BUFFER_S = 10.0
MAX_PER_EDGE = 10_000
MAX_FRAMES = 10_000

_IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


class TransformError(LookupError):
    """A lookup that has no answer; ``reason`` is one of :data:`LOOKUP_FAILURES`."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class Lookup(NamedTuple):
    """The answer of :meth:`TFBuffer.lookup`: the pose of the source frame in the target frame.

    ``stamp_ns``: t*, the chain's time (``at_ns`` for a chain of static edges only, ``static`` True);
    ``translation`` (3,) m and ``rotation`` (x, y, z, w) of the composed transform; ``x``, ``y`` (m) and
    ``yaw`` (rad, in (-π, π]) its planar pose.
    """

    stamp_ns: int
    translation: tuple
    rotation: tuple
    x: float
    y: float
    yaw: float
    static: bool


# --- quaternion algebra on tuples (x, y, z, w) ------------------------------------------------------------------


def quat_mul(a, b) -> tuple:
    """Hamilton product a ⊗ b: the rotation b, then a."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def rotate(q, v) -> tuple:
    """R(q) v for a unit quaternion q and a vector v (3,)."""
    x, y, z, w = q
    vx, vy, vz = v
    # v + 2 w (u × v) + 2 u × (u × v), u = (x, y, z)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    return (
        vx + 2.0 * (w * cx + y * cz - z * cy),
        vy + 2.0 * (w * cy + z * cx - x * cz),
        vz + 2.0 * (w * cz + x * cy - y * cx),
    )


def compose(a, b) -> tuple:
    """T_a · T_b of transforms (translation, rotation): b's frame expressed through a's."""
    (ta, qa), (tb, qb) = a, b
    r = rotate(qa, tb)
    return ((ta[0] + r[0], ta[1] + r[1], ta[2] + r[2]), quat_mul(qa, qb))


def invert(a) -> tuple:
    """T⁻¹ of a transform (translation, unit rotation)."""
    t, (x, y, z, w) = a
    qi = (-x, -y, -z, w)
    r = rotate(qi, t)
    return ((-r[0], -r[1], -r[2]), qi)


def slerp(q0, q1, r: float) -> tuple:
    """Spherical linear interpolation of unit quaternions, the shorter way round, at r in [0, 1]."""
    if q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3] < 0.0:
        q1 = tuple(-c for c in q1)
    # the angle between them, from the chord and its complement (accurate for small and large angles alike)
    th = 2.0 * math.atan2(math.dist(q0, q1), math.sqrt(sum((a + b) ** 2 for a, b in zip(q0, q1))))
    if th < 1e-9:
        q = tuple(a + r * (b - a) for a, b in zip(q0, q1))
    else:
        s = math.sin(th)
        a, b = math.sin((1.0 - r) * th) / s, math.sin(r * th) / s
        q = tuple(a * c0 + b * c1 for c0, c1 in zip(q0, q1))
    n = math.sqrt(sum(c * c for c in q))
    return tuple(c / n for c in q)


def yaw_of(q) -> float:
    """Rotation about z (rad) of a quaternion (x, y, z, w): the heading of a planar pose."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _strip(frame: str) -> str:
    return frame[1:] if frame.startswith("/") else frame  # tf2 frame ids have no leading slash


class TFBuffer:
    """Dynamic and static transforms, looked up through the tree (see the module).

    Parameters
    ----------
    buffer_s : float
        How long (s) behind an edge's newest stamp its dynamic transforms are kept; > 0.
    max_per_edge : int
        At most this many dynamic transforms of one edge (the oldest are dropped).
    max_frames : int
        At most this many frames with a parent; transforms of further frames are refused (``full``).
    """

    def __init__(self, buffer_s: float = BUFFER_S, max_per_edge: int = MAX_PER_EDGE, max_frames: int = MAX_FRAMES):
        if not (isinstance(buffer_s, (int, float)) and math.isfinite(buffer_s) and buffer_s > 0):
            raise ValueError(f"buffer_s must be a finite number of seconds > 0, got {buffer_s!r}")
        if not (max_per_edge >= 2 and max_frames >= 1):
            raise ValueError("max_per_edge must be >= 2 and max_frames >= 1")
        self.window_ns = int(round(buffer_s * 1e9))
        self.max_per_edge, self.max_frames = int(max_per_edge), int(max_frames)
        self._parent: dict = {}  # child -> (parent, static)
        self._static: dict = {}  # child -> (translation, rotation)
        self._stamps: dict = {}  # child -> sorted stamps (ns) of its dynamic transforms
        self._values: dict = {}  # child -> (translation, rotation) per stamp
        self._parents: set = set()  # frames that are some frame's parent (roots among them)
        self.refused = dict.fromkeys(REFUSALS, 0)

    # --- in --------------------------------------------------------------------------------------------------

    def set_transform(self, transform, static: bool = False) -> str | None:
        """Add one transform (parent, child, stamp_ns, translation (3,), rotation (x, y, z, w)).

        Returns None if it was taken, else the reason it was refused (one of :data:`REFUSALS`, counted in
        ``refused``). ``static``: from /tf_static (valid at every time, kept for ever).
        """
        reason = self._add(transform, static)
        if reason is not None:
            self.refused[reason] += 1
        return reason

    def _add(self, transform, static: bool) -> str | None:
        try:
            parent, child, stamp_ns, t, q = transform
            parent, child = _strip(str(parent)), _strip(str(child))
            t = tuple(float(v) for v in t)
            q = tuple(float(v) for v in q)
        except (TypeError, ValueError):
            return "frame"
        if len(t) != 3 or len(q) != 4:
            return "frame"
        if not parent or not child or parent == child:
            return "frame"
        if not all(math.isfinite(v) for v in (*t, *q)) or not (static or _finite_stamp(stamp_ns)):
            return "non-finite"
        n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
        if abs(n2 - 1.0) > QUATERNION_TOLERANCE:
            return "quaternion"
        n = math.sqrt(n2)
        value = (t, (q[0] / n, q[1] / n, q[2] / n, q[3] / n))
        known = self._parent.get(child)
        if known is None:
            if len(self._parent) >= self.max_frames:
                return "full"
        elif known[1] != static or (not static and known[0] != parent):
            return "conflict"
        if static:
            self._parent[child] = (parent, True)
            self._static[child] = value
            self._parents.add(parent)
            return None
        stamps = self._stamps.get(child)
        s = int(stamp_ns)
        if stamps is None:
            self._parent[child] = (parent, False)
            self._parents.add(parent)
            self._stamps[child], self._values[child] = [s], [value]
            return None
        newest = stamps[-1]
        if s < newest - self.window_ns:
            return "old"
        i = bisect_left(stamps, s)
        if i < len(stamps) and stamps[i] == s:
            return "repeated"
        values = self._values[child]
        stamps.insert(i, s)
        values.insert(i, value)
        # drop what fell out of the window behind the newest stamp, and beyond max_per_edge the oldest
        cut = max(bisect_left(stamps, stamps[-1] - self.window_ns), len(stamps) - self.max_per_edge)
        if cut > 0:
            del stamps[:cut], values[:cut]
        return None

    # --- out -------------------------------------------------------------------------------------------------

    def frames(self) -> set:
        """Every frame the buffer knows (children and parents)."""
        return set(self._parent) | self._parents

    def span_ns(self, child: str):
        """(oldest, newest) stamp of the dynamic transforms of ``child`` (None: static or unknown)."""
        stamps = self._stamps.get(_strip(child))
        return (stamps[0], stamps[-1]) if stamps else None

    def ancestors(self, frame: str) -> list:
        """[frame, its parent, ..., the root]; TransformError on a cycle."""
        frame = _strip(frame)
        chain, seen = [frame], {frame}
        parent = self._parent
        while frame in parent:
            frame = parent[frame][0]
            if frame in seen:
                raise TransformError("cycle", f"the parents of {chain[0]} form a cycle: {' -> '.join(chain)}")
            seen.add(frame)
            chain.append(frame)
        return chain

    def _edge_at(self, child: str, t_ns: int) -> tuple:
        if self._parent[child][1]:
            return self._static[child]
        stamps, values = self._stamps[child], self._values[child]
        i = bisect_right(stamps, t_ns) - 1  # stamps[i] <= t_ns (the caller made sure there is one)
        if stamps[i] == t_ns or i == len(stamps) - 1:
            return values[i]
        (t0, q0), (t1, q1) = values[i], values[i + 1]
        r = (t_ns - stamps[i]) / (stamps[i + 1] - stamps[i])
        return (tuple(a + r * (b - a) for a, b in zip(t0, t1)), slerp(q0, q1, r))

    def lookup(self, target: str, source: str, at_ns: int) -> Lookup:
        """The pose of ``source`` in ``target`` at the newest time not later than ``at_ns`` (the module)."""
        target, source, at_ns = _strip(target), _strip(source), int(at_ns)
        known = self._parent.keys() | self._parents
        for f in (target, source):
            if f not in known:
                raise TransformError("unknown-frame", f"frame {f!r} is unknown (no transform names it)")
        up_s, up_t = self.ancestors(source), self.ancestors(target)
        on_t = set(up_t)
        common = next((f for f in up_s if f in on_t), None)
        if common is None:
            raise TransformError(
                "disconnected", f"{source!r} (root {up_s[-1]!r}) and {target!r} (root {up_t[-1]!r}) are in two trees"
            )
        edges_s = up_s[: up_s.index(common)]  # the children on the way up from source to the ancestor
        edges_t = up_t[: up_t.index(common)]
        dynamic = [c for c in (*edges_s, *edges_t) if not self._parent[c][1]]
        t = at_ns
        for c in dynamic:
            t = min(t, self._stamps[c][-1])
        for c in dynamic:
            oldest = self._stamps[c][0]
            if oldest > t:
                edge = f"{self._parent[c][0]} -> {c}"
                if t == at_ns:
                    raise TransformError("no-data", f"no transform {edge} at or before {at_ns} ns (oldest {oldest})")
                raise TransformError(
                    "no-common-time",
                    f"the chain's edges hold no common time up to {at_ns} ns: {edge} starts at "
                    f"{oldest}, another edge ends at {t}",
                )
        a_s = a_t = _IDENTITY
        for c in reversed(edges_s):  # from the ancestor down to source
            a_s = compose(a_s, self._edge_at(c, t))
        for c in reversed(edges_t):
            a_t = compose(a_t, self._edge_at(c, t))
        tr, rot = compose(invert(a_t), a_s)
        return Lookup(t, tr, rot, tr[0], tr[1], yaw_of(rot), not dynamic)


def _finite_stamp(stamp_ns) -> bool:
    """A stamp in ns: an int, or a float holding a whole number (ns since the epoch exceed a float's 53 bits,
    so ints are taken as they are)."""
    if isinstance(stamp_ns, int) and not isinstance(stamp_ns, bool):
        return True
    return isinstance(stamp_ns, float) and math.isfinite(stamp_ns) and stamp_ns.is_integer()
