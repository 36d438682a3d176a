"""robot_2r.mcap_writer against rosbags' own writer: the same messages give the same file,
byte for byte (with rosbags' header name), the same metadata.yaml, and, chunk by chunk,
the same bytes on disk while the bag is being written; with its own header name the bag
reads back message by message as rosbags' does, through rosbags and the mcap library's
indexed reader (summary, statistics, chunk and message indexes)."""
from __future__ import annotations

import ast
import random
import subprocess
import sys
from importlib.metadata import version

import pytest
import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from robot_2r import topics
from robot_2r.mcap_writer import CHUNK_SIZE, LIBRARY, BagWriter, McapStorage
from robot_2r.msgtypes import typestore

ROSBAGS = f'rosbags-{version("rosbags")}'
STEP_TOPICS = [topics.CLOCK, topics.JOINT_STATES, topics.TARGET_POSE, topics.EFFORT_COMMAND]


class _RosbagsNamed(McapStorage):
    def __init__(self, path, compression):
        super().__init__(path, compression, library=ROSBAGS)


class RosbagsNamedWriter(BagWriter):
    """BagWriter whose MCAP header names rosbags, as rosbags' writer does: the files must
    then be equal byte for byte."""
    STORAGE_PLUGINS = {**BagWriter.STORAGE_PLUGINS, StoragePlugin.MCAP: _RosbagsNamed}


def run_messages(seed: int = 7, steps: int = 6000):
    """A run's worth of (topic, ns, bytes): four step topics a step, payloads of varying
    length, a step-ahead stamp now and then (times not in order), and a topic whose
    connection is added in the middle of a chunk."""
    rng = random.Random(seed)
    out = []
    for k in range(steps):
        for topic in STEP_TOPICS:
            ns = k * 1_000_000 + (3_000_000 if rng.random() < 0.01 else 0)
            out.append((topic, ns, bytes(rng.getrandbits(8) for _ in range(rng.randrange(20, 200)))))
        if k in (1234, 4321):
            out.append((topics.PARAMETER_CHANGES, k * 1_000_000, b'\x00\x01\x00\x00' + bytes(40)))
    return out


def write_bag(cls, path, messages, custom=None):
    store = typestore()
    with cls(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in (custom or {}).items():
            writer.set_custom_data(key, value)
        conns = {t: writer.add_connection(t, topics.TYPES[t], typestore=store) for t in STEP_TOPICS}
        for topic, ns, data in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, topics.TYPES[topic], typestore=store)
            writer.write(conns[topic], ns, data)
    return path


def read_back(path):
    with Reader(path) as reader:
        conns = [(c.id, c.topic, c.msgtype, c.msgdef, c.digest, c.msgcount, c.ext) for c in reader.connections]
        messages = [(c.topic, ns, bytes(raw)) for c, ns, raw in reader.messages()]
        meta = (reader.message_count, reader.start_time, reader.end_time, reader.duration, reader.ros_distro)
    return conns, messages, meta


@pytest.mark.parametrize('count', [0, 1, 6000 * 4 + 2], ids=['empty', 'one', 'several-chunks'])
def test_the_file_and_metadata_are_rosbags_byte_for_byte(tmp_path, count):
    messages = run_messages()[:count]
    custom = {topics.BAG_CONFIG_KEY: '{"plant": {"dt": 0.001}}'}
    # (one bag name: metadata.yaml, also inside the mcap, names the file)
    ours = write_bag(RosbagsNamedWriter, tmp_path / 'ours' / 'bag', messages, custom)
    theirs = write_bag(Writer, tmp_path / 'theirs' / 'bag', messages, custom)
    mine, other = (ours / 'bag.mcap').read_bytes(), (theirs / 'bag.mcap').read_bytes()
    if count > 1:
        assert len(mine) > 2 * CHUNK_SIZE
    assert mine == other
    assert (ours / 'metadata.yaml').read_text() == (theirs / 'metadata.yaml').read_text()


def test_while_writing_the_file_holds_what_rosbags_would_have_written(tmp_path):
    """Chunk by chunk: after every message the bytes on disk (flushed) are rosbags'; so a
    bag cut short is the one rosbags' writer would leave, and robot-2r-recover reads it."""
    messages = run_messages(steps=5000)
    store = typestore()
    writers = [RosbagsNamedWriter(tmp_path / 'ours' / 'bag', version=9, storage_plugin=StoragePlugin.MCAP),
               Writer(tmp_path / 'theirs' / 'bag', version=9, storage_plugin=StoragePlugin.MCAP)]
    conns = []
    for writer in writers:
        writer.open()
        conns.append({t: writer.add_connection(t, topics.TYPES[t], typestore=store) for t in STEP_TOPICS})
    files = [tmp_path / 'ours' / 'bag' / 'bag.mcap', tmp_path / 'theirs' / 'bag' / 'bag.mcap']
    sizes = set()
    for i, (topic, ns, data) in enumerate(messages):
        for writer, conn in zip(writers, conns):
            if topic not in conn:
                conn[topic] = writer.add_connection(topic, topics.TYPES[topic], typestore=store)
            writer.write(conn[topic], ns, data)
        if i % 97 == 0 or i == len(messages) - 1:
            writers[1].storage.bio.flush()   # (ours writes unbuffered)
            on_disk = [f.read_bytes() for f in files]
            assert on_disk[0] == on_disk[1], i
            sizes.add(len(on_disk[0]))
    assert len(sizes) >= 3  # the header, then complete chunks as they closed
    for writer in writers:
        writer.close()


