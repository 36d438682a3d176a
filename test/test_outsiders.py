"""Outsiders (issue: "Nothing outside a run can stall it, corrupt it or crash it"): a
stranger flooding every input topic of a run on its ROS domain, a reliable reader outside
the run that stops acknowledging, and a second run started on a domain that already has one."""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from robot_2r import topics
from robot_2r.domain import DomainLock, ros_environment
from robot_2r.model.simtime import NS_PER_S
from robot_2r.testing.stranger import Stranger as _Stranger
from test.markers import only_jazzy, per_message
from test.test_reliability import DT_NS, PUBLISHER, STEP_TOPICS, Peer, SimRun, check_bag, payloads, wait_until

DURATION_NS = NS_PER_S   # the runs here last 1 s
STALLED_READER = Path(__file__).resolve().with_name('stalled_reader.py')
# The stalled-reader runs: 15,000 steps, more than a keep-all writer holds for a reader that
# never acknowledges (Fast DDS: 5000 samples) after the several thousand before it stops
# (it reads for 0.5 s of wall time after its first sample; in one process the run steps at
# 2-3 kHz while DDS is written for it, 7 kHz without). The test checks that at least
# KEEP_ALL_DEPTH + 1000 steps were left when it stopped: otherwise it proved nothing.
STALL_DURATION = 15
KEEP_ALL_DEPTH = 5000


def Stranger(domain_id: int):  # noqa: N802 - the flood of robot_2r.testing.stranger, for these 1 s runs
    return _Stranger(domain_id, duration_ns=DURATION_NS, dt_ns=DT_NS)


Stranger.PARAMS = _Stranger.PARAMS


def run_beside_a_stranger(tmp_path, *args: str) -> tuple[SimRun, int, int, int]:
    """A 1 s contact_wall run (``args`` added) with a Stranger flooding its domain: the
    run, its exit code, and what the stranger sent (all, impostors)."""
    lock = DomainLock(use_env=False)
    try:
        with Stranger(lock.domain_id) as stranger:
            env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
            params = tmp_path / 'stranger.yaml'
            params.write_text(Stranger.PARAMS)
            run = SimRun(tmp_path, 'run', '--scenario', 'contact_wall', '--duration', '1', *args,
                         '--params-file', str(params), env=env)
            code = run.finish()
            return run, code, stranger.sent, stranger.impostors
    finally:
        lock.release()


