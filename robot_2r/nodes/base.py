"""What every node of the suite shares as a node and as a process: the :class:`SuiteNode`
base class (how a node says it is done or failed, closes and drains), the executor
(:func:`make_executor`) and the process runner behind each node's ``main()`` (:func:`run`).

A user's own node need not derive from anything of ours: the lockstep rule is the topic
contract (docs/design.md). These are for the suite's nodes and for tools that host them.
"""
from __future__ import annotations

import faulthandler
import os
import signal
import sys
import time
from collections.abc import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

from robot_2r.arguments import readable_params_files
from robot_2r.domain import user_domain_id
from robot_2r.environment import check_ros
from robot_2r.errors import Robot2RError
from robot_2r.fastdds import use_suite_profile

__all__ = ['SuiteNode', 'TEARDOWN_LIMIT', 'make_executor', 'run', 'spin_until_quiet']

# s of wall time a node process may take to tear down once its writers are flushed and it
# is closed (executor, node, context, interpreter: ~0.1 s) before it dumps every thread's
# traceback to stderr and exits anyway (status 1): seen once, under load, a node that
# never exited and was killed 5 s after its stop signal.
TEARDOWN_LIMIT = 3.0


def make_executor(context=None):
    """The events executor where this rclpy has it (about 5x faster here), else the
    single-threaded one."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)


def spin_until_quiet(executor, count: Callable[[], int], *, quiet_for: float, limit: float) -> None:
    """Spin until ``count()`` has not changed for ``quiet_for`` s of wall time (at most
    ``limit`` s): what the middleware already holds for the executor's nodes is taken."""
    deadline = time.monotonic() + limit
    last, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        total = count()
        now = time.monotonic()
        if total != last:
            last, since = total, now
        elif now - since > quiet_for:
            return


class SuiteNode(Node):
    """A node of the suite, named ``NODE_NAME``, with what its hosts (:func:`run`, the
    runners of :mod:`robot_2r.run`) rely on.

    Attributes:
        finished: True once the node is done by itself (the plant after its last step,
            the recorder holding every step); most nodes never are.
        failure: one line saying why the node cannot go on, or None.
        on_finished: callables called once, when ``finished`` turns true.
        LINGER: a process host keeps spinning a finished node until it is stopped (the
            plant: its writers stay alive until every reader holds every message).
        STOP_LIMIT: s of wall time a node process may take from a stop signal to its exit
            before it dumps every thread's traceback to stderr and exits (status 1); None
            for no limit before :meth:`close` (the recorder: closing a large bag takes
            long). After ``close`` every node has TEARDOWN_LIMIT s.
    """

    NODE_NAME = ''
    LINGER = False
    _local_bus = None  # robot_2r.nodes.local.LocalBus of the Context, if the runner put one on
    STOP_LIMIT: float | None = 4.0

    def __init__(self, *, context=None, parameter_overrides=None):
        from robot_2r.nodes.reset import Endpoints
        # re-initialised for another run (robot_2r.nodes.reset): endpoints, matches and routes kept
        self.reinitialised = getattr(self, '_endpoints', None) is not None and self._endpoints.replay is not None
        if not self.reinitialised:
            super().__init__(self.NODE_NAME, context=context, parameter_overrides=parameter_overrides,
                             automatically_declare_parameters_from_overrides=False)
            self._endpoints = Endpoints(self, parameter_overrides)
        # (else: re-initialised for another run, rclpy's part kept: robot_2r.nodes.reset)
        from robot_2r.nodes.local import bus_of
        self._local_bus = bus_of(self.context)  # after rclpy's own endpoints: those stay as they are
        self.finished = False
        self.failure: str | None = None
        self.on_finished: list[Callable[[], None]] = []

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """rclpy's, delivering to the Context's other suite nodes through its local bus when
        the runner put one on (robot_2r.nodes.local): a LocalPublisher for a volatile topic."""
        ends = self.__dict__.get('_endpoints')
        if ends is not None and ends.replay is not None:   # re-initialised: the first build's
            return ends.take(('publisher', topic, msg_type))
        make = super().create_publisher
        if self._local_bus is None:
            pub = make(msg_type, topic, qos_profile, **kwargs)
        else:
            pub = self._local_bus.publisher(self, lambda: make(msg_type, topic, qos_profile, **kwargs), topic,
                                            qos_profile)
        if ends is not None:
            ends.add(('publisher', topic, msg_type), pub)
        return pub

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """rclpy's; a raw subscription of a volatile topic also takes the local bus's
        messages when the runner put one on (robot_2r.nodes.local)."""
        ends = self.__dict__.get('_endpoints')
        key = ('subscription', topic, msg_type, bool(kwargs.get('raw')))
        if ends is not None and ends.replay is not None:   # re-initialised: the first build's
            from robot_2r.nodes.reset import rebind
            sub = ends.take(key)
            rebind(self._local_bus, sub, callback)
            return sub
        make = super().create_subscription
        if self._local_bus is None or not kwargs.get('raw'):
            sub = make(msg_type, topic, callback, qos_profile, **kwargs)
        else:
            sub = self._local_bus.subscription(self, lambda cb: make(msg_type, topic, cb, qos_profile, **kwargs),
                                               topic, callback, qos_profile)
        if ends is not None:
            ends.add(key, sub)
        return sub

    def destroy_node(self) -> None:
        if self._local_bus is not None:
            self._local_bus.forget(self)
        super().destroy_node()

    def mark_finished(self) -> None:
        """Turn ``finished`` true and call ``on_finished`` (once)."""
        if self.finished:
            return
        self.finished = True
        for callback in self.on_finished:
            callback()

    def drain(self, executor) -> None:
        """On a stop signal: take what the middleware already delivered (nothing here)."""

    def close(self) -> None:
        """Release what the node holds (files), before it is destroyed. Safe to call twice."""


