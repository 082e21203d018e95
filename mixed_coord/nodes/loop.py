"""Single-threaded driving of one or several nodes over one wait set.

Every node of the graph runs as a *step machine*: its ``steps()`` is a
generator that does a piece of work and then yields what it waits for, a
``(deadline_ns, wake_on)`` request made by :meth:`WaitLoop.wait`; it is
resumed with True once that wait is over (a message it wakes on was handled,
or the deadline passed) and with False once the context is shut down
(SIGINT, SIGTERM); it returns its exit status. So a node never blocks, and
one loop drives any number of them in one thread on one context: a process
of one node and a container of many run the same code. The loop is
:class:`Hub` below, or :class:`~mixed_coord.nodes.events_hub.EventsHub`
(rclpy's EventsExecutor) with ``MIXED_COORD_EXECUTOR=events``.

rclpy's ``SingleThreadedExecutor.spin_once`` builds a wait set of every
entity and runs one callback per call through a task; for a node that
receives a few dozen messages per lock-step sample that overhead dominates.
The hub waits once for all its nodes, on the subscriptions made through
their :class:`WaitLoop` that they wake on, and drains each ready one
completely, calling its callback in the same thread: no threads, no
sleeping, every wait bounded by the earliest deadline.

A node's other entities (the parameter services that ``ros2 param`` uses,
the type description service) are still served: every ``service_period_s``
the hub looks, without waiting, which nodes have a service request, and lets
those nodes' own ``SingleThreadedExecutor`` run what is ready. A message such
an executor happens to take goes to the same callback, so the order of
messages on each topic is kept.

A node whose step machine or callback raises fails alone: the hub logs the
error with the node's name, gives it exit status 1, destroys it (its
endpoints leave the graph, as a dead process's do) and drives the others on.
Once the context is shut down (rclpy's signal thread does that on SIGINT or
SIGTERM, at any moment of a step) a publish or take raises; a node that
raises then has been stopped, not failed: it ends with its
``stopped_status()`` (130 where it has none).
"""

from __future__ import annotations

import sys
import time
import traceback

from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerGuardCondition

EXIT_FAILED, EXIT_INTERRUPTED = 1, 130


class WaitLoop:
    """One node's part of the hub: the subscriptions it is woken by, its waits, its services.

    Parameters
    ----------
    node : rclpy.node.Node
    """

    def __init__(self, node):
        self.node = node
        self.context = node.context
        self._subs = []
        self._handles = []
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(node)

    def subscribe(self, msg_type, topic: str, callback, qos, raw: bool = False):
        """Create a subscription of ``node`` spun by the hub; returns it."""
        sub = self.node.create_subscription(msg_type, topic, callback, qos, raw=raw)
        self._subs.append(sub)
        self._handles = [(s.handle, s) for s in self._subs]
        return sub

    def ok(self) -> bool:
        return self.context.ok()

    @staticmethod
    def wait(timeout_s: float, wake_on=None) -> tuple:
        """The request a step machine yields: wait at most ``timeout_s`` for messages and handle all that are
        ready.

        ``wake_on``: only these subscriptions wake the node (default: all; ``()``: none, the deadline only);
        once awake, or when the wait times out, every subscription of the node is drained. A node that knows
        which message comes last (the supervisor: the robots' records) so handles a sample's messages in one
        go instead of waking for each. The ``yield`` gives False once the context is shut down.
        """
        return time.monotonic_ns() + max(0, int(timeout_s * 1e9)), wake_on

    def until(self, predicate, timeout_s: float, step_s: float = 0.05):
        """``yield from`` it: wait until ``predicate()`` is true (True) or ``timeout_s`` passes / shutdown (False)."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0 or not (yield self.wait(min(step_s, left))):
                return bool(predicate())
        return True

    def serve(self, times: int = 1) -> None:
        """Serve whatever of the node's other entities is ready (parameter services), without waiting."""
        for _ in range(times):
            self._executor.spin_once(timeout_sec=0.0)

    def drain(self, ready=None) -> bool:
        """Take every message waiting on the node's subscriptions (only those in ``ready``, a set of handle
        pointers, if given); True if one was."""
        took = False
        for handle, sub in self._handles:
            if ready is not None and handle.pointer not in ready:
                continue
            take, msg_type, raw, callback = handle.take_message, sub.msg_type, sub.raw, sub.callback
            with handle:
                while True:
                    taken = take(msg_type, raw)
                    if taken is None:
                        break
                    took = True
                    callback(taken[0])
        return took

    def destroy(self) -> None:
        try:
            self._executor.remove_node(self.node)
            self._executor.shutdown(timeout_sec=0.0)
        except Exception:
            pass


class _Member:
    __slots__ = ("node", "loop", "gen", "req", "status", "name")

    def __init__(self, node, gen):
        self.node, self.loop, self.gen, self.req, self.status = node, node.loop, gen, None, None
        self.name = node.get_name()


