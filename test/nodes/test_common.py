"""nodes/common: StepClock, each node's ROS clock following the steps it handles."""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from robot_2r import config as cfg  # noqa: E402
from robot_2r import topics  # noqa: E402
from robot_2r.model.simtime import NS_PER_S  # noqa: E402
from robot_2r.nodes import NODE_CLASSES  # noqa: E402
from robot_2r.nodes.trajectory_generator import TrajectoryGenerator  # noqa: E402
from robot_2r.run.plan import plan  # noqa: E402

STEPS = 25
DT_NS = 1_000_000


def _clock_subscriptions(node) -> int:
    return sum(sub.topic_name == topics.CLOCK for sub in node.subscriptions)


def test_every_node_clock_reads_the_step_it_handles_without_a_clock_subscription_of_its_own(
        tmp_path, make_node, spin):
    """The whole contact suite in this process for 25 steps: every node runs with
    use_sim_time true and its clock ends at the last step's t_k, yet only the nodes that read
    /clock for their work (trajectory generator, recorder) subscribe to it, once each."""
    config = cfg.load(scenario='contact_wall', overrides={'plant': {'duration': STEPS * DT_NS / 1e9}})
    names, config = plan(config, bag=str(tmp_path / 'bag'), record=True, scenario='contact_wall', display=True)
    built = {}
    for name in names:
        params = {k: v for k, v in cfg.node_parameters(config, name).items() if v != []}
        assert params['use_sim_time'] is True
        built[name] = make_node(NODE_CLASSES[name], **params)
    plant, recorder = built['plant'], built['bag_recorder']
    spin(lambda: plant.finished and recorder.finished, max_spins=20_000, what='the run to finish')
    last = (STEPS - 1) * DT_NS   # the last state published; the plant stops after integrating it
    assert recorder.last_clock_ns == last
    for name, node in built.items():
        clock = node.get_clock()
        assert clock.ros_time_is_active, name
        assert clock.now().nanoseconds == last, name
    assert all(node.step_clock.fast for node in built.values())  # rclpy's time source detached
    assert {name: _clock_subscriptions(node) for name, node in built.items()} == {
        'plant': 0, 'trajectory_generator': 1, 'impedance_controller': 0, 'contact_emulator': 0,
        'arm_display': 0, 'bag_recorder': 1}
    assert plant.pub_clock.get_subscription_count() == 2


def test_without_sim_time_the_node_keeps_the_system_clock(make_node, probe, matched, spin):
    gen = make_node(TrajectoryGenerator, use_sim_time=False)
    test = probe('clock_source')
    clock = test.pub(topics.CLOCK, Clock)
    poses = test.listen(topics.TARGET_POSE, PoseStamped)
    matched(clock, gen.pub_pose, test.subs[topics.TARGET_POSE])
    clock.publish(Clock())   # t_0 = 0, the first step
    spin(lambda: len(poses) == 1, what='the answer')
    assert not gen.get_clock().ros_time_is_active
    assert gen.get_clock().now().nanoseconds > NS_PER_S * NS_PER_S  # after 2001


def test_without_rclpys_time_source_the_clock_falls_back_with_a_warning(make_node, capfd):
    """An rclpy without Node._time_source: StepClock says so in a warning and leaves the
    clock to rclpy's own time source (not the fast path), instead of failing or going
    slower in silence."""
    from robot_2r.nodes.common import StepClock
    gen = make_node(TrajectoryGenerator, use_sim_time=True)
    source = gen._time_source
    del gen._time_source
    try:
        clock = StepClock(gen)
    finally:
        gen._time_source = source
    assert not clock.fast
    clock.set(5)  # does nothing, raises nothing
    assert "no Node._time_source to detach" in capfd.readouterr().err
