"""A recording kept in memory: :class:`MemoryBag`, the writer API the bag recorder uses
(rosbags' ``Writer``: ``open``, ``set_custom_data``, ``add_connection``, ``write``,
``close``, ``abort``) holding each message's bytes and bag timestamp instead of writing a
file. A sweep's point that keeps no bag records into one (robot_2r.run.warm) and
:func:`robot_2r.analysis.bag.load_memory` reads it into the same :class:`Run` the bag's file
would give, through the same decoding: the metrics are the same bits, without the file's
write, close and read.

What it holds is what the file would: the connections in the order they were added, each
one's messages in the order they were written, and the run's custom data. (A rosbag2
reader gives a topic's messages in bag-timestamp order; the recorder writes each topic's
steps in that order, and :meth:`MemoryBag.messages` and :meth:`MemoryBag.batches` sort
stably by timestamp should a message come out of it.)
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

__all__ = ['MemoryBag', 'MemoryConnection']


class MemoryConnection(NamedTuple):
    """One topic's connection (the fields of rosbags' Connection that a reader uses)."""

    id: int
    topic: str
    msgtype: str
    msgcount: int


class MemoryBag:
    """The messages of one recording, in memory (module doc); ``path`` is the bag folder the
    recording stands for (named in the metrics, never written)."""

    def __init__(self, path: str | Path, **_options: Any) -> None:
        self.path = Path(path)
        self.custom: dict[str, str] = {}
        self._topics: list[tuple[str, str]] = []          # (topic, msgtype) by connection id - 1
        self._stamps: list[list[int]] = []    # per connection (id - 1): the bag timestamps (ns)
        self._data: list[list[bytes]] = []    # and the messages' bytes, in the order written
        self.closed = False

    def open(self) -> None:
        """Nothing to open (the writer API)."""

    def set_custom_data(self, key: str, value: str) -> None:
        """Metadata's custom_data entry ``key``."""
        self.custom[key] = value

    def add_connection(self, topic: str, msgtype: str, **_options: Any) -> MemoryConnection:
        """A connection for ``topic`` (the next id)."""
        self._topics.append((topic, msgtype))
        self._stamps.append([])
        self._data.append([])
        return MemoryConnection(len(self._topics), topic, msgtype, 0)

    def write(self, connection: MemoryConnection, timestamp: int, data: bytes) -> None:
        """Keep one message (bag timestamp ``timestamp``, ns)."""
        self._stamps[connection.id - 1].append(timestamp)
        self._data[connection.id - 1].append(bytes(data))

    def close(self) -> None:
        """The recording is complete."""
        self.closed = True

    def abort(self) -> None:
        """As close: nothing to clean up."""
        self.closed = True

    @property
    def connections(self) -> list[MemoryConnection]:
        """The connections with their message counts, in the order they were added."""
        return [MemoryConnection(i + 1, topic, msgtype, len(self._stamps[i]))
                for i, (topic, msgtype) in enumerate(self._topics)]

    def counts(self) -> dict[str, int]:
        """Messages held on each topic."""
        out: dict[str, int] = {}
        for conn in self.connections:
            out[conn.topic] = out.get(conn.topic, 0) + conn.msgcount
        return out

    def batches(self, connections=None):
        """(connection, timestamps, messages' bytes) of each of ``connections`` (default
        all), the two lists in timestamp order (stable): a reader's per-topic order, which is
        all the decoding depends on, a topic at a time (robot_2r.analysis.bag._decode)."""
        for conn in self.connections if connections is None else connections:
            stamps, data = self._stamps[conn.id - 1], self._data[conn.id - 1]
            if any(b < a for a, b in zip(stamps, stamps[1:])):
                order = sorted(range(len(stamps)), key=stamps.__getitem__)
                stamps, data = [stamps[i] for i in order], [data[i] for i in order]
            yield conn, stamps, data

    def messages(self, connections=None):
        """(connection, timestamp, bytes) of ``connections`` (default all), each connection's
        in timestamp order (stable), one connection after the other (:meth:`batches`, a
        message at a time)."""
        for conn, stamps, data in self.batches(connections):
            for timestamp, raw in zip(stamps, data):
                yield conn, timestamp, raw
