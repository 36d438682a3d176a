"""bag_recorder: raw messages to an mcap bag (metadata version 9) readable by rosbags, each
timestamped with its header stamp; done when every per-step topic holds expected_steps."""
from __future__ import annotations

import json

import pytest
import yaml

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from robot_2r import topics  # noqa: E402
from robot_2r.errors import Robot2RError  # noqa: E402
from robot_2r.model.simtime import NS_PER_S  # noqa: E402
from robot_2r.msgtypes import typestore  # noqa: E402
from robot_2r.nodes.bag_recorder import BagRecorder  # noqa: E402
from robot_2r.topics import LATCHED_QOS  # noqa: E402
from robot_2r.wire import stamp_from_cdr  # noqa: E402
from test.markers import per_message  # noqa: E402

RECORDED = [topics.CLOCK, topics.JOINT_STATES, topics.TARGET_POSE, topics.CONTACT_MARKERS]
# The recorder's step grid: dt = 0.5 s, so that the stamps have non-zero seconds and
# nanoseconds and both halves of the stamp are checked.
DT = 0.5
DT_NS = NS_PER_S // 2
STAMPS = [k * DT_NS for k in range(4)]   # 0, dt, 2 dt, 3 dt: t_0 = 0, then one step each
RUN_CONFIG = json.dumps({'plant': {'dt': 0.001}, 'note': 'node-level test'}, sort_keys=True)


def set_stamp(stamp, ns):
    stamp.sec, stamp.nanosec = divmod(ns, NS_PER_S)


def clock(ns):
    msg = Clock()
    set_stamp(msg.clock, ns)
    return msg


def state(ns, k):
    msg = JointState()
    set_stamp(msg.header.stamp, ns)
    msg.name = ['joint1', 'joint2']
    msg.position = [0.1 * k, -0.2 * k]
    msg.velocity = [1.0 + k, 2.0]
    msg.effort = [float(k), 0.5]
    return msg


def pose(ns, k):
    msg = PoseStamped()
    set_stamp(msg.header.stamp, ns)
    msg.header.frame_id = 'base'
    msg.pose.position.x, msg.pose.position.y = 0.3 + k, 0.5 - k
    msg.pose.orientation.w = 1.0
    return msg


def read_bag(path):
    out = {}
    with AnyReader([path], default_typestore=typestore()) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, timestamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((timestamp, bytes(raw),
                                                   reader.deserialize(raw, conn.msgtype)))
    return types, out


@pytest.fixture
def marker_source(probe):
    """A latched marker publisher that exists before the recorder (which joins late)."""
    node = probe('marker_source')
    pub = node.pub(topics.CONTACT_MARKERS, MarkerArray, LATCHED_QOS)
    marker = Marker()
    marker.header.frame_id = 'base'
    marker.type = Marker.CUBE
    marker.scale.x = marker.scale.y = marker.scale.z = 0.1
    msg = MarkerArray(markers=[marker])
    pub.publish(msg)
    return msg


