"""robot_2r/rosctl/msgyaml.py: a message as ``ros2 topic echo`` prints it, read back with
a YAML parser; and the doctests of the robot-2r-ros modules (the rate window's statistics)."""
from __future__ import annotations

import doctest
import importlib

import pytest
import yaml

pytest.importorskip('rclpy')

from geometry_msgs.msg import Vector3  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

from robot_2r.rosctl.msgyaml import message_to_dict, message_to_yaml  # noqa: E402


def _joint_state() -> JointState:
    msg = JointState(name=['joint1', 'joint2'], position=[0.25, -1e-7], velocity=[1.0, 2.0, 3.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 3, 417_000_000, 'base'
    return msg


def test_fields_in_message_order_nested_and_plain():
    text = message_to_yaml(_joint_state())
    assert text.splitlines()[:5] == ['header:', '  stamp:', '    sec: 3', '    nanosec: 417000000',
                                     '  frame_id: base']
    back = yaml.safe_load(text)
    assert list(back) == ['header', 'name', 'position', 'velocity', 'effort']
    assert back['position'] == [0.25, -1e-7] and back['effort'] == [] and back['name'] == ['joint1', 'joint2']


def test_truncation_and_summaries():
    msg = _joint_state()
    cut = message_to_dict(msg, truncate_length=2)
    assert cut['velocity'] == [1.0, 2.0, '...'] and cut['header']['frame_id'] == 'ba...'
    summary = message_to_dict(msg, no_arr=True, no_str=True)
    assert summary['position'] == '<sequence type: double, length: 2>'
    assert summary['name'] == '<sequence type: string, length: 2>'
    assert summary['header']['frame_id'] == '<string length: <4>>'
    assert message_to_dict(Imu(), no_arr=True)['orientation_covariance'] == '<array type: double[9]>'
    assert message_to_dict(Imu())['orientation_covariance'] == [0.0] * 9   # a numpy array, as floats


def test_flow_style_is_one_line():
    assert message_to_yaml(Vector3(x=1.0, y=-0.5), flow_style=True) == '{x: 1.0, y: -0.5, z: 0.0}\n'


@pytest.mark.parametrize('name', ['robot_2r.rosctl.msgyaml', 'robot_2r.rosctl.topic'])
def test_module_doctests_pass(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0
