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


@pytest.mark.parametrize('command', ['robot-2r-sim', 'plant', 'bag_recorder', 'robot-2r-replay'])
def test_an_unsupported_distribution_stops_every_command_in_one_line(tmp_path, command):
    """A sourced ROS 2 Humble whose rclpy is the one in use (a Python without the ROS wheels,
    robot_2r on its path): each command stops before any node starts, exit 2, one line
    naming the supported distributions and their support dates."""
    prefix = tmp_path / 'opt' / 'ros' / 'humble'
    site = prefix / 'lib' / 'python3.10' / 'site-packages'
    (site / 'rclpy').mkdir(parents=True)
    (site / 'rclpy' / '__init__.py').write_text("raise SystemExit('rclpy of humble was loaded')\n")
    base = Path(getattr(sys, '_base_executable', sys.executable))
    assert not (Path(sys.base_prefix) / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}'
                / 'site-packages' / 'ros_wheels_bootstrapper.pth').exists()
    script = tmp_path / 'bin' / command
    script.parent.mkdir()
    module = {'robot-2r-sim': 'robot_2r.sim', 'robot-2r-replay': 'robot_2r.replay.cli',
              'plant': 'robot_2r.nodes.plant', 'bag_recorder': 'robot_2r.nodes.bag_recorder'}[command]
    script.write_text(f'#!{base}\nimport sys\nfrom {module} import main\nsys.exit(main())\n')
    script.chmod(0o755)
    repo = Path(__file__).resolve().parents[1]
    env = {'PATH': os.environ['PATH'], 'HOME': os.environ.get('HOME', '/tmp'), 'ROS_DISTRO': 'humble',
           'AMENT_PREFIX_PATH': str(prefix), 'PYTHONPATH': os.pathsep.join([str(site), str(repo)])}
    done = subprocess.run([str(script)], capture_output=True, text=True, env=env, timeout=60,
                          stdin=subprocess.DEVNULL)
    assert (done.returncode, done.stderr.splitlines()) == (2, [
        f'{command}: error: ROS 2 humble is not supported: robot_2r runs on jazzy (LTS, to May 2029) '
        'and kilted (to December 2026)'])


def test_the_distribution_in_use_is_the_wheels_own():
    from robot_2r.environment import SUPPORTED, ros_distro
    assert ros_distro() in SUPPORTED
    assert ros_distro({'ROS_DISTRO': 'humble'}) == ros_distro()  # the wheels' own, whatever is sourced


@pytest.mark.parametrize('how', ['make', 'bootstrap'])
def test_make_and_bootstrap_refuse_an_unsupported_distribution(tmp_path, how):
    repo = Path(__file__).resolve().parents[1]
    argv = ['make', '-s', '-C', str(repo), 'venv'] if how == 'make' else ['bash', str(repo / 'tools' / 'bootstrap.sh')]
    env = {**os.environ, 'ROS_DISTRO': 'humble', 'VENV': str(tmp_path / 'never')}
    done = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().endswith('ROS_DISTRO=humble is not supported: robot_2r runs on ROS 2 jazzy '
                                        '(LTS, to May 2029, the default) and kilted (to December 2026)' + ('.  Stop.' if how == 'make' else ''))
    assert not (tmp_path / 'never').exists()


def test_the_default_distribution_is_jazzy_the_lts():
    """Issue 28.1: with no ROS_DISTRO, make builds .venv from the Jazzy wheels; kilted is one
    variable away, in .venv-kilted."""
    repo = Path(__file__).resolve().parents[1]
    env = {k: v for k, v in os.environ.items() if k not in ('ROS_DISTRO', 'VENV')}

    def planned(**extra):
        done = subprocess.run(['make', '-n', '-B', '-C', str(repo), 'venv'], capture_output=True, text=True,
                              env={**env, **extra}, timeout=60, stdin=subprocess.DEVNULL)
        assert done.returncode == 0, done.stderr
        return done.stdout
    assert 'VENV=.venv bash tools/bootstrap.sh' in planned()
    assert 'VENV=.venv-kilted bash tools/bootstrap.sh' in planned(ROS_DISTRO='kilted')
    assert (repo / 'requirements-ros.txt').read_text().count('ros-jazzy-rclpy==') == 1
    assert 'ros-rclpy==' in (repo / 'requirements-ros-kilted.txt').read_text()


def test_robot_2r_sim_names_the_distribution_and_its_support_first(tmp_path):
    from robot_2r.environment import SUPPORTED, ros_distro
    done = subprocess.run([sys.executable, '-m', 'robot_2r.sim', '--scenario', 'free', '--duration', '0.01',
                           '--no-bag'], capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
                          cwd=tmp_path, env={k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'})
    assert done.returncode == 0, done.stderr
    first = done.stderr.splitlines()[0]
    assert f'ROS 2 {ros_distro()} ({SUPPORTED[ros_distro()]})' in first, first


def test_the_bootstrap_says_what_it_installs_and_stops_when_pip_fails(tmp_path):
    """Issue 28.12: a line per install step, and pip's failure is the bootstrap's (exit 1, its
    output shown), not swallowed for a later check to trip over."""
    repo = Path(__file__).resolve().parents[1]
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    python = venv / 'bin' / 'python'   # a venv whose pip cannot reach the index
    python.write_text('#!/bin/sh\necho "ERROR: No matching distribution found for ros-jazzy-rclpy==7.1.6" >&2\nexit 1\n')
    python.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DISTRO'}
    done = subprocess.run(['bash', str(repo / 'tools' / 'bootstrap.sh')], capture_output=True, text=True,
                          env={**env, 'VENV': str(venv)}, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 1, (done.stdout, done.stderr)
    assert 'bootstrap: installing the ROS 2 jazzy wheels' in done.stdout
    assert 'No matching distribution found for ros-jazzy-rclpy' in done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith('bootstrap: pip failed installing the ROS 2 jazzy wheels')
    assert not (venv / '.installed').exists()


# A Ctrl-C that lands while a command is still importing its code: a sitecustomize (on
# PYTHONPATH) sends the process a real SIGINT the moment `module` starts to import.
_INTERRUPT_AT_IMPORT = '''
import os
import signal
import sys

class _Interrupt:
    def find_spec(self, name, path=None, target=None):
        if name == {module!r}:
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None

sys.meta_path.insert(0, _Interrupt())
'''


@pytest.mark.parametrize('command, module', [
    ('robot-2r-sim', 'robot_2r.config'), ('robot-2r-sim', 'robot_2r.sim'), ('robot-2r-sim', 'numpy'),
    ('plant', 'robot_2r.nodes.plant'), ('robot-2r-analyze', 'robot_2r.analysis.cli'),
    ('robot-2r-tune', 'robot_2r.tune.cli'), ('robot-2r-view', 'robot_2r.view.cli')])
def test_a_ctrl_c_while_a_command_starts_is_one_line(tmp_path, command, module):
    """SIGINT while the command imports (before its main()): exit 130 and one line, as a
    Ctrl-C during its run, never a traceback of the module being imported."""
    (tmp_path / 'sitecustomize.py').write_text(_INTERRUPT_AT_IMPORT.format(module=module))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get('PYTHONPATH', '')]))
    done = subprocess.run([str(Path(sys.executable).parent / command), '--help'], capture_output=True, text=True,
                          env=env, timeout=60, stdin=subprocess.DEVNULL)
    assert (done.returncode, done.stderr.splitlines()) == (130, [
        f'{command}: stopped by a signal (SIGINT) while starting']), done.stderr

