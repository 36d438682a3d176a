"""bag_recorder: records every topic of the suite, raw, to a rosbag2 bag (storage mcap,
metadata version 9) with ``rosbags``; each message is timestamped with its simulation
time, read from the header stamp inside the CDR bytes it received (so nothing is
re-serialised). Messages are written in the callback that takes them: about 6 us each into
the MCAP chunk buffer. A writer thread was tried and measured slower by far (the GIL
hand-off on every message cost ~100 us). The bag is closed, metadata and all, when the node
stops for any reason it can see (done, SIGINT, SIGTERM, an error)."""
from __future__ import annotations

import collections
import json
import struct
import time
from pathlib import Path

from rclpy.node import Node
from rosbags.rosbag2 import StoragePlugin, Writer

from robot_2r import topics
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S
from robot_2r.msgtypes import message_class, typestore
from robot_2r.nodes._common import ReadyReporter, StepClock, declare_parameters, run
from robot_2r.topics import DATA_QOS, LATCHED_QOS

NODE_NAME = 'bag_recorder'
_STAMP = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')


def stamp_from_cdr(data: bytes) -> int:
    """Simulation time (ns) of a serialised message whose first field is a Time (a
    std_msgs/Header or rosgraph_msgs/Clock): bytes 4..12 after the CDR encapsulation."""
    sec, nanosec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, 4)
    return sec * NS_PER_S + nanosec


def stamp_of_marker_array(data: bytes) -> int:
    """Simulation time (ns) of a serialised MarkerArray: its first marker's header stamp
    (after the uint32 marker count); 0 for an empty array. The object's markers carry the
    time they describe, so the bag does not depend on when the latched sample arrived."""
    (count,) = struct.unpack_from('<I' if data[1] & 1 else '>I', data, 4)
    if count == 0:
        return 0
    sec, nanosec = (_STAMP if data[1] & 1 else _STAMP_BE).unpack_from(data, 8)
    return sec * NS_PER_S + nanosec


class BagRecorder(Node):
    NODE_NAME = NODE_NAME

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides,
                         automatically_declare_parameters_from_overrides=False)
        p = declare_parameters(self, NODE_NAME)
        self.topics = list(p['topics']) or list(topics.TYPES)
        unknown = [t for t in self.topics if t not in topics.TYPES]
        if unknown:
            raise Robot2RError(f'bag_recorder.topics: unknown topic {unknown[0]!r}')
        # Its clock follows the /clock it records (set in on_message); recording without
        # /clock, rclpy's time source keeps its own subscription.
        self.step_clock = StepClock(self) if topics.CLOCK in self.topics else None
        self.expected = p['expected_steps']
        self.step_topics = [t for t in self.topics if t not in topics.LATCHED_TOPICS]
        path = Path(p['bag_path'] or f'bags/run-{time.strftime("%Y%m%d-%H%M%S")}')
        if path.exists():
            raise Robot2RError(f'bag_recorder.bag_path: {path} exists already')
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        store = typestore()
        plugin = StoragePlugin.MCAP if p['storage'] == 'mcap' else StoragePlugin.SQLITE3
        self._writer = Writer(path, version=9, storage_plugin=plugin)
        self._writer.open()
        if p['run_config']:
            self._writer.set_custom_data(topics.BAG_CONFIG_KEY, p['run_config'])
        self.counts = {t: 0 for t in self.topics}
        self.repeats = 0
        self.last_clock_ns = -1
        self.finished = False
        self.on_finished: list = []  # called once when every step topic is complete
        self.failure = None
        self._closed = False
        connections = {t: self._writer.add_connection(t, topics.TYPES[t], typestore=store)
                       for t in self.topics}
        for topic in self.topics:
            qos = LATCHED_QOS if topic in topics.LATCHED_TOPICS else DATA_QOS
            self.create_subscription(message_class(topics.TYPES[topic]), topic,
                                     self._callback(topic, connections[topic]), qos, raw=True)
        self.ready = ReadyReporter(self, [], self.step_topics)

    def _callback(self, topic: str, connection):
        counts, write = self.counts, self._write
        has_stamp = topic not in topics.LATCHED_TOPICS
        is_clock = topic == topics.CLOCK
        check = self.expected > 0

        recent: collections.deque = collections.deque(maxlen=4)

        def on_message(data: bytes) -> None:
            if data in recent:
                # a step the plant re-announced, answered again: the same bytes, kept once
                self.repeats += 1
                return
            recent.append(data)
            if has_stamp:
                ns = stamp_from_cdr(data)
                if is_clock:
                    if self.last_clock_ns < 0:
                        self.ready.stop()
                    self.last_clock_ns = ns
                    self.step_clock.set(ns)
            else:
                ns = stamp_of_marker_array(data)
            if not write(connection, ns, data):
                return   # not in the bag: not counted
            counts[topic] += 1
            if check and not self.finished and counts[topic] >= self.expected and self.complete():
                self.finished = True
                for callback in self.on_finished:
                    callback()
        return on_message

    def complete(self) -> bool:
        return all(self.counts[t] >= self.expected for t in self.step_topics)

    def _write(self, connection, ns: int, data: bytes) -> bool:
        """Write one message (bag timestamp ``ns``, simulation time in ns); whether it was
        written. A failed write (a full disk, say) records :attr:`failure` and finishes the
        run (``on_finished``), keeping what is written."""
        try:
            self._writer.write(connection, ns, data)
        except Exception as err:  # noqa: BLE001 - the writer's errors are not one type
            self.failure = self.failure or f'writing the bag failed: {err}'
            self.finished = True
            for callback in self.on_finished:
                callback()
            return False
        return True

    def drain(self, executor, quiet_for: float = 0.2, limit: float = 3.0) -> None:
        """On a stop signal: keep taking messages until none came for ``quiet_for`` s (at
        most ``limit`` s), so what the middleware already delivered reaches the bag.
        robot-2r-sim stops the recorder last, once every publisher has exited."""
        deadline = time.monotonic() + limit
        last, since = -1, time.monotonic()
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            total = sum(self.counts.values())
            now = time.monotonic()
            if total != last:
                last, since = total, now
            elif now - since > quiet_for:
                return

    def close(self) -> None:
        """Write what is queued and close the bag with its metadata. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        self.get_logger().info(f'bag closed: {self.path} ({json.dumps(self.counts)})')


def main(argv=None) -> int:
    return run(BagRecorder, argv)


if __name__ == '__main__':
    raise SystemExit(main())
