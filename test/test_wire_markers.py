"""robot_2r.wire_markers against rclpy's own (de)serialisation and the rosbags typestore's
(which writes zero padding): the same fields, zero padding, a multiple of 4 bytes."""
from __future__ import annotations

import pytest
from geometry_msgs.msg import Point
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

from robot_2r import wire_markers
from robot_2r.model.arm import ArmParameters
from robot_2r.model.contact import Box, Disk, HalfPlane
from robot_2r.model.trajectory import Ellipse
from robot_2r.msgtypes import typestore
from robot_2r.nodes.markers import arm_markers, ellipse_marker, object_marker

ARRAY = 'visualization_msgs/msg/MarkerArray'


def _every_field_set() -> Marker:
    """A marker with every field of Marker.msg away from its default."""
    m = object_marker(Box(center=(0.1, 0.2), half_extents=(0.05, 0.07)), 1_234_567_891)
    m.lifetime.sec, m.lifetime.nanosec = 3, 4
    m.frame_locked = True
    m.points = [Point(x=1.0, y=2.0, z=3.0), Point(x=-1.0, y=0.5, z=0.25)]
    m.colors = [ColorRGBA(r=0.5, g=0.25, b=0.125, a=1.0)]
    m.texture_resource = 'embedded://tex'
    m.texture.header.frame_id = 'cam'
    m.texture.header.stamp.sec = 7
    m.texture.format = 'png'
    m.texture.data = [1, 2, 3, 4, 5]
    m.uv_coordinates = [UVCoordinate(u=0.5, v=0.75)]
    m.text = 'hello'
    m.mesh_resource = 'package://x/mesh.dae'
    m.mesh_file.filename = 'mesh.dae'
    m.mesh_file.data = [9, 8, 7]
    m.mesh_use_embedded_materials = True
    return m


CASES = {
    'arm': arm_markers(5_000_000, (0.3, 0.4), ArmParameters(), (0.1, 0.5), (3.0, -4.0)),
    'arm without force': arm_markers(0, (0.3, 0.4), ArmParameters(), (0.1, 0.5)),
    'wall': [object_marker(HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0)))],
    'disk': [object_marker(Disk(center=(0.3, 0.3), radius=0.1), 17)],
    'ellipse': [ellipse_marker(Ellipse())],
    'every field': [_every_field_set(), _every_field_set()],
    'empty': [],
}


@pytest.mark.parametrize('case', CASES)
def test_marker_array_is_rclpys_message_with_zero_padding(case):
    markers = CASES[case]
    data = wire_markers.encode_marker_array(markers)
    theirs = serialize_message(MarkerArray(markers=markers))
    assert len(data) % 4 == 0 and len(data) - len(theirs) in range(4)
    assert data[len(theirs):] == bytes(len(data) - len(theirs))
    # the same fields as rclpy's own bytes (float32 colours rounded alike) ...
    assert deserialize_message(data, MarkerArray) == deserialize_message(theirs, MarkerArray)
    # ... and the very bytes the typestore writes, which pads with zeros
    store = typestore()
    zeroed = bytes(store.serialize_cdr(store.deserialize_cdr(theirs, ARRAY), ARRAY))
    assert data == zeroed + bytes(-len(zeroed) % 4)


@pytest.mark.parametrize('text', ['', 'a', 'ab', 'abc', '{"node": "plant", "name": "x"}', 'é ünïcode'])
def test_string_is_rclpys_message_padded_to_four(text):
    data = wire_markers.encode_string(text)
    assert len(data) % 4 == 0
    assert deserialize_message(data, String).data == text
    theirs = serialize_message(String(data=text))
    assert data[:len(theirs)] == theirs and data[len(theirs):] == bytes(len(data) - len(theirs))
