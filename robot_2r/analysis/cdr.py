"""Vectorised decoding of many CDR messages of one fixed layout into numpy arrays.

A lockstep bag holds one message per step on each step topic, and every message of a topic
has the same layout: the same frame id, the same joint names, the same sequence lengths.
Only the stamps and the float64 values change. So the byte offset of every number is the
same in every message, and a whole topic decodes as one ``(n, size)`` uint8 matrix sliced
by column, instead of one Python object per message (about 5 us each with the typestore;
60,000 steps x 10 topics would spend seconds there).

:func:`decode_topic` walks the first message once to find the offsets (:class:`Layout`),
checks that every other message carries the same structural bytes (string lengths and
contents, sequence counts, encapsulation) so that the offsets hold for all of them, and
cross-checks the first and last message against the typestore's own deserialiser. When any
check fails it falls back to the typestore, message by message, with the same output.

CDR as ROS 2 writes it: a 4-byte encapsulation header (``00 01`` little-endian), then the
fields with alignment relative to the end of that header (4 for strings and sequence
counts, 8 for float64). Padding bytes may hold junk and buffers may be longer than the
message (``rclpy`` leaves stray bytes: docs/design.md section 8), so neither is checked.
"""
from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robot_2r.model.simtime import NS_PER_S

# Field names of the decoded arrays, per message type: (kind, name, count) tokens.
#   'header': stamp + frame_id;  'time': a bare builtin_interfaces/Time (Clock);
#   'f64': fixed float64 block of ``count``;  'seq_f64': sequence<float64>;
#   'seq_str': sequence<string> (kept as structure: checked, returned once).
_SPECS: dict[str, tuple[tuple[str, str, int], ...]] = {
    'rosgraph_msgs/msg/Clock': (('time', 'stamp', 0),),
    'sensor_msgs/msg/JointState': (('header', 'stamp', 0), ('seq_str', 'name', 0),
                                   ('seq_f64', 'position', 0), ('seq_f64', 'velocity', 0),
                                   ('seq_f64', 'effort', 0)),
    'geometry_msgs/msg/PoseStamped': (('header', 'stamp', 0), ('f64', 'position', 3),
                                      ('f64', 'orientation', 4)),
    'geometry_msgs/msg/TwistStamped': (('header', 'stamp', 0), ('f64', 'linear', 3),
                                       ('f64', 'angular', 3)),
    'geometry_msgs/msg/WrenchStamped': (('header', 'stamp', 0), ('f64', 'force', 3),
                                        ('f64', 'torque', 3)),
    'geometry_msgs/msg/Vector3Stamped': (('header', 'stamp', 0), ('f64', 'vector', 3)),
}

SUPPORTED_TYPES = tuple(_SPECS)


class LayoutError(ValueError):
    """The message does not have the layout its type promises (truncated, big-endian...)."""


@dataclass
class Layout:
    """Offsets found in one message: numeric blocks, structural byte ranges, total size."""

    size: int = 0
    blocks: dict[str, tuple[int, int]] = field(default_factory=dict)   # name -> (offset, count)
    stamp: int = 4                                                     # offset of sec, nanosec
    structure: list[tuple[int, int]] = field(default_factory=list)     # [start, end) ranges
    strings: dict[str, list[str]] = field(default_factory=dict)        # frame_id, name


class _Walker:
    def __init__(self, raw: bytes) -> None:
        if len(raw) < 4 or raw[0:2] != b'\x00\x01':
            raise LayoutError('not little-endian CDR')
        self.raw = raw
        self.pos = 4
        self.layout = Layout(structure=[(0, 2)])

    def need(self, n: int) -> None:
        if self.pos + n > len(self.raw):
            raise LayoutError('message shorter than its layout')

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        self.align(4)
        self.need(4)
        start = self.pos
        (value,) = struct.unpack_from('<I', self.raw, start)
        self.pos += 4
        self.layout.structure.append((start, self.pos))
        return value

    def string(self) -> str:
        n = self.u32()
        self.need(n)
        start = self.pos
        self.pos += n
        self.layout.structure.append((start, self.pos))
        return self.raw[start:start + max(n - 1, 0)].decode('utf-8', 'replace')

    def time(self) -> None:
        self.align(4)
        self.need(8)
        self.layout.stamp = self.pos
        self.pos += 8

    def f64(self, name: str, count: int) -> None:
        if count == 0:   # an empty sequence is not aligned (rosbags and Fast-CDR agree)
            self.layout.blocks[name] = (self.pos, 0)
            return
        self.align(8)
        self.need(8 * count)
        self.layout.blocks[name] = (self.pos, count)
        self.pos += 8 * count


