"""The delay line: sampled arrival semantics shared by the in-process engines and the relay node.

A message sampled at t_k is sent at t_k and arrives at t_k + τ; at t_n a
receiver may use the newest sample whose arrival time is <= t_n. Arrival
times are compared in whole samples: a delay of d = ⌈τ / Ts⌉ samples
(computed robustly against rounding), so any τ in (0, Ts] behaves as 0.5 Ts.
A neighbour from which nothing has arrived contributes no coupling term.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .errors import ConfigError


def delay_samples(tau_s: float, ts_s: float, rel_tol: float = 1e-9) -> int:
    """d = ⌈τ / Ts⌉, robust to rounding: a ratio within ``rel_tol`` of an integer is that integer.

    ``delay_samples(0.07, 0.01)`` is 7 although ``0.07 / 0.01`` is 7.000000000000001;
    any τ > 0 is at least one sample.
    """
    if not (math.isfinite(tau_s) and tau_s >= 0):
        raise ConfigError("tau_s", tau_s, "must be a finite delay >= 0 s")
    if not (math.isfinite(ts_s) and ts_s > 0):
        raise ConfigError("ts_s", ts_s, "must be a finite sampling time > 0 s")
    if tau_s == 0.0:
        return 0
    r = tau_s / ts_s
    n = round(r)
    if n >= 1 and abs(r - n) <= rel_tol * n:
        return int(n)
    return max(1, int(math.ceil(r)))


@dataclass
class DelayLine:
    """Messages in flight on directed links, released at their arrival sample.

    Parameters
    ----------
    links : sequence of (receiver, sender)
        Directed links, 0-based robot indices.
    delays : sequence of int
        Delay of each link in samples (>= 0).
    arrivals : ndarray of int, shape (L, N), optional
        Per-message arrival samples of a channel realisation
        (:attr:`~mixed_coord.core.channels.Channels.realisation`; -1: lost);
        when given, :meth:`send` follows it instead of the constant delays.

    Notes
    -----
    Messages are kept in a heap per link ordered by (arrival sample, send
    sample), so per-message arrival times (jitter, reordering) fit the same
    structure: :meth:`send_at` takes an explicit arrival sample.
    """

    links: Sequence[tuple[int, int]]
    delays: Sequence[int]
    arrivals: Any = None
    _pending: list = field(init=False, repr=False)
    _by_sender: dict = field(init=False, repr=False)

    def __post_init__(self):
        if len(self.links) != len(self.delays):
            raise ValueError("one delay per link is needed")
        self._pending = [[] for _ in self.links]
        self._by_sender = {}
        for idx, (_, sender) in enumerate(self.links):
            self._by_sender.setdefault(sender, []).append(idx)
        self._counter = 0
        self.lost = [0] * len(self.links)

    def send(self, sender: int, k: int, value: Any) -> None:
        """Send ``value`` sampled at sample ``k`` from ``sender`` on each of its links."""
        for idx in self._by_sender.get(sender, ()):
            if self.arrivals is None:
                self.send_at(idx, k, k + int(self.delays[idx]), value)
                continue
            arrival = int(self.arrivals[idx, k]) if k < self.arrivals.shape[1] else k + int(self.delays[idx])
            if arrival < 0:
                self.lost[idx] += 1
            else:
                self.send_at(idx, k, arrival, value)

    def send_at(self, link: int, k: int, arrival: int, value: Any) -> None:
        """Put one message on ``link``, sampled at ``k``, usable from sample ``arrival``."""
        self._counter += 1
        heapq.heappush(self._pending[link], (arrival, k, self._counter, value))

    def pop_arrivals(self, n: int) -> list[tuple[int, int, Any]]:
        """Messages whose arrival sample is <= ``n``, as (link, send sample, value), in link order."""
        out = []
        for idx, heap in enumerate(self._pending):
            while heap and heap[0][0] <= n:
                _, k, _, value = heapq.heappop(heap)
                out.append((idx, k, value))
        return out

    def in_flight(self) -> int:
        return sum(len(h) for h in self._pending)


class Inbox:
    """Newest neighbour value by sample index; duplicates, stale and out-of-order samples are dropped.

    Parameters
    ----------
    neighbours : sequence of int
        The senders this inbox accepts (0-based); anything else is rejected.
    """

    def __init__(self, neighbours: Sequence[int]):
        self.neighbours = tuple(neighbours)
        self._latest: dict[int, tuple[int, Any]] = {}
        self.accepted = 0
        self.dropped = 0
        self.rejected = 0

    def offer(self, sender: int, k: int, value: Any) -> bool:
        """Offer a sample; returns True if it became the newest held value of ``sender``."""
        if sender not in self.neighbours:
            self.rejected += 1
            return False
        held = self._latest.get(sender)
        if held is not None and k <= held[0]:
            self.dropped += 1
            return False
        self._latest[sender] = (k, value)
        self.accepted += 1
        return True

    def reject(self) -> None:
        """Count a malformed message that never reached :meth:`offer`."""
        self.rejected += 1

    def latest(self, sender: int):
        """(sample index, value) of the newest held sample of ``sender``, or None."""
        return self._latest.get(sender)

    def clear(self) -> None:
        self._latest.clear()
