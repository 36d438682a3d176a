"""Reliability (issue 7): bad configuration, killed nodes, stop signals, the free-running
watchdog, and isolation between runs - with real robot-2r-sim processes, real signals and
real bags.

Every wait is bounded: a run's progress is awaited by polling its run file (pids) and its
bag's mcap file (the recorder flushes 1 MiB chunks) with a deadline, never by sleeping.
A bag is checked two independent ways: rosbags' AnyReader (what users read with) and the
mcap library's own reader of the .mcap file against the counts of metadata.yaml.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
import yaml

from robot_2r import config as cfg
from robot_2r import sim, topics
from robot_2r.domain import DomainLock
from robot_2r.model.simtime import NS_PER_S
from robot_2r.testing import message_fields, read_bag_messages
from robot_2r.testing.stranger import Peer
from test.markers import per_message
from test.nodes.test_plant import GHOST

SIM = str(Path(sys.executable).parent / 'robot-2r-sim')
DT_NS = 1_000_000
CHUNK = 1 << 20                      # rosbags flushes mcap chunks of 1 MiB
STEP_TOPICS = [t for t in topics.TYPES if t not in topics.LATCHED_TOPICS + topics.EVENT_TOPICS]
PUBLISHER = {t: node for node, pubs in topics.PUBLISHES.items() for t in pubs}
PUBLISHER.update({topics.CONTROLLER_FORCE: 'impedance_controller', topics.CONTROLLER_TERMS: 'impedance_controller'})
STOP_WITHIN = 10.0                   # s of wall time from a fault to robot-2r-sim's exit


# --- helpers --------------------------------------------------------------------------------
def wait_until(predicate, timeout: float, what: str, run: SimRun | None = None):
    """Poll ``predicate`` every 20 ms until it returns something truthy; fail after
    ``timeout`` s, or as soon as ``run`` exits."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if run is not None and run.proc.poll() is not None:
            pytest.fail(f'robot-2r-sim exited ({run.proc.returncode}) while waiting for {what}: {run.err_tail()}')
        time.sleep(0.02)
    pytest.fail(f'timed out after {timeout:g} s waiting for {what}')


class SimRun:
    """robot-2r-sim (the console script) as a child process: --json summary on stdout,
    stderr to a file, a run file listing its nodes' pids."""

    def __init__(self, tmp_path: Path, name: str, *args: str, env: dict | None = None):
        """``env`` defaults to this environment less ROS_DOMAIN_ID: the run takes a free
        ROS domain of its own."""
        env = _env_without_domain() if env is None else env
        self.bag = tmp_path / name
        self.run_file = tmp_path / f'{name}.run.json'
        self._out = open(tmp_path / f'{name}.out', 'w+')
        self._err = open(tmp_path / f'{name}.err', 'w+')
        self.proc = subprocess.Popen(
            [SIM, '--bag', str(self.bag), '--quiet', '--json', '--run-file', str(self.run_file), *args],
            stdout=self._out, stderr=self._err, stdin=subprocess.DEVNULL, env=env)
        self.code = self.summary = None
        self.stderr: list[str] = []

    def nodes(self, timeout: float = 30.0) -> dict[str, int]:
        info = wait_until(lambda: self.run_file.is_file() and json.loads(self.run_file.read_text()),
                          timeout, 'the run file', self)
        return info['nodes']

    def wait_recorded(self, nbytes: int = CHUNK + 200_000, timeout: float = 60.0) -> None:
        """Until the bag's mcap file holds ``nbytes`` (a first chunk is on disk)."""
        mcap = self.bag / f'{self.bag.name}.mcap'
        wait_until(lambda: mcap.is_file() and mcap.stat().st_size >= nbytes, timeout,
                   f'{nbytes} bytes in {mcap}', self)

    def err_tail(self, lines: int = 8) -> str:
        self._err.flush()
        return ' | '.join(Path(self._err.name).read_text().splitlines()[-lines:])

    def finish(self, timeout: float = 120.0) -> int:
        try:
            self.code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f'robot-2r-sim still running after {timeout:g} s')
        self._out.seek(0)
        self._err.seek(0)
        out = self._out.read().strip().splitlines()
        self.summary = json.loads(out[-1]) if out else None
        self.stderr = self._err.read().splitlines()
        self._out.close()
        self._err.close()
        return self.code

    def sim_lines(self) -> list[str]:
        """robot-2r-sim's own stderr lines (the nodes' log lines share the stream)."""
        return [line for line in self.stderr if line.startswith('robot-2r-sim: ')]


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f'/proc/{pid}/stat') as f:  # a zombie has exited too
        return f.read().rsplit(')', 1)[1].split()[0] == 'Z'


