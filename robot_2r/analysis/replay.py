"""robot-2r-replay: republish a recorded bag on its topics in simulated time, and check a fresh
impedance_controller against the commands a bag recorded.

    robot-2r-replay bags/free                          # real time, /clock from the bag
    robot-2r-replay bags/wall --rate 4 --loop          # 4x real time, over and over (Ctrl-C)
    robot-2r-replay bags/wall --max-speed --topics /joint_states /target_pose
    robot-2r-replay bags/free --wait-for-subscribers 1 --topics /joint_states
    robot-2r-replay bags/wall --check-controller       # controller-in-the-loop regression

Replay (a stand-in for ``ros2 bag play``, which is not available here): every message is
published as the raw CDR bytes the bag holds, in the bag's order, paced by the wall clock so
that a message with bag timestamp t leaves ``(t - t_first) / rate`` seconds after the first
(``--rate 0`` or ``--max-speed``: as fast as the subscribers take them; a replay that falls
behind never skips). ``/clock`` is republished from the bag, or synthesised from the bag
timestamps (one Clock before the first message of each new timestamp) when the bag has none;
``--no-clock`` leaves it out. QoS is the suite's: reliable, keep-all, volatile, and
``/contact/markers`` latched (transient local). With ``--loop`` the bag starts over (and
``/clock`` jumps back, as with ``ros2 bag play --loop``). The replay runs on ROS_DOMAIN_ID
(default 0) with discovery kept on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE says
otherwise, exactly as ``robot_2r.domain.ros_environment`` sets it up.

``--wait-for-subscribers N`` holds the first message until every replayed topic (except a
``/clock`` that was not asked for with ``--topics``) has N matched subscriptions; narrow the
topics with ``--topics`` to wait for a tool that listens to only some of them.

Controller check (``--check-controller``, alias ``--lockstep-controller``;
:func:`check_controller`): a fresh ``impedance_controller`` node, with the parameters stored
in the bag (``custom_data`` key ``topics.BAG_CONFIG_KEY``, layered on the defaults as
``robot_2r.analysis.bag`` reads them), on a ROS domain of its own, is fed the recorded
``/joint_states``, ``/target_pose`` and ``/target_twist`` in lockstep (no ``/clock``: the
controller's clock follows the stamp of the state it handles): the three messages of step
k, then a bounded spin until the controller has answered stamp k on ``/effort_command``
(and its diagnostics), then step k+1. Every answer is compared with the
recorded message of the same stamp, field by field, floats bit for bit (identical CDR bytes
count as equal without decoding). Exact equality is the expectation: same inputs, same
parameters, same code, same machine.

Exit codes: 0 done (replay finished, every reliable subscriber acknowledged every message,
or stopped with Ctrl-C; the check found every answer identical); 1 the replay failed (a
subscriber stalled, or had not acknowledged everything 30 s after the last message) or the
check found a difference, a missing or an extra answer (or was interrupted); 2 bad
arguments or a path that is not a readable bag (one line on stderr).

Library: :func:`open_bag` (a :class:`RecordedBag`: topics, types, counts, configuration,
raw messages), :class:`BagReplayer` (the node; :meth:`BagReplayer.play` spins the
executor it is given) and :func:`replay_into` (a replay into an executor and context of
yours, e.g. with test subscribers in it), :func:`check_controller` (a
:class:`ControllerCheck`), :func:`compare_messages` (bitwise field comparison of two
serialised messages) and :func:`spin_for` (a spin bounded by wall time).

This is the one module of ``robot_2r.analysis`` that imports rclpy.
"""
from __future__ import annotations

import argparse
import array
import json
import math
import os
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.analysis.bag import bag_folder, config_from_custom, custom_data, first_error_line
from robot_2r.errors import Robot2RError
from robot_2r.testing import make_executor
from robot_2r.topics import DATA_QOS, LATCHED_QOS
from robot_2r.msgtypes import message_class as _msg_class, typestore
from robot_2r.nodes.bag_recorder import stamp_from_cdr

try:
    from rclpy._rclpy_pybind11 import RCLError as _PublishError
except ImportError:  # pragma: no cover - another rclpy layout
    _PublishError = RuntimeError

PROG = 'robot-2r-replay'
NS = 1_000_000_000
STALL_TIMEOUT = 10.0      # s a publisher may stay unable to send before the replay fails
# s to wait at the end for every reliable reader's acknowledgement. Generous: a reader that
# missed samples gets them again only after the writer's next heartbeat (about 3 s apart in
# Fast DDS), and on a loaded machine that can take a few rounds.
FLUSH_TIMEOUT = 30.0
_MAX_WAIT_CHUNK = 0.05    # s; longest single spin while pacing, so Ctrl-C is seen promptly


# -- the bag ---------------------------------------------------------------------------------

