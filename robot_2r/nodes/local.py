"""Intra-process delivery between the suite's nodes of one process, as rclcpp's
intra-process communication: a message from a publisher to a subscription on the same
Context goes through one queue in this process, not through DDS.

It is on where a runner puts it on (``--mode in-process``, :func:`robot_2r.simulate`,
the pytest fixtures: :func:`robot_2r.run.in_process.build_nodes` calls :func:`enable`),
and only for the suite's nodes (:class:`~robot_2r.nodes.base.SuiteNode`), which make their
endpoints through it:

* a publisher of a volatile topic is a :class:`LocalPublisher`. ``publish(msg)`` appends
  the message, as serialised bytes, once to the bus's queue for the topic's local
  subscriptions, and writes it to DDS only while a subscription that is not on the bus is
  matched (another process's, another Context's, a node of the user's in this Context, a
  typed subscription): ``ros2 topic echo``, an outside node, another run's recorder see
  every topic as before. The matched count is read at every publish, so a subscriber that
  joins mid-run gets every message published once it has matched;
* a raw subscription of a volatile topic is local: its callback gets what the topic's
  local publishers publish, with a MessageInfo that names the publisher (its GID, as the
  graph shows it, on Jazzy too), so robot_2r.nodes.binding attributes it exactly (a
  message of the publisher a Binding's topic is bound to goes straight to the node's own
  callback, which is what the Binding's callback would do with it: one frame less);
* every endpoint is still a DDS endpoint: the graph, matching, the plant's readiness and
  discovery are as without the bus. What reaches a local subscription over DDS from a
  local publisher (written for an outside subscriber) is a copy of what the bus
  delivered and is dropped; on Jazzy, whose MessageInfo names no publisher, a DDS message
  is taken as such a copy while every publisher matched on the topic is a local one.

The bytes are what DDS delivers in the process (the recorder writes them to the bag): a
message object serialised as rmw does (``rclpy.serialization.serialize_message``), bytes
published raw as they are. (Between processes Jazzy's Fast DDS 2 pads a sample to a
multiple of 4 bytes; in one process it does not, on the bus or off it:
test/nodes/test_local.py holds the bus to what DDS delivers.)

Delivery order and stack: the queue is one FIFO for the Context, filled in publish
order, each entry delivered to the topic's local subscriptions in the order they were
made. It is emptied by the executor, as a task of its own (``create_task``), never inside
``publish``: what a callback publishes is appended and delivered after it returns, so a
lockstep step's chain of callbacks runs as a loop at one stack depth. The loop gives the
executor back after ``BUDGET`` s of wall time (timers, services, DDS messages from
outside get their turn) and posts itself again if entries are left. What a callback
raises comes out of the executor's spin, as a DDS callback's would (a timer raises it
again: rclpy 9.1's events executor crashes on a task that raises). Why one queue and
a task, not a guard condition per node (rclpy's events executor has no guard
conditions) or a timer (its wake-up goes through the executor's timer thread): the
figures are in docs/performance.md.
"""
from __future__ import annotations

import time
import weakref
from collections import deque
from collections.abc import Callable
from time import monotonic as _monotonic

__all__ = ['LocalBus', 'LocalPublisher', 'bus_of', 'enable', 'is_local_qos']

_ATTR = '_robot_2r_local_bus'  # the Context's attribute holding its bus
_PAIR = object()  # the events executor passed (msg, info) as one argument
_NOT_BOUND = object()  # equal to no GID
_NONE: dict = {}  # the binding of a subscription that has none: no topic bound


def enable(context) -> LocalBus:
    """The bus of ``context``, made on first call: the suite's nodes made on the Context
    from now on deliver to each other through it. (The bus is kept on the Context itself,
    so that a Context whose nodes were never destroyed is still collected, participant and
    all, and not kept by a registry of buses.)"""
    bus = getattr(context, _ATTR, None)
    if bus is None:
        bus = LocalBus()
        setattr(context, _ATTR, bus)
        bus._context = weakref.ref(context)
    return bus


def bus_of(context) -> LocalBus | None:
    """The bus of ``context`` if :func:`enable` made one, else None."""
    return getattr(context, _ATTR, None) if context is not None else None


def is_local_qos(qos) -> bool:
    """Whether endpoints of this QoS deliver through the bus: volatile ones. A latched
    (transient-local) topic stays on DDS, which keeps its last sample for a late reader."""
    from rclpy.qos import DurabilityPolicy
    return qos.durability == DurabilityPolicy.VOLATILE


