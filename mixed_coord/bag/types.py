"""The message types of a mixed_coord bag, as a rosbags typestore (no rclpy).

:func:`make_typestore` returns a ``Stores.ROS2_JAZZY`` typestore (std_msgs,
geometry_msgs, nav_msgs, rosgraph_msgs/msg/Clock, ...) with the
``mixed_coord_msgs`` interfaces registered from their ``.msg`` sources with
``get_types_from_msg``. rosbags derives the same RIHS01 type hash from the
``.msg`` text as rosidl does at build time (test/bag checks it against the
installed ``share/mixed_coord_msgs/msg/*.json``), so bags written with these
definitions match the live topics of the ROS graph.

A typestore is a mutable object; each writer and reader builds its own
(about 0.15 s) instead of sharing a module-level one.
"""

from __future__ import annotations

import sys
from pathlib import Path

MSG_PACKAGE = "mixed_coord_msgs"


def msg_dir() -> Path:
    """The folder holding ``TrackingError.msg`` and its siblings.

    Looked up in this order: the source tree (``msg_defs/mixed_coord_msgs/msg``
    next to the package, also for an editable install);
    ``<prefix>/share/mixed_coord/msg_defs/mixed_coord_msgs/msg`` (installed by
    setup.py's data_files); the ament index's share folder of ``mixed_coord``;
    finally the interface package's own ``<prefix>/share/mixed_coord_msgs/msg``.

    Raises
    ------
    FileNotFoundError
        If none of them holds the .msg files.
    """
    rel = Path("msg_defs") / MSG_PACKAGE / "msg"
    cands = [Path(__file__).resolve().parents[2] / rel, Path(sys.prefix) / "share" / "mixed_coord" / rel]
    try:  # a colcon / system ROS install
        from ament_index_python.packages import get_package_share_directory

        cands.append(Path(get_package_share_directory("mixed_coord")) / rel)
    except Exception:  # noqa: BLE001 - ament_index is optional, the package may be unindexed
        pass
    cands.append(Path(sys.prefix) / "share" / MSG_PACKAGE / "msg")
    for c in cands:
        if (c / "TrackingError.msg").is_file():
            return c
    raise FileNotFoundError(
        f"the {MSG_PACKAGE} .msg files were not found; looked in: " + ", ".join(str(c) for c in cands)
    )


def custom_msg_types(folder: Path | None = None) -> dict:
    """rosbags type definitions of every ``*.msg`` in ``folder`` (default :func:`msg_dir`).

    Returns
    -------
    dict
        ``{'mixed_coord_msgs/msg/Name': definition}``, as ``get_types_from_msg`` gives.
    """
    from rosbags.typesys import get_types_from_msg

    folder = msg_dir() if folder is None else Path(folder)
    types: dict = {}
    for path in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{MSG_PACKAGE}/msg/{path.stem}"))
    return types


def make_typestore():
    """A fresh ROS 2 Jazzy typestore with the mixed_coord_msgs types registered.

    Returns
    -------
    rosbags.typesys.store.Typestore
    """
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(custom_msg_types())
    return store


def register_definitions(store, msgtype: str, msgdef: str) -> None:
    """Register a bag's embedded ``ros2msg`` definition of ``msgtype`` if ``store`` lacks it.

    Lets a reader decode types that are neither standard nor ours (a bag
    recorded with extra topics). Types already known are left untouched, so
    a bag can never redefine ours.
    """
    if msgtype in store.types or not msgdef:
        return
    from rosbags.typesys import get_types_from_msg

    new = {k: v for k, v in get_types_from_msg(msgdef, msgtype).items() if k not in store.types}
    store.register(new)


def message_definition(store, msgtype: str) -> tuple[str, str]:
    """(``ros2msg`` schema text with the embedded dependency definitions, RIHS01 hash) of ``msgtype``.

    The text is what rosbag2 stores as an MCAP schema: the type's own fields,
    then each dependency after a line of 80 ``=`` and ``MSG: pkg/Name``.

    Raises
    ------
    KeyError
        If the typestore does not know ``msgtype``.
    """
    if msgtype not in store.types:
        raise KeyError(msgtype)
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)