@pytest.fixture(scope='module')
def clean_wall(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('clean_wall')
    run = SimRun(tmp, 'clean', '--scenario', 'contact_wall', '--duration', '1')
    assert run.finish() == 0, run.stderr[-5:]
    return payloads(run.bag)


@per_message
@pytest.mark.parametrize('mode', ['in-process', 'processes'])
def test_a_stranger_flooding_every_input_changes_nothing(tmp_path, clean_wall, mode):
    run, code, sent, impostors = run_beside_a_stranger(tmp_path, '--mode', mode)
    assert code == 0, run.stderr[-10:]
    summary = run.summary
    assert summary['steps'] == 1000 and summary['failure'] is None
    assert sent > 500 and impostors > 250
    rejected = summary['rejected']
    assert rejected.get(topics.EFFORT_COMMAND, 0) > 0 and rejected.get(topics.CONTACT_WRENCH, 0) > 0, rejected
    assert summary['strangers'] == 2  # its /effort_command and /contact/wrench publishers
    for topic in (topics.EFFORT_COMMAND, topics.CONTACT_WRENCH):
        lines = [line for line in run.stderr if f'[plant]: a stranger on {topic} (publisher ' in line]
        assert len(lines) == 1, run.stderr  # logged once, naming the node once discovery has
        assert 'node /stranger)' in lines[0] or 'node not known yet)' in lines[0], lines
    assert not any('Traceback' in line for line in run.stderr)
    got = payloads(run.bag)
    assert got[topics.JOINT_STATES] == clean_wall[topics.JOINT_STATES]  # field by field
    assert got == clean_wall  # nothing of the stranger's in the bag, impostors included
    assert bag_counts(run.bag) == {t: len(v) for t, v in clean_wall.items()}
    assert all(bag_counts(run.bag)[t] == 1000 for t in clean_wall
               if t not in topics.LATCHED_TOPICS + topics.EVENT_TOPICS)


@only_jazzy
@pytest.mark.parametrize('mode, pace', [('in-process', ()), ('processes', ()), ('in-process', ('--real-time', '1'))])
def test_on_jazzy_a_stranger_on_an_input_stops_the_run_in_one_line(tmp_path, clean_wall, mode, pace):
    """Jazzy, the same flood, in lockstep or free-running (--real-time 1): whose a message on
    an input is cannot be told, so the run ends, never stalled, failed (exit 1) with one
    line saying so; the bag holds nothing of the stranger's (in lockstep: the clean run's
    first steps)."""
    run, code, _, _ = run_beside_a_stranger(tmp_path, '--mode', mode, *pace)
    assert code == 1, run.stderr[-10:]
    failure = run.summary['failure']
    assert 'whose it is cannot be told' in failure and 'Kilted tells them apart' in failure, failure
    assert not any('Traceback' in line for line in run.stderr)
    got = payloads(run.bag)
    for topic, messages in got.items():
        if not pace:
            assert messages == clean_wall[topic][:len(messages)], topic  # a prefix of the clean run
    from robot_2r.testing import read_bag_messages
    commands = read_bag_messages(run.bag).get(topics.EFFORT_COMMAND, [])
    assert not any(list(m.effort) == [5.0, -5.0] for _, m in commands)  # none of its impostors


def bag_counts(bag):
    """metadata.yaml's message count per topic."""
    import yaml
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}


@per_message
def test_free_running_with_a_stranger_never_stalls(tmp_path):
    run, code, _, _ = run_beside_a_stranger(tmp_path, '--real-time', '1')
    assert code == 0, run.stderr[-10:]
    summary = run.summary
    assert summary['steps'] == 1000
    assert sum(summary['rejected'].values()) > 0 and summary['strangers'] >= 2
    assert summary['watchdog_steps'] < 50, summary  # the commands kept coming
    from robot_2r.testing import read_bag_messages
    commands = [m for _, m in read_bag_messages(run.bag)[topics.EFFORT_COMMAND]]
    assert len(commands) > 900
    assert all(math.isfinite(e) for m in commands for e in m.effort)
    assert not any(list(m.effort) == [5.0, -5.0] for m in commands)  # none of its impostors


@pytest.mark.parametrize('first_mode', ['processes', 'in-process'])
def test_a_second_run_on_a_domain_with_a_run_is_refused(tmp_path, first_mode):
    """A run of about 3 s on ROS_DOMAIN_ID=N, then a second on N in the other mode: exit 2, one line
    naming the domain and the first run, before any node starts; the first goes on
    untouched (exit 0, its bag equal to a clean run's)."""
    second_mode = 'in-process' if first_mode == 'processes' else 'processes'
    # ~3 s of wall time either way: in-process runs step at about 7x real time, processes at 1x
    duration = '3' if first_mode == 'processes' else '20'
    clean = SimRun(tmp_path, 'clean', '--scenario', 'free', '--duration', duration)
    assert clean.finish() == 0
    lock = DomainLock(use_env=False)
    try:
        env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
        first = SimRun(tmp_path, 'first', '--scenario', 'free', '--duration', duration, '--mode', first_mode, env=env)
        first.nodes()
        second = SimRun(tmp_path, 'second', '--scenario', 'free', '--duration', '1', '--mode', second_mode, env=env)
        assert second.finish() == 2
        assert first.proc.poll() is None  # refused while the first still ran
        code = first.finish()
    finally:
        lock.release()
    lines = second.stderr
    assert len(lines) == 1, lines
    assert lines[0].startswith(f'robot-2r-sim: error: ROS_DOMAIN_ID={lock.domain_id} already has a run (')
    assert not second.bag.exists() and not second.run_file.exists()
    assert code == 0, first.stderr[-5:]
    assert first.summary['rejected'] == {}
    check_bag(first.bag)
    assert payloads(first.bag) == payloads(clean.bag)


