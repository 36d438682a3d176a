"""nodes/base: the process runner behind each node's main()."""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from robot_2r.nodes import base  # noqa: E402
from robot_2r.nodes.bag_recorder import BagRecorder  # noqa: E402


def test_a_node_that_cannot_start_is_one_line_and_exit_2(tmp_path, capfd):
    """Any error from a node's constructor (here the recorder's bag folder under a plain
    file: an OSError, not one of ours) is one line naming the node, exit 2, and the
    Context is shut down: no traceback."""
    blocker = tmp_path / 'file'
    blocker.write_text('')
    code = base.run(BagRecorder, ['bag_recorder', '--ros-args', '-p', f'bag_path:={blocker}/bag'])
    err = capfd.readouterr().err
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('bag_recorder: error: '), err
    assert 'Traceback' not in err


def test_a_bad_parameter_is_one_line_and_exit_2(capfd):
    code = base.run(BagRecorder, ['bag_recorder', '--ros-args', '-p', 'storage:=zip'])
    err = capfd.readouterr().err
    assert code == 2
    assert 'bag_recorder: error: ' in err and 'storage' in err and 'Traceback' not in err


NODE_COMMANDS = ('plant', 'bag_recorder', 'trajectory_generator', 'impedance_controller', 'contact_emulator',
                 'arm_display')


@pytest.mark.parametrize('domain', ['300', '233'])
@pytest.mark.parametrize('command', NODE_COMMANDS)
def test_every_node_command_refuses_a_bad_ros_domain_id_in_one_line(tmp_path, command, domain):
    """As robot-2r-sim does: one line on stderr naming the variable, nothing on stdout,
    exit 2, before any participant (Fast DDS's own port error was exit 1, in colour, on both)."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    env = {**os.environ, 'ROS_DOMAIN_ID': domain}
    done = subprocess.run([str(Path(sys.executable).parent / command), '--ros-args', '-p',
                           f'bag_path:={tmp_path / "bag"}'] if command == 'bag_recorder' else
                          [str(Path(sys.executable).parent / command)],
                          capture_output=True, text=True, env=env, timeout=60, stdin=subprocess.DEVNULL, cwd=tmp_path)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert done.stdout == ''
    assert done.stderr.splitlines() == [
        f"{command}: error: ROS_DOMAIN_ID: must be a whole number 0..232, got '{domain}'"], done.stderr
    assert not (tmp_path / 'bag').exists()


_STUCK_NODE = '''
import sys, time
from robot_2r.nodes.base import SuiteNode, run

class Stuck(SuiteNode):
    NODE_NAME = 'stuck'
    STOP_LIMIT = 1.0
    def __init__(self, **kw):
        super().__init__(**kw)
        print('up', flush=True)
    def close(self):
        time.sleep(60)  # a stop that hangs

sys.exit(run(Stuck, sys.argv))
'''


def test_a_node_whose_stop_hangs_says_where_and_exits(tmp_path):
    """A real node process stuck on its way out (its close() never returns): STOP_LIMIT s
    after SIGINT it dumps its threads' tracebacks to stderr and exits by itself."""
    import signal
    import subprocess
    import sys
    import time

    from robot_2r.domain import DomainLock, ros_environment
    script = tmp_path / 'stuck.py'
    script.write_text(_STUCK_NODE)
    lock = DomainLock(use_env=False)
    try:
        proc = subprocess.Popen([sys.executable, str(script)], env=ros_environment(lock.domain_id),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == 'up'
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        try:
            err = proc.communicate(timeout=20)[1]
        finally:
            proc.kill()
        took = time.monotonic() - t0
    finally:
        lock.release()
    assert proc.returncode == 1 and 0.9 < took < 10, (proc.returncode, took)
    assert 'Timeout (0:00:01)!' in err and 'in close' in err, err  # where it hung
