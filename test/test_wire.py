"""The raw CDR encoders and decoders of robot_2r.wire against rclpy's own serialisation,
both ways, at random values; and the checks the raw and the typed readers share."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from robot_2r import conversions, wire
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S
from robot_2r.topics import TERM_NAMES

rng = np.random.default_rng(7)
STAMPS = [0, 1, 999_999_999, NS_PER_S, 1_234_567_891, 2**31 * NS_PER_S - 1]


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec


@pytest.mark.parametrize('ns', STAMPS)
def test_joint_state_encodes_what_rclpy_reads(ns):
    q, qd, tau = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2) * 100
    msg = deserialize_message(wire.JOINT_STATE.encode(ns, q, qd, tau), JointState)
    assert stamp_of(msg) == ns and msg.header.frame_id == ''
    assert list(msg.name) == ['joint1', 'joint2']
    assert list(msg.position) == q.tolist() and list(msg.velocity) == qd.tolist()
    assert list(msg.effort) == tau.tolist()


def test_effort_only_and_torque_terms_encode_empty_state_arrays():
    msg = deserialize_message(wire.EFFORT.encode_effort(5, (1.5, -2.5)), JointState)
    assert list(msg.position) == [] and list(msg.velocity) == [] and list(msg.effort) == [1.5, -2.5]
    values = rng.normal(size=6).tolist()
    msg = deserialize_message(wire.TORQUE_TERMS.encode_effort(5, values), JointState)
    assert list(msg.name) == list(TERM_NAMES) and list(msg.effort) == values


@pytest.mark.parametrize('ns', STAMPS)
def test_decoders_read_what_rclpy_writes(ns):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
    msg.header.frame_id = 'some_frame_of_odd_length'
    msg.name = ['joint1', 'joint2']
    msg.position, msg.velocity, msg.effort = [0.25, -1.5], [3.0, 4.0], [5.0, 6.0]
    assert wire.read_joint_state_raw(bytes(serialize_message(msg))) == (ns, (0.25, -1.5), (3.0, 4.0))
    assert wire.read_effort_raw(bytes(serialize_message(msg))) == (ns, (5.0, 6.0))
    pose = PoseStamped()
    pose.header.stamp = msg.header.stamp
    pose.header.frame_id = 'base'
    pose.pose.position.x, pose.pose.position.y = 0.3, 0.5
    assert wire.read_point_raw(bytes(serialize_message(pose))) == (ns, (0.3, 0.5))
    twist = TwistStamped()
    twist.header = pose.header
    twist.twist.linear.x, twist.twist.linear.y = -0.1, 0.2
    assert wire.read_velocity_raw(bytes(serialize_message(twist))) == (ns, (-0.1, 0.2))
    wrench = WrenchStamped()
    wrench.header = pose.header
    wrench.wrench.force.x, wrench.wrench.force.y = 7.0, -8.0
    assert wire.read_force_raw(bytes(serialize_message(wrench))) == (ns, (7.0, -8.0))
    clock = Clock()
    clock.clock = msg.header.stamp
    assert wire.decode_clock(bytes(serialize_message(clock))) == ns


@pytest.mark.parametrize('ns', STAMPS)
def test_stamped_vectors_encode_what_rclpy_reads(ns):
    p, v, f = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    pose = deserialize_message(wire.encode_pose(ns, p), PoseStamped)
    assert stamp_of(pose) == ns and pose.header.frame_id == 'base'
    assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == (p[0], p[1], 0.0)
    assert (pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z,
            pose.pose.orientation.w) == (0.0, 0.0, 0.0, 1.0)
    twist = deserialize_message(wire.encode_twist(ns, v), TwistStamped)
    assert (twist.twist.linear.x, twist.twist.linear.y, twist.twist.angular.z) == (v[0], v[1], 0.0)
    wrench = deserialize_message(wire.encode_wrench(ns, f), WrenchStamped)
    assert (wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.torque.z) == (f[0], f[1], 0.0)
    state = deserialize_message(wire.encode_contact_state(ns, 0.01, -0.01, True), Vector3Stamped)
    assert (state.vector.x, state.vector.y, state.vector.z) == (0.01, -0.01, 1.0)
    assert deserialize_message(wire.encode_clock(ns), Clock).clock.nanosec == ns % NS_PER_S


def test_round_trips_through_our_own_codecs():
    for ns in STAMPS:
        q, qd = tuple(rng.normal(size=2)), tuple(rng.normal(size=2))
        assert wire.read_joint_state_raw(wire.JOINT_STATE.encode(ns, q, qd, (0.0, 0.0))) == (ns, q, qd)
        assert wire.read_point_raw(wire.encode_pose(ns, q)) == (ns, q)
        assert wire.read_velocity_raw(wire.encode_twist(ns, q)) == (ns, q)
        assert wire.read_force_raw(wire.encode_wrench(ns, q)) == (ns, q)
        assert wire.decode_clock(wire.encode_clock(ns)) == ns


def bad_joint_state(**fields) -> bytes:
    msg = JointState()
    msg.name = fields.get('name', ['joint1', 'joint2'])
    msg.position = fields.get('position', [0.0, 0.0])
    msg.velocity = fields.get('velocity', [0.0, 0.0])
    msg.effort = fields.get('effort', [0.0, 0.0])
    return bytes(serialize_message(msg))


@pytest.mark.parametrize('data, reason', [
    (bad_joint_state(effort=[math.nan, 0.0]), 'not finite'),
    (bad_joint_state(effort=[math.inf, 0.0]), 'not finite'),
    (bad_joint_state(effort=[1.0]), 'expected 2 values'),
    (bad_joint_state(effort=[1.0, 2.0, 3.0]), 'expected 2 values'),
    (bad_joint_state(name=['joint2', 'joint1']), 'joint names'),
    (bad_joint_state(name=['joint1']), 'joint names'),
    (bad_joint_state(name=[]), 'joint names'),
    (bad_joint_state()[:-5], 'malformed'),
    (b'\x00\x00\x00\x00' + bad_joint_state()[4:], 'not little-endian'),
    (b'\x00\x01', 'not little-endian'),
])
def test_malformed_commands_are_refused_with_a_reason(data, reason):
    with pytest.raises(Robot2RError, match=reason):
        wire.read_effort_raw(data)


def test_targets_in_another_frame_are_refused():
    pose = PoseStamped()
    pose.header.frame_id = 'world'
    with pytest.raises(Robot2RError, match='frame'):
        wire.read_point_raw(bytes(serialize_message(pose)))


def test_own_layout_shortcut_agrees_with_the_general_decoder():
    """read_own (the lockstep shortcut) and decode_joint_state read the same numbers."""
    for ns in STAMPS:
        q, qd, tau = (tuple(rng.normal(size=2)) for _ in range(3))
        data = wire.JOINT_STATE.encode(ns, q, qd, tau)
        stamp, names, position, velocity, effort = wire.decode_joint_state(data)
        assert wire.JOINT_STATE.read_own(data) == (stamp, (*position, *velocity, *effort))
        assert names == ['joint1', 'joint2'] and (position, velocity, effort) == (q, qd, tau)
        data = wire.EFFORT.encode_effort(ns, tau)
        assert wire.EFFORT.read_own(data) == (ns, tau)
        assert wire.POSE.decode(wire.encode_pose(ns, q)) == (ns, 'base', (*q, 0.0, 0.0, 0.0, 0.0, 1.0))


def test_float_readers_and_encoders_are_the_pair_readers_flattened():
    """The nodes' hot path: encode_state and encode_floats write the bytes encode writes,
    and each read_*_floats returns what its read_*_raw returns, flattened, on the suite's
    own layout and on rclpy's serialisation of another frame name; a non-finite value is
    refused with the same reason."""
    for ns in STAMPS:
        q, qd, tau = (tuple(rng.normal(size=2).tolist()) for _ in range(3))
        state = wire.encode_state(ns, *q, *qd, *tau)
        assert state == wire.JOINT_STATE.encode(ns, q, qd, tau) == wire.JOINT_STATE.encode_floats(ns, *q, *qd, *tau)
        effort = wire.EFFORT.encode_floats(ns, *tau)
        assert effort == wire.EFFORT.encode_effort(ns, tau)
        terms = tuple(rng.normal(size=6).tolist())
        assert wire.TORQUE_TERMS.encode_floats(ns, *terms) == wire.TORQUE_TERMS.encode_effort(ns, terms)
        assert wire.read_state_floats(state) == (ns, *q, *qd)
        assert wire.read_effort_floats(effort) == (ns, *tau)
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
        msg.header.frame_id = 'elsewhere'
        msg.name, msg.position, msg.velocity, msg.effort = ['joint1', 'joint2'], list(q), list(qd), list(tau)
        typed = bytes(serialize_message(msg))
        assert wire.read_state_floats(typed) == (ns, *q, *qd) and wire.read_effort_floats(typed) == (ns, *tau)
        for read_floats, read_raw, encode in ((wire.read_point_floats, wire.read_point_raw, wire.encode_pose),
                                              (wire.read_velocity_floats, wire.read_velocity_raw, wire.encode_twist),
                                              (wire.read_force_floats, wire.read_force_raw, wire.encode_wrench)):
            data = encode(ns, q)
            assert read_floats(data) == (ns, *q) and read_raw(data) == (ns, q)
    bad = wire.encode_state(5, 0.1, math.nan, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(Robot2RError, match=r'position: not finite \(0.1, nan\)'):
        wire.read_state_floats(bad)
    with pytest.raises(Robot2RError, match='velocity: not finite'):
        wire.read_state_floats(wire.encode_state(5, 0.1, 0.2, math.inf, 0.0, 0.0, 0.0))
    with pytest.raises(Robot2RError, match='force: not finite'):
        wire.read_force_floats(wire.encode_wrench(5, (math.inf, 0.0)))


def test_messages_off_the_own_layout_take_the_general_decoder():
    """Same length but another joint name, stray padding bytes or another frame: the
    shortcut declines and the general decoder reads (or refuses) the message."""
    data = wire.JOINT_STATE.encode(7, (0.1, 0.2), (0.3, 0.4), (0.0, 0.0))
    renamed = data.replace(b'joint2', b'joint3')
    assert len(renamed) == len(data) and wire.JOINT_STATE.read_own(renamed) is None
    with pytest.raises(Robot2RError, match='joint names'):
        wire.read_joint_state_raw(renamed)
    # the frame_id '' leaves 3 padding bytes before the names count: fill them
    at = data.index(b'\x02\x00\x00\x00', 12) - 3
    assert data[at:at + 3] == b'\x00\x00\x00'
    padded = data[:at] + b'\xff\xff\xff' + data[at + 3:]
    assert wire.JOINT_STATE.read_own(padded) is None
    assert wire.read_joint_state_raw(padded) == (7, (0.1, 0.2), (0.3, 0.4))
    other_frame = wire.StampedVectorCodec(7, 'bas3').encode(7, 0.3, 0.5, 0.0, 0.0, 0.0, 0.0, 1.0)
    with pytest.raises(Robot2RError, match='frame'):
        wire.read_point_raw(other_frame)


def test_raw_and_typed_readers_refuse_with_the_same_reason():
    """One check_frame and one check_joint_names behind both halves: same messages."""
    pose = PoseStamped()
    pose.header.frame_id = 'world'
    with pytest.raises(Robot2RError) as raw:
        wire.read_point_raw(bytes(serialize_message(pose)))
    with pytest.raises(Robot2RError) as typed:
        conversions.read_point(pose)
    assert str(raw.value) == str(typed.value) == "frame 'world', expected 'base'"
    state = JointState(name=['joint2', 'joint1'], position=[0.0, 0.0], velocity=[0.0, 0.0])
    with pytest.raises(Robot2RError) as raw:
        wire.read_joint_state_raw(bytes(serialize_message(state)))
    with pytest.raises(Robot2RError) as typed:
        conversions.read_joint_state(state)
    assert str(raw.value) == str(typed.value) == \
        "joint names ['joint2', 'joint1'], expected ['joint1', 'joint2']"


JUDGED = [  # (codec or None for Clock, finite doubles, the full reader, an own message at ns)
    (wire.JOINT_STATE, 4, wire.read_joint_state_raw, lambda ns: wire.JOINT_STATE.encode(ns, (0.1, -0.2), (1.5, 2.0), (0.3, 0.4))),
    (wire.EFFORT, 2, wire.read_effort_raw, lambda ns: wire.EFFORT.encode_effort(ns, (0.5, -1.25))),
    (wire.POSE, 2, wire.read_point_raw, lambda ns: wire.encode_pose(ns, (0.3, 0.5))),
    (wire.TWIST, 2, wire.read_velocity_raw, lambda ns: wire.encode_twist(ns, (-0.1, 0.02))),
    (wire.WRENCH, 2, wire.read_force_raw, lambda ns: wire.encode_wrench(ns, (3.0, -4.0))),
    (None, 0, wire.decode_clock, wire.encode_clock),
]


@pytest.mark.parametrize('codec, finite, read, own', JUDGED, ids=['joint_state', 'effort', 'pose', 'twist',
                                                                   'wrench', 'clock'])
def test_own_layout_stamp_passes_only_what_the_full_reader_takes(codec, finite, read, own):
    """The recorder's quick judge: the suite's own messages get their stamp; every byte of
    one changed in turn (to 0x00, 0xff, 0x7f), a double made NaN or infinite, a byte cut
    or added: whatever it still gives a stamp for, the full reader takes, with the stamp
    stamp_from_cdr reads, and what the reader refuses, it declines."""
    judge = wire.own_layout_stamp(codec, finite)
    for ns in STAMPS:
        data = own(ns)
        assert judge(data) == ns == wire.stamp_from_cdr(data)
    data = own(1_500_000_123)
    variants = [data[:-1], data + b'\x00', bytes(serialize_message(Clock())) if codec is not None else b'']
    for at in range(len(data)):
        variants += [data[:at] + bytes([value]) + data[at + 1:] for value in (0x00, 0xff, 0x7f)]
    for at in range(wire._AFTER_STAMP, len(data) - 7):
        variants += [data[:at] + np.float64(bad).tobytes() + data[at + 8:] for bad in (np.nan, np.inf, -np.inf)]
    passed = refused = 0
    for variant in variants:
        stamp = judge(variant)
        try:
            read(variant)
            taken = True
        except (Robot2RError, IndexError, ValueError, wire.struct.error):
            taken = False
        if stamp is not None:
            assert taken and stamp == wire.stamp_from_cdr(variant), variant
            passed += 1
        refused += not taken
    assert passed > len(data) and refused > 0
