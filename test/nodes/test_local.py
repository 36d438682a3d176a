"""local: the suite's nodes of one Context deliver to each other through one queue, in
publish order and never re-entrantly, with the publisher's GID; DDS is written only while
a subscription off the bus is matched, and one that joins mid-run gets every message from
its match on, the very bytes the bus delivers."""
from __future__ import annotations

import sys

import pytest

pytest.importorskip('rclpy')

from std_msgs.msg import String  # noqa: E402

from robot_2r import topics, wire  # noqa: E402
from robot_2r.nodes.base import SuiteNode  # noqa: E402
from robot_2r.nodes.local import LocalPublisher, bus_of, enable  # noqa: E402
from robot_2r.testing import make_executor, spin_until  # noqa: E402
from robot_2r.topics import DATA_QOS  # noqa: E402

PING, PONG, SIDE = '/local_test/ping', '/local_test/pong', '/local_test/side'
ROUNDS = 300


def _depth() -> int:
    frame, n = sys._getframe(1), 0
    while frame is not None:
        frame, n = frame.f_back, n + 1
    return n


class Pinger(SuiteNode):
    """Publishes ping k (a Clock stamped k) and, in the same callback, side messages before
    and after it; publishes k + 1 once pong k is back."""

    NODE_NAME = 'local_pinger'

    def __init__(self, *, context=None, rounds: int = ROUNDS):
        super().__init__(context=context)
        self.rounds, self.k = rounds, 0
        self.ping = self.create_publisher(String, PING, DATA_QOS)
        self.side = self.create_publisher(String, SIDE, DATA_QOS)
        self.depths: list[int] = []
        self.sent: list[tuple[str, int]] = []
        self.create_subscription(String, PONG, self.on_pong, DATA_QOS, raw=True)

    def send(self) -> None:
        for topic, pub in ((SIDE, self.side), (PING, self.ping), (SIDE, self.side)):
            self.sent.append((topic, self.k))
            pub.publish(wire.encode_clock(self.k))

    def on_pong(self, data: bytes) -> None:
        self.depths.append(_depth())
        assert wire.decode_clock(data) == self.k
        self.k += 1
        if self.k < self.rounds:
            self.send()
        else:
            self.mark_finished()


class Echo(SuiteNode):
    """Answers ping k with pong k; records every message it hears, in order, and the
    stack depth of each callback and the GID each message names."""

    NODE_NAME = 'local_echo'

    def __init__(self, *, context=None):
        super().__init__(context=context)
        self.pong = self.create_publisher(String, PONG, DATA_QOS)
        self.heard: list[tuple[str, int]] = []
        self.depths: list[int] = []
        self.gids: set = set()
        self.create_subscription(String, PING, self.on_ping, DATA_QOS, raw=True)
        self.create_subscription(String, SIDE, self.on_side, DATA_QOS, raw=True)

    def on_ping(self, data: bytes, info) -> None:
        self.depths.append(_depth())
        self.gids.add(info['publisher_gid']['data'])
        self.heard.append((PING, wire.decode_clock(data)))
        self.pong.publish(wire.encode_clock(wire.decode_clock(data)))

    def on_side(self, data: bytes) -> None:
        self.heard.append((SIDE, wire.decode_clock(data)))


@pytest.fixture
def pair(ros_context, executor):
    enable(ros_context)
    pinger, echo = Pinger(context=ros_context), Echo(context=ros_context)
    for node in (pinger, echo):
        executor.add_node(node)
    yield pinger, echo
    for node in (pinger, echo):
        executor.remove_node(node)
        node.destroy_node()


def test_delivers_in_publish_order_at_one_stack_depth_and_writes_no_dds(pair, executor, ros_context):
    pinger, echo = pair
    assert isinstance(pinger.ping, LocalPublisher) and isinstance(echo.pong, LocalPublisher)
    pinger.send()
    assert spin_until(executor, lambda: pinger.finished, max_spins=5000)
    # one queue: the pinger's three messages of a round in the order published, across topics
    assert echo.heard == pinger.sent
    # never from inside publish: every callback of the lockstep chain at the same depth
    assert len(set(pinger.depths)) == 1 and len(set(echo.depths)) == 1, (set(pinger.depths), set(echo.depths))
    # the publisher's GID, as the graph shows the pinger's writer
    graph = {bytes(i.endpoint_gid) for i in echo.get_publishers_info_by_topic(PING)}
    assert echo.gids == {pinger.ping.gid} and pinger.ping.gid in graph
    # no subscription off the bus: nothing written to DDS
    assert pinger.ping.written == pinger.side.written == echo.pong.written == 0
    bus = bus_of(ros_context)
    assert bus.delivered == 3 * ROUNDS + ROUNDS and bus.copies == 0


