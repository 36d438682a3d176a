"""Raw CDR of the suite's occasional messages: ``visualization_msgs/msg/MarkerArray`` (the
markers of robot_2r.nodes.markers) and ``std_msgs/msg/String`` (the parameter changes).
Pure ``struct``, as :mod:`robot_2r.wire` is for the hot topics, for the same reason the
bytes matter: a bag holds what was on the wire.

Published as typed messages, these carried whatever memory rmw's serialiser left in their
CDR padding (``rclpy.serialization.serialize_message`` skips the padding bytes, seen as
``elf``, ``he `` or ``ff ff ff`` after a string), and Fast DDS 2 (Jazzy) pads a sample
between processes to a multiple of 4 bytes where Fast DDS 3 (Kilted) and delivery in one
process do not (a 245-byte MarkerArray was 248 bytes in one bag and 245 in another). The
nodes publish these bytes instead, the same in every mode and on either distribution:
XCDR1 little-endian (encapsulation 00 01 00 00, options 0), every padding byte zero, and
the whole padded with zeros to a multiple of 4 bytes, as Fast DDS 2 pads it (its options
stay 0 too; every reader ignores trailing bytes). test/test_wire_markers.py checks them
against rclpy's own deserialisation.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

__all__ = ['encode_marker_array', 'encode_string']

_HEADER = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_IDS = struct.Struct('<iii')       # id, type, action
_POSE_SCALE = struct.Struct('<10d')  # position xyz, orientation xyzw, scale xyz
_COLOR = struct.Struct('<4f')
_POINT = struct.Struct('<3d')


class _Buffer:
    """CDR after the encapsulation header: each primitive aligned to its size relative to
    the byte after the header, with zero padding."""

    def __init__(self):
        self.data = bytearray(_HEADER)

    def align(self, size: int) -> None:
        self.data += bytes((4 - len(self.data)) % size)

    def u32(self, value: int) -> None:
        self.align(4)
        self.data += _U32.pack(value)

    def string(self, text: str) -> None:
        raw = text.encode() + b'\x00'
        self.u32(len(raw))
        self.data += raw

    def pack(self, fmt: struct.Struct, align: int, *values) -> None:
        self.align(align)
        self.data += fmt.pack(*values)

    def header(self, stamp, frame_id: str) -> None:
        self.pack(_STAMP, 4, stamp.sec, stamp.nanosec)
        self.string(frame_id)

    def finish(self) -> bytes:
        self.data += bytes(-len(self.data) % 4)
        return bytes(self.data)


def encode_string(text: str) -> bytes:
    """A std_msgs/msg/String holding ``text``, as the suite publishes it."""
    buf = _Buffer()
    buf.string(text)
    return buf.finish()


def encode_marker_array(markers: Sequence) -> bytes:
    """A visualization_msgs/msg/MarkerArray of ``markers`` (visualization_msgs/msg/Marker
    objects, as robot_2r.nodes.markers builds them), as the suite publishes it: every
    field of each marker, in the order of Marker.msg (Jazzy and Kilted alike)."""
    buf = _Buffer()
    buf.u32(len(markers))
    for m in markers:
        _marker(buf, m)
    return buf.finish()


def _marker(buf: _Buffer, m) -> None:
    buf.header(m.header.stamp, m.header.frame_id)
    buf.string(m.ns)
    buf.pack(_IDS, 4, m.id, m.type, m.action)
    p, o, s = m.pose.position, m.pose.orientation, m.scale
    buf.pack(_POSE_SCALE, 8, p.x, p.y, p.z, o.x, o.y, o.z, o.w, s.x, s.y, s.z)
    c = m.color
    buf.pack(_COLOR, 4, c.r, c.g, c.b, c.a)
    buf.pack(_STAMP, 4, m.lifetime.sec, m.lifetime.nanosec)
    buf.data.append(1 if m.frame_locked else 0)
    buf.u32(len(m.points))
    if m.points:
        buf.align(8)
        for point in m.points:
            buf.data += _POINT.pack(point.x, point.y, point.z)
    buf.u32(len(m.colors))
    for c in m.colors:
        buf.data += _COLOR.pack(c.r, c.g, c.b, c.a)
    buf.string(m.texture_resource)
    texture = m.texture  # sensor_msgs/CompressedImage: header, format, data
    buf.header(texture.header.stamp, texture.header.frame_id)
    buf.string(texture.format)
    buf.u32(len(texture.data))
    buf.data += bytes(texture.data)
    buf.u32(len(m.uv_coordinates))
    for uv in m.uv_coordinates:
        buf.data += struct.pack('<2f', uv.u, uv.v)
    buf.string(m.text)
    buf.string(m.mesh_resource)
    buf.string(m.mesh_file.filename)  # visualization_msgs/MeshFile: filename, data
    buf.u32(len(m.mesh_file.data))
    buf.data += bytes(m.mesh_file.data)
    buf.data.append(1 if m.mesh_use_embedded_materials else 0)