def check_bag(bag: Path, may_skip: Sequence[str] = ()) -> dict[str, int]:
    """The bag is readable and closed consistently: metadata.yaml's count per topic equals
    the messages the mcap file holds (read by the mcap library, not by rosbags), rosbags
    reads the same, and every per-step topic's stamps run 0, dt, 2 dt, ... without a gap
    (those of ``may_skip``: on that grid, rising, a step at most once).
    Returns the message count per topic."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    meta = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
    assert info['message_count'] == sum(meta.values())
    in_mcap: dict[str, int] = defaultdict(int)
    for path in info['relative_file_paths']:
        with open(bag / path, 'rb') as f:
            for _schema, channel, _message in make_reader(f).iter_messages():
                in_mcap[channel.topic] += 1
    assert {t: n for t, n in meta.items() if n} == dict(in_mcap)
    times: dict[str, list[int]] = defaultdict(list)
    with AnyReader([bag]) as reader:
        for conn, ns, _raw in reader.messages():
            times[conn.topic].append(ns)
    assert {t: len(v) for t, v in times.items()} == dict(in_mcap)
    for topic, stamps in times.items():
        if topic in may_skip:
            assert all(ns % DT_NS == 0 for ns in stamps) and all(a < b for a, b in zip(stamps, stamps[1:])), \
                f'{topic}: stamps off the grid or not rising'
        elif topic in STEP_TOPICS:
            assert stamps == list(range(0, len(stamps) * DT_NS, DT_NS)), f'{topic}: stamps not contiguous from 0'
    return {t: len(times.get(t, [])) for t in meta}


def step_counts(counts: dict[str, int]) -> dict[str, int]:
    return {t: n for t, n in counts.items() if t in STEP_TOPICS}


def payloads(bag: Path, drop=lambda topic, msg: False) -> dict[str, list]:
    return {topic: [(ns, message_fields(m)) for ns, m in msgs if not drop(topic, m)]
            for topic, msgs in read_bag_messages(bag).items()}


@pytest.fixture(scope='module')
def clean_run(tmp_path_factory) -> tuple[Path, dict]:
    """A solo 2 s run of the free scenario, in-process: the reference the isolation tests
    compare with, message by message."""
    tmp = tmp_path_factory.mktemp('clean')
    run = SimRun(tmp, 'clean', '--scenario', 'free', '--duration', '2')
    assert run.finish() == 0, run.stderr
    return run.bag, payloads(run.bag)


STRAY_RUN = 6.0  # s simulated: long enough for the stray to hear 1000 states at its own pace


@pytest.fixture(scope='module')
def clean_stray_run(tmp_path_factory) -> dict:
    """A solo run of the free scenario as long as the same-domain stray's (STRAY_RUN s)."""
    tmp = tmp_path_factory.mktemp('clean-stray')
    run = SimRun(tmp, 'clean', '--scenario', 'free', '--duration', str(STRAY_RUN))
    assert run.finish() == 0, run.stderr
    return payloads(run.bag)


# --- 1. bad configuration ---------------------------------------------------------------------
def _files(tmp_path: Path) -> dict[str, Path]:
    texts = {
        'mass': '/**:\n  ros__parameters:\n    m2: 0.0\n',
        'length': '/**:\n  ros__parameters:\n    l1: -0.4\n',
        'reach': 'trajectory_generator:\n  ros__parameters:\n    ax: 0.7\n',
        'stiffness': 'impedance_controller:\n  ros__parameters:\n    stiffness: [600.0, 10.0, 0.0, 600.0]\n',
        'damping': 'impedance_controller:\n  ros__parameters:\n    damping: [100.0, 0.0, 0.0, -1.0]\n',
        'dt': '/**:\n  ros__parameters:\n    dt: 0.0\n',
        'yaml': 'plant:\n  ros__parameters: [unclosed\n',
        'contact': 'contact_emulator:\n  ros__parameters:\n    stiffness: -1.0\n',
        'param': 'plant:\n  ros__parameters:\n    dureation: 5.0\n',
        'node': 'planet:\n  ros__parameters:\n    duration: 5.0\n',
        'type': '/**:\n  ros__parameters:\n    m1: "2.0"\n',
        'length2': 'plant:\n  ros__parameters:\n    initial_position: [0.0]\n',
    }
    out = {}
    for name, text in texts.items():
        out[name] = tmp_path / f'{name}.yaml'
        out[name].write_text(text)
    return out