@dataclass
class RecordedBag:
    """A rosbag2 bag opened for replay: what it holds, and its messages as raw CDR bytes."""

    path: Path                       # as given (folder or .mcap)
    folder: Path                     # what the reader opens
    msgtypes: dict[str, str]         # topic -> message type, in the bag's connection order
    counts: dict[str, int]           # topic -> messages
    custom: dict[str, str]           # metadata custom_data
    start_ns: int
    end_ns: int

    @property
    def duration(self) -> float:
        """Seconds between the first and the last bag timestamp."""
        return (self.end_ns - self.start_ns) / NS

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def config(self) -> tuple[dict[str, dict[str, Any]], str]:
        """The run's resolved configuration and where it came from ('bag' or 'defaults')."""
        return config_from_custom(self.custom)

    def messages(self, wanted: Sequence[str] | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, bag timestamp ns, raw CDR) in the bag's order, read as they are needed."""
        from rosbags.highlevel import AnyReader
        try:
            with AnyReader([self.folder], default_typestore=typestore()) as reader:
                conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
                if not conns:
                    return
                for conn, ts, raw in reader.messages(connections=conns):
                    yield conn.topic, ts, bytes(raw)
        except Robot2RError:
            raise
        except Exception as err:  # noqa: BLE001 - a damaged file surfaces as anything
            raise Robot2RError(f'{self.path}: cannot read bag: {type(err).__name__}: '
                               f'{first_error_line(err)}') from err


def open_bag(path: str | Path) -> RecordedBag:
    """Open the bag at ``path`` (a rosbag2 folder or its .mcap file) for replay.

    Raises Robot2RError (one line, naming the path) if it is missing, not a bag or unreadable.
    """
    from rosbags.highlevel import AnyReader
    path = Path(path)
    folder = bag_folder(path)
    try:
        with AnyReader([folder], default_typestore=typestore()) as reader:
            msgtypes: dict[str, str] = {}
            counts: dict[str, int] = {}
            for conn in reader.connections:
                msgtypes.setdefault(conn.topic, conn.msgtype)
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
            custom = custom_data(reader, folder)
            start, end = reader.start_time, reader.end_time
    except Exception as err:  # noqa: BLE001 - AnyReaderError, ReaderError, OSError, ...
        raise Robot2RError(f'{path}: cannot read bag: {first_error_line(err)}') from err
    if not counts or not sum(counts.values()):
        raise Robot2RError(f'{path}: the bag holds no messages')
    return RecordedBag(path=path, folder=folder, msgtypes=msgtypes, counts=counts,
                       custom=custom, start_ns=int(start), end_ns=int(end))


def _as_bag(bag: RecordedBag | str | Path) -> RecordedBag:
    return bag if isinstance(bag, RecordedBag) else open_bag(bag)


def spin_for(executor, predicate: Callable[[], bool], timeout_sec: float) -> bool:
    """Spin until ``predicate()`` holds or ``timeout_sec`` of wall time passed; return
    whether it held. Bounded by time, not by a count of spins: a spin can return at once
    without delivering anything (a sample the middleware is still re-sending)."""
    deadline = time.monotonic() + timeout_sec
    while not predicate():
        if time.monotonic() > deadline:
            return predicate()
        executor.spin_once(timeout_sec=0.01)
    return True


# -- replay ----------------------------------------------------------------------------------

@dataclass
class ReplaySummary:
    """What a replay sent."""

    bag: Path
    counts: dict[str, int]            # topic -> messages published (all loops)
    clock_synthesized: bool           # /clock made from bag timestamps (the bag had none)
    wall_time: float                  # s from the first message to the last
    sim_time: float                   # s of bag time covered (all loops)
    loops: int                        # complete passes over the bag
    rate: float                       # asked for; 0 = as fast as possible
    interrupted: bool = False
    domain_id: int | None = None
    acked: bool | None = None         # every matched reader acknowledged every message

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def lines(self) -> list[str]:
        width = max([len(t) for t in self.counts] + [5])
        out = [f'{"topic":<{width}}  messages']
        out += [f'{t:<{width}}  {n:8d}' + ('  (synthesised)' if t == topics.CLOCK
                                             and self.clock_synthesized else '')
                for t, n in self.counts.items()]
        speed = (f', {self.sim_time / self.wall_time:.2f}x real time'
                 if self.wall_time > 0 else '')
        out.append(f'{"total":<{width}}  {self.total:8d}')
        out.append(f'simulated {self.sim_time:.3f} s in {self.wall_time:.3f} s wall{speed}, '
                   f'rate {"max speed" if self.rate == 0 else f"{self.rate:g}"}'
                   + (f', {self.loops} loops' if self.loops > 1 else '')
                   + (', stopped by Ctrl-C' if self.interrupted else ''))
        return out

    def as_dict(self) -> dict[str, Any]:
        return {'bag': str(self.bag), 'counts': self.counts, 'total': self.total,
                'clock_synthesized': self.clock_synthesized, 'wall_time': self.wall_time,
                'sim_time': self.sim_time, 'loops': self.loops, 'rate': self.rate,
                'interrupted': self.interrupted, 'domain_id': self.domain_id,
                'acked': self.acked}


