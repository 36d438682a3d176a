"""Which endpoints of the ROS graph the plant's readiness counts: :func:`can_match` (an
endpoint that can ever match the suite's) and :func:`writers_to_match` (the writers a
reader of the suite must have matched before the first step). Pure functions of rclpy's
TopicEndpointInfo and the topic contract (robot_2r.topics)."""
from __future__ import annotations

from rclpy.qos import QoSCompatibility, qos_check_compatible
from rclpy.topic_endpoint_info import TopicEndpointTypeEnum

from robot_2r import topics
from robot_2r.nodes.binding import role_node
from robot_2r.topics import DATA_QOS, LATCHED_QOS

__all__ = ['can_match', 'writers_to_match']


def can_match(info, topic: str) -> bool:
    """Whether an endpoint of the ROS graph on ``topic`` (a TopicEndpointInfo) can ever
    match the suite's endpoints there: the contract's message type (robot_2r.topics) and a
    QoS that rclpy's check does not find incompatible with the contract's (a best-effort
    writer of a reliable topic, a transient-local reader of a volatile one never match).
    Another type or QoS on a topic never matches, so readiness cannot wait for it."""
    kind = topics.TYPES.get(topic)
    if kind is not None and info.topic_type != kind:
        return False
    ours = LATCHED_QOS if topic in topics.LATCHED_TOPICS else DATA_QOS
    if info.endpoint_type == TopicEndpointTypeEnum.PUBLISHER:
        verdict, _ = qos_check_compatible(info.qos_profile, ours)
    else:
        verdict, _ = qos_check_compatible(ours, info.qos_profile)
    return verdict != QoSCompatibility.ERROR


def writers_to_match(infos, topic: str, namespace: str = '/') -> list:
    """Of the graph's writers on ``topic`` (TopicEndpointInfo), those a reader of the suite
    must have matched before the first step: the ones that can match (:func:`can_match`)
    and, when the graph shows the suite node that publishes the topic (topics.PUBLISHES,
    in ``namespace``), only that node's. A stranger's writer (another node's, one whose
    node is not known yet, another vendor's participant) need not be matched then: the
    binding would drop its messages anyway (robot_2r.nodes.binding). Without that node
    every writer that can match counts (a user's own node in its place)."""
    found = [info for info in infos if can_match(info, topic)]
    name = role_node(topic, namespace)
    if name is None:
        return found
    ours = [info for info in found if f'{info.node_namespace.rstrip("/")}/{info.node_name}' == name]
    return ours or found
