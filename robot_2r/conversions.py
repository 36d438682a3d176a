"""Typed rclpy messages <-> numbers, for tools, tests and users' own nodes: builders
(``joint_state``, ``pose``, ...) that fill a message in place and readers (``read_effort``,
``read_point``, ...) that check one and return plain floats. Fields get Python floats and
lists, never numpy arrays (the suite runs its tests with ROS_PYTHON_CHECK_FIELDS=1).

Stamps are simulation time in integer ns; positions in m (frame ``base``), velocities in
m/s, forces in N, joint angles in rad, joint rates in rad/s, torques in N m. Inbound checks
raise :class:`Robot2RError` with a short reason, which a node logs (throttled), counts and
drops; nothing invalid reaches the model. The suite's own nodes use the raw CDR codecs of
:mod:`robot_2r.wire` on the lockstep hot path instead; both read and write the same fields
with the same checks (:func:`robot_2r.wire.check_frame`,
:func:`robot_2r.wire.check_joint_names`, :func:`robot_2r.wire.finite_pair`).
"""
from __future__ import annotations

from typing import Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from robot_2r.model.simtime import NS_PER_S
from robot_2r.topics import BASE_FRAME, JOINT_NAMES, TERM_NAMES
from robot_2r.wire import check_frame, check_joint_names, finite_pair

__all__ = ['clock', 'contact_state', 'effort', 'joint_state', 'new_joint_state', 'new_pose',
           'new_torque_terms', 'new_twist', 'new_vector3', 'new_wrench', 'pose', 'read_effort',
           'read_force', 'read_joint_state', 'read_point', 'read_velocity', 'set_stamp',
           'stamp_ns', 'torque_terms', 'twist', 'wrench']


def set_stamp(stamp: Time, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, NS_PER_S)


def stamp_ns(stamp: Time) -> int:
    return stamp.sec * NS_PER_S + stamp.nanosec


def clock(msg: Clock, ns: int) -> Clock:
    set_stamp(msg.clock, ns)
    return msg


def new_joint_state(names: Sequence[str] = JOINT_NAMES) -> JointState:
    msg = JointState()
    msg.name = list(names)
    return msg


def joint_state(msg: JointState, ns: int, q, qd, effort) -> JointState:
    """Fill a /joint_states message: q (rad), qd (rad/s), effort (N m)."""
    set_stamp(msg.header.stamp, ns)
    msg.position = [float(q[0]), float(q[1])]
    msg.velocity = [float(qd[0]), float(qd[1])]
    msg.effort = [float(effort[0]), float(effort[1])]
    return msg


def effort(msg: JointState, ns: int, tau) -> JointState:
    """Fill a JointState carrying efforts only (/effort_command, /plant/external_effort)."""
    set_stamp(msg.header.stamp, ns)
    msg.effort = [float(v) for v in tau]
    return msg


def torque_terms(msg: JointState, ns: int, tau_g, tau_f, tau_i) -> JointState:
    set_stamp(msg.header.stamp, ns)
    msg.effort = [float(tau_g[0]), float(tau_g[1]), float(tau_f[0]), float(tau_f[1]),
                  float(tau_i[0]), float(tau_i[1])]
    return msg


def new_torque_terms() -> JointState:
    return new_joint_state(TERM_NAMES)


def new_pose() -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = BASE_FRAME
    msg.pose.orientation.w = 1.0
    return msg


def pose(msg: PoseStamped, ns: int, p) -> PoseStamped:
    """Fill a /target_pose: position (m) in frame base, z = 0, identity orientation."""
    set_stamp(msg.header.stamp, ns)
    msg.pose.position.x = float(p[0])
    msg.pose.position.y = float(p[1])
    return msg


def new_twist() -> TwistStamped:
    msg = TwistStamped()
    msg.header.frame_id = BASE_FRAME
    return msg


def twist(msg: TwistStamped, ns: int, v) -> TwistStamped:
    set_stamp(msg.header.stamp, ns)
    msg.twist.linear.x = float(v[0])
    msg.twist.linear.y = float(v[1])
    return msg


def new_wrench() -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.frame_id = BASE_FRAME
    return msg


def wrench(msg: WrenchStamped, ns: int, force) -> WrenchStamped:
    """Fill a WrenchStamped with a planar force (N) on point C, frame base, no torque."""
    set_stamp(msg.header.stamp, ns)
    msg.wrench.force.x = float(force[0])
    msg.wrench.force.y = float(force[1])
    return msg


def new_vector3() -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.frame_id = BASE_FRAME
    return msg


def contact_state(msg: Vector3Stamped, ns: int, penetration: float, distance: float,
                  in_contact: bool) -> Vector3Stamped:
    """/contact/state: x = penetration (m), y = signed distance (m), z = 1 in contact else 0."""
    set_stamp(msg.header.stamp, ns)
    msg.vector.x = float(penetration)
    msg.vector.y = float(distance)
    msg.vector.z = 1.0 if in_contact else 0.0
    return msg


# Inbound --------------------------------------------------------------------------------

def read_effort(msg: JointState) -> tuple[float, float]:
    """(tau1, tau2) in N m from an /effort_command; raises Robot2RError if malformed."""
    check_joint_names(list(msg.name))
    return finite_pair(msg.effort, 'effort')


def read_joint_state(msg: JointState) -> tuple[tuple[float, float], tuple[float, float]]:
    """((q1, q2), (qd1, qd2)) from a /joint_states; raises Robot2RError if malformed."""
    check_joint_names(list(msg.name))
    return finite_pair(msg.position, 'position'), finite_pair(msg.velocity, 'velocity')


def read_force(msg: WrenchStamped) -> tuple[float, float]:
    """(fx, fy) in N from a WrenchStamped in frame base; raises Robot2RError if malformed."""
    check_frame(msg.header.frame_id)
    f = msg.wrench.force
    return finite_pair((f.x, f.y), 'force')


def read_point(msg: PoseStamped) -> tuple[float, float]:
    """(x, y) in m from a PoseStamped in frame base; raises Robot2RError if malformed."""
    check_frame(msg.header.frame_id)
    return finite_pair((msg.pose.position.x, msg.pose.position.y), 'target position')


def read_velocity(msg: TwistStamped) -> tuple[float, float]:
    """(vx, vy) in m/s from a TwistStamped in frame base; raises Robot2RError if malformed."""
    check_frame(msg.header.frame_id)
    return finite_pair((msg.twist.linear.x, msg.twist.linear.y), 'target velocity')