class BagReplayer(Node):
    """A node that republishes a bag's messages, raw, on their topics.

    ``topic_names`` picks topics (default: every topic of the bag whose message type this
    Python can import); ``/clock`` is added unless ``clock=False`` (from the bag, else
    synthesised from its timestamps). Call :meth:`play` with the executor the node spins in;
    it spins that executor while it paces and between steps, so that subscribers in the
    same executor keep up.
    """

    NODE_NAME = 'bag_replayer'

    def __init__(self, bag: RecordedBag | str | Path, *, context=None,
                 topic_names: Sequence[str] | None = None, clock: bool = True,
                 node_name: str = NODE_NAME):
        self.bag = _as_bag(bag)
        wanted = list(dict.fromkeys(topic_names)) if topic_names else None
        if wanted:
            unknown = [t for t in wanted if t not in self.bag.msgtypes]
            if unknown:
                raise Robot2RError(f'--topics: {unknown[0]} is not in {self.bag.path} '
                                   f'(it holds {", ".join(self.bag.msgtypes)})')
        self.skipped: dict[str, str] = {}       # topic -> why it is not replayed
        classes: dict[str, type] = {}
        if clock:   # first, so that the summary lists it first
            classes[topics.CLOCK] = Clock
        for topic in (wanted or list(self.bag.msgtypes)):
            if topic == topics.CLOCK:
                continue
            try:
                classes[topic] = _msg_class(self.bag.msgtypes[topic])
            except (ImportError, AttributeError, ValueError):
                if wanted:
                    raise Robot2RError(f'{topic}: message type {self.bag.msgtypes[topic]} '
                                       'is not available to this Python') from None
                self.skipped[topic] = f'type {self.bag.msgtypes[topic]} not available'
        if not classes:
            raise Robot2RError(f'{self.bag.path}: nothing to replay')
        self.synthesize_clock = clock and topics.CLOCK not in self.bag.msgtypes
        self.replayed = list(classes)
        # Wait for readers of what was asked for; of /clock only when asked for by name.
        self.wait_topics = [t for t in self.replayed
                            if t != topics.CLOCK or (wanted and topics.CLOCK in wanted)] \
            or list(self.replayed)
        super().__init__(node_name, context=context)
        self.publishers_by_topic = {
            t: self.create_publisher(cls, t, LATCHED_QOS if t in topics.LATCHED_TOPICS else DATA_QOS)
            for t, cls in classes.items()}
        self.counts = {t: 0 for t in self.replayed}
        self._clock_msg = Clock()

    # -- matching ------------------------------------------------------------------------
    def subscription_counts(self) -> dict[str, int]:
        return {t: p.get_subscription_count() for t, p in self.publishers_by_topic.items()}

    def wait_for_subscribers(self, executor, n: int = 1, *,
                             topic_names: Sequence[str] | None = None,
                             timeout_sec: float | None = None,
                             stop: Callable[[], bool] | None = None) -> bool:
        """Spin until each topic (default :attr:`wait_topics`) has ``n`` matched subscriptions;
        False on timeout or stop."""
        names = list(topic_names or self.wait_topics)
        deadline = None if timeout_sec is None else time.monotonic() + timeout_sec
        while True:
            counts = self.subscription_counts()
            if all(counts[t] >= n for t in names):
                return True
            if (stop is not None and stop()) or (deadline is not None and time.monotonic() > deadline):
                return False
            executor.spin_once(timeout_sec=0.02)

    # -- publishing ----------------------------------------------------------------------
    def _publish(self, executor, topic: str, data, stop: Callable[[], bool] | None) -> bool:
        """Publish, waiting (spinning) while the middleware cannot take more; False if
        stopped meanwhile."""
        pub = self.publishers_by_topic[topic]
        deadline = None
        while True:
            try:
                pub.publish(data)
                self.counts[topic] += 1
                return True
            except _PublishError:
                # Keep-all and reliable: the writer blocked for its max_blocking_time because
                # readers hold every sample; let in-process readers take some and retry.
                now = time.monotonic()
                deadline = deadline or now + STALL_TIMEOUT
                if now > deadline:
                    raise Robot2RError(f'{topic}: the subscribers took no message for '
                                       f'{STALL_TIMEOUT:g} s') from None
                if (stop is not None and stop()) or not self.context.ok():
                    return False
                executor.spin_once(timeout_sec=0.01)

    def _wait_until(self, executor, target: float, stop: Callable[[], bool] | None) -> bool:
        while True:
            left = target - time.monotonic()
            if left <= 0:
                return True
            if stop is not None and stop():
                return False
            executor.spin_once(timeout_sec=min(left, _MAX_WAIT_CHUNK))

    def play(self, executor=None, *, rate: float = 1.0, loop: bool = False,
             stop: Callable[[], bool] | None = None, spins_per_step: int | None = None,
             flush_timeout: float = FLUSH_TIMEOUT) -> ReplaySummary:
        """Publish the bag once (``loop``: until ``stop()``), paced at ``rate`` x real time
        (0: as fast as possible); at the end spin up to ``flush_timeout`` s until every
        reader acknowledged every message.

        Subscribers in this process must take their messages as they come: Fast DDS holds
        at most 5000 unread samples per keep-all reader, and a sample a full reader in the
        same process refuses is lost, not re-sent. Between two bag timestamps the executor
        is therefore spun without waiting, once per message just delivered to a matched
        subscription, plus one (``spins_per_step=None``, the default; both the events
        executor and the SingleThreadedExecutor run one callback per spin), or exactly
        ``spins_per_step`` times. Give 0 when nothing in this process subscribes (the
        command line does): an idle spin costs about 0.1 ms. Subscribers in other
        processes are paced by the middleware's reliable protocol.
        """
        if not (rate >= 0 and math.isfinite(rate)):
            raise Robot2RError(f'--rate: expected a finite number >= 0, got {rate}')
        own_executor = executor is None
        if own_executor:
            executor = make_executor(self.context)
            executor.add_node(self)
        stopped = (lambda: False) if stop is None else stop
        readers = self.subscription_counts()
        state = {'pending': 0, 'steps': 0}

        def publish(topic: str, data) -> bool:
            if not self._publish(executor, topic, data, stopped):
                return False
            state['pending'] += readers[topic]
            return True

        def between_steps() -> None:
            spins = state['pending'] + 1 if spins_per_step is None else spins_per_step
            for _ in range(spins):
                executor.spin_once(timeout_sec=0)
            state['pending'] = 0
            state['steps'] += 1
            if spins_per_step is None and state['steps'] % 256 == 0:
                readers.update(self.subscription_counts())

        wall0 = None
        sim_total = 0
        loops = 0
        interrupted = False
        wanted = [t for t in self.replayed if not (t == topics.CLOCK and self.synthesize_clock)]
        try:
            while not interrupted:
                first_ts = last_ts = None
                loop_wall0 = None
                for topic, ts, raw in self.bag.messages(wanted):
                    if stopped():
                        interrupted = True
                        break
                    if first_ts is None:
                        first_ts = ts
                        loop_wall0 = time.monotonic()
                        wall0 = wall0 or loop_wall0
                    if ts != last_ts and last_ts is not None:
                        between_steps()
                    if rate > 0 and not self._wait_until(
                            executor, loop_wall0 + (ts - first_ts) / NS / rate, stopped):
                        interrupted = True
                        break
                    if ts != last_ts and self.synthesize_clock:
                        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(ts, NS)
                        if not publish(topics.CLOCK, self._clock_msg):
                            interrupted = True
                            break
                    last_ts = ts
                    if not publish(topic, raw):
                        interrupted = True
                        break
                if first_ts is not None:
                    sim_total += last_ts - first_ts
                    between_steps()
                if not interrupted and first_ts is not None:
                    loops += 1
                if not loop or first_ts is None:
                    break
            wall = time.monotonic() - wall0 if wall0 is not None else 0.0
            acked = None if interrupted else self.flush(executor, flush_timeout, stop)
        finally:
            if own_executor:
                executor.remove_node(self)
                executor.shutdown(timeout_sec=1.0)
        return ReplaySummary(bag=self.bag.path, counts=dict(self.counts),
                             clock_synthesized=self.synthesize_clock, wall_time=wall,
                             sim_time=sim_total / NS, loops=loops, rate=rate,
                             interrupted=interrupted, acked=acked)

    def flush(self, executor, timeout: float = FLUSH_TIMEOUT, stop: Callable[[], bool] | None = None) -> bool:
        """Spin until every matched reader acknowledged every message (or ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        zero = Duration(seconds=0)
        while True:
            if all(p.wait_for_all_acked(zero) for p in self.publishers_by_topic.values()):
                return True
            if time.monotonic() > deadline or (stop is not None and stop()):
                return False
            executor.spin_once(timeout_sec=0.01)


def replay_into(bag: RecordedBag | str | Path, executor, context, *, rate: float = 1.0,
                topic_names: Sequence[str] | None = None, clock: bool = True, loop: bool = False,
                wait_for_subscribers: int = 0, wait_timeout: float | None = None,
                stop: Callable[[], bool] | None = None,
                spins_per_step: int | None = None) -> ReplaySummary:
    """Replay ``bag`` on ``context`` through a :class:`BagReplayer` added to ``executor``
    (which may hold the subscribers too), and remove it again. See :meth:`BagReplayer.play`."""
    replayer = BagReplayer(bag, context=context, topic_names=topic_names, clock=clock)
    executor.add_node(replayer)
    try:
        if wait_for_subscribers > 0 and not replayer.wait_for_subscribers(
                executor, wait_for_subscribers, timeout_sec=wait_timeout, stop=stop):
            if stop is not None and stop():
                return ReplaySummary(bag=replayer.bag.path, counts=dict(replayer.counts),
                                     clock_synthesized=replayer.synthesize_clock, wall_time=0.0,
                                     sim_time=0.0, loops=0, rate=rate, interrupted=True)
            raise Robot2RError(f'--wait-for-subscribers: fewer than {wait_for_subscribers} '
                               f'matched subscriptions after {wait_timeout:g} s '
                               f'({json.dumps(replayer.subscription_counts())})')
        return replayer.play(executor, rate=rate, loop=loop, stop=stop,
                             spins_per_step=spins_per_step)
    finally:
        executor.remove_node(replayer)
        replayer.destroy_node()


# -- controller-in-the-loop check ------------------------------------------------------------

_INPUTS = (topics.JOINT_STATES, topics.TARGET_POSE, topics.TARGET_TWIST)
_OUTPUTS = (topics.EFFORT_COMMAND,) + topics.STEP_TOPICS_DIAGNOSTICS


@dataclass(frozen=True)
class Mismatch:
    """The first field in which a replayed answer differs from the recorded one."""

    topic: str
    step: int                 # index on the /joint_states grid
    stamp_ns: int
    field: str                # e.g. 'effort[0]', 'header.stamp.sec', '(missing)'
    recorded: Any
    replayed: Any
    fields_differing: int = 1

    def describe(self) -> str:
        t = f't = {self.stamp_ns / NS:.6f} s'
        if self.field in ('(missing)', '(extra)'):
            what = ('no answer from the controller' if self.field == '(missing)'
                    else 'an answer the bag does not hold')
            return f'{self.topic} step {self.step} ({t}): {what}'
        more = f' (+{self.fields_differing - 1} more fields)' if self.fields_differing > 1 else ''
        return (f'{self.topic} step {self.step} ({t}) {self.field}: recorded {_show(self.recorded)}, '
                f'replayed {_show(self.replayed)}{more}')


def _show(value: Any) -> str:
    if isinstance(value, float):
        return f'{value!r} ({struct.pack(">d", value).hex()})'
    return repr(value)


@dataclass
class ControllerCheck:
    """The outcome of :func:`check_controller`."""

    bag: Path
    steps: int                                   # steps fed to the controller
    compared: dict[str, int]                     # topic -> recorded messages compared
    differ: dict[str, int]                       # topic -> answers differing from the record
    missing: dict[str, int]                      # topic -> recorded messages never answered
    extra: dict[str, int]                        # topic -> answers the bag does not hold
    first_mismatch: Mismatch | None
    config_source: str                           # 'bag' or 'defaults'
    rejected: dict[str, int] = field(default_factory=dict)   # the controller's drops
    wall_time: float = 0.0
    failure: str | None = None                   # why the check could not finish

    @property
    def mismatches(self) -> int:
        """Recorded messages not reproduced exactly: differing, missing or extra."""
        return sum(self.differ.values()) + sum(self.missing.values()) + sum(self.extra.values())

    @property
    def identical(self) -> bool:
        return (self.failure is None and self.mismatches == 0
                and self.compared.get(topics.EFFORT_COMMAND, 0) > 0)

    def lines(self) -> list[str]:
        width = max(len(t) for t in self.compared) if self.compared else 10
        out = [f'steps replayed      {self.steps} (configuration from the '
               f'{"bag" if self.config_source == "bag" else "defaults: the bag holds none"})']
        for t, n in self.compared.items():
            extra = f', {self.extra[t]} extra' if self.extra.get(t) else ''
            out.append(f'  {t:<{width}}  {n:6d} compared, {self.differ.get(t, 0)} differ, '
                       f'{self.missing.get(t, 0)} missing{extra}')
        if self.rejected:
            out.append(f'controller dropped  {json.dumps(self.rejected)}')
        out.append(f'wall time           {self.wall_time:.2f} s')
        if self.failure:
            out.append(f'check failed        {self.failure}')
        if self.identical:
            out.append('result              IDENTICAL: every answer equals the recording bit for bit')
        elif self.mismatches == 0:
            out.append('result              NOT VERIFIED: ' + (self.failure or 'nothing compared'))
        else:
            out.append(f'result              DIFFERENT: {self.mismatches} mismatches')
            if self.first_mismatch is not None:
                out.append(f'first mismatch      {self.first_mismatch.describe()}')
        return out

    def as_dict(self) -> dict[str, Any]:
        fm = self.first_mismatch
        return {'bag': str(self.bag), 'steps': self.steps, 'compared': self.compared,
                'differ': self.differ, 'missing': self.missing, 'extra': self.extra,
                'mismatches': self.mismatches, 'identical': self.identical,
                'first_mismatch': None if fm is None else {
                    'topic': fm.topic, 'step': fm.step, 'stamp_ns': fm.stamp_ns, 'field': fm.field,
                    'recorded': _json_value(fm.recorded), 'replayed': _json_value(fm.replayed),
                    'fields_differing': fm.fields_differing, 'text': fm.describe()},
                'config_source': self.config_source, 'rejected': self.rejected,
                'wall_time': self.wall_time, 'failure': self.failure}


def _json_value(value: Any) -> Any:
    """A field value JSON can carry (NaN and infinities as text)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value if isinstance(value, (int, float, str, bool, type(None))) else repr(value)


