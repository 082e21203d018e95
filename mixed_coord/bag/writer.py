"""A crash-safe rosbag2 writer: a bag folder with ``metadata.yaml`` and one MCAP file.

The bag is what ``ros2 bag record -s mcap`` writes in Jazzy, so Foxglove,
rosbags (``rosbags.rosbag2.Reader``, ``AnyReader``), ``ros2 bag`` and
``mcap`` + mcap-ros2-support all read it:

- ``<bag>/<bag>_0.mcap``: profile ``ros2``, messages in ROS 2 CDR
  (``message_encoding`` ``cdr``), one ``ros2msg`` schema per type whose text
  embeds every dependency's definition, channel metadata
  ``offered_qos_profiles`` (YAML text) and ``topic_type_hash`` (RIHS01);
  a ``rosbag2`` metadata record at close, as rosbag2 writes it.
- ``<bag>/metadata.yaml``: rosbag2 metadata version 9 (storage ``mcap``,
  topics with types, ``serialization_format: cdr``, ``offered_qos_profiles``
  as a list of mappings, ``type_description_hash``, message counts, start,
  duration, ``custom_data``, ``ros_distro: jazzy``).

Crash safety (a writer killed with SIGKILL loses at most its last chunk):
messages go into small MCAP chunks that are closed and handed to the
operating system every ``flush_interval_s`` seconds (and every
``flush_every_messages`` messages or ``chunk_size_bytes`` bytes, if
given); ``metadata.yaml`` is written at open and rewritten atomically after
such flushes (at most every ``metadata_interval_s``) and at close. A killed
writer leaves an MCAP without summary and footer: rosbags' reader refuses it,
:func:`mixed_coord.bag.reader.open_bag` reads it with mcap's stream reader
and ignores the truncated tail. rosbags' own ``Writer`` is not used because
it writes ``metadata.yaml`` only at close and closes chunks at 1 MiB.

Nothing here imports rclpy: ``write`` takes the serialised CDR bytes an
rclpy ``raw=True`` subscription delivers.
"""

from __future__ import annotations

import copy
import functools
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from .. import __version__
from ..core.io import atomic_write_text
from .mcap_fast import FastMessages
from .types import make_typestore, message_definition

#: PyYAML's safe dumper, libyaml's where PyYAML was built with it: the same text, about 4 times faster (a
#: 16-robot bag's metadata.yaml: 68 -> 18 ms), which a supervisor rewriting it during a run feels
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _yaml_text(data, **kw) -> str:
    """``yaml.safe_dump(data, **kw)``, by :data:`_DUMPER`."""
    return yaml.dump(data, Dumper=_DUMPER, **kw)


ROSBAG2_VERSION = 9
ROS_DISTRO = "jazzy"
DEFAULT_CHUNK_SIZE_BYTES = 256 * 1024
DEFAULT_FLUSH_INTERVAL_S = 0.5
#: metadata.yaml is rewritten at most once per this many times the duration of its last rewrite
METADATA_COST_RATIO = 50

_RELIABILITY = ("reliable", "best_effort", "system_default", "best_available")
_DURABILITY = ("volatile", "transient_local", "system_default", "best_available")
_HISTORY = ("keep_last", "keep_all", "system_default")
_LIVELINESS = ("automatic", "manual_by_topic", "system_default", "best_available")


def qos_profile(
    reliability: str = "reliable", durability: str = "volatile", history: str = "keep_last", depth: int = 10
) -> dict:
    """One offered QoS profile as rosbag2 (metadata version 9) writes it.

    Durations (deadline, lifespan, liveliness lease) are infinite, written as
    rosbag2 writes RMW_DURATION_INFINITE: ``{sec: 9223372036, nsec: 854775807}``.

    Returns
    -------
    dict
        history, depth, reliability, durability, deadline, lifespan, liveliness,
        liveliness_lease_duration, avoid_ros_namespace_conventions.
    """
    for name, value, allowed in (
        ("reliability", reliability, _RELIABILITY),
        ("durability", durability, _DURABILITY),
        ("history", history, _HISTORY),
    ):
        if value not in allowed:
            raise ValueError(f"QoS {name} {value!r}: must be one of {', '.join(allowed)}")
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
        raise ValueError(f"QoS depth {depth!r}: must be an integer >= 0")
    inf = {"sec": 9223372036, "nsec": 854775807}
    return {
        "history": history,
        "depth": depth,
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(inf),
        "lifespan": dict(inf),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(inf),
        "avoid_ros_namespace_conventions": False,
    }


def qos_profiles_yaml(
    reliability: str = "reliable", durability: str = "volatile", history: str = "keep_last", depth: int = 10
) -> str:
    """YAML text of a one-profile list (:func:`qos_profile`), for ``add_topic(qos_profile_yaml=...)``."""
    return _dump_qos([qos_profile(reliability, durability, history, depth)])


