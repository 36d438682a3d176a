"""Outsiders (issue: "Nothing outside a run can stall it, corrupt it or crash it"): a
stranger flooding every input topic of a run on its ROS domain, and a second run started on
a domain that already has one."""
from __future__ import annotations

import math
import os

import pytest

from robot_2r import topics
from robot_2r.domain import DomainLock
from robot_2r.model.simtime import NS_PER_S
from test.test_reliability import DT_NS, Peer, SimRun, check_bag, payloads, step_counts, wait_until

DURATION_NS = NS_PER_S   # the runs here last 1 s


class Stranger(Peer):
    """A node on a run's ROS domain that, from the run's first /clock on, floods every
    input topic of the run at ~1 kHz with messages no node may apply: malformed (NaN, one
    or three values, other or no joint names, frame 'stranger') at the run's current and
    next stamps, stamps off the step grid, and well-formed ones up to ~8 s ahead. Its
    publishers appear only once the run has started (so the run's own start-up check sees
    no other run). Every header it sends has frame_id 'stranger'. Like the ClockWatcher of
    test_reliability it reports readiness, so a run that expects it (PARAMS) starts only
    once its /clock reader is matched: it floods from the first steps on."""

    PARAMS = 'plant:\n  ros__parameters:\n    expect_nodes: [stranger]\n'

    def __init__(self, domain_id: int):
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        super().__init__(domain_id, 'stranger')
        self.now_ns = -1
        self.sent = 0
        self.pubs: dict = {}
        self._i = 0
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, qos_profile_sensor_data)
        self.node.create_timer(0.001, self._flood)
        import json

        from std_msgs.msg import String

        from robot_2r.topics import READY_QOS, READY_TOPIC
        ready = self.node.create_publisher(String, READY_TOPIC, READY_QOS)
        report = String(data=json.dumps({'node': 'stranger', 'matched': {}, 'subscribes': [topics.CLOCK]}))
        self.node.create_timer(0.02, lambda: ready.publish(report))

    def _on_clock(self, msg) -> None:
        ns = msg.clock.sec * NS_PER_S + msg.clock.nanosec
        # the run's /clock only: on the grid and near what it heard last (not its own)
        if ns % DT_NS == 0 and (self.now_ns < 0 and ns < DURATION_NS or 0 <= ns - self.now_ns <= 100 * DT_NS):
            self.now_ns = ns

    def _publishers(self) -> None:
        from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
        types = {topics.CLOCK: Clock, topics.JOINT_STATES: JointState, topics.TARGET_POSE: PoseStamped,
                 topics.TARGET_TWIST: TwistStamped, topics.EFFORT_COMMAND: JointState,
                 topics.CONTACT_WRENCH: WrenchStamped}
        self.types = types
        self.pubs = {t: self.node.create_publisher(cls, t, qos) for t, cls in types.items()}

    def _stamps(self) -> list[int]:
        now = self.now_ns
        return [now, now + DT_NS,                                  # the run's current and next step
                now + DT_NS // 2 + 1, now + 7_999_999_999 % (8 * NS_PER_S),   # off the grid
                now + 5 * NS_PER_S, now + 8 * NS_PER_S]            # far ahead, on the grid

    def _message(self, topic: str, ns: int, bad: int):
        """Malformed unless far ahead (>= 5 s past the run's time): nothing it sends at the
        run's current or next stamp is well-formed (such a message could not be told from
        the run's own: keeping others off a run's domain is what prevents that)."""
        msg = self.types[topic]()
        sec, nanosec = divmod(ns, NS_PER_S)
        if topic == topics.CLOCK:
            msg.clock.sec, msg.clock.nanosec = sec, nanosec
            return msg
        wellformed = ns >= self.now_ns + 5 * NS_PER_S
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.header.frame_id = 'stranger'
        if self.types[topic].__name__ == 'JointState':
            names, values = [(['joint1', 'joint2'], [math.nan, 0.0]), (['joint1'], [0.1]),
                             (['joint1', 'joint2', 'joint3'], [0.1, 0.2, 0.3]), (['a', 'b'], [0.1, 0.2]),
                             ([], [0.1, 0.2]), (['joint1', 'joint2'], [0.3, -0.3])][5 if wellformed else bad % 5]
            msg.name = names
            msg.position = values if topic == topics.JOINT_STATES else []
            msg.velocity = values if topic == topics.JOINT_STATES else []
            msg.effort = values
            return msg
        value = 0.3 if wellformed else math.nan if bad % 2 else 0.3
        if wellformed:
            msg.header.frame_id = 'base'
        if topic == topics.TARGET_POSE:
            msg.pose.position.x = value
        elif topic == topics.TARGET_TWIST:
            msg.twist.linear.x = value
        else:
            msg.wrench.force.x = value
        return msg

    def _flood(self) -> None:
        if self.now_ns < 0:
            return
        if not self.pubs:
            self._publishers()
        self._i += 1
        stamps = self._stamps()
        for topic, pub in self.pubs.items():
            ns = stamps[self._i % len(stamps)]
            if topic == topics.CLOCK and ns in stamps[:2]:
                ns = stamps[2 + self._i % 4]  # a well-formed /clock at t_k would be the run's own
            pub.publish(self._message(topic, ns, self._i))
            self.sent += 1