def test_with_its_own_name_it_reads_back_as_rosbags_bag(tmp_path):
    from mcap.reader import make_reader
    messages = run_messages(seed=3)
    ours = write_bag(BagWriter, tmp_path / 'ours' / 'bag', messages)
    theirs = write_bag(Writer, tmp_path / 'theirs' / 'bag', messages)
    assert read_back(ours) == read_back(theirs)
    assert sorted(m for m in read_back(ours)[1]) == sorted(messages)
    with (ours / 'bag.mcap').open('rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert (header.profile, header.library) == ('ros2', LIBRARY)
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        assert summary.statistics.message_count == len(messages)
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count > 2
        assert all(ci.message_index_offsets for ci in summary.chunk_indexes)
        indexed = [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages(log_time_order=False)]
    assert sorted(indexed) == sorted(messages)


def test_sqlite3_bags_go_to_rosbags_storage(tmp_path):
    store = typestore()
    with BagWriter(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection(topics.CLOCK, topics.TYPES[topics.CLOCK], typestore=store)
        writer.write(conn, 5, b'\x00\x01\x00\x00' + bytes(8))
    with Reader(tmp_path / 'bag') as reader:
        assert [(ns, bytes(raw)) for _, ns, raw in reader.messages()] == [(5, b'\x00\x01\x00\x00' + bytes(8))]


def test_compressed_mcap_is_refused(tmp_path):
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, WriterError
    writer = BagWriter(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with pytest.raises(WriterError, match='uncompressed'):
        writer.open()


FULL_DISK = r'''
import resource, sys
from pathlib import Path
from rosbags.rosbag2 import StoragePlugin
from robot_2r import topics
from robot_2r.mcap_writer import BagWriter
from robot_2r.msgtypes import typestore
from robot_2r.recover import complete_prefix

bag, limit = Path(sys.argv[1]), int(sys.argv[2])
soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
writer = BagWriter(bag, version=9, storage_plugin=StoragePlugin.MCAP)
writer.open()
conn = writer.add_connection(topics.CLOCK, topics.TYPES[topics.CLOCK], typestore=typestore())
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))   # python ignores SIGXFSZ: writes fail
written, failed = [], []
for k in range(60000):
    data = b'\x00\x01\x00\x00' + k.to_bytes(8, 'little') + bytes(k % 50)
    try:
        writer.write(conn, k, data)
        written.append(k)
    except OSError as err:
        failed.append((k, err.errno))
        if len(failed) == 3:
            break
mcap = bag / f'{bag.name}.mcap'
size = mcap.stat().st_size
end, complete = complete_prefix(mcap.read_bytes())
resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))    # space again: the next write goes on
for k in range(60000, 60010):
    writer.write(conn, k, b'\x00\x01\x00\x00' + k.to_bytes(8, 'little'))
    written.append(k)
writer.close()
print(repr((written, failed, size, end, complete)))
'''


def test_a_full_disk_fails_the_write_that_closes_a_chunk_and_loses_nothing_else(tmp_path):
    """A real write failure (a file size limit, RLIMIT_FSIZE, in a process of its own): the
    write whose chunk does not fit raises the OSError and that message is not in the bag;
    the file keeps only whole chunks meanwhile (robot-2r-recover's complete prefix is the
    whole file); once there is room again, writing goes on and the closed bag holds every
    message whose write returned, and metadata.yaml counts them."""
    done = subprocess.run([sys.executable, '-c', FULL_DISK, str(tmp_path / 'bag'), str(3 * CHUNK_SIZE // 2)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    written, failed, size, end, complete = ast.literal_eval(done.stdout.strip())
    assert [errno for _, errno in failed] == [27, 27, 27]   # EFBIG, the message's own write
    assert CHUNK_SIZE < size < 3 * CHUNK_SIZE // 2 and end == size and not complete
    with Reader(tmp_path / 'bag') as reader:
        got = [ns for _, ns, _ in reader.messages()]
    assert got == written and not set(got) & {k for k, _ in failed}
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == len(written)
