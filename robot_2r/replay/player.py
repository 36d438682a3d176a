"""Replay of a recorded bag on its topics, a stand-in for ``ros2 bag play`` (not available
here): :class:`BagReplayer` publishes every message as the raw CDR bytes the bag holds, in
the bag's order, paced by the wall clock, so that a message with bag timestamp t (ns)
leaves ``(t - t_first) / 1e9 / rate`` seconds after the first (rate 0: as fast as the
subscribers take them; a replay that falls behind never skips).

``/clock`` is republished from the bag, or synthesised from the bag timestamps (one Clock
before the first message of each new timestamp) when the bag has none; ``clock=False``
leaves it out. QoS is the suite's (:mod:`robot_2r.topics`): ``DATA_QOS`` (reliable,
keep-all, volatile), and ``LATCHED_QOS`` (transient local, depth 1) for
``/contact/markers``. With ``loop`` the bag starts over (and ``/clock`` jumps back, as with
``ros2 bag play --loop``).

:func:`replay_into` replays into an executor and context of the caller's (e.g. with test
subscribers in it); :func:`spin_for` is a spin bounded by wall time.
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from robot_2r import topics
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S
from robot_2r.msgtypes import message_class
from robot_2r.replay.bag import RecordedBag, as_bag
from robot_2r.testing import make_executor
from robot_2r.topics import DATA_QOS, LATCHED_QOS

try:
    from rclpy._rclpy_pybind11 import RCLError as _PublishError
except ImportError:  # pragma: no cover - another rclpy layout
    _PublishError = RuntimeError

__all__ = ['FLUSH_TIMEOUT', 'STALL_TIMEOUT', 'BagReplayer', 'ReplaySummary', 'replay_into',
           'spin_for']

STALL_TIMEOUT = 10.0      # s a publisher may stay unable to send before the replay fails
# s to wait at the end for every reliable reader's acknowledgement. Generous: a reader that
# missed samples gets them again only after the writer's next heartbeat (about 3 s apart in
# Fast DDS), and on a loaded machine that can take a few rounds.
FLUSH_TIMEOUT = 30.0
_MAX_WAIT_CHUNK = 0.05    # s; longest single spin while pacing, so Ctrl-C is seen promptly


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
        self.bag = as_bag(bag)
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
                classes[topic] = message_class(self.bag.msgtypes[topic])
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
        sender = _Sender(self, executor, spins_per_step, stopped)
        wall0 = None
        sim_total = 0
        loops = 0
        interrupted = False
        wanted = [t for t in self.replayed if not (t == topics.CLOCK and self.synthesize_clock)]
        try:
            while not interrupted:
                started, covered, interrupted = self._play_pass(executor, sender, rate, wanted,
                                                                stopped)
                if started is None:
                    break
                wall0 = wall0 or started
                sim_total += covered
                if not interrupted:
                    loops += 1
                if not loop:
                    break
            wall = time.monotonic() - wall0 if wall0 is not None else 0.0
            acked = None if interrupted else self.flush(executor, flush_timeout, stop)
        finally:
            if own_executor:
                executor.remove_node(self)
                executor.shutdown(timeout_sec=1.0)
        return ReplaySummary(bag=self.bag.path, counts=dict(self.counts),
                             clock_synthesized=self.synthesize_clock, wall_time=wall,
                             sim_time=sim_total / NS_PER_S, loops=loops, rate=rate,
                             interrupted=interrupted, acked=acked)

    def _play_pass(self, executor, sender: _Sender, rate: float, wanted: list[str],
                   stopped: Callable[[], bool]) -> tuple[float | None, int, bool]:
        """One pass over the bag's ``wanted`` topics, paced at ``rate`` (0: no pacing).
        Returns (monotonic wall time of the pass's first message, None if it reached none;
        bag time it covered, ns; whether ``stopped()`` or a failed publish cut it short)."""
        first_ts = last_ts = None
        loop_wall0 = None
        interrupted = False
        for topic, ts, raw in self.bag.messages(wanted):
            if stopped():
                interrupted = True
                break
            if first_ts is None:
                first_ts = ts
                loop_wall0 = time.monotonic()
            if ts != last_ts and last_ts is not None:
                sender.between_steps()
            if rate > 0 and not self._wait_until(
                    executor, loop_wall0 + (ts - first_ts) / NS_PER_S / rate, stopped):
                interrupted = True
                break
            if ts != last_ts and self.synthesize_clock:
                self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(ts, NS_PER_S)
                if not sender.publish(topics.CLOCK, self._clock_msg):
                    interrupted = True
                    break
            last_ts = ts
            if not sender.publish(topic, raw):
                interrupted = True
                break
        if first_ts is None:
            return None, 0, interrupted
        sender.between_steps()
        return loop_wall0, last_ts - first_ts, interrupted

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


class _Sender:
    """Publishes for :meth:`BagReplayer.play` and spins the executor between two bag
    timestamps: once per message just delivered to a matched subscription, plus one
    (``spins_per_step=None``; the reader counts are refreshed every 256 steps), or exactly
    ``spins_per_step`` times."""

    def __init__(self, replayer: BagReplayer, executor, spins_per_step: int | None,
                 stopped: Callable[[], bool]):
        self.replayer, self.executor = replayer, executor
        self.spins_per_step, self.stopped = spins_per_step, stopped
        self.readers = replayer.subscription_counts()
        self.pending = 0
        self.steps = 0

    def publish(self, topic: str, data) -> bool:
        """Publish one message; False if stopped while the middleware could not take it."""
        if not self.replayer._publish(self.executor, topic, data, self.stopped):
            return False
        self.pending += self.readers[topic]
        return True

    def between_steps(self) -> None:
        spins = self.pending + 1 if self.spins_per_step is None else self.spins_per_step
        for _ in range(spins):
            self.executor.spin_once(timeout_sec=0)
        self.pending = 0
        self.steps += 1
        if self.spins_per_step is None and self.steps % 256 == 0:
            self.readers.update(self.replayer.subscription_counts())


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

