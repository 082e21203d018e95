"""What a viewer shows of a fleet at one sample: transforms and markers as plain data (no ROS).

One definition of the view, used by the supervisor (which turns it into
``tf2_msgs/TFMessage`` and ``visualization_msgs/MarkerArray`` CDR,
:mod:`mixed_coord.nodes.cdr`), by ``bag export`` (rosbags messages,
:mod:`mixed_coord.bag.convert`) and by the documentation figure
(:func:`mixed_coord.plotting.scene_figure`, drawn from decoded marker messages).

Transforms (:func:`transforms`), REP-105 names, ``prefix`` the fleet's frame
prefix (:func:`mixed_coord.core.topics.frame_prefix`):

- ``map -> <prefix>robot_<i>/base_link``: the robot's pose q_i(t_k);
- ``map -> <prefix>robot_<i>/reference``: its reference pose q_r,i(t_k);
- a robot whose pose comes in a frame of its own (a driver's odometry frame
  ``F``, controller_node): ``map -> F`` (identity: the controller takes F as
  the world) and, where no driver broadcasts it, ``F -> base_link``;
- a robot whose pose comes from /tf (controller_node, ``pose_source: tf``): on the live /tf only its
  reference (``pose_edges`` False): its localisation owns its base_link, and the graph must not
  broadcast it back to the controller that looks it up.

Markers (:func:`scene_markers`), all in ``map``, one array per visualised
sample, fixed ids so that each array replaces the previous one in place:

======================  ==========  =====================================================================
namespace (``ns``)      id          marker
======================  ==========  =====================================================================
``robots``              robot id    the glyph by model: ARROW (unicycle), CYLINDER disc (holonomic:
                                    omni3, mecanum), CUBE (car-like), at the pose, heading θ
``headings``            0           LINE_LIST: per robot a black line from its centre along its heading
``references``          robot id    ARROW at the reference pose, the robot's colour, translucent
``trails``              robot id    LINE_STRIP of its positions over the last :data:`TRAIL_S` seconds
``errors``              robot id    TEXT_VIEW_FACING above the robot: ``robot_<i>: |e| ... mm, e_theta ... deg``
``links``               0           LINE_LIST: per directed link j -> i (the topology's order) an arrow
                                    from j to i (shaft and two head strokes, 6 points, shifted to the
                                    right of its direction so both directions of a pair show), every
                                    point coloured by the link's state (:data:`LINK_STATES`)
======================  ==========  =====================================================================

so an array holds 4 m + 2 markers for m robots. Every marker has the same lifetime
(:func:`marker_lifetime_s`: a few visualisation periods), so the glyphs of a
robot that stops reporting, or of a graph that stops, vanish instead of
standing still.

Link states (:func:`link_state`), for the directed link j -> i at sample k,
with k_s the sample of the newest value of j that i holds (from the
deliveries it received up to k) and d the link's nominal delay in samples:

- ``fresh``: k_s = k (the value of this very sample);
- ``delayed``: 0 < k - k_s <= d + :data:`DELAYED_SLACK_SAMPLES`;
- ``stale``: older than that;
- ``lost``: nothing held yet, or the scenario's stale-data policy drops it
  (``drop-after-age``: k - k_s > max_age).
"""

from __future__ import annotations

import math
from typing import NamedTuple

# visualization_msgs/Marker types and actions
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, TEXT_VIEW_FACING = 0, 1, 2, 3, 4, 5, 9
ADD, DELETE, DELETEALL = 0, 2, 3

NS_ROBOTS, NS_HEADINGS, NS_REFERENCES, NS_TRAILS, NS_ERRORS, NS_LINKS = (
    "robots",
    "headings",
    "references",
    "trails",
    "errors",
    "links",
)
#: the namespaces of an array, in the order their markers come
NAMESPACES = (NS_ROBOTS, NS_HEADINGS, NS_REFERENCES, NS_TRAILS, NS_ERRORS, NS_LINKS)

