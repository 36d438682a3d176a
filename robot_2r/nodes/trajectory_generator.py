"""trajectory_generator: answers each /clock t_k with the target p~(t_k), v~(t_k) of
eq. 3.12 on /target_pose and /target_twist (frame base, stamped t_k); the ellipse, latched,
on /target_markers (again after a live change)."""
from __future__ import annotations

from functools import partial

from geometry_msgs.msg import PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray

from robot_2r import config as cfg
from robot_2r import topics, wire
from robot_2r.errors import Robot2RError
from robot_2r.model.simtime import seconds_from_ns, step_ns
from robot_2r.model.trajectory import target_floats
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
from robot_2r.nodes.markers import ellipse_marker
from robot_2r.topics import DATA_QOS, DATA_WRITER_QOS, LATCHED_QOS
from robot_2r.wire_markers import encode_marker_array

NODE_NAME = 'trajectory_generator'


class TrajectoryGenerator(SuiteNode):
    NODE_NAME = NODE_NAME

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(context=context, parameter_overrides=parameter_overrides)
        p = declare_parameters(self, NODE_NAME)
        self.ellipse = cfg.ellipse(p)
        self.live = LiveParameters(self, NODE_NAME, p, cfg.ellipse)
        self.step_clock = StepClock(self)
        self.rejections = Rejections(self)
        self.answer = LastAnswer(step_ns(p['dt']))  # only the next step on the grid
        self._reject = partial(self.rejections.reject, topics.CLOCK)
        self.binding = Binding(self, self.rejections)
        self.pub_pose = self.create_publisher(PoseStamped, topics.TARGET_POSE, DATA_WRITER_QOS)
        self.pub_twist = self.create_publisher(TwistStamped, topics.TARGET_TWIST, DATA_WRITER_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, topics.TARGET_MARKERS, LATCHED_QOS)
        self.pub_markers.publish(encode_marker_array([ellipse_marker(self.ellipse)]))
        source = self.binding.subscribe(Clock, topics.CLOCK, self.on_clock, DATA_QOS)
        EndWithUpstream(self, source, lambda: self.answer.ns >= 0)
        if p['wait_for_readers']:
            self.answer.pace(AckPacer(self, [self.pub_pose, self.pub_twist], step_ns(p['dt'])))
        self.ready = ReadyReporter(self, [self.pub_pose, self.pub_twist], [topics.CLOCK])

    @property
    def last_ns(self) -> int:
        """Stamp (ns) of the last /clock answered; -1 before the first."""
        return self.answer.ns

    def on_clock(self, data: bytes) -> bool:
        """Answer the next step's time (True); anything else is refused or, for a repeat
        of the last, answered again (False)."""
        try:
            ns = wire.decode_clock(data)
        except Robot2RError as err:
            self.rejections.reject(topics.CLOCK, str(err))
            return False
        if not self.answer.admit(ns, self._reject, noun='time'):
            return False
        self.ready.stop()  # from the first step on; a no-op after it
        self.step_clock.set(ns)
        if self.live.armed:
            self._apply_live(ns)
        px, py, vx, vy = target_floats(seconds_from_ns(ns), self.ellipse)
        self.answer.send((self.pub_pose, wire.encode_pose(ns, (px, py))),
                         (self.pub_twist, wire.encode_twist(ns, (vx, vy))))
        return True


    def _apply_live(self, ns: int) -> None:
        """A live change from step ``ns`` on; the ellipse's marker is published again."""
        ellipse = self.live.take(ns)
        if ellipse is not None:
            self.ellipse = ellipse
            self.pub_markers.publish(encode_marker_array([ellipse_marker(ellipse, ns)]))


def main(argv=None) -> int:
    return run(TrajectoryGenerator, argv)


if __name__ == '__main__':
    raise SystemExit(main())