class Hub:
    """Drive the step machines of the nodes of one context in one thread (see the module docstring).

    Parameters
    ----------
    context : rclpy.context.Context
    service_period_s : float
        How often each node's services (parameters) are served, s.
    on_exit : callable(node, status), optional
        Called as each node's step machine ends (before the node is destroyed).
    """

    def __init__(self, context, service_period_s: float = 0.25, on_exit=None):
        self.context = context
        self._sigint = SignalHandlerGuardCondition(context)
        self._service_period_ns = int(service_period_s * 1e9)
        self._on_exit = on_exit
        self.interrupted = False

    def run(self, nodes) -> dict:
        """Run every node's ``steps()`` to its end; node name -> exit status."""
        members = [_Member(n, n.steps()) for n in nodes]
        results = {}
        for m in members:
            self._resume(m, None)
        active = [m for m in members if m.status is None]
        n_subs = sum(len(m.loop._handles) for m in members)
        ws = _rclpy.WaitSet(max(1, n_subs), 1, 0, 0, 0, 0, self.context.handle)
        services = [(m, [s.handle for s in m.node.services]) for m in members]
        svc_ws = _rclpy.WaitSet(0, 0, 0, 0, max(1, sum(len(h) for _, h in services)), 0, self.context.handle)
        sigint = self._sigint.handle
        ctx = self.context
        next_service = time.monotonic_ns()
        try:
            while active:
                if not ctx.ok() or self.interrupted:
                    self._wind_down(active)
                    break
                ws.clear_entities()
                add = ws.add_subscription
                deadline = next_service if self._service_period_ns > 0 else None
                try:
                    for m in active:
                        d, wake = m.req
                        if deadline is None or d < deadline:
                            deadline = d
                        if wake is None:
                            for handle, _ in m.loop._handles:
                                add(handle)
                        else:
                            for sub in wake:
                                add(sub.handle)
                except Exception:  # a node subscribed since the wait set was made: a larger one
                    need = sum(len(m.loop._handles) for m in active)
                    if need <= n_subs:
                        raise
                    n_subs = need
                    ws = _rclpy.WaitSet(n_subs, 1, 0, 0, 0, 0, self.context.handle)
                    continue
                ws.add_guard_condition(sigint)
                now = time.monotonic_ns()
                try:
                    ws.wait(max(0, deadline - now))
                except Exception:  # the context went away under the wait
                    if not ctx.ok():
                        continue
                    raise
                ready = ws.get_ready_entities("subscription")
                if ready:
                    ready = set(ready)
                now = time.monotonic_ns()
                for m in active:
                    d, wake = m.req
                    due = d <= now
                    try:
                        if wake is None:
                            woke = bool(ready) and m.loop.drain(ready)
                        elif due or (ready and any(s.handle.pointer in ready for s in wake)):
                            m.loop.drain()
                            woke = True
                        else:
                            woke = False
                    except KeyboardInterrupt:
                        raise
                    except Exception:
                        self._fail(m, "in a callback")
                        continue
                    if woke or due:
                        self._resume(m, True)
                if self._service_period_ns > 0 and now >= next_service:
                    self._serve(svc_ws, services)
                    next_service = now + self._service_period_ns
                active = [m for m in active if m.status is None]
        except KeyboardInterrupt:
            self.interrupted = True
            self._wind_down([m for m in active if m.status is None])
        for m in members:
            results[m.name] = m.status
        return results

    def _serve(self, svc_ws, services) -> None:
        """Serve the nodes that have a service request waiting (one wait set of every service, no waiting)."""
        svc_ws.clear_entities()
        added = 0
        for m, handles in services:
            if m.status is None:
                for h in handles:
                    svc_ws.add_service(h)
                    added += 1
        if not added:
            return
        svc_ws.wait(0)
        ready = svc_ws.get_ready_entities("service")
        if not ready:
            return
        ready = set(ready)
        for m, handles in services:
            n = sum(1 for h in handles if h.pointer in ready) if m.status is None else 0
            if n:
                try:
                    m.loop.serve(n + 1)
                except Exception:
                    if self.context.ok():
                        self._fail(m, "serving its parameters")

    def _resume(self, m: _Member, value) -> None:
        try:
            m.req = m.gen.send(value)
        except StopIteration as stop:
            self._finish(m, int(stop.value) if stop.value is not None else 0)
        except KeyboardInterrupt:
            self.interrupted = True
            self._finish(m, EXIT_INTERRUPTED)
        except Exception:
            self._fail(m, "")

    def _fail(self, m: _Member, where: str) -> None:
        where = f" {where}" if where else ""
        if self.context.ok():
            print(f"error: node {m.name} failed{where}:\n{traceback.format_exc()}", file=sys.stderr, flush=True)
            status = EXIT_FAILED
        else:
            # rclpy's signal thread shut the context down (SIGINT, SIGTERM) while the node ran, and a publish or
            # take on it raised: that is the node's stop, not a failure
            print(f"node {m.name} stopped by the shutdown{where} ({sys.exc_info()[1]!r})", file=sys.stderr, flush=True)
            stopped = getattr(m.node, "stopped_status", None)
            status = stopped() if stopped else EXIT_INTERRUPTED
        try:
            m.gen.close()
        except Exception:
            pass
        self._finish(m, status)

    def _finish(self, m: _Member, status: int) -> None:
        if m.status is not None:
            return
        m.status = status
        if self._on_exit is not None:
            self._on_exit(m.node, status)
        try:
            m.loop.destroy()
            m.node.destroy_node()
        except Exception:
            pass

    def _wind_down(self, active) -> None:
        """Shutdown or an interrupt: every node still running is told (False, or KeyboardInterrupt where the
        context still runs) and resumed until it ends, within a bounded number of resumptions."""
        for m in active:
            if m.status is None and self.context.ok():
                try:
                    m.req = m.gen.throw(KeyboardInterrupt)
                except StopIteration as stop:
                    self._finish(m, int(stop.value) if stop.value is not None else 0)
                except KeyboardInterrupt:
                    self._finish(m, EXIT_INTERRUPTED)
                except Exception:
                    self._fail(m, "while stopping")
            for _ in range(1000):
                if m.status is not None:
                    break
                self._resume(m, False)
            if m.status is None:
                m.gen.close()
                self._finish(m, EXIT_INTERRUPTED)

    def destroy(self) -> None:
        try:
            self._sigint.destroy()
        except Exception:
            pass
