"""Helpers of the replay tests: a bag's raw messages, a bag copied with edits, and a node
that records, raw, everything a replay publishes."""
from __future__ import annotations

import time
from pathlib import Path

from rclpy.node import Node
from rosbags.rosbag2 import StoragePlugin, Writer

from robot_2r import topics
from robot_2r.analysis.bag import lenient_deserializer
from robot_2r.msgtypes import message_class, typestore
from robot_2r.replay import BagReplayer, open_bag, spin_for
from robot_2r.testing import isolated_context, make_executor, message_fields
from robot_2r.topics import DATA_QOS, LATCHED_QOS


def raw_messages(bag) -> dict[str, list[tuple[int, bytes]]]:
    from rosbags.highlevel import AnyReader
    out: dict[str, list] = {}
    with AnyReader([Path(bag)]) as reader:
        for conn, ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ns, bytes(raw)))
    return out


def copy_bag(src, dst, *, drop=(), edit=None):
    """Write a copy of ``src`` with rosbags: same connections, order, timestamps and
    custom_data; without the topics in ``drop``; ``edit(topic, index, msg)`` may change a
    deserialised message in place (return True to write it re-serialised)."""
    from rosbags.highlevel import AnyReader
    store = typestore()
    counters: dict[str, int] = {}
    with AnyReader([Path(src)], default_typestore=store) as reader, \
            Writer(dst, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        custom = open_bag(src).custom
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store)
                 for c in reader.connections if c.topic not in drop}
        for conn, ns, raw in reader.messages():
            if conn.id not in conns:
                continue
            i = counters[conn.topic] = counters.get(conn.topic, -1) + 1
            if edit is not None:
                msg = store.deserialize_cdr(raw, conn.msgtype)
                if edit(conn.topic, i, msg):
                    raw = store.serialize_cdr(msg, conn.msgtype)
            writer.write(conns[conn.id], ns, raw)
    return Path(dst)




# -- a subscriber that records everything --------------------------------------------------

class Recorder(Node):
    """Subscribes, raw, to every topic given; keeps the bytes in arrival order per topic."""

    def __init__(self, context, msgtypes: dict[str, str]):
        super().__init__('replay_test_recorder', context=context)
        self.got: dict[str, list[bytes]] = {t: [] for t in msgtypes}
        self.subs = [self.create_subscription(
            message_class(mt), t, self.got[t].append,
            LATCHED_QOS if t in topics.LATCHED_TOPICS else DATA_QOS, raw=True)
            for t, mt in msgtypes.items()]

    def total(self) -> int:
        return sum(len(v) for v in self.got.values())


def decoded(raws: list[bytes], msgtype: str) -> list:
    deserialize = lenient_deserializer(typestore())
    return [message_fields(deserialize(r, msgtype)) for r in raws]


def replay_and_collect(bag, *, rate=0.0, clock=True):
    """Replay ``bag`` in-process into a Recorder; returns (recorder.got, summary, wall s)."""
    opened = open_bag(bag)
    msgtypes = dict(opened.msgtypes)
    if clock:
        msgtypes.setdefault(topics.CLOCK, 'rosgraph_msgs/msg/Clock')
    with isolated_context() as context:
        executor = make_executor(context)
        recorder = Recorder(context, msgtypes)
        replayer = BagReplayer(opened, context=context, clock=clock)
        executor.add_node(recorder)
        executor.add_node(replayer)
        try:
            endpoints = [*recorder.subs, *replayer.publishers_by_topic.values()]
            assert spin_for(executor, lambda: all(
                (e.get_subscription_count() if hasattr(e, 'get_subscription_count')
                 else e.get_publisher_count()) >= 1 for e in endpoints), 30.0)
            wall0 = time.monotonic()
            summary = replayer.play(executor, rate=rate)
            total = sum(summary.counts.values())
            assert spin_for(executor, lambda: recorder.total() >= total, 60.0), \
                f'{recorder.total()} of {total} messages arrived'
            wall = time.monotonic() - wall0
            spin_for(executor, lambda: False, 0.05)   # a chance for any surplus to show up
            return {t: list(v) for t, v in recorder.got.items()}, summary, wall
        finally:
            executor.remove_node(replayer)
            executor.remove_node(recorder)
            replayer.destroy_node()
            recorder.destroy_node()
            executor.shutdown(timeout_sec=1.0)

