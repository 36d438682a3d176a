"""robot_2r.replay.cli: the robot-2r-replay command line (arguments, output, exit codes),
in-process and as the installed console script.

Every ROS test runs on a Context of its own on a ROS domain of its own.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from replay_helpers import Recorder, copy_bag, decoded, raw_messages  # noqa: E402

from robot_2r import topics  # noqa: E402
from robot_2r.replay import cli, spin_for  # noqa: E402
from robot_2r.testing import isolated_context, make_executor, message_fields, read_bag_messages  # noqa: E402
from robot_2r.wire import stamp_from_cdr  # noqa: E402

SCRIPT = Path(sys.executable).parent / 'robot-2r-replay'


# Tests that start ROS capture with capfd: the events executor enables faulthandler, which
# needs a real stderr file descriptor.


def test_cli_bad_path_is_a_one_line_error_exit_2(tmp_path, capsys):
    for argv in ([str(tmp_path / 'nope')], [str(tmp_path / 'nope'), '--check-controller']):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith('robot-2r-replay: error: ') and 'no such file' in err
        assert err.count('\n') == 1 and 'Traceback' not in err
    (tmp_path / 'empty').mkdir()
    assert cli.main([str(tmp_path / 'empty')]) == 2
    assert 'not a rosbag2 bag' in capsys.readouterr().err


def test_a_bag_without_commands_cannot_be_checked(short_wall_bag, tmp_path, capsys):
    bag = copy_bag(short_wall_bag, tmp_path / 'no_commands', drop=(topics.EFFORT_COMMAND,))
    assert cli.main([str(bag), '--check-controller']) == 2
    err = capsys.readouterr().err
    assert 'no /effort_command messages: nothing to compare' in err and err.count('\n') == 1


def test_cli_usage_errors_exit_2(short_wall_bag, capfd, domain):
    assert cli.main([]) == 2
    assert cli.main([str(short_wall_bag), '--rate', '-1']) == 2
    assert cli.main([str(short_wall_bag), '--topics', '/nope']) == 2
    err = capfd.readouterr().err
    assert '/nope is not in' in err and 'Traceback' not in err
    assert cli.main(['--help']) == 0


def test_cli_replays_and_summarises(short_wall_bag, capfd, domain):
    assert cli.main([str(short_wall_bag), '--max-speed', '--json', '--quiet']) == 0
    out = json.loads(capfd.readouterr().out)
    assert out['counts'] == {t: len(v) for t, v in raw_messages(short_wall_bag).items()}
    assert out['domain_id'] == domain and out['rate'] == 0 and not out['interrupted']
    assert cli.main([str(short_wall_bag), '--max-speed', '--quiet',
                        '--topics', topics.JOINT_STATES]) == 0
    text = capfd.readouterr().out
    assert '/joint_states' in text and '/target_pose' not in text and 'total' in text


def test_cli_wait_for_subscribers_gives_up_after_the_timeout(short_wall_bag, capfd, domain):
    t0 = time.monotonic()
    assert cli.main([str(short_wall_bag), '--quiet', '--wait-for-subscribers', '1',
                        '--wait-timeout', '0.3']) == 1
    assert time.monotonic() - t0 < 30
    assert 'not matched after 0.3 s' in capfd.readouterr().err


def test_cli_check_controller_exit_codes(short_wall_bag, tmp_path, capfd):
    assert cli.main([str(short_wall_bag), '--check-controller', '--quiet']) == 0
    assert 'IDENTICAL' in capfd.readouterr().out

    def edit(topic, i, msg):
        if topic == topics.EFFORT_COMMAND and i == 7:
            msg.effort = msg.effort.copy()
            msg.effort[1] = np.nextafter(msg.effort[1], -math.inf)
            return True
        return False
    bag = copy_bag(short_wall_bag, tmp_path / 'tampered', edit=edit)
    assert cli.main([str(bag), '--lockstep-controller', '--json', '--quiet']) == 1
    out = json.loads(capfd.readouterr().out)
    assert out['mismatches'] == 1 and not out['identical']
    assert out['first_mismatch']['field'] == 'effort[1]' and out['first_mismatch']['step'] == 7


def test_console_script_feeds_a_subscriber_in_another_process(short_wall_bag):
    """The installed robot-2r-replay, on the ROS_DOMAIN_ID it is given, waits for this test's
    subscriber and delivers every /clock and /joint_states message to it."""
    with isolated_context() as context:
        executor = make_executor(context)
        wanted = {topics.CLOCK: 'rosgraph_msgs/msg/Clock',
                  topics.JOINT_STATES: 'sensor_msgs/msg/JointState'}
        recorder = Recorder(context, wanted)
        executor.add_node(recorder)
        env = dict(os.environ, ROS_DOMAIN_ID=str(context.get_domain_id()))
        proc = subprocess.Popen([str(SCRIPT), str(short_wall_bag), '--rate', '0', '--json',
                                 '--topics', topics.CLOCK, topics.JOINT_STATES,
                                 '--wait-for-subscribers', '1', '--wait-timeout', '60'],
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            # The replay waits up to 30 s for every acknowledgement before it exits.
            arrived = spin_for(executor, lambda: recorder.total() >= 2000, 90.0)
            out, err = proc.communicate(timeout=60)
            assert arrived, ({t: len(v) for t, v in recorder.got.items()}, proc.returncode, out, err)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            executor.remove_node(recorder)
            recorder.destroy_node()
            executor.shutdown(timeout_sec=1.0)
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary['counts'] == {topics.CLOCK: 1000, topics.JOINT_STATES: 1000}
    assert summary['acked'] is True and summary['failure'] is None
    recorded = raw_messages(short_wall_bag)
    for topic in wanted:
        assert [stamp_from_cdr(r) for r in recorder.got[topic]] == [ns for ns, _ in recorded[topic]]
    assert decoded(recorder.got[topics.JOINT_STATES], wanted[topics.JOINT_STATES]) == \
        [message_fields(m) for _, m in read_bag_messages(short_wall_bag)[topics.JOINT_STATES]]


def test_ctrl_c_stops_a_looping_replay_cleanly(short_wall_bag, domain):
    proc = subprocess.Popen([str(SCRIPT), str(short_wall_bag), '--loop'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        started = proc.stderr.readline()        # the start line: the replay is under way
        assert started.startswith('robot-2r-replay: '), started
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert 'stopped by Ctrl-C' in out and 'Traceback' not in err
    assert f'ROS_DOMAIN_ID={domain}' in started
