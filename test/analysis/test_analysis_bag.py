"""Reading bags: values exactly as written, the vectorised decoder against the typestore,
missing messages, configuration, bad paths."""
from __future__ import annotations

import json

import numpy as np
import pytest
import synthetic
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from robot_2r import topics
from robot_2r.analysis import cdr
from robot_2r.analysis.bag import contact_state_from_q, load_run
from robot_2r.errors import Robot2RError
from robot_2r.model.arm import ArmParameters, forward_kinematics
from robot_2r.model.contact import Box, Disk, HalfPlane, signed_distance

STORE = get_typestore(Stores.ROS2_KILTED)


def _assert_run_equals(run, rec):
    assert run.n == rec.n
    np.testing.assert_array_equal(run.stamp_ns, rec.stamps_ns)
    for name in ('q', 'qd', 'effort_applied', 'p_target', 'v_target', 'tau_command', 'force',
                 'terms', 'contact_force', 'contact_state', 'external_effort'):
        want = getattr(rec, name)
        got = getattr(run, name)
        if want is None:
            assert got is None, name
        else:
            np.testing.assert_array_equal(got, want, err_msg=name)


@pytest.mark.parametrize('scenario', ['free', 'contact_wall'])
@pytest.mark.parametrize('dirty', [False, True])
def test_values_round_trip_exactly(tmp_path, sim_recordings, scenario, dirty):
    rec = sim_recordings[scenario]
    run = load_run(synthetic.write_bag(tmp_path / 'bag', rec, dirty=dirty))
    _assert_run_equals(run, rec)
    assert run.config_source == 'bag'
    assert run.config['contact_emulator'] == rec.config['contact_emulator']
    assert run.has_contact == (scenario != 'free')
    step_topics = [t for t in run.topics if t != topics.CONTACT_MARKERS]
    # Junk in the CDR padding and trailing bytes do not push the decoder off its fast path.
    assert all(run.topics[t].decoded == 'vectorised' for t in step_topics)
    assert all(run.topics[t].count == rec.n for t in step_topics)
    assert all(run.topics[t].missing == 0 and run.topics[t].stamp_mismatch == 0
               for t in step_topics)
    np.testing.assert_array_equal(run.clock_ns, rec.stamps_ns)
    if scenario != 'free':
        assert run.topics[topics.CONTACT_MARKERS].count == 1


def test_time_is_read_like_a_ros_stamp(tmp_path, sim_recordings):
    rec = sim_recordings['free']
    run = load_run(synthetic.write_bag(tmp_path / 'bag', rec))
    expect = [ns // 10**9 + (ns % 10**9) * 1e-9 for ns in rec.stamps_ns.tolist()]
    assert run.t.tolist() == expect
    assert run.dt == 1e-3
    assert run.duration == pytest.approx(0.6)


def test_the_mcap_file_itself_is_accepted(tmp_path, sim_recordings):
    bag = synthetic.write_bag(tmp_path / 'bag', sim_recordings['free'])
    (mcap,) = bag.glob('*.mcap')
    run = load_run(mcap)
    assert run.n == sim_recordings['free'].n and run.config_source == 'bag'


def test_missing_messages_are_nan_and_counted(tmp_path, sim_recordings):
    rec = sim_recordings['contact_wall']
    drop = {topics.EFFORT_COMMAND: [5, 6, 7], topics.CONTACT_WRENCH: [0], topics.CLOCK: [3]}
    run = load_run(synthetic.write_bag(tmp_path / 'bag', rec, drop=drop))
    assert run.topics[topics.EFFORT_COMMAND].missing == 3
    assert run.topics[topics.CONTACT_WRENCH].missing == 1
    assert run.topics[topics.CLOCK].missing == 1
    assert np.isnan(run.tau_command[5:8]).all()
    np.testing.assert_array_equal(run.tau_command[8:], rec.tau_command[8:])
    assert np.isnan(run.contact_force[0]).all()


def test_without_diagnostics_or_config(tmp_path, sim_recordings):
    rec = sim_recordings['free']
    run = load_run(synthetic.write_bag(tmp_path / 'bag', rec, with_config=False,
                                       diagnostics=False))
    assert run.config_source == 'defaults'
    assert run.dt == 1e-3 and run.config['trajectory_generator']['ax'] == 0.3
    assert run.force is None and run.terms is None and run.tau_i is None
    assert topics.CONTROLLER_FORCE not in run.topics


def _write_joint_states(path, rows):
    """A bag of /joint_states only; rows = [(stamp_ns, names, position)]."""
    T = STORE.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topics.JOINT_STATES, topics.TYPES[topics.JOINT_STATES],
                                     typestore=STORE)
        for ns, names, pos in rows:
            msg = T['sensor_msgs/msg/JointState'](
                header=T['std_msgs/msg/Header'](
                    stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
                    frame_id=''),
                name=list(names), position=np.array(pos, dtype=float),
                velocity=np.zeros(len(pos)), effort=np.zeros(len(pos)))
            writer.write(conn, ns, STORE.serialize_cdr(msg, topics.TYPES[topics.JOINT_STATES]))
    return path