BAD = [  # (arguments, with {name} a params file of _files; the one line robot-2r-sim prints)
    ('--params-file {mass}', '/**.m2: must be positive, got 0.0'),
    ('--params-file {length}', '/**.l1: must be positive, got -0.4'),
    ('--params-file {reach}', 'trajectory_generator.ax/ay/bx/by: the target ellipse spans radii 0.400..0.863 m, '
                              'outside the reachable annulus |l1 - l2| <= r <= l1 + l2 = 0.000..0.800 m'),
    ('--params-file {stiffness}', 'impedance_controller.stiffness: must be symmetric, got [600.0, 10.0, 0.0, 600.0]'),
    ('--params-file {damping}', 'impedance_controller.damping: must be positive definite, got [100.0, 0.0, 0.0, -1.0]'),
    ('--params-file {dt}', '/**.dt: must be positive, got 0.0'),
    ('--scenario nope', "--scenario: unknown scenario 'nope' (known: contact_box, contact_disk, contact_wall, free)"),
    ('--params-file {missing}', "--params-file: no such file '{missing}'"),
    ('--params-file {yaml}', "--params-file: '{yaml}' is not valid YAML: expected ',' or ']', "
                             "but got '<stream end>' at line 3, column 1"),
    ('--scenario contact_wall --params-file {contact}', 'contact_emulator.stiffness: must be >= 0, got -1.0'),
    ('--params-file {param}', 'plant.dureation: unknown parameter'),
    ('--params-file {node}', "--params-file: unknown node section 'planet' (known: /**, plant, trajectory_generator, "
                             'impedance_controller, contact_emulator, arm_display, bag_recorder)'),
    ('--params-file {type}', "/**.m1: expected a number, got '2.0'"),
    ('--params-file {length2}', 'plant.initial_position: expected 2 numbers, got 1'),
    ('--duration -1', '--duration: must be a number of seconds >= 0 (0: until stopped), got -1.0'),
    ('--real-time 0', '--real-time: must be a positive factor, got 0.0'),
    ('--duration abc', "argument --duration: invalid float value: 'abc'"),
    ('--without nope', "argument --without: invalid choice: 'nope' (choose from 'trajectory_generator', "
                       "'impedance_controller', 'contact_emulator')"),
]
BAD_IDS = ['mass', 'length', 'reach', 'K', 'D', 'dt', 'scenario', 'missing-file', 'yaml', 'contact-k',
           'param-name', 'node-section', 'type', 'array-length', 'duration', 'real-time', 'not-a-number', 'without']


