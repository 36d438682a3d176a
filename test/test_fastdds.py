"""robot_2r.fastdds: the short-heartbeat Fast DDS profile of the node processes."""
from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from robot_2r import fastdds

NS = {'d': 'http://www.eprosima.com'}
USERS_OWN = ({'FASTDDS_DEFAULT_PROFILES_FILE': '/mine.xml'}, {'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'},
             {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'})


def heartbeat_of(path: Path) -> tuple[str, str]:
    writer = ET.fromstring(path.read_text()).find('d:profiles/d:data_writer', NS)
    assert writer.get('is_default_profile') == 'true'
    period = writer.find('d:times/d:heartbeat_period', NS)
    return period.find('d:sec', NS).text, period.find('d:nanosec', NS).text


def test_processes_get_a_profile_with_a_short_heartbeat_unless_the_user_has_one(tmp_path):
    """The nodes of --mode processes acknowledge within ~0.1 s (so each stops in well under
    a second instead of waiting out flush_publishers' 2 s); a user's own profile, or another
    middleware, is left alone."""
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    path = fastdds.fastdds_profile(env, tmp_path)
    assert env['FASTDDS_DEFAULT_PROFILES_FILE'] == str(path)
    assert heartbeat_of(path) == ('0', '100000000')
    assert fastdds.fastdds_profile(dict(env, FASTDDS_DEFAULT_PROFILES_FILE=''), tmp_path) == path  # again: same file
    assert sorted(p.name for p in tmp_path.iterdir()) == ['fastdds_profile.xml']       # no partial left
    for own in USERS_OWN:
        env = dict(own)
        assert fastdds.fastdds_profile(env, tmp_path / 'other') is None and env == own


def test_a_node_started_on_its_own_uses_the_profile_from_a_folder_of_its_user(tmp_path, monkeypatch):
    monkeypatch.setattr(fastdds.tempfile, 'tempdir', str(tmp_path))
    for name in ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'RMW_IMPLEMENTATION'):
        monkeypatch.delenv(name, raising=False)
    path = fastdds.use_short_heartbeat()
    assert path == tmp_path / f'robot_2r-{os.getuid()}' / 'fastdds_profile.xml'
    assert os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] == str(path) and heartbeat_of(path) == ('0', '100000000')
    for own in USERS_OWN:
        with monkeypatch.context() as m:
            for k, v in own.items():
                m.setenv(k, v)
            before = dict(os.environ)
            assert fastdds.use_short_heartbeat() is None and dict(os.environ) == before


def test_an_unwritable_temp_folder_leaves_the_environment_alone(tmp_path, monkeypatch):
    blocker = tmp_path / 'not-a-folder'
    blocker.write_text('')
    monkeypatch.setattr(fastdds.tempfile, 'tempdir', str(blocker))
    monkeypatch.delenv('FASTDDS_DEFAULT_PROFILES_FILE', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    assert fastdds.use_short_heartbeat() is None
    assert 'FASTDDS_DEFAULT_PROFILES_FILE' not in os.environ


@pytest.mark.parametrize('node', ['trajectory_generator', 'bag_recorder'])
def test_the_console_script_of_a_node_sets_it_up_before_rclpy(tmp_path, node):
    """A real node process started by hand (here stopped at once by a bad parameter, exit
    2): the profile is in place in its user's folder under TMPDIR."""
    env = {k: v for k, v in os.environ.items() if 'PROFILES_FILE' not in k}
    env['TMPDIR'] = str(tmp_path)
    script = Path(sys.executable).parent / node
    bad = 'ax:=-1.0' if node == 'trajectory_generator' else 'storage:=zip'
    proc = subprocess.run([str(script), '--ros-args', '-p', bad], env=env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert heartbeat_of(tmp_path / f'robot_2r-{os.getuid()}' / 'fastdds_profile.xml') == ('0', '100000000')