LINK_STATES = ("fresh", "delayed", "stale", "lost")
FRESH, DELAYED, STALE, LOST = range(4)
#: samples beyond a link's nominal delay that still count as ``delayed`` (jitter, a late sample)
DELAYED_SLACK_SAMPLES = 1
#: RGBA of each link state
LINK_COLOURS = ((0.17, 0.63, 0.17, 0.9), (1.0, 0.73, 0.0, 0.9), (1.0, 0.40, 0.0, 0.9), (0.84, 0.15, 0.16, 0.9))

#: RGB of robot i (0-based, cycling): matplotlib's tab:blue, orange, green, red, purple, brown, pink, gray,
#: the colours plotting.COLORS names
ROBOT_RGB = (
    (0.122, 0.467, 0.706),
    (1.0, 0.498, 0.055),
    (0.173, 0.627, 0.173),
    (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741),
    (0.549, 0.337, 0.294),
    (0.890, 0.467, 0.761),
    (0.498, 0.498, 0.498),
)

#: trail length (s of the run's time) and the spacing of its points (s; at least the visualisation period)
TRAIL_S = 2.0
TRAIL_DT_S = 0.1
#: default visualisation rate (Hz of the run's time) of the markers (/tf comes with every sample)
VIZ_RATE_HZ = 10.0
#: a marker lives this many visualisation periods, and at least MIN_LIFETIME_S
LIFETIME_PERIODS = 3
MIN_LIFETIME_S = 0.5

# glyph geometry (m): readable at the paper's formation size (robots ~0.5 m apart), not the robots' size
_ARROW = (0.24, 0.10, 0.06)  # length, width, height
_DISC = (0.20, 0.20, 0.05)  # diameter, diameter, height
_BOX = (0.26, 0.14, 0.06)  # length, width, height
_HEADING_W = 0.015
_TRAIL_W = 0.012
_TEXT_H = 0.06
_TEXT_Z = 0.22
_LINK_W = 0.012  # line width
_LINK_HEAD = 0.05  # head stroke length
_LINK_HEAD_COS, _LINK_HEAD_SIN = math.cos(math.radians(25.0)), math.sin(math.radians(25.0))
_LINK_SHIFT = 0.025  # to the right of the link's direction
_LINK_CLEAR = 0.13  # kept clear of the glyphs at both ends
_LINK_Z = 0.02
_HEADING_Z = 0.07
_TRAIL_Z = 0.005


class Transform(NamedTuple):
    """One transform parent -> child of a planar pose: translation (x, y, 0), rotation θ about z."""

    parent: str
    child: str
    x: float
    y: float
    theta: float


class Marker(NamedTuple):
    """One visualization_msgs/Marker (action ADD, frame ``map``) as plain data.

    Pose (x, y, z) and heading θ about z; ``scale`` (3,) and ``color`` RGBA (4,) as the message's;
    ``points``: (x, y, z) triples (relative to the pose, which is the identity for line markers);
    ``colors``: RGBA per point (or none: ``color`` for all); ``lifetime_s``: 0 means for ever.
    """

    ns: str
    id: int
    type: int
    x: float
    y: float
    z: float
    theta: float
    scale: tuple
    color: tuple
    points: tuple = ()
    text: str = ""
    lifetime_s: float = 0.0
    colors: tuple = ()


def viz_every(ts_s: float, rate_hz: float) -> int:
    """Samples between two visualised samples at ``rate_hz`` (0 or less: none, returns 0)."""
    if not rate_hz > 0:
        return 0
    return max(1, int(round(1.0 / (rate_hz * ts_s))))


def viz_sample(k: int, every: int, last: int) -> bool:
    """Whether sample k is visualised: every ``every``-th sample and the last one (``every`` 0: none)."""
    return every > 0 and (k % every == 0 or k == last)


def marker_lifetime_s(ts_s: float, every: int) -> float:
    """The markers' lifetime: :data:`LIFETIME_PERIODS` visualisation periods, at least :data:`MIN_LIFETIME_S`."""
    return max(LIFETIME_PERIODS * every * ts_s, MIN_LIFETIME_S)


