"""What every node of the suite shares as a process and in an executor: the executor
itself (:func:`make_executor`)."""
from __future__ import annotations

__all__ = ['make_executor']


def make_executor(context=None):
    """The events executor where this rclpy has it (about 5x faster here), else the
    single-threaded one."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
