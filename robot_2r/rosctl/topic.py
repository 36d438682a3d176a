"""``robot-2r-ros topic list|info|echo|hz``, printed as ``ros2`` prints them.

    $ robot-2r-ros topic list -t
    /clock [rosgraph_msgs/msg/Clock]
    /joint_states [sensor_msgs/msg/JointState]
    ...
    $ robot-2r-ros topic info /effort_command
    Type: sensor_msgs/msg/JointState
    Publisher count: 1
    Subscription count: 2
    $ robot-2r-ros topic echo /joint_states --once
    header:
      stamp:
        sec: 2
        nanosec: 417000000
    ...
    ---
    $ robot-2r-ros topic hz /joint_states -s
    average rate: 1000.000
            min: 0.000s max: 0.002s std dev: 0.00045s window: 1001

(ros2 starts the second line of a rate with a tab.)

``echo`` subscribes with the message class of the topic's type (or the type given), best
effort, depth 5, unless every publisher is reliable and transient local (a latched topic:
then so is the echo, and the last message comes at once); ``--qos-*`` override. Unlike
``ros2 topic echo``, which reads a reliable topic reliably, a run's step topics are read
best effort: their writers keep every sample until each reliable reader has acknowledged
it, so an echo stopped with Ctrl-Z would hold them up, within seconds fail the plant's
publish and so the run. ``--qos-reliability reliable`` asks for every message all the same.

``hz`` (best effort, as ros2's) takes each message's arrival time on the node's clock,
wall time by default: a lockstep run's ``/joint_states`` then shows how fast the run goes
(1000 Hz times its real-time factor), and ``-s`` (``--use-sim-time``) counts in simulated
time, the ``/clock`` the plant publishes: 1000 Hz for ``dt`` = 1 ms. A rate is printed
every second of wall time until Ctrl-C.
"""
from __future__ import annotations

import math

from robot_2r.errors import Robot2RError
from robot_2r.rosctl.msgyaml import message_to_yaml
from robot_2r.rosctl.session import LIST_WAIT, Session, absolute_name

__all__ = ['HZ_WINDOW', 'RateWindow', 'echo', 'echo_qos', 'hz', 'message_class', 'topic_info', 'topic_list']

HZ_WINDOW = 10000   # messages in the rate window (ros2's default)
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'   # rmw's name for an endpoint whose node is not known yet


def topic_list(session: Session, *, spin_time: float, show_types: bool = False, count: bool = False,
               verbose: bool = False, include_hidden: bool = False) -> int:
    """``topic list``: the topics, one a line, sorted (``-t``: ``/topic [type]``; ``-c``:
    their number; ``-v``: published and subscribed topics with their counts)."""
    session.discover(spin_time)
    found = session.topic_types(include_hidden=include_hidden)
    if count:
        print(len(found))
    elif verbose:
        for publishers, title in ((True, 'Published topics:'), (False, 'Subscribed topics:')):
            lines = [title]
            for name, types in found:
                n = (session.node.count_publishers if publishers else session.node.count_subscribers)(name)
                role = 'publisher' if publishers else 'subscriber'
                if n:
                    lines.append(f' * {name} [{", ".join(types)}] {n} {role}{"s" if n > 1 else ""}')
            print('\n'.join(lines) + '\n')
    else:
        for name, types in found:
            print(f'{name} [{", ".join(types)}]' if show_types else name)
    return 0


def topic_info(session: Session, topic: str, *, wait: float, verbose: bool = False) -> int:
    """``topic info TOPIC``: its type and how many publishers and subscriptions it has;
    ``-v`` each endpoint (node, type hash, GID, QoS) as rclpy's TopicEndpointInfo prints
    it, which is what ros2 of the same distribution prints, a blank line after each. It
    lets discovery run LIST_WAIT s, then waits (up to ``wait`` s) for every endpoint's
    node name (rmw says ``_NODE_NAME_UNKNOWN_`` until its participant's names come)."""
    topic = absolute_name(topic)
    types = session.wait_for_topic_types(topic, wait)
    node = session.node
    session.discover(LIST_WAIT)   # the topic's other endpoints, not only its first one

    def named() -> bool:   # an endpoint whose participant's node names have not come yet
        infos = node.get_publishers_info_by_topic(topic) + node.get_subscriptions_info_by_topic(topic)
        return all(i.node_name != UNKNOWN_NODE for i in infos)
    session.wait(named, wait)
    end = '\n\n' if verbose else '\n'
    out = [f'Type: {types[0] if len(types) == 1 else types}', f'Publisher count: {node.count_publishers(topic)}']
    if verbose:
        out += [str(info) for info in node.get_publishers_info_by_topic(topic)]
    out.append(f'Subscription count: {node.count_subscribers(topic)}')
    if verbose:
        out += [str(info) for info in node.get_subscriptions_info_by_topic(topic)]
    print(end.join(out), end=end)
    return 0


