"""Which publishers a node takes its inputs from: :class:`Binding`, one per node.

Every message on an input comes with rclpy's MessageInfo, which names the publisher that
sent it (its GID). An input topic is *bound* to one publisher for the run: the one whose
message the node first takes as a step of the run (the first message it applies, or
answers). Until then its candidates are the publishers of the suite node that publishes
that topic (``topics.PUBLISHES``: ``impedance_controller`` for ``/effort_command``) when
the ROS graph shows one, else every publisher: a node outside the suite, whatever its
name, is bound by answering the first step (in lockstep, for the plant and the recorder,
only a publisher the graph showed when the run started: :meth:`Binding.freeze`). From
then on a message from any other publisher is dropped and counted, whatever it holds (a
stranger's command stamped with the awaited step is no more applied than a malformed
one); each such publisher is logged once and counted (:attr:`Binding.count`), and so is
every publisher that joins an input mid-run, seen in the graph (every 0.5 s of wall
time), even one that sends nothing.

The callbacks see raw CDR bytes; a callback returns true when it took the message as the
run's (that binds an unbound topic).

A topic can instead be bound by another node's word (``follow``): the recorder, in
lockstep, binds the plant's inputs to the publishers the plant bound them to, which the
plant announces on ``topics.BINDINGS_TOPIC`` as it binds each (``on_bind``). While more
than one publisher could be the topic's (:meth:`Binding._contested`) and the word has not
come, the topic's messages are held (the last HELD of each publisher); then the bound
publisher's are delivered in the order they came and the others' dropped and counted. Were
each node to bind by the first answer it sees, two publishers answering the same step
(a replacement controller and a stranger) could win at the plant and at the recorder
differently, and the lockstep would wait for the recorder forever.

On Jazzy (rclpy 7.1) MessageInfo names no publisher. There a message is taken as from the
one publisher matched on its topic, read at each message from the subscription's matched
status (how many are matched now, how many have ever matched): its GID from the graph,
looked up when a publisher has matched or left since, and the rules above apply to that
GID. While no other publisher has matched since, the messages are that one's, even its
last ones taken after it left. While more than one publisher is matched on an input, or
when another has matched since and the graph shows more than one, whose a message is cannot
be told: every message there is dropped and counted, each publisher logged once as a
stranger, and ``on_ambiguous`` is called with the reason: the plant, in lockstep, then
fails the run at once, and the recorder fails the recording (on another node's input a
lockstep run stalls, and the plant fails it after ``stall_timeout``). None of a stranger's
messages is ever applied; a stranger on an input stops a run there instead of being left
out of it.
"""
from __future__ import annotations

import inspect
import time
from collections import deque
from collections.abc import Callable, Iterable

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSSubscriptionEventType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from robot_2r import topics

__all__ = ['Binding', 'message_info_names_publisher', 'publisher_role', 'role_node', 'with_message_info']

# rclpy calls a subscription callback with the message info when the callback's signature
# takes two arguments: this one is built for it.
_WITH_INFO = inspect.Signature([inspect.Parameter('msg', inspect.Parameter.POSITIONAL_ONLY),
                                inspect.Parameter('info', inspect.Parameter.POSITIONAL_ONLY)])


_PAIR = object()  # no second argument: the events executor passed (msg, info) as one


def with_message_info(callback: Callable[[object, bytes], object]) -> Callable:
    """A subscription callback that rclpy hands (message, MessageInfo), calling
    ``callback(message, publisher_gid)``; ``publisher_gid`` is the GID's bytes, as in
    ``TopicEndpointInfo.endpoint_gid``.

    rclpy's executors disagree on how they pass the pair: the SingleThreadedExecutor as two
    arguments, the EventsExecutor of rclpy 9.1.2 as one tuple (a plain two-argument
    function then fails inside it: ``SystemError: null argument to internal routine``).
    This callback takes either; rclpy sees the two-argument signature it asks for. On
    Jazzy, whose MessageInfo has no publisher GID, ``publisher_gid`` is None."""
    def deliver(msg, info=_PAIR):
        if info is _PAIR:
            msg, info = msg
        gid = info.get('publisher_gid')  # None on Jazzy: rclpy 7.1 does not give it
        return callback(msg, None if gid is None else gid['data'])
    deliver.__signature__ = _WITH_INFO
    return deliver