def _own_gid(before: set[bytes], infos: Callable[[], list], node, limit: float = 0.2) -> bytes | None:
    """The GID of the endpoint ``node`` just made: the one of its name in ``infos()`` (the
    graph's endpoints on the topic) that was not in ``before``. Its own endpoint is in the
    graph at once as a rule; under load it was seen to come a moment later, so the graph is
    read again for up to ``limit`` s of wall time."""
    deadline = time.monotonic() + limit
    while True:
        made = [bytes(i.endpoint_gid) for i in infos() if bytes(i.endpoint_gid) not in before
                and i.node_name == node.get_name() and i.node_namespace == node.get_namespace()]
        if len(made) == 1 or time.monotonic() > deadline:
            return made[0] if len(made) == 1 else None
        time.sleep(0.001)


class _Local:
    """One local subscription: its callback, whether it takes a MessageInfo, its node; for
    a callback of robot_2r.nodes.binding, its topic's binding (``bound``, ``topic``) and
    the node's own callback (``direct``), which a message of the bound publisher goes to
    straight (module doc)."""

    __slots__ = ('callback', 'with_info', 'alive', 'gid', 'node', 'bound', 'topic', 'direct')

    def __init__(self, callback, with_info: bool, gid: bytes | None, node):
        self.callback, self.with_info, self.gid, self.node = callback, with_info, gid, node
        self.alive = True
        self.bound, self.topic, self.direct = getattr(callback, 'bound_to', None) or (_NONE, None, None)


def _takes_info(callback) -> bool:
    """As rclpy decides: a callback that cannot be called with one argument takes two."""
    import inspect
    try:
        inspect.signature(callback).bind(object())
        return False
    except TypeError:
        return True


