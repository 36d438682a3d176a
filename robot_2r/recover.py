"""robot-2r-recover: rebuild a damaged bag from the complete chunks of its mcap file.

Two kinds of damage: a recorder killed before it could close its bag (SIGKILL, OOM, power)
leaves an mcap file without summary, footer or ``metadata.yaml``; a bag copied or written
to a full disk can have its mcap cut short under an intact ``metadata.yaml``. Either way no
rosbag2 reader opens it (``File end magic is invalid``), but what was written is still there:
every complete 1 MiB chunk holds its schemas, channels and messages. This reads the complete
records with the ``mcap`` library, skips the torn tail, and writes them to a fresh, closed
bag at the same path (same file name, a new ``metadata.yaml``), so ``rosbags``,
``robot-2r-analyze`` and ``ros2 bag`` read it. An intact old ``metadata.yaml`` is kept aside
as ``metadata.yaml.before-recovery``, and its custom data (the run's configuration) is carried
over. What the torn tail held is lost: at most 1 MiB, about a second of simulated time for
the suite at 1 kHz. The line printed says how many steps survive.

    robot-2r-recover bags/free-20250101-120000

``robot-2r-sim`` does this itself when its recorder dies; ``python -m robot_2r.recover BAG``
is the same command.
"""
from __future__ import annotations

import argparse
import io
import shutil
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

from robot_2r import topics
from robot_2r.arguments import plain_help
from robot_2r.errors import Robot2RError
from robot_2r.mcap_writer import MAGIC
from robot_2r.msgtypes import typestore

RECOVERED_KEY = 'robot_2r.recovered'
KEPT_METADATA = 'metadata.yaml.before-recovery'
PROG = 'robot-2r-recover'
_CHUNK, _FOOTER, _DATA_END = 0x06, 0x02, 0x0F


@dataclass
class Recovered:
    path: Path
    messages: int
    counts: dict[str, int] = field(default_factory=dict)
    lost_bytes: int = 0           # bytes of the torn tail that were skipped
    steps_before: int | None = None  # /clock messages the kept-aside metadata.yaml counted
    last_s: float | None = None   # the last recovered message's time, s from the first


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


def _old_metadata(bag: Path) -> dict:
    """The bag's metadata.yaml as rosbag2 wrote it (its ``rosbag2_bagfile_information``),
    or {} when there is none or it is unreadable."""
    import yaml
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())
        return dict(info['rosbag2_bagfile_information'])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return {}


def _old_steps(info: dict) -> int | None:
    """The ``/clock`` messages the old metadata counted, or None."""
    for entry in info.get('topics_with_message_count') or ():
        try:
            if entry['topic_metadata']['name'] == topics.CLOCK:
                return int(entry['message_count'])
        except (KeyError, TypeError, ValueError):
            return None
    return None


def recover_bag(bag: Path | str, *, custom_data: dict[str, str] | None = None,
                reason: str = 'the recorder died before closing the bag') -> Recovered:
    """Rewrite the damaged mcap bag at ``bag`` as a closed, readable bag in place: one whose
    recorder died before writing the footer and metadata.yaml, or one whose mcap was cut
    short under an intact metadata.yaml (that file is kept aside as
    ``metadata.yaml.before-recovery`` and its custom data, the run's configuration, carried
    over). Raises Robot2RError when the bag is complete already or is no mcap bag."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    bag = Path(bag)
    if not bag.is_dir():
        raise Robot2RError(f'{bag}: no such bag folder' if not bag.exists() else f'{bag}: not a bag folder')
    files = sorted(bag.glob('*.mcap'))
    if len(files) != 1:
        raise Robot2RError(f'{bag}: expected one .mcap file, found {len(files)}')
    data = files[0].read_bytes()
    end, complete = complete_prefix(data)
    old = _old_metadata(bag) if (bag / 'metadata.yaml').is_file() else None
    if old is not None and complete:
        raise Robot2RError(f'{bag}: {files[0].name} is complete and has its metadata.yaml; nothing to recover')
    if old:
        custom_data = {**(old.get('custom_data') or {}), **(custom_data or {})}
        reason = f'{files[0].name} was cut short ({len(data)} bytes), metadata.yaml intact'
    channels, messages = read_complete_records(data)
    staging = bag.parent / f'.{bag.name}.recovering'
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    rebuilt = staging / bag.name          # the writer names its file after the folder
    store = typestore()
    counts: dict[str, int] = {}
    with Writer(rebuilt, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in (custom_data or {}).items():
            if key != RECOVERED_KEY:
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
    if old is not None:
        (bag / 'metadata.yaml').rename(bag / KEPT_METADATA)
    files[0].unlink()
    for item in rebuilt.iterdir():
        item.rename(bag / item.name)
    shutil.rmtree(staging)
    return Recovered(path=bag, messages=len(messages), counts=counts, lost_bytes=len(data) - end,
                     steps_before=None if old is None else _old_steps(old),
                     last_s=max(ns for _, ns, _ in messages) * 1e-9 if messages else None)


def describe(result: Recovered) -> str:
    """What a recovery kept, in one line: steps (``/clock`` messages: t_0 .. t_n is n + 1)
    and messages."""
    steps = result.counts.get(topics.CLOCK, 0)
    of = '' if result.steps_before is None else f' of {result.steps_before}'
    kept = f'{result.path}: recovered {steps}{of} steps ({result.messages} messages'
    if result.last_s is not None:
        kept += f', t = 0 .. {result.last_s:.3f} s'
    return kept + f'); {result.lost_bytes} bytes of torn tail dropped'


def main(argv: list[str] | None = None) -> int:
    """robot-2r-recover BAG: 0 recovered, 2 not a recoverable bag (one line on stderr)."""
    parser = argparse.ArgumentParser(prog=PROG, description=plain_help(__doc__.split('\n\n')[0]),
                                     epilog='Exit codes: 0 recovered; 2 not a bag this can recover '
                                            '(complete already, not mcap, unreadable), in one line.')
    parser.add_argument('bag', metavar='BAG', help='bag folder whose .mcap was cut short or never closed')
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help 0, a usage error 2 (argparse printed it)
        return int(exc.code or 0)
    try:
        result = recover_bag(args.bag)
    except (Robot2RError, OSError) as err:
        print(f'{PROG}: error: {" ".join(str(err).split())}', file=sys.stderr)
        return 2
    print(describe(result))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