def message_class(type_name: str):
    """The message class of ``type_name`` (``pkg/msg/Name``); Robot2RError when it is not installed."""
    from robot_2r import msgtypes
    try:
        return msgtypes.message_class(type_name)
    except (ValueError, ImportError, AttributeError) as err:
        raise Robot2RError(f'message type {type_name}: not installed here ({err})') from err


def echo_qos(session: Session, topic: str, *, reliability: str | None = None,
             durability: str | None = None, depth: int | None = None):
    """The QoS ``ros2 topic echo`` would subscribe ``topic`` with (see the module's
    docstring), with the user's ``--qos-*`` choices on top."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    qos = QoSProfile(history=qos_profile_sensor_data.history, depth=qos_profile_sensor_data.depth,
                     reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
    infos = session.node.get_publishers_info_by_topic(topic)
    if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos) \
            and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos):
        qos.reliability = ReliabilityPolicy.RELIABLE
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    if reliability:
        qos.reliability = ReliabilityPolicy.RELIABLE if reliability == 'reliable' else ReliabilityPolicy.BEST_EFFORT
    if durability:
        qos.durability = (DurabilityPolicy.TRANSIENT_LOCAL if durability == 'transient_local'
                          else DurabilityPolicy.VOLATILE)
    if depth is not None:
        qos.depth = depth
    return qos


def _field(msg, path: list[str], dotted: str):
    for name in path:
        try:
            msg = getattr(msg, name)
        except AttributeError as err:
            raise Robot2RError(f"--field {dotted}: invalid field '{name}' of {type(msg).__name__}") from err
    return msg


def echo(session: Session, topic: str, type_name: str | None, *, wait: float, once: bool = False,
         timeout: float | None = None, field: str | None = None, qos: dict | None = None,
         yaml_options: dict | None = None) -> int:
    """``topic echo TOPIC [TYPE]``: each message as YAML, then ``---``; ``--once`` the
    first only; ``--field a.b`` that field only; ``--timeout S`` stop after S s. 0, or 1
    when ``--once`` saw no message before ``--timeout``."""
    topic = absolute_name(topic)
    path = [p for p in (field or '').split('.') if p]
    if field is not None and not path:
        raise Robot2RError(f"--field: invalid field value '{field}'")
    type_name = type_name or session.wait_for_topic(topic, wait)
    msg_class = message_class(type_name)
    printed = [0]
    options = yaml_options or {}

    def on_message(msg) -> None:
        if once and printed[0]:
            return
        value = _field(msg, path, field) if path else msg
        if hasattr(value, 'get_fields_and_field_types'):
            print(message_to_yaml(value, **options), end='---\n', flush=True)
        else:
            print(value, end='\n---\n', flush=True)
        printed[0] += 1
    failed: list[Exception] = []  # raised here, not in the executor (which would only log it)

    def guarded(msg) -> None:
        try:
            if not failed:
                on_message(msg)
        except (Robot2RError, BrokenPipeError) as err:
            failed.append(err)
    session.node.create_subscription(msg_class, topic, guarded, echo_qos(session, topic, **(qos or {})))
    session.spin_until(lambda: bool(failed) or (once and printed[0] > 0), timeout)
    if failed:
        raise failed[0]
    if once and not printed[0] and not session.stopped.is_set():
        raise Robot2RError(f'topic {topic}: no message within {timeout:g} s')
    return 0


class RateWindow:
    r"""Arrival times of one topic's messages (ns on a clock) and the statistics ``ros2
    topic hz`` prints over the last ``window`` intervals: rate = 1 / mean interval,
    min, max and (population) standard deviation of the intervals.

    >>> w = RateWindow(window=3)
    >>> for t in (10_000_000, 20_000_000, 30_000_000, 50_000_000):
    ...     w.add(t)
    >>> w.line()
    'average rate: 75.000\n\tmin: 0.010s max: 0.020s std dev: 0.00471s window: 3'
    """

    def __init__(self, window: int = HZ_WINDOW):
        self.window = window
        self.last: int | None = None
        self.intervals: list[int] = []
        self.printed_at: int | None = None

    def add(self, now_ns: int) -> None:
        """One message arrived at ``now_ns``; a clock that went back (a replay looping,
        /clock restarting) starts the window over."""
        if now_ns == 0:   # no /clock yet (use_sim_time): nothing to count from
            return
        if self.last is None or now_ns < self.last:
            self.intervals = []
        else:
            self.intervals.append(now_ns - self.last)
            if len(self.intervals) > self.window:
                del self.intervals[0]
        self.last = now_ns

    def stats(self) -> tuple[float, float, float, float, int] | None:
        """(rate Hz, min s, max s, std dev s, window) or None without an interval."""
        n = len(self.intervals)
        if not n:
            return None
        mean = sum(self.intervals) / n
        std = math.sqrt(sum((x - mean) ** 2 for x in self.intervals) / n)
        return (1e9 / mean if mean > 0 else 0.0, min(self.intervals) * 1e-9,
                max(self.intervals) * 1e-9, std * 1e-9, n)

    def line(self) -> str | None:
        """ros2's two lines, or None when nothing arrived since the last ones printed."""
        stats = self.stats()
        if stats is None or self.last == self.printed_at:
            return None
        self.printed_at = self.last
        rate, low, high, std, n = stats
        return f'average rate: {rate:.3f}\n\tmin: {low:.3f}s max: {high:.3f}s std dev: {std:.5f}s window: {n}'