def test_joint_names_are_honoured_on_the_slow_path(tmp_path):
    # Names in another order in some messages: the layout check fails, the typestore path
    # takes over and puts every value under its joint's column.
    rows = [(k * 10**6, ('joint1', 'joint2') if k % 2 == 0 else ('joint2', 'joint1'),
             (0.1 * k, -0.1 * k) if k % 2 == 0 else (-0.1 * k, 0.1 * k)) for k in range(6)]
    run = load_run(_write_joint_states(tmp_path / 'bag', rows))
    assert run.topics[topics.JOINT_STATES].decoded == 'typestore'
    np.testing.assert_allclose(run.q[:, 0], 0.1 * np.arange(6))
    np.testing.assert_allclose(run.q[:, 1], -0.1 * np.arange(6))
    assert run.config_source == 'defaults'
    assert np.isnan(run.tau_command).all()   # no /effort_command in this bag


def test_a_repeated_stamp_keeps_the_first_message(tmp_path):
    names = ('joint1', 'joint2')
    rows = [(0, names, (0, 0)), (10**6, names, (1, 1)), (10**6, names, (9, 9)),
            (2 * 10**6, names, (2, 2))]
    run = load_run(_write_joint_states(tmp_path / 'bag', rows))
    assert run.n == 3 and run.topics[topics.JOINT_STATES].duplicates == 1
    np.testing.assert_array_equal(run.q, [[0, 0], [1, 1], [2, 2]])


CDR_CASES = {
    'rosgraph_msgs/msg/Clock': lambda T, s: T['rosgraph_msgs/msg/Clock'](clock=s),
    'sensor_msgs/msg/JointState': lambda T, s: T['sensor_msgs/msg/JointState'](
        header=T['std_msgs/msg/Header'](stamp=s, frame_id='abc'), name=['a', 'bb', 'ccc'],
        position=np.array([1.5, -2.5, 3.25]), velocity=np.zeros(0), effort=np.array([7.0])),
    'geometry_msgs/msg/PoseStamped': lambda T, s: T['geometry_msgs/msg/PoseStamped'](
        header=T['std_msgs/msg/Header'](stamp=s, frame_id='base'),
        pose=T['geometry_msgs/msg/Pose'](position=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0),
                                         orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.6, w=0.8))),
    'geometry_msgs/msg/Vector3Stamped': lambda T, s: T['geometry_msgs/msg/Vector3Stamped'](
        header=T['std_msgs/msg/Header'](stamp=s, frame_id='xy'),
        vector=T['geometry_msgs/msg/Vector3'](x=-1.0, y=1e-300, z=np.pi)),
}


@pytest.mark.parametrize('msgtype', sorted(CDR_CASES))
def test_vectorised_decoder_matches_the_typestore(msgtype):
    T = STORE.types
    raws = []
    for k in range(5):
        stamp = T['builtin_interfaces/msg/Time'](sec=k, nanosec=1000 * k + 1)
        raws.append(bytes(STORE.serialize_cdr(CDR_CASES[msgtype](T, stamp), msgtype)))
    out = cdr.decode_topic(raws, msgtype, STORE.deserialize_cdr)
    assert out.fast
    assert out.stamp_ns.tolist() == [k * 10**9 + 1000 * k + 1 for k in range(5)]
    slow = cdr._slow(raws, msgtype, STORE.deserialize_cdr)
    assert set(slow.blocks) == set(out.blocks)
    for key in slow.blocks:
        np.testing.assert_array_equal(out.blocks[key], slow.blocks[key])
    assert out.strings == slow.strings


def test_bad_paths_raise_one_line_errors(tmp_path):
    with pytest.raises(Robot2RError, match='no such file'):
        load_run(tmp_path / 'nope')
    with pytest.raises(Robot2RError, match='no metadata.yaml'):
        load_run(tmp_path)
    text = tmp_path / 'notes.txt'
    text.write_text('hello')
    with pytest.raises(Robot2RError, match='not a rosbag2 bag'):
        load_run(text)
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    with pytest.raises(Robot2RError, match='cannot read bag') as info:
        load_run(broken)
    assert '\n' not in str(info.value)


def test_a_bag_without_joint_states_is_rejected(tmp_path):
    with Writer(tmp_path / 'bag', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topics.CLOCK, topics.TYPES[topics.CLOCK], typestore=STORE)
        T = STORE.types
        writer.write(conn, 0, STORE.serialize_cdr(
            T['rosgraph_msgs/msg/Clock'](clock=T['builtin_interfaces/msg/Time'](sec=0, nanosec=0)),
            topics.TYPES[topics.CLOCK]))
        writer.set_custom_data(topics.BAG_CONFIG_KEY, json.dumps({}))
    with pytest.raises(Robot2RError, match='no /joint_states'):
        load_run(tmp_path / 'bag')


