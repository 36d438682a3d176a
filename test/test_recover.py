"""robot-2r-recover (robot_2r.recover) on a real bag whose mcap was cut short under an intact
metadata.yaml: analyze and replay refuse it in one line naming the command, the command
rebuilds it from its complete chunks (the old metadata kept aside, the run's configuration
carried over) and says how many steps survive; what survives is a prefix of the recording,
message by message. The recorder-killed case (no metadata.yaml) is in test_reliability.py."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from robot_2r import topics
from robot_2r.recover import KEPT_METADATA
from robot_2r.testing import read_bag_messages

BIN = Path(sys.executable).parent


def command(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / argv[0]), *argv[1:]], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> Path:
    """A closed 3 s bag of the free scenario (several 1 MiB chunks)."""
    bag = tmp_path_factory.mktemp('recover') / 'free'
    done = command('robot-2r-sim', '--duration', '3', '--quiet', '--bag', str(bag))
    assert done.returncode == 0, done.stderr
    return bag


def cut_copy(bag: Path, dest: Path, keep: float) -> Path:
    """A copy of ``bag`` with its mcap cut to the fraction ``keep``, metadata.yaml intact."""
    shutil.copytree(bag, dest)
    mcap = (dest / f'{bag.name}.mcap').rename(dest / f'{dest.name}.mcap')
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    meta = dest / 'metadata.yaml'
    meta.write_text(meta.read_text().replace(f'{bag.name}.mcap', f'{dest.name}.mcap'))
    return dest


def test_a_cut_bag_is_refused_naming_the_command_and_recovered_by_it(recorded, tmp_path):
    broken = cut_copy(recorded, tmp_path / 'cut', 0.6)
    old_meta = (broken / 'metadata.yaml').read_text()
    for tool in ('robot-2r-analyze', 'robot-2r-replay'):
        done = command(tool, str(broken))
        assert done.returncode == 2, done.stderr
        [line] = done.stderr.splitlines()
        assert line.startswith(f'{tool}: error: {broken}: cannot read bag: ')
        assert line.endswith(f'(its mcap was cut short: robot-2r-recover {broken} rebuilds it '
                             'from its complete chunks)')
    done = command('robot-2r-recover', str(broken))
    assert done.returncode == 0, done.stderr
    [line] = done.stdout.splitlines()
    steps = int(line.split('recovered ')[1].split()[0])
    clocks = len(read_bag_messages(recorded)[topics.CLOCK])
    assert line.startswith(f'{broken}: recovered {steps} of {clocks} steps (')
    assert 0 < steps < clocks
    assert (broken / KEPT_METADATA).read_text() == old_meta
    # What survives is the recording's prefix on every topic, byte for byte in value.
    original, rebuilt = read_bag_messages(recorded), read_bag_messages(broken)
    assert len(rebuilt[topics.CLOCK]) == steps
    for topic, messages in rebuilt.items():
        assert [str(m) for _, m in messages] == [str(m) for _, m in original[topic][:len(messages)]], topic
    info = yaml.safe_load((broken / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    old = yaml.safe_load(old_meta)['rosbag2_bagfile_information']
    assert info['custom_data'][topics.BAG_CONFIG_KEY] == old['custom_data'][topics.BAG_CONFIG_KEY]
    assert 'cut short' in info['custom_data']['robot_2r.recovered']
    analysed = command('robot-2r-analyze', str(broken), '--json')
    assert analysed.returncode == 0, analysed.stderr
    assert '"config_source": "bag"' in analysed.stdout       # the run's configuration kept
    again = command('robot-2r-recover', str(broken))
    assert again.returncode == 2
    assert again.stderr.splitlines() == [f'robot-2r-recover: error: {broken}: cut.mcap is complete and has '
                                         'its metadata.yaml; nothing to recover']


def test_an_unclosed_bag_is_refused_naming_the_command(recorded, tmp_path):
    broken = cut_copy(recorded, tmp_path / 'unclosed', 0.5)
    (broken / 'metadata.yaml').unlink()          # as a killed recorder leaves it
    done = command('robot-2r-analyze', str(broken))
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        f'robot-2r-analyze: error: {broken}: not a closed bag (no metadata.yaml; if its recorder was '
        f'killed, robot-2r-recover {broken} rebuilds it from its complete chunks)']
    done = command('robot-2r-recover', str(broken))
    assert done.returncode == 0, done.stderr
    assert ' steps (' in done.stdout and ' of ' not in done.stdout.split('steps')[0]
    assert not (broken / KEPT_METADATA).exists()