def _matched_status(subscription):
    """The matched-status handle of an rclpy ``subscription`` (rcl's subscription-matched
    event): ``take_event()`` returns how many publishers are matched now
    (``current_count``) and have ever been (``total_count``), read at once. It is in no
    executor's wait set (Jazzy's events executor keeps the events of an event handler it
    waits on after the node is removed, and crashed on them when a run's nodes were
    destroyed one after the other), and it is destroyed just before the subscription: it
    holds the subscription, and with it the node and the Context's participant, alive."""
    handle = getattr(subscription, '_robot_2r_matched', None)
    if handle is not None:   # a node re-initialised for its next run (robot_2r.nodes.reset)
        return handle
    with subscription.handle:
        handle = _rclpy.EventHandle(subscription.handle, QoSSubscriptionEventType.RCL_SUBSCRIPTION_MATCHED)
    subscription._robot_2r_matched = handle
    destroy = subscription.destroy

    def destroy_with_status() -> None:
        handle.destroy_when_not_in_use()
        destroy()
    subscription.destroy = destroy_with_status  # what Node.destroy_subscription calls
    return handle


def message_info_names_publisher() -> bool:
    """Whether this rclpy's MessageInfo names the message's publisher (its GID): Kilted's
    does, Jazzy's (rclpy 7.1) does not, and a node there attributes a message by what is
    matched (module doc)."""
    if not _NAMES_PUBLISHER:   # asked for every input a node makes: the wheels' metadata read once
        from robot_2r.environment import ros_distro
        _NAMES_PUBLISHER.append(ros_distro() != 'jazzy')
    return _NAMES_PUBLISHER[0]


_NAMES_PUBLISHER: list[bool] = []


def publisher_role(topic: str) -> str | None:
    """The suite node that publishes ``topic`` (``topics.PUBLISHES``; the plant's word on
    its bindings, ``topics.BINDINGS_TOPIC``, the plant's too), or None."""
    if topic == topics.BINDINGS_TOPIC:
        return 'plant'
    for node, published in topics.PUBLISHES.items():
        if topic in published:
            return node
    return None


def role_node(topic: str, namespace: str = '/') -> str | None:
    """The fully qualified name, in ``namespace``, of the suite node that publishes
    ``topic`` (:func:`publisher_role`), or None."""
    role = publisher_role(topic)
    return None if role is None else f'{namespace.rstrip("/")}/{role}'