def layout_of(raw: bytes, msgtype: str) -> Layout:
    """Walk one serialised message of ``msgtype`` and return its :class:`Layout`."""
    spec = _SPECS.get(msgtype)
    if spec is None:
        raise LayoutError(f'no fixed layout for {msgtype}')
    w = _Walker(bytes(raw))
    for kind, name, count in spec:
        if kind == 'time':
            w.time()
        elif kind == 'header':
            w.time()
            w.layout.strings['frame_id'] = [w.string()]
        elif kind == 'seq_str':
            w.layout.strings[name] = [w.string() for _ in range(w.u32())]
        elif kind == 'seq_f64':
            w.f64(name, w.u32())
        else:
            w.f64(name, count)
    w.layout.size = w.pos
    return w.layout


@dataclass
class Decoded:
    """One topic as arrays: ``stamp_ns`` (n,) int64 and float64 blocks (n, count)."""

    stamp_ns: np.ndarray
    blocks: dict[str, np.ndarray]
    strings: dict[str, list[str]]
    fast: bool                         # True: vectorised path; False: typestore per message

    @property
    def n(self) -> int:
        return len(self.stamp_ns)


def _stack(raws: Sequence[bytes], size: int) -> np.ndarray | None:
    """The first ``size`` bytes of every message as an (n, size) uint8 matrix, or None if a
    message is shorter."""
    lengths = np.fromiter(map(len, raws), dtype=np.int64, count=len(raws))
    if lengths.min() < size:
        return None
    if lengths.max() == size:
        joined = b''.join(raws)
    else:
        joined = b''.join([r[:size] for r in raws])
    return np.frombuffer(joined, dtype=np.uint8).reshape(len(raws), size)


def _f64_columns(mat: np.ndarray, offset: int, count: int) -> np.ndarray:
    # Always a copy: np.ascontiguousarray returns an empty (count 0) slice as a view, which
    # kept the whole chunk of raw bytes alive behind every empty JointState block.
    return mat[:, offset:offset + 8 * count].copy().view('<f8').reshape(
        mat.shape[0], count).astype(np.float64, copy=False)


def _stamps(mat: np.ndarray, offset: int) -> np.ndarray:
    sec = np.ascontiguousarray(mat[:, offset:offset + 4]).view('<i4').reshape(-1)
    nsec = np.ascontiguousarray(mat[:, offset + 4:offset + 8]).view('<u4').reshape(-1)
    return sec.astype(np.int64) * NS_PER_S + nsec.astype(np.int64)


def _fast(raws: Sequence[bytes], msgtype: str) -> Decoded | None:
    try:
        layout = layout_of(raws[0], msgtype)
    except LayoutError:
        return None
    mat = _stack(raws, layout.size)
    if mat is None:
        return None
    cols = np.concatenate([np.arange(a, b) for a, b in layout.structure]) \
        if layout.structure else np.zeros(0, dtype=int)
    if cols.size and not (mat[:, cols] == mat[0, cols]).all():
        return None
    blocks = {name: _f64_columns(mat, off, count) for name, (off, count) in layout.blocks.items()}
    return Decoded(stamp_ns=_stamps(mat, layout.stamp), blocks=blocks,
                   strings=layout.strings, fast=True)


def _extract(msg: Any, msgtype: str) -> tuple[int, dict[str, np.ndarray], dict[str, list[str]]]:
    """Stamp (ns), float blocks and strings of one deserialised message (slow path)."""
    if msgtype == 'rosgraph_msgs/msg/Clock':
        stamp = msg.clock
        return stamp.sec * NS_PER_S + stamp.nanosec, {}, {}
    stamp = msg.header.stamp
    ns = stamp.sec * NS_PER_S + stamp.nanosec
    strings = {'frame_id': [msg.header.frame_id]}
    if msgtype == 'sensor_msgs/msg/JointState':
        strings['name'] = list(msg.name)
        return ns, {'position': np.asarray(msg.position, dtype=float),
                    'velocity': np.asarray(msg.velocity, dtype=float),
                    'effort': np.asarray(msg.effort, dtype=float)}, strings
    if msgtype == 'geometry_msgs/msg/PoseStamped':
        p, o = msg.pose.position, msg.pose.orientation
        return ns, {'position': np.array((p.x, p.y, p.z)),
                    'orientation': np.array((o.x, o.y, o.z, o.w))}, strings
    if msgtype == 'geometry_msgs/msg/TwistStamped':
        lin, ang = msg.twist.linear, msg.twist.angular
        return ns, {'linear': np.array((lin.x, lin.y, lin.z)),
                    'angular': np.array((ang.x, ang.y, ang.z))}, strings
    if msgtype == 'geometry_msgs/msg/WrenchStamped':
        f, t = msg.wrench.force, msg.wrench.torque
        return ns, {'force': np.array((f.x, f.y, f.z)),
                    'torque': np.array((t.x, t.y, t.z))}, strings
    if msgtype == 'geometry_msgs/msg/Vector3Stamped':
        v = msg.vector
        return ns, {'vector': np.array((v.x, v.y, v.z))}, strings
    raise LayoutError(f'no decoder for {msgtype}')