def trail_every(ts_s: float, every: int) -> int:
    """Visualised samples between two trail points: :data:`TRAIL_DT_S` apart (at least every one)."""
    return max(1, int(round(TRAIL_DT_S / (max(every, 1) * ts_s))))


def trail_length(ts_s: float, every: int) -> int:
    """Points of a trail: :data:`TRAIL_S` seconds of trail points (at least 2)."""
    return max(2, int(round(TRAIL_S / (trail_every(ts_s, every) * max(every, 1) * ts_s))) + 1)


def trail_point(x: float, y: float) -> tuple:
    """A trail point (x, y, z): trails lie just above the ground."""
    return (float(x), float(y), _TRAIL_Z)


# --- transforms ------------------------------------------------------------------------------------------------


def robot_frames(m: int, prefix: str = "") -> tuple[list, list]:
    """(body frames, reference frames) of m robots: ``<prefix>robot_<i>/base_link``, ``.../reference``."""
    from .topics import body_frame, reference_frame

    return ([body_frame(i + 1, prefix) for i in range(m)], [reference_frame(i + 1, prefix) for i in range(m)])


def transforms(
    q,
    q_ref,
    body_frames,
    reference_frames,
    pose_frames=None,
    driver_edges: bool = True,
    world: str = "map",
    pose_edges=None,
) -> list:
    """The transforms of one sample.

    Parameters
    ----------
    q, q_ref : sequence of (x, y, θ), length m
        Poses (in their ``pose_frames``) and reference poses (in ``world``).
    body_frames, reference_frames : sequence of str, length m
    pose_frames : sequence of str, optional
        The frame of each pose (default ``world``). A robot in another frame F (a driver's odometry) gives
        ``world -> F`` (identity) and, with ``driver_edges``, ``F -> body``.
    driver_edges : bool
        False where the drivers broadcast ``F -> body`` themselves (the live graph).
    pose_edges : sequence of bool, length m, optional
        False for a robot none of whose pose transforms are given (its pose comes from /tf: the
        localisation broadcasts them); default True for every robot.

    Returns
    -------
    list of Transform
        Per robot its pose transform(s), then every reference: 2 m transforms when every pose is in ``world``.
    """
    out = []
    for i, p in enumerate(q):
        if pose_edges is not None and not pose_edges[i]:
            continue
        f = world if pose_frames is None else pose_frames[i]
        if f == world:
            out.append(Transform(world, body_frames[i], float(p[0]), float(p[1]), float(p[2])))
            continue
        out.append(Transform(world, f, 0.0, 0.0, 0.0))
        if driver_edges:
            out.append(Transform(f, body_frames[i], float(p[0]), float(p[1]), float(p[2])))
    for i, p in enumerate(q_ref):
        out.append(Transform(world, reference_frames[i], float(p[0]), float(p[1]), float(p[2])))
    return out


# --- link states ---------------------------------------------------------------------------------------------------


def link_state(k: int, held: int, delay: int, stale_policy: str = "hold", max_age: int | None = None) -> int:
    """The state of one directed link at sample k (one of FRESH, DELAYED, STALE, LOST; see the module).

    ``held``: the sample of the newest value the receiver holds (< 0: none); ``delay``: the link's nominal
    delay in samples; ``stale_policy``/``max_age``: the scenario's (``drop-after-age`` drops values older
    than ``max_age`` samples).
    """
    if held < 0:
        return LOST
    age = k - held
    if stale_policy == "drop-after-age" and max_age is not None and age > max_age:
        return LOST
    if age <= 0:
        return FRESH
    return DELAYED if age <= delay + DELAYED_SLACK_SAMPLES else STALE


def link_states(k: int, held, delays, stale_policy: str = "hold", max_age: int | None = None) -> list:
    """:func:`link_state` of every link: ``held`` and ``delays`` (L,) in the topology's link order."""
    return [link_state(k, int(h), int(d), stale_policy, max_age) for h, d in zip(held, delays)]