def test_records_raw_messages_to_an_mcap_bag(tmp_path, marker_source, make_node, probe, matched,
                                             spin, spin_idle):
    bag = tmp_path / 'bag'
    rec = make_node(BagRecorder, bag_path=str(bag), topics=RECORDED,
                    expected_steps=len(STAMPS), run_config=RUN_CONFIG, dt=DT)
    assert rec.step_topics == RECORDED[:3]
    src = probe('source')
    pubs = {topics.CLOCK: src.pub(topics.CLOCK, Clock),
            topics.JOINT_STATES: src.pub(topics.JOINT_STATES, JointState),
            topics.TARGET_POSE: src.pub(topics.TARGET_POSE, PoseStamped)}
    matched(*pubs.values())
    sent = {t: [] for t in RECORDED}
    sent[topics.CONTACT_MARKERS].append(marker_source)

    # Every clock and state first: two topics complete, one not, so not finished.
    for k, ns in enumerate(STAMPS):
        for topic, msg in ((topics.CLOCK, clock(ns)), (topics.JOINT_STATES, state(ns, k))):
            pubs[topic].publish(msg)
            sent[topic].append(msg)
    spin(lambda: rec.counts[topics.CLOCK] == rec.counts[topics.JOINT_STATES] == len(STAMPS))
    spin_idle(5)
    assert not rec.finished
    for k, ns in enumerate(STAMPS[:-1]):
        msg = pose(ns, k)
        pubs[topics.TARGET_POSE].publish(msg)
        sent[topics.TARGET_POSE].append(msg)
    spin(lambda: rec.counts[topics.TARGET_POSE] == len(STAMPS) - 1)
    assert not rec.finished
    msg = pose(STAMPS[-1], len(STAMPS) - 1)
    pubs[topics.TARGET_POSE].publish(msg)
    sent[topics.TARGET_POSE].append(msg)
    spin(lambda: rec.finished, what='the recorder completes')
    spin(lambda: rec.counts[topics.CONTACT_MARKERS] == 1, what='the latched marker')

    assert not (bag / 'metadata.yaml').exists()       # written by close()
    rec.close()
    rec.close()                                        # safe twice
    assert rec.failure is None
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    assert meta['custom_data'] == {topics.BAG_CONFIG_KEY: RUN_CONFIG}
    assert meta['message_count'] == 3 * len(STAMPS) + 1
    assert meta['files'] and all(f['path'].endswith('.mcap') for f in meta['files'])
    assert {t['topic_metadata']['name']: t['message_count']
            for t in meta['topics_with_message_count']} == rec.counts
    assert rec.counts == {topics.CLOCK: 4, topics.JOINT_STATES: 4, topics.TARGET_POSE: 4,
                          topics.CONTACT_MARKERS: 1}

    types, got = read_bag(bag)
    assert types == {t: topics.TYPES[t] for t in RECORDED}
    for topic in RECORDED:
        assert len(got[topic]) == len(sent[topic]) == rec.counts[topic], topic
        for (timestamp, raw, decoded), msg in zip(got[topic], sent[topic]):
            # The bytes as received (CDR padding aside, which serialisers fill as they like).
            assert deserialize_message(raw, type(msg)) == msg, topic
            if topic != topics.CONTACT_MARKERS:
                stamp = decoded.clock if topic == topics.CLOCK else decoded.header.stamp
                assert timestamp == stamp.sec * NS_PER_S + stamp.nanosec == stamp_from_cdr(raw)
    assert [t for t, _, _ in got[topics.CLOCK]] == STAMPS
    assert [t for t, _, _ in got[topics.TARGET_POSE]] == STAMPS
    # The latched marker has no stamp: it is filed at the latest clock seen (or 0).
    assert got[topics.CONTACT_MARKERS][0][0] in [0] + STAMPS


def test_default_topics_are_every_suite_topic(tmp_path, make_node):
    rec = make_node(BagRecorder, bag_path=str(tmp_path / 'bag'))
    assert rec.topics == list(topics.TYPES)
    assert topics.CONTACT_MARKERS not in rec.step_topics
    assert rec.expected == 0 and not rec.finished
    for topic in topics.TYPES:
        assert any(info.node_name == 'bag_recorder'
                   for info in rec.get_subscriptions_info_by_topic(topic)), topic
    rec.close()
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == 0
    assert meta['rosbag2_bagfile_information']['custom_data'] in (None, {})


def test_bag_path_that_exists_is_refused(tmp_path, ros_context):
    from rclpy.parameter import Parameter
    (tmp_path / 'bag').mkdir()
    with pytest.raises(Robot2RError, match='exists'):
        BagRecorder(context=ros_context,
                    parameter_overrides=[Parameter('bag_path', value=str(tmp_path / 'bag'))])
    assert list((tmp_path / 'bag').iterdir()) == []


def test_unknown_topic_is_refused(tmp_path, ros_context):
    from rclpy.parameter import Parameter
    with pytest.raises(Robot2RError, match="'/no_such_topic' is no topic of the suite: give its message type"):
        BagRecorder(context=ros_context, parameter_overrides=[
            Parameter('bag_path', value=str(tmp_path / 'bag')),
            Parameter('topics', value=['/clock', '/no_such_topic'])])
    assert not (tmp_path / 'bag').exists()