def _slow(raws: Sequence[bytes], msgtype: str,
          deserialize: Callable[[bytes, str], Any]) -> Decoded:
    """Message by message through the typestore. JointState rows are laid out by the first
    message's names; a message with other names is reordered, missing values are NaN."""
    stamps = np.empty(len(raws), dtype=np.int64)
    rows: dict[str, list[np.ndarray]] = {}
    strings: dict[str, list[str]] = {}
    for i, raw in enumerate(raws):
        ns, blocks, strs = _extract(deserialize(raw, msgtype), msgtype)
        stamps[i] = ns
        if i == 0:
            strings = strs
        names = strs.get('name')
        ref = strings.get('name')
        for key, values in blocks.items():
            if names is not None and names != ref:
                lookup = dict(zip(names, values)) if len(values) == len(names) else {}
                values = np.array([lookup.get(n, np.nan) for n in ref])
            rows.setdefault(key, []).append(values)
    blocks_out = {}
    for key, values in rows.items():
        width = max(len(v) for v in values)
        arr = np.full((len(values), width), np.nan)
        for i, v in enumerate(values):
            arr[i, :len(v)] = v
        blocks_out[key] = arr
    return Decoded(stamp_ns=stamps, blocks=blocks_out, strings=strings, fast=False)


def _equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def decode_topic(raws: Sequence[bytes], msgtype: str,
                 deserialize: Callable[[bytes, str], Any]) -> Decoded:
    """Decode all messages of one topic (in bag order) into arrays.

    ``deserialize(raw, msgtype)`` is the typestore's (lenient about trailing bytes); it is
    the reference the vectorised path is checked against, and the fallback.
    """
    if not raws:
        return Decoded(np.zeros(0, dtype=np.int64), {}, {}, fast=True)
    fast = _fast(raws, msgtype)
    if fast is not None:
        for idx in {0, len(raws) - 1}:
            ns, blocks, strings = _extract(deserialize(raws[idx], msgtype), msgtype)
            if ns != fast.stamp_ns[idx] or strings != fast.strings or set(blocks) != set(fast.blocks) \
                    or not all(_equal(blocks[k], fast.blocks[k][idx]) for k in blocks):
                fast = None
                break
    if fast is not None:
        return fast
    return _slow(raws, msgtype, deserialize)


CHUNK = 10_000  # messages of one topic decoded at a time while a bag is read


class DecodeError(Exception):
    """A topic's messages could not be decoded (kept apart from the bag reader's errors)."""


