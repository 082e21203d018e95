"""Appending messages to an mcap 1.6 ``Writer``'s open chunk without its per-message objects.

``mcap.writer.Writer.add_message`` builds a ``Message`` record object and writes
it field by field through ``struct.pack`` calls: about 18 µs a message, most of
what a supervisor that records a hundred messages per lock-step sample spends.
:class:`FastMessages` does exactly what that method does to the writer's state
(the file statistics, the chunk's time range, its message index, the record's
bytes, finishing the chunk once it is full) with one ``struct.pack``, so the
file is byte for byte the one ``add_message`` writes (a test writes both). It
applies only to the mcap version it was written against, with chunking on;
:meth:`FastMessages.of` returns None otherwise and the writer keeps using
``add_message``.
"""

from __future__ import annotations

import struct

#: the mcap release whose Writer internals this mirrors
MCAP_VERSION = "1.6.0"
#: a Message record's opcode and length, then channel id, sequence, log time, publish time (MCAP spec)
_HEADER = struct.Struct("<BQHIQQ")
_OPCODE_MESSAGE = 0x05
_FIELDS = 22


class FastMessages:
    """``add(channel_id, log_time, data, publish_time, sequence)`` = ``writer.add_message(...)``."""

    def __init__(self, writer):
        from mcap.records import MessageIndex

        self._writer = writer
        self._stats = writer._Writer__statistics
        self._chunk = writer._Writer__chunk_builder
        self._limit = writer._Writer__chunk_size
        self._finalize = writer._Writer__finalize_chunk
        self._index = MessageIndex

    @classmethod
    def of(cls, writer):
        """A fast path for ``writer``, or None where it does not apply (another mcap, no chunking)."""
        try:
            import mcap

            if getattr(mcap, "__version__", None) != MCAP_VERSION or writer._Writer__chunk_builder is None:
                return None
            fast = cls(writer)
            fast._chunk.record_writer._buffer.tell()
        except (AttributeError, ImportError):
            return None
        return fast

    def add(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        st = self._stats
        st.message_start_time = log_time if st.message_count == 0 else min(log_time, st.message_start_time)
        st.message_end_time = max(log_time, st.message_end_time)
        st.channel_message_counts[channel_id] += 1
        st.message_count += 1
        cb = self._chunk
        cb.message_start_time = log_time if cb.num_messages == 0 else min(cb.message_start_time, log_time)
        cb.message_end_time = max(cb.message_end_time, log_time)
        index = cb.message_indices.get(channel_id)
        if index is None:
            index = cb.message_indices[channel_id] = self._index(channel_id=channel_id, records=[])
        buf = cb.record_writer._buffer  # a new one after every chunk
        index.records.append((log_time, buf.tell()))
        cb.num_messages += 1
        buf.write(_HEADER.pack(_OPCODE_MESSAGE, _FIELDS + len(data), channel_id, sequence, log_time, publish_time))
        buf.write(data)
        if buf.tell() > self._limit:
            self._finalize()
