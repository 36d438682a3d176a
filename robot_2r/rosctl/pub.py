"""``robot-2r-ros topic pub TOPIC TYPE [VALUES]``: publish a message, as ``ros2 topic pub``
does and prints.

    $ robot-2r-ros topic pub --once /robot_2r/note std_msgs/msg/String "data: hello"
    Waiting for at least 1 matching subscription(s)...
    publisher: beginning loop
    publishing #1: std_msgs.msg.String(data='hello')

VALUES is YAML, a mapping of the message's fields (default ``{}``: the message's
defaults); ``header: auto`` and a time field given as ``now`` are stamped at each
publish. ``--once`` (``-1``) publishes one and exits, ``--times N`` N of them at
``--rate`` Hz (default 1), without either it publishes until Ctrl-C. With ``--once`` or
``--times`` it first waits for a matching subscription (``-w N``: for N; up to
``--max-wait-time-secs``). QoS: ros2's ``default`` profile (reliable, volatile, keep last
10), ``--qos-*`` override.

A run's nodes take an input only from the publisher each is bound to (README "Running it
yourself"): a message published on one of them is dropped and counted as a stranger's,
never applied or recorded; on Jazzy, whose messages do not name their publisher, a
publisher on an input stops the run instead. Unlike ros2, the publisher's node is hidden
(``_robot_2r_ros_<pid>``) unless ``--node-name`` is given.
"""
from __future__ import annotations

import time

from robot_2r.errors import Robot2RError
from robot_2r.rosctl.session import Session, absolute_name

__all__ = ['publish']

WAIT_REPORT = 1.0   # s between "Waiting for ..." lines (ros2's)


def _values(text: str) -> dict:
    import yaml
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise Robot2RError(f'values: not YAML ({" ".join(str(err).split())})') from err
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise Robot2RError(f'values: the passed value needs to be a dictionary in YAML format, got {text!r}')
    return values


def _qos(reliability: str | None, durability: str | None, depth: int | None):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    qos = QoSProfile(depth=10 if depth is None else depth)   # rclpy's default: reliable, volatile
    if reliability:
        qos.reliability = ReliabilityPolicy.RELIABLE if reliability == 'reliable' else ReliabilityPolicy.BEST_EFFORT
    if durability:
        qos.durability = (DurabilityPolicy.TRANSIENT_LOCAL if durability == 'transient_local'
                          else DurabilityPolicy.VOLATILE)
    return qos


def publish(session: Session, topic: str, type_name: str, text: str, *, times: int = 0,
            rate: float = 1.0, print_nth: int = 1, wait_matching: int | None = None,
            max_wait: float | None = None, keep_alive: float = 0.1, qos: dict | None = None) -> int:
    """``topic pub``: ``times`` messages (0: until Ctrl-C), one every 1/``rate`` s, after
    ``wait_matching`` subscriptions matched (default 1 with ``times``, else 0); 0, or
    Robot2RError (exit 1) when none matched within ``max_wait`` s or a field does not fit."""
    from robot_2r.rosctl.msgyaml import fill_message
    from robot_2r.rosctl.topic import message_class
    topic = absolute_name(topic)
    msg_class = message_class(type_name)
    values = _values(text)
    msg = msg_class()
    try:
        stamps = fill_message(msg, values)
    except ValueError as err:
        raise Robot2RError(f'Failed to populate field: {err}') from None
    wanted = int(times != 0) if wait_matching is None else wait_matching
    if max_wait is not None and not wanted:
        raise Robot2RError('--max-wait-time-secs option is only effective with '
                           '--wait-matching-subscriptions, --once or --times')
    publisher = session.node.create_publisher(msg_class, topic, _qos(**(qos or {})))
    started = time.monotonic()
    while publisher.get_subscription_count() < wanted:
        print(f'Waiting for at least {wanted} matching subscription(s)...', flush=True)
        limit = WAIT_REPORT if max_wait is None else min(WAIT_REPORT, started + max_wait - time.monotonic())
        session.wait(lambda: publisher.get_subscription_count() >= wanted, max(0.0, limit))
        if max_wait is not None and time.monotonic() - started >= max_wait \
                and publisher.get_subscription_count() < wanted:
            raise Robot2RError(f'Timed out waiting for subscribers: Expected {wanted} subscribers '
                               f'but only got {publisher.get_subscription_count()} subscribers')
    print('publisher: beginning loop', flush=True)
    count = 0
    while not session.stopped.is_set():
        stamp = session.node.get_clock().now().to_msg()
        for setter in stamps:
            setter(stamp)
        count += 1
        if print_nth and count % print_nth == 0:
            print(f'publishing #{count}: {msg!r}\n', flush=True)
        publisher.publish(msg)
        if times and count >= times:
            break
        session.spin_until(lambda: False, 1.0 / rate)
    session.spin_until(lambda: False, keep_alive)   # time for the message to reach the wire
    return 0