def test_a_message_whose_write_failed_is_not_counted(tmp_path, make_node, probe, matched, spin,
                                                     monkeypatch):
    bag = tmp_path / 'bag'
    rec = make_node(BagRecorder, bag_path=str(bag), topics=[topics.CLOCK, topics.JOINT_STATES],
                    expected_steps=len(STAMPS), dt=DT)
    finished = []
    rec.on_finished.append(lambda: finished.append(True))
    src = probe('source')
    pub = src.pub(topics.JOINT_STATES, JointState)
    matched(pub)
    real_write = rec._writer.write
    written = []

    def write(connection, ns, data):
        if ns == STAMPS[1]:
            raise OSError(28, 'No space left on device')
        written.append(ns)
        real_write(connection, ns, data)

    monkeypatch.setattr(rec._writer, 'write', write)
    for k, ns in enumerate(STAMPS[:3]):
        pub.publish(state(ns, k))
    spin(lambda: len(written) == 2, what='the two writable states')
    assert rec.failure == 'writing the bag failed: [Errno 28] No space left on device'
    assert rec.finished and finished
    assert rec.counts == {topics.CLOCK: 0, topics.JOINT_STATES: 2}   # not the failed one
    rec.close()
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert {t['topic_metadata']['name']: t['message_count']
            for t in meta['topics_with_message_count']} == rec.counts
    _, got = read_bag(bag)
    assert [t for t, _, _ in got[topics.JOINT_STATES]] == [STAMPS[0], STAMPS[2]]


def test_off_grid_is_refused_and_a_step_ahead_is_written_but_not_counted(tmp_path, make_node,
                                                                          probe, matched, spin):
    """The recorder's gate: a stamp off the step grid is refused (counted, not written); a
    well-formed one on the grid that is not the topic's next step is written but is no step
    of the run (``others``); the run's steps go on being counted."""
    bag = tmp_path / 'bag'
    rec = make_node(BagRecorder, bag_path=str(bag), topics=[topics.CLOCK], expected_steps=3, dt=DT)
    src = probe('source')
    pub = src.pub(topics.CLOCK, Clock)
    matched(pub)
    for ns in (0, DT_NS + 1, 3 * DT_NS, DT_NS, 2 * DT_NS):
        pub.publish(clock(ns))
    spin(lambda: rec.finished, what='the three steps')
    assert rec.counts == {topics.CLOCK: 3}
    assert rec.others == 1
    assert rec.rejections.counts == {topics.CLOCK: 1}
    assert rec.last_clock_ns == 2 * DT_NS
    rec.close()
    _, got = read_bag(bag)
    # (the bag reads back in time order)
    assert [t for t, _, _ in got[topics.CLOCK]] == [0, DT_NS, 2 * DT_NS, 3 * DT_NS]


def test_a_strangers_step_ahead_does_not_hide_the_runs_own_step(tmp_path, make_node, probe, matched, spin):
    """A stranger's well-formed /clock one step ahead is written (not counted as a step);
    when the run's own /clock for that step comes with the very same bytes, it is still
    the run's step: counted, and the recorder finishes."""
    from rosgraph_msgs.msg import Clock
    recorder = make_node(BagRecorder, bag_path=str(tmp_path / 'bag'), topics=[topics.CLOCK],
                         expected_steps=4, dt=0.5)
    peer = probe('clock_source')
    pub = peer.pub(topics.CLOCK, Clock)
    matched(pub)
    for k in (0, 3, 1, 2, 3):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(k * 500_000_000, NS_PER_S)
        pub.publish(msg)
    spin(lambda: recorder.finished, what='the four steps')
    assert recorder.counts[topics.CLOCK] == 4 and recorder.others == 1 and recorder.repeats == 0


