"""Checks of neighbour-error entries before they may reach a control law (no rclpy).

A robot node and the delay relay receive :class:`TrackingError` values from
the network. Each entry is checked here; a rejected one is counted under its
reason and dropped, so that a malformed or foreign message never reaches the
law. The checks, in order:

``non-finite``
    e_x, e_y or e_theta is NaN or infinite.
``foreign``
    the sender is not one this receiver accepts (not a topology neighbour of
    a robot; not a robot of the scenario for the relay), or a NeighbourErrors
    addressed to another receiver.
``frame``
    ``frame`` / ``header.frame_id`` differ from what the scenario's sharing
    mode says the sender sends: with as-measured sharing a unicycle sends in
    its body frame (FRAME_BODY, ``robot_<j>/base_link``, with the fleet's
    frame prefix in a namespace: ``fleet_a/robot_<j>/base_link``), an omni robot in
    the world frame (FRAME_WORLD, ``map``); with world-frame sharing every
    robot sends FRAME_WORLD / ``map``.
``future``
    the entry is not yet due: its sample index plus the link's delay d_ij is
    beyond the receiver's current sample (for the relay, d = 0: a sample from
    the future). A genuine delivery is never early, in either time mode.

Duplicates, stale and out-of-order samples are not rejected here: they are
dropped (and counted) by the core :class:`~mixed_coord.core.delay.Inbox`.
"""

from __future__ import annotations

import math

from ..core.topics import WORLD_FRAME, body_frame

#: TrackingError.FRAME_BODY / FRAME_WORLD (checked against the generated class by the tests)
FRAME_BODY = 0
FRAME_WORLD = 1

REASONS = ("non-finite", "foreign", "frame", "future", "malformed")


def sent_frame(sc, sender: int, prefix: str = "") -> tuple[int, str]:
    """(frame code, frame_id) in which robot ``sender`` (0-based) sends its (e_x, e_y); ``prefix``: the
    fleet's frame prefix (:func:`~mixed_coord.core.topics.frame_prefix`)."""
    if sc.sharing == "as-measured" and not sc.models[sender].holonomic:
        return FRAME_BODY, body_frame(sender + 1, prefix)
    return FRAME_WORLD, WORLD_FRAME


def own_frame(sc, robot: int, prefix: str = "") -> tuple[int, str]:
    """(frame code, frame_id) of robot ``robot``'s (0-based) own error and coupling term."""
    if not sc.models[robot].holonomic:
        return FRAME_BODY, body_frame(robot + 1, prefix)
    return FRAME_WORLD, WORLD_FRAME


class EntryChecker:
    """Validates entries for one receiver.

    Parameters
    ----------
    sc : Scenario
    accepted : dict of int to int
        Sender (0-based) -> link delay d in samples, for every sender this
        receiver accepts.
    prefix : str
        The fleet's frame prefix ('' for the fleet at '/'): senders name their body frames with it.
    """

    def __init__(self, sc, accepted: dict, prefix: str = ""):
        self.accepted = dict(accepted)
        self.frames = {j: sent_frame(sc, j, prefix) for j in self.accepted}
        self.counts = {r: 0 for r in REASONS}

    def check(
        self,
        sender_id: int,
        sample_index: int,
        e_x: float,
        e_y: float,
        e_theta: float,
        frame: int,
        frame_id: str,
        now_k: int,
    ) -> str | None:
        """None if the entry may be used, else the reason (also counted).

        ``sender_id`` is 1-based, as in the message; ``now_k`` is the
        receiver's current sample.
        """
        reason = self._reason(sender_id, sample_index, e_x, e_y, e_theta, frame, frame_id, now_k)
        if reason is not None:
            self.counts[reason] += 1
        return reason

    def _reason(self, sender_id, sample_index, e_x, e_y, e_theta, frame, frame_id, now_k):
        if not (math.isfinite(e_x) and math.isfinite(e_y) and math.isfinite(e_theta)):
            return "non-finite"
        j = sender_id - 1
        if j not in self.accepted:
            return "foreign"
        if (frame, frame_id) != self.frames[j]:
            return "frame"
        if sample_index + self.accepted[j] > now_k:
            return "future"
        return None

    def count(self, reason: str, n: int = 1) -> None:
        """Count ``n`` entries rejected for ``reason`` without checking them."""
        self.counts[reason] += n

    @property
    def rejected(self) -> int:
        return sum(self.counts.values())
