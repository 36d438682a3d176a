"""contact_emulator: the external object of Fig. 3.3b. Answers each /joint_states t_k with
the penalty force of the object on point C, /contact/wrench stamped t_k (a zero wrench out
of contact), and /contact/state (x = penetration m, y = signed distance m, z = 1 in
contact) unless publish_diagnostics is false. The object is published once, latched, as a
MarkerArray on /contact/markers."""
from __future__ import annotations

from functools import partial

import numpy as np
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from robot_2r import config as cfg
from robot_2r import topics, wire
from robot_2r.errors import Robot2RError
from robot_2r.model.arm import end_effector_terms
from robot_2r.model.contact import contact_floats
from robot_2r.model.simtime import step_ns
from robot_2r.nodes.acks import AckPacer
from robot_2r.nodes.base import SuiteNode, run
from robot_2r.nodes.binding import Binding
from robot_2r.nodes.common import (
    EndWithUpstream,
    LastAnswer,
    ReadyReporter,
    Rejections,
    StepClock,
    declare_parameters,
)
from robot_2r.nodes.live import LiveParameters
from robot_2r.nodes.markers import object_marker
from robot_2r.topics import DATA_QOS, DATA_WRITER_QOS, LATCHED_QOS
from robot_2r.wire_markers import encode_marker_array

NODE_NAME = 'contact_emulator'


class ContactEmulator(SuiteNode):
    NODE_NAME = NODE_NAME

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(context=context, parameter_overrides=parameter_overrides)
        p = declare_parameters(self, NODE_NAME)
        self.arm = cfg.arm_parameters(p)
        self.shape, self.contact_params = self._physics(p)
        self.live = LiveParameters(self, NODE_NAME, p, self._physics)
        self.dt = p['dt']
        self.step_clock = StepClock(self)
        self.rejections = Rejections(self)
        self.answer = LastAnswer(step_ns(p['dt']))  # only the next step on the grid
        self._reject = partial(self.rejections.reject, topics.JOINT_STATES)
        self.binding = Binding(self, self.rejections)
        self.contact_steps = 0
        self._jac, self._qd, self._v = np.empty((2, 2)), np.empty(2), np.empty(2)  # J, qd, J qd of a step
        self.pub_wrench = self.create_publisher(WrenchStamped, topics.CONTACT_WRENCH, DATA_WRITER_QOS)
        self.pub_state = (self.create_publisher(Vector3Stamped, topics.CONTACT_STATE, DATA_WRITER_QOS)
                          if p['publish_diagnostics'] else None)
        self.pub_markers = self.create_publisher(MarkerArray, topics.CONTACT_MARKERS, LATCHED_QOS)
        self.pub_markers.publish(encode_marker_array([object_marker(self.shape)]))
        source = self.binding.subscribe(JointState, topics.JOINT_STATES, self.on_state, DATA_QOS)
        EndWithUpstream(self, source, lambda: self.answer.ns >= 0)
        pubs = [pub for pub in (self.pub_wrench, self.pub_state) if pub]
        if p['wait_for_readers']:
            self.answer.pace(AckPacer(self, pubs, step_ns(p['dt'])))
        self.ready = ReadyReporter(self, pubs, [topics.JOINT_STATES])

    @staticmethod
    def _physics(p: dict) -> tuple:
        """The object and the penalty law of flat parameters (Robot2RError if invalid)."""
        return cfg.contact_shape(p), cfg.contact_parameters(p)

    def _apply_live(self, ns: int) -> None:
        """A live change from step ``ns`` on; the object's marker is published again."""
        physics = self.live.take(ns)
        if physics is not None:
            self.shape, self.contact_params = physics
            self.pub_markers.publish(encode_marker_array([object_marker(self.shape, ns)]))

    def on_state(self, data: bytes) -> bool:
        """Answer the state of the next step (True); anything else is refused or, for a
        repeat of the last, answered again (False)."""
        try:
            ns, q1, q2, qd1, qd2 = wire.read_state_floats(data)
        except Robot2RError as err:
            self.rejections.reject(topics.JOINT_STATES, str(err))
            return False
        if not self.answer.admit(ns, self._reject):
            return False
        self.ready.stop()  # from the first step on; a no-op after it
        self.step_clock.set(ns)
        if self.live.armed:
            self._apply_live(ns)
        px, py, j11, j12, j21, j22, m11, m12, m22 = end_effector_terms(q1, q2, self.arm)
        # v = J qd as numpy's matrix product computes it (the monolithic loop's, to the bit),
        # into arrays made once
        jac, qd, v = self._jac, self._qd, self._v
        jac[0, 0], jac[0, 1], jac[1, 0], jac[1, 1], qd[0], qd[1] = j11, j12, j21, j22, qd1, qd2
        np.matmul(jac, qd, out=v)
        vx, vy = v.tolist()
        fx, fy, penetration, distance, in_contact, *_ = contact_floats(
            px, py, vx, vy, self.shape, self.contact_params, (m11, m12, m12, m22), self.dt)
        self.contact_steps += in_contact
        wrench = wire.encode_wrench(ns, (fx, fy))
        if self.pub_state is None:
            self.answer.send((self.pub_wrench, wrench))
        else:
            self.answer.send((self.pub_wrench, wrench), (self.pub_state, wire.encode_contact_state(
                ns, penetration, distance, in_contact)))
        return True


def main(argv=None) -> int:
    return run(ContactEmulator, argv)


if __name__ == '__main__':
    raise SystemExit(main())
