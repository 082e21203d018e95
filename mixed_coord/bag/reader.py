"""Read mixed_coord bags, also bags whose writer was killed (no MCAP summary or footer).

:func:`open_bag` yields ``(topic, msgtype, log_time_ns, message)`` with the
message decoded by rosbags' CDR deserialiser; :func:`bag_info` summarises a
bag. Both take a rosbag2 folder (``metadata.yaml`` + ``*.mcap``) or a bare
``.mcap`` file.

A finished MCAP file (footer present) is read through its index, in
log-time order. An unfinished one (the writer was killed) is read
sequentially with mcap's non-seeking ``StreamReader``, chunk CRCs checked, in
file order (= write order); the first record that is cut off or fails its CRC
ends the scan, so a truncated tail is ignored and everything before it is
kept. Its ``metadata.yaml`` may lag behind the data (it is rewritten
periodically); counts here come from the MCAP data itself.

Any path that is not a readable bag raises one :class:`ConfigError`
(the command line prints it and exits 2).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import yaml

from ..core.errors import ConfigError
from ..core.io import load_yaml
from ..core.topics import SCENARIO_TOPIC
from .types import make_typestore, register_definitions

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 37  # opcode 1 + length 8 + summary_start 8 + summary_offset_start 8 + crc 4 + magic 8


class BagMessage(NamedTuple):
    """One message of a bag.

    Attributes
    ----------
    topic : str
    msgtype : str
        ``pkg/msg/Name``.
    log_time_ns : int
        The MCAP log time (ns).
    message : object
        The rosbags message object, or the raw CDR bytes with ``raw=True``.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    message: object


@dataclass(frozen=True)
class BagFiles:
    """Where a bag's parts are: its folder, its MCAP files, its parsed ``metadata.yaml`` (or None)."""

    path: Path
    mcaps: tuple
    metadata: dict | None = field(default=None, compare=False)

    @property
    def custom_data(self) -> dict:
        info = (self.metadata or {}).get("rosbag2_bagfile_information") or {}
        return dict(info.get("custom_data") or {})


def bag_error(path, why: str) -> ConfigError:
    """The one error for an unreadable bag, naming it."""
    return ConfigError("BAG", str(path), why)


def resolve_bag(path) -> BagFiles:
    """Find a bag's MCAP file(s) and metadata.

    Parameters
    ----------
    path : str or Path
        A rosbag2 folder or a ``.mcap`` file.

    Raises
    ------
    ConfigError
        No such path, no MCAP file, or a file that is not MCAP.
    """
    p = Path(path)
    if p.is_file():
        if p.suffix != ".mcap":
            raise bag_error(p, "not a bag: give a rosbag2 folder (metadata.yaml + .mcap) or an .mcap file")
        files = (p,)
        meta = None
    elif p.is_dir():
        meta = _read_metadata(p / "metadata.yaml")
        listed = []
        info = (meta or {}).get("rosbag2_bagfile_information") or {}
        for name in info.get("relative_file_paths") or []:
            cand = p / Path(str(name)).name
            if cand.is_file() and cand.suffix == ".mcap":
                listed.append(cand)
        files = tuple(listed) or tuple(sorted(p.glob("*.mcap")))
        if not files:
            why = "the folder has no .mcap file" + ("" if meta else " and no metadata.yaml: not a bag")
            raise bag_error(p, why)
    else:
        raise bag_error(p, "no such bag (neither a rosbag2 folder nor an .mcap file)")
    for f in files:
        try:
            with open(f, "rb") as fh:
                magic = fh.read(8)
        except OSError as exc:
            raise bag_error(f, f"cannot be read ({exc.strerror or exc})") from None
        if magic != MCAP_MAGIC:
            raise bag_error(f, "not an MCAP file (bad magic bytes)" if magic else "the MCAP file is empty")
    return BagFiles(p, files, meta)


