"""bag_recorder: records the topics of ``topics`` (every topic of the suite, unless told;
robot-2r-sim tells it the run's), raw, to a rosbag2 bag (storage mcap,
metadata version 9) with :class:`robot_2r.mcap_writer.BagWriter` (rosbags' Writer, a lean
MCAP storage); each message is timestamped with its simulation time, read from the header
stamp inside the CDR bytes it received (so nothing is re-serialised). Messages are written
in the callback that takes them: queued for their MCAP chunk, whose records are made when
it closes (no writer thread: a GIL hand-off a message costs more than the write; see
docs/performance.md). The bag is closed, metadata and all, when the node stops for any
reason it can see (done, SIGINT, SIGTERM, an error); a close that fails (a full disk) is
the recording's failure, and the file keeps its whole chunks for robot-2r-recover."""
from __future__ import annotations

import collections
import contextlib
import json
import struct
import time

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import StoragePlugin
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from robot_2r import topics, wire
from robot_2r.arguments import writable_folder
from robot_2r.errors import Robot2RError
from robot_2r.mcap_writer import BagWriter
from robot_2r.model.simtime import step_ns
from robot_2r.msgtypes import message_class, typestore
from robot_2r.nodes.base import SuiteNode, run, spin_until_quiet
from robot_2r.nodes.binding import Binding
from robot_2r.nodes.common import ReadyReporter, Rejections, StepClock, declare_parameters
from robot_2r.topics import DATA_QOS, DATA_WRITER_QOS, LATCHED_QOS

NODE_NAME = 'bag_recorder'
RUN_OVER_QUIET = 0.3  # s of wall time without a message, after the plant has gone, before stopping
PROGRESS_EVERY = 4    # steps (/clock messages) between two reports of the recorder's progress
PROGRESS_STALE = 0.2  # s of wall time after which a silent topic no longer holds the progress back
SETTLE = 0.1          # s of wall time without a message, once every step is in, before finishing
# The contract topics' wire readers: a message they refuse would be refused by every node
# (and by robot-2r-analyze), so it is not written.
_READERS = {topics.CLOCK: wire.decode_clock, topics.JOINT_STATES: wire.read_joint_state_raw,
            topics.TARGET_POSE: wire.read_point_raw, topics.TARGET_TWIST: wire.read_velocity_raw,
            topics.EFFORT_COMMAND: wire.read_effort_raw, topics.CONTACT_WRENCH: wire.read_force_raw}


# The suite's own messages, judged at a glance (wire.own_layout_stamp); others go to _READERS.
_JUDGES = {topics.CLOCK: wire.own_layout_stamp(None),
           topics.JOINT_STATES: wire.own_layout_stamp(wire.JOINT_STATE, 4),
           topics.EFFORT_COMMAND: wire.own_layout_stamp(wire.EFFORT, 2),
           topics.TARGET_POSE: wire.own_layout_stamp(wire.POSE, 2),
           topics.TARGET_TWIST: wire.own_layout_stamp(wire.TWIST, 2),
           topics.CONTACT_WRENCH: wire.own_layout_stamp(wire.WRENCH, 2)}


def stamp_of_change(data: bytes) -> int:
    """Simulation time (ns) of a serialised /robot_2r/parameter_changes String: the
    ``stamp_ns`` of its JSON, the t_k from which the change applies (0 if it has none)."""
    (length,) = struct.unpack_from('<I' if data[1] & 1 else '>I', data, 4)
    try:
        return int(json.loads(bytes(data[8:8 + length]).rstrip(b'\0'))['stamp_ns'])
    except (ValueError, KeyError, TypeError):
        return 0


def _same_values(a, b) -> bool:
    """Field-by-field equality of two deserialised messages (numpy arrays by value)."""
    import numpy as np
    if hasattr(a, '__dataclass_fields__'):
        return type(a) is type(b) and all(_same_values(getattr(a, k), getattr(b, k))
                                          for k in a.__dataclass_fields__)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and bool(np.array_equal(a, b))
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(map(_same_values, a, b))
    return bool(a == b)


