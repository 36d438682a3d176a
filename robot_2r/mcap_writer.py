"""A rosbag2 bag writer whose per-message cost is an append: :class:`BagWriter`, rosbags'
``Writer`` (same API, same ``metadata.yaml``) with :class:`McapStorage` as its MCAP storage.

rosbags' MCAP storage builds every message record as it comes (a ``BytesIO``, five integer
writes, ten buffer writes: about 8 us a message, and the bag recorder writes ten a step).
:class:`McapStorage` writes the same file, record for record and byte for byte (the
header's ``library`` string aside, which names this module): ``write`` only queues
(channel id, log time, bytes) and adds the record's size to the open chunk's; the records,
the chunk's message indexes and its times are made in one loop when the chunk is complete
(over 1 MiB, as rosbags closes it) or when a schema or channel is added in the middle of
one, and the chunk goes to the file as rosbags' does then. What the file holds at any time
is what rosbags' writer would have written by then: complete chunks, each written the
moment it closes, so ``robot-2r-recover`` rebuilds a bag cut short the same way, and a full
disk fails the ``write`` that closes a chunk, as with rosbags. On ``close`` the open chunk,
summary (schemas, channels, chunk indexes, metadata index, statistics, summary offsets) and
footer are written; the layout is rosbag2's MCAP profile (profile ``ros2``, schema encoding
``ros2msg``, message encoding ``cdr``, uncompressed chunks with message indexes).

Only uncompressed MCAP is written this way; SQLite3 bags go to rosbags' own storage.
test/test_mcap_writer.py holds the file to rosbags' byte for byte and reads it back with
rosbags and with the ``mcap`` library.
"""
from __future__ import annotations

import contextlib
import itertools
import os
import struct
from importlib.metadata import version
from pathlib import Path

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import CompressionMode, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

__all__ = ['BagWriter', 'CHUNK_SIZE', 'LIBRARY', 'McapStorage']

MAGIC = b'\x89MCAP0\r\n'
CHUNK_SIZE = 2 ** 20   # bytes of records after which a chunk is closed (rosbags': over 1 MiB)
LIBRARY = f'robot_2r.mcap_writer (rosbags-{version("rosbags")} layout)'
_NO_START = 2 ** 63 - 1
_MESSAGE = struct.Struct('<BQHIQQ')   # opcode, record length, channel, sequence, log, publish time
_MESSAGE_SIZE = _MESSAGE.size         # 31: the bytes of a message record before its data
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


def _string(text: str | bytes) -> bytes:
    raw = text.encode() if isinstance(text, str) else text
    return _U32.pack(len(raw)) + raw


def _record(opcode: int, body: bytes) -> bytes:
    return bytes((opcode,)) + _U64.pack(len(body)) + body