def _flatten(value: Any, prefix: str, out: list[tuple[str, Any]]) -> None:
    if hasattr(value, 'get_fields_and_field_types'):
        for name in value.get_fields_and_field_types():
            _flatten(getattr(value, name), f'{prefix}.{name}' if prefix else name, out)
    elif isinstance(value, (list, tuple, array.array)) or type(value).__name__ == 'ndarray':
        out.append((f'{prefix}.size', len(value)))
        for i, item in enumerate(value):
            _flatten(item, f'{prefix}[{i}]', out)
    else:
        out.append((prefix, value.item() if hasattr(value, 'item') else value))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            return struct.pack('<d', a) == struct.pack('<d', b)   # bit for bit, NaN and -0.0 too
        except struct.error:
            return False
    return type(a) is type(b) and a == b


def compare_messages(recorded: bytes, replayed: bytes, msg_class) -> list[tuple[str, Any, Any]]:
    """The fields (path, recorded, replayed) in which two serialised messages differ; floats
    compared bit for bit. Identical bytes are equal without decoding."""
    if recorded == replayed:
        return []
    a: list[tuple[str, Any]] = []
    b: list[tuple[str, Any]] = []
    _flatten(deserialize_message(recorded, msg_class), '', a)
    _flatten(deserialize_message(replayed, msg_class), '', b)
    diffs = [(pa, va, vb) for (pa, va), (pb, vb) in zip(a, b) if pa != pb or not _same(va, vb)]
    if len(a) != len(b):
        longer = a if len(a) > len(b) else b
        for path, v in longer[min(len(a), len(b)):]:
            diffs.append((path, v if longer is a else None, v if longer is b else None))
    return diffs