class TopicDecoder:
    """Decodes one topic while the bag is read, CHUNK messages at a time, so that reading a
    bag holds its arrays and one chunk of raw messages per topic, not every message:
    ``add`` each raw message in bag order, then ``result`` (the same as
    :func:`decode_topic` of all of them at once).

    Given ``expected`` (the topic's message count from the bag's metadata), the arrays are
    allocated once at that size and each chunk is written into its rows, so the chunks never
    pile up to be joined at the end (which doubled the memory of a topic and, through the
    allocator, kept the bag's high-water mark far above its arrays). A chunk that does not
    fit (other joint names or widths, more messages than announced) falls back to the
    chunk list and :func:`concatenate`, with the same result."""

    def __init__(self, msgtype: str, deserialize: Callable[[bytes, str], Any], *,
                 chunk: int | None = None, expected: int | None = None):
        self.msgtype, self.deserialize = msgtype, deserialize
        self.chunk = CHUNK if chunk is None else chunk
        self.expected = expected
        self.count = 0
        self._pending: list[bytes] = []
        self._parts: list[Decoded] = []
        self._filled: Decoded | None = None   # preallocated to ``expected`` rows
        self._rows = 0                        # of them written

    def add(self, raw: bytes) -> None:
        self._pending.append(raw)
        self.count += 1
        if len(self._pending) >= self.chunk:
            self._flush()

    def extend(self, raws: Sequence[bytes]) -> None:
        """``add`` each of ``raws``, in order (the same chunks, so the same result)."""
        start = 0
        while start < len(raws):
            take = min(len(raws) - start, self.chunk - len(self._pending))
            self._pending.extend(raws[start:start + take])
            self.count += take
            start += take
            if len(self._pending) >= self.chunk:
                self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        try:
            part = decode_topic(self._pending, self.msgtype, self.deserialize)
        except Exception as err:  # noqa: BLE001 - any failure to decode is a bad message
            raise DecodeError(str(err)) from err
        self._pending = []
        if self._filled is None and not self._parts and self.expected:   # the first chunk
            self._filled = Decoded(
                stamp_ns=np.empty(self.expected, dtype=np.int64),
                blocks={k: np.empty((self.expected,) + v.shape[1:]) for k, v in part.blocks.items()},
                strings=part.strings, fast=part.fast)
        if self._filled is not None and self._fits(part):
            self._write(part)
            return
        self._retire_filled()   # from here on, the chunk list
        self._parts.append(part)

    def _fits(self, part: Decoded) -> bool:
        filled = self._filled
        return (self._rows + part.n <= len(filled.stamp_ns)
                and part.strings.get('name') == filled.strings.get('name')
                and part.blocks.keys() == filled.blocks.keys()
                and all(v.shape[1:] == filled.blocks[k].shape[1:] for k, v in part.blocks.items()))

    def _write(self, part: Decoded) -> None:
        rows = slice(self._rows, self._rows + part.n)
        self._filled.stamp_ns[rows] = part.stamp_ns
        for key, values in part.blocks.items():
            self._filled.blocks[key][rows] = values
        self._filled.fast = self._filled.fast and part.fast
        self._rows += part.n

    def _retire_filled(self) -> None:
        """The preallocated rows written so far (cut to them) become a part of the chunk list
        (none when the first chunk already did not fit)."""
        filled, n = self._filled, self._rows
        self._filled = None
        if filled is None or n == 0:
            return
        if n < len(filled.stamp_ns):
            filled = Decoded(stamp_ns=filled.stamp_ns[:n].copy(),
                             blocks={k: v[:n].copy() for k, v in filled.blocks.items()},
                             strings=filled.strings, fast=filled.fast)
        self._parts.append(filled)

    def result(self) -> Decoded:
        """All messages added, decoded; the decoder lets go of what it holds (call it once),
        so a bag's topics are finished one after the other without one's chunks staying
        alive beside its joined arrays."""
        self._flush()
        self._retire_filled()
        parts, self._parts = self._parts, []
        if not parts:
            return decode_topic([], self.msgtype, self.deserialize)
        return concatenate(parts)


def _renamed(part: Decoded, key: str, names: list[str] | None) -> np.ndarray | None:
    """A part's block in the first part's joint order where its names differ (as
    :func:`_slow` treats a message with other names: by name, NaN where it has none)."""
    values = part.blocks.get(key)
    own = part.strings.get('name')
    if values is None or names is None or own is None or own == names:
        return values
    out = np.full((part.n, len(names)), np.nan)
    if values.shape[1] == len(own):
        for j, name in enumerate(names):
            if name in own:
                out[:, j] = values[:, own.index(name)]
    return out


def concatenate(parts: Sequence[Decoded]) -> Decoded:
    """Consecutive decoded chunks of one topic as one; rows laid out by the first chunk's
    joint names, as :func:`decode_topic` lays them out by the first message's, and NaN
    where a chunk's block is narrower or missing."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    names = first.strings.get('name')
    keys = list(dict.fromkeys(k for part in parts for k in part.blocks))
    blocks = {}
    for key in keys:
        columns = [_renamed(p, key, names) for p in parts]
        width = max(c.shape[1] for c in columns if c is not None)
        blocks[key] = np.concatenate(
            [np.full((p.n, width), np.nan) if c is None else
             c if c.shape[1] == width else
             np.concatenate([c, np.full((p.n, width - c.shape[1]), np.nan)], axis=1)
             for p, c in zip(parts, columns)], axis=0)
    return Decoded(stamp_ns=np.concatenate([p.stamp_ns for p in parts]), blocks=blocks,
                   strings=first.strings, fast=all(p.fast for p in parts))
