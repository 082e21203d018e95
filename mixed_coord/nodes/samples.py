"""The supervisor's sample bookkeeping: what has arrived of each sample, and the rules that judge it (no rclpy).

:class:`Sample` holds, for one sample k, a flag per noted topic and robot and
the values the metrics and the view need (poses, references, tracking errors, coupling). The functions
are the supervisor's decisions about a sample, kept apart from its ROS plumbing:
:func:`blame` (lock-step: who stopped answering at an incomplete sample),
:func:`settled` (real time: may sample k be finalised now) and
:func:`add_gap` (real time: a robot missing at k extends its gap ranges).
"""

from __future__ import annotations

import numpy as np

from ..core.topics import RELAY_NODE, robot_node_name

#: what a robot's sample record stands for: the bag topics the supervisor writes from it
RECORD_PARTS = ("reference", "odom", "cmd_vel", "coupling", "neighbour_errors")

#: what the barrier needs of every robot at every sample: its tracking error and its sample record
#: (reference, odom, cmd_vel, coupling and the relay's deliveries to it; at k = N reference and odom)
PER_SAMPLE = ("tracking_error", "record")
LAST_SAMPLE = PER_SAMPLE
#: what is noted of every sample: the barrier's needs and the record's parts
NOTED = PER_SAMPLE + RECORD_PARTS


class Sample:
    """What has arrived of one sample: flags per topic and robot, and the values the metrics and the view need."""

    __slots__ = ("need", "have", "missing", "q", "r", "e", "c")

    def __init__(self, m: int, last: bool):
        self.need = LAST_SAMPLE if last else PER_SAMPLE
        self.have = {name: [False] * m for name in NOTED}
        self.missing = m * len(self.need)
        nan3 = (np.nan, np.nan, np.nan)
        self.q = [nan3] * m
        self.r = [nan3] * m
        self.e = [nan3] * m
        self.c = [nan3[:2]] * m

    def mark(self, name: str, i: int) -> None:
        have = self.have[name]
        if not have[i]:
            have[i] = True
            if name in self.need:
                self.missing -= 1

    def absent(self, name: str) -> list:
        return [i for i, h in enumerate(self.have[name]) if not h]


def blame(s: Sample, k: int, last: int, relay_done: int) -> tuple[list, str]:
    """(names of the nodes that stopped answering, what is missing) at an incomplete lock-step sample k.

    ``last`` is N, the last sample; ``relay_done`` the newest sample whose deliveries the relay has all
    published. A robot without its tracking error (at N: or its record) stopped answering; all errors in
    but the relay not done with k: the relay; otherwise the robots without a record.
    """
    silent = sorted(set(s.absent("tracking_error")) | (set(s.absent("record")) if k == last else set()))
    if silent:
        names = [robot_node_name(i + 1) for i in silent]
        return names, f"no tracking error of sample {k} from {', '.join(names)}"
    stuck = s.absent("record")
    if k < last and relay_done < k:  # every robot measured, the relay did not deliver them all
        return [RELAY_NODE], (
            f"all tracking errors of sample {k} are in but {RELAY_NODE} delivered nothing "
            f"to {', '.join(robot_node_name(i + 1) for i in stuck)}"
        )
    names = [robot_node_name(i + 1) for i in stuck]
    return names, f"{', '.join(names)} did not finish sample {k}"


def settled(
    s: Sample, k: int, last: int, newest_te: list, newest_record: list, age_ns: int, lag_ns: int, lag_samples: int
) -> bool:
    """Real time: whether sample k can be finalised, ``age_ns`` after its tick.

    Complete, or every robot has reported k or a later sample on both of its topics (each robot's records
    and tracking errors come in order, each on its own topic: a robot that has sent later samples on both
    will send nothing more of k); else, once older than ``lag_ns``, when some robot has reported
    ``lag_samples`` later (or the last sample), or regardless after 5 ``lag_ns``.
    """
    if s.missing == 0:
        return True
    te, rec = s.have["tracking_error"], s.have["record"]
    if all((te[i] or newest_te[i] > k) and (rec[i] or newest_record[i] > k) for i in range(len(te))):
        return True
    if age_ns <= lag_ns:
        return False
    return max(newest_record) >= min(k + lag_samples, last) or age_ns > 5 * lag_ns


def add_gap(gaps: dict, robot: int, k: int) -> None:
    """Note robot ``robot`` (1-based) missing at sample k: extend its last range [first, last] or start one."""
    rng = gaps.setdefault(robot, [])
    if rng and rng[-1][1] == k - 1:
        rng[-1][1] = k
    else:
        rng.append([k, k])
