"""robot_2r.replay.check: the controller-in-the-loop regression. A fresh impedance_controller
fed the recorded states and targets in lockstep reproduces the recorded commands bit for
bit, and a bag with one effort changed by one ulp is caught.

Every ROS test runs on a Context of its own on a ROS domain of its own (isolated_context).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from replay_helpers import copy_bag  # noqa: E402

from robot_2r import replay, topics  # noqa: E402
from robot_2r.testing import isolated_context  # noqa: E402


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
