"""Running the suite in one process: every node in one executor (the events executor where
rclpy has it), spinning in C++ until the run is done."""
from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Mapping

from robot_2r import config as cfg
from robot_2r.domain import ros_environment
from robot_2r.errors import Robot2RError
from robot_2r.fastdds import use_suite_profile
from robot_2r.run.result import LAG_TOLERANCE, RunResult, StopRequest, stop_reason
from robot_2r.run.runfile import write_run_file

__all__ = ['PROGRESS_PERIOD', 'RECORDER_GRACE', 'SIGNAL_POLL', 'build_nodes', 'progress_line', 'run_in_process']

PROGRESS_PERIOD = 2.0  # s of wall time between progress lines
SIGNAL_POLL = 0.1      # s of wall time between checks for a stop signal while spinning
RECORDER_GRACE = 10.0  # s of wall time the recorder may take to catch up after the last step (both modes)
FLUSH_LIMIT = 10.0     # s a node waits at most, with wait_for_readers and stall_timeout 0, for its readers at the end


def progress_line(sim_t: float, duration: float, wall: float, asked: float = 0.0, lag: float | None = None) -> None:
    """One progress line on stderr: simulated time so far (of ``duration``; 0: until
    stopped) and the real-time factor; free-running (``asked`` > 0: the factor asked now),
    how far the run is behind the wall clock (``lag`` s, the plant's own count since the
    pace last changed; else from the start) when it is more than LAG_TOLERANCE s."""
    rtf = sim_t / wall if wall > 0 else 0.0
    of = f'{duration:g} s' if duration > 0 else 'until stopped'
    if lag is None:
        lag = wall - sim_t / asked if asked > 0 else 0.0
    pace = f' (asked {asked:g}x: {lag:.2f} s behind)' if lag > LAG_TOLERANCE else ''
    print(f'  t = {sim_t:7.2f} s / {of}   real-time factor {rtf:5.2f}{pace}', file=sys.stderr, flush=True)


def build_nodes(config: cfg.Config, names, context, node_classes: Mapping[str, Callable] | None = None,
                extra_nodes=()) -> dict:
    """The suite's nodes ``names`` on ``context``, each with its parameters from ``config``
    (``node_classes`` replaces a node's class), then the user's ``extra_nodes``: callables
    taking ``context=`` (a Node subclass, say), keyed by the node's name. The suite's nodes
    deliver to each other through the Context's local bus (robot_2r.nodes.local); every
    topic is still on DDS for any other node."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from robot_2r.nodes import NODE_CLASSES
    from robot_2r.nodes.local import enable
    enable(context)  # the suite's nodes deliver to each other in the process (robot_2r.nodes.local)
    classes = {**NODE_CLASSES, **(node_classes or {})}
    instances = {}
    try:
        for name in names:
            params = cfg.node_parameters(config, name)
            overrides = [Parameter(k, value=v) for k, v in params.items() if v != []]
            instances[name] = classes[name](context=context, parameter_overrides=overrides)
        for factory in extra_nodes:
            if isinstance(factory, Node):
                raise Robot2RError(f'extra_nodes: pass a callable that builds the node on the run\'s '
                                   f'context (a Node subclass, or lambda context: ...), not the node '
                                   f'{factory.get_name()!r} built on another context')
            node = factory(context=context)
            if node.get_name() in instances:
                name = node.get_name()
                node.destroy_node()
                raise Robot2RError(f'extra_nodes: a node named {name!r} is in the run already')
            instances[node.get_name()] = node
    except BaseException:
        for node in instances.values():  # what was built goes now, its endpoints with it
            node.destroy_node()
        raise
    return instances


def quiet_logs(nodes, quiet: bool) -> None:
    """Quiet: the nodes log warnings and errors only; else what rclpy's default level lets
    through (INFO). Set on every run, as a logger's level outlives the run in this process."""
    from rclpy.logging import LoggingSeverity
    for node in nodes:
        node.get_logger().set_level(LoggingSeverity.WARN if quiet else LoggingSeverity.UNSET)


def _flush(instances: dict, limit: float) -> None:
    """wait_for_readers: before the run's writers go, every reader gets what they wrote
    since the last wait (robot_2r.nodes.acks), within ``limit`` s of wall time a node."""
    from robot_2r.nodes.common import flush_publishers
    for node in instances.values():
        flush_publishers(node, limit)


def _destroy(instances: dict, executor, context) -> None:
    import rclpy
    for node in instances.values():
        close = getattr(node, 'close', None)  # the user's extra nodes need not have one
        if close is not None:
            close()
    if executor is not None:
        executor.shutdown(timeout_sec=1.0)
    for node in instances.values():
        node.destroy_node()
    rclpy.try_shutdown(context=context)
    context.destroy()  # the participant goes now, not when collected


