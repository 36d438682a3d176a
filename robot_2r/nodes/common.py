"""What the suite's nodes share besides their base class (robot_2r.nodes.base): parameters
declared from the schema (:func:`declare_parameters`), the readiness report our nodes give
the plant (:class:`ReadyReporter`), rejected-message accounting (:class:`Rejections`), the
node's clock set from the steps it handles (:class:`StepClock`), the answer kept for a
repeated step (:class:`LastAnswer`), the end of a node started on its own
(:class:`EndWithUpstream`), the flush of a node's writers on its way out, and the one line
for an rcl error in a callback (:func:`rcl_failure`).
"""
from __future__ import annotations

import contextlib
import gc
import json
import time
from collections.abc import Callable
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from std_msgs.msg import String

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError
from robot_2r.topics import DATA_QOS, LATCHED_QOS, READY_QOS, READY_TOPIC  # noqa: F401 - re-exported for the nodes

_ROS_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE,
    'integer': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'string': ParameterType.PARAMETER_STRING,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
}


_PARAM_TYPES = {
    'double_array': Parameter.Type.DOUBLE_ARRAY,
    'string_array': Parameter.Type.STRING_ARRAY,
}


def _descriptor(spec: cfg.ParamSpec) -> ParameterDescriptor:
    desc = ParameterDescriptor(type=_ROS_TYPES[spec.type], description=spec.description,
                               read_only=not spec.live)
    finite = spec.low is not None and spec.high is not None \
        and abs(spec.low) < 1e300 and abs(spec.high) < 1e300
    if finite and spec.type == 'double':
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                        to_value=float(spec.high), step=0.0)]
    elif finite and spec.type == 'integer':
        desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=0)]
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return desc


def declare_parameters(node: Node, node_name: str) -> dict[str, Any]:
    """Declare the node's parameters from the schema and return their validated values."""
    values: dict[str, Any] = {}
    for spec in cfg.specs_for(node_name):
        if spec.name == 'use_sim_time':
            values[spec.name] = node.get_parameter('use_sim_time').value
            continue
        # An empty list carries no element type, so such parameters are declared by type.
        default = spec.default if spec.default != [] else _PARAM_TYPES[spec.type]
        try:
            param = node.declare_parameter(spec.name, default, _descriptor(spec))
        except Exception as err:  # rclpy raises several types for a bad override
            raise Robot2RError(f'{node_name}.{spec.name}: {err}') from err
        values[spec.name] = spec.default if param.value is None else param.value
    return cfg.validate_node(node_name, values)


class Rejections:
    """Counts and logs (at most once a second) the messages a node refuses to apply.

    The throttle is kept here, not by rclpy's ``throttle_duration_sec``: that one looks up
    its caller's frame on every call, far too slow for a stranger's flood of thousands of
    messages a second (the executor fell behind and the run's own samples waited)."""

    PERIOD = 1.0  # s of wall time between two log lines of a node

    def __init__(self, node: Node):
        self._node = node
        self.counts: dict[str, int] = {}
        self._next_log = 0.0

    def reject(self, topic: str, reason: str) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        now = time.monotonic()
        if now >= self._next_log:
            self._next_log = now + self.PERIOD
            self._node.get_logger().warning(
                f'dropped a message on {topic}: {reason} ({self.counts[topic]} so far)')

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class ReadyReporter:
    """Publishes, until stopped, how many readers each of a node's publishers has matched,
    and which writers (GIDs) it has on each of their topics; ``extra()``, if given, adds
    its keys to each report (the recorder's ``first``: robot_2r.nodes.first_step)."""

    def __init__(self, node: Node, publishers: list, subscribes: list[str], extra: Callable[[], dict] | None = None):
        self._node = node
        self._extra = extra
        self._publishers = publishers
        self._subscribes = list(subscribes)
        before = _gids(node, READY_TOPIC)
        self._pub = node.create_publisher(String, READY_TOPIC, READY_QOS)
        # The node's own writers (GIDs): the plant waits for readers to match these, not a
        # writer of another process under the same name (another run's, a dead one's).
        # A node's own endpoints are in its graph at once: the writer just made is ours,
        # and its participant's GUID prefix (the GID's first 12 bytes) marks the others.
        made = _gids(node, READY_TOPIC) - before
        prefix = next(iter(made))[:24] if len(made) == 1 else None
        self._writers = {p.topic_name: own_writers(node, p.topic_name, prefix) for p in publishers}
        self._timer = node.create_timer(0.02, self.report,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.report()

    def report(self) -> None:
        # Re-sent on every tick, not only on change: a latched sample alone was seen to miss
        # a late-joining reader in the same process now and then.
        counts = {p.topic_name: p.get_subscription_count() for p in self._publishers}
        # The reader side too: how many writers each of its subscriptions has matched. A
        # volatile reader that matches a writer only after the writer's first sample never
        # gets that sample (seen as a stall at t = 0 in --mode processes now and then).
        # The least over a topic's subscriptions (a node may hold more than one on a topic).
        heard: dict[str, int] = {}
        for sub in self._node.subscriptions:
            if sub.topic_name in self._subscribes:
                count = sub.get_publisher_count()
                heard[sub.topic_name] = min(count, heard.get(sub.topic_name, count))
        report = {'node': self._node.get_name(), 'matched': counts, 'subscribes': self._subscribes,
                  'heard': heard, 'writers': self._writers}
        if self._extra is not None:
            report.update(self._extra())
        self._pub.publish(String(data=json.dumps(report)))

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._node.destroy_timer(self._timer)
            self._timer = None


def _gids(node: Node, topic: str) -> set[str]:
    return {bytes(info.endpoint_gid).hex() for info in node.get_publishers_info_by_topic(topic)}


def own_writers(node: Node, topic: str, prefix: str | None = None) -> list[str]:
    """The GIDs (hex) of ``node``'s own writers on ``topic``, from its graph: of its name
    and namespace and, given ``prefix`` (hex of its participant's GUID prefix), of its
    participant."""
    found = []
    for info in node.get_publishers_info_by_topic(topic):
        gid = bytes(info.endpoint_gid).hex()
        if info.node_name == node.get_name() and info.node_namespace == node.get_namespace() \
                and (prefix is None or gid.startswith(prefix)):
            found.append(gid)
    return found


def rcl_failure(err: Exception) -> str:
    """One line for an rcl error raised in a callback (rclpy's RCLError: a publish the
    middleware refused, say), without the C source locations rcl appends."""
    text = ' '.join(str(err).split(', at ')[0].split()) or type(err).__name__
    return f'rcl error in a callback: {text}'


def flush_publishers(node: Node, limit: float = 2.0) -> None:
    """Before a node's process exits: wait (at most ``limit`` s in all) until every reader
    has acknowledged everything the node published. A sample a reader missed on the first
    send (a full shared-memory queue, say) is re-sent only while its writer lives; without
    this, a recorder lagging behind lost the last messages of a node that was stopped."""
    from rclpy.duration import Duration
    deadline = time.monotonic() + limit
    for pub in list(node.publishers):
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return
        try:
            pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9)))
        except Exception:  # best effort on the way out (a destroyed handle, say)
            pass


