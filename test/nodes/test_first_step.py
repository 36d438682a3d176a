"""robot_2r.nodes.first_step: the plant's first step waits until the bag holds t_0 of every
topic of the run, so that an answer whose writer matched the recorder's reader only after
its first samples (reliable, volatile DDS sends nothing to a reader its writer has not
matched yet: issue 28, a Cyclone DDS controller's first answers missing from the bag)
still reaches the bag.

The late match is made here by a recorder that loses the first LOST deliveries of
/effort_command, as a reader not matched yet by its writer does; everything else is the
suite's own nodes over real topics, in one process."""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from robot_2r import topics  # noqa: E402
from robot_2r.nodes import NODE_CLASSES  # noqa: E402
from robot_2r.nodes.bag_recorder import BagRecorder  # noqa: E402
from robot_2r.testing import read_bag_messages, spin_until  # noqa: E402

STEPS = 40     # duration 0.04 s at dt 1 ms


class LateRecorder(BagRecorder):
    """The recorder, but its reader of /effort_command gets nothing of the first LOST
    answers (as if the controller's writer had matched it only after sending them)."""

    LOST = 5  # deliveries of /effort_command it never gets

    def _callback(self, topic, connection):
        take = super()._callback(topic, connection)
        if topic != topics.EFFORT_COMMAND:
            return take
        self.lost = 0

        def late(data):
            if self.lost < self.LOST:
                self.lost += 1
                return None
            return take(data)
        return late


def test_the_first_step_waits_until_the_bag_holds_t0_of_a_late_matched_answer(suite, executor, monkeypatch):
    monkeypatch.setitem(NODE_CLASSES, 'bag_recorder', LateRecorder)
    run = suite('free', record=True, duration=STEPS / 1000)
    recorder = run.nodes['bag_recorder']
    spin_until(executor, lambda: run.plant.failure is not None or (run.plant.finished and recorder.finished),
               max_spins=3000)
    assert recorder.lost == LateRecorder.LOST
    assert run.plant.finished and run.plant.failure is None, run.plant.failure
    assert recorder.finished and recorder.failure is None, recorder.counts
    assert recorder.rejections.counts == {}, recorder.rejections.counts  # nothing "before the first step"
    assert run.plant.resends >= LateRecorder.LOST  # t_0 announced again until the recorder held its answer
    run.destroy()
    commands = read_bag_messages(recorder.path, topics=[topics.EFFORT_COMMAND])[topics.EFFORT_COMMAND]
    assert [ns for ns, _ in commands] == [k * 1_000_000 for k in range(STEPS)]


def test_a_recorder_that_never_gets_t0_fails_the_run_in_one_line(suite, executor, monkeypatch):
    monkeypatch.setattr(LateRecorder, 'LOST', 10**9)
    monkeypatch.setitem(NODE_CLASSES, 'bag_recorder', LateRecorder)
    run = suite('free', record=True, duration=STEPS / 1000, stall_timeout=0.5)
    assert spin_until(executor, lambda: run.plant.failure is not None, max_spins=500)
    assert run.plant.failure == ('stalled at t = 0.000 s waiting for the recorder to hold t_0 of '
                                 f'{topics.EFFORT_COMMAND} for 0.5 s'), run.plant.failure
    assert run.plant.k == 0


def test_without_a_recorder_the_first_step_waits_for_nothing_more(suite, executor):
    run = suite('free', duration=STEPS / 1000)
    assert run.spin_until_done(max_spins=3000), run.plant.failure
    assert run.plant.first is None and run.plant.resends == 0
