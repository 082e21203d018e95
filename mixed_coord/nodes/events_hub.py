"""The step machines driven by ``rclpy.experimental.EventsExecutor`` instead of the wait-set hub.

:class:`EventsHub` has :class:`~mixed_coord.nodes.loop.Hub`'s interface and
semantics, except that messages are handled as the executor delivers them,
one event per ``spin_once``, whatever a node waits on (a ``wake_on``
subscription decides only when the node's step machine is resumed). The
executor also serves every node's services. A heap of the nodes' deadlines
and the set of nodes a message woke make each event cost the same however
many nodes share the process. ``MIXED_COORD_EXECUTOR=events`` picks it
(:func:`make_hub`); the wait-set :class:`~mixed_coord.nodes.loop.Hub` is the
default: in lock-step the two measured alike, and in real time on an
overloaded machine this one let the supervisor fall seconds behind the
robots' records while the wait-set loop kept up (docs/performance.md).
"""

from __future__ import annotations

import heapq
import itertools
import os
import time

from .loop import Hub

#: the environment variable that picks the loop of a process: ``waitset`` (default) or ``events``
EXECUTOR_ENV = "MIXED_COORD_EXECUTOR"


def make_hub(context, service_period_s: float, on_exit=None):
    """The loop of a process: :class:`~mixed_coord.nodes.loop.Hub`, or :class:`EventsHub` where
    :data:`EXECUTOR_ENV` says ``events``."""
    if os.environ.get(EXECUTOR_ENV, "waitset") == "events":
        return EventsHub(context, service_period_s, on_exit)
    return Hub(context, service_period_s, on_exit)


class EventsHub(Hub):
    """:class:`~mixed_coord.nodes.loop.Hub` on an ``EventsExecutor`` (see the module docstring)."""

    def run(self, nodes) -> dict:
        from rclpy.experimental import EventsExecutor

        from .loop import _Member

        members = [_Member(n, n.steps()) for n in nodes]
        woken = {}  # member name -> member, woken by a message since it was last resumed
        for m in members:
            for sub in m.loop._subs:
                sub.callback = self._wrap(m, sub, woken)
        executor = self._executor = EventsExecutor(context=self.context)
        for n in nodes:
            executor.add_node(n)
        heap, order = [], itertools.count()  # (deadline, n, member): when each node's wait ends

        def resume(m, value):
            self._resume(m, value)
            if m.status is None:
                heapq.heappush(heap, (m.req[0], next(order), m))

        for m in members:
            resume(m, None)
        ctx = self.context
        alive = sum(1 for m in members if m.status is None)
        try:
            while alive:
                if not ctx.ok() or self.interrupted:
                    self._wind_down([m for m in members if m.status is None])
                    break
                while heap and (heap[0][2].status is not None or heap[0][2].req[0] != heap[0][0]):
                    heapq.heappop(heap)  # a node resumed since, or ended: its newer wait has its own entry
                deadline = heap[0][0] if heap else time.monotonic_ns() + 10**9
                try:
                    executor.spin_once(timeout_sec=max(0, deadline - time.monotonic_ns()) / 1e9)
                except Exception:
                    if not ctx.ok():
                        continue
                    for m in list(woken.values()):
                        self._fail(m, "in a callback")
                    woken.clear()
                    alive = sum(1 for m in members if m.status is None)
                    continue
                ran = bool(woken)
                for m in list(woken.values()):
                    del woken[m.name]
                    if m.status is None:
                        resume(m, True)
                now = time.monotonic_ns()
                while heap and heap[0][0] <= now:
                    d, _, m = heapq.heappop(heap)
                    if m.status is None and m.req[0] == d:
                        woken.pop(m.name, None)
                        resume(m, True)
                        ran = True
                if ran:
                    alive = sum(1 for m in members if m.status is None)
        except KeyboardInterrupt:
            self.interrupted = True
            self._wind_down([m for m in members if m.status is None])
        try:
            executor.shutdown(timeout_sec=0.0)
        except Exception:
            pass
        return {m.name: m.status for m in members}

    def _finish(self, m, status: int) -> None:
        executor = getattr(self, "_executor", None)
        if m.status is None and executor is not None:
            try:  # out of the executor before its entities are destroyed
                executor.remove_node(m.node)
            except Exception:
                pass
        super()._finish(m, status)

    @staticmethod
    def _wrap(m, sub, woken):
        callback, name = sub.callback, m.name

        def cb(msg):
            had = name in woken
            woken[name] = m  # first: a callback that raises is charged to its node
            callback(msg)
            req = m.req
            if not had and req is not None and req[1] is not None and sub not in req[1]:
                del woken[name]  # the node does not wake on this topic

        return cb