@pytest.mark.parametrize('args, line', BAD, ids=BAD_IDS)
def test_bad_configuration_exits_2_with_one_line_before_any_node_starts(tmp_path, args, line):
    """The console script, in --mode processes: exit 2, exactly one stderr line naming the
    field and the reason, no traceback, no node started (no run file, no bag)."""
    files = {**_files(tmp_path), 'missing': tmp_path / 'missing.yaml'}
    argv = [a.format(**files) for a in args.split()]
    bag, run_file = tmp_path / 'bag', tmp_path / 'run.json'
    done = subprocess.run([SIM, *argv, '--mode', 'processes', '--bag', str(bag), '--run-file', str(run_file)],
                          capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 2
    assert done.stderr.splitlines() == ['robot-2r-sim: error: ' + line.format(**files)]
    assert done.stdout == ''
    assert not bag.exists() and not run_file.exists()


@pytest.mark.parametrize('args, line', BAD, ids=BAD_IDS)
def test_bad_configuration_through_sim_main(tmp_path, capfd, args, line):
    files = {**_files(tmp_path), 'missing': tmp_path / 'missing.yaml'}
    argv = [a.format(**files) for a in args.split()]
    assert sim.main([*argv, '--bag', str(tmp_path / 'bag')]) == 2
    out, err = capfd.readouterr()
    assert err.splitlines() == ['robot-2r-sim: error: ' + line.format(**files)] and out == ''
    assert not (tmp_path / 'bag').exists()


def test_bad_environment_and_existing_bag_exit_2(tmp_path):
    env = {**os.environ, 'ROS_DOMAIN_ID': 'abc'}
    done = subprocess.run([SIM, '--bag', str(tmp_path / 'b')], capture_output=True, text=True, env=env, timeout=60)
    assert (done.returncode, done.stderr.splitlines()) == (
        2, ["robot-2r-sim: error: ROS_DOMAIN_ID: must be a whole number 0..232, got 'abc'"])
    (tmp_path / 'there').mkdir()
    done = subprocess.run([SIM, '--bag', str(tmp_path / 'there')], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stderr.splitlines()) == (
        2, [f'robot-2r-sim: error: --bag: {tmp_path / "there"} exists already'])


# --- 2. a node killed mid-run (--mode processes) ---------------------------------------------
@pytest.mark.parametrize('victim', ['plant', 'trajectory_generator', 'impedance_controller',
                                    'contact_emulator', 'bag_recorder'])
def test_killing_a_node_stops_the_run_and_keeps_the_bag(tmp_path, victim):
    """SIGKILL one node of a 30 s wall-contact run once a first chunk is on disk: the others
    are stopped within a few seconds, robot-2r-sim exits 1 naming the node in its one last
    line, and the bag reads back with every message up to the failure.

    Counts: each per-step topic holds stamps 0..n-1 without a gap. The plant (when alive)
    holds its last state: states = steps + 1, and every answering node still alive answered
    every state the plant stepped on (>= steps). A node killed by SIGKILL may die between
    the publishes of one step (the controller's command is out, its torque terms not), so
    its own topics may lag one more: >= steps - 1, and within 1 of each other.
    A killed recorder cannot close its bag; robot-2r-sim rebuilds it from the complete
    chunks (robot_2r.recover): a prefix of what was recorded, the last <= 1 MiB lost."""
    run = SimRun(tmp_path, 'run', '--scenario', 'contact_wall', '--duration', '30', '--mode', 'processes')
    pids = run.nodes()
    assert set(pids) == set(cfg.NODES) - {'arm_display'}  # the display runs with --display only
    run.wait_recorded()
    os.kill(pids[victim], signal.SIGKILL)
    killed_at = time.monotonic()
    code = run.finish()
    stopped_in = time.monotonic() - killed_at
    assert code == 1
    assert stopped_in < STOP_WITHIN
    assert all(gone(pid) for pid in pids.values())
    lines = run.sim_lines()
    assert len(lines) == 1 and not any('Traceback' in line for line in run.stderr)
    assert lines[0].startswith(f'robot-2r-sim: run failed: node {victim} died (signal 9)')
    counts = step_counts(check_bag(run.bag))
    assert min(counts.values()) > 500  # it was well under way
    by_node = defaultdict(list)
    for topic, n in counts.items():
        by_node[PUBLISHER[topic]].append(n)
    assert all(max(ns) - min(ns) <= 1 for ns in by_node.values()), counts
    assert max(counts.values()) - min(counts.values()) <= 2, counts
    steps = run.summary['steps']
    if victim == 'bag_recorder':
        assert lines[0].endswith('bag recovered from its complete chunks: '
                                 f'{sum(check_bag(run.bag).values())} messages, the last <= 1 MiB '
                                 'the recorder still held is lost')
        assert run.summary['bag_recovered']
        custom = yaml.safe_load((run.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
        assert json.loads(custom[topics.BAG_CONFIG_KEY])['scenario'] == 'contact_wall'
        assert 'bag_recorder died (signal 9)' in custom['robot_2r.recovered']
        assert max(counts.values()) <= steps + 1
    elif victim == 'plant':
        assert steps == counts[topics.CLOCK] - 1  # robot-2r-sim read how far it got from the bag
    else:
        assert lines[0] == f'robot-2r-sim: run failed: node {victim} died (signal 9)'
        for topic, n in counts.items():
            owner = PUBLISHER[topic]
            if owner == 'plant':
                assert n == steps + 1, topic
            else:
                assert (steps - 1 if owner == victim else steps) <= n <= steps + 1, (topic, n, steps)


def test_a_killed_robot_2r_sim_leaves_no_node_behind(tmp_path):
    """SIGKILL robot-2r-sim itself (it cannot clean up): the kernel sends each node SIGTERM
    (PR_SET_PDEATHSIG), so every node exits and the recorder still closes the bag."""
    run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '30', '--mode', 'processes')
    pids = run.nodes()
    run.wait_recorded()
    run.proc.kill()
    assert run.finish() == -signal.SIGKILL
    wait_until(lambda: all(gone(p) for p in pids.values()), STOP_WITHIN, 'every node to exit')
    wait_until(lambda: (run.bag / 'metadata.yaml').is_file(), 5.0, 'metadata.yaml')
    counts = step_counts(check_bag(run.bag))
    assert max(counts.values()) - min(counts.values()) <= 1
    assert counts[topics.JOINT_STATES] == max(counts.values())


def test_a_killed_robot_2r_sim_holds_its_domain_until_its_last_node_has_gone(tmp_path):
    """SIGKILL robot-2r-sim while one of its nodes is stopped (SIGSTOP: it cannot act on
    the SIGTERM the kernel sends it): the run's domain and run locks are still held, by the
    nodes, so no other run takes the domain while a node of this one is on it; once the
    node is let go and has exited, the domain is free. (The locks used to go with
    robot-2r-sim, and the next run took the domain with the old run's nodes still on it.)"""
    from robot_2r.domain import RunLock
    from robot_2r.errors import Robot2RError
    run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '30', '--mode', 'processes')
    pids = run.nodes()
    domain = json.loads(run.run_file.read_text())['domain_id']
    run.wait_recorded(nbytes=1)
    os.kill(pids['trajectory_generator'], signal.SIGSTOP)
    try:
        run.proc.kill()
        assert run.finish() == -signal.SIGKILL
        assert not gone(pids['trajectory_generator'])
        with pytest.raises(Robot2RError, match='no free ROS domain'):
            DomainLock(use_env=False, domains=[domain])
        with pytest.raises(Robot2RError, match=f'ROS_DOMAIN_ID={domain} already has a run'):
            RunLock(domain)
    finally:
        os.kill(pids['trajectory_generator'], signal.SIGCONT)
    wait_until(lambda: all(gone(p) for p in pids.values()), STOP_WITHIN, 'every node to exit')
    # Free now: taken (and let go) within a few seconds. Another test process on this machine
    # may take the domain the moment it is free, and hold it for a test of its own.
    wait_until(lambda: _takes(lambda: DomainLock(use_env=False, domains=[domain])), 10.0, 'the domain lock')
    wait_until(lambda: _takes(lambda: RunLock(domain)), 10.0, 'the run lock')


def _takes(take) -> bool:
    """Whether the lock ``take()`` makes can be had now (it is let go at once)."""
    from robot_2r.errors import Robot2RError
    try:
        take().release()
    except Robot2RError:
        return False
    return True




def test_a_start_beside_a_killed_writer_does_not_wait_for_it(tmp_path):
    """A trajectory generator's writer of /target_twist on the domain, SIGKILLed (its
    participant cannot say goodbye: a participant that saw it keeps it until its lease
    ends, 20 s), and a run started at once on that domain beside such a participant: the
    run's own, new participants never see the dead writer, so the start does not wait for
    it (with start_timeout 10 s, shorter than the lease, a wait would fail the run)."""
    from geometry_msgs.msg import TwistStamped

    lock = DomainLock(use_env=False)
    params = tmp_path / 'quick.yaml'
    params.write_text('plant:\n  ros__parameters:\n    start_timeout: 10.0\n')
    try:
        with Peer(lock.domain_id, 'observer') as observer:
            ghost = subprocess.Popen([sys.executable, '-c', GHOST, str(lock.domain_id)], stdout=subprocess.PIPE,
                                     text=True, env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
            try:
                assert ghost.stdout.readline().strip() == 'up'
                seen = observer.node.create_subscription(TwistStamped, topics.TARGET_TWIST, lambda _m: None, 10)
                wait_until(lambda: seen.get_publisher_count() == 1, 20.0, 'the observer matched with the writer')
            finally:
                ghost.kill()
                ghost.wait()
            assert observer.node.count_publishers(topics.TARGET_TWIST) == 1  # dead, still in its graph
            run = SimRun(tmp_path, 'run', '--scenario', 'contact_wall', '--duration', '0.2', '--mode', 'processes',
                         '--params-file', str(params), env={**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)})
            code = run.finish()
    finally:
        lock.release()
    assert code == 0, run.stderr
    assert run.summary['steps'] == 200 and run.summary['strangers'] == 0


# --- 3. SIGINT / SIGTERM to robot-2r-sim --------------------------------------------------------
@pytest.mark.parametrize('mode', ['in-process', 'processes'])
@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_stop_signal_closes_the_bag_cleanly(tmp_path, mode, signum):
    """Ctrl-C or SIGTERM mid-run: exit 128 + N, one line 'stopped by a signal (SIG...)', and
    a closed bag whose metadata counts equal what the mcap holds. Nothing is lost: the bag
    holds the plant's last state (states = steps + 1) and every answer to it."""
    run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '30', '--mode', mode)
    run.nodes()
    run.wait_recorded()
    run.proc.send_signal(signum)
    sent = time.monotonic()
    code = run.finish()
    assert time.monotonic() - sent < STOP_WITHIN
    name = signal.Signals(signum).name
    assert code == 128 + signum
    assert [line for line in run.stderr if 'stopped by a signal' in line] == run.sim_lines()
    assert len(run.sim_lines()) == 1
    assert run.sim_lines()[0].startswith(f'robot-2r-sim: stopped by a signal ({name}) at t = ')
    assert run.sim_lines()[0].endswith(f'; bag {run.bag} closed')
    assert not any('Traceback' in line for line in run.stderr)
    assert run.summary['signal'] == name and run.summary['failure'] == f'stopped by a signal ({name})'
    steps = run.summary['steps']
    assert 500 < steps < 30_000
    counts = step_counts(check_bag(run.bag))
    assert counts[topics.CLOCK] == counts[topics.JOINT_STATES] == steps + 1
    assert all(steps <= n <= steps + 1 for n in counts.values()), counts
    assert json.loads(run.run_file.read_text())['exit_code'] == code