def run(node_factory: Callable[..., SuiteNode], argv: list[str] | None = None) -> int:
    """Run one node as a process: parse --ros-args, spin, stop cleanly on SIGINT/SIGTERM,
    and end the process once the node is closed (a node that could not start returns).

    Exit codes: 0 done, 1 failed at run time, 2 the node could not start (bad
    configuration, a ``ROS_DOMAIN_ID`` that is not a whole number 0..232, a bag folder it
    may not write...), in one line on stderr.
    """
    name = getattr(node_factory, 'NODE_NAME', None) or 'node'
    argv = sys.argv if argv is None else argv
    try:
        check_ros()
        # Checked here, as robot-2r-sim checks it: a domain id beyond the RTPS port range
        # would reach Fast DDS, which prints its own port error and the node exits 1.
        user_domain_id()
        readable_params_files(argv)
    except Robot2RError as err:
        print(f'{name}: error: {err}', file=sys.stderr)
        return 2
    use_suite_profile()  # robot-2r-sim has set it up already for the nodes it starts
    context = rclpy.Context()
    try:
        rclpy.init(args=argv, context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - rcl refuses its arguments with an RCLError
        print(f'{name}: error: {" ".join(str(err).split())}', file=sys.stderr)
        return 2
    stop = {'signal': None}

    def on_signal(signum, _frame):
        # Only note it: the loop below stops between callbacks. (Shutting the context down
        # here, inside whatever callback was running, made its next publish raise.)
        stop['signal'] = signum
        limit = getattr(node_factory, 'STOP_LIMIT', None)
        if limit is not None:  # a stop that hangs says where, and the process still ends
            faulthandler.dump_traceback_later(limit, exit=True)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = node_factory(context=context)
    except Exception as err:  # noqa: BLE001 - whatever stops a node starting is one line
        text = ' '.join(str(err).splitlines()) or type(err).__name__
        print(f'{name}: error: {text}', file=sys.stderr)
        rclpy.try_shutdown(context=context)
        context.destroy()  # the participant goes now, not when collected
        return 2
    executor = make_executor(context)
    executor.add_node(node)
    try:
        code = _spin(node, executor, context, stop)
    finally:
        from robot_2r.nodes.common import flush_publishers
        flush_publishers(node)
        node.close()
        faulthandler.dump_traceback_later(TEARDOWN_LIMIT, exit=True)  # all is flushed and closed
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()  # the participant goes now, not when collected
    _exit(code)


def _exit(code: int) -> None:
    """End the node's process now, its work done (every writer flushed, the node closed, its
    participant gone): no interpreter teardown. That teardown (the cyclic collector's last
    passes over the heap, Fast DDS's static destructors joining their threads) took over
    TEARDOWN_LIMIT s now and then on a loaded machine, seen on Jazzy in about one by-hand
    run of five, and a node that had done all its work then exited with status 1."""
    from rclpy.impl.implementation_singleton import rclpy_implementation
    rclpy_implementation.rclpy_logging_fini()  # ROS log files flushed
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _spin(node: SuiteNode, executor, context, stop: dict) -> int:
    from rclpy.impl.implementation_singleton import rclpy_implementation

    from robot_2r.nodes.common import lean_garbage_collection, rcl_failure
    # Spin in C++ until the node finishes (or every 0.1 s, to see a signal): returning to a
    # Python loop after each callback costs a good part of a lockstep step.
    finished = Future()
    if not node.LINGER:
        node.on_finished.append(lambda: finished.done() or finished.set_result(True))
    # While callbacks keep coming the spin need not return at its timeout: a wall-clock timer
    # in the executor ends it once a stop signal has been noted.
    watch = node.create_timer(0.1, lambda: stop['signal'] is None or finished.done() or finished.set_result(True),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    code = 0
    try:
        with lean_garbage_collection():
            while context.ok() and stop['signal'] is None and (node.LINGER or not node.finished):
                executor.spin_until_future_complete(finished, timeout_sec=0.1)
        if stop['signal'] is not None:
            node.drain(executor)  # the recorder takes what the middleware already holds for it
    except (ExternalShutdownException, KeyboardInterrupt):
        pass  # SIGINT / SIGTERM: stop cleanly
    except Robot2RError as err:
        print(f'{node.get_name()}: error: {err}', file=sys.stderr)
        code = 1
    except rclpy_implementation.RCLError as err:  # a publish the middleware refused, say:
        node.failure = node.failure or rcl_failure(err)  # one line below, and in the plant's summary
    except Exception:  # an unexpected failure: its traceback, and the node still closes
        import traceback
        traceback.print_exc()
        code = 1
    node.destroy_timer(watch)
    if node.failure and code == 0:
        print(f'{node.get_name()}: error: {node.failure}', file=sys.stderr)
        code = 1
    return code