def _run_payloads(bag):
    """The bag's messages less the stranger's: those marked 'stranger' and those stamped
    past the run's end (its well-formed ones, far ahead)."""
    got = payloads(bag, drop=lambda topic, m: getattr(getattr(m, 'header', None), 'frame_id', '') == 'stranger')
    return {t: [(ns, m) for ns, m in v if ns < DURATION_NS] for t, v in got.items()}


@pytest.fixture(scope='module')
def clean_wall(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('clean_wall')
    run = SimRun(tmp, 'clean', '--scenario', 'contact_wall', '--duration', '1')
    assert run.finish() == 0, run.stderr[-5:]
    return payloads(run.bag)


@pytest.mark.parametrize('mode', ['in-process', 'processes'])
def test_a_stranger_flooding_every_input_changes_nothing(tmp_path, clean_wall, mode):
    lock = DomainLock(use_env=False)
    try:
        with Stranger(lock.domain_id) as stranger:
            env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
            params = tmp_path / 'stranger.yaml'
            params.write_text(Stranger.PARAMS)
            run = SimRun(tmp_path, 'run', '--scenario', 'contact_wall', '--duration', '1', '--mode', mode,
                         '--params-file', str(params), env=env)
            code = run.finish()
            sent = stranger.sent
    finally:
        lock.release()
    assert code == 0, run.stderr[-10:]
    summary = run.summary
    assert summary['steps'] == 1000 and summary['failure'] is None
    assert sent > 500
    rejected = summary['rejected']
    assert rejected.get(topics.EFFORT_COMMAND, 0) > 0 and rejected.get(topics.CONTACT_WRENCH, 0) > 0, rejected
    assert summary['strangers'] >= 2  # its /effort_command and /contact/wrench publishers
    assert any('joined mid-run: its messages are checked like any other' in line for line in run.stderr)
    assert not any('Traceback' in line for line in run.stderr)
    got = _run_payloads(run.bag)
    assert got[topics.JOINT_STATES] == clean_wall[topics.JOINT_STATES]  # field by field
    assert got == clean_wall
    assert step_counts(check_bag_counts(run.bag)) == {t: 1000 for t in clean_wall
                                                      if t not in topics.LATCHED_TOPICS + topics.EVENT_TOPICS}


def check_bag_counts(bag):
    """metadata.yaml's count per topic (the stranger's well-formed messages on the grid
    are in the bag too: what was on the wire; its malformed and off-grid ones are not)."""
    import yaml
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']}
    # what the run published: each per-step topic's messages less the stranger's
    run_counts = {t: len(v) for t, v in _run_payloads(bag).items()}
    assert all(counts[t] >= run_counts[t] for t in run_counts)
    return run_counts


def test_free_running_with_a_stranger_never_stalls(tmp_path):
    lock = DomainLock(use_env=False)
    try:
        with Stranger(lock.domain_id):
            env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
            params = tmp_path / 'stranger.yaml'
            params.write_text(Stranger.PARAMS)
            run = SimRun(tmp_path, 'run', '--scenario', 'contact_wall', '--duration', '1', '--real-time', '1',
                         '--params-file', str(params), env=env)
            code = run.finish()
    finally:
        lock.release()
    assert code == 0, run.stderr[-10:]
    summary = run.summary
    assert summary['steps'] == 1000
    assert sum(summary['rejected'].values()) > 0 and summary['strangers'] >= 2
    assert summary['watchdog_steps'] < 50, summary  # the commands kept coming
    from robot_2r.testing import read_bag_messages
    commands = [m for _, m in read_bag_messages(run.bag)[topics.EFFORT_COMMAND] if m.header.frame_id != 'stranger']
    assert len(commands) > 900
    assert all(math.isfinite(e) for m in commands for e in m.effort)


def test_a_second_run_on_a_domain_with_a_run_is_refused(tmp_path):
    """A 3 s run in processes mode on ROS_DOMAIN_ID=N, then a second on N: exit 2, one line
    naming the domain and the first run, before any node starts; the first goes on
    untouched (exit 0, its bag equal to a clean run's)."""
    clean = SimRun(tmp_path, 'clean', '--scenario', 'free', '--duration', '3')
    assert clean.finish() == 0
    lock = DomainLock(use_env=False)
    try:
        env = {**os.environ, 'ROS_DOMAIN_ID': str(lock.domain_id)}
        first = SimRun(tmp_path, 'first', '--scenario', 'free', '--duration', '3', '--mode', 'processes', env=env)
        first.nodes()
        second = SimRun(tmp_path, 'second', '--scenario', 'free', '--duration', '1', env=env)
        assert second.finish() == 2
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
