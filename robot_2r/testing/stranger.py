"""Test peers on a run's ROS domain, for tests and soaks: :class:`Peer` (a node spun by a
thread of its own) and :class:`Stranger` (a node flooding every input topic of a run with
messages no node may apply)."""
from __future__ import annotations

import json
import math
import threading

from robot_2r import topics, wire
from robot_2r.model.simtime import NS_PER_S

__all__ = ['Peer', 'Stranger']


class Peer:
    """A node of this process on a given ROS domain, spun by a thread of its own; a
    context manager (the thread runs inside the ``with``)."""

    def __init__(self, domain_id: int, name: str):
        import rclpy

        from robot_2r.fastdds import use_suite_profile
        from robot_2r.testing import make_executor
        use_suite_profile()
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        import rclpy
        self._stop.set()
        self._thread.join(timeout=10)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.context.destroy()  # the participant goes now, not when collected


class Stranger(Peer):
    """A node on a run's ROS domain that, from the run's first /clock on, floods every
    input topic of the run at ~1 kHz with messages no node may apply: impostors (messages
    the run's own nodes could have sent, in their very encoding, stamped with the run's
    current and next steps, /clock included), malformed ones (NaN, one or three values,
    other or no joint names, frame 'stranger'), stamps off the step grid, and well-formed
    ones up to ~8 s ahead. Only the publisher binding of the run's nodes
    (robot_2r.nodes.binding) tells an impostor from the run's own message. Its publishers
    appear only once the run has started (so the run's own start-up check sees no other
    run). Like the ClockWatcher of test_reliability it reports readiness, so a run that
    expects it (PARAMS) starts only once its /clock reader is matched: it floods from the
    first steps on. :attr:`sent` counts what it sent, :attr:`impostors` the impostors."""

    PARAMS = 'plant:\n  ros__parameters:\n    expect_nodes: [stranger]\n'

    def __init__(self, domain_id: int, *, duration_ns: int, dt_ns: int = 1_000_000,
                 only: tuple[str, ...] | None = None):
        """``only``: flood just these input topics (every one of the contract by default)."""
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        super().__init__(domain_id, 'stranger')
        self.duration_ns, self.dt_ns = duration_ns, dt_ns
        self.only = only
        self.now_ns = -1
        self.sent = self.impostors = 0
        self.pubs: dict = {}
        self._own_gids: dict[bytes, bool] = {}  # publisher GID -> whether it is its own
        self._i = 0
        from robot_2r.nodes.binding import with_message_info
        self.node.create_subscription(Clock, topics.CLOCK, with_message_info(self._on_clock), qos_profile_sensor_data)
        self.node.create_timer(0.001, self._flood)

        from std_msgs.msg import String

        from robot_2r.topics import READY_QOS, READY_TOPIC
        ready = self.node.create_publisher(String, READY_TOPIC, READY_QOS)
        report = String(data=json.dumps({'node': 'stranger', 'matched': {}, 'subscribes': [topics.CLOCK]}))
        self.node.create_timer(0.02, lambda: ready.publish(report))

    def _on_clock(self, msg, gid: bytes) -> None:
        own = self._own_gids.get(gid)
        if own is None:  # a publisher not seen before: its own, or the run's?
            own = self._own_gids[gid] = any(
                bytes(i.endpoint_gid) == gid and i.node_name == self.node.get_name()
                for i in self.node.get_publishers_info_by_topic(topics.CLOCK))
        if own:
            return  # its own impostor /clock
        ns = msg.clock.sec * NS_PER_S + msg.clock.nanosec
        # the run's /clock only: on the grid and near what it heard last (not its own)
        if ns % self.dt_ns == 0 and (self.now_ns < 0 and ns < self.duration_ns or 0 <= ns - self.now_ns <= 100 * self.dt_ns):
            self.now_ns = ns

    def _publishers(self) -> None:
        from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
        types = {topics.CLOCK: Clock, topics.JOINT_STATES: JointState, topics.TARGET_POSE: PoseStamped,
                 topics.TARGET_TWIST: TwistStamped, topics.EFFORT_COMMAND: JointState,
                 topics.CONTACT_WRENCH: WrenchStamped}
        self.types = types
        self.pubs = {t: self.node.create_publisher(cls, t, qos) for t, cls in types.items()
                     if self.only is None or t in self.only}

    # What a node of the run could send on each topic for step ns, in the suite's own
    # encoding (robot_2r.wire), with values of its own.
    _IMPOSTORS = {
        topics.CLOCK: lambda ns: wire.encode_clock(ns),
        topics.JOINT_STATES: lambda ns: wire.JOINT_STATE.encode(ns, (0.3, -0.3), (0.5, 0.5), (1.0, 1.0)),
        topics.TARGET_POSE: lambda ns: wire.encode_pose(ns, (0.6, 0.6)),
        topics.TARGET_TWIST: lambda ns: wire.encode_twist(ns, (0.5, -0.5)),
        topics.EFFORT_COMMAND: lambda ns: wire.EFFORT.encode_effort(ns, (5.0, -5.0)),
        topics.CONTACT_WRENCH: lambda ns: wire.encode_wrench(ns, (-20.0, 5.0)),
    }

    def _stamps(self) -> list[int]:
        now = self.now_ns
        return [now, now + self.dt_ns,                                  # the run's current and next step
                now + self.dt_ns // 2 + 1, now + 7_999_999_999 % (8 * NS_PER_S),   # off the grid
                now + 5 * NS_PER_S, now + 8 * NS_PER_S]            # far ahead, on the grid

    def _message(self, topic: str, ns: int, bad: int):
        """Malformed unless far ahead (>= 5 s past the run's time)."""
        msg = self.types[topic]()
        sec, nanosec = divmod(ns, NS_PER_S)
        if topic == topics.CLOCK:
            msg.clock.sec, msg.clock.nanosec = sec, nanosec
            return msg
        wellformed = ns >= self.now_ns + 5 * NS_PER_S
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.header.frame_id = 'stranger'
        if self.types[topic].__name__ == 'JointState':
            names, values = [(['joint1', 'joint2'], [math.nan, 0.0]), (['joint1'], [0.1]),
                             (['joint1', 'joint2', 'joint3'], [0.1, 0.2, 0.3]), (['a', 'b'], [0.1, 0.2]),
                             ([], [0.1, 0.2]), (['joint1', 'joint2'], [0.3, -0.3])][5 if wellformed else bad % 5]
            msg.name = names
            msg.position = values if topic == topics.JOINT_STATES else []
            msg.velocity = values if topic == topics.JOINT_STATES else []
            msg.effort = values
            return msg
        value = 0.3 if wellformed else math.nan if bad % 2 else 0.3
        if wellformed:
            msg.header.frame_id = 'base'
        if topic == topics.TARGET_POSE:
            msg.pose.position.x = value
        elif topic == topics.TARGET_TWIST:
            msg.twist.linear.x = value
        else:
            msg.wrench.force.x = value
        return msg

    def _flood(self) -> None:
        if self.now_ns < 0:
            return
        if not self.pubs:
            self._publishers()
        self._i += 1
        stamps = self._stamps()
        for topic, pub in self.pubs.items():
            # every other tick an impostor, at the run's current step and then its next
            if self._i % 2 == 0:
                pub.publish(self._IMPOSTORS[topic](stamps[(self._i // 2) % 2]))
                self.impostors += 1
            else:
                pub.publish(self._message(topic, stamps[self._i % len(stamps)], self._i))
            self.sent += 1
