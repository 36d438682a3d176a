"""What the plant's first lockstep step waits for once t_0 is announced: the recorder's word
that the bag holds t_0 on every topic of the run (:class:`FirstDelivery`).

The start-up handshake (robot_2r.nodes.readiness) sees both ends of a match only between
the suite's own nodes: each reports how many readers its writers have matched. Of a writer
outside the suite (a Cyclone DDS controller, a user's rclpy node) it sees only the
reader's end: the recorder's reader has matched it. The writer's end can come later (its
participant has not yet taken in the reader's discovery data: a lost or late packet, a
busy process), and a reliable, volatile writer sends nothing to a reader it has not
matched. Its first answers then reached the plant but not the bag, the recorder never got
the topic's t_0, refused the rest (``stamp ... before the topic's first step``) and the run
failed with ``bag_recorder still missing messages``. No DDS API tells a reader whether a
remote writer has matched it; a sample received does. So a lockstep step from t_0 to t_1
is taken only once the recorder has reported (``"first"`` in its readiness report) that
it has written t_0 of each topic the run carries at t_0 and it records; until then the
plant announces t_0 again every 50 ms (its RESEND_FIRST) and every node answers the repeat
again, so a writer that matched late delivers t_0 with its next answer. From t_0 on, a
matched reliable writer loses nothing to the recorder.

A run without a recorder (none reported before the start) does not wait.
"""
from __future__ import annotations

from robot_2r import topics
from robot_2r.nodes.graph import writers_to_match

__all__ = ['RECORDER', 'FirstDelivery']

RECORDER = 'bag_recorder'  # the node whose readiness report says what the bag holds
_TARGETS = (topics.TARGET_POSE, topics.TARGET_TWIST)


class FirstDelivery:
    """Made by the plant at its lockstep start, from the readiness ``reports`` it has then
    (:attr:`robot_2r.nodes.readiness.Readiness.reports`, which keeps taking reports after
    the start): the topics whose t_0 the recorder must hold before the first step.

    Those are the recorder's per-step topics (its report's ``subscribes``) among the
    plant's own (``published``: its writers' topics), its ``inputs`` (their answers) and
    the target topics on which the graph of ``node`` shows a writer that a reader of the
    suite must match (:func:`~robot_2r.nodes.graph.writers_to_match`): every topic with a
    message stamped t_0 in a lockstep run."""

    def __init__(self, node, reports: dict[str, dict], *, published: list[str], inputs: list[str]):
        self._reports = reports
        report = reports.get(RECORDER)
        if report is None:  # no recorder in this run (or none that said so before the start)
            self.topics: list[str] = []
            return
        carried = set(published) | set(inputs)
        for topic in _TARGETS:
            if writers_to_match(node.get_publishers_info_by_topic(topic), topic, node.get_namespace()):
                carried.add(topic)
        self.topics = [t for t in report.get('subscribes', ()) if t in carried]

    def waiting_for(self) -> str | None:
        """None once the recorder has reported t_0 written on each of :attr:`topics`, else
        what is missing (``the recorder to hold t_0 of /effort_command``)."""
        if not self.topics:
            return None
        held = set(self._reports.get(RECORDER, {}).get('first', ()))
        missing = [t for t in self.topics if t not in held]
        return f'the recorder to hold t_0 of {", ".join(missing)}' if missing else None