@dataclass
class _Steps:
    stamps: list[int]                              # /joint_states stamps, sorted
    inputs: dict[int, dict[str, bytes]]            # stamp -> topic -> raw
    recorded: dict[str, dict[int, bytes]]          # output topic -> stamp -> raw (first one)
    duplicates: dict[str, int]


def _read_steps(bag: RecordedBag) -> _Steps:
    wanted = _INPUTS + _OUTPUTS
    inputs: dict[int, dict[str, bytes]] = {}
    recorded: dict[str, dict[int, bytes]] = {t: {} for t in _OUTPUTS if t in bag.msgtypes}
    duplicates: dict[str, int] = {}
    for topic, _ts, raw in bag.messages([t for t in wanted if t in bag.msgtypes]):
        try:
            ns = stamp_from_cdr(raw)
        except struct.error as err:
            raise Robot2RError(f'{bag.path}: {topic}: message too short for a stamp') from err
        slot = recorded[topic] if topic in recorded else inputs.setdefault(ns, {})
        key = ns if topic in recorded else topic
        if key in slot:
            duplicates[topic] = duplicates.get(topic, 0) + 1
            continue
        slot[key] = raw
    stamps = sorted(ns for ns, msgs in inputs.items() if topics.JOINT_STATES in msgs)
    return _Steps(stamps, inputs, recorded, duplicates)


