"""Rebuild a bag whose recorder was killed before it could close it (SIGKILL, OOM, power).

rosbags writes an mcap bag as 1 MiB chunks and adds the summary, the footer and
``metadata.yaml`` only when it closes the bag; a recorder that dies without closing leaves
an mcap file that no rosbag2 reader opens (no footer, no metadata). What it wrote is still
there: every complete chunk holds its schemas, channels and messages. This module reads the
complete records of such a file with the ``mcap`` library, skips the torn tail, and writes
them to a fresh, closed bag at the same path (same file name, ``metadata.yaml`` and all), so
``rosbags`` / ``ros2 bag`` read it. Messages the recorder held in memory (the chunk it was
filling, at most 1 MiB: about a second of simulated time for the suite at 1 kHz) are lost.

``robot-2r-sim`` calls this itself when its recorder dies; by hand:

    python -m robot_2r.recover bags/free-20250101-120000
"""
from __future__ import annotations

import argparse
import io
import shutil
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

from robot_2r.errors import Robot2RError
from robot_2r.msgtypes import typestore

MAGIC = b'\x89MCAP0\r\n'
RECOVERED_KEY = 'robot_2r.recovered'
_CHUNK, _FOOTER, _DATA_END = 0x06, 0x02, 0x0F


@dataclass
class Recovered:
    path: Path
    messages: int
    counts: dict[str, int] = field(default_factory=dict)
    lost_bytes: int = 0           # bytes of the torn tail that were skipped


def record_spans(data: bytes):
    """(opcode, start, end) of each whole top-level record of an mcap file, in order,
    stopping at the first torn one. Reads only the record framing."""
    if not data.startswith(MAGIC):
        raise Robot2RError('not an mcap file (bad magic)')
    pos = len(MAGIC)
    while pos + 9 <= len(data):
        (length,) = struct.unpack_from('<Q', data, pos + 1)
        end = pos + 9 + length
        if end > len(data):
            return
        yield data[pos], pos, end
        if data[pos] == _FOOTER:
            return
        pos = end


def complete_prefix(data: bytes) -> tuple[int, bool]:
    """Where the whole records of an mcap file's data section end (at its DataEnd record
    when it has one), and whether the file is complete (it reaches a footer)."""
    end = len(MAGIC)
    for opcode, start, stop in record_spans(data):
        if opcode == _DATA_END:
            data_end = start
            complete = any(op == _FOOTER for op, _, _ in record_spans(data))
            return data_end, complete
        if opcode == _FOOTER:
            return start, True
        end = stop
    return end, False


def read_complete_records(data: bytes):
    """(channels {id: (topic, schema name)}, messages [(channel id, log time, bytes)]) of
    the whole records of a possibly torn mcap file."""
    from mcap.exceptions import EndOfFile, McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    end, _ = complete_prefix(data)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    messages: list[tuple[int, int, bytes]] = []
    reader = StreamReader(io.BytesIO(data[len(MAGIC):end]), skip_magic=True)
    try:
        for record in reader.records:
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, schemas.get(record.schema_id, ''))
            elif isinstance(record, Message):
                messages.append((record.channel_id, record.log_time, bytes(record.data)))
    except EndOfFile:
        pass  # the end of the whole records
    except (McapError, ValueError, struct.error) as err:
        raise Robot2RError(f'unreadable mcap record: {err}') from err
    return channels, messages


def recover_bag(bag: Path | str, *, custom_data: dict[str, str] | None = None,
                reason: str = 'the recorder died before closing the bag') -> Recovered:
    """Rewrite the unclosed mcap bag at ``bag`` as a closed, readable bag in place."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    bag = Path(bag)
    if (bag / 'metadata.yaml').is_file():
        raise Robot2RError(f'{bag}: has metadata.yaml already; nothing to recover')
    files = sorted(bag.glob('*.mcap'))
    if len(files) != 1:
        raise Robot2RError(f'{bag}: expected one .mcap file, found {len(files)}')
    data = files[0].read_bytes()
    end, _ = complete_prefix(data)
    channels, messages = read_complete_records(data)
    staging = bag.parent / f'.{bag.name}.recovering'
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    rebuilt = staging / bag.name          # the writer names its file after the folder
    store = typestore()
    counts: dict[str, int] = {}
    with Writer(rebuilt, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in (custom_data or {}).items():
            writer.set_custom_data(key, value)
        writer.set_custom_data(RECOVERED_KEY, f'{reason}; rebuilt from the complete chunks of '
                                              f'{files[0].name}, {len(data) - end} bytes of torn tail dropped')
        conns = {}
        for cid, (topic, msgtype) in sorted(channels.items()):
            conns[cid] = writer.add_connection(topic, msgtype, typestore=store)
            counts[topic] = 0
        for cid, ns, raw in messages:
            writer.write(conns[cid], ns, raw)
            counts[channels[cid][0]] += 1
    (staging / 'original').mkdir()
    for item in bag.iterdir():
        item.rename(staging / 'original' / item.name)
    for item in rebuilt.iterdir():
        item.rename(bag / item.name)
    shutil.rmtree(staging)
    return Recovered(path=bag, messages=len(messages), counts=counts, lost_bytes=len(data) - end)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m robot_2r.recover', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', help='bag folder whose metadata.yaml is missing')
    args = parser.parse_args(argv)
    try:
        result = recover_bag(args.bag)
    except (Robot2RError, OSError) as err:
        print(f'robot_2r.recover: error: {err}', file=sys.stderr)
        return 1
    print(f'{result.path}: recovered {result.messages} messages {result.counts} '
          f'({result.lost_bytes} bytes of torn tail dropped)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