class Binding:
    """The publisher each input topic of ``node`` is bound to for the run (module doc).

    ``subscribe`` makes a raw subscription whose callback sees only the messages of the
    topic's publisher; ``count`` is how many other publishers showed up on the inputs (by a
    message, or in the graph after the node's first step), each logged once;
    ``rejections`` (a :class:`~robot_2r.nodes.common.Rejections`) counts their messages."""

    PERIOD = 0.5        # s of wall time between looks at the graph for new publishers
    RELOOK = 0.005      # s of wall time before an unbound topic's graph is looked at again
    HELD = 256          # messages of each publisher held on a topic that awaits a word

    def __init__(self, node: Node, rejections, on_ambiguous: Callable[[str], None] | None = None, *,
                 on_bind: Callable[[str, bytes], None] | None = None, follow: Iterable[str] = ()):
        """``on_bind(topic, gid)``: told each binding as it is made; ``follow``: topics bound
        only by :meth:`follow` (another node's word), their messages held until then."""
        self._node = node
        self._rejections = rejections
        self._on_ambiguous = on_ambiguous
        self._on_bind = on_bind
        self._follow = frozenset(follow)
        self._held: dict[str, dict[bytes, deque]] = {}   # followed topic -> publisher -> its data
        self._callbacks: dict[str, Callable] = {}
        self._own = node.get_fully_qualified_name()
        self.bound: dict[str, bytes] = {}        # topic -> the GID it is bound to
        self._role: dict[str, set[bytes]] = {}   # unbound topic -> GIDs of its suite node
        self._frozen: dict[str, set[bytes]] = {}  # unbound topic -> its only candidates (freeze)
        self._subscriptions: dict[str, object] = {}
        self._looked: dict[str, float] = {}
        self._known: dict[str, set[bytes]] = {}  # topic -> every GID seen on it
        self._strays: set[bytes] = set()
        # Jazzy: topic -> (GID of its one matched publisher, publishers ever matched then)
        self._sole: dict[str, tuple[bytes, int]] = {}
        self._ambiguous: dict[str, tuple[tuple[int, int], float]] = {}  # Jazzy: topic -> (status, when) last looked
        self._timer = None

    @property
    def count(self) -> int:
        return len(self._strays)

    def subscribe(self, msg_type, topic: str, callback: Callable[[bytes], bool | None], qos):
        """A raw subscription of ``node`` on ``topic``: ``callback(data)`` for the messages
        of the topic's publisher only; its true return binds the topic to that publisher."""
        self._known.setdefault(topic, set())
        self._callbacks[topic] = callback
        bound = self.bound
        followed = topic in self._follow

        def on_message(data, info=_PAIR) -> None:  # with_message_info's, in one frame: the hot path
            if info is _PAIR:
                data, info = data
            gid = info.get('publisher_gid')
            if gid is not None:
                gid = gid['data']
            else:  # Jazzy: the topic's one matched publisher, if none other has matched since
                status = matches.take_event()
                matched, total = status.current_count, status.total_count
                sole = self._sole.get(topic)
                if matched <= 1 and sole is not None and sole[1] == total:
                    gid = sole[0]
                elif (gid := self._sole_publisher(topic, matched, total)) is None:
                    return
            own = bound.get(topic)
            if gid == own:
                callback(data)
            elif own is None:
                if followed and self._contested(topic):
                    held = self._held.setdefault(topic, {})
                    (held.get(gid) or held.setdefault(gid, deque(maxlen=self.HELD))).append(data)
                elif self._admits_unbound(topic, gid) and callback(data):
                    self._bind(topic, gid)
            else:
                self._stray(topic, gid, 'not the publisher this input is bound to for the run')
        on_message.__signature__ = _WITH_INFO
        # For robot_2r.nodes.local: a message of the publisher the topic is bound to may go
        # straight to ``callback`` (what on_message does with it), one frame less a delivery.
        on_message.bound_to = (bound, topic, callback)
        sub = self._node.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self._subscriptions[topic] = sub
        matches = None if message_info_names_publisher() else _matched_status(sub)
        return sub

    def _sole_publisher(self, topic: str, matched: int, total: int) -> bytes | None:
        """Jazzy, where a message names no publisher: the GID of the one publisher matched on
        ``topic`` (kept for the next messages, until another matches), or None when whose
        the message is cannot be told: it is then dropped and counted. The graph is looked
        at once for each matched status (and again after RELOOK s while it does not show
        the one matched), so that a stranger's flood costs a count a message, as on Kilted.
        ``matched``, ``total``: the topic's subscription's publishers matched now and ever."""
        now = time.monotonic()
        seen = self._ambiguous.get(topic)
        if seen is None or seen[0] != (matched, total) or (matched == 1 and now - seen[1] >= self.RELOOK):
            self._ambiguous[topic] = ((matched, total), now)
            graph = self._graph(topic)
            gid = self._matched_one(topic, graph) if matched == 1 else None
            if gid is not None:
                self._sole[topic] = (gid, total)
                self._ambiguous.pop(topic, None)
                return gid
            if matched > 1 or (matched == 1 and topic in self._sole and len(graph) > 1):
                self._cannot_tell(topic, matched, graph)
        self._rejections.reject(topic, f'{matched} publishers matched, {total} ever, and, on this rclpy (Jazzy), a '
                                       'message does not name its publisher: whose it is cannot be told')
        return None

    def _matched_one(self, topic: str, graph: dict[bytes, str]) -> bytes | None:
        """Jazzy, one publisher matched on ``topic`` now: which one in ``graph`` it is. The
        only one the graph shows; before any message of the topic was attributed, also the
        suite node's among others (those are not matched, so never deliver). Once one was,
        another has matched since (:meth:`_sole_publisher`): the graph may still show one
        that has left, so it must show just one. None when the graph cannot say."""
        if len(graph) == 1:
            return next(iter(graph))
        if topic in self._sole:
            return None
        role = self._of_role(topic, graph)
        return next(iter(role)) if len(role) == 1 else None

    def _cannot_tell(self, topic: str, matched: int, graph: dict[bytes, str]) -> None:
        """Jazzy, more than one publisher matched on ``topic``, or one that the graph cannot
        name since another matched: each one not bound is logged once as a stranger, and
        ``on_ambiguous`` told why."""
        for other in graph:
            if other != self.bound.get(topic):
                self._note(topic, other, 'sends to this input; on Jazzy its messages cannot be told from the '
                                         "run's, so every message there is dropped")
        if self._on_ambiguous is not None:
            names = ', '.join(sorted(set(graph.values())))
            what = f'{matched} publishers matched on {topic} ({names})' if matched > 1 else \
                f'another publisher matched on {topic} since its messages were last told apart ({names})'
            self._on_ambiguous(f'{what} and, on this rclpy (Jazzy), a message does not name its publisher: '
                               'whose it is cannot be told; Kilted tells them apart')

    def _graph(self, topic: str) -> dict[bytes, str]:
        """The graph's publishers on ``topic`` (GID -> node name), the node's own left out."""
        found = {}
        for info in self._node.get_publishers_info_by_topic(topic):
            name = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
            if info.node_name == '_NODE_NAME_UNKNOWN_':  # its participant's node list not in yet
                name = 'not known yet'
            if name != self._own:
                found[bytes(info.endpoint_gid)] = name
        return found

    def from_suite_node(self, topic: str) -> bool:
        """Whether, before ``topic`` is bound, it admits only the publisher of its suite
        node (the graph shows one): a callback may then take a message that is not a step
        (free-running, a first answer after t_0) as the run's."""
        return bool(self._role.get(topic))

    def _of_role(self, topic: str, graph: dict[bytes, str]) -> set[bytes]:
        """The GIDs in ``graph`` of the suite node that publishes ``topic`` (in this node's
        namespace)."""
        name = role_node(topic, self._node.get_namespace())
        return set() if name is None else {gid for gid, node in graph.items() if node == name}

    def freeze(self) -> None:
        """From now on an unbound topic's candidates are only the publishers the graph
        shows now (the suite node's if there, else all): the plant calls this when it
        starts a lockstep run, having seen every input's writer matched, and the recorder
        at the run's first /clock, so a publisher that appears after the start can never
        be bound. A topic whose matched writers the graph does not show yet is left open
        (its first answer binds it); a later call freezes only the topics left open."""
        for topic, sub in self._subscriptions.items():
            if topic not in self.bound and topic not in self._frozen:   # a later call: the ones left open
                graph = self._graph(topic)
                if len(graph) < sub.get_publisher_count():
                    continue  # the graph has not caught up with what matched: left open
                self._frozen[topic] = self._of_role(topic, graph) or set(graph)

    def _admits_unbound(self, topic: str, gid: bytes) -> bool:
        """Before the topic is bound: a publisher of its suite node if the graph shows one
        (looked up again every RELOOK s while it shows none), else any publisher."""
        frozen = self._frozen.get(topic)
        if frozen is not None:
            if gid in frozen:
                return True
            self._stray(topic, gid, 'not a publisher of this input when the run started')
            return False
        role = self._role.get(topic)
        now = time.monotonic()
        if not role and now - self._looked.get(topic, -1.0) >= self.RELOOK:
            self._looked[topic] = now
            role = self._role[topic] = self._of_role(topic, self._graph(topic))
        if not role or gid in role:
            return True
        self._stray(topic, gid, f'not from {publisher_role(topic)}, which publishes this input')
        return False

    def _contested(self, topic: str) -> bool:
        """Whether more than one publisher could be the run's on ``topic`` (unbound): more
        than one of its suite node's in the graph, or, with none, more than one publisher
        matched or in the graph. A followed topic's message is held for the word only
        then; from a sole candidate it binds as any input's does (the bag's order at t_0
        stays that of arrival, the same in every mode)."""
        graph = self._graph(topic)
        role = self._of_role(topic, graph)
        if role:
            return len(role) > 1
        return max(len(graph), self._subscriptions[topic].get_publisher_count()) > 1

    def follow(self, topic: str, gid: bytes) -> None:
        """Bind ``topic`` (one of ``follow``) to publisher ``gid``, as another node's word
        says: its held messages are delivered now, in the order they came, the other
        publishers' dropped and counted. A word for a topic bound already, to the same
        publisher, changes nothing; to another, it is refused (logged)."""
        if topic not in self._follow:
            return
        own = self.bound.get(topic)
        if own is not None:
            if own != gid:
                self._node.get_logger().error(f'{topic}: bound to publisher {own.hex()[:32]}, a word for '
                                              f'{gid.hex()[:32]} refused')
            return
        self._bind(topic, gid)
        held = self._held.pop(topic, {})
        callback = self._callbacks[topic]
        for data in held.pop(gid, ()):
            callback(data)
        for other, messages in held.items():
            for _ in messages:
                self._stray(topic, other, 'not the publisher the plant bound this input to')

    def _bind(self, topic: str, gid: bytes) -> None:
        self.bound[topic] = gid
        self._strays.discard(gid)  # seen in the graph before it sent its first step
        self._known[topic].add(gid)
        if self._timer is None:  # from the first step on, publishers that join are counted
            for t in self._known:
                self._known[t].update(self._graph(t))
            self._timer = self._node.create_timer(self.PERIOD, self.look,
                                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self._on_bind is not None:
            self._on_bind(topic, gid)

    def _stray(self, topic: str, gid: bytes, reason: str) -> None:
        self._rejections.reject(topic, f'from publisher {gid.hex()[:32]}: {reason}')
        self._note(topic, gid, 'sends to this input; its messages are dropped')

    def _note(self, topic: str, gid: bytes, what: str, name: str | None = None) -> None:
        self._known.setdefault(topic, set()).add(gid)
        if gid in self._strays or gid == self.bound.get(topic):
            return
        self._strays.add(gid)
        name = name or self._graph(topic).get(gid, 'not in the graph yet')
        self._node.get_logger().warning(f'a stranger on {topic} (publisher {gid.hex()[:32]}, node {name}) {what}')

    def look(self) -> None:
        """Count each publisher that has joined an input since the node's first step."""
        for topic, known in self._known.items():
            for gid, name in self._graph(topic).items():
                if gid not in known:
                    self._note(topic, gid, 'joined mid-run; messages not from the bound publisher are dropped', name)
