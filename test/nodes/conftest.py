"""Fixtures of the ROS graph tests: a private ROS domain per test."""

import pytest

from rosutil import private_domain


@pytest.fixture
def graph_env(ros_env):
    """``ros_env`` with a ROS_DOMAIN_ID of its own for this test (:func:`rosutil.private_domain`).

    A killed node's participant can linger in discovery for a while; a fresh
    domain per test keeps it out of the next test's graph.
    """
    return dict(ros_env, ROS_DOMAIN_ID=str(private_domain()))
