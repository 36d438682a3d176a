"""robot-2r-replay: republish a recorded bag on its topics in simulated time, and check a fresh
impedance_controller against the commands a bag recorded.

    robot-2r-replay bags/free                          # real time, /clock from the bag
    robot-2r-replay bags/wall --rate 4 --loop          # 4x real time, over and over (Ctrl-C)
    robot-2r-replay bags/wall --max-speed --topics /joint_states /target_pose
    robot-2r-replay bags/free --wait-for-subscribers 1 --topics /joint_states
    robot-2r-replay bags/wall --check-controller       # controller-in-the-loop regression

Replay (:mod:`robot_2r.replay.player`, a stand-in for ``ros2 bag play``): every message is
published as the raw CDR bytes the bag holds, in the bag's order, paced by the wall clock
(``--rate R`` times real time; ``--rate 0`` or ``--max-speed``: as fast as the subscribers
take them). ``/clock`` is republished from the bag, or synthesised from its timestamps when
it has none; ``--no-clock`` leaves it out. With ``--loop`` the bag starts over until Ctrl-C.
The replay runs on ROS_DOMAIN_ID (default 0) with discovery kept on this machine unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise, exactly as
``robot_2r.domain.ros_environment`` sets it up.

``--wait-for-subscribers N`` holds the first message until every replayed topic (except a
``/clock`` that was not asked for with ``--topics``) has N matched subscriptions; narrow the
topics with ``--topics`` to wait for a tool that listens to only some of them.

Controller check (``--check-controller``, alias ``--lockstep-controller``;
:mod:`robot_2r.replay.check`): a fresh impedance_controller, with the bag's parameters, on
a ROS domain of its own, fed the recorded states and targets in lockstep; every answer is
compared with the recorded one bit for bit.

Exit codes: 0 done (replay finished, every reliable subscriber acknowledged every message,
or stopped with Ctrl-C; the check found every answer identical); 1 the replay failed (a
subscriber stalled, or had not acknowledged everything 30 s after the last message) or the
check found a difference, a missing or an extra answer (or was interrupted); 2 bad
arguments or a path that is not a readable bag (one line on stderr).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence

import rclpy

from robot_2r.arguments import plain_help
from robot_2r.environment import check_ros
from robot_2r.errors import Robot2RError
from robot_2r.replay.bag import RecordedBag, open_bag
from robot_2r.replay.check import check_controller
from robot_2r.replay.player import FLUSH_TIMEOUT, BagReplayer, ReplaySummary
from robot_2r.testing import make_executor

__all__ = ['PROG', 'main']

PROG = 'robot-2r-replay'


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=plain_help(__doc__.split('\n\n')[0]),
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog='Exit codes: 0 done, 1 replay failed or the check '
                                            'found a difference, 2 bad arguments or bag.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 bag folder (or its .mcap)')
    parser.add_argument('--rate', type=float, default=1.0, metavar='R',
                        help='times real time (default 1; 0: as fast as possible)')
    parser.add_argument('--max-speed', action='store_true', help='as fast as possible (--rate 0)')
    parser.add_argument('--topics', nargs='+', metavar='T', help='replay only these topics '
                        '(/clock is added unless --no-clock)')
    parser.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    parser.add_argument('--loop', action='store_true', help='start over at the end, until Ctrl-C')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before the first message, wait until every replayed topic '
                             '(but an implicit /clock) has N matched subscriptions')
    parser.add_argument('--wait-timeout', type=float, default=None, metavar='S',
                        help='give up waiting for subscribers after S s (default: wait until Ctrl-C)')
    parser.add_argument('--check-controller', '--lockstep-controller', dest='check',
                        action='store_true',
                        help='replay states and targets into a fresh impedance_controller in '
                             'lockstep and compare its commands with the recorded ones')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    return parser


def _error(message: str) -> int:
    print(f'{PROG}: error: {message}', file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit code: 0 done, 1 the
    replay failed or the check found a difference, 2 bad arguments or bag."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help is 0, a usage error 2 (argparse printed it)
        return int(exc.code or 0)
    rate = 0.0 if args.max_speed else args.rate
    if not (rate >= 0 and math.isfinite(rate)):
        return _error(f'--rate: expected a finite number >= 0, got {args.rate:g}')
    if args.wait_for_subscribers < 0:
        return _error('--wait-for-subscribers: expected N >= 0')
    try:
        check_ros()
        bag = open_bag(args.bag)
    except Robot2RError as err:
        return _error(str(err))

    stop_event = threading.Event()

    def on_signal(_signum, _frame):
        stop_event.set()

    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if args.check:
            return _main_check(bag, args, stop_event)
        return _main_replay(bag, args, rate, stop_event)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def _main_check(bag: RecordedBag, args, stop_event) -> int:
    """--check-controller: the check's lines (or JSON); 0 if identical, else 1."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    last = [time.monotonic()]

    def progress(k: int, n: int) -> None:
        now = time.monotonic()
        if not args.quiet and now - last[0] > 2.0:
            last[0] = now
            print(f'  step {k} / {n}', file=sys.stderr, flush=True)
    try:
        result = check_controller(bag, stop=stop_event.is_set, progress=progress)
    except Robot2RError as err:
        return _error(str(err))
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        print(f'{PROG} --check-controller: {bag.path}')
        print('\n'.join(result.lines()))
    return 0 if result.identical else 1


