"""``wait_for_readers``: a lockstep run paced to its slowest reader (:class:`AckPacer`).

The run's writers keep their last ``WRITER_DEPTH`` (1000) samples for a reader that has
not acknowledged them (docs/design.md section 3), so a reliable reader outside the run
that is merely slower than the run loses samples once it is that far behind: its history
full, it acknowledges nothing more until it has taken some, and the writer drops the
oldest it holds for it. With ``wait_for_readers`` true, each writer of the run's steps
(the plant's, and each answering node's) waits at every ``EVERY``-th step (t_k with k a
whole multiple of EVERY, k > 0) until every reader matched to it has acknowledged all it
wrote, as rosbag2's player does with ``--wait-for-all-acked``: no reader is ever more than
EVERY + 1 steps (fewer than WRITER_DEPTH samples) behind, and none loses a sample. The
wait never blocks the executor: a writer holds its step (the plant its next one, an
answering node its answer) and looks again every ``LOOK`` s of wall time, with rclpy's
``Publisher.wait_for_all_acked`` at a zero timeout (a look, not a wait; best-effort writers
count as acknowledged). A reader that stops acknowledging holds the run until the plant's
``stall_timeout`` fails it. The cost: at most a heartbeat period (0.1 s with the suite's
Fast DDS profile, robot_2r/fastdds.py) every EVERY steps, besides the slow reader's own pace.
"""
from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration

from robot_2r.topics import WRITER_DEPTH

__all__ = ['EVERY', 'LOOK', 'AckPacer']

EVERY = WRITER_DEPTH // 2   # steps between two waits: well within what a writer keeps
LOOK = 0.005                # s of wall time between two looks while a step is held
_NOW = Duration(nanoseconds=0)


class AckPacer:
    """Holds a step of ``node`` whose stamp is due (:meth:`due`) until every reader of
    ``publishers`` has acknowledged all of them (:meth:`unacknowledged`); ``dt_ns`` is the
    run's step (ns)."""

    def __init__(self, node, publishers: list, dt_ns: int):
        self._node = node
        self._publishers = list(publishers)
        self._every_ns = EVERY * dt_ns
        self._timer = None
        self._then: Callable[[], None] | None = None

    def due(self, ns: int) -> bool:
        """Whether the step stamped ``ns`` (ns) waits for the readers' acknowledgements."""
        return ns > 0 and ns % self._every_ns == 0

    def unacknowledged(self) -> str | None:
        """The topic of the first writer that a matched reader has not acknowledged
        everything of, or None: every reader holds all they wrote."""
        for pub in self._publishers:
            if not pub.wait_for_all_acked(_NOW):
                return pub.topic_name
        return None

    def hold(self, then: Callable[[], None]) -> None:
        """Call ``then()`` once every reader has acknowledged all (looked at every LOOK s)."""
        self._then = then
        if self._timer is None:
            self._timer = self._node.create_timer(LOOK, self._look, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _look(self) -> None:
        if self._then is None or self.unacknowledged() is not None:
            return
        then, self._then = self._then, None
        self._timer.cancel()
        self._node.destroy_timer(self._timer)
        self._timer = None
        then()