def _dump_qos(profiles: list) -> str:
    return _yaml_text(profiles, sort_keys=False, default_flow_style=False).strip()


def _normalise_qos(spec) -> list:
    """A list of full profile mappings from YAML text, a list of mappings, or None (default profile)."""
    if spec is None:
        return [qos_profile()]
    items = yaml.safe_load(spec) if isinstance(spec, str) else spec
    if items is None:
        return []
    if isinstance(items, dict):
        items = [items]
    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        raise ValueError(f"offered QoS profiles must be a YAML list of mappings, got {spec!r}")
    out = []
    for item in items:
        base = qos_profile()
        unknown = set(item) - set(base)
        if unknown:
            raise ValueError(f"unknown QoS keys {sorted(unknown)}; allowed: {', '.join(base)}")
        base.update(item)
        for key in ("reliability", "durability", "history", "liveliness"):
            if isinstance(base[key], str):
                base[key] = base[key].lower()
        out.append(base)
    return out


def _locked(method):
    """Run a BagWriter method under the writer's lock."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)

    return wrapper


@dataclass(frozen=True)
class TopicHandle:
    """A topic added to a :class:`BagWriter` (pass it to ``write`` to skip the name lookup).

    Attributes
    ----------
    topic : str
    msgtype : str
        e.g. ``nav_msgs/msg/Odometry``.
    channel_id : int
        The MCAP channel id.
    type_hash : str
        RIHS01 hash of the type.
    qos_yaml : str
        The offered QoS profiles as YAML text (what the MCAP channel stores).
    """

    topic: str
    msgtype: str
    channel_id: int
    type_hash: str
    qos_yaml: str


class BagWriter:
    """Write a rosbag2 bag (MCAP storage) that survives the writer being killed.

    Parameters
    ----------
    path : str or Path
        The bag folder; it must not exist or be empty.
    chunk_size_bytes : int
        A chunk is closed when its uncompressed size exceeds this.
    flush_interval_s : float
        A chunk is closed and flushed to the OS at the first write this long
        after the previous flush (and by :meth:`maybe_flush`); ``None`` disables it.
    flush_every_messages : int, optional
        Also close the chunk after this many messages.
    metadata_interval_s : float, optional
        ``metadata.yaml`` is rewritten after a flush if this long has passed
        since its last rewrite; default ``flush_interval_s``.
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression.
    fsync : bool
        Also ``fsync`` the MCAP at every flush (survives power loss, not just a
        killed process; costs a few ms per flush).
    custom_data : dict of str to str, optional
        rosbag2 ``custom_data`` (see :meth:`set_custom_data`).
    typestore : rosbags Typestore, optional
        Default :func:`mixed_coord.bag.types.make_typestore`.
    clock : callable, optional
        Monotonic clock in seconds for the flush intervals (tests).

    Notes
    -----
    Thread-safe (one lock per writer), so callbacks of a multi-threaded
    executor may share it. Without incoming messages nothing is flushed by
    itself; a node can call :meth:`maybe_flush` from a timer.
    """

    def __init__(
        self,
        path,
        *,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        flush_interval_s: float | None = DEFAULT_FLUSH_INTERVAL_S,
        flush_every_messages: int | None = None,
        metadata_interval_s: float | None = None,
        compression: str = "zstd",
        fsync: bool = False,
        custom_data: dict | None = None,
        typestore=None,
        clock=time.monotonic,
    ):
        from mcap.writer import CompressionType, Writer

        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in comp:
            raise ValueError(f"compression {compression!r}: must be one of {', '.join(comp)}")
        if chunk_size_bytes <= 0:
            raise ValueError("chunk_size_bytes must be > 0")
        if flush_every_messages is not None and flush_every_messages < 1:
            raise ValueError("flush_every_messages must be >= 1 (or None)")
        self._lock = threading.RLock()
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise FileExistsError(f"{self.path} exists and is not an empty folder; a bag is never overwritten")
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self.metadata_path = self.path / "metadata.yaml"
        self.compression = compression
        self._typestore = typestore if typestore is not None else make_typestore()
        self._flush_interval = flush_interval_s
        self._flush_every = flush_every_messages
        self._meta_interval = flush_interval_s if metadata_interval_s is None else metadata_interval_s
        self._fsync = fsync
        self._clock = clock
        self._custom = {}
        for k, v in (custom_data or {}).items():
            self.set_custom_data(k, v)
        self._topics: dict[str, TopicHandle] = {}
        self._schemas: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._qos: dict[str, list] = {}  # topic -> its offered QoS profiles, parsed once for metadata.yaml
        self._qos_forms: dict = {}  # QoS text as given -> (its normalised YAML, that parsed)
        self._meta_cost_s = 0.0  # how long the last metadata.yaml took to write
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._since_flush = 0
        self._flushed = 0
        self._closed = False
        self._fast = None  # FastMessages over the MCAP writer, False where it does not apply
        self._file = open(self.mcap_path, "xb")  # noqa: SIM115 - closed in close()
        try:
            self._mcap = Writer(self._file, chunk_size=chunk_size_bytes, compression=comp[compression])
            self._mcap.start(profile="ros2", library=f"mixed_coord {__version__} (mcap python writer)")
            self._file.flush()
            now = self._clock()
            self._last_flush = now
            self._last_meta = now
            self._write_metadata()
        except BaseException:
            self._file.close()
            raise

    # -- topics ---------------------------------------------------------------

    @_locked
    def add_topic(self, topic: str, msgtype: str, qos_profile_yaml=None) -> TopicHandle:
        """Declare a topic; returns its handle. Adding the same topic and type again returns the same handle.

        Parameters
        ----------
        topic : str
            Absolute topic name, e.g. ``/robot_1/odom``.
        msgtype : str
            ``pkg/msg/Name``; it must be known to the typestore (standard
            Jazzy types and mixed_coord_msgs are).
        qos_profile_yaml : str or list of dict, optional
            The offered QoS profiles, in rosbag2's format (:func:`qos_profiles_yaml`);
            default one reliable, volatile, keep-last-10 profile.

        Raises
        ------
        ValueError
            Unknown type, a topic already added with another type, or a bad QoS profile.
        """
        self._check_open()
        if not isinstance(topic, str) or not topic.startswith("/"):
            raise ValueError(f"topic {topic!r}: must be an absolute name starting with '/'")
        if topic in self._topics:
            h = self._topics[topic]
            if h.msgtype != msgtype:
                raise ValueError(f"topic {topic} was added with type {h.msgtype}, not {msgtype}")
            return h
        try:
            msgdef, type_hash = message_definition(self._typestore, msgtype)
        except KeyError:
            raise ValueError(
                f"unknown message type {msgtype!r} (not in the ROS 2 Jazzy typestore nor in mixed_coord_msgs)"
            ) from None
        key = qos_profile_yaml if isinstance(qos_profile_yaml, str) or qos_profile_yaml is None else None
        known = self._qos_forms.get(key) if key is not None else None
        if known is None:  # a bag's topics share a handful of profiles: each is checked and dumped once
            qos_yaml = _dump_qos(_normalise_qos(qos_profile_yaml))
            known = (qos_yaml, yaml.safe_load(qos_yaml) or [])
            if key is not None:
                self._qos_forms[key] = known
        qos_yaml = known[0]
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._mcap.register_schema(msgtype, "ros2msg", msgdef.encode("utf-8"))
        cid = self._mcap.register_channel(
            topic, "cdr", self._schemas[msgtype], {"offered_qos_profiles": qos_yaml, "topic_type_hash": type_hash}
        )
        h = TopicHandle(topic, msgtype, cid, type_hash, qos_yaml)
        self._topics[topic] = h
        self._counts[topic] = 0
        self._seq[cid] = 0
        self._qos[topic] = copy.deepcopy(known[1])  # one object per topic: YAML would alias a shared one
        return h

    @property
    def topics(self) -> dict:
        """Topic name -> :class:`TopicHandle` of every added topic."""
        return dict(self._topics)

    @_locked
    def set_custom_data(self, key: str, value: str) -> None:
        """Set one rosbag2 ``custom_data`` entry (strings only); written with the next metadata."""
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"custom_data takes str keys and values, got {key!r}: {value!r}")
        self._custom[key] = value

    # -- messages -------------------------------------------------------------

    @_locked
    def write(self, topic_or_handle, cdr_bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialised message.

        Parameters
        ----------
        topic_or_handle : str or TopicHandle
            A topic added with :meth:`add_topic`.
        cdr_bytes : bytes, bytearray or memoryview
            ROS 2 CDR with its 4-byte encapsulation header, e.g. what an rclpy
            ``raw=True`` subscription gives or ``rclpy.serialization.serialize_message``.
        log_time_ns : int
            Receive / record time (ns): the sample time t_k = k Ts in lock-step, the
            wall-clock receive time in real time (readers attribute messages to
            samples by their stamps, not by this); any monotone clock works for replay.
        publish_time_ns : int, optional
            Send time (ns); default ``log_time_ns``.
        """
        self._check_open()
        h = topic_or_handle if isinstance(topic_or_handle, TopicHandle) else self._topics.get(topic_or_handle)
        if h is None or self._topics.get(h.topic) is not h:
            raise KeyError(f"topic {getattr(topic_or_handle, 'topic', topic_or_handle)!r} was not added to this bag")
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f"log_time_ns must be >= 0, got {log_time_ns}")
        data = cdr_bytes if type(cdr_bytes) is bytes else bytes(cdr_bytes)
        if len(data) < 4:
            raise ValueError(f"{h.topic}: {len(data)} bytes cannot be a CDR message (it has a 4-byte header)")
        seq = self._seq[h.channel_id]
        publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        if self._fast is None:
            self._fast = FastMessages.of(self._mcap) or False
        if self._fast:
            self._fast.add(h.channel_id, log_time_ns, data, publish, seq)
        else:
            self._mcap.add_message(h.channel_id, log_time_ns, data, publish, seq)
        self._seq[h.channel_id] = seq + 1
        self._counts[h.topic] += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = log_time_ns if self._end_ns is None else max(self._end_ns, log_time_ns)
        self._since_flush += 1
        if self._flush_every is not None and self._since_flush >= self._flush_every:
            self.flush(metadata=self._meta_due())
        elif self._flush_interval is not None and self._clock() - self._last_flush >= self._flush_interval:
            self.flush(metadata=self._meta_due())

    def write_msg(self, topic: str, msg, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Serialise a rosbags message object with the topic's type and :meth:`write` it."""
        h = self._topics.get(topic) if isinstance(topic, str) else topic
        if h is None:
            raise KeyError(f"topic {topic!r} was not added to this bag")
        self.write(h, self._typestore.serialize_cdr(msg, h.msgtype), log_time_ns, publish_time_ns)

    @property
    def typestore(self):
        """The writer's rosbags typestore (``typestore.types[name]`` builds message objects)."""
        return self._typestore

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    @property
    def flushed_message_count(self) -> int:
        """Messages handed to the operating system by the last flush (they survive a killed process)."""
        return self._flushed

    def counts(self) -> dict:
        """Topic -> messages written so far."""
        return dict(self._counts)

    # -- flushing and closing -------------------------------------------------

    def _meta_due(self) -> bool:
        """Whether metadata.yaml is due: ``metadata_interval_s`` after its last rewrite, and at least
        :data:`METADATA_COST_RATIO` times as long as that rewrite took (a bag of thousands of topics
        spends a second on one; readers do not need it, and the final one is written at close)."""
        if self._meta_interval is None:
            return False
        wait = max(self._meta_interval, METADATA_COST_RATIO * self._meta_cost_s)
        return self._clock() - self._last_meta >= wait

    @_locked
    def maybe_flush(self) -> bool:
        """Flush if ``flush_interval_s`` has passed since the last flush; returns whether it did."""
        self._check_open()
        if self._flush_interval is None or self._clock() - self._last_flush < self._flush_interval:
            return False
        self.flush(metadata=self._meta_due())
        return True

    @_locked
    def flush(self, metadata: bool = True) -> None:
        """Close the open chunk, hand everything to the OS and (by default) rewrite ``metadata.yaml``."""
        self._check_open()
        self._mcap.flush()
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._since_flush = 0
        self._flushed = self.message_count
        self._last_flush = self._clock()
        if metadata:
            self._write_metadata()

    @_locked
    def close(self) -> None:
        """Finish the MCAP (summary, footer) and write the final ``metadata.yaml``; idempotent."""
        if self._closed:
            return
        try:
            self._mcap.add_metadata(
                "rosbag2",
                {"serialized_metadata": _yaml_text(self._metadata()["rosbag2_bagfile_information"], sort_keys=False)},
            )
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
            self._closed = True
        self._flushed = self.message_count
        self._write_metadata()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> bool:
        # Also on an exception: everything written so far is valid data, so finish the file.
        self.close()
        return False

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")

    # -- metadata.yaml --------------------------------------------------------

    def _metadata(self) -> dict:
        count = self.message_count
        start = self._start_ns if count else 0
        duration = (self._end_ns - self._start_ns) if count else 0
        topics = [
            {
                "topic_metadata": {
                    "name": h.topic,
                    "type": h.msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": self._qos[h.topic],
                    "type_description_hash": h.type_hash,
                },
                "message_count": self._counts[h.topic],
            }
            for h in self._topics.values()
        ]
        info = {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.mcap_path.name],
            "files": [
                {
                    "path": self.mcap_path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": dict(self._custom),
            "ros_distro": ROS_DISTRO,
        }
        return {"rosbag2_bagfile_information": info}

    def _write_metadata(self) -> None:
        t0 = self._clock()
        atomic_write_text(self.metadata_path, _yaml_text(self._metadata(), sort_keys=False))
        os.chmod(self.metadata_path, 0o644)  # the temporary file behind the atomic write is 0600
        self._last_meta = self._clock()
        self._meta_cost_s = self._last_meta - t0
