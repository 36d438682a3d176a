"""impedance_controller: once it holds the state and the target stamped t_k, publishes
/effort_command tau = N(q) + b_hat qd + J^T (K (p~ - p) + D (v~ - v)) stamped t_k
(eqs. 3.9-3.11), and its diagnostics: F on /impedance_controller/force and the three torque
terms on /impedance_controller/torque_terms."""
from __future__ import annotations

from functools import partial

from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from sensor_msgs.msg import JointState

from robot_2r import config as cfg
from robot_2r import topics, wire
from robot_2r.errors import Robot2RError
from robot_2r.model.control import impedance_floats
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
    StepGate,
    declare_parameters,
)
from robot_2r.nodes.live import LiveParameters
from robot_2r.topics import DATA_QOS, DATA_WRITER_QOS

NODE_NAME = 'impedance_controller'


class ImpedanceController(SuiteNode):
    NODE_NAME = NODE_NAME

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(context=context, parameter_overrides=parameter_overrides)
        p = declare_parameters(self, NODE_NAME)
        self.arm = cfg.arm_parameters(p)
        self.gains = cfg.gains(p)
        self.live = LiveParameters(self, NODE_NAME, p, cfg.gains)
        self.step_clock = StepClock(self)
        self.rejections = Rejections(self)
        self.answered_ns = -1
        self.answer = LastAnswer()
        # Each input takes only the next step on the grid (or a repeat), on its own gate:
        # each input's stream runs 0, dt, 2 dt... even when free-running skips an answer.
        inputs = (topics.JOINT_STATES, topics.TARGET_POSE, topics.TARGET_TWIST)
        self.gates = {topic: StepGate(step_ns(p['dt'])) for topic in inputs}
        self._rejecters = {topic: partial(self.rejections.reject, topic) for topic in inputs}
        self.binding = Binding(self, self.rejections)
        self.state = None     # (ns, q1, q2, qd1, qd2)
        self.pose = None      # (ns, x, y) of p~
        self.twist = None     # (ns, x, y) of v~
        self.commands = 0
        self.pub_cmd = self.create_publisher(JointState, topics.EFFORT_COMMAND, DATA_WRITER_QOS)
        pubs = [self.pub_cmd]
        self.pub_force = self.pub_terms = None
        if p['publish_diagnostics']:
            self.pub_force = self.create_publisher(WrenchStamped, topics.CONTROLLER_FORCE, DATA_WRITER_QOS)
            self.pub_terms = self.create_publisher(JointState, topics.CONTROLLER_TERMS, DATA_WRITER_QOS)
            pubs += [self.pub_force, self.pub_terms]
        # Hot-path topics travel as raw CDR (see conversions): decoded and checked here,
        # from the one publisher each input is bound to (robot_2r.nodes.binding).
        source = self.binding.subscribe(JointState, topics.JOINT_STATES, self.on_state, DATA_QOS)
        EndWithUpstream(self, source, lambda: self.answered_ns >= 0)
        self.binding.subscribe(PoseStamped, topics.TARGET_POSE, self.on_pose, DATA_QOS)
        self.binding.subscribe(TwistStamped, topics.TARGET_TWIST, self.on_twist, DATA_QOS)
        if p['wait_for_readers']:
            self.answer.pace(AckPacer(self, pubs, step_ns(p['dt'])))
        self.ready = ReadyReporter(self, pubs, [topics.JOINT_STATES, topics.TARGET_POSE,
                                                topics.TARGET_TWIST])

    def _read(self, topic: str, read, data: bytes):
        """Decode and check a message: (ns, *values), or None if malformed or not the
        input's next step (counted), or a repeat."""
        try:
            values = read(data)
        except Robot2RError as err:
            self.rejections.reject(topic, str(err))
            return None
        ns = values[0]
        verdict = self.gates[topic].take(ns, self._rejecters[topic])
        if verdict == StepGate.NEXT:
            return values
        if verdict == StepGate.REPEAT and topic == topics.JOINT_STATES and ns == self.answered_ns:
            self.answer.resend()  # the plant re-announced a step whose answer went missing
        return None  # refused, or a target repeated with its clock: answered with the state above

    def on_state(self, data: bytes) -> bool:
        state = self._read(topics.JOINT_STATES, wire.read_state_floats, data)
        if state is None:
            return False
        self.state = state
        self.step_clock.set(state[0])
        self.try_answer()
        return True

    def on_pose(self, data: bytes) -> bool:
        pose = self._read(topics.TARGET_POSE, wire.read_point_floats, data)
        if pose is None:
            return False
        self.pose = pose
        self.try_answer()
        return True

    def on_twist(self, data: bytes) -> bool:
        twist = self._read(topics.TARGET_TWIST, wire.read_velocity_floats, data)
        if twist is None:
            return False
        self.twist = twist
        self.try_answer()
        return True

    def try_answer(self) -> None:
        state, pose, twist = self.state, self.pose, self.twist
        if state is None or pose is None or twist is None:
            return
        ns, q1, q2, qd1, qd2 = state
        if pose[0] != ns or twist[0] != ns:
            return
        if self.answered_ns < 0:
            self.ready.stop()
        if self.live.armed:
            gains = self.live.take(ns)
            self.gains = self.gains if gains is None else gains
        g1, g2, f1, f2, i1, i2, fx, fy, _px, _py, _vx, _vy = impedance_floats(
            q1, q2, qd1, qd2, pose[1], pose[2], twist[1], twist[2], self.arm, self.gains)
        self.answered_ns = ns
        self.state = self.pose = self.twist = None
        self.commands += 1
        # tau = tau_g + tau_f + tau_i (eq. 3.9), summed as impedance_control sums it
        command = wire.EFFORT.encode_floats(ns, g1 + f1 + i1, g2 + f2 + i2)
        if self.pub_force is None:
            self.answer.send((self.pub_cmd, command), ns=ns)
        else:
            self.answer.send((self.pub_cmd, command), (self.pub_force, wire.encode_wrench(ns, (fx, fy))),
                             (self.pub_terms, wire.TORQUE_TERMS.encode_floats(ns, g1, g2, f1, f2, i1, i2)), ns=ns)


def main(argv=None) -> int:
    return run(ImpedanceController, argv)


if __name__ == '__main__':
    raise SystemExit(main())
