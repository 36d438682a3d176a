"""A rosbag2 bag opened for replay: its topics, message types, counts and configuration,
and its messages as the raw CDR bytes it holds (no decoding, no ROS).

A topic recorded through several connections gets the message type of its first one
(:func:`robot_2r.msgtypes.topic_types`, as :mod:`robot_2r.analysis.bag` reads it), and its
count is the sum over its connections.
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robot_2r.analysis.bag import bag_folder, config_from_custom, custom_data, unreadable
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S
from robot_2r.msgtypes import topic_types, typestore

__all__ = ['RecordedBag', 'as_bag', 'open_bag']


@dataclass
class RecordedBag:
    """A rosbag2 bag opened for replay: what it holds, and its messages as raw CDR bytes."""

    path: Path                       # as given (folder or .mcap)
    folder: Path                     # what the reader opens
    msgtypes: dict[str, str]         # topic -> message type, in the bag's connection order
    counts: dict[str, int]           # topic -> messages
    custom: dict[str, str]           # metadata custom_data
    start_ns: int                    # first bag timestamp, ns
    end_ns: int                      # last bag timestamp, ns

    @property
    def duration(self) -> float:
        """Seconds between the first and the last bag timestamp."""
        return (self.end_ns - self.start_ns) / NS_PER_S

    @property
    def message_count(self) -> int:
        """Messages in the bag, every topic."""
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
            raise unreadable(self.path, err, named=True) from err


def open_bag(path: str | Path) -> RecordedBag:
    """Open the bag at ``path`` (a rosbag2 folder or its .mcap file) for replay.

    Raises Robot2RError (one line, naming the path) if it is missing, not a bag or unreadable.
    """
    from rosbags.highlevel import AnyReader
    path = Path(path)
    folder = bag_folder(path)
    try:
        with AnyReader([folder], default_typestore=typestore()) as reader:
            msgtypes = topic_types(reader.connections)
            counts: dict[str, int] = {}
            for conn in reader.connections:
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
            custom = custom_data(reader, folder)
            start, end = reader.start_time, reader.end_time
    except Exception as err:  # noqa: BLE001 - AnyReaderError, ReaderError, OSError, ...
        raise unreadable(path, err) from err
    if not counts or not sum(counts.values()):
        raise Robot2RError(f'{path}: the bag holds no messages')
    return RecordedBag(path=path, folder=folder, msgtypes=msgtypes, counts=counts,
                       custom=custom, start_ns=int(start), end_ns=int(end))


def as_bag(bag: RecordedBag | str | Path) -> RecordedBag:
    """``bag`` itself if it is a RecordedBag, else :func:`open_bag` of it."""
    return bag if isinstance(bag, RecordedBag) else open_bag(bag)

