"""binding: a node takes each input from the one publisher it is bound to for the run.

An impostor (another publisher on the same topic) answers every step first, with a
well-formed command stamped exactly as the plant awaits: the plant applies only the bound
publisher's commands, step for step as the pure model says, and counts the impostor once.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')

from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from robot_2r import topics  # noqa: E402
from robot_2r.model.arm import ArmParameters, gravity_vector  # noqa: E402
from robot_2r.nodes.binding import Binding, publisher_role, with_message_info  # noqa: E402
from robot_2r.nodes.plant import Plant  # noqa: E402
from test.markers import NAMES_PUBLISHER, only_jazzy, per_message  # noqa: E402
from test.nodes.test_bag_recorder import clock  # noqa: E402
from test.nodes.test_plant import ARM, PLANT, Peer, assert_states_match, command, ns_of, reference  # noqa: E402

IMPOSTOR_TAU = [5.0, -5.0]


@pytest.mark.parametrize('kind', ['events', 'single-threaded'])
def test_with_message_info_gives_the_publisher_gid_under_either_executor(ros_context, kind):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from robot_2r.testing import make_executor, spin_until
    executor = make_executor(ros_context) if kind == 'events' else SingleThreadedExecutor(context=ros_context)
    node = rclpy.create_node('listener', context=ros_context)
    talker = rclpy.create_node('talker', context=ros_context)
    try:
        got = []
        node.create_subscription(Float64, 'x', with_message_info(lambda msg, gid: got.append((msg.data, gid))), 10)
        pub = talker.create_publisher(Float64, 'x', 10)
        executor.add_node(node)
        executor.add_node(talker)
        assert spin_until(executor, lambda: pub.get_subscription_count() == 1)
        pub.publish(Float64(data=2.5))
        assert spin_until(executor, lambda: got)
        gids = [bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic('/x')]
        assert got == [(2.5, gids[0] if NAMES_PUBLISHER else None)] and len(gids) == 1
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        talker.destroy_node()


def test_publisher_roles_follow_the_contract():
    assert publisher_role(topics.EFFORT_COMMAND) == 'impedance_controller'
    assert publisher_role(topics.JOINT_STATES) == publisher_role(topics.CLOCK) == 'plant'
    assert publisher_role(topics.CONTACT_WRENCH) == 'contact_emulator'
    assert publisher_role('/some/topic') is None


def _impostor_first(peer, impostor_pub):
    """Peer answers: the impostor's command for the state's own stamp goes out first."""
    good = peer.answering()

    def answer(msg):
        return [(impostor_pub, command(ns_of(msg), IMPOSTOR_TAU))] + good(msg)
    return answer


@per_message
@pytest.mark.parametrize('name', ['impedance_controller', 'my_controller'])
def test_the_plant_applies_only_the_bound_publishers_commands(make_node, probe, spin, name):
    """Bound to the suite's controller by name, or to an outside node (any name) by its
    answer to t_0 (the impostor starts from t_1 then)."""
    params = dict(PLANT, dt=0.001, expect_nodes=[name])
    plant = make_node(Plant, duration=0.02, **params)
    impostor = probe('impostor')
    impostor_pub = impostor.pub(topics.EFFORT_COMMAND, JointState)
    peer = Peer(probe, name=name)
    outside = name != 'impedance_controller'
    good, impostor_first = peer.answering(), _impostor_first(peer, impostor_pub)
    peer.answer = impostor_first
    if outside:  # no suite node of that name: the first answer binds, so t_0 is the peer's
        peer.answer = lambda msg: good(msg) if ns_of(msg) == 0 else impostor_first(msg)
    spin(lambda: plant.finished, what='the run to its end')
    assert plant.failure is None and plant.k == 20
    assert_states_match(peer.states[:21], reference(params, 20), 1_000_000)  # not one impostor command
    assert plant.binding.count == 1
    assert plant.rejections.counts[topics.EFFORT_COMMAND] >= 20 - outside


@only_jazzy
@pytest.mark.parametrize('name', ['impedance_controller', 'my_controller'])
def test_on_jazzy_the_plant_stops_at_an_input_whose_publisher_cannot_be_told(make_node, probe, spin, name):
    """Jazzy: an impostor answering every step first, as above. While it and the
    controller are both matched on /effort_command, whose a command is cannot be told: the
    plant fails the run in one line, having applied not one of the impostor's commands."""
    params = dict(PLANT, dt=0.001, expect_nodes=[name])
    plant = make_node(Plant, duration=0.02, **params)
    impostor = probe('impostor')
    impostor_pub = impostor.pub(topics.EFFORT_COMMAND, JointState)
    peer = Peer(probe, name=name)
    peer.answer = _impostor_first(peer, impostor_pub)
    spin(lambda: plant.finished, what='the run to stop')
    assert plant.failure is not None and 'whose it is cannot be told' in plant.failure, plant.failure
    assert '/effort_command' in plant.failure and plant.k < 20
    states = [m for i, m in enumerate(peer.states) if i == 0 or ns_of(m) != ns_of(peer.states[i - 1])]
    assert_states_match(states[:plant.k + 1], reference(params, plant.k), 1_000_000)
    assert plant.binding.count >= 1 and plant.rejections.counts[topics.EFFORT_COMMAND] >= 1


