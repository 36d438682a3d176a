"""Re-initialising a suite node in place for another run: its endpoints kept, its state new.

A :class:`~robot_2r.nodes.base.SuiteNode` records, as it is built, the publishers and
subscriptions it makes (:class:`Endpoints`). :func:`reinit` then runs the node's own
``__init__`` once more on the same object, with the next run's parameter overrides, as if
the node were built anew, except that

* rclpy's ``Node.__init__`` is not run again: the node keeps its rcl handle, its name in
  the graph, its parameter services and ``/parameter_events`` writer;
* every attribute the node's classes set (state, counters, bindings, readiness, held
  inputs, live parameters, the recorder's writer) is deleted first, so nothing of the last
  run is left for ``__init__`` to find;
* every parameter the node declared is undeclared first and declared again from the new
  overrides, read-only ones too (they are fixed for a run, not for the node's life);
* the parameter-set callbacks are those rclpy's own ``__init__`` left, the node's timers are
  destroyed (``__init__`` makes its own again; the local bus's timers are kept) and their
  callback group forgets them;
* a ``create_publisher`` / ``create_subscription`` of ``__init__`` gets the endpoint made
  by the same call of the first build back (same topic, type and kind, in order), a
  subscription with the new callback; the DDS endpoints, their matches and the local
  bus's routes stay as they are, so the next run needs no discovery.

A re-initialisation that asks for an endpoint the first build did not make, or leaves one
unasked for (another node set or another diagnostics setting changes the endpoints), raises
:class:`NotResettable`: the node is then in no state to run and its host destroys it and
builds the suite anew (robot_2r.run.warm).
"""
from __future__ import annotations

from collections import deque
from typing import Any

__all__ = ['Endpoints', 'NotResettable', 'forget_destroyed', 'rebind', 'reinit']


class NotResettable(Exception):
    """The next run's configuration needs other endpoints than the node has: rebuild it."""


class Endpoints:
    """What a node's first build made, to hand back when it is re-initialised.

    Attributes:
        keys: the instance attributes rclpy's ``Node.__init__`` set (kept on a reset).
        params: the parameters rclpy declared itself (``use_sim_time``).
        overrides: the parameter overrides rclpy read from the process's arguments.
        callbacks: rclpy's own parameter-set callbacks (pre, on, post).
    """

    def __init__(self, node, given_overrides) -> None:
        self.keys = set(node.__dict__) | {'_endpoints'}
        self.params = set(node._parameters)
        given = {p.name for p in given_overrides or ()}
        self.overrides = {k: v for k, v in node._parameter_overrides.items() if k not in given}
        self.callbacks = (list(node._pre_set_parameters_callbacks), list(node._on_set_parameters_callbacks),
                          list(node._post_set_parameters_callbacks))
        self.made: dict[tuple, list] = {}      # (kind, topic, type, raw) -> endpoints, in order
        self.replay: dict[tuple, deque] | None = None

    def add(self, key: tuple, endpoint) -> None:
        self.made.setdefault(key, []).append(endpoint)

    def take(self, key: tuple):
        """During a re-initialisation: the endpoint the first build made for this call."""
        left = self.replay.get(key)
        if not left:
            raise NotResettable(f'{key[0]} on {key[1]}: not made by the first build')
        return left.popleft()


def reinit(node, parameter_overrides: list) -> None:
    """Run ``node``'s ``__init__`` again for the next run (module doc); NotResettable if the
    next run needs other endpoints, a Robot2RError if its parameters are refused."""
    ends: Endpoints = node._endpoints
    bus = node.__dict__.get('_local_bus')
    keep = {id(t) for t in (getattr(bus, '_timer', None), getattr(bus, '_raiser', None)) if t is not None}
    for timer in list(node.timers):
        if id(timer) not in keep:
            node.destroy_timer(timer)
    forget_destroyed(node)
    for name in [k for k in node.__dict__ if k not in ends.keys]:
        del node.__dict__[name]
    pre, on, post = ends.callbacks
    node._pre_set_parameters_callbacks[:] = pre
    node._on_set_parameters_callbacks[:] = on
    node._post_set_parameters_callbacks[:] = post
    for name in [k for k in node._parameters if k not in ends.params]:
        del node._parameters[name]
        node._descriptors.pop(name, None)
    node._parameter_overrides = {**ends.overrides, **{p.name: p for p in parameter_overrides}}
    ends.replay = {key: deque(made) for key, made in ends.made.items()}
    try:
        type(node).__init__(node, context=node.context, parameter_overrides=parameter_overrides)
        unused = [key for key, left in ends.replay.items() if left]
        if unused:
            raise NotResettable(f'{unused[0][0]} on {unused[0][1]}: not made for the next run')
    finally:
        ends.replay = None
    _clock_to_zero(node)


def forget_destroyed(node) -> None:
    """Drop the dead weak references of the node's callback groups: rclpy keeps one to each
    entity a group has had, and the timers a run makes and destroys would pile up."""
    for group in {node.default_callback_group, *(t.callback_group for t in node.timers)}:
        entities = getattr(group, 'entities', None)
        if isinstance(entities, set):
            group.entities = {ref for ref in entities if ref() is not None}


def _clock_to_zero(node) -> None:
    """The node's simulated clock back at 0, where a new node's reads before its first
    step (it is set from the steps: robot_2r.nodes.common.StepClock)."""
    from rclpy.time import Time
    clock = node.get_clock()
    try:
        if clock.ros_time_is_active:
            clock.set_ros_time_override(Time(nanoseconds=0))
    except AttributeError:   # a clock without ROS time
        pass


def rebind(bus, subscription, callback: Any) -> None:
    """A subscription kept by a re-initialisation takes ``callback`` from now on, through
    the local bus when it is one of the bus's (robot_2r.nodes.local), else from DDS."""
    if bus is not None and bus.rebind(subscription, callback):
        return
    subscription.callback = callback