# --- 4. free-running: the watchdog -------------------------------------------------------------
def _watchdog_torques(bag: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    messages = read_bag_messages(bag)
    states = [m for _, m in messages[topics.JOINT_STATES]]
    q = np.array([m.position for m in states])
    qd = np.array([m.velocity for m in states])
    applied = np.array([m.effort for m in states])
    commands = np.array([ns for ns, _ in messages.get(topics.EFFORT_COMMAND, [])])
    return q, qd, applied, commands


def safe_torques(q: np.ndarray, qd: np.ndarray, config: cfg.Config) -> np.ndarray:
    from robot_2r.model.closed_loop import safe_torque
    arm = cfg.arm_parameters(config[cfg.SHARED])
    damping = config['plant']['watchdog_damping']
    return np.array([safe_torque(a, b, arm, damping) for a, b in zip(q, qd)])


def test_watchdog_holds_the_arm_when_the_controller_dies(tmp_path):
    """--real-time 1, --mode processes, the controller SIGKILLed early in the run: the run
    goes on (the watchdog covers for it), the plant logs the trip and applies
    tau = N(q) - c qd from then on to the end (gravity held, joints braked: the kinetic
    energy only falls), the summary counts those watchdog steps, the state stays finite, and
    robot-2r-sim still exits 1 naming the node.

    The kill comes at t >= 0.3 s seen on the run's /clock (the watcher is part of the run's
    start-up handshake, so it sees /clock from t = 0): free-running, a controller lagging behind the wall clock feeds
    back late, which these stiff gains do not forgive for long on a busy 2-core machine."""
    lock = DomainLock(use_env=False)
    params = tmp_path / 'watcher.yaml'
    params.write_text(ClockWatcher.PARAMS)
    try:
        with ClockWatcher(lock.domain_id) as clock:
            run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '3', '--real-time', '1',
                         '--mode', 'processes', '--params-file', str(params),
                         env={**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)})
            pids = run.nodes()
            wait_until(lambda: clock.last_ns >= 300 * DT_NS, 60.0, 't = 0.3 s on /clock', run)
            os.kill(pids['impedance_controller'], signal.SIGKILL)
            assert run.finish() == 1
    finally:
        lock.release()
    lines = run.sim_lines()
    assert lines == ["robot-2r-sim: node impedance_controller died (signal 9); the plant's watchdog holds "
                     'the arm for the rest of the run',
                     'robot-2r-sim: run failed: node impedance_controller died (signal 9)']
    assert any('watchdog: no command for 0.05 s; holding the arm against gravity and braking the joints'
               in line for line in run.stderr)
    steps = run.summary['steps']
    assert steps == 3000
    q, qd, applied, commands = _watchdog_torques(run.bag)
    assert len(q) == steps
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(run.summary['qd']))
    # The state at k+1 carries the torque applied over the step from k: from some step j on
    # it is the safe torque at k, every step to the end.
    config = cfg.load(scenario='free')
    safe = np.all(np.abs(applied[1:] - safe_torques(q[:-1], qd[:-1], config)) <= 1e-9, axis=1)
    j = int(np.flatnonzero(~safe).max()) + 1 if not safe.all() else 0
    assert steps - j > 2000                          # it took over early, for the rest of the run
    assert run.summary['watchdog_steps'] >= steps - 1 - j
    assert commands.max() < j * DT_NS                # no command was applied after that
    from robot_2r.model.arm import kinetic_energy
    arm = cfg.arm_parameters(config[cfg.SHARED])
    ke = np.array([kinetic_energy(a, b, arm) for a, b in zip(q[j + 1:], qd[j + 1:])])
    assert np.all(np.diff(ke) <= 1e-9 * ke[0]) and ke[-1] < 0.05 * ke[0]


