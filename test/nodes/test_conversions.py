"""robot_2r.conversions: messages <-> numbers. Outbound fields are plain Python floats and
lists whatever the input (numpy scalars, float32, ints), so ROS_PYTHON_CHECK_FIELDS=1 passes;
inbound readers refuse malformed messages with a Robot2RError."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from robot_2r import conversions as conv  # noqa: E402
from robot_2r.errors import Robot2RError  # noqa: E402
from robot_2r.topics import TERM_NAMES  # noqa: E402
from robot_2r.model.simtime import NS_PER_S  # noqa: E402

STAMPS = [0, 1, 999_999_999, NS_PER_S, 1_000_000_001, 12_345_678_901_234]
# Inputs of every numeric kind a node might hand over.
INPUTS = {
    'float64 array': lambda a, b: np.array([a, b]),
    'float32 array': lambda a, b: np.array([a, b], dtype=np.float32),
    'numpy scalars': lambda a, b: (np.float64(a), np.float32(b)),
    'python ints': lambda a, b: (int(a), int(b)),
    'list': lambda a, b: [a, b],
}


def plain_floats(values) -> bool:
    return all(type(v) is float for v in values)


@pytest.fixture(params=sorted(INPUTS))
def make(request):
    return INPUTS[request.param]


def test_check_fields_is_on_in_this_run():
    if os.environ.get('ROS_PYTHON_CHECK_FIELDS') != '1':
        pytest.skip('run with ROS_PYTHON_CHECK_FIELDS=1 to check field types on assignment')
    msg = PoseStamped()
    with pytest.raises(AssertionError):
        msg.pose.position.x = np.float32(1.0)      # what conversions must never do


@pytest.mark.parametrize('ns', STAMPS)
def test_stamps_round_trip(ns):
    msg = conv.clock(Clock(), ns)
    assert conv.stamp_ns(msg.clock) == ns
    assert 0 <= msg.clock.nanosec < NS_PER_S
    back = deserialize_message(serialize_message(msg), Clock)
    assert conv.stamp_ns(back.clock) == ns


def test_joint_state_fields_and_round_trip(make):
    msg = conv.new_joint_state()
    assert type(msg.name) is list and msg.name == ['joint1', 'joint2']
    conv.joint_state(msg, 1_500_000_000, make(2, -1), make(3, 4), make(-5, 6))
    for field in (msg.position, msg.velocity, msg.effort):
        assert len(field) == 2 and plain_floats(field)
    assert conv.stamp_ns(msg.header.stamp) == 1_500_000_000
    back = deserialize_message(serialize_message(msg), JointState)
    assert conv.read_joint_state(back) == ((2.0, -1.0), (3.0, 4.0))
    assert list(back.effort) == [-5.0, 6.0]
    assert type(conv.read_joint_state(back)[0][0]) is float


def test_exact_values_survive_the_round_trip():
    q = (math.pi / 3, -1e-300)
    qd = (np.nextafter(1.0, 2.0), -123456.789012345)
    msg = conv.joint_state(conv.new_joint_state(), 0, np.array(q), np.array(qd), (0.0, 0.0))
    assert conv.read_joint_state(deserialize_message(serialize_message(msg), JointState)) \
        == (q, (float(qd[0]), qd[1]))


def test_effort_fields_and_round_trip(make):
    msg = conv.effort(conv.new_joint_state(), 7, make(10, -20))
    assert plain_floats(msg.effort) and list(msg.position) == [] and list(msg.velocity) == []
    assert conv.read_effort(deserialize_message(serialize_message(msg), JointState)) == (10.0, -20.0)
    # A reused message is overwritten completely.
    conv.effort(msg, 8, make(1, 2))
    assert conv.stamp_ns(msg.header.stamp) == 8 and conv.read_effort(msg) == (1.0, 2.0)


def test_torque_terms_layout(make):
    msg = conv.torque_terms(conv.new_torque_terms(), 5, make(1, 2), make(3, 4), make(5, 6))
    assert list(msg.name) == list(TERM_NAMES)
    assert list(msg.effort) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0] and plain_floats(msg.effort)
    serialize_message(msg)


def test_pose_twist_wrench_fields_and_round_trip(make):
    pose = conv.pose(conv.new_pose(), 11, make(3, -2))
    twist = conv.twist(conv.new_twist(), 12, make(-1, 5))
    wrench = conv.wrench(conv.new_wrench(), 13, make(7, 8))
    for msg in (pose, twist, wrench):
        assert msg.header.frame_id == 'base'
    p, o = pose.pose.position, pose.pose.orientation
    assert plain_floats((p.x, p.y, p.z, o.x, o.y, o.z, o.w))
    assert (p.z, o.x, o.y, o.z, o.w) == (0.0, 0.0, 0.0, 0.0, 1.0)
    lin, ang = twist.twist.linear, twist.twist.angular
    assert plain_floats((lin.x, lin.y, lin.z)) and (lin.z, ang.x, ang.y, ang.z) == (0.0,) * 4
    f, t = wrench.wrench.force, wrench.wrench.torque
    assert plain_floats((f.x, f.y, f.z)) and (f.z, t.x, t.y, t.z) == (0.0,) * 4
    assert conv.read_point(deserialize_message(serialize_message(pose), PoseStamped)) == (3.0, -2.0)
    assert conv.read_velocity(deserialize_message(serialize_message(twist), TwistStamped)) \
        == (-1.0, 5.0)
    assert conv.read_force(deserialize_message(serialize_message(wrench), WrenchStamped)) \
        == (7.0, 8.0)
    assert [conv.stamp_ns(m.header.stamp) for m in (pose, twist, wrench)] == [11, 12, 13]


@pytest.mark.parametrize('in_contact', [True, False, np.True_, np.False_])
def test_contact_state_fields(in_contact):
    msg = conv.contact_state(conv.new_vector3(), 9, np.float64(0.002), np.float32(-0.5), in_contact)
    v = msg.vector
    assert plain_floats((v.x, v.y, v.z)) and msg.header.frame_id == 'base'
    assert (v.x, v.y, v.z) == (0.002, float(np.float32(-0.5)), 1.0 if in_contact else 0.0)


# Inbound: malformed messages -------------------------------------------------------------

def joint_state(position=(0.1, 0.2), velocity=(0.3, 0.4), effort=(0.5, 0.6),
                names=('joint1', 'joint2')) -> JointState:
    msg = JointState()
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


BAD_NAMES = [('joint2', 'joint1'), ('joint1',), (), ('joint1', 'joint2', 'joint3'),
             ('Joint1', 'joint2'), ('shoulder', 'elbow')]
NON_FINITE = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize('names', BAD_NAMES)
def test_wrong_names_are_refused(names):
    with pytest.raises(Robot2RError, match='joint names'):
        conv.read_joint_state(joint_state(names=names))
    with pytest.raises(Robot2RError, match='joint names'):
        conv.read_effort(joint_state(names=names))


@pytest.mark.parametrize('bad', NON_FINITE)
def test_non_finite_values_are_refused(bad):
    for kwargs in (dict(position=(bad, 0.0)), dict(position=(0.0, bad)),
                   dict(velocity=(bad, 0.0)), dict(velocity=(0.0, bad))):
        with pytest.raises(Robot2RError, match='not finite'):
            conv.read_joint_state(joint_state(**kwargs))
    for effort in ((bad, 0.0), (0.0, bad)):
        with pytest.raises(Robot2RError, match='not finite'):
            conv.read_effort(joint_state(effort=effort))
    pose, twist, wrench = conv.new_pose(), conv.new_twist(), conv.new_wrench()
    pose.pose.position.y = bad
    twist.twist.linear.x = bad
    wrench.wrench.force.y = bad
    for read, msg in ((conv.read_point, pose), (conv.read_velocity, twist),
                      (conv.read_force, wrench)):
        with pytest.raises(Robot2RError, match='not finite'):
            read(msg)


@pytest.mark.parametrize('values', [(), (0.1,), (0.1, 0.2, 0.3)])
def test_wrong_lengths_are_refused(values):
    with pytest.raises(Robot2RError, match='expected 2 values'):
        conv.read_joint_state(joint_state(position=values))
    with pytest.raises(Robot2RError, match='expected 2 values'):
        conv.read_joint_state(joint_state(velocity=values))
    with pytest.raises(Robot2RError, match='expected 2 values'):
        conv.read_effort(joint_state(effort=values))


def test_joint_state_effort_is_not_required():
    assert conv.read_joint_state(joint_state(effort=())) == ((0.1, 0.2), (0.3, 0.4))


@pytest.mark.parametrize('frame', ['world', 'map', 'base_link', 'Base'])
def test_wrong_frame_is_refused(frame):
    pose = conv.pose(conv.new_pose(), 0, (0.3, 0.5))
    twist = conv.twist(conv.new_twist(), 0, (0.0, 0.1))
    wrench = conv.wrench(conv.new_wrench(), 0, (1.0, 2.0))
    for read, msg in ((conv.read_point, pose), (conv.read_velocity, twist),
                      (conv.read_force, wrench)):
        read(msg)                                   # fine in frame base
        msg.header.frame_id = frame
        with pytest.raises(Robot2RError, match='frame'):
            read(msg)
