"""The supervisor's view of the fleet: /tf and the markers of each sample, as CDR bytes (no rclpy).

:class:`FleetView` keeps what the view needs across samples (each robot's
frames and trail, the newest neighbour sample each receiver holds per link)
and turns a finalised sample into the bytes of a ``tf2_msgs/TFMessage`` and,
at visualised samples, a ``visualization_msgs/MarkerArray``. The content is
:mod:`mixed_coord.core.markers`' (frames, glyphs, ids, link states); the
layout :mod:`mixed_coord.nodes.cdr_view`'s.

The echo rule: a robot whose controller takes its pose from /tf (``pose_source: tf``; the supervisor's
parameter ``tf_pose_robots`` names them, :func:`tf_pose_robots`) gets only its reference frame on the
live /tf. Its base_link belongs to its localisation; a ``map -> base_link`` from the graph would give
the frame a second parent and feed the controller its own previous pose back as a fresh one. The bag,
which does not record the robots' own transforms, keeps the pose transform of every robot.
"""

from __future__ import annotations

import math
from collections import deque

from ..core import markers as mk
from ..core.errors import ConfigError
from ..core.topics import WORLD_FRAME, body_frame, reference_frame, sample_time_ns
from .cdr_view import MarkerArrayEncoder, TFEncoder, tf_cdr
from .validation import sent_frame

TF_POSE_ROBOTS = "tf_pose_robots"


def robot_set(value, m: int) -> frozenset:
    """The robots (0-based) that ``value`` names: '' or 'none' (none), 'all', ids '1,3' (1-based), an id or a
    list of ids; ValueError with what is allowed otherwise."""
    allowed = f"must be 'all', 'none' or robot ids 1..{m} separated by commas (e.g. '1,3')"
    if isinstance(value, bool):
        raise ValueError(allowed)
    if isinstance(value, int):
        value = [value]
    elif isinstance(value, str):
        text = value.strip().lower()
        if text in ("", "none"):
            return frozenset()
        if text == "all":
            return frozenset(range(m))
        try:
            value = [int(v) for v in text.split(",")]
        except ValueError:
            raise ValueError(allowed) from None
    ids = list(value)
    if not all(isinstance(r, int) and not isinstance(r, bool) and 1 <= r <= m for r in ids):
        raise ValueError(allowed)
    return frozenset(r - 1 for r in ids)


def tf_pose_robots(node, m: int) -> frozenset:
    """Declare the supervisor's read-only parameter ``tf_pose_robots`` (a string such as 'all' or '1,3', an id or
    a list of ids: dynamically typed) and return the robots (0-based) it names; ConfigError if it names none."""
    from rcl_interfaces.msg import ParameterDescriptor

    desc = ParameterDescriptor(
        description="the robots whose controllers take their pose from /tf (pose_source tf): 'all', 'none' or "
        "ids '1,3'; the supervisor broadcasts only their reference frame on /tf, never their base_link "
        "(their localisation owns it)",
        read_only=True,
        dynamic_typing=True,
    )
    value = node.declare_parameter(TF_POSE_ROBOTS, "", desc).value
    try:
        return robot_set(value, m)
    except ValueError as exc:
        raise ConfigError(TF_POSE_ROBOTS, value, str(exc), f"node {node.get_name()}") from None


