"""Where the shipped configuration lives (config/ of a source tree, or share/mixed_coord/config)."""

from __future__ import annotations

import sys
from pathlib import Path


def config_dir() -> Path:
    """The folder holding paper.yaml, topologies/ and studies/.

    A source checkout (and an editable install) uses the repository's
    ``config/``; an installed package uses ``<prefix>/share/mixed_coord/config``
    (ament_python's data_files), found through ament_index when it is present.
    """
    here = Path(__file__).resolve().parents[2] / "config"
    if (here / "paper.yaml").is_file():
        return here
    share = Path(sys.prefix) / "share" / "mixed_coord" / "config"
    if (share / "paper.yaml").is_file():
        return share
    try:  # a colcon / system ROS install
        from ament_index_python.packages import get_package_share_directory

        cand = Path(get_package_share_directory("mixed_coord")) / "config"
        if (cand / "paper.yaml").is_file():
            return cand
    except Exception:  # noqa: BLE001 - ament_index is optional
        pass
    return here


def builtin_scenarios() -> dict[str, Path]:
    """Names of the shipped scenarios (the YAML files directly in config/)."""
    return {p.stem: p for p in sorted(config_dir().glob("*.yaml"))}