# --- markers -------------------------------------------------------------------------------------------------------


def glyph(model) -> tuple[int, tuple]:
    """(marker type, scale) of a robot model's glyph: ARROW for a unicycle (and any other non-holonomic
    model but the car-like robot), CUBE for the car-like robot, CYLINDER disc for holonomic models."""
    if model.holonomic:
        return CYLINDER, _DISC
    return (CUBE, _BOX) if model.name == "carlike" else (ARROW, _ARROW)


def robot_colour(i: int, alpha: float = 1.0) -> tuple:
    r, g, b = ROBOT_RGB[i % len(ROBOT_RGB)]
    return (r, g, b, alpha)


def error_text(robot: int, e) -> str:
    """The text of robot ``robot``'s (1-based) tracking error e = (e_x, e_y, e_θ): |(e_x, e_y)| in mm and e_θ
    in degrees, fixed width (up to 99999.9 mm and ±999.9°: the texts of a run keep their length)."""
    if not all(math.isfinite(v) for v in e):
        return f"robot_{robot}: no error"
    return f"robot_{robot}: |e| {1e3 * math.hypot(e[0], e[1]):7.1f} mm, e_theta {math.degrees(e[2]):+6.1f} deg"


def _centred(kind: int, scale, x, y, th):
    """Pose (x, y, z) of a glyph centred on the robot (an ARROW starts at its pose: move it back by half)."""
    if kind == ARROW:
        half = 0.5 * scale[0]
        return x - half * math.cos(th), y - half * math.sin(th), 0.5 * scale[2]
    return x, y, 0.5 * scale[2]


def _link_points(a, b) -> tuple:
    """The 6 points (3 segments: shaft, two head strokes) of a link arrow from a to b, kept clear of both
    glyphs and shifted to the right of its direction."""
    ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
    dx, dy = bx - ax, by - ay
    d = math.hypot(dx, dy)
    if d == 0.0:
        p = (ax, ay, _LINK_Z)
        return (p,) * 6
    ux, uy = dx / d, dy / d
    clear = min(_LINK_CLEAR, 0.25 * d)
    sx, sy = _LINK_SHIFT * uy, -_LINK_SHIFT * ux  # the right-hand normal
    s = (ax + clear * ux + sx, ay + clear * uy + sy, _LINK_Z)
    t = (bx - clear * ux + sx, by - clear * uy + sy, _LINK_Z)
    c, n, h = _LINK_HEAD_COS, _LINK_HEAD_SIN, _LINK_HEAD
    left = (t[0] - h * (c * ux - n * uy), t[1] - h * (n * ux + c * uy), _LINK_Z)
    right = (t[0] - h * (c * ux + n * uy), t[1] - h * (-n * ux + c * uy), _LINK_Z)
    return (s, t, t, left, t, right)


