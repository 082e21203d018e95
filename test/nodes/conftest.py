"""Fixtures of the ROS graph tests: a private ROS domain per test, an rclpy context in the test's process."""

import pytest

from rosutil import private_domain


@pytest.fixture
def graph_env(ros_env):
    """``ros_env`` with a ROS_DOMAIN_ID of its own for this test (:func:`rosutil.private_domain`).

    A killed node's participant can linger in discovery for a while; a fresh
    domain per test keeps it out of the next test's graph.
    """
    return dict(ros_env, ROS_DOMAIN_ID=str(private_domain()))


@pytest.fixture
def rclpy_ctx(graph_env, monkeypatch):
    """A private rclpy context in this process on the test's domain (what an outside controller would be)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION", "AMENT_PREFIX_PATH"):
        monkeypatch.setenv(key, graph_env[key])
    monkeypatch.setenv("ROS_DOMAIN_ID", graph_env["ROS_DOMAIN_ID"])
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(graph_env["ROS_DOMAIN_ID"]), signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