def test_a_publisher_joining_an_input_mid_run_is_counted_once(make_node, probe, spin):
    params = dict(PLANT, dt=0.001)
    plant = make_node(Plant, duration=0.0, **params)
    peer = Peer(probe)
    peer.answer = peer.answering()
    spin(lambda: plant.k >= 5, what='the first steps')
    late = probe('late_joiner')
    late.pub(topics.EFFORT_COMMAND, JointState)   # joins, sends nothing
    spin(lambda: any(i.node_name == 'late_joiner'
                     for i in plant.get_publishers_info_by_topic(topics.EFFORT_COMMAND)), what='discovery')
    plant.binding.look()
    plant.binding.look()
    assert plant.binding.count == 1 and plant.summary()['strangers'] == 1
    assert plant.failure is None


def _listening(probe):
    """A node with a Binding on /clock (its callback takes every message as the run's):
    the binding, what the callback got, the subscription, what ``on_ambiguous`` was told."""
    from rosgraph_msgs.msg import Clock

    from robot_2r.nodes.common import Rejections
    from robot_2r.topics import DATA_QOS
    listener = probe('listener')
    ambiguous: list[str] = []
    binding = Binding(listener, Rejections(listener), on_ambiguous=ambiguous.append)
    got: list[bytes] = []
    sub = binding.subscribe(Clock, topics.CLOCK, lambda data: got.append(data) or True, DATA_QOS)
    return binding, got, sub, ambiguous


@pytest.mark.parametrize('when', ['after it left', 'while it was there'])
def test_a_publisher_that_takes_the_bound_ones_place_is_never_taken_for_it(probe, spin, when):
    """The plant's /clock publisher sends a step (it binds the topic) and leaves; a
    stranger's publisher matches (after, or while both were matched, with no message in
    between) and sends. Kilted drops it by its GID. On Jazzy the one publisher matched is
    again one, but it is another: not one of its messages is taken as the bound one's."""
    from rosgraph_msgs.msg import Clock
    binding, got, sub, ambiguous = _listening(probe)
    plant, stranger = probe('plant'), probe('stranger')
    first = plant.pub(topics.CLOCK, Clock)
    spin(lambda: sub.get_publisher_count() == 1, what='the plant matched')
    first.publish(clock(0))
    spin(lambda: got, what='the first step')
    if when == 'while it was there':
        other = stranger.pub(topics.CLOCK, Clock)
        spin(lambda: sub.get_publisher_count() == 2, what='the stranger matched')
        plant.destroy_publisher(first)
    else:
        plant.destroy_publisher(first)
        spin(lambda: sub.get_publisher_count() == 0, what='the plant gone')
        other = stranger.pub(topics.CLOCK, Clock)
    spin(lambda: sub.get_publisher_count() == 1 and other.get_subscription_count() == 1, what='one matched')
    for k in range(1, 6):
        other.publish(clock(k * 1_000_000))
    spin(lambda: binding._rejections.counts.get(topics.CLOCK, 0) >= 5, what='the stranger dropped')
    assert len(got) == 1 and binding.bound[topics.CLOCK] is not None
    if NAMES_PUBLISHER:
        assert not ambiguous and binding.count == 1  # a stray, counted once


