"""--without in lockstep: the run waits for the left-out node's topic, says so, and either
goes on in lockstep with a node that only knows the topic contract, or fails naming the
topic after start_timeout."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

import robot_2r  # noqa: E402
from robot_2r import sim  # noqa: E402
from robot_2r.domain import DomainLock, ros_environment  # noqa: E402
from robot_2r.testing import message_fields, read_bag_messages  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def _payloads(bag):
    return {t: [message_fields(m) for _, m in ms] for t, ms in read_bag_messages(bag).items()}


def test_without_a_controller_the_run_names_the_topic_and_fails_after_start_timeout(tmp_path, capfd):
    params = tmp_path / 'p.yaml'
    params.write_text('plant:\n  ros__parameters:\n    start_timeout: 1.0\n')
    code = sim.main(['--scenario', 'free', '--duration', '0.1', '--bag', str(tmp_path / 'bag'),
                     '--without', 'impedance_controller', '--params-file', str(params)])
    err = capfd.readouterr().err
    assert code == 1
    assert 'robot-2r-sim: waiting for a publisher on /effort_command: start your impedance_controller on ROS_DOMAIN_ID=' in err
    assert err.strip().splitlines()[-1] == ('robot-2r-sim: run failed: start-up: still waiting for a '
                                            'publisher on /effort_command after 1 s')


@pytest.mark.parametrize('mode', ['in-process', 'processes'])
def test_a_controller_started_apart_takes_the_role_in_lockstep(tmp_path, mode):
    """--without impedance_controller and the controller started as a process of its own
    (as a user would start theirs: the console script with the shipped parameter file): the
    bag's contract topics equal a whole suite's run, message by message."""
    whole = robot_2r.simulate('free', duration=0.3, bag=tmp_path / 'whole')
    assert whole.ok
    with DomainLock(use_env=False) as lock:
        controller = subprocess.Popen(
            [str(Path(sys.executable).parent / 'impedance_controller'), '--ros-args',
             '--params-file', str(REPO / 'config' / 'robot_2r.yaml')],
            env=ros_environment(lock.domain_id), stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            result = robot_2r.simulate('free', mode=mode, duration=0.3, bag=tmp_path / 'apart',
                                       without=('impedance_controller',), domain_id=lock.domain_id)
        finally:
            try:
                controller.wait(timeout=30)  # it ends by itself once the plant has gone (processes)
            except subprocess.TimeoutExpired:
                controller.terminate()
                controller.wait(timeout=10)
    assert result.ok, result.failure
    assert result.steps == 300
    theirs, ours = _payloads(tmp_path / 'whole'), _payloads(tmp_path / 'apart')
    assert set(ours) == {'/clock', '/joint_states', '/target_pose', '/target_twist', '/effort_command'}
    for topic in ours:
        assert ours[topic] == theirs[topic], topic
