"""The supervisor's recording, behind one function so the bag writer can be swapped in one line.

The recorder is :class:`mixed_coord.bag.writer.BagWriter` (rosbag2 folder,
MCAP storage, crash safe: a killed supervisor leaves a readable bag). Its
interface, all the supervisor uses: ``add_topic(topic, msgtype,
qos_profile_yaml)``, ``write(topic, cdr_bytes, log_time_ns)``,
``set_custom_data(key, value)``, ``maybe_flush()``, ``close()``.
"""

from __future__ import annotations

from ..bag.writer import BagWriter, qos_profiles_yaml  # the one line to change for another writer

__all__ = ["open_recorder", "qos_yaml"]


#: the MCAP data is handed to the OS every FLUSH_S (a killed supervisor loses
#: at most that much); metadata.yaml, which readers do not need, less often
FLUSH_S = 0.5
METADATA_S = 5.0


def open_recorder(path, custom_data: dict | None = None):
    """A new bag folder at ``path`` (which must not exist or be empty)."""
    return BagWriter(path, custom_data=custom_data, flush_interval_s=FLUSH_S, metadata_interval_s=METADATA_S)


def qos_yaml(durability: str = "volatile", depth: int = 10) -> str:
    """The offered QoS of a recorded topic in rosbag2's format (reliable, keep last ``depth``)."""
    return qos_profiles_yaml(reliability="reliable", durability=durability, history="keep_last", depth=depth)