class StepClock:
    """The node's ROS clock (``use_sim_time: true``) set to t_k of each step it handles,
    instead of by the /clock subscription rclpy's time source makes for it.

    Every node of the suite already reads the step's time from its own input (/clock for
    the trajectory generator and the recorder, the /joint_states stamp for the controller
    and the contact emulator; the plant makes it), and in lockstep the two are the same
    t_k; the time source's own typed /clock subscription would be one more delivery and
    Python callback a step (docs/performance.md). The clock still reads simulation time.
    With use_sim_time false nothing is changed and :meth:`set` does nothing.

    This reaches rclpy's ``Node._time_source`` (``detach_node()`` itself is public). Should
    an rclpy lack it, the node logs a warning and its clock follows /clock through rclpy's
    own time source: correct, one subscription a node slower. :meth:`set` hands the time
    point to the clock's rcl handle (``Clock.handle.set_ros_time_override``) as
    ``Clock.set_ros_time_override`` does, without building an ``rclpy.time.Time`` each
    step (~3 us a call against ~1 us); an rclpy without those goes the public way.
    """

    def __init__(self, node: Node):
        self._clock = None
        self._set = self._slow_set
        if node.get_parameter('use_sim_time').value:
            self._detach(node)
        self.set = self._set  # the instance's own: one call frame less a step

    def _detach(self, node: Node) -> None:
        source = getattr(node, '_time_source', None)  # rclpy: Node._time_source, a TimeSource
        if source is None or not hasattr(source, 'detach_node'):
            node.get_logger().warning(
                'this rclpy has no Node._time_source to detach: the clock follows /clock '
                "through rclpy's time source (one more /clock subscription, slower)")
            return
        if source.ros_time_is_active:
            source.detach_node()  # destroys its /clock subscription; the clock stays on ROS time
            self._clock = node.get_clock()
            self._set = _fast_override(self._clock) or self._slow_set

    @property
    def fast(self) -> bool:
        """Whether the clock is set from the steps (rclpy's time source detached)."""
        return self._clock is not None

    def set(self, ns: int) -> None:
        """Simulation time t_k (ns, >= 0) from now on."""
        self._set(ns)

    def _slow_set(self, ns: int) -> None:
        if self._clock is not None:
            self._clock.set_ros_time_override(Time(nanoseconds=ns))


def _fast_override(clock) -> Callable[[int], None] | None:
    """``ns -> clock.set_ros_time_override(Time(nanoseconds=ns))`` through the clock's rcl
    handle, as that method does it (rclpy 7.1 and 9.1), or None if this rclpy has not the
    parts (then the public method is used)."""
    try:
        from rclpy.impl.implementation_singleton import rclpy_implementation
        point = rclpy_implementation.rcl_time_point_t
        override = clock.handle.set_ros_time_override
        ros_time = ClockType.ROS_TIME
        point(0, ros_time)
    except (AttributeError, ImportError, TypeError):
        return None

    def set_override(ns: int) -> None:
        override(point(ns, ros_time))
    return set_override


