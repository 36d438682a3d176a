"""Warm runs: one process running many short in-process runs (a sweep's points, a study's
trials on a Dask worker) keeps what a run does not need to rebuild.

:func:`simulate_warm` runs exactly what :func:`robot_2r.simulate` runs in-process (the same
configuration, plan, nodes and executor loop) on a :class:`WarmSuite` the process keeps
between runs: its ROS domain (and the domain's locks), its Context with its participant,
the local bus, the executor, and the suite's nodes with their publishers and
subscriptions, matched to each other once. Before each run every node is re-initialised
in place (:func:`robot_2r.nodes.reset.reinit`): its own ``__init__`` runs again with the
run's parameters, read-only ones too, so its state (the plant's q, qd, step counter and
clock; every node's held inputs, bindings, readiness, counters) is a new node's and
nothing of one run reaches the next. A run whose configuration needs another node set
(another scenario's nodes) or other endpoints (diagnostics on or off) builds the suite
anew first, as does the run after one that raised out of the executor.

``keep_bag`` False: the recorder keeps its messages in memory (robot_2r.memory_bag) and
:attr:`WarmResult.memory` holds them for :func:`robot_2r.analysis.bag.load_memory`: no
file is written. True: the bag is written as a single run writes it.
"""
from __future__ import annotations

import atexit
import gc
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.nodes.bag_recorder import BagRecorder
from robot_2r.run.result import RunResult, StopRequest, stop_reason

__all__ = ['FULL_COLLECTION_EVERY', 'WarmRecorder', 'WarmResult', 'WarmSuite', 'forget', 'simulate_warm', 'suite']


class WarmRecorder(BagRecorder):
    """The bag recorder of a warm suite: the bag in memory while :attr:`memory` is set
    (by :func:`simulate_warm`, before the recorder is built or re-initialised)."""

    memory = False

    def _settle(self) -> None:
        """Every per-step topic is complete. The occasional topics' (parameter changes')
        publishers are all the suite's, on this Context's bus: what they published before
        the last step is delivered by now, in order, so there is nothing to wait SETTLE s
        for. An outside publisher on one of them: the wait, as a single run does."""
        if all(self._all_local(t) for t in self.topics if t in topics.EVENT_TOPICS):
            self.mark_finished()
        else:
            super()._settle()

    def _all_local(self, topic: str) -> bool:
        bus = self._local_bus
        if bus is None:
            return False
        name = self.resolve_topic_name(topic)
        local = len(bus._pubs.get(name, ()))
        return all(sub.get_publisher_count() <= local for sub in self.subscriptions if sub.topic_name == name)

    def make_writer(self, path, plugin):
        """A MemoryBag standing for ``path`` (nothing written) when :attr:`memory`, else the bag."""
        if WarmRecorder.memory:
            from robot_2r.memory_bag import MemoryBag
            return MemoryBag(path)
        return super().make_writer(path, plugin)


@dataclass
class WarmResult:
    """A warm run's :class:`RunResult` and, recorded in memory, its recording."""

    result: RunResult
    memory: Any = None   # robot_2r.memory_bag.MemoryBag, or None (a bag file, or no recorder)
    rebuilt: bool = False  # whether the suite was built for this run


def _overrides(config: cfg.Config, name: str) -> list:
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in cfg.node_parameters(config, name).items() if v != []]