def test_watchdog_holds_the_arm_without_a_controller(tmp_path):
    """--real-time 1 --without impedance_controller, in-process: no command ever comes, so
    every step is held (the watchdog arms only at the first command, so it never trips);
    the arm, at rest, is held exactly where it started."""
    run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '1', '--real-time', '1',
                 '--without', 'impedance_controller')
    assert run.finish() == 0, run.stderr
    assert run.summary['steps'] == run.summary['held_steps'] == 1000 and run.summary['watchdog_steps'] == 0
    assert not any('watchdog' in line for line in run.stderr)
    q, qd, applied, commands = _watchdog_torques(run.bag)
    assert len(commands) == 0 and len(q) == 1000
    assert np.abs(q).max() < 1e-12 and np.abs(qd).max() < 1e-12
    np.testing.assert_allclose(applied[1:], safe_torques(q[:-1], qd[:-1], cfg.load(scenario='free')),
                               rtol=0, atol=1e-12)


# --- 5. isolation ---------------------------------------------------------------------------------
def test_two_simulations_at_once_do_not_cross_talk(tmp_path, clean_run):
    """Two robot-2r-sim at the same time on this machine (one in-process, one in processes):
    each takes a ROS domain of its own and records exactly what a solo run records."""
    _, clean = clean_run
    a = SimRun(tmp_path, 'a', '--scenario', 'free', '--duration', '2')
    b = SimRun(tmp_path, 'b', '--scenario', 'free', '--duration', '2', '--mode', 'processes')
    assert a.finish() == 0 and b.finish() == 0, (a.stderr, b.stderr)
    assert a.summary['domain_id'] != b.summary['domain_id']
    for run in (a, b):
        assert run.summary['rejected'] == {}
        assert step_counts(check_bag(run.bag)) == {t: 2000 for t in clean if t in STEP_TOPICS}
        assert payloads(run.bag) == clean