def _read_metadata(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None  # the MCAP data is the truth; metadata.yaml is a convenience
    return data if isinstance(data, dict) else None


def is_finished(mcap_path) -> bool:
    """True if the MCAP file ends with a footer record and the magic (its writer closed it)."""
    with open(mcap_path, "rb") as fh:
        fh.seek(0, 2)
        if fh.tell() < 8 + _FOOTER_SIZE + 8:
            return False
        fh.seek(-_FOOTER_SIZE, 2)
        tail = fh.read(_FOOTER_SIZE)
    return tail[-8:] == MCAP_MAGIC and tail[0] == 0x02


class _Scan:
    """Raw records of one MCAP file: (schema, channel, message) triples, plus what the scan saw."""

    def __init__(self, mcap_path: Path):
        self.path = mcap_path
        self.finished = is_finished(mcap_path)
        self.truncated = False
        self.channels: dict = {}
        self.schemas: dict = {}

    def messages(self, topics=None) -> Iterator[tuple]:
        topics = None if topics is None else set(topics)
        if self.finished:
            yield from self._indexed(topics)
        else:
            yield from self._streamed(topics)

    def _indexed(self, topics):
        from mcap.reader import make_reader

        with open(self.path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is not None:
                self.schemas.update(summary.schemas)
                self.channels.update(summary.channels)
            for schema, channel, message in reader.iter_messages(
                topics=None if topics is None else sorted(topics), log_time_order=True
            ):
                self.channels.setdefault(channel.id, channel)
                if schema is not None:
                    self.schemas.setdefault(schema.id, schema)
                yield schema, channel, message

    def _streamed(self, topics):
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        with open(self.path, "rb") as fh:
            records = StreamReader(fh, validate_crcs=True, record_size_limit=1 << 30).records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    return
                except Exception:  # noqa: BLE001 - any failure is the cut-off tail of a killed writer
                    self.truncated = True
                    return
                if isinstance(rec, Schema):
                    self.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    self.channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = self.channels.get(rec.channel_id)
                    if ch is None or (topics is not None and ch.topic not in topics):
                        continue
                    yield self.schemas.get(ch.schema_id), ch, rec


def _schema_text(schema) -> str:
    if schema is None or schema.encoding != "ros2msg":
        return ""
    return schema.data.decode("utf-8", errors="replace")


def open_bag(path, topics=None, *, raw: bool = False, typestore=None) -> Iterator[BagMessage]:
    """Iterate over the messages of a bag.

    Parameters
    ----------
    path : str or Path
        A rosbag2 folder or an ``.mcap`` file; an unfinished one is recovered.
    topics : iterable of str, optional
        Only these topics.
    raw : bool
        Yield the CDR bytes instead of decoded messages.
    typestore : rosbags Typestore, optional
        For decoding; default :func:`mixed_coord.bag.types.make_typestore`
        (plus any type defined only by the bag's own schemas).

    Yields
    ------
    BagMessage
        (topic, msgtype, log_time_ns, message), in log-time order for a
        finished file, in write order for a recovered one. Channels that are
        not CDR are skipped.

    Raises
    ------
    ConfigError
        The path is not a readable bag.
    """
    from mcap.exceptions import McapError

    files = resolve_bag(path)
    store = None if raw else (typestore if typestore is not None else make_typestore())
    registered: set = set()
    for f in files.mcaps:
        scan = _Scan(f)
        try:
            for schema, channel, message in scan.messages(topics):
                if channel.message_encoding != "cdr" or schema is None:
                    continue
                msgtype = schema.name
                if raw:
                    yield BagMessage(channel.topic, msgtype, message.log_time, message.data)
                    continue
                if msgtype not in registered:
                    register_definitions(store, msgtype, _schema_text(schema))
                    registered.add(msgtype)
                yield BagMessage(channel.topic, msgtype, message.log_time, store.deserialize_cdr(message.data, msgtype))
        except ConfigError:
            raise
        except (OSError, ValueError, KeyError, struct.error, McapError) as exc:
            if isinstance(exc, OSError) or not scan.finished:
                raise bag_error(f, f"cannot be read ({exc.__class__.__name__}: {exc})") from None
            raise bag_error(f, f"the MCAP file is damaged ({exc.__class__.__name__}: {exc})") from None


def read_scenario_text(path) -> str | None:
    """The scenario YAML recorded on ``/mixed_coord/scenario`` (the first message), or None."""
    for msg in open_bag(path, topics=[SCENARIO_TOPIC]):
        return msg.message.data
    return None


def bag_info(path) -> dict:
    """What a bag holds.

    Returns
    -------
    dict
        ``path``; ``files`` (MCAP file names); ``finished`` (every file has
        its footer; False after a killed writer); ``truncated`` (a cut-off tail
        was ignored); ``message_count``; ``start_ns``, ``end_ns`` (log times,
        None if empty); ``duration_s``; ``topics``: list of {name, type, count,
        type_hash, offered_qos_profiles} sorted by name; ``custom_data``;
        ``rosbag2_version`` and ``metadata_message_count`` from
        ``metadata.yaml`` (None without one); ``scenario`` (its name, if recorded).
    """
    from mcap.reader import make_reader

    files = resolve_bag(path)
    counts: dict = {}
    types: dict = {}
    hashes: dict = {}
    qos: dict = {}
    start = end = None
    finished, truncated = True, False
    for f in files.mcaps:
        scan = _Scan(f)
        try:
            if scan.finished:
                with open(f, "rb") as fh:
                    summary = make_reader(fh).get_summary()
                stats = summary.statistics if summary is not None else None
                if stats is None:
                    raise ValueError("the finished MCAP file has no statistics record")
                chans, schemas = summary.channels, summary.schemas
                per = dict(stats.channel_message_counts)
                if stats.message_count:
                    start = stats.message_start_time if start is None else min(start, stats.message_start_time)
                    end = stats.message_end_time if end is None else max(end, stats.message_end_time)
            else:
                per = {}
                for _, ch, msg in scan.messages():
                    per[ch.id] = per.get(ch.id, 0) + 1
                    start = msg.log_time if start is None else min(start, msg.log_time)
                    end = msg.log_time if end is None else max(end, msg.log_time)
                chans, schemas = scan.channels, scan.schemas
                finished, truncated = False, truncated or scan.truncated
        except (OSError, ValueError) as exc:
            raise bag_error(f, f"cannot be read ({exc.__class__.__name__}: {exc})") from None
        for cid, ch in chans.items():
            schema = schemas.get(ch.schema_id)
            counts[ch.topic] = counts.get(ch.topic, 0) + per.get(cid, 0)
            types[ch.topic] = schema.name if schema is not None else ""
            hashes[ch.topic] = ch.metadata.get("topic_type_hash", "")
            qos[ch.topic] = yaml.safe_load(ch.metadata.get("offered_qos_profiles") or "[]") or []
    info = (files.metadata or {}).get("rosbag2_bagfile_information") or {}
    scen = None
    if SCENARIO_TOPIC in counts and counts[SCENARIO_TOPIC]:
        text = read_scenario_text(path)
        try:
            scen = (load_yaml(text) or {}).get("name") if text else None
        except (yaml.YAMLError, AttributeError):
            scen = None
    total = sum(counts.values())
    return {
        "path": str(files.path),
        "files": [f.name for f in files.mcaps],
        "finished": finished,
        "truncated": truncated,
        "message_count": total,
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9 if start is not None else 0.0,
        "topics": [
            {"name": t, "type": types[t], "count": counts[t], "type_hash": hashes[t], "offered_qos_profiles": qos[t]}
            for t in sorted(counts)
        ],
        "custom_data": files.custom_data,
        "rosbag2_version": info.get("version"),
        "metadata_message_count": info.get("message_count"),
        "scenario": scen,
    }


def format_info(info: dict) -> str:
    """``bag_info`` as the text ``mixed-coord bag info`` prints."""
    state = (
        "finished"
        if info["finished"]
        else (
            "NOT finished (writer did not close it; recovered"
            + (", truncated tail ignored)" if info["truncated"] else ")")
        )
    )
    lines = [f"bag:       {info['path']}  ({', '.join(info['files'])}; {state})"]
    if info.get("scenario"):
        lines.append(f"scenario:  {info['scenario']}")
    if info["start_ns"] is not None:
        lines.append(
            f"time:      {info['start_ns'] * 1e-9:.9f} s .. {info['end_ns'] * 1e-9:.9f} s  "
            f"(duration {info['duration_s']:.9g} s)"
        )
    meta_n = info.get("metadata_message_count")
    lag = "" if meta_n is None or meta_n == info["message_count"] else f"  (metadata.yaml says {meta_n})"
    lines.append(f"messages:  {info['message_count']}{lag}")
    for k, v in sorted(info["custom_data"].items()):
        lines.append(f"custom:    {k} = {v}")
    w = max([len(t["name"]) for t in info["topics"]] + [5])
    wt = max([len(t["type"]) for t in info["topics"]] + [4])
    lines.append(f"{'topic':<{w}}  {'type':<{wt}}  {'count':>7}  {'rate (Hz)':>9}")
    for t in info["topics"]:
        dur = info["duration_s"]
        rate = (t["count"] - 1) / dur if t["count"] > 1 and dur > 0 else math.nan
        lines.append(
            f"{t['name']:<{w}}  {t['type']:<{wt}}  {t['count']:>7}  "
            + (f"{rate:>9.2f}" if math.isfinite(rate) else f"{'-':>9}")
        )
    return "\n".join(lines)
