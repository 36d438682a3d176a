"""arm_display: the arm for RViz / Foxglove. Every ``1 / (display_rate dt)`` steps of
simulation time it publishes, on /robot_2r/arm_markers, a MarkerArray in frame base
stamped t_k: the links A-B-C (one LINE_STRIP), the joints (SPHERE_LIST), the target p~,
and, with ``show_contact_force``, the contact force as an ARROW at C. The target ellipse
and the contact object are on their own latched topics (/target_markers,
/contact/markers): show all three in RViz or Foxglove. Every frame is built from messages
stamped with its step alone, so the recorded frames are the same in every run.

It only listens: no node waits for it, so it never holds up the lockstep. A display step
is published once its state, target and (when a contact emulator runs) wrench are in; a
step left incomplete when the next display step's state comes is skipped. The other
steps cost a stamp read (no decoding)."""
from __future__ import annotations

import struct

from geometry_msgs.msg import PoseStamped, WrenchStamped
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from robot_2r import config as cfg
from robot_2r import topics, wire
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import NS_PER_S, step_ns
from robot_2r.nodes.base import SuiteNode, run
from robot_2r.nodes.binding import Binding
from robot_2r.nodes.common import EndWithUpstream, ReadyReporter, Rejections, StepClock, StepGate, declare_parameters
from robot_2r.nodes.live import LiveParameters
from robot_2r.nodes.markers import arm_markers
from robot_2r.topics import DATA_QOS, DATA_WRITER_QOS
from robot_2r.wire_markers import encode_marker_array

NODE_NAME = 'arm_display'


def display_period_ns(p: dict) -> int:
    """Ns of simulation time between two displays: a whole number of steps, at least one."""
    dt_ns = step_ns(p['dt'])
    return dt_ns * max(1, round(NS_PER_S / (p['display_rate'] * dt_ns)))


class ArmDisplay(SuiteNode):
    NODE_NAME = NODE_NAME

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(context=context, parameter_overrides=parameter_overrides)
        p = declare_parameters(self, NODE_NAME)
        self.arm = cfg.arm_parameters(p)
        self.period_ns = display_period_ns(p)
        self.live = LiveParameters(self, NODE_NAME, p, display_period_ns)
        self.step_clock = StepClock(self)
        self.rejections = Rejections(self)
        self.frame: dict | None = None      # the display step being gathered
        self.targets: dict[int, object] = {}  # display steps' p~ and contact force, by stamp
        self.forces: dict[int, object] = {}
        self.show_force = p['show_contact_force']
        self.published = 0
        self.last_ns = -1
        self.gate = StepGate(step_ns(p['dt']))  # only the run's next step, as every node
        self.pub = self.create_publisher(MarkerArray, topics.ARM_MARKERS, DATA_WRITER_QOS)
        self.binding = Binding(self, self.rejections)  # each input from the run's publisher only
        source = self.binding.subscribe(JointState, topics.JOINT_STATES, self.on_state, DATA_QOS)
        self.binding.subscribe(PoseStamped, topics.TARGET_POSE, self.on_target, DATA_QOS)
        if self.show_force:
            self.binding.subscribe(WrenchStamped, topics.CONTACT_WRENCH, self.on_wrench, DATA_QOS)
        EndWithUpstream(self, source, lambda: self.last_ns >= 0)
        self.ready = ReadyReporter(self, [self.pub], [topics.JOINT_STATES, topics.TARGET_POSE])

    def on_state(self, data: bytes) -> bool:
        """The state of the run's next step (True), a display frame if on a display step."""
        try:
            ns = wire.stamp_from_cdr(data)
            q = wire.read_joint_state_raw(data)[1] if ns % self.period_ns == 0 else None
        except (Robot2RError, struct.error) as err:  # checked before it can move the gate
            self.rejections.reject(topics.JOINT_STATES, str(err) or 'malformed')
            return False
        if self.gate.take(ns, lambda why: self.rejections.reject(topics.JOINT_STATES, why)) != StepGate.NEXT:
            return False  # a repeat of a step already seen, or not the run's next step
        self.last_ns = ns
        self.ready.stop()
        self.step_clock.set(ns)
        if self.live.armed:
            period = self.live.take(ns)
            self.period_ns = self.period_ns if period is None else period
        if q is None or ns % self.period_ns:
            return True
        self.frame = {'ns': ns, 'q': q, 'target': self.targets.get(ns), 'force': self.forces.get(ns)}
        self.try_publish()
        return True

    def _keep(self, topic: str, read, data: bytes, kept: dict, key: str) -> bool:
        """A display step's target or wrench, by stamp (the last few kept; True): it may
        come before or after the step's state; others' stamps are not display steps."""
        try:
            ns = wire.stamp_from_cdr(data)
            if ns % self.period_ns:
                return False
            value = read(data)[1]
        except (Robot2RError, struct.error) as err:
            self.rejections.reject(topic, str(err) or 'malformed')
            return False
        kept[ns] = value
        while len(kept) > 4:
            kept.pop(next(iter(kept)))
        frame = self.frame
        if frame is not None and frame['ns'] == ns and frame[key] is None:
            frame[key] = value
            self.try_publish()
        return True

    def on_target(self, data: bytes) -> bool:
        return self._keep(topics.TARGET_POSE, wire.read_point_raw, data, self.targets, 'target')

    def on_wrench(self, data: bytes) -> bool:
        return self._keep(topics.CONTACT_WRENCH, wire.read_force_raw, data, self.forces, 'force')

    def try_publish(self) -> None:
        """Publish the gathered display step once all it waits for is in."""
        f = self.frame
        if f is None or f['target'] is None or (f['force'] is None and self.show_force):
            return
        self.frame = None
        ns = f['ns']
        markers = arm_markers(ns, f['q'], self.arm, f['target'], f['force'] if self.show_force else None)
        self.pub.publish(encode_marker_array(markers))  # zero padding, the same bytes everywhere
        self.published += 1


def main(argv=None) -> int:
    return run(ArmDisplay, argv)


if __name__ == '__main__':
    raise SystemExit(main())