def run_in_process(config: cfg.Config, nodes: list[str], *, domain_id: int, quiet: bool = False,
                   stop_event=None, run_file: str | None = None,
                   node_classes: Mapping[str, Callable] | None = None, extra_nodes=(),
                   schedule: Mapping[str, Mapping[int, dict]] | None = None, view=None) -> RunResult:
    """Run the planned ``nodes`` (and the user's ``extra_nodes``) in one executor on ROS
    domain ``domain_id`` until the plant is done and the recorder holds every step, or
    ``stop_event`` is set. ``schedule``: {node: {t_k ns: {name: value}}}, sets each node
    makes when it reaches that step (robot_2r.run.schedule). ``view``: a
    robot_2r.view.live.LiveView fed by the plant's pacer."""
    import rclpy

    from robot_2r.nodes.base import make_executor

    os.environ.update({k: v for k, v in ros_environment(domain_id).items()
                       if k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION')})
    use_suite_profile()  # simulate() has, unless this is called on its own
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    instances: dict = {}
    executor = None
    try:
        instances = build_nodes(config, nodes, context, node_classes, extra_nodes)
        quiet_logs(instances.values(), quiet)
        for name, at_ns in (schedule or {}).items():
            instances[name].live.schedule(at_ns)
        if view is not None:
            view.attach(instances)
        executor = make_executor(context)
        for node in instances.values():
            executor.add_node(node)
        recorder = instances.get('bag_recorder')
        write_run_file(run_file, mode='in-process', domain_id=domain_id,
                       bag=recorder.path if recorder else None, nodes={n: os.getpid() for n in instances})
        result = _spin_run(executor, context, instances['plant'], recorder, config,
                           domain_id=domain_id, quiet=quiet, stop_event=stop_event)
        if view is not None:
            view.finish(instances['plant'])
            result.plant['paused_wall_time'] = view.pacer.held_s   # s of the wall time held by pauses
        return result
    finally:
        if config[cfg.SHARED]['wait_for_readers']:
            _flush(instances, config['plant']['stall_timeout'] or FLUSH_LIMIT)
        _destroy(instances, executor, context)


def _spin_run(executor, context, plant, recorder, config, *, domain_id, quiet, stop_event) -> RunResult:
    from rclpy.clock import Clock, ClockType
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.task import Future

    from robot_2r.nodes.common import lean_garbage_collection, rcl_failure
    duration = config['plant']['duration']
    wall0 = time.monotonic()
    # The executor spins in C++ until this future completes, rather than returning to a
    # Python loop after every callback.
    done = Future()

    def check_done() -> None:
        if plant.failure or (recorder is not None and recorder.failure) or \
                (plant.finished and (recorder is None or recorder.finished or recorder.expected == 0)):
            if not done.done():
                done.set_result(True)
    plant.on_finished.append(check_done)
    if recorder is not None:
        recorder.on_finished.append(check_done)
    # While messages flow, spin_until_future_complete does not come back at its timeout,
    # so a wall-clock timer in the executor checks for a stop signal (the handler only
    # sets a flag) and prints the progress lines.
    next_report = [wall0 + PROGRESS_PERIOD]
    finished_at = [0.0]   # when the plant was first seen finished

    def supervise() -> None:
        if stop_event is not None and stop_event.is_set():
            if not done.done():
                done.set_result(True)
        elif plant.finished and recorder is not None and not recorder.finished:
            # as in --mode processes: the recorder gets RECORDER_GRACE s to catch up
            finished_at[0] = finished_at[0] or time.monotonic()
            if time.monotonic() - finished_at[0] > RECORDER_GRACE:
                recorder.failure = recorder.failure or \
                    f'bag_recorder still missing messages {RECORDER_GRACE:g} s after the last step'
                if not done.done():
                    done.set_result(True)
        elif time.monotonic() >= next_report[0]:
            if not quiet:
                now = plant.summary()   # from the plant's first step, as in --mode processes
                progress_line(now['sim_time'], duration, now['wall_time'], plant.pace_asked, plant.lag())
            next_report[0] += PROGRESS_PERIOD
    supervisor = plant.create_timer(SIGNAL_POLL, supervise, clock=Clock(clock_type=ClockType.STEADY_TIME))
    with lean_garbage_collection():
        while context.ok() and not done.done():
            try:
                executor.spin_until_future_complete(done, timeout_sec=SIGNAL_POLL)
            except rclpy_implementation.RCLError as err:  # a publish refused: the run fails in one line
                plant.fail(rcl_failure(err))
                break
            if stop_event is not None and stop_event.is_set():
                break
    plant.destroy_timer(supervisor)
    return _collect(executor, plant, recorder, domain_id=domain_id, stop_event=stop_event)


def _collect(executor, plant, recorder, *, domain_id, stop_event) -> RunResult:
    """After stepping: the recorder takes what is still in flight and closes the bag."""
    stopped = stop_event is not None and stop_event.is_set()
    if stopped:
        plant.finish()  # no step after the signal; the answers to its last state still land
    if recorder is not None and (recorder.expected == 0 or stopped):
        recorder.drain(executor, quiet_for=0.3, limit=5.0)
    summary = plant.summary()
    failure = plant.failure
    if stopped:
        failure = failure or stop_reason(stop_event)
    if recorder is not None:
        recorder.close()
        failure = failure or recorder.failure
    return RunResult(steps=summary['steps'], sim_time=summary['sim_time'],
                     wall_time=summary['wall_time'], bag=recorder.path if recorder else None,
                     domain_id=domain_id, failure=failure, plant=summary,
                     counts=dict(recorder.counts) if recorder else {},
                     signal=stop_event.signum if stopped and isinstance(stop_event, StopRequest) else None)
