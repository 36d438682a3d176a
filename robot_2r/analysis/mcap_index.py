"""Some topics of an MCAP bag read through its indexes: :func:`indexed_messages`.

rosbags' reader goes through every record of every chunk to yield the messages of the
topics asked for; a figure that needs two topics of a run's twelve (robot-2r-sim's RMS
tracking error) then reads six times what it uses. An MCAP file written with a summary
(chunk indexes) and message indexes, as rosbag2 and robot_2r.mcap_writer write it, says
where each channel's messages are in each chunk: this reads those records alone.

Only uncompressed chunks are read this way; for anything else (compressed chunks, no
summary, a chunk without message indexes, not MCAP) :func:`indexed_messages` returns None
and the caller reads the bag with rosbags. The layout read is the MCAP specification's
(https://mcap.dev/spec): records of an opcode byte, a u64 length and a body; the footer's
summary start; channel (0x04) and chunk index (0x08) records in the summary; a chunk
(0x06) holds message (0x05) records at the offsets its message indexes (0x07) list.
"""
from __future__ import annotations

import mmap
import struct
from collections.abc import Iterator
from pathlib import Path

from robot_2r.mcap_writer import MAGIC

__all__ = ['indexed_messages']

_HEAD = struct.Struct('<BQ')          # opcode, record length
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_CHUNK_INDEX = struct.Struct('<QQQQ')  # message start, end time, chunk start offset, length
_CHUNK_HEAD = struct.Struct('<QQQI')   # message start, end time, uncompressed size, crc
_ENTRY = struct.Struct('<QQ')          # a message index entry: log time, offset in the chunk
_MESSAGE = struct.Struct('<BQHIQQ')    # a message record up to its data


def _string(buf, at: int) -> tuple[bytes, int]:
    n = _U32.unpack_from(buf, at)[0]
    return bytes(buf[at + 4:at + 4 + n]), at + 4 + n


def _summary(buf) -> tuple[dict[int, str], list[tuple[int, dict[int, int]]]] | None:
    """The channels (id -> topic) and chunk indexes (chunk start offset, {channel: offset of
    its message index}) of an MCAP file, or None when it has no summary or a chunk is
    compressed."""
    size = len(buf)
    if size < 2 * len(MAGIC) + 29 or buf[:8] != MAGIC or buf[size - 8:] != MAGIC:
        return None
    opcode, length = _HEAD.unpack_from(buf, size - 37)
    summary_start = _U64.unpack_from(buf, size - 28)[0]
    if opcode != 0x02 or length != 20 or summary_start == 0:
        return None
    channels: dict[int, str] = {}
    chunks: list[tuple[int, dict[int, int]]] = []
    at, end = summary_start, size - 37
    while at < end:
        opcode, length = _HEAD.unpack_from(buf, at)
        body = at + 9
        if opcode == 0x04:
            topic, _ = _string(buf, body + 4)
            channels[_U16.unpack_from(buf, body)[0]] = topic.decode()
        elif opcode == 0x08:
            start = _CHUNK_INDEX.unpack_from(buf, body)[2]
            n = _U32.unpack_from(buf, body + 32)[0]
            offsets = {_U16.unpack_from(buf, i)[0]: _U64.unpack_from(buf, i + 2)[0]
                       for i in range(body + 36, body + 36 + n, 10)}
            compression, _ = _string(buf, body + 36 + n + 8)
            if compression:
                return None
            chunks.append((start, offsets))
        at = body + length
    return channels, chunks


def _chunk_messages(buf, start: int, indexes: dict[int, int], wanted: dict[int, str]):
    """(topic, log time, data) of the wanted channels' messages in the chunk at ``start``
    (a channel's message index lists all of them; a channel not in ``indexes`` has none
    there), in log-time order (file order between equal times)."""
    _, at = _string(buf, start + 9 + _CHUNK_HEAD.size)  # (compression: none, _summary saw)
    records = at + 8                   # after the records' byte length
    found = []
    for channel, index_at in indexes.items():
        topic = wanted.get(channel)
        if topic is None:
            continue
        n = _U32.unpack_from(buf, index_at + 11)[0]
        first = index_at + 15
        found += [(t, offset, topic) for t, offset in _ENTRY.iter_unpack(buf[first:first + n])]
    found.sort()
    for t, offset, topic in found:
        at = records + offset
        length = _MESSAGE.unpack_from(buf, at)[1]
        yield topic, t, bytes(buf[at + _MESSAGE.size:at + 9 + length])


def indexed_messages(path: str | Path, topics) -> Iterator[tuple[str, int, bytes]] | None:
    """The messages of ``topics`` in the MCAP file at ``path`` as (topic, log time ns, CDR
    bytes), chunk by chunk, each chunk's in log-time order; None when the file cannot be
    read through its indexes (module doc). Memory: the file is mapped, one chunk's
    messages are held at a time."""
    with open(path, 'rb') as f:
        try:
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:  # an empty file
            return None
    try:
        found = _summary(buf)
    except (struct.error, IndexError, UnicodeDecodeError):
        found = None
    if found is None:
        buf.close()
        return None
    channels, chunks = found
    if any(not offsets for _, offsets in chunks):
        buf.close()
        return None  # a chunk without message indexes (or without messages): not told apart
    names = set(topics)
    wanted = {channel: topic for channel, topic in channels.items() if topic in names}

    def messages():
        try:
            for start, offsets in chunks:
                yield from _chunk_messages(buf, start, offsets, wanted)
        finally:
            buf.close()
    return messages()