class _Checker(Node):
    """Feeds the controller and records its answers, raw."""

    def __init__(self, context, outputs: Sequence[str]):
        super().__init__('controller_replay_check', context=context)
        self.pubs = {t: self.create_publisher(_msg_class(topics.TYPES[t]), t, DATA_QOS)
                     for t in _INPUTS}
        self.answers: dict[str, dict[int, bytes]] = {t: {} for t in outputs}
        self.extra_answers: dict[str, int] = {t: 0 for t in outputs}
        self.subs = [self.create_subscription(_msg_class(topics.TYPES[t]), t,
                                              self._on_answer(t), DATA_QOS, raw=True)
                     for t in outputs]

    def _on_answer(self, topic: str):
        store = self.answers[topic]

        def on_message(raw: bytes) -> None:
            ns = stamp_from_cdr(raw)
            if ns in store:
                self.extra_answers[topic] += 1
            else:
                store[ns] = raw
        return on_message


def check_controller(bag: RecordedBag | str | Path, *, context=None, executor=None,
                     step_timeout: float = 5.0, stop: Callable[[], bool] | None = None,
                     progress: Callable[[int, int], None] | None = None) -> ControllerCheck:
    """Replay the bag's states and targets into a fresh ImpedanceController in lockstep and
    compare its answers with the recorded /effort_command and diagnostics (see the module
    docstring). ``context``: an initialised rclpy Context (default: one of its own on a free
    ROS domain, via robot_2r.testing.isolated_context). Raises Robot2RError (one line) when
    the bag cannot be checked at all; a check that could not finish says so in ``failure``.
    """
    from robot_2r.nodes.impedance_controller import ImpedanceController
    bag = _as_bag(bag)
    if not bag.counts.get(topics.JOINT_STATES):
        raise Robot2RError(f'{bag.path}: no {topics.JOINT_STATES} messages: not a robot_2r run')
    if not bag.counts.get(topics.EFFORT_COMMAND):
        raise Robot2RError(f'{bag.path}: no {topics.EFFORT_COMMAND} messages: nothing to compare')
    for t in _INPUTS + _OUTPUTS:
        if t in bag.msgtypes and bag.msgtypes[t] != topics.TYPES[t]:
            raise Robot2RError(f'{bag.path}: {t} holds {bag.msgtypes[t]}, expected {topics.TYPES[t]}')
    config, source = bag.config()
    steps = _read_steps(bag)
    params = cfg.node_parameters(config, ImpedanceController.NODE_NAME)
    overrides = [Parameter(k, value=v) for k, v in params.items() if v != []]
    diagnostics = bool(params.get('publish_diagnostics', True))
    outputs = [t for t in _OUTPUTS if t in steps.recorded
               and (t == topics.EFFORT_COMMAND or diagnostics)]

    if context is None:
        # A domain of its own (robot_2r.testing.isolated_context without rclpy's signal
        # handlers, so that a Ctrl-C reaches the caller's handler and ends the check cleanly).
        from robot_2r.domain import DomainLock
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        lock = DomainLock(use_env=False)
        own = rclpy.Context()
        try:
            rclpy.init(context=own, domain_id=lock.domain_id,
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
            return _run_check(bag, steps, source, overrides, outputs, own, None,
                              step_timeout, stop, progress)
        finally:
            rclpy.try_shutdown(context=own)
            lock.release()
    return _run_check(bag, steps, source, overrides, outputs, context, executor,
                      step_timeout, stop, progress)


def _run_check(bag, steps: _Steps, source, overrides, outputs, context, executor, step_timeout,
               stop, progress) -> ControllerCheck:
    from robot_2r.nodes.impedance_controller import ImpedanceController
    own_executor = executor is None
    executor = make_executor(context) if own_executor else executor
    wall0 = time.monotonic()
    failure = None
    controller = ImpedanceController(context=context, parameter_overrides=overrides)
    checker = _Checker(context, outputs)
    fed = 0
    try:
        executor.add_node(controller)
        executor.add_node(checker)
        endpoints = [*checker.pubs.values(), *checker.subs]
        if not spin_for(executor, lambda: all(
                (e.get_subscription_count() if hasattr(e, 'get_subscription_count')
                 else e.get_publisher_count()) >= 1 for e in endpoints), 10.0):
            raise Robot2RError('the controller never matched the replay topics')
        answers = checker.answers
        misses_in_a_row = 0
        for k, ns in enumerate(steps.stamps):
            if stop is not None and stop():
                failure = f'stopped at step {k} of {len(steps.stamps)}'
                break
            msgs = steps.inputs[ns]
            for topic in _INPUTS:
                if topic in msgs:
                    checker.pubs[topic].publish(msgs[topic])
            fed += 1
            if not all(t in msgs for t in _INPUTS):
                continue   # the controller cannot answer; neither could it when recording
            expect = [t for t in outputs if ns in steps.recorded[t]] or outputs
            if spin_for(executor, lambda: all(ns in answers[t] for t in expect), step_timeout):
                misses_in_a_row = 0
            else:
                misses_in_a_row += 1
                if misses_in_a_row >= 3:
                    failure = (f'the controller stopped answering at step {k} '
                               f'(t = {ns / NS:.6f} s)')
                    break
            if progress is not None:
                progress(k + 1, len(steps.stamps))
        # Answers to nothing recorded arrive only after their step: give them a moment.
        spin_for(executor, lambda: False, 0.03)
    except Robot2RError as err:
        failure = str(err)
    finally:
        rejected = dict(controller.rejections.counts)
        executor.remove_node(checker)
        executor.remove_node(controller)
        checker.destroy_node()
        controller.destroy_node()
        if own_executor:
            executor.shutdown(timeout_sec=1.0)
    return _compare(bag, steps, fed, source, outputs, checker, rejected,
                    time.monotonic() - wall0, failure)


def _compare(bag, steps: _Steps, fed: int, source, outputs, checker: _Checker, rejected,
             wall: float, failure) -> ControllerCheck:
    index = {ns: k for k, ns in enumerate(steps.stamps)}
    fed_stamps = set(steps.stamps[:fed])
    compared: dict[str, int] = {}
    differ: dict[str, int] = {}
    missing: dict[str, int] = {}
    extra: dict[str, int] = {}
    found: list[Mismatch] = []
    for topic in outputs:
        cls = _msg_class(topics.TYPES[topic])
        recorded = steps.recorded[topic]
        got = checker.answers[topic]
        compared[topic] = differ[topic] = missing[topic] = 0
        extra[topic] = checker.extra_answers[topic] + steps.duplicates.get(topic, 0)
        for ns, raw in recorded.items():
            if ns not in fed_stamps:
                continue   # not reached (the check stopped early) or not on the grid
            compared[topic] += 1
            if ns not in got:
                missing[topic] += 1
                found.append(Mismatch(topic, index[ns], ns, '(missing)', None, None))
                continue
            diffs = compare_messages(raw, got[ns], cls)
            if diffs:
                differ[topic] += 1
                path, a, b = diffs[0]
                found.append(Mismatch(topic, index[ns], ns, path, a, b, len(diffs)))
        for ns in got:
            if ns not in recorded:
                extra[topic] += 1
                found.append(Mismatch(topic, index.get(ns, -1), ns, '(extra)', None, None))
    first = min(found, key=lambda m: (m.stamp_ns, outputs.index(m.topic))) if found else None
    return ControllerCheck(bag=bag.path, steps=fed, compared=compared, differ=differ,
                           missing=missing, extra=extra, first_mismatch=first,
                           config_source=source, rejected=rejected, wall_time=wall,
                           failure=failure)


# -- command line ----------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog='Exit codes: 0 done, 1 replay failed or the check '
                                            'found a difference, 2 bad arguments or bag.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 bag folder (or its .mcap)')
    parser.add_argument('--rate', type=float, default=1.0, metavar='R',
                        help='times real time (default 1; 0: as fast as possible)')
    parser.add_argument('--max-speed', action='store_true', help='as fast as possible (--rate 0)')
    parser.add_argument('--topics', nargs='+', metavar='T', help='replay only these topics '
                        '(/clock is added unless --no-clock)')
    parser.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    parser.add_argument('--loop', action='store_true', help='start over at the end, until Ctrl-C')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before the first message, wait until every replayed topic '
                             '(but an implicit /clock) has N matched subscriptions')
    parser.add_argument('--wait-timeout', type=float, default=None, metavar='S',
                        help='give up waiting for subscribers after S s (default: wait until Ctrl-C)')
    parser.add_argument('--check-controller', '--lockstep-controller', dest='check',
                        action='store_true',
                        help='replay states and targets into a fresh impedance_controller in '
                             'lockstep and compare its commands with the recorded ones')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    return parser


