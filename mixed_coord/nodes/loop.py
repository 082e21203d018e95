"""Single-threaded spinning of one node over a persistent wait set.

rclpy's ``SingleThreadedExecutor.spin_once`` builds a wait set of every
entity and runs one callback per call through a task; for a node that
receives a few dozen messages per lock-step sample that overhead dominates.
:class:`WaitLoop` waits on the subscriptions made through it and drains
each ready one completely, calling its callback in the same thread: no
threads, no sleeping, every wait bounded by the caller's timeout.

The node's other entities (the parameter services that ``ros2 param`` uses,
the type description service) are still served: every ``service_period_s``
the loop lets a ``SingleThreadedExecutor`` run whatever of the node is
ready, without waiting. A message it happens to take goes to the same
callback, so the order of messages on each topic is kept.

SIGINT and SIGTERM shut the context down (rclpy's signal handlers) and wake
the wait; :meth:`WaitLoop.spin_once` then returns False.
"""

from __future__ import annotations

import time

from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerGuardCondition


class WaitLoop:
    """Spin ``node``'s subscriptions (those created with :meth:`subscribe`).

    Parameters
    ----------
    node : rclpy.node.Node
    service_period_s : float
        How often the node's services (parameters) are served, s.
    """

    def __init__(self, node, service_period_s: float = 0.25):
        self.node = node
        self.context = node.context
        self._subs = []
        self._ws = None
        self._sigint = SignalHandlerGuardCondition(self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(node)
        self._service_period_ns = int(service_period_s * 1e9)
        self._next_service_ns = time.monotonic_ns()

    def subscribe(self, msg_type, topic: str, callback, qos, raw: bool = False):
        """Create a subscription of ``node`` spun by this loop; returns it."""
        sub = self.node.create_subscription(msg_type, topic, callback, qos, raw=raw)
        self._subs.append(sub)
        self._ws = None
        self._handles = [(s.handle, s) for s in self._subs]
        return sub

    def ok(self) -> bool:
        return self.context.ok()

    def spin_once(self, timeout_s: float, wake_on=None) -> bool:
        """Wait at most ``timeout_s`` for messages and handle all that are ready.

        ``wake_on``: only these subscriptions wake the wait (default: all); once
        awake, or when the wait times out, every subscription is drained. A node that knows which message
        comes last (the supervisor: the robots' StepDone) so handles a sample's
        messages in one go instead of waking for each.

        Returns False once the context is shut down (SIGINT, SIGTERM).
        """
        context = self.context
        if not context.ok():
            return False
        if self._ws is None:
            self._ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, context.handle)
            self._sigint_handle = self._sigint.handle
        ws = self._ws
        ws.clear_entities()
        add = ws.add_subscription
        if wake_on is None:
            for handle, _ in self._handles:
                add(handle)
        else:
            for sub in wake_on:
                add(sub.handle)
        ws.add_guard_condition(self._sigint_handle)
        timeout_ns = max(0, int(timeout_s * 1e9))
        now = time.monotonic_ns()
        if self._service_period_ns > 0:
            timeout_ns = min(timeout_ns, max(0, self._next_service_ns - now))
        try:
            ws.wait(timeout_ns)
        except Exception:  # the context went away under the wait
            if not context.ok():
                return False
            raise
        ready = ws.get_ready_entities("subscription")
        if wake_on is not None:  # woken or timed out: take everything that is there
            for handle, sub in self._handles:
                self._drain(handle, sub)
        elif ready:
            for handle, sub in self._handles:
                if handle.pointer in ready:
                    self._drain(handle, sub)
        elif ws.get_ready_entities("guard_condition") and not context.ok():
            return False
        now = time.monotonic_ns()
        if self._service_period_ns > 0 and now >= self._next_service_ns:
            self._next_service_ns = now + self._service_period_ns
            try:
                self._executor.spin_once(timeout_sec=0.0)
            except Exception:
                if not self.context.ok():
                    return False
                raise
        return True

    @staticmethod
    def _drain(handle, sub) -> None:
        take, msg_type, raw, callback = handle.take_message, sub.msg_type, sub.raw, sub.callback
        with handle:
            while True:
                taken = take(msg_type, raw)
                if taken is None:
                    return
                callback(taken[0])

    def spin_until(self, predicate, timeout_s: float, step_s: float = 0.05) -> bool:
        """Spin until ``predicate()`` is true (True) or ``timeout_s`` passes / shutdown (False)."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0 or not self.spin_once(min(step_s, left)):
                return bool(predicate())
        return True

    def destroy(self) -> None:
        try:
            self._executor.remove_node(self.node)
            self._executor.shutdown(timeout_sec=0.0)
        except Exception:
            pass
        try:
            self._sigint.destroy()
        except Exception:
            pass
