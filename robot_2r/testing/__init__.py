"""Helpers for in-process integration tests of the suite, ours and our users'.

    with isolated_context() as context:
        node = TrajectoryGenerator(context=context)
        ...
        assert spin_until(executor, lambda: received, max_spins=500)

Each context lives on a ROS domain of its own (a lock file per domain), so tests and test
runs on one machine never hear each other; spinning is bounded, never sleep-and-hope.
"""
from __future__ import annotations

import contextlib
import os
from typing import Callable, Iterator

from robot_2r.nodes.base import make_executor

__all__ = ['isolated_context', 'make_executor', 'message_fields', 'read_bag_messages', 'rss_kib',
           'spin_until', 'wait_matched']


@contextlib.contextmanager
def isolated_context() -> Iterator:
    """An initialised rclpy Context on a free ROS domain, shut down on exit."""
    import rclpy

    from robot_2r.domain import DomainLock
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    lock = DomainLock(use_env=False)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lock.domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
        lock.release()


def spin_until(executor, predicate: Callable[[], bool], *, max_spins: int = 2000,
               timeout_sec: float = 0.01) -> bool:
    """Spin at most ``max_spins`` times until ``predicate()`` holds; return whether it did."""
    for _ in range(max_spins):
        if predicate():
            return True
        executor.spin_once(timeout_sec=timeout_sec)
    return predicate()


def wait_matched(executor, *endpoints, max_spins: int = 2000) -> bool:
    """Spin until every publisher has a subscriber and every subscription a publisher."""
    def matched() -> bool:
        return all((ep.get_subscription_count() if hasattr(ep, 'get_subscription_count')
                    else ep.get_publisher_count()) >= 1 for ep in endpoints)
    return spin_until(executor, matched, max_spins=max_spins)


def read_bag_messages(path, *, topics=None) -> dict[str, list]:
    """Every message of a bag (of ``topics`` only, if given), deserialised:
    {topic: [(bag timestamp ns, message), ...]}."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    out: dict[str, list] = {}
    with AnyReader([Path(path)]) as reader:
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, ns, raw in reader.messages(connections=connections):
            out.setdefault(conn.topic, []).append((ns, reader.deserialize(raw, conn.msgtype)))
    return out


def message_fields(msg):
    """A deserialised message as nested plain values, to compare payloads field by field."""
    import numpy as np
    if hasattr(msg, '__dataclass_fields__'):
        return {k: message_fields(getattr(msg, k)) for k in msg.__dataclass_fields__}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [message_fields(m) for m in msg]
    return msg


def rss_kib(pid: int | str = 'self') -> int | None:
    """Resident memory (VmRSS, KiB) of a process, from /proc; None if it is gone."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None
