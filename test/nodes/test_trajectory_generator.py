"""trajectory_generator: answers each /clock t_k with p~(t_k), v~(t_k) (eq. 3.12)."""
from __future__ import annotations

import json

import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from robot_2r import topics  # noqa: E402
from robot_2r.model.simtime import seconds_from_ns  # noqa: E402
from robot_2r.model.trajectory import Ellipse, target  # noqa: E402
from robot_2r.topics import READY_QOS, READY_TOPIC  # noqa: E402
from robot_2r.nodes.trajectory_generator import TrajectoryGenerator  # noqa: E402
from robot_2r.model.simtime import NS_PER_S  # noqa: E402

ELLIPSE = dict(ax=0.25, ay=0.08, f=2.5, bx=0.05, by=0.45)


def clock_msg(ns: int) -> Clock:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(ns, NS_PER_S)
    return msg


def ns_of(stamp) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


@pytest.fixture
def rig(make_node, probe, matched):
    gen = make_node(TrajectoryGenerator, **ELLIPSE)
    test = probe('clock_source')
    clock = test.pub(topics.CLOCK, Clock)
    poses = test.listen(topics.TARGET_POSE, PoseStamped)
    twists = test.listen(topics.TARGET_TWIST, TwistStamped)
    matched(clock, test.subs[topics.TARGET_POSE], test.subs[topics.TARGET_TWIST],
            gen.pub_pose, gen.pub_twist)
    return gen, clock, poses, twists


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


def test_answers_each_clock_with_the_target_at_that_time(rig, spin):
    gen, clock, poses, twists = rig
    stamps = [0, 1_000_000, 2_000_000, 1_234_567_891, 3_999_999_999, 12_000_000_001]
    for i, ns in enumerate(stamps):
        clock.publish(clock_msg(ns))
        spin(lambda: len(poses) > i and len(twists) > i, what=f'answer to /clock {ns}')
        check_target(poses[i], twists[i], ns)
    assert len(poses) == len(twists) == len(stamps)
    assert gen.rejections.counts == {}
    # The ellipse parameters are really the ones given (not the defaults).
    assert poses[0].pose.position.x == pytest.approx(0.25 + 0.05)
    assert twists[0].twist.linear.y == pytest.approx(0.08 * 2.5)


def test_clock_from_the_past_or_repeated_is_dropped_and_counted(rig, spin):
    gen, clock, poses, twists = rig
    for ns in (5_000_000, 3_000_000, 5_000_000, 0, 6_000_000):
        clock.publish(clock_msg(ns))
    # The answer to the last clock is the sync point: one publisher, reliable, in order.
    spin(lambda: any(ns_of(p.header.stamp) == 6_000_000 for p in poses)
         and any(ns_of(t.header.stamp) == 6_000_000 for t in twists))
    # A repeat of the latest clock is the plant re-announcing a step: answered again, the
    # same answer, not counted; older clocks are dropped and counted.
    assert [ns_of(p.header.stamp) for p in poses] == [5_000_000, 5_000_000, 6_000_000]
    assert [ns_of(t.header.stamp) for t in twists] == [5_000_000, 5_000_000, 6_000_000]
    assert poses[0] == poses[1] and twists[0] == twists[1]
    check_target(poses[2], twists[2], 6_000_000)
    assert gen.rejections.counts == {topics.CLOCK: 2}
    assert gen.last_ns == 6_000_000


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
