"""trajectory_generator: answers each /clock t_k with p~(t_k), v~(t_k) (eq. 3.12)."""
from __future__ import annotations

import json

import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from robot_2r import topics  # noqa: E402
from robot_2r.model.simtime import (
    NS_PER_S,  # noqa: E402
    seconds_from_ns,  # noqa: E402
)
from robot_2r.model.trajectory import Ellipse, target  # noqa: E402
from robot_2r.nodes.trajectory_generator import TrajectoryGenerator  # noqa: E402
from robot_2r.topics import READY_QOS, READY_TOPIC  # noqa: E402
from test.nodes.test_bag_recorder import clock as clock_msg  # noqa: E402

ELLIPSE = dict(ax=0.25, ay=0.08, f=2.5, bx=0.05, by=0.45)


def ns_of(stamp) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


@pytest.fixture
def make_rig(make_node, probe, matched):
    def make(**params):
        gen = make_node(TrajectoryGenerator, **ELLIPSE, **params)
        test = probe('clock_source')
        clock = test.pub(topics.CLOCK, Clock)
        poses = test.listen(topics.TARGET_POSE, PoseStamped)
        twists = test.listen(topics.TARGET_TWIST, TwistStamped)
        matched(clock, test.subs[topics.TARGET_POSE], test.subs[topics.TARGET_TWIST],
                gen.pub_pose, gen.pub_twist)
        return gen, clock, poses, twists
    return make


@pytest.fixture
def rig(make_rig):
    return make_rig()


def check_target(pose: PoseStamped, twist: TwistStamped, ns: int) -> None:
    assert ns_of(pose.header.stamp) == ns
    assert ns_of(twist.header.stamp) == ns
    assert pose.header.frame_id == 'base'
    assert twist.header.frame_id == 'base'
    p, v = target(seconds_from_ns(ns), Ellipse(**ELLIPSE))
    position, orientation = pose.pose.position, pose.pose.orientation
    assert (position.x, position.y, position.z) == (p[0], p[1], 0.0)
    assert (orientation.x, orientation.y, orientation.z, orientation.w) == (0.0, 0.0, 0.0, 1.0)
    linear, angular = twist.twist.linear, twist.twist.angular
    assert (linear.x, linear.y, linear.z) == (v[0], v[1], 0.0)
    assert (angular.x, angular.y, angular.z) == (0.0, 0.0, 0.0)


def test_answers_each_clock_with_the_target_at_that_time(make_rig, spin):
    # dt = 0.5 s: the steps cross whole seconds, so both halves of the stamp are checked.
    dt_ns = NS_PER_S // 2
    gen, clock, poses, twists = make_rig(dt=0.5)
    stamps = [k * dt_ns for k in range(6)]   # 0, dt, 2 dt, ...: the step grid
    for i, ns in enumerate(stamps):
        clock.publish(clock_msg(ns))
        spin(lambda: len(poses) > i and len(twists) > i, what=f'answer to /clock {ns}')
        check_target(poses[i], twists[i], ns)
    assert len(poses) == len(twists) == len(stamps)
    assert gen.rejections.counts == {}
    # The ellipse parameters are really the ones given (not the defaults).
    assert poses[0].pose.position.x == pytest.approx(0.25 + 0.05)
    assert twists[0].twist.linear.y == pytest.approx(0.08 * 2.5)
    # Off the step grid, or skipping ahead of the next step: refused, counted, unanswered.
    nxt = len(stamps) * dt_ns
    clock.publish(clock_msg(nxt + 1))            # off the grid
    clock.publish(clock_msg(nxt + dt_ns))        # on the grid, one step ahead
    clock.publish(clock_msg(nxt))                # the next step: the sync point
    spin(lambda: len(poses) > len(stamps) and len(twists) > len(stamps), what='the next step')
    assert [ns_of(p.header.stamp) for p in poses] == stamps + [nxt]
    assert [ns_of(t.header.stamp) for t in twists] == stamps + [nxt]
    check_target(poses[-1], twists[-1], nxt)
    assert gen.rejections.counts == {topics.CLOCK: 2}
    assert gen.last_ns == nxt


def test_clock_from_the_past_or_repeated_is_dropped_and_counted(rig, spin):
    gen, clock, poses, twists = rig
    ms = 1_000_000   # the default dt
    steps = [k * ms for k in range(5)]   # 0 .. 4 ms: the run up to the step tested
    for ns in steps + [5 * ms, 3 * ms, 5 * ms, 0, 6 * ms]:
        clock.publish(clock_msg(ns))
    # The answer to the last clock is the sync point: one publisher, reliable, in order.
    spin(lambda: any(ns_of(p.header.stamp) == 6 * ms for p in poses)
         and any(ns_of(t.header.stamp) == 6 * ms for t in twists))
    # A repeat of the latest clock is the plant re-announcing a step: answered again, the
    # same answer, not counted; older clocks are dropped and counted.
    assert [ns_of(p.header.stamp) for p in poses] == steps + [5 * ms, 5 * ms, 6 * ms]
    assert [ns_of(t.header.stamp) for t in twists] == steps + [5 * ms, 5 * ms, 6 * ms]
    n = len(steps)
    assert poses[n] == poses[n + 1] and twists[n] == twists[n + 1]
    check_target(poses[n + 2], twists[n + 2], 6 * ms)
    assert gen.rejections.counts == {topics.CLOCK: 2}
    assert gen.last_ns == 6 * ms


def test_readiness_report_names_its_topics_and_matched_readers(rig, probe, spin):
    gen, clock, poses, twists = rig
    listener = probe('ready_listener')
    reports = listener.listen(READY_TOPIC, String, READY_QOS)

    def matched_report():
        return any(json.loads(r.data)['node'] == 'trajectory_generator'
                   and json.loads(r.data)['matched'] == {topics.TARGET_POSE: 1, topics.TARGET_TWIST: 1}
                   for r in reports)
    spin(matched_report, what='a readiness report with both readers matched')
    report = json.loads(reports[-1].data)
    assert report['subscribes'] == [topics.CLOCK]
