"""robot-2r-view: a recorded run, or a running one, in the browser.

    robot-2r-view bags/contact_wall          # play a bag: play, pause, speed, time slider
    ROS_DOMAIN_ID=98 robot-2r-view           # watch the run on that domain (watching only)

A bag is played without ROS (robot_2r.view.player). With no bag and ROS_DOMAIN_ID set,
robot-2r-view joins that domain as an outside node with best-effort readers of
/joint_states, /target_pose, /effort_command and /contact/wrench (depth 1): a best-effort
reader never holds a writer, so the run is never slowed or stalled by it (an in-process
run does write its topics to DDS once an outside reader is matched); what the page shows
is the latest sample at most 30 times a second. The page's address is printed; Ctrl-C
closes it.

Exit codes: 0 closed with Ctrl-C; 2 a bad argument, a port in use, or something that is
not a bag, in one line (``robot-2r-view: error: ...``).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import threading

from robot_2r.arguments import Parser, plain_help, say
from robot_2r.errors import Robot2RError
from robot_2r.view.page import DEFAULT_HOST, DEFAULT_PORT

__all__ = ['main']


def _parser() -> Parser:
    paragraphs = __doc__.split('\n\n')
    parser = Parser(prog='robot-2r-view', description=plain_help(paragraphs[0]),
                     epilog=plain_help('\n\n'.join(paragraphs[1:])), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', nargs='?', help='the bag folder (or its .mcap) to play; none: watch ROS_DOMAIN_ID')
    parser.add_argument('--port', type=int, default=DEFAULT_PORT, help=f'the page\'s port (default {DEFAULT_PORT})')
    parser.add_argument('--host', default=DEFAULT_HOST, help=f'the address to serve on (default {DEFAULT_HOST})')
    return parser


def _line(text: str) -> None:
    say('robot-2r-view', text)


def main(argv: list[str] | None = None) -> int:
    """robot-2r-view; returns the exit code (module doc)."""
    stop = threading.Event()
    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            args = _parser().parse_args(argv)
            if args.bag is not None:
                from robot_2r.view.player import Player
                shown = Player(args.bag, host=args.host, port=args.port)
            elif os.environ.get('ROS_DOMAIN_ID'):
                shown = Watcher(host=args.host, port=args.port)
            else:
                raise Robot2RError('name a bag to play, or set ROS_DOMAIN_ID to watch the run on that domain')
        except Robot2RError as err:
            _line(f'error: {err}')
            return 2
        _line(f'view on {shown.url} (Ctrl-C closes it)')
        try:
            while not stop.wait(0.2):
                pass
        finally:
            shown.close()
        return 0
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


class Watcher:
    """The page of a run on ROS_DOMAIN_ID, heard by best-effort readers (module doc); the
    configuration is the defaults' (an outside node cannot know the run's), the ellipse
    and object not drawn."""

    def __init__(self, *, host: str, port: int):
        from robot_2r import config as cfg
        from robot_2r.view.page import Page
        self.page = Page(cfg.arm_parameters(cfg.defaults()[cfg.SHARED]), host=host, port=port,
                         title=f'robot_2r: ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}')
        self.latest: dict[str, bytes] = {}
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._main, name='view-watcher', daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return self.page.url

    def _main(self) -> None:
        import rclpy
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from robot_2r import topics
        from robot_2r.domain import user_context
        from robot_2r.nodes.base import make_executor
        context, _domain = user_context()
        node = rclpy.create_node(f'_robot_2r_view_{os.getpid()}', context=context, enable_rosout=False,
                                 start_parameter_services=False)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        for msg_type, topic in ((JointState, topics.JOINT_STATES), (PoseStamped, topics.TARGET_POSE),
                                (JointState, topics.EFFORT_COMMAND), (WrenchStamped, topics.CONTACT_WRENCH)):
            node.create_subscription(msg_type, topic, lambda data, t=topic: self.latest.__setitem__(t, data), qos,
                                     raw=True)
        executor = make_executor(context)
        executor.add_node(node)
        last_state = None
        try:
            while not self._done.is_set():
                executor.spin_once(timeout_sec=1.0 / 30.0)
                state = self.latest.get(topics.JOINT_STATES)
                if state is not None and state is not last_state and self.page.clients():
                    last_state = state
                    self._show()
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.try_shutdown(context=context)
            context.destroy()

    def _show(self) -> None:
        from robot_2r import topics, wire
        from robot_2r.view.scene import Frame
        nan2 = (math.nan, math.nan)
        try:
            ns, q1, q2, qd1, qd2 = wire.read_state_floats(self.latest[topics.JOINT_STATES])
            pose = self.latest.get(topics.TARGET_POSE)
            target = wire.read_point_floats(pose)[1:] if pose is not None else nan2
            command = self.latest.get(topics.EFFORT_COMMAND)
            tau = wire.read_effort_floats(command)[1:] if command is not None else nan2
            wrench = self.latest.get(topics.CONTACT_WRENCH)
            force = wire.read_force_floats(wrench)[1:] if wrench is not None else None
        except Robot2RError:
            return   # a malformed or foreign sample: not drawn
        frame = Frame(k=-1, t=ns * 1e-9, q=(q1, q2), qd=(qd1, qd2), tau=tau, force=force, target=target,
                      ellipse=None, shape=None)
        self.page.show(frame, f't = {frame.t:.3f} s · watching ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}')

    def close(self) -> None:
        self._done.set()
        self._thread.join(timeout=3.0)
        self.page.stop()