class FleetView:
    """/tf and markers of one fleet.

    Parameters
    ----------
    sc : Scenario
    prefix : str
        The fleet's frame prefix ('' or 'fleet_a/').
    viz_rate_hz : float
        Markers at this rate of the run's time (every :func:`~mixed_coord.core.markers.viz_every` samples,
        and at the last sample); 0: no markers. /tf comes with every sample.
    tf_pose : set of int
        The robots (0-based) whose poses come from /tf: the live /tf leaves their pose transforms out.
    """

    def __init__(self, sc, prefix: str = "", viz_rate_hz: float = mk.VIZ_RATE_HZ, tf_pose=frozenset()):
        self.sc, self.m, self.ts, self.N = sc, sc.m, sc.ts_s, sc.steps
        self.every = mk.viz_every(sc.ts_s, viz_rate_hz)
        self.lifetime_s = mk.marker_lifetime_s(sc.ts_s, self.every) if self.every else 0.0
        self.models = list(sc.models)
        self.links = [tuple(lk) for lk in sc.topology.links]
        self.delays = [int(d) for d in sc.link_delay_steps]
        self.policy, self.max_age = sc.channels.stale_policy, sc.channels.max_age_samples
        self.pose_frames = [WORLD_FRAME] * self.m
        self.tf_pose = frozenset(tf_pose)
        self.body_frames = [body_frame(i + 1, prefix) for i in range(self.m)]
        self.ref_frames = [reference_frame(i + 1, prefix) for i in range(self.m)]
        # receiver -> sender -> (link index, the frame that sender shares in), for the deliveries
        self._accepts = [{} for _ in range(self.m)]
        for n, (r, s) in enumerate(self.links):
            self._accepts[r][s] = (n, sent_frame(sc, s, prefix))
        self.held = [-1] * len(self.links)  # per link: the newest sample the receiver holds (-1: none)
        self._arrived: dict = {}  # delivery sample -> [(link, sample), ...] not yet applied
        self.trails = [deque(maxlen=mk.trail_length(sc.ts_s, self.every)) for _ in range(self.m)]
        self.trail_every = mk.trail_every(sc.ts_s, self.every)
        self._visualised = 0
        self._tf_cache: dict = {}
        self._tf_fast = None
        self._markers = MarkerArrayEncoder(WORLD_FRAME)
        self.tf_count = 0
        self.marker_count = 0

    def set_frames(self, i: int, pose_frame: str, child_frame: str) -> None:
        """Robot i's (0-based) frames, as its records name them."""
        self.pose_frames[i] = pose_frame or WORLD_FRAME
        self.body_frames[i] = child_frame or self.body_frames[i]

    def note_deliveries(self, i: int, kn: int, fields) -> None:
        """A NeighbourErrors that robot i received (:func:`~mixed_coord.nodes.records.read_neighbour_errors`
        fields) at sample kn: its entries that robot i accepts (a topology neighbour, the sender's frame,
        finite, not from the future) count from kn on."""
        _stamp, _frame, receiver, _k, entries = fields
        if receiver != i + 1:
            return
        accepts = self._accepts[i]
        isfinite = math.isfinite
        for _t, frame_id, sender, _seq, ks, ex, ey, eth, frame in entries:
            got = accepts.get(sender - 1)
            if (
                got is None
                or ks > kn
                or (frame, frame_id) != got[1]
                or not (isfinite(ex) and isfinite(ey) and isfinite(eth))
            ):
                continue
            self._arrived.setdefault(kn, []).append((got[0], ks))

    def set_held(self, held) -> None:
        """Set the newest sample each link's receiver holds (L,) (-1: none) directly, where it is known
        without deliveries (a Result's links: k - d, or the channel realisation's sample)."""
        self.held = [int(h) for h in held]

    def _hold_until(self, k: int) -> None:
        held = self.held
        for kn in [x for x in self._arrived if x <= k]:
            for n, ks in self._arrived.pop(kn):
                if ks > held[n]:
                    held[n] = ks

    def _tf_map(self, t_ns: int, q, q_ref) -> bytes:
        """/tf of a sample where every robot is present and in ``map`` (the common case): the transforms of
        :func:`~mixed_coord.core.markers.transforms` (their frames computed once per set of frames), laid out
        straight from the poses."""
        frames = tuple(self.body_frames)
        if self._tf_fast is None or self._tf_fast[0] != frames:
            pairs = [(t.parent, t.child) for t in mk.transforms(q, q_ref, self.body_frames, self.ref_frames)]
            self._tf_fast = (frames, TFEncoder(pairs))
        return self._tf_fast[1].encode(t_ns, [*q, *q_ref])

    def sample(self, k: int, q, q_ref, e) -> tuple:
        """(/tf for the live graph, /tf for the bag, MarkerArray or None) of sample k, as CDR bytes.

        ``q``, ``q_ref``, ``e``: (m, 3) poses, references, tracking errors; a robot whose pose is not
        finite (missing at k) is left out of both. The two /tf messages differ only for robots whose
        poses are in a driver's frame F (the live one leaves ``F -> base_link`` to the driver) and for
        robots in ``tf_pose`` (the live one has only their reference: their localisation owns the rest).
        """
        self._hold_until(k)
        t_ns = sample_time_ns(k, self.ts)
        present = [i for i in range(self.m) if math.isfinite(q[i][0]) and math.isfinite(q_ref[i][0])]
        everyone = len(present) == self.m

        def pick(seq):
            return seq if everyone else [seq[i] for i in present]

        pf = pick(self.pose_frames)
        in_map = all(f == WORLD_FRAME for f in pf)
        args = (pick(q), pick(q_ref), pick(self.body_frames), pick(self.ref_frames), pf)
        if everyone and in_map:
            tf_bag = self._tf_map(t_ns, q, q_ref)
        else:
            tf_bag = tf_cdr(t_ns, mk.transforms(*args, driver_edges=True), self._tf_cache)
        if in_map and self.tf_pose.isdisjoint(present):
            tf_live = tf_bag  # the graph owns every present robot's transforms
        else:  # drivers' F -> base_link and /tf-localised robots' poses are not the graph's to broadcast
            edges = [i not in self.tf_pose for i in present]
            tf_live = tf_cdr(t_ns, mk.transforms(*args, driver_edges=False, pose_edges=edges), self._tf_cache)
        self.tf_count += 1
        if not mk.viz_sample(k, self.every, self.N):
            return tf_live, tf_bag, None
        new_point = self._visualised % self.trail_every == 0
        self._visualised += 1
        trails = []
        for i in range(self.m):
            trail = self.trails[i]
            if i in present:
                point = mk.trail_point(q[i][0], q[i][1])
                if new_point:
                    trail.append(point)
                # the trail ends at the robot, also between two of its points
                trails.append(tuple(trail) if new_point else (*trail, point))
            else:
                trails.append(())
        states = mk.link_states(k, self.held, self.delays, self.policy, self.max_age)
        if everyone:
            markers = mk.scene_markers(self.models, q, q_ref, e, trails, self.links, states, self.lifetime_s)
        else:  # the robots present and the links between them, with their own ids
            at = {i: n for n, i in enumerate(present)}
            sub = [(n, (at[r], at[s])) for n, (r, s) in enumerate(self.links) if r in at and s in at]
            markers = mk.scene_markers(
                pick(self.models),
                pick(q),
                pick(q_ref),
                pick(e),
                pick(trails),
                [lk for _, lk in sub],
                [states[n] for n, _ in sub],
                self.lifetime_s,
                ids=[i + 1 for i in present],
            )
        self.marker_count += 1
        return tf_live, tf_bag, self._markers.encode(t_ns, markers)
