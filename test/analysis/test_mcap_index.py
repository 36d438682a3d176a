"""mcap_index: a few topics of an MCAP bag through its indexes, as rosbags reads them.

The bags: the analysis tests' closed-loop runs written by rosbags' own writer (several
chunks), and a short run of the suite recorded by its bag recorder."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from robot_2r import topics
from robot_2r.analysis.mcap_index import indexed_messages

WANTED = {topics.JOINT_STATES, topics.TARGET_POSE, topics.CONTACT_WRENCH}


def _rosbags(folder: Path, wanted) -> list[tuple[str, int, bytes]]:
    with AnyReader([folder]) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        return [(c.topic, ns, bytes(raw)) for c, ns, raw in reader.messages(connections=conns)]


def _mcap(folder: Path) -> Path:
    (found,) = folder.glob('*.mcap')
    return found


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> Path:
    pytest.importorskip('rclpy')
    import robot_2r
    bag = tmp_path_factory.mktemp('recorded') / 'bag'
    result = robot_2r.simulate('contact_wall', duration=0.5, bag=bag)
    assert result.ok, result.failure
    return bag


@pytest.mark.parametrize('name', ['free', 'contact_wall'])
def test_a_rosbags_bag_reads_as_rosbags_reads_it(sim_bags, name):
    folder = sim_bags[name]
    got = list(indexed_messages(_mcap(folder), WANTED))
    assert got == _rosbags(folder, WANTED)  # every message, its stamp, its bytes, in order
    assert {t for t, _, _ in got} == (WANTED if name != 'free' else WANTED - {topics.CONTACT_WRENCH})


def test_the_recorders_bag_reads_as_rosbags_reads_it(recorded):
    for wanted in (WANTED, {topics.CLOCK}, set(topics.TYPES)):
        got = list(indexed_messages(_mcap(recorded), wanted))
        assert got == _rosbags(recorded, wanted) and got


def test_a_topic_the_bag_lacks_gives_nothing(sim_bags):
    assert list(indexed_messages(_mcap(sim_bags['free']), {'/not_there'})) == []


def test_a_file_it_cannot_read_through_indexes_is_left_to_rosbags(sim_bags, tmp_path):
    """None (the caller reads with rosbags) for a file cut short (no footer, no summary:
    what robot-2r-recover mends), an empty file and one that is no MCAP."""
    source = _mcap(sim_bags['free'])
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(source.read_bytes()[:source.stat().st_size // 2])
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    other = tmp_path / 'other.mcap'
    other.write_bytes(b'not an mcap file at all' * 10)
    for path in (cut, empty, other):
        assert indexed_messages(path, WANTED) is None, path
    copy = tmp_path / 'copy.mcap'
    shutil.copy(source, copy)
    assert indexed_messages(copy, WANTED) is not None
