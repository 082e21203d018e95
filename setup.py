"""Packaging of mixed_coord as an ament_python package.

Works both ways: ``colcon build`` in a ROS 2 workspace (ament_python build
type, see package.xml) and ``pip install -e .`` into a plain virtual
environment whose ROS 2 comes from the PyPI wheels in
requirements-ros.txt (see the Makefile).
"""

import os

from setuptools import find_packages, setup

PACKAGE_NAME = "mixed_coord"
HERE = os.path.dirname(os.path.abspath(__file__))


def tree_data_files(source_dir, install_dir):
    """List (install dir, [files]) pairs for every file under source_dir.

    Keeps the folder structure, so config/topologies/ring.yaml installs to
    share/mixed_coord/config/topologies/ring.yaml. Paths are relative to
    setup.py, as setuptools requires for data_files.
    """
    pairs = []
    for root, dirs, files in os.walk(os.path.join(HERE, source_dir)):
        dirs[:] = sorted(d for d in dirs if d not in ("build", "__pycache__"))
        rel_root = os.path.relpath(root, HERE)
        rel_files = sorted(os.path.join(rel_root, name) for name in files if not name.endswith(".pyc"))
        if rel_files:
            target = os.path.join(install_dir, os.path.relpath(root, os.path.join(HERE, source_dir)))
            pairs.append((os.path.normpath(target), rel_files))
    return pairs


setup(
    name=PACKAGE_NAME,
    version="0.1.0",
    description=("Coordinated tracking of a mixed fleet of mobile robots under communication delay, with ROS 2 nodes"),
    license="Apache-2.0",
    python_requires=">=3.11",
    packages=find_packages(exclude=["test*"]),
    # Note: an editable install (`pip install -e .`, PEP 660) installs no
    # data_files; mixed_coord.core.resources then finds config/ in the source
    # tree. `pip install .` and colcon install them under share/mixed_coord.
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE_NAME]),
        ("share/" + PACKAGE_NAME, ["package.xml"]),
        *tree_data_files("config", "share/" + PACKAGE_NAME + "/config"),
        *tree_data_files("msg_defs", "share/" + PACKAGE_NAME + "/msg_defs"),
    ],
    # The ROS 2 Python packages (rclpy, std_msgs, ...) are deliberately not
    # listed: with a full ROS install they come from the system and colcon;
    # in a plain venv they come from requirements-ros.txt.
    install_requires=[
        "numpy",
        "pyyaml",
        "mcap",
        "mcap-ros2-support",
        "rosbags",
    ],
    extras_require={
        # foxglove-sdk and websockets (the tests' Foxglove WebSocket client) so the suite tests the live view
        # dask[distributed] for the cluster tests; pytest-xdist runs the suite's files on two workers (make test);
        # ruff pinned so that `make lint` judges every tree alike
        "test": [
            "pytest",
            "pytest-xdist",
            "hypothesis",
            "matplotlib",
            "numba",
            "ruff==0.17.7",
            "foxglove-sdk",
            "websockets",
            "dask[distributed]",
        ],
        # sweeps on a Dask cluster: `mixed-coord study --cluster` (docs/studies.md)
        "cluster": ["dask[distributed]"],
        # the live view: `mixed-coord launch --live` and `mixed-coord view BAG` (docs/live-view.md)
        "live": ["foxglove-sdk"],
        "plots": ["matplotlib"],
        "fast": ["numba"],
        "video": ["imageio-ffmpeg"],
    },
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "mixed-coord = mixed_coord.cli:main",
            "robot_node = mixed_coord.nodes.robot_node:main",
            "delay_relay = mixed_coord.nodes.delay_relay:main",
            "supervisor = mixed_coord.nodes.supervisor:main",
            "plant_node = mixed_coord.nodes.plant_node:main",
            "controller_node = mixed_coord.nodes.controller_node:main",
        ],
    },
)