def _joint_state_raw(k: int, names, position) -> bytes:
    T = STORE.types
    msg = T['sensor_msgs/msg/JointState'](
        header=T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=0, nanosec=k), frame_id=''),
        name=list(names), position=np.array(position, dtype=float), velocity=np.zeros(0),
        effort=np.zeros(0))
    return bytes(STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


@pytest.mark.parametrize('feed', ['add', 'extend'])
@pytest.mark.parametrize('expected', [None, 8, 20, 2], ids=['no-count', 'exact', 'overstated', 'understated'])
@pytest.mark.parametrize('chunk', [1, 3, 4, 100])
def test_decoding_in_chunks_equals_decoding_at_once(chunk, expected, feed):
    """cdr.TopicDecoder (the bag read a chunk at a time) gives what decode_topic of every
    message gives, also when the joint names change order or go missing between chunks, and
    whatever message count the metadata announced (``expected``: the rows are preallocated);
    fed a message at a time (a bag's file) or in runs of messages (a recording in memory:
    ``extend``, here in two runs that cut across the chunks)."""
    names, swapped = ('joint1', 'joint2'), ('joint2', 'joint1')
    rows = [(names, (0.0, 1.0)), (names, (2.0, 3.0)), (names, (4.0, 5.0)),
            (swapped, (7.0, 6.0)), (swapped, (9.0, 8.0)), (('joint1',), (10.0,)),
            (names, (11.0, 12.0)), (names, (13.0, 14.0))]
    raws = [_joint_state_raw(k, n, p) for k, (n, p) in enumerate(rows)]
    whole = cdr.decode_topic(raws, 'sensor_msgs/msg/JointState', STORE.deserialize_cdr)
    decoder = cdr.TopicDecoder('sensor_msgs/msg/JointState', STORE.deserialize_cdr, chunk=chunk,
                               expected=expected)
    if feed == 'add':
        for raw in raws:
            decoder.add(raw)
    else:
        decoder.extend(raws[:5])
        decoder.extend(raws[5:])
    parts = decoder.result()
    assert decoder.count == len(raws) and parts.strings == whole.strings
    np.testing.assert_array_equal(parts.stamp_ns, whole.stamp_ns)
    assert set(parts.blocks) == set(whole.blocks)
    for key in whole.blocks:
        np.testing.assert_array_equal(parts.blocks[key], whole.blocks[key], err_msg=key)
    np.testing.assert_array_equal(parts.blocks['position'][:6],
                                  [[0, 1], [2, 3], [4, 5], [6, 7], [8, 9], [10, np.nan]])


@pytest.mark.parametrize('expected', [6, 9])
def test_chunks_of_one_layout_are_written_into_arrays_allocated_once(expected):
    """With the count announced and one layout throughout, every chunk lands in the rows
    allocated up front (no chunk list to join); fewer messages than announced are cut to
    what came."""
    raws = [_joint_state_raw(k, ('joint1', 'joint2'), (k, -k)) for k in range(6)]
    decoder = cdr.TopicDecoder('sensor_msgs/msg/JointState', STORE.deserialize_cdr, chunk=4,
                               expected=expected)
    for raw in raws:
        decoder.add(raw)
    assert decoder._parts == [] and decoder._rows == 4   # the first chunk, in place
    out = decoder.result()
    np.testing.assert_array_equal(out.stamp_ns, np.arange(6))
    np.testing.assert_array_equal(out.blocks['position'], [[k, -k] for k in range(6)])
    assert out.blocks['velocity'].shape == (6, 0) and out.fast


def test_a_real_bag_reads_the_same_in_small_chunks(wall_bag, monkeypatch):
    """The 10 s contact run read 777 messages of a topic at a time (13 chunks, the last one
    short) equals the same bag read in one chunk, array by array."""
    whole_chunk = load_run(wall_bag)
    monkeypatch.setattr(cdr, 'CHUNK', 777)
    chunked = load_run(wall_bag)
    for name in ('stamp_ns', 'q', 'qd', 'effort_applied', 'p_target', 'v_target', 'tau_command',
                 'force', 'terms', 'contact_force', 'contact_state', 'external_effort', 'clock_ns'):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole_chunk, name), err_msg=name)
    assert chunked.topics == whole_chunk.topics


@pytest.mark.parametrize('shape', [HalfPlane(point=(0.5, 0.0), normal=(-1.0, 0.0)),
                                   Box(center=(0.3, 0.3), half_extents=(0.2, 0.1)),
                                   Disk(center=(0.2, 0.5), radius=0.3)], ids=['wall', 'box', 'disk'])
def test_the_contact_state_recomputed_from_q_is_the_models_bit_for_bit(shape):
    """contact_state_from_q (a lean bag's /contact/state) equals signed_distance(FK(q)) step
    by step, to the bit, inside, outside and on every kind of object."""
    q = np.random.default_rng(1).uniform(-3.0, 3.0, (3000, 2))
    arm = ArmParameters(l1=0.45, l2=0.35)
    want = np.empty((len(q), 3))
    for k, qk in enumerate(q):
        d, _normal = signed_distance(forward_kinematics(qk, arm), shape)
        want[k] = (-d if d <= 0.0 else 0.0, d, 1.0 if d <= 0.0 else 0.0)
    got = contact_state_from_q(q, arm, shape)
    assert got.tobytes() == want.tobytes() and 0 < got[:, 2].sum() < len(q)
