"""Raw CDR codecs of the suite's hot topics: pure ``struct``, no rclpy.

The lockstep hot path publishes and takes serialised bytes: for these few fixed-layout
messages, struct packing is ~10x cheaper than rclpy's generic message conversion (measured
11 us to serialise and 20 us to deserialise a JointState, against ~1-2 us here). Layout:
XCDR1 little-endian (the encapsulation header 00 01 00 00), each primitive aligned to its
size relative to the byte after the header, strings as uint32 length (with the NUL) +
bytes + NUL, sequences as uint32 count + elements. test/test_wire.py checks every encoder
and decoder against rclpy's own serialisation.

Stamps are simulation time in integer ns; positions in m (frame ``base``), velocities in
m/s, forces in N, joint angles in rad, joint rates in rad/s, torques in N m. The
``read_*_raw`` functions check what they read as :mod:`robot_2r.conversions` checks typed
messages (the same :func:`check_frame`, :func:`check_joint_names` and
:func:`finite_pair`) and raise :class:`Robot2RError` with a short reason.
"""
from __future__ import annotations

import math
import operator
import struct
from collections.abc import Sequence

from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S
from robot_2r.topics import BASE_FRAME, JOINT_NAMES, TERM_NAMES

__all__ = ['stamp_from_cdr', 'stamp_of_marker_array', 'EFFORT', 'JOINTS', 'JOINT_STATE', 'POSE', 'TORQUE_TERMS', 'TWIST', 'VECTOR3', 'WRENCH',
           'JointStateCodec', 'StampedVectorCodec', 'check_frame', 'check_joint_names',
           'decode_clock', 'decode_header', 'decode_joint_state', 'encode_clock',
           'own_layout_stamp',
           'encode_contact_state', 'encode_pose', 'encode_twist', 'encode_wrench', 'finite_pair',
           'read_effort_raw', 'read_force_raw', 'read_joint_state_raw', 'read_point_raw',
           'read_velocity_raw']

JOINTS = list(JOINT_NAMES)


def finite_pair(values, what: str) -> tuple[float, float]:
    """Two finite floats from ``values``; Robot2RError naming ``what`` otherwise."""
    if len(values) != 2:
        raise Robot2RError(f'{what}: expected 2 values, got {len(values)}')
    a, b = float(values[0]), float(values[1])
    if not (math.isfinite(a) and math.isfinite(b)):
        raise Robot2RError(f'{what}: not finite ({a!r}, {b!r})')
    return a, b


def check_joint_names(names: list[str]) -> None:
    """Robot2RError unless ``names`` (a list) is the arm's ['joint1', 'joint2']."""
    if names != JOINTS:
        raise Robot2RError(f'joint names {names!r}, expected {JOINTS!r}')


def check_frame(frame: str) -> None:
    """Robot2RError unless ``frame`` is 'base' or '' (unset, taken as base)."""
    if frame not in (BASE_FRAME, ''):
        raise Robot2RError(f'frame {frame!r}, expected {BASE_FRAME!r}')


_HEADER = b'\x00\x01\x00\x00'
_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_AFTER_STAMP = len(_HEADER) + _STAMP.size  # where a header's frame_id starts


def _pad(n: int, align: int) -> int:
    return (-n) % align


def _string(s: str, offset: int) -> bytes:
    """A CDR string at ``offset`` (relative to the data start), with its alignment padding."""
    raw = s.encode() + b'\x00'
    return b'\x00' * _pad(offset, 4) + _U32.pack(len(raw)) + raw


class _Prefix:
    """Header (stamp + frame_id) followed by fixed bytes, pre-rendered once per layout."""

    def __init__(self, frame_id: str, names: Sequence[str] | None = None):
        body = _string(frame_id, 8)
        if names is not None:
            off = 8 + len(body)
            chunk = b'\x00' * _pad(off, 4) + _U32.pack(len(names))
            off += len(chunk)
            for name in names:
                part = _string(name, off)
                chunk += part
                off += len(part)
            body += chunk
        self.tail = body
        self.length = 8 + len(body)  # data bytes after the stamp's start


