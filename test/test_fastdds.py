"""robot_2r.fastdds: the Fast DDS profile of the suite's participants (short heartbeats,
type information left out of discovery), in the form of the Fast DDS found here."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from robot_2r import fastdds

NS = {'d': 'http://www.eprosima.com'}
# The form of the profile for the Fast DDS here: 3 on Kilted, 2 (2.14) on Jazzy.
MAJOR = fastdds.fastdds_major()
VARIABLE = {3: 'FASTDDS_DEFAULT_PROFILES_FILE', 2: 'FASTRTPS_DEFAULT_PROFILES_FILE'}[MAJOR]
STEM = {3: 'fastdds_profile', 2: 'fastrtps_profile'}[MAJOR]
HEARTBEAT = {3: 'heartbeat_period', 2: 'heartbeatPeriod'}[MAJOR]
PROPERTIES = {3: {'fastdds.type_propagation': 'registration_only'}, 2: {}}[MAJOR]
USERS_OWN = ({'FASTDDS_DEFAULT_PROFILES_FILE': '/mine.xml'}, {'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml'},
             {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'})


def heartbeat_of(path: Path, element: str = HEARTBEAT) -> tuple[str, str]:
    writer = ET.fromstring(path.read_text()).find('d:profiles/d:data_writer', NS)
    assert writer.get('is_default_profile') == 'true'
    period = writer.find(f'd:times/d:{element}', NS)
    return period.find('d:sec', NS).text, period.find('d:nanosec', NS).text


def properties_of(path: Path) -> dict[str, str]:
    """The properties of the default participant profile."""
    participant = ET.fromstring(path.read_text()).find('d:profiles/d:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    return {p.find('d:name', NS).text: p.find('d:value', NS).text
            for p in participant.findall('d:rtps/d:propertiesPolicy/d:properties/d:property', NS)}


def test_processes_get_a_profile_with_a_short_heartbeat_unless_the_user_has_one(tmp_path):
    """The nodes of --mode processes acknowledge within ~0.1 s (so each stops in well under
    a second instead of waiting out flush_publishers' 2 s); a user's own profile, or another
    middleware, is left alone."""
    env = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    path = fastdds.fastdds_profile(env, tmp_path)
    assert env == {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp', VARIABLE: str(path), '_ROBOT_2R_PROFILE': str(path)}
    assert heartbeat_of(path) == ('0', '100000000')
    assert properties_of(path) == PROPERTIES
    assert fastdds.fastdds_profile(dict(env, **{VARIABLE: ''}), tmp_path) == path  # again: same file
    assert [p.name for p in tmp_path.iterdir()] == [path.name]                        # no partial left
    assert re.fullmatch(STEM + r'-[0-9a-f]{12}\.xml', path.name)  # named by its text: versions apart
    for own in USERS_OWN:
        env = dict(own)
        assert fastdds.fastdds_profile(env, tmp_path / 'other') is None and env == own


def test_a_node_started_on_its_own_uses_the_profile_from_a_folder_of_its_user(tmp_path, monkeypatch):
    monkeypatch.setattr(fastdds.tempfile, 'tempdir', str(tmp_path))
    for name in ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'RMW_IMPLEMENTATION'):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.delenv('_ROBOT_2R_PROFILE', raising=False)
    path = fastdds.use_suite_profile()
    assert path.parent == tmp_path / f'robot_2r-{os.getuid()}' and path.name.startswith(STEM + '-')
    assert os.environ[VARIABLE] == str(path) and heartbeat_of(path) == ('0', '100000000')
    assert fastdds.use_short_heartbeat is fastdds.use_suite_profile  # its former name
    for own in USERS_OWN:
        with monkeypatch.context() as m:
            for k, v in own.items():
                m.setenv(k, v)
            before = dict(os.environ)
            assert fastdds.use_suite_profile() is None and dict(os.environ) == before


def test_an_unwritable_temp_folder_leaves_the_environment_alone(tmp_path, monkeypatch):
    blocker = tmp_path / 'not-a-folder'
    blocker.write_text('')
    monkeypatch.setattr(fastdds.tempfile, 'tempdir', str(blocker))
    monkeypatch.delenv('FASTDDS_DEFAULT_PROFILES_FILE', raising=False)
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE', raising=False)
    assert fastdds.use_suite_profile() is None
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
    [path] = (tmp_path / f'robot_2r-{os.getuid()}').glob(STEM + '-*.xml')
    assert heartbeat_of(path) == ('0', '100000000')
    assert properties_of(path) == PROPERTIES


def test_where_fast_dds_2_is_found_the_profile_is_in_its_form(tmp_path):
    """Jazzy's Fast DDS 2.14 reads only FASTRTPS_DEFAULT_PROFILES_FILE and refuses the 3.x
    heartbeat_period (and Fast DDS 3 its heartbeatPeriod); it has no type propagation to
    turn off. The first library folder holding either library decides."""
    jazzy, kilted = tmp_path / 'jazzy', tmp_path / 'kilted'
    for folder, lib in ((jazzy, 'libfastrtps.so.2.14.5'), (kilted, 'libfastdds.so.3.2.2')):
        folder.mkdir()
        (folder / lib).write_text('')
    assert fastdds.fastdds_major({'LD_LIBRARY_PATH': f'{jazzy}:{kilted}'}) == 2
    assert fastdds.fastdds_major({'LD_LIBRARY_PATH': f'{kilted}:{jazzy}'}) == 3
    assert fastdds.fastdds_major({'LD_LIBRARY_PATH': '', 'AMENT_PREFIX_PATH': str(tmp_path / 'none')}) == MAJOR
    env = {'LD_LIBRARY_PATH': str(jazzy)}
    path = fastdds.fastdds_profile(env, tmp_path)
    assert path.name.startswith('fastrtps_profile-') and 'FASTDDS_DEFAULT_PROFILES_FILE' not in env
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(path)
    assert heartbeat_of(path, 'heartbeatPeriod') == ('0', '100000000') and properties_of(path) == {}
    assert 'heartbeat_period' not in path.read_text()


def test_fast_dds_takes_the_profile_without_a_word(tmp_path):
    """A participant of this environment's Fast DDS created with the profile: no XML or QoS
    error (a misspelt element fails the whole profile, a wrong type_propagation value the
    participant), and the participant is made."""
    env = {k: v for k, v in os.environ.items() if 'PROFILES_FILE' not in k}
    env['TMPDIR'] = str(tmp_path)
    script = ('import rclpy\n'
              'from robot_2r.fastdds import use_suite_profile\n'
              'print(use_suite_profile())\n'
              'rclpy.init(domain_id=0)\n'
              'node = rclpy.create_node("profile_probe", start_parameter_services=False)\n'
              'print(node.get_fully_qualified_name())\n'
              'node.destroy_node()\n'
              'rclpy.shutdown()\n')
    proc = subprocess.run([sys.executable, '-c', script], env=dict(env, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF'),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    [path] = (tmp_path / f'robot_2r-{os.getuid()}').glob(STEM + '-*.xml')
    assert proc.stdout.split() == [str(path), '/profile_probe']
    assert 'Error' not in proc.stderr and 'XMLPARSER' not in proc.stderr, proc.stderr


def test_the_profile_the_suite_set_for_the_other_fast_dds_is_replaced(tmp_path):
    """A node of this distribution started by a process of the other one (a mixed run,
    test/test_distributions.py) inherits that one's profile variable: the suite's own, so it
    is replaced by this Fast DDS's form (Kilted's rmw would load a Fast DDS 2 profile and
    refuse its heartbeatPeriod; Jazzy's would not read FASTDDS_DEFAULT_PROFILES_FILE)."""
    other = {3: 'FASTRTPS_DEFAULT_PROFILES_FILE', 2: 'FASTDDS_DEFAULT_PROFILES_FILE'}[MAJOR]
    env = {other: '/tmp/x/robot_2r-profile.xml', '_ROBOT_2R_PROFILE': '/tmp/x/robot_2r-profile.xml'}
    path = fastdds.fastdds_profile(env, tmp_path)
    assert path is not None and env == {VARIABLE: str(path), '_ROBOT_2R_PROFILE': str(path)}
    users = {other: '/mine.xml', '_ROBOT_2R_PROFILE': '/tmp/x/robot_2r-profile.xml'}
    assert fastdds.fastdds_profile(dict(users), tmp_path) is None  # the user's own: left alone