def scene_markers(models, q, q_ref, e, trails, links, states, lifetime_s: float = 0.0, ids=None) -> list:
    """The markers of one sample (see the module's table).

    Parameters
    ----------
    models : sequence of RobotModel, length m
        Only ``name`` and ``holonomic`` are used (the glyph).
    q, q_ref : (m, 3) poses and reference poses in ``map`` (x, y, θ).
    e : (m, 3) tracking errors (e_x, e_y, e_θ) (any frame: only |(e_x, e_y)| and e_θ are shown).
    trails : sequence of sequences of :func:`trail_point`, length m
        The recent positions of each robot, oldest first (the current one last).
    links : sequence of (receiver, sender), 0-based, length L
    states : sequence of int, length L
        :func:`link_state` of each link.
    lifetime_s : float
    ids : sequence of int, optional
        The robots' ids (1-based; default 1..m): a subset of a fleet keeps its ids and colours.

    Returns
    -------
    list of Marker
        4 m + 2 markers, in the order of :data:`NAMESPACES`.
    """
    m = len(models)
    ids = range(1, m + 1) if ids is None else ids
    glyphs, refs, paths, texts, heading_pts = [], [], [], [], []
    for i, rid in zip(range(m), ids):
        x, y, th = float(q[i][0]), float(q[i][1]), float(q[i][2])
        kind, scale = glyph(models[i])
        colour = robot_colour(rid - 1)
        gx, gy, gz = _centred(kind, scale, x, y, th)
        glyphs.append(Marker(NS_ROBOTS, rid, kind, gx, gy, gz, th, scale, colour, lifetime_s=lifetime_s))
        reach = 0.5 * scale[0]
        heading_pts += ((x, y, _HEADING_Z), (x + reach * math.cos(th), y + reach * math.sin(th), _HEADING_Z))
        xr, yr, thr = float(q_ref[i][0]), float(q_ref[i][1]), float(q_ref[i][2])
        rx, ry, rz = _centred(ARROW, _ARROW, xr, yr, thr)
        refs.append(
            Marker(
                NS_REFERENCES, rid, ARROW, rx, ry, rz, thr, _ARROW, robot_colour(rid - 1, 0.35), lifetime_s=lifetime_s
            )
        )
        pts = tuple(trails[i])
        if len(pts) < 2:  # a LINE_STRIP needs two points
            pts = (pts or (trail_point(x, y),)) * 2
        paths.append(
            Marker(
                NS_TRAILS,
                rid,
                LINE_STRIP,
                0.0,
                0.0,
                0.0,
                0.0,
                (_TRAIL_W, 0.0, 0.0),
                robot_colour(rid - 1, 0.7),
                pts,
                lifetime_s=lifetime_s,
            )
        )
        texts.append(
            Marker(
                NS_ERRORS,
                rid,
                TEXT_VIEW_FACING,
                x,
                y,
                _TEXT_Z,
                0.0,
                (0.0, 0.0, _TEXT_H),
                colour,
                text=error_text(rid, e[i]),
                lifetime_s=lifetime_s,
            )
        )
    headings = Marker(
        NS_HEADINGS,
        0,
        LINE_LIST,
        0.0,
        0.0,
        0.0,
        0.0,
        (_HEADING_W, 0.0, 0.0),
        (0.05, 0.05, 0.05, 1.0),
        tuple(heading_pts),
        lifetime_s=lifetime_s,
    )
    link_pts, link_cols = [], []
    for n, (r, s) in enumerate(links):
        link_pts += _link_points(q[s], q[r])
        link_cols += (LINK_COLOURS[states[n]],) * 6
    arrows = Marker(
        NS_LINKS,
        0,
        LINE_LIST,
        0.0,
        0.0,
        0.0,
        0.0,
        (_LINK_W, 0.0, 0.0),
        LINK_COLOURS[FRESH],
        tuple(link_pts),
        lifetime_s=lifetime_s,
        colors=tuple(link_cols),
    )
    return glyphs + [headings] + refs + paths + texts + [arrows]


def link_segments(marker) -> list:
    """The links of a ``links`` marker as [(start (x, y), end (x, y), RGBA), ...] (its shafts, one per link)."""
    pts, cols = marker.points, marker.colors or (marker.color,) * len(marker.points)
    return [((pts[j][0], pts[j][1]), (pts[j + 1][0], pts[j + 1][1]), cols[j]) for j in range(0, len(pts) - 5, 6)]


def from_message(msg) -> Marker:
    """A decoded visualization_msgs/Marker (rclpy's or rosbags' object; only its fields are read) as plain data:
    what the bag tools and the figures draw."""
    o, s, c = msg.pose.orientation, msg.scale, msg.color
    life = msg.lifetime
    return Marker(
        msg.ns,
        int(msg.id),
        int(msg.type),
        msg.pose.position.x,
        msg.pose.position.y,
        msg.pose.position.z,
        2.0 * math.atan2(o.z, o.w),
        (s.x, s.y, s.z),
        (c.r, c.g, c.b, c.a),
        tuple((p.x, p.y, p.z) for p in msg.points),
        msg.text,
        life.sec + 1e-9 * life.nanosec,
        tuple((x.r, x.g, x.b, x.a) for x in msg.colors),
    )
