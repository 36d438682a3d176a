"""What the plant's first lockstep step waits for: the ROS graph, and the reports the
suite's nodes publish on ``/robot_2r/ready`` (robot_2r.nodes.common.ReadyReporter).

A run starts only once every message of its first step will be delivered: reliable,
volatile DDS drops what a writer publishes before a reader has matched it. The plant reads
the graph (its own endpoints' matched counts, the endpoints the graph shows on each topic)
and each node's report of its own matched counts, and starts once nothing is missing
(:meth:`Readiness.waiting_for` returns None).
"""
from __future__ import annotations

import json

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.nodes.graph import can_match, writers_to_match

__all__ = ['Readiness']

# Contract inputs of the answering nodes: a reader of one of these with no writer would wait.
_ANSWER_INPUTS = (topics.TARGET_POSE, topics.TARGET_TWIST)


class Readiness:
    """The start-up handshake of ``node`` (the plant): its ``inputs`` (subscriptions),
    its ``publishers`` (``state`` among them, which must reach at least one reader), the
    nodes of ``expect_nodes`` whose reports must come; ``lockstep``: whether inputs and
    the targets' writers are waited for (free-running, the watchdog covers for them).
    A report that is not one is counted by ``rejections``.

    Attributes:
        reports: the latest report of each node, by node name (cleared at the start).
    """

    def __init__(self, node, *, inputs: list, publishers: list, state, expect_nodes: list[str],
                 lockstep: bool, rejections):
        self._node, self._inputs, self._publishers, self._state = node, inputs, publishers, state
        self.expect_nodes = list(expect_nodes)
        self._lockstep, self._rejections = lockstep, rejections
        self.reports: dict[str, dict] = {}

    def on_report(self, msg) -> None:
        """A std_msgs/String on ``/robot_2r/ready``: a node's report, as JSON."""
        try:
            report = json.loads(msg.data)
            self.reports[report['node']] = report
        except (ValueError, KeyError, TypeError):
            self._rejections.reject(topics.READY_TOPIC, 'not a readiness report')

    def waiting_for(self) -> str | None:
        """What the first step still waits for (None: ready), read from the ROS graph.

        Ready when each input (``/effort_command``, and ``/contact/wrench`` with contact)
        has a writer matched to the plant, each of the plant's writers has matched every
        reader the graph shows on its topic (at least one on ``/joint_states``), every
        target topic someone reads has a writer, and each node of ``expect_nodes`` has
        reported on ``/robot_2r/ready`` that its own endpoints match what the graph shows;
        started by hand, with no node expected, so must every suite node that has reported
        (a reader the plant's graph does not show yet still holds the start).
        The graph's endpoints counted are those that can match the suite's
        (:func:`can_match`: a writer of another type or an incompatible QoS would be
        waited for in vain) and, of the writers, the suite node's own when the graph
        shows it (:func:`writers_to_match`).
        Nothing but the first is asked of a node outside the suite; a sample it still
        misses is covered by announcing t_0 again (the plant's RESEND_FIRST)."""
        node = self._node
        for sub in self._inputs if self._lockstep else ():
            if sub.get_publisher_count() < 1:
                return f'a publisher on {sub.topic_name}'
        reported = self._reported_readers()
        for pub in self._publishers:
            topic = pub.topic_name
            matched = pub.get_subscription_count()
            readers = max(self._readers(topic, matched), reported.get(topic, 0), int(pub is self._state))
            if matched < readers:
                return f'{topic} to reach its {readers} readers'
        for topic in _ANSWER_INPUTS if self._lockstep else ():
            if node.count_subscribers(topic) > 0 and node.count_publishers(topic) == 0:
                return f'a publisher on {topic}'
        missing = [n for n in self.expect_nodes if n not in self.reports]
        if missing:
            return f'a readiness report from {", ".join(missing)}'
        writers = self._reported_writers()
        for name in self._reporters():
            waits = self._report_waits(self.reports[name], reported, writers)
            if waits:
                return f'{name}: {waits}'
        return None

    def _reporters(self) -> list[str]:
        """The nodes whose readiness reports hold the start: ``expect_nodes`` (each must
        report); started by hand, told of none, every node of the suite that has reported."""
        if self.expect_nodes:
            return list(self.expect_nodes)
        return [n for n in self.reports if n in cfg.NODES]

    def _reported_writers(self) -> dict[str, set[str]]:
        """The writers (GIDs) per topic that our nodes' reports say are theirs."""
        writers: dict[str, set[str]] = {}
        for name in self._reporters():
            for topic, gids in self.reports.get(name, {}).get('writers', {}).items():
                writers.setdefault(topic, set()).update(gids)
        return writers

    def _reported_readers(self) -> dict[str, int]:
        """Readers per topic as our own nodes' reports tell (each lists what it reads) and
        the plant's inputs: a reader this process has not discovered yet still counts."""
        readers = {sub.topic_name: 1 for sub in self._inputs}
        for name in self._reporters():
            for topic in self.reports.get(name, {}).get('subscribes', ()):
                readers[topic] = readers.get(topic, 0) + 1
        return readers

    def _report_waits(self, report: dict, reported: dict[str, int], writers: dict[str, set[str]]) -> str | None:
        """What one of our nodes' reports shows unmatched against the graph (and against
        the readers the reports list, ``reported``, and the writers they name as theirs,
        ``writers``), or None. A reader must have matched as many writers as our nodes
        report on its topic (none but theirs is waited for: not another run's, a dead
        participant's or a stranger's of the same name), or, on a topic none of them
        writes, the graph's writers that it should match (:func:`writers_to_match`)."""
        for topic, matched in report.get('matched', {}).items():
            if matched < max(self._readers(topic, matched), reported.get(topic, 0)):
                return f'{topic} to reach its readers'
        for topic, heard in report.get('heard', {}).items():
            ours = writers.get(topic)
            if heard < (len(ours) if ours else self._writers(topic, heard)):
                return f'a match with the writers of {topic}'
        return None

    # The graph's endpoint lists cost ~20 times its counts (TopicEndpointInfo and QoS
    # objects a call): they are read only when the count alone would be waited for.
    def _readers(self, topic: str, matched: int) -> int:
        """Readers the graph shows on ``topic`` that a writer of the suite can match
        (:func:`can_match`); its plain count when ``matched`` reaches that."""
        count = self._node.count_subscribers(topic)
        if count <= matched:
            return count
        return sum(can_match(info, topic) for info in self._node.get_subscriptions_info_by_topic(topic))

    def _writers(self, topic: str, heard: int) -> int:
        """Writers the graph shows on ``topic`` that a reader of the suite must match
        (:func:`writers_to_match`); its plain count when ``heard`` reaches that."""
        node = self._node
        count = node.count_publishers(topic)
        if count <= heard:
            return count
        return len(writers_to_match(node.get_publishers_info_by_topic(topic), topic, node.get_namespace()))