def _table(rows: list[tuple[str, tuple]]) -> str:
    """Several topics' statistics as ros2's table."""
    header = ('topic', 'rate', 'min_delta', 'max_delta', 'std_dev', 'window')
    cells = [(t, f'{r:.3f}', f'{lo:.3f}', f'{hi:.3f}', f'{sd:.5f}', str(n)) for t, (r, lo, hi, sd, n) in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(header)]
    lines = ['   '.join(h.center(w) for h, w in zip(header, widths)),
             '=' * (sum(widths) + 3 * (len(header) - 1))]
    lines += ['   '.join(c.ljust(w) for c, w in zip(row, widths)) for row in cells]
    return '\n'.join(lines) + '\n'


def hz(session: Session, topics: list[str], *, wait: float, window: int = HZ_WINDOW,
       wall_time: bool = False) -> int:
    """``topic hz TOPIC...``: the rate of each, every second of wall time until Ctrl-C;
    times from the node's clock (``-s``: simulated time), ``--wall-time`` the wall clock."""
    from rclpy.clock import Clock, ClockType
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    clock = Clock(clock_type=ClockType.SYSTEM_TIME) if wall_time else session.node.get_clock()
    topics = [absolute_name(t) for t in topics]
    windows = {t: RateWindow(window) for t in topics}
    # ros2's sensor-data QoS (best effort), with a deeper queue: a burst is counted, not dropped
    qos = QoSProfile(history=qos_profile_sensor_data.history, depth=1000,
                     reliability=qos_profile_sensor_data.reliability,
                     durability=qos_profile_sensor_data.durability)
    for topic in topics:
        msg_class = message_class(session.wait_for_topic(topic, wait))
        session.node.create_subscription(msg_class, topic,
                                         lambda _m, w=windows[topic]: w.add(clock.now().nanoseconds), qos)
        if len(topics) > 1:
            print(f'Subscribed to [{topic}]', flush=True)
    while not session.stopped.is_set():
        session.spin_until(lambda: False, 1.0)
        if len(topics) == 1:
            line = windows[topics[0]].line()
            if line:
                print(line, flush=True)
            continue
        rows = [(t, w.stats()) for t, w in windows.items()]
        rows = [(t, s) for t, s in rows if s is not None]
        if rows:
            print(_table(rows), flush=True)
    return 0