class ClockWatcher(Peer):
    """Listens (best effort: no say in the run's flow control) to a run's /clock. It takes
    part in the start-up handshake like a node of the suite (a readiness report naming the
    topic it reads), so a run whose plant.expect_nodes names it starts only once it is
    matched: it sees /clock from t = 0."""

    PARAMS = 'plant:\n  ros__parameters:\n    expect_nodes: [clock_watcher]\n'

    def __init__(self, domain_id: int):
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        from robot_2r.topics import READY_QOS, READY_TOPIC
        super().__init__(domain_id, 'clock_watcher')
        self.last_ns = -1
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, qos_profile_sensor_data)
        ready = self.node.create_publisher(String, READY_TOPIC, READY_QOS)
        report = String(data=json.dumps({'node': 'clock_watcher', 'matched': {}, 'subscribes': [topics.CLOCK]}))
        self.node.create_timer(0.02, lambda: ready.publish(report))

    def _on_clock(self, msg) -> None:
        self.last_ns = msg.clock.sec * NS_PER_S + msg.clock.nanosec


class Stray(Peer):
    """Sends /effort_command garbage on a given ROS domain; frame_id 'stray' marks each of
    its messages. ``listen``: it also hears its own messages (proof they are out there).
    Like ClockWatcher it reports readiness, so a run that expects it (PARAMS) starts only
    once the stray is matched with the plant and the recorder."""

    PARAMS = 'plant:\n  ros__parameters:\n    expect_nodes: [stray]\n'

    def __init__(self, domain_id: int, listen: bool = False):
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from robot_2r.topics import DATA_QOS, READY_QOS, READY_TOPIC
        super().__init__(domain_id, 'stray')
        self._JointState = JointState
        self.pub = self.node.create_publisher(JointState, topics.EFFORT_COMMAND, DATA_QOS)
        self.sent = 0
        self.heard = 0
        if listen:
            self.node.create_subscription(JointState, topics.EFFORT_COMMAND, self._hear, DATA_QOS)
        self.states = 0
        self.node.create_subscription(JointState, topics.JOINT_STATES, self._answer, qos_profile_sensor_data)
        ready = self.node.create_publisher(String, READY_TOPIC, READY_QOS)
        self.node.create_timer(0.02, lambda: ready.publish(String(data=json.dumps({
            'node': 'stray', 'matched': {topics.EFFORT_COMMAND: self.pub.get_subscription_count()},
            'subscribes': [topics.JOINT_STATES]}))))

    def send(self, ns: int, effort, names=('joint1', 'joint2')) -> None:
        msg = self._JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), NS_PER_S)
        msg.header.frame_id = 'stray'
        msg.name = list(names)
        msg.effort = [float(e) for e in effort]
        self.pub.publish(msg)
        self.sent += 1

    def _hear(self, msg) -> None:
        if msg.header.frame_id == 'stray':
            self.heard += 1

    def _answer(self, msg) -> None:
        """Each state it hears stamped t_k is answered with a NaN command and one with
        wrong joint names, both stamped t_k, and well-formed commands stamped in the future
        and in the past."""
        ns = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
        self.states += 1
        self.send(ns, [math.nan, 0.0])
        self.send(ns, [1.0, 1.0], names=('a', 'b'))
        self.send(ns + 10_000_000_000, [300.0, -300.0])
        if ns > 0:
            self.send(ns - DT_NS, [300.0, -300.0])

    def flood(self, period: float = 0.0005) -> None:
        """Well-formed commands for every stamp 0..2 s, over and over, from a timer."""
        stamps = iter(range(10**9))
        self.node.create_timer(period, lambda: self.send((next(stamps) % 2000) * DT_NS, [300.0, -300.0]))


def _env_without_domain() -> dict:
    return {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}


def test_a_stray_publisher_on_another_domain_cannot_drive_the_arm(tmp_path, clean_run):
    """Well-formed commands for every stamp of the run, 2000 a second, on another ROS
    domain: the run never hears them (nothing rejected) and records the clean run exactly."""
    _, clean = clean_run
    lock = DomainLock(use_env=False)
    try:
        with Stray(lock.domain_id, listen=True) as stray:
            stray.flood()
            wait_until(lambda: stray.heard > 0, 10.0, 'the stray to hear its own commands')
            run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', '2', env=_env_without_domain())
            assert run.finish() == 0, run.stderr
            assert stray.sent > 1000 and stray.heard > 1000
    finally:
        lock.release()
    assert run.summary['domain_id'] != lock.domain_id
    assert run.summary['rejected'] == {}
    assert payloads(run.bag) == clean


