"""Fixtures of the ROS graph tests: a private ROS domain per test, scenario files, finished launches."""

import itertools
import os

import pytest

_counter = itertools.count(1)


@pytest.fixture
def graph_env(ros_env):
    """``ros_env`` with a ROS_DOMAIN_ID of its own for this test (100..200, from the pid and a counter).

    A killed node's participant can linger in discovery for a while; a fresh
    domain per test keeps it out of the next test's graph.
    """
    env = dict(ros_env)
    env["ROS_DOMAIN_ID"] = str(100 + (os.getpid() + 17 * next(_counter)) % 101)
    return env
