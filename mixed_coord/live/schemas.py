"""``ros2msg`` schemas of live topics: the same text the bag writer puts into its MCAP files (no rclpy).

A Foxglove client decodes a ``cdr`` channel with its ``ros2msg`` schema: the
type's own ``.msg`` text, then each dependency's after a line of 80 ``=`` and
``MSG: pkg/Name``. :func:`mixed_coord.bag.types.message_definition` already
produces exactly that for the bags (from rosbags' typestore); the live bridge
uses it too, so a live channel and a recorded one of the same type carry the
same schema.
"""

from __future__ import annotations

from pathlib import Path

from ..bag.types import message_definition, register_definitions


def ros2msg_schema(store, msgtype: str) -> str | None:
    """The ``ros2msg`` schema text of ``msgtype`` (``pkg/msg/Name``), or None if it is unknown.

    Parameters
    ----------
    store : rosbags Typestore
        :func:`mixed_coord.bag.types.make_typestore` (ROS 2 Jazzy's standard
        types and mixed_coord_msgs); a type it lacks is looked up in the
        installed ``share/<pkg>/msg/<Name>.msg`` and registered into it (its
        dependencies must be known already).
    msgtype : str

    Returns
    -------
    str or None
    """
    try:
        return message_definition(store, msgtype)[0]
    except KeyError:
        pass
    text = installed_msg_text(msgtype)
    if not text:
        return None
    try:
        register_definitions(store, msgtype, text)
        return message_definition(store, msgtype)[0]
    except Exception:  # noqa: BLE001 - a definition rosbags cannot parse, or with unknown dependencies
        return None


def installed_msg_text(msgtype: str) -> str | None:
    """The installed ``.msg`` file of ``pkg/msg/Name`` (ament index share folder), or None."""
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        return None
    try:
        from ament_index_python.packages import get_package_share_directory

        path = Path(get_package_share_directory(parts[0])) / "msg" / f"{parts[2]}.msg"
        return path.read_text(encoding="utf-8")
    except Exception:  # noqa: BLE001 - not installed, not indexed, unreadable
        return None
