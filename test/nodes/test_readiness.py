"""robot_2r.nodes.readiness against real endpoints: a plain rclpy node with the plant's
endpoints (a reader of /effort_command, a writer of /joint_states), its Readiness, and peers
that appear one after the other; each step of the handshake is read from the graph."""
import json

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from robot_2r import topics
from robot_2r.nodes.common import Rejections
from robot_2r.nodes.readiness import Readiness
from robot_2r.topics import READY_QOS, READY_TOPIC


def plant_like(probe, *, lockstep: bool, expect_nodes: list[str]):
    node = probe('plant')
    node.listen(topics.EFFORT_COMMAND, JointState)
    state = node.pub(topics.JOINT_STATES, JointState)
    rejections = Rejections(node)
    ready = Readiness(node, inputs=[node.subs[topics.EFFORT_COMMAND]], publishers=[state], state=state,
                      expect_nodes=expect_nodes, lockstep=lockstep, rejections=rejections)
    node.create_subscription(String, READY_TOPIC, ready.on_report, READY_QOS)
    return ready, rejections


def test_each_part_of_the_handshake_holds_the_start_in_turn(probe, spin):
    ready, _ = plant_like(probe, lockstep=True, expect_nodes=['peer'])
    assert ready.waiting_for() == f'a publisher on {topics.EFFORT_COMMAND}'
    peer = probe('peer')
    peer.pub(topics.EFFORT_COMMAND, JointState)
    spin(lambda: ready.waiting_for() == f'{topics.JOINT_STATES} to reach its 1 readers', what=ready.waiting_for)
    peer.listen(topics.JOINT_STATES, JointState)
    spin(lambda: ready.waiting_for() == 'a readiness report from peer', what=ready.waiting_for)
    peer.report_ready([topics.JOINT_STATES])
    spin(lambda: ready.waiting_for() is None, what=ready.waiting_for)
    assert ready.reports['peer']['subscribes'] == [topics.JOINT_STATES]


def test_free_running_does_not_wait_for_inputs(probe, spin):
    ready, _ = plant_like(probe, lockstep=False, expect_nodes=[])
    assert ready.waiting_for() == f'{topics.JOINT_STATES} to reach its 1 readers'  # someone must read the state
    probe('viewer').listen(topics.JOINT_STATES, JointState)
    spin(lambda: ready.waiting_for() is None, what=ready.waiting_for)


@pytest.mark.parametrize('data', ['not json', json.dumps({'matched': {}}), json.dumps([1, 2])])
def test_a_report_that_is_not_one_is_counted_and_ignored(probe, spin, data):
    ready, rejections = plant_like(probe, lockstep=False, expect_nodes=['peer'])
    probe('stranger').create_publisher(String, READY_TOPIC, READY_QOS).publish(String(data=data))
    spin(lambda: rejections.counts.get(READY_TOPIC) == 1)
    assert ready.reports == {}
