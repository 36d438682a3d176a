"""robot-2r-view: a recorded run, or a running one, in the browser.

    robot-2r-view bags/contact_wall          # play a bag: play, pause, speed, time slider
    ROS_DOMAIN_ID=98 robot-2r-view           # watch the run on that domain (watching only)

A bag is played without ROS (robot_2r.view.player). With no bag and ROS_DOMAIN_ID set,
robot-2r-view joins that domain as an outside node with best-effort readers of
/joint_states, /target_pose, /effort_command and /contact/wrench (depth 1): a best-effort
reader never holds a writer, so the run is never slowed or stalled by it (an in-process
run does write its topics to DDS once an outside reader is matched); the link lengths,
the target ellipse and the object are read from /plant, /trajectory_generator and
/contact_emulator over their parameter services (a node that is absent: not drawn), and
read again when /robot_2r/parameter_changes says they changed (robot_2r.view.watcher).
What the page shows is the latest sample at most 30 times a second. The page's address
is printed; Ctrl-C closes it.

Exit codes: 0 closed with Ctrl-C; 2 a bad argument, a port in use, or something that is
not a bag, in one line (``robot-2r-view: error: ...``).
"""
from __future__ import annotations

import argparse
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
                from robot_2r.view.watcher import Watcher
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