def _main_replay(bag: RecordedBag, args, rate: float, stop_event) -> int:
    """Replay ``bag`` on ROS_DOMAIN_ID (default 0); the exit code."""
    started = _start_ros()
    if isinstance(started, int):
        return started
    context, domain_id = started
    executor = make_executor(context)
    replayer = None
    try:
        try:
            replayer = BagReplayer(bag, context=context, topic_names=args.topics,
                                   clock=not args.no_clock)
        except Robot2RError as err:
            return _error(str(err))
        executor.add_node(replayer)
        if not args.quiet:
            print(f'{PROG}: {bag.path}: {bag.message_count} messages, {bag.duration:.3f} s, '
                  f'rate {"max speed" if rate == 0 else f"{rate:g}"}, ROS_DOMAIN_ID={domain_id}'
                  + (f'; skipping {", ".join(replayer.skipped)}' if replayer.skipped else ''),
                  file=sys.stderr, flush=True)
        if args.wait_for_subscribers and not _wait_for_subscribers(replayer, executor, args,
                                                                   stop_event):
            return 1
        return _play(replayer, executor, args, rate, stop_event, domain_id)
    finally:
        executor.shutdown(timeout_sec=1.0)
        if replayer is not None:
            replayer.destroy_node()
        rclpy.try_shutdown(context=context)
        context.destroy()  # the participant goes now, not when collected


def _start_ros():
    """(an initialised rclpy Context on ROS_DOMAIN_ID, default 0, its domain id), with
    discovery and middleware as ``robot_2r.domain.ros_environment`` sets them; or the exit
    code 2 after a one-line error."""
    from robot_2r.domain import user_context
    try:
        return user_context()
    except Robot2RError as err:
        return _error(str(err))


def _wait_for_subscribers(replayer: BagReplayer, executor, args, stop_event) -> bool:
    """--wait-for-subscribers; False (after a line on stderr) if not matched in time."""
    if not args.quiet:
        print(f'  waiting for {args.wait_for_subscribers} subscriber(s) on '
              f'{", ".join(replayer.wait_topics)}', file=sys.stderr, flush=True)
    ok = replayer.wait_for_subscribers(executor, args.wait_for_subscribers,
                                       timeout_sec=args.wait_timeout, stop=stop_event.is_set)
    if not ok and not stop_event.is_set():
        print(f'{PROG}: error: --wait-for-subscribers: not matched after '
              f'{args.wait_timeout:g} s: {json.dumps(replayer.subscription_counts())}',
              file=sys.stderr)
        return False
    return True


def _play(replayer: BagReplayer, executor, args, rate: float, stop_event, domain_id: int) -> int:
    """Play the bag, print the summary (text or JSON); 0, or 1 if the replay failed."""
    failure = None
    try:
        # Nothing else lives in this process: no spinning between steps.
        summary = replayer.play(executor, rate=rate, loop=args.loop, stop=stop_event.is_set,
                                spins_per_step=0)
        if summary.acked is False:
            failure = (f'not every subscriber acknowledged every message within '
                       f'{FLUSH_TIMEOUT:g} s (counts of matched readers: '
                       f'{json.dumps(replayer.subscription_counts())})')
    except Robot2RError as err:
        failure = str(err)
        summary = ReplaySummary(bag=replayer.bag.path, counts=dict(replayer.counts),
                                clock_synthesized=replayer.synthesize_clock, wall_time=0.0,
                                sim_time=0.0, loops=0, rate=rate)
    summary.interrupted = summary.interrupted or stop_event.is_set()
    summary.domain_id = domain_id
    if args.json:
        print(json.dumps({**summary.as_dict(), 'failure': failure}))
    else:
        print('\n'.join(summary.lines()))
    if failure:
        print(f'{PROG}: replay failed: {failure}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