def _message_class(topic: str, kind: str, store):
    """The rclpy class of ``kind``, which the bag's typestore must know too (its
    definition goes into the bag); Robot2RError naming the topic if not."""
    try:
        cls = message_class(kind)
    except (ImportError, AttributeError, ValueError) as err:
        raise Robot2RError(f'bag_recorder.topics: {topic}: no message type {kind} here ({err})') from err
    if kind not in store.fielddefs:
        raise Robot2RError(f'bag_recorder.topics: {topic}: {kind} is not a message type the bag writer knows '
                           '(the standard ROS 2 interfaces are)')
    return cls


def _has_header(kind: str, store) -> bool:
    """Whether messages of ``kind`` start with a std_msgs/msg/Header (their stamp first)."""
    fields = store.fielddefs[kind][1]
    return bool(fields) and fields[0][1][1] == 'std_msgs/msg/Header'


class BagRecorder(SuiteNode):
    NODE_NAME = NODE_NAME
    STOP_LIMIT = None  # it drains and closes its bag first: no limit before close()

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(context=context, parameter_overrides=parameter_overrides)
        p = declare_parameters(self, NODE_NAME)
        # topic -> message type: the suite's topics by name, any other as NAME:TYPE
        self.types = dict(topics.recorded_topic(t) for t in p['topics']) or dict(topics.TYPES)
        store = typestore(self.types.values())
        self.topics = list(self.types)
        # Others' topics (a controller of the user's diagnostics): written as they come
        # (from any publisher), at their header's stamp or else at the latest /clock.
        self.extra_topics = [t for t in self.topics if t not in topics.TYPES]
        self._classes = {t: _message_class(t, self.types[t], store) for t in self.topics}
        # Its clock follows the /clock it records (set in on_message); recording without
        # /clock, rclpy's time source keeps its own subscription.
        self.step_clock = StepClock(self) if topics.CLOCK in self.topics else None
        self.expected = p['expected_steps']
        self.step_topics = [t for t in self.topics if t in topics.STEP_TOPICS]
        path = writable_folder('bag_recorder.bag_path',
                               p['bag_path'] or f'bags/run-{time.strftime("%Y%m%d-%H%M%S")}', new=True)
        path.parent.mkdir(parents=True, exist_ok=True)   # tried just now
        self.path = path
        plugin = StoragePlugin.MCAP if p['storage'] == 'mcap' else StoragePlugin.SQLITE3
        self._writer = self.make_writer(path, plugin)
        self._writer.open()
        if p['run_config']:
            self._writer.set_custom_data(topics.BAG_CONFIG_KEY, p['run_config'])
        self.counts = {t: 0 for t in self.topics}  # the run's own messages (next step, each once)
        self.others = 0  # well-formed messages on the grid that are not the run's next step: written
        self.rejections = Rejections(self)
        self._dt_ns = step_ns(p['dt'])
        # each per-step topic from the run's publisher only; on Jazzy, a topic whose messages
        # cannot be attributed fails the recording (the bag would miss them unsaid)
        # In lockstep the plant's inputs are bound as the plant bound them (its word on
        # topics.BINDINGS_TOPIC): the bag holds the commands the plant applied, whoever else
        # answered the same step first here.
        followed = [t for t in (topics.EFFORT_COMMAND, topics.CONTACT_WRENCH) if t in self.topics] \
            if self.expected > 0 else []
        self.binding = Binding(self, self.rejections, on_ambiguous=self.on_ambiguous_topic, follow=followed)
        self.repeats = 0
        self.last_clock_ns = -1
        self._closed = False
        self._refusing = False  # Jazzy: a topic could not be attributed, nothing more is written
        self._store = store
        self._last_message = time.monotonic()
        self._clock_sub = None
        self._saw_plant = False
        self._last_ns: dict[str, int] = {}    # per stamped topic, the latest stamp written
        self._last_wall: dict[str, float] = {}  # and when it came (wall clock)
        self._clocks = 0
        self._settle_since: float | None = None
        self.pub_progress = self.create_publisher(Clock, topics.RECORDED_TOPIC, DATA_WRITER_QOS)
        self.create_timer(0.05, self.report_progress, clock=RosClock(clock_type=ClockType.STEADY_TIME))
        # A parameter-change connection only once there is a change: no empty topic in a bag.
        connections = {t: None if t == topics.PARAMETER_CHANGES else
                       self._writer.add_connection(t, self.types[t], typestore=store) for t in self.topics}
        for topic in self.topics:
            qos = LATCHED_QOS if topic in topics.LATCHED_TOPICS else DATA_QOS
            if topic in self.extra_topics:
                callback = self._extra_callback(topic, connections[topic], _has_header(self.types[topic], store))
            else:
                callback = self._callback(topic, connections[topic])
            if topic in self.step_topics:
                sub = self.binding.subscribe(self._classes[topic], topic, callback, qos)
            else:
                sub = self.create_subscription(self._classes[topic], topic, callback, qos, raw=True)
            if topic == topics.CLOCK:
                self._clock_sub = sub
        if followed:
            self.binding.subscribe(String, topics.BINDINGS_TOPIC, self._on_bindings_word, LATCHED_QOS)
        # The plant's first step also waits for this reader to match the writers the graph
        # shows on each extra topic (a writer matched late loses its first messages). Its
        # report goes on until the run's t_1, saying which topics' t_0 the bag holds
        # ("first"): the plant's first step waits for those (robot_2r.nodes.first_step).
        self._reporting = True
        self.ready = ReadyReporter(self, [], self.step_topics + self.extra_topics, extra=self._first_steps)
        if self.expected == 0 and self._clock_sub is not None:
            # Not told how long the run is: it ends when the plant's /clock writer has gone.
            self.create_timer(0.1, self._check_run_over, clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def make_writer(self, path, plugin):
        """The bag's writer (rosbags' Writer API): a rosbag2 bag at ``path``. A host may
        hand it another, such as robot_2r.memory_bag.MemoryBag (the messages kept in memory)."""
        return BagWriter(path, version=9, storage_plugin=plugin)

    def on_ambiguous_topic(self, reason: str) -> None:
        """Jazzy: a topic whose messages cannot be attributed fails the recording, and
        nothing more is written: the bag keeps what came before. It finishes the run
        (``on_finished``), as a failed write does: a free-running run would otherwise go on
        unrecorded until stopped, and its stop line would hide why the bag ends there."""
        self.failure = self.failure or f'not recorded: {reason}'
        self._refusing = True
        self.mark_finished()

    def _callback(self, topic: str, connection):
        """The subscription callback of ``topic``. A per-step topic's message is gated like
        the nodes' inputs: malformed (the topic's wire reader refuses it) or off the step
        grid is not written; the topic's next step (t_0 = 0 first, then the last taken +
        dt) is written and counted; anything else on the grid goes to :meth:`_not_next`
        (a repeat, a stranger's first word, or written but no step of the run). Other
        publishers' messages never get here (the binding). This runs for every message on
        every recorded topic, so the next step of the suite's own layout (judged by
        :func:`robot_2r.wire.own_layout_stamp`) takes a straight path."""
        counts = self.counts
        has_stamp = topic not in topics.LATCHED_TOPICS and topic not in topics.EVENT_TOPICS
        stamp_of = stamp_of_change if topic == topics.PARAMETER_CHANGES else wire.stamp_of_marker_array
        is_clock = topic == topics.CLOCK
        expected = self.expected
        dt_ns = self._dt_ns
        recent: collections.deque = collections.deque(maxlen=4)  # the bytes of the last steps taken
        last = [-1, b'', 0]  # stamp and bytes of the topic's last step taken, the next step's stamp
        last_ns, last_wall = self._last_ns, self._last_wall
        conn = [connection]  # (a parameter change's connection is made at the first change)
        read, judge = _READERS.get(topic), _JUDGES.get(topic)
        reject, monotonic = self.rejections.reject, time.monotonic

        def on_message(data: bytes) -> bool | None:
            self._last_message = now = monotonic()
            if has_stamp:
                ns = None if judge is None else judge(data)
                if ns is None:
                    try:
                        ns = wire.stamp_from_cdr(data)
                        if read is not None:
                            read(data)
                    except (Robot2RError, struct.error, IndexError) as err:
                        reject(topic, str(err) or 'malformed')
                        return None
                if ns != last[2]:
                    return self._not_next(topic, conn[0], ns, data, last, recent)
                last[0], last[1], last[2] = ns, data, ns + dt_ns
                if is_clock:
                    self._clock_step(ns)
            elif data in recent:
                self.repeats += 1  # the latched sample again (a late reader's copy)
                return None
            else:
                ns = stamp_of(data)
                if conn[0] is None:
                    conn[0] = self._writer.add_connection(topic, self.types[topic], typestore=self._store)
            if not self._write(conn[0], ns, data):
                return None   # not in the bag: not counted
            recent.append(data)
            if has_stamp:
                last_ns[topic] = ns
                last_wall[topic] = now
                if is_clock:
                    self._clocks += 1
                    if self._clocks % PROGRESS_EVERY == 0:
                        self.report_progress()
            counts[topic] = count = counts[topic] + 1
            if count == 1 and self._reporting:
                self.ready.report()  # its t_0 is in the bag: the plant may be waiting for that
            if count >= expected > 0 and not self.finished and self.complete():
                self._settle()
            return True  # one of the run's steps, written: the topic's publisher is bound
        return on_message

    def _extra_callback(self, topic: str, connection, stamped: bool):
        """The subscription callback of a topic outside the suite's: every message is
        written, at its header's stamp (``stamped``) or else at the latest /clock (0
        before the first), and counted; one too short for its stamp is refused."""
        counts, reject = self.counts, self.rejections.reject

        def on_message(data: bytes) -> None:
            self._last_message = time.monotonic()
            try:
                ns = wire.stamp_from_cdr(data) if stamped else max(self.last_clock_ns, 0)
            except (Robot2RError, struct.error, IndexError) as err:
                reject(topic, str(err) or 'malformed')
                return
            if self._write(connection, ns, data):
                counts[topic] += 1
        return on_message

    def _not_next(self, topic: str, connection, ns: int, data: bytes, last: list, recent) -> bool | None:
        """A well-formed message on ``topic`` at ``ns`` that is not its next step: refused
        off the step grid; a repeat (the bytes of one of the last steps, which the plant
        re-announced and a node answered again, or the last step's values serialised with
        other padding) is kept once; before the topic is bound, a stamp no step of the run
        explains is a stranger's, refused; anything else (a free-running answer that
        skipped a step, a stranger's step ahead) is written but is no step of the run.
        True when written (the topic's publisher is bound)."""
        if ns % self._dt_ns:
            self.rejections.reject(topic, f'stamp {ns} ns is off the step grid')
            return None
        if data in recent or (ns == last[0] and self._same_message(self.types[topic], last[1], data)):
            self.repeats += 1
            return None
        if topic not in self.binding.bound and not self.binding.from_suite_node(topic) \
                and (self.expected > 0 or not 0 <= ns <= self.last_clock_ns):
            # anyone's, as yet: an outside node's topic is bound by its first step (in
            # lockstep) or its first answer to a step the plant has announced
            self.rejections.reject(topic, f'stamp {ns} ns before the topic\'s first step')
            return None
        if not self._write(connection, ns, data):
            return None
        self.others += 1  # (not in ``recent``: the run's own step may come with its bytes)
        return True

    def _on_bindings_word(self, data: bytes) -> bool:
        """The plant's word (JSON ``{"bound": {topic: GID hex}}``): bind those topics to the
        same publishers (robot_2r.nodes.binding: Binding.follow)."""
        try:
            bound = json.loads(deserialize_message(data, String).data)['bound']
            pairs = [(str(topic), bytes.fromhex(gid)) for topic, gid in bound.items()]
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            self.rejections.reject(topics.BINDINGS_TOPIC, f'not a word on bindings: {err}')
            return False
        for topic, gid in pairs:
            self.binding.follow(topic, gid)
        return True

    def _first_steps(self) -> dict:
        """For the readiness report: the per-step topics whose t_0 is written."""
        return {'first': [t for t in self.step_topics if self.counts[t] > 0]}

    def _clock_step(self, ns: int) -> None:
        """The run's step ``ns`` on /clock: the recorder's clock follows it; the first one
        (t_0), in lockstep, freezes the binding, and the next (t_1: the plant has taken its
        first step) ends the readiness reports."""
        if self.expected > 0 and (self.last_clock_ns < 0 or ns == 0):
            # lockstep: every writer of the run is matched by now; a topic the graph did not
            # show yet is frozen at a re-announcement of t_0, before a stranger can answer
            self.binding.freeze()
        if ns > 0 and self._reporting:
            self._reporting = False
            self.ready.stop()
        self.last_clock_ns = ns
        self.step_clock.set(ns)

    def _settle(self) -> None:
        """Every per-step topic is complete: finish now, or, with occasional topics (the arm
        display's frames, parameter changes) or others' topics recorded, once nothing came
        for SETTLE s (the last display frame may still be on its way)."""
        if not self.extra_topics and not any(t in topics.EVENT_TOPICS for t in self.topics):
            self.mark_finished()
        elif self._settle_since is None:
            self._settle_since = time.monotonic()
            self.create_timer(0.02, self._check_settled, clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def _check_settled(self) -> None:
        now = time.monotonic()
        if not self.finished and (now - self._last_message > SETTLE or now - self._settle_since > 10 * SETTLE):
            self.mark_finished()

    def report_progress(self) -> None:
        """Publish how far the bag has got: the latest stamp every topic still flowing has
        reached (a topic silent for PROGRESS_STALE s, a stray's say, holds nothing back).
        Sent every PROGRESS_EVERY steps and every 50 ms of wall time; the plant keeps within
        a window of it."""
        now = time.monotonic()
        live = [ns for topic, ns in self._last_ns.items() if now - self._last_wall[topic] <= PROGRESS_STALE]
        if live:
            self.pub_progress.publish(wire.encode_clock(min(live)))

    def _same_message(self, msgtype: str, a: bytes, b: bytes) -> bool:
        """Whether two serialised messages hold the same field values (CDR padding may
        differ between two serialisations of one message)."""
        try:
            return _same_values(self._store.deserialize_cdr(a, msgtype), self._store.deserialize_cdr(b, msgtype))
        except Exception:  # noqa: BLE001 - a message that does not decode is no repeat
            return False

    def _check_run_over(self) -> None:
        """Standalone: once the /clock writer it saw has gone and nothing came for
        RUN_OVER_QUIET s, the run is over: finish (the bag is closed on the way out); a
        failure if not one /clock reached the recorder."""
        if self.finished:
            return
        if self._clock_sub.get_publisher_count() > 0:
            self._saw_plant = True
            return
        if not self._saw_plant or time.monotonic() - self._last_message <= RUN_OVER_QUIET:
            return
        if self.last_clock_ns < 0:
            self.failure = 'the plant came and went, but none of its /clock reached the recorder'
        else:
            self.get_logger().info('the plant has gone: the run is over')
        self.mark_finished()

    def complete(self) -> bool:
        return all(self.counts[t] >= self.expected for t in self.step_topics)

    def _write(self, connection, ns: int, data: bytes) -> bool:
        """Write one message (bag timestamp ``ns``, simulation time in ns); whether it was
        written. Nothing is written once the recording is refused (Jazzy, a topic that
        cannot be attributed); a failed write (a full disk, say) records :attr:`failure`
        and finishes the run (``on_finished``), keeping what is written."""
        if self._refusing:
            return False
        try:
            self._writer.write(connection, ns, data)
        except Exception as err:  # noqa: BLE001 - the writer's errors are not one type
            self.failure = self.failure or f'writing the bag failed: {err}'
            self.mark_finished()
            return False
        return True

    def drain(self, executor, quiet_for: float = 0.2, limit: float = 3.0) -> None:
        """On a stop signal: keep taking messages until none came for ``quiet_for`` s (at
        most ``limit`` s), so what the middleware already delivered reaches the bag.
        robot-2r-sim stops the recorder last, once every publisher has exited."""
        spin_until_quiet(executor, lambda: sum(self.counts.values()), quiet_for=quiet_for, limit=limit)

    def close(self) -> None:
        """Write what is queued and close the bag with its metadata. Safe to call twice.
        Should that fail (a full disk), :attr:`failure` says so, the file is closed as it
        is (its whole chunks, which robot-2r-recover rebuilds a bag from) and nothing is
        raised."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        except Exception as err:  # noqa: BLE001 - the writer's errors are not one type
            with contextlib.suppress(Exception):
                self._writer.abort()
            self.failure = self.failure or f'writing the bag failed: {err}'
            self.get_logger().error(f'bag not closed: {self.path}: {err} (its complete chunks are kept: '
                                    f'robot-2r-recover {self.path} rebuilds it from them)')
            return
        self.get_logger().info(f'bag closed: {self.path} ({json.dumps(self.counts)})')


def main(argv=None) -> int:
    return run(BagRecorder, argv)


if __name__ == '__main__':
    raise SystemExit(main())
