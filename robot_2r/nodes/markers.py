"""The suite's markers for RViz / Foxglove (visualization_msgs), all in frame ``base``:
the contact object, the target ellipse and the arm (:func:`arm_markers`). Pure builders:
numbers in, messages out; stamps are simulation time (ns)."""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from visualization_msgs.msg import Marker

from robot_2r import topics
from robot_2r.model.arm import elbow_position, forward_kinematics
from robot_2r.model.contact import Box, Disk, HalfPlane
from robot_2r.model.simtime import NS_PER_S

__all__ = ['ARM_IDS', 'FORCE_SCALE', 'arm_markers', 'ellipse_marker', 'object_marker', 'stamp']

WALL_SIZE = 2.0       # m, how much of a half-plane the marker shows
FORCE_SCALE = 0.002   # m of arrow per N of contact force
ELLIPSE_POINTS = 120  # points of the ellipse's line strip (closed)
ARM_IDS = {'links': 0, 'joints': 1, 'target': 2, 'contact_force': 3}


def stamp(ns: int) -> Time:
    """A ROS Time of simulation time ``ns``."""
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def _marker(ns_name: str, kind: int, ns: int, rgba: tuple[float, float, float, float]) -> Marker:
    m = Marker()
    m.header.frame_id = topics.BASE_FRAME
    m.header.stamp = stamp(ns)
    m.ns = ns_name
    m.id = ARM_IDS.get(ns_name, 0)
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    return m


def _point(xy) -> Point:
    return Point(x=float(xy[0]), y=float(xy[1]), z=0.0)


def object_marker(shape, ns: int = 0) -> Marker:
    """A marker of the object in frame base (a thin slab 5 cm deep in z), stamped ``ns``."""
    m = _marker('contact_object', Marker.CUBE, ns, (0.55, 0.55, 0.6, 0.8))
    m.scale.z = 0.05
    if isinstance(shape, HalfPlane):
        nx, ny = shape.normal
        m.scale.x, m.scale.y = WALL_SIZE, WALL_SIZE
        m.pose.position.x = float(shape.point[0] - nx * WALL_SIZE / 2)
        m.pose.position.y = float(shape.point[1] - ny * WALL_SIZE / 2)
        yaw = math.atan2(ny, nx)
        m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    elif isinstance(shape, Box):
        m.pose.position.x, m.pose.position.y = float(shape.center[0]), float(shape.center[1])
        m.scale.x, m.scale.y = 2.0 * float(shape.half_extents[0]), 2.0 * float(shape.half_extents[1])
    elif isinstance(shape, Disk):
        m.type = Marker.CYLINDER
        m.pose.position.x, m.pose.position.y = float(shape.center[0]), float(shape.center[1])
        m.scale.x = m.scale.y = 2.0 * float(shape.radius)
    return m


def ellipse_marker(ellipse, ns: int = 0) -> Marker:
    """The target ellipse of eq. 3.12 as a closed LINE_STRIP (m), stamped ``ns``."""
    m = _marker('target_ellipse', Marker.LINE_STRIP, ns, (0.2, 0.6, 1.0, 0.8))
    m.scale.x = 0.004
    for i in range(ELLIPSE_POINTS + 1):
        phase = 2.0 * math.pi * i / ELLIPSE_POINTS
        m.points.append(_point((ellipse.ax * math.cos(phase) + ellipse.bx,
                                ellipse.ay * math.sin(phase) + ellipse.by)))
    return m


def arm_markers(ns: int, q, arm, target=None, force=None) -> list[Marker]:
    """The arm at state ``q`` (rad): the links A-B-C as one LINE_STRIP (A the base origin,
    B the elbow, C the tip, m), the joints as a SPHERE_LIST, the target p~ (m) as a SPHERE
    and the contact force (N) as an ARROW from C (FORCE_SCALE m per N); stamped ``ns``."""
    a, b, c = (0.0, 0.0), elbow_position(q, arm), forward_kinematics(q, arm)
    links = _marker('links', Marker.LINE_STRIP, ns, (0.9, 0.5, 0.1, 1.0))
    links.scale.x = 0.02
    links.points = [_point(a), _point(b), _point(c)]
    joints = _marker('joints', Marker.SPHERE_LIST, ns, (0.2, 0.2, 0.2, 1.0))
    joints.scale.x = joints.scale.y = joints.scale.z = 0.04
    joints.points = [_point(a), _point(b), _point(c)]
    out = [links, joints]
    if target is not None:
        dot = _marker('target', Marker.SPHERE, ns, (0.1, 0.4, 1.0, 1.0))
        dot.pose.position = _point(target)
        dot.scale.x = dot.scale.y = dot.scale.z = 0.03
        out.append(dot)
    if force is not None:
        arrow = _marker('contact_force', Marker.ARROW, ns, (0.9, 0.1, 0.1, 1.0))
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.01, 0.02, 0.02  # shaft, head diameters
        arrow.points = [_point(c), _point((c[0] + FORCE_SCALE * force[0], c[1] + FORCE_SCALE * force[1]))]
        out.append(arrow)
    return out