@per_message
def test_a_stray_publisher_on_the_same_domain_is_rejected_and_counted(tmp_path, clean_stray_run):
    """The run and the stray on one ROS_DOMAIN_ID set explicitly: every stray command (NaN,
    wrong names, stamps from the future or the past) is rejected and counted in the summary,
    and the arm moves exactly as in the clean run: the bag equals the clean run's, with
    not one of the stray's messages in it (the recorder binds each topic to the run's
    publisher, as the plant does; test_outsiders sends impostors with the awaited stamps).
    The stray hears the states best-effort and answers each with four typed publishes, so it
    hears those it has time for: the run lasts STRAY_RUN s for it to hear over 1000."""
    clean = clean_stray_run
    lock = DomainLock(use_env=False)
    try:
        with Stray(lock.domain_id) as stray:
            env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
            params = tmp_path / 'stray.yaml'
            params.write_text(Stray.PARAMS)
            run = SimRun(tmp_path, 'run', '--scenario', 'free', '--duration', str(STRAY_RUN), '--params-file', str(params),
                         env=env)
            assert run.finish() == 0, run.stderr
            sent, states = stray.sent, stray.states
    finally:
        lock.release()
    assert run.summary['domain_id'] == lock.domain_id
    rejected = run.summary['rejected']
    assert set(rejected) == {topics.EFFORT_COMMAND}
    assert states > 1000 and states <= rejected[topics.EFFORT_COMMAND] <= sent
    assert any('dropped a message on /effort_command' in line for line in run.stderr)  # logged, throttled
    recorded = read_bag_messages(run.bag)[topics.EFFORT_COMMAND]
    assert not any(m.header.frame_id == 'stray' for _, m in recorded)
    assert payloads(run.bag) == clean


# --- the recovery of an unclosed bag, on its own ------------------------------------------------
def _unclosed_copy(bag: Path, dest: Path, keep_bytes) -> Path:
    """A copy of a closed bag as a recorder killed after writing ``keep_bytes`` would leave."""
    dest.mkdir()
    data = (bag / f'{bag.name}.mcap').read_bytes()
    (dest / f'{dest.name}.mcap').write_bytes(data[:keep_bytes(len(data))])
    return dest


@pytest.mark.parametrize('cut', ['in-summary', 'in-last-chunk', 'header-only'])
def test_recover_rebuilds_an_unclosed_bag_from_its_complete_chunks(tmp_path, clean_run, cut):
    from robot_2r.recover import complete_prefix, record_spans, recover_bag
    bag, clean = clean_run
    data = (bag / f'{bag.name}.mcap').read_bytes()
    _, complete = complete_prefix(data)
    chunks = [(start, end) for op, start, end in record_spans(data) if op == 0x06]
    assert complete and len(chunks) >= 2
    keep = {'in-summary': lambda n: n - 40, 'in-last-chunk': lambda n: sum(chunks[-1]) // 2,
            'header-only': lambda n: 40}[cut]
    broken = _unclosed_copy(bag, tmp_path / 'broken', keep)
    result = recover_bag(broken)
    counts = check_bag(broken)
    got = payloads(broken)
    assert result.messages == sum(counts.values())
    if cut == 'in-summary':
        assert got == clean
    elif cut == 'in-last-chunk':
        assert 0 < result.messages < sum(len(v) for v in clean.values())
        assert all(got[t] == clean[t][:len(got[t])] for t in got)  # a prefix of every topic
    else:
        assert result.messages == 0 and got == {}
    assert not any(p.name.startswith('.') for p in tmp_path.iterdir())  # no staging left behind


def test_recover_command_line(tmp_path, clean_run):
    from robot_2r.recover import complete_prefix
    bag, _ = clean_run
    data_end, _ = complete_prefix((bag / f'{bag.name}.mcap').read_bytes())
    broken = _unclosed_copy(bag, tmp_path / 'broken', lambda n: data_end - 10)
    done = subprocess.run([sys.executable, '-m', 'robot_2r.recover', str(broken)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f'{broken}: recovered ')
    check_bag(broken)
    again = subprocess.run([sys.executable, '-m', 'robot_2r.recover', str(broken)],
                           capture_output=True, text=True, timeout=60)
    assert again.returncode == 2
    assert again.stderr.splitlines() == [f'robot-2r-recover: error: {broken}: broken.mcap is complete and '
                                         'has its metadata.yaml; nothing to recover']
