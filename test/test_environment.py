"""The suite's commands in a foreign environment (issue: nothing outside a run can crash it):
started by a process of another ROS-wheels environment, under a sourced ROS 2 that is
missing or of another distro, and with RMW_IMPLEMENTATION naming a middleware that is not
installed. Each runs correctly, or stops before any node starts with one line, exit 2."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def _env(tmp_path: Path, case: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    if case == 'other-venv':
        # what a child of another ROS-wheels environment inherits: the bootstrapper's mark
        # and a library path without this environment's ROS libraries
        other = tmp_path / 'other-venv' / 'lib'
        other.mkdir(parents=True)
        env.update(_ROS_WHEELS_BOOTSTRAP_COMPLETE='1', LD_LIBRARY_PATH=str(other))
    elif case in ('missing-ros', 'other-distro'):
        prefix = tmp_path / 'opt' / 'ros' / 'humble'
        site = prefix / 'lib' / 'python3.10' / 'site-packages'
        if case == 'other-distro':  # an rclpy of another distro first on PYTHONPATH
            (site / 'rclpy').mkdir(parents=True)
            (site / 'rclpy' / '__init__.py').write_text("raise ImportError('rclpy of humble')\n")
        env.update(AMENT_PREFIX_PATH=str(prefix), LD_LIBRARY_PATH=str(prefix / 'lib'),
                   PYTHONPATH=str(site), ROS_DISTRO='humble')
    return env


@pytest.mark.parametrize('mode', ['in-process', 'processes'])
@pytest.mark.parametrize('case', ['other-venv', 'missing-ros', 'other-distro'])
def test_sim_runs_a_contact_scenario_in_a_foreign_environment(tmp_path, case, mode):
    """A contact run (the recorder loads visualization_msgs) ends exit 0 with a full bag;
    the bag then reads back with robot-2r-analyze in the same environment."""
    env = _env(tmp_path, case)
    bag = tmp_path / 'bag'
    done = subprocess.run([str(BIN / 'robot-2r-sim'), '--scenario', 'contact_wall', '--duration', '0.1',
                           '--mode', mode, '--bag', str(bag), '--quiet'],
                          capture_output=True, text=True, env=env, timeout=120, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr[-2000:]
    assert 'Traceback' not in done.stderr
    assert (bag / 'metadata.yaml').is_file()
    analyzed = subprocess.run([str(BIN / 'robot-2r-analyze'), str(bag), '--out', str(tmp_path / 'report')],
                              capture_output=True, text=True, env=env, timeout=120)
    assert analyzed.returncode == 0, analyzed.stderr[-2000:]


@pytest.mark.parametrize('case', ['other-venv', 'other-distro'])
@pytest.mark.parametrize('command', ['plant', 'bag_recorder', 'robot-2r-replay'])
def test_commands_start_in_a_foreign_environment(tmp_path, case, command):
    """Each command gets as far as its own argument checks: a node refuses a bad
    parameter (exit 2, one line), the replay a missing bag; no import error."""
    env = _env(tmp_path, case)
    if command == 'robot-2r-replay':
        argv, line = [str(tmp_path / 'nope')], 'robot-2r-replay: error: '
    else:
        params = tmp_path / 'p.yaml'
        params.write_text('/**:\n  ros__parameters:\n    dt: -1.0\n')
        argv, line = ['--ros-args', '--params-file', str(params)], f'{command}: error: '
    done = subprocess.run([str(BIN / command), *argv], capture_output=True, text=True, env=env, timeout=60,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 2, done.stderr[-2000:]
    assert 'Traceback' not in done.stderr and 'ImportError' not in done.stderr
    assert done.stderr.splitlines()[-1].startswith(line)


@pytest.mark.parametrize('command', ['robot-2r-sim', 'plant', 'impedance_controller', 'robot-2r-replay'])
def test_a_middleware_that_is_not_installed_is_one_line(tmp_path, command):
    env = {**_env(tmp_path, 'plain'), 'RMW_IMPLEMENTATION': 'rmw_nope'}
    argv = ['--no-bag', '--duration', '0.01'] if command == 'robot-2r-sim' else \
        [str(tmp_path / 'bag')] if command == 'robot-2r-replay' else []
    done = subprocess.run([str(BIN / command), *argv], capture_output=True, text=True, env=env, timeout=60,
                          stdin=subprocess.DEVNULL)
    assert (done.returncode, done.stderr.splitlines()) == (2, [
        f'{command}: error: RMW_IMPLEMENTATION=rmw_nope is not installed here (installed: '
        'rmw_fastrtps_cpp); unset it or install that middleware'])


def test_simulate_refuses_a_middleware_that_is_not_installed(monkeypatch):
    import robot_2r
    monkeypatch.setenv('RMW_IMPLEMENTATION', 'rmw_nope')
    with pytest.raises(robot_2r.Robot2RError, match='RMW_IMPLEMENTATION=rmw_nope is not installed here'):
        robot_2r.simulate('free', duration=0.01, record=False)