def test_a_type_that_is_not_here_is_refused(tmp_path, ros_context):
    from rclpy.parameter import Parameter
    with pytest.raises(Robot2RError, match='/x: no message type nope_msgs/msg/Nope here'):
        BagRecorder(context=ros_context, parameter_overrides=[
            Parameter('bag_path', value=str(tmp_path / 'bag')),
            Parameter('topics', value=['/clock', '/x:nope_msgs/msg/Nope'])])
    assert not (tmp_path / 'bag').exists()


ERROR_TOPIC = '/pd_controller/error'  # a replacement controller's own diagnostic


def _diagnosed_pd(context):
    """examples/pd_controller in the impedance controller's place, publishing also its
    joint error q_ref - q (rad, x and y) as a Vector3Stamped stamped t_k on ERROR_TOPIC."""
    from geometry_msgs.msg import Vector3Stamped

    from test import test_examples as ex
    module = ex.load_example('pd_controller')

    class DiagnosedPd(module.PdController):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.pub_error = self.create_publisher(Vector3Stamped, ERROR_TOPIC, module.QOS)

        def on_state(self, state):
            super().on_state(state)
            error = Vector3Stamped()
            error.header.stamp = state.header.stamp
            error.vector.x, error.vector.y = (self.q_ref[i] - state.position[i] for i in (0, 1))
            self.pub_error.publish(error)
    return ex._build(type('M', (), {'DiagnosedPd': DiagnosedPd}), 'DiagnosedPd', ex.PD, context)


def _bag_counts(bag) -> tuple[dict[str, int], dict[str, str]]:
    with AnyReader([bag]) as reader:
        return ({c.topic: c.msgcount for c in reader.connections},
                {c.topic: c.msgtype for c in reader.connections})


def test_a_params_files_topics_are_what_a_run_records(tmp_path):
    """A real lockstep run, a controller of the user's in the suite's place: the list of a
    params file is recorded as it is, its own diagnostic (an extra topic, with its type) in
    full at each step's stamp, /target_twist (left out) not at all, and the run's whole-bag
    check asks every per-step topic listed, and only those, for every step."""
    import robot_2r
    listed = [topics.CLOCK, topics.JOINT_STATES, topics.TARGET_POSE, topics.EFFORT_COMMAND,
              f'{ERROR_TOPIC}:geometry_msgs/msg/Vector3Stamped']
    params = tmp_path / 'record.yaml'
    params.write_text(yaml.safe_dump({'bag_recorder': {'ros__parameters': {'topics': listed}}}))
    result = robot_2r.simulate('free', duration=0.3, bag=tmp_path / 'bag', without=('impedance_controller',),
                               params_files=(str(params),), extra_nodes=[_diagnosed_pd])
    assert result.ok and result.steps == 300, result.failure
    counts, types = _bag_counts(result.bag)
    assert counts == {topics.CLOCK: 300, topics.JOINT_STATES: 300, topics.TARGET_POSE: 300,
                      topics.EFFORT_COMMAND: 300, ERROR_TOPIC: 300}
    assert types[ERROR_TOPIC] == 'geometry_msgs/msg/Vector3Stamped'
    from robot_2r.testing import read_bag_messages
    errors = read_bag_messages(result.bag, topics=[ERROR_TOPIC])[ERROR_TOPIC]
    states = read_bag_messages(result.bag, topics=[topics.JOINT_STATES])[topics.JOINT_STATES]
    assert [ns for ns, _ in errors] == [k * 1_000_000 for k in range(300)]  # at each step's stamp
    assert [(m.vector.x, m.vector.y) for _, m in errors] == [
        (0.3 - s.position[0], 1.2 - s.position[1]) for _, s in states]