def _error(message: str) -> int:
    print(f'{PROG}: error: {message}', file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help is 0, a usage error 2 (argparse printed it)
        return int(exc.code or 0)
    rate = 0.0 if args.max_speed else args.rate
    if not (rate >= 0 and math.isfinite(rate)):
        return _error(f'--rate: expected a finite number >= 0, got {args.rate:g}')
    if args.wait_for_subscribers < 0:
        return _error('--wait-for-subscribers: expected N >= 0')
    try:
        bag = open_bag(args.bag)
    except Robot2RError as err:
        return _error(str(err))

    stop_event = threading.Event()

    def on_signal(_signum, _frame):
        stop_event.set()

    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if args.check:
            return _main_check(bag, args, stop_event)
        return _main_replay(bag, args, rate, stop_event)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def _main_check(bag: RecordedBag, args, stop_event) -> int:
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    last = [time.monotonic()]

    def progress(k: int, n: int) -> None:
        now = time.monotonic()
        if not args.quiet and now - last[0] > 2.0:
            last[0] = now
            print(f'  step {k} / {n}', file=sys.stderr, flush=True)
    try:
        result = check_controller(bag, stop=stop_event.is_set, progress=progress)
    except Robot2RError as err:
        return _error(str(err))
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        print(f'{PROG} --check-controller: {bag.path}')
        print('\n'.join(result.lines()))
    return 0 if result.identical else 1


def _main_replay(bag: RecordedBag, args, rate: float, stop_event) -> int:
    from robot_2r.domain import ros_environment
    env = ros_environment(0)
    for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION'):
        os.environ[key] = env[key]
    domain = os.environ.get('ROS_DOMAIN_ID', '').strip()
    try:
        domain_id = int(domain) if domain else 0
    except ValueError:
        return _error(f'ROS_DOMAIN_ID: expected an integer, got {domain!r}')
    context = rclpy.Context()
    try:
        rclpy.init(context=context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - a bad domain id, an rmw that will not load
        return _error(f'cannot start ROS: {first_error_line(err)}')
    executor = make_executor(context)
    replayer = None
    try:
        try:
            replayer = BagReplayer(bag, context=context, topic_names=args.topics,
                                   clock=not args.no_clock)
        except Robot2RError as err:
            return _error(str(err))
        executor.add_node(replayer)
        if not args.quiet:
            print(f'{PROG}: {bag.path}: {bag.message_count} messages, {bag.duration:.3f} s, '
                  f'rate {"max speed" if rate == 0 else f"{rate:g}"}, ROS_DOMAIN_ID={domain_id}'
                  + (f'; skipping {", ".join(replayer.skipped)}' if replayer.skipped else ''),
                  file=sys.stderr, flush=True)
        if args.wait_for_subscribers:
            if not args.quiet:
                print(f'  waiting for {args.wait_for_subscribers} subscriber(s) on '
                      f'{", ".join(replayer.wait_topics)}', file=sys.stderr, flush=True)
            ok = replayer.wait_for_subscribers(executor, args.wait_for_subscribers,
                                               timeout_sec=args.wait_timeout,
                                               stop=stop_event.is_set)
            if not ok and not stop_event.is_set():
                print(f'{PROG}: error: --wait-for-subscribers: not matched after '
                      f'{args.wait_timeout:g} s: {json.dumps(replayer.subscription_counts())}',
                      file=sys.stderr)
                return 1
        failure = None
        try:
            # Nothing else lives in this process: no spinning between steps.
            summary = replayer.play(executor, rate=rate, loop=args.loop, stop=stop_event.is_set,
                                    spins_per_step=0)
            if summary.acked is False:
                failure = (f'not every subscriber acknowledged every message within '
                           f'{FLUSH_TIMEOUT:g} s (counts of matched readers: '
                           f'{json.dumps(replayer.subscription_counts())})')
        except Robot2RError as err:
            failure = str(err)
            summary = ReplaySummary(bag=bag.path, counts=dict(replayer.counts),
                                    clock_synthesized=replayer.synthesize_clock, wall_time=0.0,
                                    sim_time=0.0, loops=0, rate=rate)
        summary.interrupted = summary.interrupted or stop_event.is_set()
        summary.domain_id = domain_id
        if args.json:
            print(json.dumps({**summary.as_dict(), 'failure': failure}))
        else:
            print('\n'.join(summary.lines()))
        if failure:
            print(f'{PROG}: replay failed: {failure}', file=sys.stderr)
            return 1
        return 0
    finally:
        executor.shutdown(timeout_sec=1.0)
        if replayer is not None:
            replayer.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    raise SystemExit(main())
