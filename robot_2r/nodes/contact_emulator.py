"""contact_emulator: the external object of Fig. 3.3b. Answers each /joint_states t_k with
the penalty force of the object on point C, /contact/wrench stamped t_k (a zero wrench out
of contact), and /contact/state (x = penetration m, y = signed distance m, z = 1 in
contact) unless publish_diagnostics is false. The object is published once, latched, as a
MarkerArray on /contact/markers."""
from __future__ import annotations

import math
from functools import partial

from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from robot_2r import config as cfg
from robot_2r import topics, wire
from robot_2r.errors import Robot2RError
from robot_2r.model.arm import end_effector_mobility, forward_kinematics, jacobian
from robot_2r.model.contact import Box, Disk, HalfPlane, contact_force
from robot_2r.model.simtime import step_ns
from robot_2r.nodes._common import (
    EndWithUpstream,
    LastAnswer,
    ReadyReporter,
    Rejections,
    StepClock,
    Strangers,
    declare_parameters,
)
from robot_2r.nodes.base import SuiteNode, run
from robot_2r.topics import DATA_QOS, LATCHED_QOS

NODE_NAME = 'contact_emulator'
WALL_SIZE = 2.0  # m, how much of a half-plane the marker shows


def object_marker(shape) -> Marker:
    """A marker of the object in frame base (a thin slab 5 cm deep in z)."""
    m = Marker()
    m.header.frame_id = topics.BASE_FRAME
    m.ns = 'contact_object'
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.z = 0.05
    m.color.r, m.color.g, m.color.b, m.color.a = 0.55, 0.55, 0.6, 0.8
    if isinstance(shape, HalfPlane):
        nx, ny = shape.normal
        m.type = Marker.CUBE
        m.scale.x, m.scale.y = WALL_SIZE, WALL_SIZE
        m.pose.position.x = float(shape.point[0] - nx * WALL_SIZE / 2)
        m.pose.position.y = float(shape.point[1] - ny * WALL_SIZE / 2)
        yaw = math.atan2(ny, nx)
        m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    elif isinstance(shape, Box):
        m.type = Marker.CUBE
        m.pose.position.x, m.pose.position.y = float(shape.center[0]), float(shape.center[1])
        m.scale.x, m.scale.y = 2.0 * float(shape.half_extents[0]), 2.0 * float(shape.half_extents[1])
    elif isinstance(shape, Disk):
        m.type = Marker.CYLINDER
        m.pose.position.x, m.pose.position.y = float(shape.center[0]), float(shape.center[1])
        m.scale.x = m.scale.y = 2.0 * float(shape.radius)
    return m


class ContactEmulator(SuiteNode):
    NODE_NAME = NODE_NAME

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(context=context, parameter_overrides=parameter_overrides)
        p = declare_parameters(self, NODE_NAME)
        self.arm = cfg.arm_parameters(p)
        self.shape = cfg.contact_shape(p)
        self.contact_params = cfg.contact_parameters(p)
        self.dt = p['dt']
        self.step_clock = StepClock(self)
        self.rejections = Rejections(self)
        self.answer = LastAnswer(step_ns(p['dt']))  # only the next step on the grid
        self.strangers = Strangers(self, [topics.JOINT_STATES])
        self.contact_steps = 0
        self.pub_wrench = self.create_publisher(WrenchStamped, topics.CONTACT_WRENCH, DATA_QOS)
        self.pub_state = (self.create_publisher(Vector3Stamped, topics.CONTACT_STATE, DATA_QOS)
                          if p['publish_diagnostics'] else None)
        self.pub_markers = self.create_publisher(MarkerArray, topics.CONTACT_MARKERS, LATCHED_QOS)
        self.pub_markers.publish(MarkerArray(markers=[object_marker(self.shape)]))
        source = self.create_subscription(JointState, topics.JOINT_STATES, self.on_state, DATA_QOS, raw=True)
        EndWithUpstream(self, source, lambda: self.answer.ns >= 0)
        self.ready = ReadyReporter(self, [pub for pub in (self.pub_wrench, self.pub_state) if pub],
                                   [topics.JOINT_STATES])

    def on_state(self, data: bytes) -> None:
        try:
            ns, q, qd = wire.read_joint_state_raw(data)
        except Robot2RError as err:
            self.rejections.reject(topics.JOINT_STATES, str(err))
            return
        if not self.answer.admit(ns, partial(self.rejections.reject, topics.JOINT_STATES)):
            return
        self.ready.stop()  # from the first step on; a no-op after it
        self.strangers.bind()
        self.step_clock.set(ns)
        jac = jacobian(q, self.arm)
        result = contact_force(forward_kinematics(q, self.arm), jac @ qd, self.shape,
                               self.contact_params, mobility=end_effector_mobility(q, self.arm),
                               dt=self.dt)
        self.contact_steps += result.in_contact
        answer = [(self.pub_wrench, wire.encode_wrench(ns, result.force))]
        if self.pub_state is not None:
            answer.append((self.pub_state, wire.encode_contact_state(
                ns, result.penetration, result.distance, result.in_contact)))
        self.answer.send(*answer)


def main(argv=None) -> int:
    return run(ContactEmulator, argv)


if __name__ == '__main__':
    raise SystemExit(main())