class McapStorage:
    """rosbags' storage-writer protocol (``add_msgtype``, ``add_connection``, ``write``,
    ``close``, ``abort``) for an uncompressed MCAP file ``<path>/<path.name>.mcap``, laid
    out as rosbags' ``McapWriter`` lays it out (module doc). ``library`` is the header's
    writer name."""

    def __init__(self, path: Path, compression: CompressionMode, library: str = LIBRARY) -> None:
        if compression != CompressionMode.NONE:
            raise WriterError(f'{type(self).__name__} writes uncompressed MCAP only, not {compression.name}')
        self.path = path / f'{path.name}.mcap'
        self._file = self.path.open('xb', buffering=0)
        self._pos = 0   # bytes of the file written in full
        self._emit(MAGIC + _record(0x01, _string('ros2') + _string(library)))
        self._schemas: dict[str, int] = {}     # message type -> schema id
        self._schema_records: list[bytes] = []
        self._channel_records: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self.channel_stats: dict[int, int] = {}  # channel id -> messages written
        self.message_start_time = _NO_START
        self.message_end_time = 0
        self._new_chunk()

    def _emit(self, data: bytes) -> None:
        """Append ``data`` to the file, all of it or nothing: a write that fails (a full
        disk, a file size limit) is cut off again, so the file ends after the last whole
        record written (robot-2r-recover reads such a file), and the error is raised."""
        view, done = memoryview(data), 0
        try:
            while done < len(view):
                done += self._file.write(view[done:])
        except OSError:
            with contextlib.suppress(OSError):
                os.ftruncate(self._file.fileno(), self._pos)
                self._file.seek(self._pos)
            raise
        self._pos += done

    def _new_chunk(self) -> None:
        self._buffer = bytearray()   # the open chunk's records made so far
        self._queued: list[tuple[int, int, bytes]] = []  # (channel, log time, data) not made yet
        self._size = 0               # the open chunk's bytes, made and queued
        self._index: dict[int, list[int]] = {}  # channel -> [time, offset, time, offset, ...]
        self._start, self._end = _NO_START, 0

    def add_msgtype(self, connection) -> None:
        """The schema record of ``connection.msgtype`` (ros2msg, or ros2idl), into the chunk."""
        schema_id = len(self._schemas) + 1
        self._schemas[connection.msgtype] = schema_id
        encoding = 'ros2msg' if connection.msgdef.format == MessageDefinitionFormat.MSG else 'ros2idl'
        record = _record(0x03, _U16.pack(schema_id) + _string(connection.msgtype) + _string(encoding)
                         + _string(connection.msgdef.data))
        self._schema_records.append(record)
        self._append(record)

    def add_connection(self, connection, offered_qos_profiles: str) -> None:
        """The channel record of ``connection`` (message encoding, offered QoS), into the chunk."""
        metadata = _string('offered_qos_profiles') + _string(offered_qos_profiles)
        record = _record(0x04, _U16.pack(connection.id) + _U16.pack(self._schemas[connection.msgtype])
                         + _string(connection.topic) + _string(connection.ext.serialization_format)
                         + _string(metadata))
        self._channel_records.append(record)
        self.channel_stats[connection.id] = 0
        self._append(record)

    def _append(self, record: bytes) -> None:
        """A schema or channel record into the open chunk, after what is queued."""
        self._buffer, self._index, self._start, self._end = self._render()
        self._queued = []
        self._buffer += record
        self._size = len(self._buffer)

    def write(self, connection, timestamp: int, data: bytes) -> None:
        """The protocol's write: :meth:`add` of ``connection.id``."""
        self.add(connection.id, timestamp, data)

    def add(self, channel: int, timestamp: int, data: bytes) -> None:
        """Queue one message (log and publish time ``timestamp``, ns); the chunk is written
        once it holds over CHUNK_SIZE bytes. Should that write fail (an OSError of the
        file: a full disk), the message is not in the bag and the error is raised."""
        self._queued.append((channel, timestamp, data))
        self._size += _MESSAGE_SIZE + len(data)
        if self._size > CHUNK_SIZE:
            try:
                self.close_chunk()
            except BaseException:
                self._queued.pop()
                self._size -= _MESSAGE_SIZE + len(data)
                raise

    def _render(self) -> tuple[bytearray, dict[int, list[int]], int, int]:
        """The open chunk with its queued messages made into records: (its records, its
        index: channel -> [log time, offset in the chunk, ...], first and last log time),
        the chunk itself unchanged."""
        queued = self._queued
        if not queued:
            return self._buffer, self._index, self._start, self._end
        pack = _MESSAGE.pack
        records = [pack(0x05, 22 + len(data), channel, 0, timestamp, timestamp) + data
                   for channel, timestamp, data in queued]
        offsets = itertools.accumulate(map(len, records), initial=len(self._buffer))
        index = {channel: list(entries) for channel, entries in self._index.items()}
        for (channel, timestamp, _), offset in zip(queued, offsets):
            entries = index.get(channel)
            if entries is None:
                entries = index[channel] = []
            entries += (timestamp, offset)
        times = [t for _, t, _ in queued]
        return (self._buffer + b''.join(records), index,
                min(self._start, min(times)), max(self._end, max(times)))

    def close_chunk(self) -> None:
        """Write the open chunk and its message indexes (one write: all or nothing), and
        keep its chunk index. Should the write fail, the chunk stays open as it was (the
        next ``add`` tries again) and the error is raised."""
        chunk, index, start, end = self._render()
        head = struct.pack('<QQQI', start, end, len(chunk), 0) + _string('') + _U64.pack(len(chunk))
        chunk_start = self._pos
        chunk_end = chunk_start + 9 + len(head) + len(chunk)
        offsets, indexes, at = [], [], chunk_end
        for channel, entries in index.items():
            offsets.append(_U16.pack(channel) + _U64.pack(at))
            body = _U16.pack(channel) + _U32.pack(len(entries) * 8) + struct.pack(f'<{len(entries)}Q', *entries)
            indexes.append(_record(0x07, body))
            at += 9 + len(body)
        self._emit(b''.join([bytes((0x06,)), _U64.pack(len(head) + len(chunk)), head, chunk, *indexes]))
        for channel, entries in index.items():
            self.channel_stats[channel] += len(entries) // 2
        self._chunk_indexes.append(
            struct.pack('<QQQQI', start, end, chunk_start, chunk_end - chunk_start, len(offsets) * 10)
            + b''.join(offsets) + _U64.pack(at - chunk_end) + _string('') + _U64.pack(len(chunk))
            + _U64.pack(len(chunk)))
        self.message_start_time = min(self.message_start_time, start)
        self.message_end_time = max(self.message_end_time, end)
        self._new_chunk()

    def close(self, version: int, metadata: str) -> None:  # noqa: ARG002 - the protocol's
        """Write the open chunk, then the metadata record, the summary and the footer
        (rosbags' order and offsets) in one write, and close the file. Should a write fail,
        the file keeps its whole chunks and the error is raised (``abort`` closes it)."""
        if self._size:
            self.close_chunk()
        parts: list[bytes] = []
        at = self._pos

        def put(record: bytes) -> int:
            nonlocal at
            parts.append(record)
            at += len(record)
            return at
        metadata_start = at
        serialized = _string('serialized_metadata') + _string(metadata)
        metadata_end = put(_record(0x0C, _string('rosbag2') + _string(serialized)))
        schema_start = put(_record(0x0F, _U32.pack(0)))
        channel_start = put(b''.join(self._schema_records))
        chunk_start = put(b''.join(self._channel_records))
        metadata_index_start = put(b''.join(_record(0x08, index) for index in self._chunk_indexes))
        statistics_start = put(_record(0x0D, _U64.pack(metadata_start) + _U64.pack(metadata_end - metadata_start)
                                       + _string('rosbag2')))
        stats = sorted(self.channel_stats.items())
        summary_offsets_start = put(_record(0x0B, struct.pack(
            '<QHIIIIQQI', sum(self.channel_stats.values()), len(self._schemas), len(self._channel_records), 0, 1,
            len(self._chunk_indexes), self.message_start_time, self.message_end_time, len(stats) * 10)
            + b''.join(_U16.pack(c) + _U64.pack(n) for c, n in stats)))
        groups = [(0x03, schema_start, channel_start), (0x04, channel_start, chunk_start),
                  (0x08, chunk_start, metadata_index_start), (0x0D, metadata_index_start, statistics_start),
                  (0x0B, statistics_start, summary_offsets_start)]
        for opcode, first, after in groups:
            if first != after or opcode in (0x0D, 0x0B):
                put(_record(0x0E, bytes((opcode,)) + _U64.pack(first) + _U64.pack(after - first)))
        put(_record(0x02, _U64.pack(schema_start) + _U64.pack(summary_offsets_start) + _U32.pack(0)) + MAGIC)
        self._emit(b''.join(parts))
        self._file.close()

    def abort(self) -> None:
        """Close the file without summary and footer."""
        self._file.close()

    def counts(self) -> dict[int, int]:
        """Messages per channel id so far, the open chunk's included."""
        counts = dict(self.channel_stats)
        for channel, entries in self._index.items():
            counts[channel] += len(entries) // 2
        for channel, _, _ in self._queued:
            counts[channel] += 1
        return counts

    def span(self) -> tuple[int, int]:
        """(first, last) message time so far (ns); (2**63 - 1, 0) before the first."""
        times = [t for _, t, _ in self._queued]
        return (min(self.message_start_time, self._start, *(min(times),) if times else ()),
                max(self.message_end_time, self._end, *(max(times),) if times else ()))


class BagWriter(Writer):
    """rosbags' ``Writer`` whose MCAP storage is :class:`McapStorage`: the same calls, the
    same bag. ``write`` of an MCAP bag is an append (module doc): the per-connection counts
    and the time span that ``metadata.yaml`` reports are taken from the storage at
    ``close``."""

    STORAGE_PLUGINS = {StoragePlugin.SQLITE3: Sqlite3Writer, StoragePlugin.MCAP: McapStorage}

    def write(self, connection, timestamp: int, data: bytes) -> None:
        """Write one message (log time ``timestamp``, ns) of a connection of this bag."""
        storage = self.storage
        if isinstance(storage, McapStorage) and connection.owner is self:
            storage.add(connection.id, timestamp, data)
        else:
            super().write(connection, timestamp, data)

    def close(self) -> None:
        """Write what is queued, the summary and footer, and ``metadata.yaml``."""
        storage = self.storage
        if isinstance(storage, McapStorage):
            self.counts.update(storage.counts())
            self.min_timestamp, self.max_timestamp = storage.span()
        super().close()
