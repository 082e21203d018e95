"""Shared pytest setup: the Agg backend and an isolated ROS 2 environment."""

import os
import sys

import pytest

# Before any test imports matplotlib: no display, no GUI backend.
os.environ["MPLBACKEND"] = "Agg"

# Property tests draw the same examples on every run (CI must not depend on luck);
# HYPOTHESIS_PROFILE=explore draws new ones.
from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def _import_the_package() -> None:
    """Every module of mixed_coord, imported before any test runs.

    Hypothesis draws a few of its examples from the constants of the project's modules that the process
    has imported so far (test files aside), so which examples a derandomized test draws would depend on
    which files ran before it in the same process: under pytest-xdist, on how the files were shared out.
    With every module imported first, one pytest process and each xdist worker draw the same examples.
    """
    import importlib
    import pkgutil

    import mixed_coord

    for module in pkgutil.walk_packages(mixed_coord.__path__, "mixed_coord."):
        importlib.import_module(module.name)


_import_the_package()


def pytest_collection_modifyitems(items):
    """The modules that start ROS graphs first, the others after them, each in its own order.

    ``make test`` runs the files on two pytest-xdist workers (``--dist loadfile``, a file's tests on one
    worker, so a module's fixtures run once): handing out the long graph files first and the short
    in-process ones last keeps both workers busy to the end.
    """
    items.sort(key=lambda item: item.get_closest_marker("ros") is None)


@pytest.fixture(scope="session")
def ros_env():
    """Environment variables for child processes that join a private ROS graph.

    Returns
    -------
    dict of str to str
        A copy of ``os.environ`` with a ``ROS_DOMAIN_ID`` of this run's own
        (:func:`rosutil.private_domain`), so that concurrent test runs and
        xdist workers on one machine do not see each other, and discovery
        limited to this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, Jazzy).
    """
    from rosutil import private_domain

    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(private_domain())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    # Jazzy deprecates ROS_LOCALHOST_ONLY in favour of the range above, and
    # static peers would widen discovery again.
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    # A venv with the ROS wheels is its own ament prefix but sets no
    # AMENT_PREFIX_PATH; ament_index_python needs one.
    if not env.get("AMENT_PREFIX_PATH"):
        env["AMENT_PREFIX_PATH"] = sys.prefix
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    env["PYTHONUNBUFFERED"] = "1"
    return env
