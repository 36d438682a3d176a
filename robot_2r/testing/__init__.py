"""Helpers for in-process integration tests of the suite, ours and our users'.

    from robot_2r.testing import isolated_context, make_executor, spin_until

    with isolated_context() as context:
        node = TrajectoryGenerator(context=context)
        executor = make_executor(context)
        executor.add_node(node)
        assert spin_until(executor, lambda: received, max_spins=500)

Each context lives on a ROS domain of its own (a lock file per domain), so tests and test
runs on one machine never hear each other; spinning is bounded, never sleep-and-hope. The
pytest plugin (:mod:`robot_2r.testing.plugin`) gives the same as fixtures: ``ros_context``,
``executor`` and ``suite`` (:class:`Suite`).
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator

from robot_2r.nodes.base import make_executor

__all__ = ['Suite', 'isolated_context', 'make_executor', 'message_fields', 'read_bag_messages',
           'rss_kib', 'spin_until', 'wait_matched']


@contextlib.contextmanager
def isolated_context() -> Iterator:
    """An initialised rclpy Context on a free ROS domain, shut down on exit."""
    import rclpy

    from robot_2r.domain import DomainLock
    from robot_2r.fastdds import use_suite_profile
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    use_suite_profile()  # in effect if no participant of this process came first (the plugin)
    lock = DomainLock(use_env=False)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lock.domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)
        context.destroy()  # the participant goes now, not when collected
        lock.release()


def spin_until(executor, predicate: Callable[[], bool], *, max_spins: int = 2000,
               timeout_sec: float = 0.01) -> bool:
    """Spin at most ``max_spins`` times until ``predicate()`` holds; return whether it did."""
    for _ in range(max_spins):
        if predicate():
            return True
        executor.spin_once(timeout_sec=timeout_sec)
    return predicate()


class Suite:
    """The suite's nodes for one scenario, built on ``context`` and added to ``executor``.

    ``without`` leaves nodes out (so a test's own node takes the role), ``record`` adds the
    recorder (bag at ``bag``), ``extra_nodes`` are built on the context like
    :func:`robot_2r.simulate`'s, and ``params`` override a parameter: ``duration=0.1`` for
    the plant's, or ``{'impedance_controller': {'stiffness': [...]}}`` for any node's.

    Attributes:
        config: the run's planned configuration.
        nodes: {name: node} of every node built, the plant under ``'plant'``.
    """

    def __init__(self, context, executor, scenario: str = 'free', *, without=(), record: bool = False,
                 bag=None, extra_nodes=(), params=None, display: bool = False):
        from robot_2r.run.in_process import build_nodes
        from robot_2r.run.plan import plan, resolve
        layers = {k: v for k, v in (params or {}).items() if isinstance(v, dict)}
        plant = {k: v for k, v in (params or {}).items() if not isinstance(v, dict)}
        config = resolve(scenario, duration=plant.pop('duration', None))
        if layers or plant:
            from robot_2r import config as cfg
            config = cfg.validate(cfg.merge(config, layers, {'plant': plant}))
        names, self.config = plan(config, bag=None if bag is None else str(bag), record=record,
                                  scenario=scenario, without=without, display=display)
        self._executor = executor
        self.nodes = build_nodes(self.config, names, context, extra_nodes=extra_nodes)
        for node in self.nodes.values():
            executor.add_node(node)

    @property
    def plant(self):
        """The plant node."""
        return self.nodes['plant']

    def spin_until_done(self, max_spins: int = 100_000) -> bool:
        """Spin (bounded) until the plant has run its duration (and the recorder, if any,
        holds every step) or failed; return whether it finished without failure."""
        recorder = self.nodes.get('bag_recorder')
        spin_until(self._executor, lambda: self.plant.failure is not None or (
            self.plant.finished and (recorder is None or recorder.finished)), max_spins=max_spins,
            timeout_sec=0.01)
        return self.plant.finished and self.plant.failure is None

    def destroy(self) -> None:
        """Close and destroy every node (closing the bag first)."""
        for node in reversed(list(self.nodes.values())):
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            self._executor.remove_node(node)
            node.destroy_node()
        self.nodes = {}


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