def test_a_run_elsewhere_on_the_domain_is_seen_in_the_graph(tmp_path):
    """A /clock publisher that holds no run lock of ours (another machine's run, a replay):
    the graph shows it, and the run is refused naming its node."""
    lock = DomainLock(use_env=False)
    try:
        with Peer(lock.domain_id, 'someone_elses_plant') as peer:
            from rosgraph_msgs.msg import Clock
            peer.node.create_publisher(Clock, topics.CLOCK, 10)
            env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
            run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '0.1', env=env)
            assert run.finish() == 2
    finally:
        lock.release()
    assert run.stderr == [f'robot-2r-sim: error: ROS_DOMAIN_ID={lock.domain_id} already has a run (a /clock '
                          'publisher: node /someone_elses_plant); wait for it to end or set another ROS_DOMAIN_ID']


def test_the_step_gate():
    from robot_2r.nodes.common import StepGate
    reasons = []
    gate = StepGate(DT_NS)
    assert gate.take(DT_NS, reasons.append) is None        # the first must be t_0
    assert gate.take(0, reasons.append) == StepGate.NEXT
    assert gate.take(0, reasons.append) == StepGate.REPEAT
    assert gate.take(8 * NS_PER_S, reasons.append) is None  # far ahead, on the grid
    assert gate.take(DT_NS + 1, reasons.append) is None     # off the grid
    assert gate.take(DT_NS, reasons.append) == StepGate.NEXT  # the run's own next step still passes
    assert gate.ns == DT_NS and len(reasons) == 3
    assert 'off the step grid' in reasons[2] and 'ahead of the run' in reasons[1]


_ = wait_until  # re-exported helpers of test_reliability


