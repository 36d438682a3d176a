"""robot-2r-replay: a recorded bag republished on its topics (raw, in order, /clock included,
paced by the wall clock), and the controller-in-the-loop regression: a fresh
impedance_controller fed the recorded states and targets in lockstep reproduces the recorded
commands bit for bit, and a bag with one effort changed by one ulp is caught.

Every ROS test runs on a Context of its own on a ROS domain of its own (isolated_context).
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

from rclpy.node import Node  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402

from robot_2r import topics  # noqa: E402
from robot_2r.analysis import replay  # noqa: E402
from robot_2r.analysis.bag import lenient_deserializer  # noqa: E402
from robot_2r.testing import make_executor  # noqa: E402
from robot_2r.topics import DATA_QOS, LATCHED_QOS  # noqa: E402
from robot_2r.msgtypes import message_class, typestore  # noqa: E402
from robot_2r.nodes.bag_recorder import stamp_from_cdr  # noqa: E402
from robot_2r.analysis.replay import spin_for  # noqa: E402
from robot_2r.sim import DomainLock  # noqa: E402
from robot_2r.testing import isolated_context, message_fields, read_bag_messages  # noqa: E402

SCRIPT = Path(sys.executable).parent / 'robot-2r-replay'


# -- bags ------------------------------------------------------------------------------------

@pytest.fixture(scope='session')
def short_wall_bag(tmp_path_factory):
    """A real 1 s contact_wall run (all eleven topics, the latched markers among them)."""
    from robot_2r import sim
    bag = tmp_path_factory.mktemp('replay') / 'wall_1s'
    assert sim.main(['--scenario', 'contact_wall', '--duration', '1', '--bag', str(bag),
                     '--quiet']) == 0
    return bag


def raw_messages(bag) -> dict[str, list[tuple[int, bytes]]]:
    from rosbags.highlevel import AnyReader
    out: dict[str, list] = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ns, bytes(raw)))
    return out


def copy_bag(src, dst, *, drop=(), edit=None):
    """Write a copy of ``src`` with rosbags: same connections, order, timestamps and
    custom_data; without the topics in ``drop``; ``edit(topic, index, msg)`` may change a
    deserialised message in place (return True to write it re-serialised)."""
    from rosbags.highlevel import AnyReader
    store = typestore()
    counters: dict[str, int] = {}
    with AnyReader([Path(src)], default_typestore=store) as reader, \
            Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        custom = replay.open_bag(src).custom
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store)
                 for c in reader.connections if c.topic not in drop}
        for conn, ns, raw in reader.messages():
            if conn.id not in conns:
                continue
            i = counters[conn.topic] = counters.get(conn.topic, -1) + 1
            if edit is not None:
                msg = store.deserialize_cdr(raw, conn.msgtype)
                if edit(conn.topic, i, msg):
                    raw = store.serialize_cdr(msg, conn.msgtype)
            writer.write(conns[conn.id], ns, raw)
    return Path(dst)


# -- a subscriber that records everything --------------------------------------------------

class Recorder(Node):
    """Subscribes, raw, to every topic given; keeps the bytes in arrival order per topic."""

    def __init__(self, context, msgtypes: dict[str, str]):
        super().__init__('replay_test_recorder', context=context)
        self.got: dict[str, list[bytes]] = {t: [] for t in msgtypes}
        self.subs = [self.create_subscription(
            message_class(mt), t, self.got[t].append,
            LATCHED_QOS if t in topics.LATCHED_TOPICS else DATA_QOS, raw=True)
            for t, mt in msgtypes.items()]

    def total(self) -> int:
        return sum(len(v) for v in self.got.values())


def decoded(raws: list[bytes], msgtype: str) -> list:
    deserialize = lenient_deserializer(typestore())
    return [message_fields(deserialize(r, msgtype)) for r in raws]


def replay_and_collect(bag, *, rate=0.0, clock=True):
    """Replay ``bag`` in-process into a Recorder; returns (recorder.got, summary, wall s)."""
    opened = replay.open_bag(bag)
    msgtypes = dict(opened.msgtypes)
    if clock:
        msgtypes.setdefault(topics.CLOCK, 'rosgraph_msgs/msg/Clock')
    with isolated_context() as context:
        executor = make_executor(context)
        recorder = Recorder(context, msgtypes)
        replayer = replay.BagReplayer(opened, context=context, clock=clock)
        executor.add_node(recorder)
        executor.add_node(replayer)
        try:
            endpoints = [*recorder.subs, *replayer.publishers_by_topic.values()]
            assert spin_for(executor, lambda: all(
                (e.get_subscription_count() if hasattr(e, 'get_subscription_count')
                 else e.get_publisher_count()) >= 1 for e in endpoints), 30.0)
            wall0 = time.monotonic()
            summary = replayer.play(executor, rate=rate)
            total = sum(summary.counts.values())
            assert spin_for(executor, lambda: recorder.total() >= total, 60.0), \
                f'{recorder.total()} of {total} messages arrived'
            wall = time.monotonic() - wall0
            spin_for(executor, lambda: False, 0.05)   # a chance for any surplus to show up
            return {t: list(v) for t, v in recorder.got.items()}, summary, wall
        finally:
            executor.remove_node(replayer)
            executor.remove_node(recorder)
            replayer.destroy_node()
            recorder.destroy_node()
            executor.shutdown(timeout_sec=1.0)


# -- replay ------------------------------------------------------------------------------------

def test_replay_delivers_every_message_with_identical_fields_in_order(short_wall_bag):
    recorded = raw_messages(short_wall_bag)
    assert len(recorded) == 11 and len(recorded[topics.CLOCK]) == 1000
    got, summary, _ = replay_and_collect(short_wall_bag)
    assert summary.counts == {t: len(v) for t, v in recorded.items()}
    assert not summary.clock_synthesized and summary.loops == 1
    assert summary.sim_time == pytest.approx(0.999)
    msgtypes = replay.open_bag(short_wall_bag).msgtypes
    fields = read_bag_messages(short_wall_bag)
    for topic, msgs in recorded.items():
        assert len(got[topic]) == len(msgs), topic
        expected = [message_fields(m) for _, m in fields[topic]]
        assert decoded(got[topic], msgtypes[topic]) == expected, topic
        # Published raw, so even the CDR bytes (padding included) are the bag's.
        assert got[topic] == [raw for _, raw in msgs], topic
    # /clock: exactly the bag's clock, in order, one per step.
    clocks = [stamp_from_cdr(r) for r in got[topics.CLOCK]]
    assert clocks == [ns for ns, _ in recorded[topics.CLOCK]] == sorted(set(clocks))
    # Each step topic arrives in stamp order, one message per stamp.
    for topic in topics.STEP_TOPICS_CORE + topics.STEP_TOPICS_CONTACT:
        stamps = [stamp_from_cdr(r) for r in got[topic]]
        assert stamps == clocks, topic


def test_replay_of_a_10_s_bag_at_full_speed_loses_nothing(free_bag):
    # 10,000 messages per topic: more than Fast DDS keeps unread per in-process reader
    # (5000), so this holds only because the replay lets the recorder take them as they come.
    recorded = raw_messages(free_bag)
    got, summary, wall = replay_and_collect(free_bag)
    assert summary.counts == {t: len(v) for t, v in recorded.items()}
    for topic, msgs in recorded.items():
        assert len(got[topic]) == len(msgs) == 10_000, topic
        assert [stamp_from_cdr(r) for r in got[topic]] == [ns for ns, _ in msgs], topic
    fields = read_bag_messages(free_bag)
    for topic in (topics.JOINT_STATES, topics.EFFORT_COMMAND):
        assert decoded(got[topic], topics.TYPES[topic]) == \
            [message_fields(m) for _, m in fields[topic]], topic
    assert summary.wall_time < wall


def test_clock_is_synthesised_when_the_bag_has_none(short_wall_bag, tmp_path):
    bag = copy_bag(short_wall_bag, tmp_path / 'no_clock', drop=(topics.CLOCK,))
    opened = replay.open_bag(bag)
    assert topics.CLOCK not in opened.msgtypes
    got, summary, _ = replay_and_collect(bag)
    assert summary.clock_synthesized
    stamps = sorted({ns for msgs in raw_messages(bag).values() for ns, _ in msgs})
    assert [stamp_from_cdr(r) for r in got[topics.CLOCK]] == stamps
    assert summary.counts[topics.CLOCK] == len(stamps) == 1000
    js = decoded(got[topics.JOINT_STATES], 'sensor_msgs/msg/JointState')
    assert js == [message_fields(m) for _, m in read_bag_messages(bag)[topics.JOINT_STATES]]


def test_rate_1_takes_at_least_the_simulated_duration(short_wall_bag):
    got, summary, wall = replay_and_collect(short_wall_bag, rate=1.0)
    assert len(got[topics.JOINT_STATES]) == 1000
    assert summary.wall_time >= 0.9 * summary.sim_time
    assert wall >= 0.9 * 0.999     # a lower bound only: a busy machine may be slower


def test_replay_into_waits_for_a_subscriber_and_delivers_a_topic(short_wall_bag):
    with isolated_context() as context:
        executor = make_executor(context)
        recorder = Recorder(context, {topics.TARGET_POSE: topics.TYPES[topics.TARGET_POSE]})
        executor.add_node(recorder)
        try:
            summary = replay.replay_into(short_wall_bag, executor, context, rate=0,
                                         topic_names=[topics.TARGET_POSE], clock=False,
                                         wait_for_subscribers=1, wait_timeout=30.0)
            assert summary.counts == {topics.TARGET_POSE: 1000}
            assert spin_for(executor, lambda: recorder.total() >= 1000, 60.0), recorder.total()
        finally:
            executor.remove_node(recorder)
            recorder.destroy_node()
            executor.shutdown(timeout_sec=1.0)
    recorded = raw_messages(short_wall_bag)[topics.TARGET_POSE]
    assert [stamp_from_cdr(r) for r in recorder.got[topics.TARGET_POSE]] == [ns for ns, _ in recorded]


def test_topics_selection_keeps_clock_and_rejects_unknown(short_wall_bag):
    with isolated_context() as context:
        executor = make_executor(context)
        try:
            picked = replay.BagReplayer(short_wall_bag, context=context,
                                        topic_names=[topics.JOINT_STATES])
            assert picked.replayed == [topics.CLOCK, topics.JOINT_STATES]
            assert picked.wait_topics == [topics.JOINT_STATES]
            summary = picked.play(executor, rate=0)
            assert summary.counts == {topics.CLOCK: 1000, topics.JOINT_STATES: 1000}
            picked.destroy_node()
            no_clock = replay.BagReplayer(short_wall_bag, context=context, clock=False,
                                          topic_names=[topics.TARGET_POSE])
            assert no_clock.replayed == [topics.TARGET_POSE]
            no_clock.destroy_node()
            with pytest.raises(replay.Robot2RError, match='/nope is not in'):
                replay.BagReplayer(short_wall_bag, context=context, topic_names=['/nope'])
        finally:
            executor.shutdown(timeout_sec=1.0)


# -- the controller in the loop ----------------------------------------------------------------

@pytest.mark.parametrize('fixture', ['free_bag', 'wall_bag'])
def test_controller_in_the_loop_reproduces_the_recorded_commands_exactly(fixture, request):
    bag = request.getfixturevalue(fixture)
    with isolated_context() as context:
        result = replay.check_controller(bag, context=context)
    assert result.failure is None, result.failure
    assert result.config_source == 'bag'
    assert result.steps == 10_000
    expected = {t: 10_000 for t in (topics.EFFORT_COMMAND,) + topics.STEP_TOPICS_DIAGNOSTICS}
    assert result.compared == expected
    assert result.mismatches == 0 and result.first_mismatch is None, result.lines()
    assert not result.rejected
    assert result.identical


def test_a_tampered_effort_is_caught(short_wall_bag, tmp_path):
    changed = {}

    def edit(topic, i, msg):
        if topic == topics.EFFORT_COMMAND and i == 123:
            changed['effort'] = float(msg.effort[0])
            msg.effort = msg.effort.copy()     # deserialised arrays are read-only views
            msg.effort[0] = np.nextafter(msg.effort[0], math.inf)   # one ulp
            changed['tampered'] = float(msg.effort[0])
            return True
        if topic == topics.CONTROLLER_FORCE and i == 456:
            msg.wrench.force.y = -msg.wrench.force.y
            return True
        return False
    bag = copy_bag(short_wall_bag, tmp_path / 'tampered', edit=edit)
    assert changed['tampered'] != changed['effort']
    with isolated_context() as context:
        result = replay.check_controller(bag, context=context)
    assert result.failure is None
    assert not result.identical
    assert result.differ == {topics.EFFORT_COMMAND: 1, topics.CONTROLLER_FORCE: 1,
                             topics.CONTROLLER_TERMS: 0}
    assert result.mismatches == 2 and sum(result.missing.values()) == 0
    first = result.first_mismatch
    assert (first.topic, first.step, first.stamp_ns, first.field) == \
        (topics.EFFORT_COMMAND, 123, 123 * 1_000_000, 'effort[0]')
    assert first.recorded == changed['tampered'] and first.replayed == changed['effort']
    assert 'effort[0]' in '\n'.join(result.lines())


def test_compare_messages_is_bitwise():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    a = JointState(name=['joint1', 'joint2'], effort=[0.0, 1.0])
    b = JointState(name=['joint1', 'joint2'], effort=[-0.0, 1.0])
    raw_a, raw_b = serialize_message(a), serialize_message(b)
    assert replay.compare_messages(raw_a, raw_a, JointState) == []
    assert replay.compare_messages(raw_a, raw_b, JointState) == [('effort[0]', 0.0, -0.0)]
    c = JointState(name=['joint1'], effort=[0.0, 1.0])
    diffs = replay.compare_messages(raw_a, serialize_message(c), JointState)
    assert diffs[0][0] == 'name.size'


# -- the command line --------------------------------------------------------------------------
# Tests that start ROS capture with capfd: the events executor enables faulthandler, which
# needs a real stderr file descriptor.

@pytest.fixture
def domain(monkeypatch):
    """A free ROS domain for a command-line replay, through ROS_DOMAIN_ID as a user sets it."""
    lock = DomainLock(use_env=False)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lock.domain_id))
    yield lock.domain_id
    lock.release()


def test_cli_bad_path_is_a_one_line_error_exit_2(tmp_path, capsys):
    for argv in ([str(tmp_path / 'nope')], [str(tmp_path / 'nope'), '--check-controller']):
        assert replay.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith('robot-2r-replay: error: ') and 'no such file' in err
        assert err.count('\n') == 1 and 'Traceback' not in err
    (tmp_path / 'empty').mkdir()
    assert replay.main([str(tmp_path / 'empty')]) == 2
    assert 'not a rosbag2 bag' in capsys.readouterr().err


def test_a_bag_without_commands_cannot_be_checked(short_wall_bag, tmp_path, capsys):
    bag = copy_bag(short_wall_bag, tmp_path / 'no_commands', drop=(topics.EFFORT_COMMAND,))
    assert replay.main([str(bag), '--check-controller']) == 2
    err = capsys.readouterr().err
    assert 'no /effort_command messages: nothing to compare' in err and err.count('\n') == 1


def test_cli_usage_errors_exit_2(short_wall_bag, capfd, domain):
    assert replay.main([]) == 2
    assert replay.main([str(short_wall_bag), '--rate', '-1']) == 2
    assert replay.main([str(short_wall_bag), '--topics', '/nope']) == 2
    err = capfd.readouterr().err
    assert '/nope is not in' in err and 'Traceback' not in err
    assert replay.main(['--help']) == 0


def test_cli_replays_and_summarises(short_wall_bag, capfd, domain):
    assert replay.main([str(short_wall_bag), '--max-speed', '--json', '--quiet']) == 0
    out = json.loads(capfd.readouterr().out)
    assert out['counts'] == {t: len(v) for t, v in raw_messages(short_wall_bag).items()}
    assert out['domain_id'] == domain and out['rate'] == 0 and not out['interrupted']
    assert replay.main([str(short_wall_bag), '--max-speed', '--quiet',
                        '--topics', topics.JOINT_STATES]) == 0
    text = capfd.readouterr().out
    assert '/joint_states' in text and '/target_pose' not in text and 'total' in text


def test_cli_wait_for_subscribers_gives_up_after_the_timeout(short_wall_bag, capfd, domain):
    t0 = time.monotonic()
    assert replay.main([str(short_wall_bag), '--quiet', '--wait-for-subscribers', '1',
                        '--wait-timeout', '0.3']) == 1
    assert time.monotonic() - t0 < 30
    assert 'not matched after 0.3 s' in capfd.readouterr().err


def test_cli_check_controller_exit_codes(short_wall_bag, tmp_path, capfd):
    assert replay.main([str(short_wall_bag), '--check-controller', '--quiet']) == 0
    assert 'IDENTICAL' in capfd.readouterr().out

    def edit(topic, i, msg):
        if topic == topics.EFFORT_COMMAND and i == 7:
            msg.effort = msg.effort.copy()
            msg.effort[1] = np.nextafter(msg.effort[1], -math.inf)
            return True
        return False
    bag = copy_bag(short_wall_bag, tmp_path / 'tampered', edit=edit)
    assert replay.main([str(bag), '--lockstep-controller', '--json', '--quiet']) == 1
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