@contextlib.contextmanager
def lean_garbage_collection():
    """While stepping: move everything allocated so far out of the collector's sight and
    collect young objects less often. Each step allocates a few hundred short-lived objects
    (messages, tuples, small arrays) that reference counting frees at once, yet they trip
    the cyclic collector's generation-0 threshold (700) every few steps, and each pass
    then walks the young survivors of rclpy, rosbags and numpy (its gain: docs/performance.md)."""
    thresholds = gc.get_threshold()
    gc.collect()
    gc.freeze()
    gc.set_threshold(100_000, 50, 100)
    try:
        yield
    finally:
        gc.set_threshold(*thresholds)
        gc.unfreeze()


class StepGate:
    """Which stamps a node takes as the next step of the run on one input: only stamps on
    the step grid (whole multiples of ``dt_ns``), the first t_0 = 0, then the last taken
    + dt. A repeat of the last is a :data:`REPEAT`; anything else (off the grid, skipping
    ahead, from the past) is refused, ``reject`` getting the reason, and never moves the
    gate: a stranger's far-future stamp cannot make the run's own next step look old.
    With ``dt_ns`` None any later stamp is taken (no grid known)."""

    REPEAT = 'repeat'
    NEXT = 'next'

    def __init__(self, dt_ns: int | None):
        self.dt_ns = dt_ns
        self.ns = -1  # the last stamp taken; -1 before the first

    def take(self, ns: int, reject: Callable[[str], None], *, noun: str = 'stamp') -> str | None:
        """NEXT (and ``ns`` becomes the last taken), REPEAT, or None (refused, counted)."""
        if ns == self.ns:
            return self.REPEAT
        if self.dt_ns is None:
            if ns < self.ns:
                reject(f'{noun} {ns} ns not after {self.ns} ns')
                return None
        elif ns % self.dt_ns:
            reject(f'{noun} {ns} ns is off the step grid (dt = {self.dt_ns} ns)')
            return None
        elif ns != (0 if self.ns < 0 else self.ns + self.dt_ns):
            expected = 0 if self.ns < 0 else self.ns + self.dt_ns
            when = 'from the past' if ns < expected else 'ahead of the run'
            reject(f'{noun} {ns} ns {when}, the next step is {expected} ns')
            return None
        self.ns = ns
        return self.NEXT


class LastAnswer:
    """The serialised messages a node last answered a step with, kept so that a repeat of
    that step (the plant announcing it again) gets the very same bytes; nothing before the
    first answer. Which steps it answers is a :class:`StepGate` on ``dt_ns``."""

    def __init__(self, dt_ns: int | None = None):
        self._messages: tuple = ()
        self._gate = StepGate(dt_ns)
        self._pacer = None

    def pace(self, pacer) -> None:
        """Hold each answer whose step ``pacer`` says is due until the readers have
        acknowledged all before it (a :class:`robot_2r.nodes.acks.AckPacer`:
        ``wait_for_readers``)."""
        self._pacer = pacer

    @property
    def ns(self) -> int:
        """Stamp of the step being (or last) answered; -1 before the first."""
        return self._gate.ns

    def admit(self, ns: int, reject: Callable[[str], None], *, noun: str = 'stamp') -> bool:
        """Whether the announcement of step ``ns`` is one to answer; if so it becomes the
        step being answered. A repeat of that step gets its answer again (the plant
        re-announced a step whose answer went missing); anything but the next step on
        the grid is refused, ``reject`` getting the reason."""
        verdict = self._gate.take(ns, reject, noun=noun)
        if verdict == StepGate.REPEAT:
            self.resend()
        return verdict == StepGate.NEXT

    def send(self, *messages, ns: int | None = None) -> None:
        """Publish (publisher, bytes) pairs and keep them as the latest answer, the answer
        to step ``ns`` (default: the step admitted last); paced, an answer to a step that
        is due waits for the readers first."""
        self._messages = messages
        pacer = self._pacer
        if pacer is not None and pacer.due(self.ns if ns is None else ns) and pacer.unacknowledged():
            pacer.hold(self.resend)
            return
        for publisher, data in messages:
            publisher.publish(data)

    def resend(self) -> None:
        for publisher, data in self._messages:
            publisher.publish(data)


class EndWithUpstream:
    """A node started on its own ends with its run: once it has answered a step
    (``answered()``) and the writer of the input it answers (``subscription``) has left
    the graph, the node is finished (checked every 0.1 s of wall time)."""

    def __init__(self, node, subscription, answered: Callable[[], bool]):
        self._node = node
        self._subscription = subscription
        self._answered = answered
        node.create_timer(0.1, self._check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _check(self) -> None:
        node = self._node
        if node.finished or not self._answered():
            return
        try:
            count = self._subscription.get_publisher_count()
        except InvalidHandle:
            return  # the node is being destroyed: a timer event already queued still comes
        if count == 0:
            node.get_logger().info(f'the writer of {self._subscription.topic_name} has gone: the run is over')
            node.mark_finished()