class LocalBus:
    """The queue and the endpoints of one Context (module doc).

    Attributes:
        delivered: messages handed to a local subscription so far.
        copies: DDS copies of a local publisher's message dropped at a local subscription.
    """

    BUDGET = 0.005   # s of wall time a drain runs before it gives the executor back

    def __init__(self):
        self._queue: deque = deque()
        self._subs: dict[str, list[_Local]] = {}       # topic -> its local subscriptions
        self._pubs: dict[str, list[LocalPublisher]] = {}  # topic -> its local publishers
        self._gids: dict[str, set[bytes]] = {}         # topic -> GIDs of its local publishers
        self._routes: dict[int, tuple] = {}            # id(subscription) -> (topic, _Local, holder)
        self._timer = self._raiser = None
        self._failure: BaseException | None = None
        self._host = None      # the node holding the timers
        self._context = None   # weakref to the Context whose bus this is
        self._pending = False  # the timer is reset or a drain is running
        self.delivered = 0
        self.copies = 0
        self.drains = 0   # drains run (wake-ups of the executor for the queue)
        self.yields = 0   # of them, ended at BUDGET with entries left

    # --- endpoints -------------------------------------------------------------------------
    def publisher(self, node, make: Callable[[], object], topic: str, qos) -> object:
        """``make()``'s rclpy Publisher of ``node`` on ``topic``; a :class:`LocalPublisher`
        around it if its QoS is local (:func:`is_local_qos`)."""
        if not is_local_qos(qos):
            return make()
        self._host_on(node)
        topic = node.resolve_topic_name(topic)
        before = {bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic(topic)}
        pub = make()
        gid = _own_gid(before, lambda: node.get_publishers_info_by_topic(topic), node)
        local = LocalPublisher(self, node, pub, gid, self._subs.setdefault(topic, []))
        self._pubs.setdefault(topic, []).append(local)
        if gid is not None:
            self._gids.setdefault(topic, set()).add(gid)
        return local

    def subscription(self, node, make: Callable[[Callable], object], topic: str, callback, qos) -> object:
        """``make(dds_callback)``'s rclpy Subscription of ``node`` on ``topic`` (raw), local
        if its QoS is (:func:`is_local_qos`): ``callback`` then gets the topic's local
        publishers' messages from the bus, and over DDS only what is not a copy of one."""
        if not is_local_qos(qos):
            return make(callback)
        self._host_on(node)
        topic = node.resolve_topic_name(topic)
        with_info = _takes_info(callback)
        before = {bytes(i.endpoint_gid) for i in node.get_subscriptions_info_by_topic(topic)}
        holder: list = []
        sub = make(self._dds_filter(topic, callback, with_info, holder))
        holder.append(sub)
        gid = _own_gid(before, lambda: node.get_subscriptions_info_by_topic(topic), node)
        subs = self._subs.setdefault(topic, [])
        local = _Local(callback, with_info, gid, node)
        subs.append(local)
        self._routes[id(sub)] = (topic, local, holder)
        for pub in self._pubs.get(topic, ()):
            pub._targets = tuple(subs)
            pub.recount()
        return sub

    def rebind(self, sub, callback) -> bool:
        """A local subscription kept for a node's next run (robot_2r.nodes.reset) delivers to
        ``callback`` from now on, from the bus and from DDS; False if ``sub`` is not local."""
        route = self._routes.get(id(sub))
        if route is None:
            return False
        topic, local, holder = route
        with_info = _takes_info(callback)
        local.callback, local.with_info = callback, with_info
        local.bound, local.topic, local.direct = getattr(callback, 'bound_to', None) or (_NONE, None, None)
        sub.callback = self._dds_filter(topic, callback, with_info, holder)
        return True

    def clear(self) -> None:
        """Drop what is queued and a callback's error not raised yet: between two runs of
        nodes kept on the Context (robot_2r.run.warm), nothing of one reaches the next."""
        self._queue.clear()
        self._failure = None
        if self._raiser is not None:
            self._raiser.cancel()

    def _dds_filter(self, topic: str, callback, with_info: bool, holder: list):
        """The DDS callback of a local subscription: ``callback`` for what is not a copy of a
        local publisher's message (module doc)."""
        from robot_2r.nodes.binding import _WITH_INFO
        gids = self._gids.setdefault(topic, set())
        pubs = self._pubs.setdefault(topic, [])

        def on_dds(msg, info=_PAIR):
            if info is _PAIR:
                msg, info = msg
            gid = info.get('publisher_gid')
            if gid is not None:
                if gid['data'] in gids:
                    self.copies += 1
                    return None
            elif pubs and holder and holder[0].get_publisher_count() <= len(pubs):
                self.copies += 1  # Jazzy: every matched publisher is local
                return None
            return callback(msg, info) if with_info else callback(msg)
        on_dds.__signature__ = _WITH_INFO
        return on_dds

    def forget(self, node) -> None:
        """``node`` is being destroyed: its endpoints leave the bus (what is queued for
        them is not delivered), and the timer moves to another node. Once no node is left
        the Context has no bus any more."""
        for subs in self._subs.values():
            for sub in subs:
                if sub.node is node:
                    sub.alive = False
            subs[:] = [s for s in subs if s.alive]
        self._routes = {k: r for k, r in self._routes.items() if r[1].alive}
        for topic, pubs in self._pubs.items():
            gone = [p for p in pubs if p.node is node]
            pubs[:] = [p for p in pubs if p.node is not node]
            self._gids.get(topic, set()).difference_update(p.gid for p in gone)
            for p in gone:
                p.node = None
            for p in pubs:
                p._targets = tuple(self._subs.get(topic, ()))
        nodes = {s.node for subs in self._subs.values() for s in subs} | \
            {p.node for pubs in self._pubs.values() for p in pubs}
        if self._host is node:
            self._host, self._timer, self._raiser, self._pending = None, None, None, False
            if nodes:
                self._host_on(next(iter(nodes)))
                if self._queue:
                    self._wake()
        if not nodes:
            self._queue.clear()
            context = self._context() if self._context is not None else None
            if context is not None and getattr(context, _ATTR, None) is self:
                delattr(context, _ATTR)

    def local_subscriptions(self, topic: str) -> int:
        """How many local subscriptions ``topic`` has."""
        return len(self._subs.get(topic, ()))

    # --- the queue -------------------------------------------------------------------------
    def _host_on(self, node) -> None:
        """The bus's two timers, on the first node that makes a local endpoint, both
        cancelled until needed: the drain's, for a queue filled before the node is in an
        executor, and the one that raises what a callback raised in a drain."""
        if self._timer is not None:
            return
        from rclpy.clock import Clock, ClockType
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._host = node
        self._timer = node.create_timer(1e-9, self._drain_timer, clock=steady)
        self._timer.cancel()
        self._raiser = node.create_timer(1e-9, self._raise, clock=steady)
        self._raiser.cancel()

    def put(self, subs, data: bytes, info: dict) -> None:
        """Queue ``data`` for ``subs`` (a topic's local subscriptions, as they are now),
        ``info`` the MessageInfo naming its publisher. (:meth:`LocalPublisher.publish` does
        the same, written out.)"""
        gid = info.get('publisher_gid')
        self._queue.append((tuple(subs), data, info, None if gid is None else gid['data']))
        if not self._pending:
            self._wake()

    def _wake(self) -> None:
        """Have the executor drain the queue: as a task of its own (run by the executor's
        thread at its next turn), else, before the host node is in an executor, by the
        drain's timer."""
        self._pending = True
        executor = self._host.executor if self._host is not None else None
        if executor is not None:
            executor.create_task(self._drain_task)
        elif self._timer is not None:
            self._timer.reset()

    def _drain_task(self) -> None:
        """The drain as an executor task. A task must not raise (rclpy 9.1's events
        executor crashes the process on one that does): what a callback raised is raised
        again by the raiser timer, from the executor, as a callback's exception is."""
        try:
            self._drain()
        except BaseException as err:  # noqa: BLE001 - every one is raised again, by _raise
            self._failure = err
            self._raiser.reset()

    def _drain_timer(self) -> None:
        self._timer.cancel()
        self._drain_task()

    def _raise(self) -> None:
        self._raiser.cancel()
        err, self._failure = self._failure, None
        self._pending = False
        if self._queue:
            self._wake()  # the rest, should the executor be spun again
        if err is not None:
            raise err

    def _drain(self) -> None:
        """Deliver queued messages, in order, for BUDGET s of wall time at most, then give
        the executor back (the rest is drained at its next turn)."""
        self.drains += 1
        queue, clock = self._queue, time.perf_counter
        pop = queue.popleft
        deadline = clock() + self.BUDGET
        failed = True
        delivered = 0
        try:
            while queue:
                subs, data, info, gid = pop()
                for sub in subs:
                    if sub.alive:
                        delivered += 1
                        if sub.bound.get(sub.topic, _NOT_BOUND) == gid:
                            sub.direct(data)  # the binding's bound publisher: what its callback does
                        elif sub.with_info:
                            sub.callback(data, info)
                        else:
                            sub.callback(data)
                if clock() > deadline:
                    self.yields += 1
                    break
            failed = False
        finally:
            self.delivered += delivered
            if failed:
                pass  # _pending stays: _raise wakes the bus again once the error is out
            elif queue:
                self._wake()
            else:
                self._pending = False


