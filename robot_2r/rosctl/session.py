"""One robot-2r-ros command's view of the ROS graph: a hidden node on ``ROS_DOMAIN_ID``,
an executor, bounded waits, and the one-line errors that name the domain.

The node is hidden (``_robot_2r_ros_<pid>``: ``node list`` leaves it out, as ``ros2``'s
own ``_ros2cli_<pid>``), has no ``/rosout`` and no parameter services, and joins the domain
as :func:`robot_2r.domain.user_context` does (discovery on this machine unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise, the suite's Fast DDS profile). Ctrl-C
and SIGTERM set :attr:`Session.stopped`, which every wait here looks at.
"""
from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable

from robot_2r.errors import Robot2RError

__all__ = ['LIST_WAIT', 'LOOKUP_WAIT', 'NotFound', 'Session', 'Stopped', 'absolute_name']

LIST_WAIT = 1.0     # s of discovery before a list is printed (ros2's --spin-time: 0.5)
LOOKUP_WAIT = 5.0   # s at most to wait for a named node or topic to appear


class NotFound(Robot2RError):
    """A node, topic or parameter the user named is not there (exit 1)."""


class Stopped(Robot2RError):
    """Ctrl-C or SIGTERM came while waiting for the graph or an answer (exit 130)."""


def absolute_name(name: str) -> str:
    """``name`` with a leading slash, as ros2 takes node and topic names (the command's
    node is in the root namespace): ``plant`` -> ``/plant``."""
    return name if name.startswith('/') else '/' + name


class Session:
    """A hidden node on the user's domain, with its executor, until :meth:`close`.

    ``use_sim_time``: the node's clock follows ``/clock`` (what ``ros2 ... -s`` does).
    """

    def __init__(self, *, use_sim_time: bool = False):
        import rclpy
        from rclpy.parameter import Parameter

        from robot_2r.domain import user_context
        from robot_2r.nodes.base import make_executor
        self.stopped = threading.Event()
        self._old = {}
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        self.context, self.domain_id = user_context()
        self.node = rclpy.create_node(
            f'_robot_2r_ros_{os.getpid()}', context=self.context, enable_rosout=False,
            start_parameter_services=False,
            parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self._started = time.monotonic()

    def _on_signal(self, _signum, _frame) -> None:
        self.stopped.set()

    def close(self) -> None:
        """Leave the domain now (the participant goes at once, not when collected)."""
        import rclpy
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.context.destroy()
        for s, handler in self._old.items():
            signal.signal(s, handler)

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- waiting ----------------------------------------------------------------------------

    def spin_until(self, predicate: Callable[[], bool], timeout: float | None) -> bool:
        """Spin until ``predicate()`` holds, ``timeout`` s of wall time pass (None: no
        limit) or Ctrl-C; whether it held."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not predicate():
            if self.stopped.is_set() or (deadline is not None and time.monotonic() >= deadline):
                return predicate()
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def wait(self, predicate: Callable[[], bool], timeout: float | None) -> bool:
        """:meth:`spin_until`, but Stopped when Ctrl-C ends the wait."""
        held = self.spin_until(predicate, timeout)
        if not held and self.stopped.is_set():
            raise Stopped('stopped by a signal')
        return held

    def discover(self, seconds: float) -> None:
        """Let discovery run until ``seconds`` after the session started."""
        self.wait(lambda: False, max(0.0, self._started + seconds - time.monotonic()))

    def call(self, future, timeout: float, what: str):
        """The result of a service call's ``future``, spinning up to ``timeout`` s;
        Robot2RError naming ``what`` when it does not come."""
        if not self.wait(future.done, timeout):
            raise Robot2RError(f'{what}: no answer within {timeout:g} s')
        if future.exception() is not None:
            raise Robot2RError(f'{what}: {future.exception()}')
        return future.result()

    # -- the graph --------------------------------------------------------------------------

    def node_names(self, include_hidden: bool = False) -> list[str]:
        """The full names of the nodes on the domain, sorted (hidden ones with
        ``include_hidden``), as ``ros2 node list`` gives them."""
        from rclpy.node import HIDDEN_NODE_PREFIX
        names = [ns.rstrip('/') + '/' + name for name, ns in self.node.get_node_names_and_namespaces()
                 if include_hidden or (name and not name.startswith(HIDDEN_NODE_PREFIX))]
        return sorted(names)

    def topic_types(self, include_hidden: bool = False) -> list[tuple[str, list[str]]]:
        """(topic, its types) on the domain, sorted by topic; hidden topics (a part of the
        name starting with ``_``) only with ``include_hidden``."""
        return sorted((name, list(types)) for name, types in self.node.get_topic_names_and_types()
                      if include_hidden or not any(p.startswith('_') for p in name.split('/')))

    def wait_for_node(self, name: str, timeout: float) -> str:
        """The absolute name of node ``name`` once discovery shows it (up to ``timeout``
        s); NotFound otherwise, naming the domain and where the runs are."""
        full = absolute_name(name)
        if not self.wait(lambda: full in self.node_names(include_hidden=True), timeout):
            raise NotFound(f'node {full} not found on ROS_DOMAIN_ID={self.domain_id}{self.hint()}')
        return full

    def wait_for_topic_types(self, topic: str, timeout: float) -> list[str]:
        """The message types of ``topic`` once discovery shows the topic (up to
        ``timeout`` s); NotFound otherwise."""
        found: list[str] = []

        def seen() -> bool:
            found[:] = next((types for name, types in self.topic_types(include_hidden=True)
                             if name == topic), [])
            return bool(found)
        if not self.wait(seen, timeout):
            raise NotFound(f'topic {topic} not found on ROS_DOMAIN_ID={self.domain_id}{self.hint()}')
        return list(found)

    def wait_for_topic(self, topic: str, timeout: float) -> str:
        """The one message type of ``topic`` once discovery shows the topic (up to
        ``timeout`` s); NotFound otherwise, Robot2RError when it carries several types."""
        found = self.wait_for_topic_types(topic, timeout)
        if len(found) > 1:
            raise Robot2RError(f'topic {topic} carries more than one type: {", ".join(found)}; '
                               'name the one to use')
        return found[0]

    def hint(self) -> str:
        """What to add to a not-found line: the nodes that are there, or, on a domain with
        none, the domains this machine's robot-2r-sim runs use."""
        from robot_2r.domain import running_runs
        nodes = self.node_names()
        if nodes:
            return f' (nodes there: {", ".join(nodes)})'
        runs = [f'ROS_DOMAIN_ID={domain} (pid {pid})' for domain, pid in running_runs()
                if domain != self.domain_id]
        if runs:
            return f'; no nodes there, robot-2r-sim runs on this machine on {", ".join(runs)}'
        return '; no nodes there (robot-2r-sim prints the ROS_DOMAIN_ID of its run as it starts)'