def test_an_outside_subscriber_gets_every_message_from_its_match_on(pair, executor, ros_context):
    """Another Context on the domain (another participant, as another process would be)
    subscribes mid-run: from the moment the writer has matched it, every message reaches
    it, the same bytes the bus delivers (padded as this DDS pads, with a String of odd
    length); the local subscription still takes each message once (DDS copies dropped)."""
    import rclpy
    from rclpy.node import Node
    from rclpy.serialization import serialize_message

    pinger, echo = pair
    got_local: list[bytes] = []
    echo.create_subscription(String, topics.PARAMETER_CHANGES, got_local.append, DATA_QOS, raw=True)
    pub = pinger.create_publisher(String, topics.PARAMETER_CHANGES, DATA_QOS)
    assert isinstance(pub, LocalPublisher)

    def publish(i: int) -> None:  # 9-15 bytes: typed (serialised for the bus) and raw in turn
        msg = String(data='x' * (i % 7 + 1))
        pub.publish(msg if i % 2 else serialize_message(msg))

    for i in range(20):
        publish(i)
        executor.spin_once(timeout_sec=0.01)
    assert spin_until(executor, lambda: len(got_local) == 20)
    assert pub.written == 0 and not pub.outside

    outside = rclpy.Context()
    rclpy.init(context=outside, domain_id=ros_context.get_domain_id())
    listener = Node('outside_listener', context=outside)
    other = make_executor(outside)
    heard: list[bytes] = []
    try:
        sub = listener.create_subscription(String, topics.PARAMETER_CHANGES, heard.append, DATA_QOS, raw=True)
        other.add_node(listener)
        i = 20
        while pub.get_subscription_count() < 2 or sub.get_publisher_count() < 1:  # the writer matched it
            publish(i)
            i += 1
            executor.spin_once(timeout_sec=0.01)
            other.spin_once(timeout_sec=0.01)
            assert i < 2000, 'the outside subscriber never matched'
        joined = i
        for _ in range(50):
            publish(i)
            i += 1
            executor.spin_once(timeout_sec=0.0)
        assert spin_until(other, lambda: len(heard) >= i - joined, max_spins=3000)
        assert spin_until(executor, lambda: len(got_local) == i)
        assert pub.outside and pub.written >= i - joined
        # every message from the join on (the writer may have matched it a few messages
        # before the reader said so), in order, byte for byte what the bus delivered
        assert i - joined <= len(heard) <= i - 20
        assert heard == got_local[i - len(heard):i]
        # the DDS copies reach the local reader too, and are dropped there
        assert spin_until(executor, lambda: bus_of(ros_context).copies > 0)
        assert len(got_local) == i
    finally:
        other.shutdown(timeout_sec=1.0)
        listener.destroy_node()
        rclpy.try_shutdown(context=outside)
        outside.destroy()
    # once it has gone, DDS is not written again
    assert spin_until(executor, lambda: pub.get_subscription_count() == 1, max_spins=2000)
    before = pub.written
    publish(0)
    assert pub.written == before and not pub.outside


def test_the_suite_binds_each_input_to_the_local_publishers_gid(suite, executor):
    """A run of the suite in the fixtures: each input of the plant and the controller is
    bound to the GID of the suite node's writer, as the graph shows it."""
    run = suite('contact_wall', duration=0.05, record=True)
    assert run.spin_until_done()
    nodes = run.nodes
    pairs = {(nodes['plant'], topics.EFFORT_COMMAND): nodes['impedance_controller'].pub_cmd,
             (nodes['plant'], topics.CONTACT_WRENCH): nodes['contact_emulator'].pub_wrench,
             (nodes['impedance_controller'], topics.JOINT_STATES): nodes['plant'].pub_state,
             (nodes['impedance_controller'], topics.TARGET_POSE): nodes['trajectory_generator'].pub_pose,
             (nodes['bag_recorder'], topics.JOINT_STATES): nodes['plant'].pub_state}
    for (node, topic), pub in pairs.items():
        graph = {bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic(topic)}
        assert isinstance(pub, LocalPublisher) and pub.gid in graph, topic
        assert node.binding.bound[topic] == pub.gid, (node.get_name(), topic)
        assert pub.written == 0, topic  # nobody off the bus
    assert sum(nodes['plant'].rejections.counts.values()) == 0


def test_a_callbacks_exception_comes_out_of_the_executor_and_delivery_goes_on(pair, executor):
    """What a local subscription's callback raises is raised from the executor's spin, as
    a DDS callback's would be (not lost in the bus, not a crash), and the messages queued
    behind it are delivered when the executor is spun again."""
    pinger, echo = pair
    failing = []

    def on_side(data: bytes) -> None:
        failing.append(wire.decode_clock(data))
        if len(failing) == 1:
            raise RuntimeError('a failing callback')
    pinger.create_subscription(String, SIDE, on_side, DATA_QOS, raw=True)
    for k in range(3):
        pinger.side.publish(wire.encode_clock(k))
    with pytest.raises(RuntimeError, match='a failing callback'):
        spin_until(executor, lambda: False, max_spins=200)
    assert spin_until(executor, lambda: failing == [0, 1, 2])
    assert [k for topic, k in echo.heard if topic == SIDE] == [0, 1, 2]