def _doubles_struct(prefix_len: int, count: int) -> struct.Struct:
    return struct.Struct(f'<{_pad(prefix_len, 8)}x{count}d')


class JointStateCodec:
    """sensor_msgs/JointState with fixed names and 2-element (or empty) arrays."""

    def __init__(self, names: Sequence[str] = JOINT_NAMES, *, with_state: bool = True):
        self.names = list(names)
        self.prefix = _Prefix('', self.names)
        n = len(self.names)
        self.n = n
        off = self.prefix.length
        # position and velocity (n each, or empty), then effort (n)
        parts = []
        fmt = '<'
        for filled in (with_state, with_state, True):
            count = n if filled else 0
            pad4 = _pad(off, 4)
            fmt += f'{pad4}xI'
            off += pad4 + 4
            if count:
                pad8 = _pad(off, 8)
                fmt += f'{pad8}x{count}d'
                off += pad8 + 8 * count
            parts.append(count)
        self.counts = tuple(parts)
        self.body = struct.Struct(fmt)
        # read_own: where the body starts, the whole size, and which unpacked values are
        # the three array counts and which the doubles
        self._body_at = _AFTER_STAMP + len(self.prefix.tail)
        self._size = self._body_at + self.body.size
        at, i = [], 0
        for count in self.counts:
            at.append(i)
            i += 1 + count
        self._counts_of = operator.itemgetter(*at)
        self._doubles_of = operator.itemgetter(*(j for j in range(i) if j not in at))

    def encode(self, ns: int, position, velocity, effort) -> bytes:
        sec, nanosec = divmod(ns, NS_PER_S)
        values = []
        for count, seq in zip(self.counts, (position, velocity, effort)):
            values.append(count)
            if count:
                values.extend(float(v) for v in seq)
        return _HEADER + _STAMP.pack(sec, nanosec) + self.prefix.tail + self.body.pack(*values)

    def encode_effort(self, ns: int, effort) -> bytes:
        return self.encode(ns, (), (), effort)

    def read_own(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        """(stamp ns, the doubles in order: position, velocity, effort) when ``data`` has
        exactly the layout :meth:`encode` writes (same names, frame, padding, array
        lengths); None otherwise, and the general decoder takes over. The suite's own
        messages always match, so the lockstep path skips re-reading the names."""
        if len(data) != self._size or data[_AFTER_STAMP:self._body_at] != self.prefix.tail:
            return None
        values = self.body.unpack_from(data, self._body_at)
        if self._counts_of(values) != self.counts:
            return None
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return sec * NS_PER_S + nanosec, self._doubles_of(values)


def _read_string(data: bytes, off: int) -> tuple[str, int]:
    off += _pad(off - 4, 4)
    (length,) = _U32.unpack_from(data, off)
    off += 4
    if length == 0 or off + length > len(data):
        raise Robot2RError('malformed string in message')
    return data[off:off + length - 1].decode('utf-8', 'replace'), off + length


def _read_doubles(data: bytes, off: int) -> tuple[tuple[float, ...], int]:
    off += _pad(off - 4, 4)
    (count,) = _U32.unpack_from(data, off)
    off += 4
    if count == 0:
        return (), off
    off += _pad(off - 4, 8)
    end = off + 8 * count
    if end > len(data):
        raise Robot2RError('malformed sequence in message')
    return struct.unpack_from(f'<{count}d', data, off), end


def decode_header(data: bytes) -> tuple[int, str, int]:
    """(stamp ns, frame_id, offset after the header) of a serialised stamped message."""
    if len(data) < 16 or data[1] != 1:
        raise Robot2RError('not little-endian CDR')
    sec, nanosec = _STAMP.unpack_from(data, 4)
    frame, off = _read_string(data, _AFTER_STAMP)
    return sec * NS_PER_S + nanosec, frame, off


def decode_joint_state(data: bytes):
    """(stamp ns, names, position, velocity, effort) of a serialised JointState."""
    try:
        ns, _frame, off = decode_header(data)
        off += _pad(off - 4, 4)
        (count,) = _U32.unpack_from(data, off)
        off += 4
        if count > 64:
            raise Robot2RError(f'{count} joint names')
        names = []
        for _ in range(count):
            name, off = _read_string(data, off)
            names.append(name)
        position, off = _read_doubles(data, off)
        velocity, off = _read_doubles(data, off)
        effort, off = _read_doubles(data, off)
    except struct.error as err:
        raise Robot2RError(f'truncated JointState: {err}') from err
    return ns, names, position, velocity, effort


def read_effort_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    """(stamp ns, (tau1, tau2)) from a serialised /effort_command; Robot2RError if malformed."""
    own = EFFORT.read_own(data)
    if own is not None:
        return own[0], finite_pair(own[1], 'effort')
    ns, names, _p, _v, effort = decode_joint_state(data)
    check_joint_names(names)
    return ns, finite_pair(effort, 'effort')


def read_joint_state_raw(data: bytes):
    """(stamp ns, (q1, q2), (qd1, qd2)) from a serialised /joint_states."""
    own = JOINT_STATE.read_own(data)
    if own is not None:
        ns, (q1, q2, qd1, qd2, _e1, _e2) = own
        return ns, finite_pair((q1, q2), 'position'), finite_pair((qd1, qd2), 'velocity')
    ns, names, position, velocity, _e = decode_joint_state(data)
    check_joint_names(names)
    return ns, finite_pair(position, 'position'), finite_pair(velocity, 'velocity')


class StampedVectorCodec:
    """Messages made of a Header and then ``count`` doubles: PoseStamped (7: position,
    orientation), TwistStamped and WrenchStamped (6), Vector3Stamped (3)."""

    def __init__(self, count: int, frame_id: str = BASE_FRAME):
        self.prefix = _Prefix(frame_id)
        self.frame_id = frame_id
        self.count = count
        self.body = _doubles_struct(self.prefix.length, count)
        self._body_at = _AFTER_STAMP + len(self.prefix.tail)
        self._size = self._body_at + self.body.size

    def encode(self, ns: int, *values: float) -> bytes:
        sec, nanosec = divmod(ns, NS_PER_S)
        return _HEADER + _STAMP.pack(sec, nanosec) + self.prefix.tail + self.body.pack(*values)

    def decode(self, data: bytes) -> tuple[int, str, tuple[float, ...]]:
        if len(data) == self._size and data[_AFTER_STAMP:self._body_at] == self.prefix.tail:
            # the layout encode() writes (frame base): the suite's own messages
            sec, nanosec = _STAMP.unpack_from(data, 4)
            return sec * NS_PER_S + nanosec, self.frame_id, self.body.unpack_from(data, self._body_at)
        try:
            ns, frame, off = decode_header(data)
            off += _pad(off - 4, 8)
            values = struct.unpack_from(f'<{self.count}d', data, off)
        except struct.error as err:
            raise Robot2RError(f'truncated message: {err}') from err
        return ns, frame, values


POSE = StampedVectorCodec(7)
TWIST = StampedVectorCodec(6)
WRENCH = StampedVectorCodec(6)
VECTOR3 = StampedVectorCodec(3)
JOINT_STATE = JointStateCodec()
EFFORT = JointStateCodec(with_state=False)
TORQUE_TERMS = JointStateCodec(TERM_NAMES, with_state=False)


def encode_clock(ns: int) -> bytes:
    return _HEADER + _STAMP.pack(*divmod(ns, NS_PER_S))


def decode_clock(data: bytes) -> int:
    if len(data) < _AFTER_STAMP:
        raise Robot2RError('truncated Clock')
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * NS_PER_S + nanosec


def encode_pose(ns: int, p) -> bytes:
    """/target_pose: position (m) in frame base, z = 0, identity orientation."""
    return POSE.encode(ns, float(p[0]), float(p[1]), 0.0, 0.0, 0.0, 0.0, 1.0)


def encode_twist(ns: int, v) -> bytes:
    return TWIST.encode(ns, float(v[0]), float(v[1]), 0.0, 0.0, 0.0, 0.0)


def encode_wrench(ns: int, force) -> bytes:
    return WRENCH.encode(ns, float(force[0]), float(force[1]), 0.0, 0.0, 0.0, 0.0)


def encode_contact_state(ns: int, penetration: float, distance: float, in_contact: bool) -> bytes:
    return VECTOR3.encode(ns, float(penetration), float(distance), 1.0 if in_contact else 0.0)


def read_point_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    ns, frame, values = POSE.decode(data)
    check_frame(frame)
    return ns, finite_pair(values[:2], 'target position')


def read_velocity_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    ns, frame, values = TWIST.decode(data)
    check_frame(frame)
    return ns, finite_pair(values[:2], 'target velocity')


def read_force_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    ns, frame, values = WRENCH.decode(data)
    check_frame(frame)
    return ns, finite_pair(values[:2], 'force')


_STAMP_BE = struct.Struct('>iI')  # a big-endian sender's header stamp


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




def _layout_judge(encode, count: int, finite: int):
    """The judge of :func:`own_layout_stamp` for messages ``encode(doubles)`` writes (stamp
    0, ``count`` doubles): one unpack of the whole message, whose fixed bytes (everything
    but the stamp and the doubles, padding included) must be the encoder's, and whose first
    ``finite`` doubles must be finite."""
    zero = encode([0.0] * count)
    # each double a value whose eight bytes are all non-zero: where the two encodings
    # differ are the doubles
    marked = encode([struct.unpack('<d', bytes([0x11 * (i % 7 + 1)] * 7 + [0x3f]))[0] for i in range(count)])
    fmt, at = '<4siI', _AFTER_STAMP
    for start in [a for a in range(_AFTER_STAMP, len(zero), 8) if zero[a:a + 8] != marked[a:a + 8]] + [len(zero)]:
        fmt += f'{start - at}s' if start > at else ''
        fmt += 'd' if start < len(zero) else ''
        at = start + 8
    layout = struct.Struct(fmt)
    values = layout.unpack(zero)
    fixed = [i for i, v in enumerate(values) if isinstance(v, bytes)]
    checked = [i for i, v in enumerate(values) if isinstance(v, float)][:finite]
    fixed_of = operator.itemgetter(*fixed, 0)   # (a tuple even for one field)
    expected = fixed_of(values)
    doubles_of = operator.itemgetter(*checked, 1) if checked else operator.itemgetter(1, 1)
    size, unpack = layout.size, layout.unpack

    def judge(data: bytes) -> int | None:
        if len(data) != size:
            return None
        v = unpack(data)
        if fixed_of(v) != expected or 0.0 * sum(doubles_of(v)) != 0.0:
            return None   # another layout, or a double not finite (or so large their sum is not)
        return v[1] * NS_PER_S + v[2]
    return judge


def own_layout_stamp(codec: JointStateCodec | StampedVectorCodec | None, finite: int = 0):
    """A quick judge of a serialised message for a reader of it (the bag recorder): a
    function giving the stamp (ns) of a message that has exactly the layout ``codec``
    encodes (little-endian header, the codec's frame and names, array lengths, zero
    padding) and whose first ``finite`` doubles are finite, else None; ``codec`` None
    judges a rosgraph_msgs/Clock (12 bytes). Every message it gives a stamp for, the
    topic's ``read_*_raw`` (or :func:`decode_clock`) takes, and its stamp is the one
    :func:`stamp_from_cdr` reads; on None the full reader judges (the suite's own
    messages never need it).

    >>> judge = own_layout_stamp(POSE, 2)
    >>> judge(encode_pose(1_500_000, (0.3, 0.5))), judge(encode_pose(0, (float('nan'), 0.5)))
    (1500000, None)
    """
    if codec is None:
        return _layout_judge(lambda _v: encode_clock(0), 0, 0)
    if isinstance(codec, JointStateCodec):
        a, b = codec.counts[0], codec.counts[0] + codec.counts[1]
        return _layout_judge(lambda v: codec.encode(0, v[:a], v[a:b], v[b:]), sum(codec.counts), finite)
    return _layout_judge(lambda v: codec.encode(0, *v), codec.count, finite)