def _subscription_count(pub) -> Callable[[], int]:
    """``pub.get_subscription_count`` without rclpy's Python layer around it (its handle's
    own method, ~0.2 us against ~1 us: a LocalPublisher reads it at every publish), or
    that method itself where the handle has none."""
    count = getattr(getattr(pub, 'handle', None), 'get_subscription_count', None)
    return count if callable(count) else pub.get_subscription_count


class LocalPublisher:
    """An rclpy Publisher whose messages go to the bus for local subscriptions and to DDS
    only while another subscription is matched (module doc). Every other attribute is the
    Publisher's.

    Attributes:
        gid: the publisher's GID, as the graph shows it (None if it could not be told).
        written: messages written to DDS; ``local``: messages queued for local subscriptions.
    """

    RECOUNT = 1.0  # s of wall time between two looks at the graph while the matched count stays

    def __init__(self, bus: LocalBus, node, pub, gid: bytes | None, subs: list):
        self._bus, self.node, self._pub, self.gid, self._subs = bus, node, pub, gid, subs
        self._targets = tuple(subs)  # the local subscriptions as they are now (the bus renews it)
        self._queue = bus._queue
        self._count = _subscription_count(pub)
        self._info = {'publisher_gid': None if gid is None else {'data': gid},
                      'source_timestamp': 0, 'received_timestamp': 0,
                      'publication_sequence_number': None, 'reception_sequence_number': None}
        self._matched = -1
        self._outside = True
        self._next_look = 0.0
        self.written = 0
        self.local = 0

    def __getattr__(self, name):
        return getattr(self._pub, name)

    @property
    def publisher(self):
        """The rclpy Publisher."""
        return self._pub

    @property
    def outside(self) -> bool:
        """Whether a subscription that is not on the bus is matched (DDS is written)."""
        return self._outside

    def publish(self, msg) -> None:
        """Queue ``msg`` for the topic's local subscriptions, and write it to DDS while a
        subscription off the bus is matched."""
        targets = self._targets
        if targets:
            data = msg if isinstance(msg, bytes) else self._serialise(msg)
            self.local += 1
            self._queue.append((targets, data, self._info, self.gid))  # LocalBus.put, written out
            bus = self._bus
            if not bus._pending:
                bus._wake()
        matched = self._count()
        if matched != self._matched or _monotonic() >= self._next_look:
            self.recount(matched)
        if self._outside:
            self.written += 1
            self._pub.publish(msg)

    def _serialise(self, msg) -> bytes:
        from rclpy.serialization import serialize_message
        if not isinstance(msg, self._pub.msg_type):
            raise TypeError(f'Expected {self._pub.msg_type}, got {type(msg)}')
        return serialize_message(msg)

    def recount(self, matched: int | None = None) -> None:
        """Look again whether a subscription off the bus is on the topic: one in the graph
        that is not a local subscription, or more matched than there are local ones."""
        if matched is None:
            matched = self._count()
        self._matched = matched
        self._next_look = time.monotonic() + self.RECOUNT
        if self.node is None:
            return
        local = {s.gid for s in self._subs}
        others = [i for i in self.node.get_subscriptions_info_by_topic(self._pub.topic_name)
                  if bytes(i.endpoint_gid) not in local]
        self._outside = bool(others) or matched > len(self._subs)