def test_the_bound_publishers_last_messages_are_taken_after_it_left(probe, spin, spin_idle):
    """Messages of the bound publisher still queued when it leaves (a process's last
    steps) are its own: taken, on Jazzy too, where no publisher is matched any more."""
    from rosgraph_msgs.msg import Clock
    binding, got, sub, ambiguous = _listening(probe)
    plant = probe('plant')
    pub = plant.pub(topics.CLOCK, Clock)
    spin(lambda: sub.get_publisher_count() == 1, what='the plant matched')
    pub.publish(clock(0))
    spin(lambda: got, what='the first step')
    for k in range(1, 4):
        pub.publish(clock(k * 1_000_000))
    plant.destroy_publisher(pub)
    spin(lambda: len(got) == 4 or binding._rejections.counts, what='the last steps')
    spin_idle()
    assert len(got) == 4 and not binding._rejections.counts and not ambiguous


def test_a_binding_without_messages_has_no_strangers(make_node):
    plant = make_node(Plant, duration=0.0, **PLANT)
    assert isinstance(plant.binding, Binding) and plant.binding.count == 0 and plant.binding.bound == {}


def _law(q, qd, k):
    """A command law of the state alone (a re-announced t_0 gets the same answer)."""
    return gravity_vector(q, ArmParameters(**ARM)) - 2.0 * np.asarray(qd) + np.array([1.0, -0.5])


@per_message
def test_a_publisher_that_appears_after_the_start_is_never_bound(make_node, probe, spin):
    """Lockstep, an outside controller (no suite name): an impostor that joins after the
    plant started and answers t_0 first is dropped; the controller's answer binds."""
    params = dict(PLANT, dt=0.001, expect_nodes=['my_controller'])
    plant = make_node(Plant, duration=0.01, **params)
    peer = Peer(probe, name='my_controller')       # silent until the impostor has spoken
    spin(lambda: plant.started and peer.states, what='the first step')
    impostor = probe('impostor')
    impostor_pub = impostor.pub(topics.EFFORT_COMMAND, JointState)
    spin(lambda: impostor_pub.get_subscription_count() >= 1 and any(
        i.node_name == 'impostor' for i in plant.get_publishers_info_by_topic(topics.EFFORT_COMMAND)),
        what='the impostor matched')
    impostor_pub.publish(command(0, IMPOSTOR_TAU))
    spin(lambda: plant.rejections.counts.get(topics.EFFORT_COMMAND, 0) >= 1, what='the impostor refused')
    assert plant.k == 0 and plant.binding.bound == {}
    good = peer.answering(_law)
    peer.answer = lambda msg: [(impostor_pub, command(ns_of(msg), IMPOSTOR_TAU))] + good(msg)
    for pub, msg in good(peer.states[-1]):  # the answer to t_0 it held back
        pub.publish(msg)
    spin(lambda: plant.finished, what='the run to its end')
    assert plant.failure is None and plant.k == 10
    states = [m for i, m in enumerate(peer.states) if i == 0 or ns_of(m) != ns_of(peer.states[i - 1])]
    assert_states_match(states[:11], reference(params, 10, law=_law), 1_000_000)
    assert plant.binding.count == 1
