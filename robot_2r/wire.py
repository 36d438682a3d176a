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
import struct
from collections.abc import Sequence
from math import isfinite

from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S
from robot_2r.topics import BASE_FRAME, JOINT_NAMES, TERM_NAMES

__all__ = ['stamp_from_cdr', 'stamp_of_marker_array', 'EFFORT', 'JOINTS', 'JOINT_STATE', 'POSE', 'TORQUE_TERMS', 'TWIST', 'VECTOR3', 'WRENCH',
           'JointStateCodec', 'StampedVectorCodec', 'check_frame', 'check_joint_names',
           'decode_clock', 'decode_header', 'decode_joint_state', 'encode_clock', 'encode_state',
           'own_layout_stamp',
           'encode_contact_state', 'encode_pose', 'encode_twist', 'encode_wrench', 'finite_pair',
           'read_effort_floats', 'read_effort_raw', 'read_force_floats', 'read_force_raw',
           'read_joint_state_raw', 'read_point_floats', 'read_point_raw', 'read_state_floats',
           'read_velocity_floats', 'read_velocity_raw']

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
        self._body_at = _AFTER_STAMP + len(self.prefix.tail)
        self._size = self._body_at + self.body.size
        # The whole message as one Struct: the encapsulation header, the stamp, then each
        # run of doubles with the fixed bytes before it (frame, names, counts, padding) as
        # one bytes field, so that encode is one pack and read_floats one unpack.
        self._fixed, self.whole = self._layout()

    def _values(self, position, velocity, effort) -> list:
        """The body's pack arguments: each array's count, then its doubles."""
        values = []
        for count, seq in zip(self.counts, (position, velocity, effort)):
            values.append(count)
            if count:
                values.extend(float(v) for v in seq)
        return values

    def _layout(self) -> tuple[tuple[bytes, ...], struct.Struct]:
        """The fixed bytes before each run of doubles (the first run's include the frame and
        names), and the Struct of the whole message: header, stamp, then for each run its
        fixed bytes and its doubles."""
        marked = self.prefix.tail + self.body.pack(*self._values(*([0.0] * c for c in self.counts)))
        fmt, fixed, at = '<4siI', [], 0
        tail = len(self.prefix.tail)
        offset = tail  # walk the body's format: counts (4 bytes) and runs of doubles
        for count in self.counts:
            offset += _pad(_AFTER_STAMP + offset - 4, 4) + 4
            if count:
                offset += _pad(_AFTER_STAMP + offset - 4, 8)
                fixed.append(marked[at:offset])
                fmt += f'{offset - at}s{count}d'
                offset += 8 * count
                at = offset
        if at != len(marked):
            raise AssertionError('a JointState layout that ends in fixed bytes')  # never: effort is last
        return tuple(fixed), struct.Struct(fmt)

    def encode(self, ns: int, position, velocity, effort) -> bytes:
        doubles = []
        for count, seq in zip(self.counts, (position, velocity, effort)):
            if count:
                values = [float(v) for v in seq]
                if len(values) != count:
                    raise struct.error(f'expected {count} values, got {len(values)}')
                doubles += values
        return self.encode_floats(ns, *doubles)

    def encode_effort(self, ns: int, effort) -> bytes:
        return self.encode(ns, (), (), effort)

    def encode_floats(self, ns: int, *doubles: float) -> bytes:
        """The message stamped ``ns``: ``doubles`` are the arrays' values in order
        (position, velocity, effort; only effort for an effort-only codec), floats."""
        sec, nanosec = divmod(ns, NS_PER_S)
        fixed = self._fixed
        if len(fixed) == 1:
            return self.whole.pack(_HEADER, sec, nanosec, fixed[0], *doubles)
        n = self.n
        return self.whole.pack(_HEADER, sec, nanosec, fixed[0], *doubles[:n], fixed[1], *doubles[n:2 * n],
                               fixed[2], *doubles[2 * n:])

    def read_own(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        """(stamp ns, the doubles in order: position, velocity, effort) when ``data`` has
        exactly the layout :meth:`encode` writes (same names, frame, padding, array
        lengths); None otherwise, and the general decoder takes over. The suite's own
        messages always match, so the lockstep path skips re-reading the names."""
        own = self.read_floats(data)
        return None if own is None else (own[0], own[1:])

    def read_floats(self, data: bytes) -> tuple | None:
        """(stamp ns, *doubles) when ``data`` has exactly the layout :meth:`encode` writes,
        byte for byte but for the stamp and the doubles; None otherwise."""
        if len(data) != self._size:
            return None
        values = self.whole.unpack(data)
        fixed = self._fixed
        if values[0] != _HEADER or values[3] != fixed[0]:
            return None
        if len(fixed) == 1:
            return (values[1] * NS_PER_S + values[2], *values[4:])
        n = self.n
        if values[4 + n] != fixed[1] or values[5 + 2 * n] != fixed[2]:
            return None
        return (values[1] * NS_PER_S + values[2], *values[4:4 + n], *values[5 + n:5 + 2 * n], *values[6 + 2 * n:])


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


def _not_finite(what: str, a: float, b: float) -> Robot2RError:
    return Robot2RError(f'{what}: not finite ({a!r}, {b!r})')


def read_effort_floats(data: bytes) -> tuple[int, float, float]:
    """(stamp ns, tau1, tau2) from a serialised /effort_command; Robot2RError if malformed."""
    own = EFFORT.read_floats(data)
    if own is None:
        ns, names, _p, _v, effort = decode_joint_state(data)
        check_joint_names(names)
        return (ns, *finite_pair(effort, 'effort'))
    if not (isfinite(own[1]) and isfinite(own[2])):
        raise _not_finite('effort', own[1], own[2])
    return own


def read_effort_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    """(stamp ns, (tau1, tau2)) from a serialised /effort_command; Robot2RError if malformed."""
    ns, a, b = read_effort_floats(data)
    return ns, (a, b)


def read_state_floats(data: bytes) -> tuple[int, float, float, float, float]:
    """(stamp ns, q1, q2, qd1, qd2) from a serialised /joint_states; Robot2RError if malformed."""
    if len(data) == _STATE_SIZE:  # JOINT_STATE.read_floats, written out: the hot path
        head, sec, nanosec, f0, q1, q2, f1, qd1, qd2, f2, _e1, _e2 = _STATE_UNPACK(data)
        if head == _HEADER and f0 == _STATE_F0 and f1 == _STATE_F1 and f2 == _STATE_F2:
            if not (isfinite(q1) and isfinite(q2)):
                raise _not_finite('position', q1, q2)
            if not (isfinite(qd1) and isfinite(qd2)):
                raise _not_finite('velocity', qd1, qd2)
            return sec * NS_PER_S + nanosec, q1, q2, qd1, qd2
    ns, names, position, velocity, _e = decode_joint_state(data)
    check_joint_names(names)
    return (ns, *finite_pair(position, 'position'), *finite_pair(velocity, 'velocity'))


def read_joint_state_raw(data: bytes):
    """(stamp ns, (q1, q2), (qd1, qd2)) from a serialised /joint_states."""
    ns, q1, q2, qd1, qd2 = read_state_floats(data)
    return ns, (q1, q2), (qd1, qd2)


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
        # the whole message as one Struct: header, stamp, the frame (with the padding
        # before the doubles) as one bytes field, the doubles
        self._fixed = self.prefix.tail + b'\x00' * _pad(self.prefix.length, 8)
        self.whole = struct.Struct(f'<4siI{len(self._fixed)}s{count}d')

    def encode(self, ns: int, *values: float) -> bytes:
        sec, nanosec = divmod(ns, NS_PER_S)
        return self.whole.pack(_HEADER, sec, nanosec, self._fixed, *values)

    def read_floats(self, data: bytes) -> tuple | None:
        """(stamp ns, *doubles) when ``data`` has exactly the layout :meth:`encode` writes,
        byte for byte but for the stamp and the doubles; None otherwise."""
        if len(data) != self._size:
            return None
        values = self.whole.unpack(data)
        if values[0] != _HEADER or values[3] != self._fixed:
            return None
        return (values[1] * NS_PER_S + values[2], *values[4:])

    def read_pair(self, data: bytes, what: str) -> tuple[int, float, float]:
        """(stamp ns, first, second double) of a message in frame base (or ''), both
        finite; Robot2RError naming ``what`` otherwise."""
        own = self.read_floats(data)
        if own is not None:
            ns, a, b = own[0], own[1], own[2]
            if not (isfinite(a) and isfinite(b)):
                raise _not_finite(what, a, b)
            return ns, a, b
        ns, frame, values = self.decode(data)
        check_frame(frame)
        return (ns, *finite_pair(values[:2], what))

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
_STATE_SIZE, _STATE_UNPACK, _STATE_PACK = JOINT_STATE._size, JOINT_STATE.whole.unpack, JOINT_STATE.whole.pack
_STATE_F0, _STATE_F1, _STATE_F2 = JOINT_STATE._fixed


def encode_state(ns: int, q1: float, q2: float, qd1: float, qd2: float, e1: float, e2: float) -> bytes:
    """/joint_states stamped ``ns``: position (q1, q2) rad, velocity (qd1, qd2) rad/s and
    effort (e1, e2) N m, floats (``JOINT_STATE.encode``, written out: the hot path)."""
    sec, nanosec = divmod(ns, NS_PER_S)
    return _STATE_PACK(_HEADER, sec, nanosec, _STATE_F0, q1, q2, _STATE_F1, qd1, qd2, _STATE_F2, e1, e2)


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


def read_point_floats(data: bytes) -> tuple[int, float, float]:
    """(stamp ns, x, y) m of a serialised /target_pose; Robot2RError if malformed."""
    return POSE.read_pair(data, 'target position')


def read_velocity_floats(data: bytes) -> tuple[int, float, float]:
    """(stamp ns, x, y) m/s of a serialised /target_twist (linear); Robot2RError if malformed."""
    return TWIST.read_pair(data, 'target velocity')


def read_force_floats(data: bytes) -> tuple[int, float, float]:
    """(stamp ns, x, y) N of a serialised /contact/wrench (force); Robot2RError if malformed."""
    return WRENCH.read_pair(data, 'force')


def read_point_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    ns, x, y = POSE.read_pair(data, 'target position')
    return ns, (x, y)


def read_velocity_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    ns, x, y = TWIST.read_pair(data, 'target velocity')
    return ns, (x, y)


def read_force_raw(data: bytes) -> tuple[int, tuple[float, float]]:
    ns, x, y = WRENCH.read_pair(data, 'force')
    return ns, (x, y)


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
        def judge_clock(data: bytes) -> int | None:
            if len(data) != _AFTER_STAMP or data[:4] != _HEADER:
                return None
            sec, nanosec = _STAMP.unpack_from(data, 4)
            return sec * NS_PER_S + nanosec
        return judge_clock
    read, last = codec.read_floats, 1 + finite

    def judge(data: bytes) -> int | None:
        own = read(data)
        if own is None or not isfinite(sum(own[1:last])):
            return None   # another layout, or a double not finite (or so large their sum is not)
        return own[0]
    return judge
