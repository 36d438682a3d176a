"""Fixtures of the node-level tests: real rclpy nodes over real topics, each test on its own
Context and ROS domain (``ros_context`` / ``executor`` of test/conftest.py).

* ``make_node(NodeClass, name=value, ...)`` builds one of the suite's nodes with those
  parameter overrides and adds it to the executor (or to ``spinner=`` another one).
* ``probe(name)`` builds a plain rclpy test node (:class:`Probe`) that publishes, listens and,
  when asked, publishes a fake readiness report on /robot_2r/ready.
* ``spin(predicate)`` spins a bounded number of times and fails the test if the predicate
  never held; ``spin_idle(n)`` spins exactly n times (a bounded chance for an unwanted
  message to show up, used only after a deterministic sync point).
"""
from __future__ import annotations

import json

import pytest


def _probe_class():
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from std_msgs.msg import String

    from robot_2r.topics import DATA_QOS, READY_QOS, READY_TOPIC

    class Probe(Node):
        """A plain test node: publishers, recording subscriptions, a fake readiness report."""

        def __init__(self, name: str, context):
            super().__init__(name, context=context)
            self.received: dict[str, list] = {}
            self.info: dict[str, list] = {}
            self.publishers_by_topic: dict[str, object] = {}
            self.subs: dict[str, object] = {}
            self._ready_timer = None

        def pub(self, topic: str, msg_type, qos=DATA_QOS):
            publisher = self.create_publisher(msg_type, topic, qos)
            self.publishers_by_topic[topic] = publisher
            return publisher

        def listen(self, topic: str, msg_type, qos=DATA_QOS, callback=None, raw=False,
                   with_info=False):
            """Record every message of ``topic``; call ``callback(msg)`` after recording it.
            Returns the list the messages land in. ``with_info`` also records each
            MessageInfo in ``self.info[topic]`` (the events executor cannot deliver it: use a
            SingleThreadedExecutor then)."""
            got = self.received.setdefault(topic, [])
            infos = self.info.setdefault(topic, [])

            def on_message(msg):
                got.append(msg)
                if callback is not None:
                    callback(msg)

            def on_message_info(msg, info):
                infos.append(info)
                on_message(msg)
            self.subs[topic] = self.create_subscription(
                msg_type, topic, on_message_info if with_info else on_message, qos, raw=raw)
            return got

        def report_ready(self, subscribes: list[str], name: str | None = None,
                         publishers: list | None = None) -> None:
            """Publish, every 20 ms, a readiness report in the format of common.ReadyReporter:
            the matched reader count of each of this node's publishers."""
            pubs = list(self.publishers_by_topic.values()) if publishers is None else publishers
            ready_pub = self.create_publisher(String, READY_TOPIC, READY_QOS)
            report_name = name or self.get_name()

            def report():
                ready_pub.publish(String(data=json.dumps({
                    'node': report_name,
                    'matched': {p.topic_name: p.get_subscription_count() for p in pubs},
                    'subscribes': list(subscribes)})))
            self._ready_timer = self.create_timer(0.02, report,
                                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
            report()

    return Probe


@pytest.fixture
def nodes(ros_context, executor):
    """Every node a test builds, removed and destroyed at teardown (closing what holds a
    file first). It asks for the context and executor so that it is torn down before them."""
    created = []   # (node, the executor it spins in)
    yield created
    for node, spinner in reversed(created):
        close = getattr(node, 'close', None)
        if close is not None:
            close()
        spinner.remove_node(node)
        node.destroy_node()


@pytest.fixture
def make_node(ros_context, executor, nodes):
    from rclpy.parameter import Parameter

    def make(cls, *, spinner=None, **params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        node = cls(context=ros_context, parameter_overrides=overrides)
        spinner = spinner or executor
        nodes.append((node, spinner))
        spinner.add_node(node)
        return node
    return make


@pytest.fixture
def probe(ros_context, executor, nodes):
    Probe = _probe_class()

    def make(name: str = 'probe', *, spinner=None):
        node = Probe(name, ros_context)
        spinner = spinner or executor
        nodes.append((node, spinner))
        spinner.add_node(node)
        return node
    return make


@pytest.fixture
def spin(executor):
    from robot_2r.testing import spin_until

    def run(predicate, max_spins: int = 2000, what: str = ''):
        assert spin_until(executor, predicate, max_spins=max_spins), \
            f'condition never held within {max_spins} spins: {what or predicate}'
    return run


@pytest.fixture
def spin_idle(executor):
    def run(n: int = 20):
        for _ in range(n):
            executor.spin_once(timeout_sec=0.005)
    return run


@pytest.fixture
def matched(executor):
    from robot_2r.testing import wait_matched

    def run(*endpoints, max_spins: int = 2000):
        assert wait_matched(executor, *endpoints, max_spins=max_spins), 'endpoints never matched'
    return run