class WarmSuite:
    """The Context, bus, executor and nodes ``names`` of one process's warm runs, on ROS
    domain ``domain_id`` (held by the caller). :meth:`reset` readies the nodes for a run
    of ``config``; :meth:`close` destroys them all, as a single run does at its end."""

    def __init__(self, config: cfg.Config, names: list[str], domain_id: int):
        import rclpy

        from robot_2r.domain import ros_environment
        from robot_2r.nodes.base import make_executor
        from robot_2r.nodes.local import enable
        from robot_2r.run.in_process import build_nodes
        os.environ.update({k: v for k, v in ros_environment(domain_id).items()
                           if k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION')})
        self.names = tuple(names)
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.nodes: dict = {}
        self.executor = None
        try:
            self.bus = enable(self.context)
            self.nodes = build_nodes(config, names, self.context, {'bag_recorder': WarmRecorder})
            self.executor = make_executor(self.context)
            for node in self.nodes.values():
                self.executor.add_node(node)
        except BaseException:
            self.close()
            raise

    def reset(self, config: cfg.Config) -> None:
        """Every node re-initialised for a run of ``config`` (robot_2r.nodes.reset); raises
        NotResettable when the run needs other endpoints (the suite is then unusable)."""
        from robot_2r.nodes.reset import reinit
        self.bus.clear()
        for name in self.names:
            reinit(self.nodes[name], _overrides(config, name))

    def close(self) -> None:
        """Destroy the nodes, the executor and the Context."""
        from robot_2r.run.in_process import _destroy
        _destroy(self.nodes, self.executor, self.context)
        self.nodes = {}


_STATE: dict[str, Any] = {'suite': None, 'locks': None}
FULL_COLLECTION_EVERY = 16   # warm runs between two full garbage collections


def suite() -> WarmSuite | None:
    """This process's warm suite, or None."""
    return _STATE['suite']


def forget() -> None:
    """Destroy this process's warm suite and release its domain: the next warm run starts
    as on a fresh process."""
    held = _STATE['suite']
    _STATE['suite'] = None
    if held is not None:
        held.close()
    locks = _STATE['locks']
    _STATE['locks'] = None
    if locks is not None:
        for lock in reversed(locks):
            lock.release()


def _domain() -> int:
    """The domain this process's warm runs hold for its life: a free one of its own."""
    from robot_2r.domain import DomainLock, RunLock
    if _STATE['locks'] is None:
        atexit.register(forget)   # the suite's participant goes before the interpreter does
        lock = DomainLock(use_env=False)
        try:
            _STATE['locks'] = (lock, RunLock(lock.domain_id))
        except BaseException:
            lock.release()
            raise
    return _STATE['locks'][0].domain_id


def simulate_warm(scenario: str, *, duration: float, bag: str | Path, keep_bag: bool,
                  params_files=(), diagnostics: bool = True, stop_event: StopRequest | None = None) -> WarmResult:
    """One in-process run of ``robot-2r-sim --scenario S --duration T --params-file P``
    (quiet) on this process's warm suite (module doc); ``bag``: the bag folder (written
    only with ``keep_bag``, else the name the recording in memory stands for).

    Raises Robot2RError for a bad configuration, before any node is touched."""
    from robot_2r.environment import check_ros
    from robot_2r.fastdds import use_suite_profile
    from robot_2r.nodes.reset import NotResettable
    from robot_2r.run import _summarise
    from robot_2r.run.in_process import _spin_run, quiet_logs
    from robot_2r.run.plan import plan, prepare_bag, resolve
    check_ros()
    use_suite_profile()
    config = resolve(scenario, duration=duration, diagnostics=diagnostics, params_files=params_files)
    nodes, config = plan(config, bag=str(bag), record=True, scenario=scenario)
    if keep_bag:
        prepare_bag(config['bag_recorder']['bag_path'])
    domain = _domain()
    if stop_event is not None and stop_event.is_set():
        return WarmResult(RunResult(steps=0, sim_time=0.0, wall_time=0.0, bag=None, domain_id=domain,
                                    failure=f'{stop_reason(stop_event)} before the run started',
                                    signal=stop_event.signum))
    WarmRecorder.memory = not keep_bag
    held = _STATE['suite']
    rebuilt = held is None or held.names != tuple(nodes)
    if not rebuilt:
        try:
            held.reset(config)
        except NotResettable:
            rebuilt = True
        except BaseException:
            forget_suite()
            raise
    if rebuilt:
        forget_suite()
        held = _STATE['suite'] = WarmSuite(config, nodes, domain)
    # What the suite and the worker hold is out of the collector's sight for the run: the
    # run's own full collection (lean_garbage_collection) then walks only what is new since.
    # That would also hide the cycles the last runs left: every FULL_COLLECTION_EVERY runs
    # one full collection (~0.1 s in a Dask worker) takes them first.
    _STATE['runs'] = _STATE.get('runs', 0) + 1
    if _STATE['runs'] % FULL_COLLECTION_EVERY == 0:
        gc.collect()
    gc.freeze()
    try:
        quiet_logs(held.nodes.values(), True)
        recorder = held.nodes['bag_recorder']
        result = _spin_run(held.executor, held.context, held.nodes['plant'], recorder, config,
                           domain_id=domain, quiet=True, stop_event=stop_event)
    except BaseException:
        forget_suite()   # whatever came out of the executor: the next run builds anew
        raise
    if keep_bag:
        return WarmResult(_summarise(result, config), rebuilt=rebuilt)
    memory = recorder._writer
    return WarmResult(_summarise_memory(result, config, memory), memory=memory, rebuilt=rebuilt)


def forget_suite() -> None:
    """Destroy this process's warm suite (its domain stays held)."""
    held = _STATE['suite']
    _STATE['suite'] = None
    if held is not None:
        held.close()


def _summarise_memory(result: RunResult, config: cfg.Config, memory) -> RunResult:
    """robot_2r.run._summarise's checks on a recording in memory: a run short of its steps,
    or a per-step topic short of messages, is a failure."""
    expected = config['bag_recorder'].get('expected_steps', 0)
    counts = memory.counts()
    if result.failure is None and expected and result.steps != expected:
        result.failure = f'ran {result.steps} steps, expected {expected}'
    if result.failure is None and expected and counts.get(topics.JOINT_STATES) and counts.get(topics.TARGET_POSE):
        for topic in config['bag_recorder']['topics']:
            if topic not in topics.LATCHED_TOPICS + topics.EVENT_TOPICS and counts.get(topic, 0) < expected:
                result.failure = f'the bag holds {counts.get(topic, 0)} of {expected} messages on {topic}'
                break
    return result