@per_message
@pytest.mark.parametrize('mode', ['in-process', 'processes'])
def test_an_outside_controller_is_bound_by_its_first_answer(tmp_path, mode):
    """examples/pd_controller in the impedance controller's place, a stranger sending
    impostor commands for every step from t_0 on: the plant is bound to the controller
    that answered t_0, so the recorded path is the PD law's monolithic loop to 1e-9 rad and
    the run's bag holds not one impostor. (The stranger floods /effort_command only: the
    example, plain rclpy, checks nothing of what it reads.)"""
    import robot_2r
    from robot_2r.domain import ros_environment
    from test import test_examples as ex
    lock = DomainLock(use_env=False)
    params = tmp_path / 'stranger.yaml'
    params.write_text(Stranger.PARAMS)
    proc = None
    try:
        with _Stranger(lock.domain_id, duration_ns=round(ex.DURATION * NS_PER_S), dt_ns=DT_NS,
                       only=(topics.EFFORT_COMMAND,)) as stranger:
            common = dict(duration=ex.DURATION, bag=tmp_path / 'bag', without=('impedance_controller',),
                          params_files=(str(params),), domain_id=lock.domain_id)
            if mode == 'in-process':
                module = ex.load_example('pd_controller')
                result = robot_2r.simulate('free', extra_nodes=[
                    lambda context: ex._build(module, 'PdController', ex.PD, context)], **common)
            else:
                argv = [sys.executable, str(ex.EXAMPLES / 'pd_controller.py'), '--ros-args']
                for k, v in ex.PD.items():
                    argv += ['-p', f'{k}:={ex._ros_arg(v)}']
                proc = subprocess.Popen(argv, env=ros_environment(lock.domain_id),
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                result = robot_2r.simulate('free', mode='processes', **common)
            impostors = stranger.impostors
    finally:
        if proc is not None:
            ex._stop(proc)
        lock.release()
    assert result.ok and result.steps == ex.STEPS, result.failure
    assert impostors > 20  # it flooded the whole run (~1 impostor per 2 ms of wall time)
    summary = result.summary()
    assert summary['strangers'] >= 1 and summary['rejected'].get(topics.EFFORT_COMMAND, 0) > 0, summary
    assert ex._path_error(result.bag, ex.pd_reference(), ex.STEPS) < 1e-9
    from robot_2r.testing import read_bag_messages
    commands = read_bag_messages(result.bag, topics=[topics.EFFORT_COMMAND])[topics.EFFORT_COMMAND]
    assert len(commands) == ex.STEPS and not any(list(m.effort) == [5.0, -5.0] for _, m in commands)


@pytest.fixture(scope='module')
def clean_long_wall(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('clean_long_wall')
    run = SimRun(tmp, 'clean', '--scenario', 'contact_wall', '--duration', str(STALL_DURATION))
    assert run.finish() == 0, run.stderr[-5:]
    return payloads(run.bag)


@pytest.mark.parametrize('pace', [(), ('--real-time', '1')], ids=['lockstep', 'free-running'])
def test_a_stalled_reader_outside_the_run_changes_nothing(tmp_path, clean_long_wall, pace):
    """A reliable keep-all reader of /joint_states in another process (a paused ``ros2
    topic echo``) that stops acknowledging early in a 15 s contact_wall run: the run goes to
    its end (exit 0, no traceback) and its bag is complete, in lockstep equal to the bag of
    a run without it, message by message. (With keep-all writers the plant's publish
    failed 5000 samples after the reader stopped.)"""
    lock = DomainLock(use_env=False)
    out = tmp_path / 'reader.out'
    try:
        env = ros_environment(lock.domain_id)
        with open(out, 'w') as f:
            reader = subprocess.Popen([sys.executable, str(STALLED_READER), topics.JOINT_STATES], env=env,
                                      stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            wait_until(lambda: 'subscribed' in out.read_text() or reader.poll() is not None, 30, 'the reader')
            assert reader.poll() is None, out.read_text()
            run = SimRun(tmp_path, 'run', '--scenario', 'contact_wall', '--duration', str(STALL_DURATION),
                         *pace, env=env)
            wait_until(lambda: 'stopping' in out.read_text(), 60, 'the reader to stop', run)
            stopped_at = float(out.read_text().split('stopping at ', 1)[1].split()[0])
            wait_until(lambda: open(f'/proc/{reader.pid}/stat').read().rsplit(')', 1)[1].split()[0] == 'T',
                       10, 'the reader stopped')
            code = run.finish()
        finally:
            reader.kill()
            reader.wait()
    finally:
        lock.release()
    left = round((STALL_DURATION - stopped_at) * 1000)
    assert left > KEEP_ALL_DEPTH + 1000, f'the reader stopped at {stopped_at} s: {left} steps left'
    assert code == 0, run.stderr[-10:]
    assert not any('Traceback' in line for line in run.stderr)
    assert run.summary['steps'] == STALL_DURATION * 1000 and run.summary['failure'] is None
    # Free-running, a plant that fell a step or more behind stepped back to back, and an
    # answering node may then answer only the later step (docs/design.md section 4): its
    # topics need only be on the grid, each step at most once. The plant's own are whole.
    lagged = bool(pace) and run.summary['worst_lag_s'] > DT_NS / NS_PER_S
    answers = [t for t in STEP_TOPICS if PUBLISHER.get(t) != 'plant'] if lagged else []
    counts = check_bag(run.bag, may_skip=answers)  # the others' stamps 0, dt, 2 dt, ... without a gap
    assert all(counts[t] == STALL_DURATION * 1000 for t in clean_long_wall
               if t in STEP_TOPICS and t not in answers), counts
    if not pace:
        assert payloads(run.bag) == clean_long_wall