def test_a_topic_left_out_in_processes_is_not_recorded_and_not_awaited(tmp_path):
    """In processes (the list reaches the recorder through its params file): /target_twist
    and the diagnostics left out are not in the bag, the run is whole without them, and an
    extra topic of the suite's handshake (/robot_2r/ready, outside the contract) is in it."""
    import robot_2r
    listed = [topics.CLOCK, topics.JOINT_STATES, topics.TARGET_POSE, topics.EFFORT_COMMAND,
              f'{topics.READY_TOPIC}:std_msgs/msg/String']
    params = tmp_path / 'record.yaml'
    params.write_text(yaml.safe_dump({'bag_recorder': {'ros__parameters': {'topics': listed}}}))
    result = robot_2r.simulate('free', duration=0.2, bag=tmp_path / 'bag', mode='processes',
                               params_files=(str(params),))
    assert result.ok and result.steps == 200, result.failure
    counts, types = _bag_counts(result.bag)
    assert sorted(counts) == sorted([*listed[:4], topics.READY_TOPIC])
    assert all(counts[t] == 200 for t in listed[:4]) and counts[topics.READY_TOPIC] >= 1
    assert types[topics.READY_TOPIC] == 'std_msgs/msg/String'


def _effort(ns, values):
    msg = JointState()
    set_stamp(msg.header.stamp, ns)
    msg.name = ['joint1', 'joint2']
    msg.effort = list(values)
    return msg


def _gid(node, topic: str, name: str) -> bytes:
    return next(bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic(topic) if i.node_name == name)


@per_message
def test_in_lockstep_the_plants_inputs_are_bound_as_the_plant_says(tmp_path, make_node, probe, matched, spin):
    """Two outside publishers answer t_0 on /effort_command, the stranger first: the
    recorder writes neither until the plant's word (topics.BINDINGS_TOPIC) names one, then
    the one named (its held t_0 first), never the other's, which is counted; a word from a
    node that is not the plant binds nothing."""
    from std_msgs.msg import String
    bag = tmp_path / 'bag'
    rec = make_node(BagRecorder, bag_path=str(bag), topics=[topics.CLOCK, topics.EFFORT_COMMAND],
                    expected_steps=2, dt=DT)
    plant, fake, pd, stranger = probe('plant'), probe('not_the_plant'), probe('pd_controller'), probe('stranger')
    pubs = {n: p.pub(topics.EFFORT_COMMAND, JointState) for n, p in (('pd', pd), ('stranger', stranger))}
    clock_pub = plant.pub(topics.CLOCK, Clock)
    word = plant.pub(topics.BINDINGS_TOPIC, String, LATCHED_QOS)
    fake_word = fake.pub(topics.BINDINGS_TOPIC, String, LATCHED_QOS)
    matched(clock_pub, word, fake_word, *pubs.values())
    clock_pub.publish(clock(0))
    pubs['stranger'].publish(_effort(0, (5.0, -5.0)))
    pubs['pd'].publish(_effort(0, (1.0, 2.0)))
    spin(lambda: rec.counts[topics.CLOCK] == 1, what='t_0 on /clock')
    pd_gid, stranger_gid = (_gid(rec, topics.EFFORT_COMMAND, n) for n in ('pd_controller', 'stranger'))
    fake_word.publish(String(data=json.dumps({'bound': {topics.EFFORT_COMMAND: stranger_gid.hex()}})))
    spin(lambda: rec.rejections.counts.get(topics.BINDINGS_TOPIC) == 1, what="the other node's word, refused")
    assert rec.counts[topics.EFFORT_COMMAND] == 0 and topics.EFFORT_COMMAND not in rec.binding.bound
    word.publish(String(data=json.dumps({'bound': {topics.EFFORT_COMMAND: pd_gid.hex()}})))
    spin(lambda: rec.counts[topics.EFFORT_COMMAND] == 1, what="the pd's t_0, once the plant's word came")
    assert rec.binding.bound[topics.EFFORT_COMMAND] == pd_gid
    clock_pub.publish(clock(DT_NS))
    pubs['stranger'].publish(_effort(DT_NS, (5.0, -5.0)))
    pubs['pd'].publish(_effort(DT_NS, (3.0, 4.0)))
    spin(lambda: rec.finished, what='both steps of both topics')
    assert rec.rejections.counts[topics.EFFORT_COMMAND] == 2   # the stranger's t_0 (held) and t_1
    rec.close()
    _, got = read_bag(bag)
    assert [(t, list(m.effort)) for t, _, m in got[topics.EFFORT_COMMAND]] == [(0, [1.0, 2.0]), (DT_NS, [3.0, 4.0])]
