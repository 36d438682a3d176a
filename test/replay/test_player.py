"""robot_2r.replay.player: a recorded bag republished on its topics (raw, in order, /clock
included, paced by the wall clock).

Every ROS test runs on a Context of its own on a ROS domain of its own (isolated_context).
"""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from replay_helpers import Recorder, copy_bag, decoded, raw_messages, replay_and_collect  # noqa: E402

from robot_2r import replay, topics  # noqa: E402
from robot_2r.errors import Robot2RError  # noqa: E402
from robot_2r.replay import spin_for  # noqa: E402
from robot_2r.testing import isolated_context, make_executor, message_fields, read_bag_messages  # noqa: E402
from robot_2r.wire import stamp_from_cdr, stamp_of_marker_array  # noqa: E402

# -- replay ------------------------------------------------------------------------------------

def test_replay_delivers_every_message_with_identical_fields_in_order(short_wall_bag):
    recorded = raw_messages(short_wall_bag)
    assert len(recorded) == 11 and len(recorded[topics.CLOCK]) == 1000
    got, summary, _ = replay_and_collect(short_wall_bag)
    assert summary.counts == {t: len(v) for t, v in recorded.items()}
    assert not summary.clock_synthesized and summary.loops == 1
    assert summary.sim_time == pytest.approx(0.999)
    msgtypes = replay.open_bag(short_wall_bag).msgtypes
    fields = read_bag_messages(short_wall_bag)
    for topic, msgs in recorded.items():
        assert len(got[topic]) == len(msgs), topic
        expected = [message_fields(m) for _, m in fields[topic]]
        assert decoded(got[topic], msgtypes[topic]) == expected, topic
        # Published raw, so even the CDR bytes (padding included) are the bag's.
        assert got[topic] == [raw for _, raw in msgs], topic
    # /clock: exactly the bag's clock, in order, one per step.
    clocks = [stamp_from_cdr(r) for r in got[topics.CLOCK]]
    assert clocks == [ns for ns, _ in recorded[topics.CLOCK]] == sorted(set(clocks))
    # Each step topic arrives in stamp order, one message per stamp.
    for topic in topics.STEP_TOPICS_CORE + topics.STEP_TOPICS_CONTACT:
        stamps = [stamp_from_cdr(r) for r in got[topic]]
        assert stamps == clocks, topic


def test_replay_of_a_10_s_bag_at_full_speed_loses_nothing(free_bag):
    # 10,000 messages per topic: more than Fast DDS keeps unread per in-process reader
    # (5000), so this holds only because the replay lets the recorder take them as they come.
    recorded = raw_messages(free_bag)
    got, summary, wall = replay_and_collect(free_bag)
    assert summary.counts == {t: len(v) for t, v in recorded.items()}
    for topic, msgs in recorded.items():
        assert len(got[topic]) == len(msgs) == (10_000 if topic not in topics.EVENT_TOPICS else len(msgs)), topic
        stamp_of = stamp_of_marker_array if topics.TYPES[topic].endswith('MarkerArray') else stamp_from_cdr
        assert [stamp_of(r) for r in got[topic]] == [ns for ns, _ in msgs], topic
    fields = read_bag_messages(free_bag)
    for topic in (topics.JOINT_STATES, topics.EFFORT_COMMAND):
        assert decoded(got[topic], topics.TYPES[topic]) == \
            [message_fields(m) for _, m in fields[topic]], topic
    assert summary.wall_time < wall


def test_clock_is_synthesised_when_the_bag_has_none(short_wall_bag, tmp_path):
    bag = copy_bag(short_wall_bag, tmp_path / 'no_clock', drop=(topics.CLOCK,))
    opened = replay.open_bag(bag)
    assert topics.CLOCK not in opened.msgtypes
    got, summary, _ = replay_and_collect(bag)
    assert summary.clock_synthesized
    stamps = sorted({ns for msgs in raw_messages(bag).values() for ns, _ in msgs})
    assert [stamp_from_cdr(r) for r in got[topics.CLOCK]] == stamps
    assert summary.counts[topics.CLOCK] == len(stamps) == 1000
    js = decoded(got[topics.JOINT_STATES], 'sensor_msgs/msg/JointState')
    assert js == [message_fields(m) for _, m in read_bag_messages(bag)[topics.JOINT_STATES]]


def test_rate_1_takes_at_least_the_simulated_duration(short_wall_bag):
    got, summary, wall = replay_and_collect(short_wall_bag, rate=1.0)
    assert len(got[topics.JOINT_STATES]) == 1000
    assert summary.wall_time >= 0.9 * summary.sim_time
    assert wall >= 0.9 * 0.999     # a lower bound only: a busy machine may be slower


def test_replay_into_waits_for_a_subscriber_and_delivers_a_topic(short_wall_bag):
    with isolated_context() as context:
        executor = make_executor(context)
        recorder = Recorder(context, {topics.TARGET_POSE: topics.TYPES[topics.TARGET_POSE]})
        executor.add_node(recorder)
        try:
            summary = replay.replay_into(short_wall_bag, executor, context, rate=0,
                                         topic_names=[topics.TARGET_POSE], clock=False,
                                         wait_for_subscribers=1, wait_timeout=30.0)
            assert summary.counts == {topics.TARGET_POSE: 1000}
            assert spin_for(executor, lambda: recorder.total() >= 1000, 60.0), recorder.total()
        finally:
            executor.remove_node(recorder)
            recorder.destroy_node()
            executor.shutdown(timeout_sec=1.0)
    recorded = raw_messages(short_wall_bag)[topics.TARGET_POSE]
    assert [stamp_from_cdr(r) for r in recorder.got[topics.TARGET_POSE]] == [ns for ns, _ in recorded]


def test_topics_selection_keeps_clock_and_rejects_unknown(short_wall_bag):
    with isolated_context() as context:
        executor = make_executor(context)
        try:
            picked = replay.BagReplayer(short_wall_bag, context=context,
                                        topic_names=[topics.JOINT_STATES])
            assert picked.replayed == [topics.CLOCK, topics.JOINT_STATES]
            assert picked.wait_topics == [topics.JOINT_STATES]
            summary = picked.play(executor, rate=0)
            assert summary.counts == {topics.CLOCK: 1000, topics.JOINT_STATES: 1000}
            picked.destroy_node()
            no_clock = replay.BagReplayer(short_wall_bag, context=context, clock=False,
                                          topic_names=[topics.TARGET_POSE])
            assert no_clock.replayed == [topics.TARGET_POSE]
            no_clock.destroy_node()
            with pytest.raises(Robot2RError, match='/nope is not in'):
                replay.BagReplayer(short_wall_bag, context=context, topic_names=['/nope'])
        finally:
            executor.shutdown(timeout_sec=1.0)
