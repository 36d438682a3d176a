"""robot-2r-ros: the ``ros2`` verbs a user of a run needs, for an environment without
ros2cli (the ROS wheels have none), spelled and printed as ``ros2``'s.

    robot-2r-ros node list
    robot-2r-ros node info /impedance_controller
    robot-2r-ros topic list -t
    robot-2r-ros topic info /effort_command -v
    robot-2r-ros topic echo /joint_states --once
    robot-2r-ros topic hz /joint_states -s
    robot-2r-ros topic pub --once /my_topic std_msgs/msg/String "data: hello"
    robot-2r-ros param list /impedance_controller
    robot-2r-ros param get /impedance_controller stiffness
    robot-2r-ros param describe /impedance_controller stiffness
    robot-2r-ros param set /impedance_controller stiffness "[0.0, 0.0, 0.0, 0.0]"
    robot-2r-ros param dump /impedance_controller

Every verb works on ROS_DOMAIN_ID (default 0), with discovery on this machine unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise, as a run's nodes do: robot-2r-sim prints the
ROS_DOMAIN_ID of its run as it starts (and writes it in its --run-file). With a sourced
ROS 2, ``ros2 <the same verb>`` does the same.

Exit codes: 0 done (echo, hz and pub: also when stopped with Ctrl-C); 1 a node, topic or
parameter not found, a parameter set refused (its reason on stderr), no message before
--timeout with --once, no answer from a node, a pub's values that do not fit its type or
no subscription before --max-wait-time-secs; 2 bad arguments or environment; 130
stopped by Ctrl-C (or SIGTERM) while still waiting for the graph or an answer. Every
failure is one line on stderr.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from robot_2r.errors import Robot2RError

__all__ = ['PROG', 'main']

PROG = 'robot-2r-ros'


def _discovery(parser: argparse.ArgumentParser, *, sim_time: bool = False) -> None:
    from robot_2r.rosctl.session import LIST_WAIT, LOOKUP_WAIT
    parser.add_argument('--spin-time', type=float, default=None, metavar='S',
                        help=f'seconds of discovery: a list waits this long (default {LIST_WAIT:g}), '
                             f'a named topic is waited for up to this long (default {LOOKUP_WAIT:g})')
    if sim_time:
        parser.add_argument('-s', '--use-sim-time', action='store_true',
                            help='the node\'s clock follows /clock (simulated time)')


def _node_arguments(parser: argparse.ArgumentParser) -> None:
    from robot_2r.rosctl.session import LOOKUP_WAIT
    parser.add_argument('node_name', help='name of the ROS node (e.g. /impedance_controller)')
    parser.add_argument('--timeout', metavar='N', type=float, default=LOOKUP_WAIT,
                        help='wait up to N s for the node to appear (default %(default)g)')


def _param_parsers(verbs) -> None:
    param = verbs.add_parser('param', help='a node\'s parameters').add_subparsers(dest='verb', required=True,
                                                                                metavar='VERB')
    p = param.add_parser('list', help='output a list of available parameters')
    p.add_argument('node_name', nargs='?', help='name of the ROS node (default: every node)')
    p.add_argument('--timeout', metavar='N', type=float, default=None, help='wait up to N s for the node')
    p.add_argument('--filter', metavar='REGEX', help='only parameters matching REGEX (Python re)')
    p.add_argument('--param-prefixes', nargs='+', default=[], metavar='PREFIX',
                   help='only parameters with these prefixes')
    p.add_argument('--param-type', action='store_true', help='print each parameter\'s type')
    _discovery(p)
    p = param.add_parser('get', help='get a parameter')
    _node_arguments(p)
    p.add_argument('parameter_name', help='name of the parameter')
    p.add_argument('--hide-type', action='store_true', help='print the value only')
    p = param.add_parser('describe', help='show descriptive information about declared parameters')
    _node_arguments(p)
    p.add_argument('parameter_names', nargs='+', help='names of the parameters')
    p = param.add_parser('set', help='set a parameter')
    _node_arguments(p)
    p.add_argument('parameter_name', help='name of the parameter')
    p.add_argument('value', help='value, as YAML: 5 an integer, 5.0 a double, "[0.0, 1.0]" a double array')
    p = param.add_parser('dump', help='print every parameter of a node as a ROS 2 parameter file (YAML)')
    _node_arguments(p)


def _topic_parsers(verbs) -> None:
    topic = verbs.add_parser('topic', help='topics').add_subparsers(dest='verb', required=True, metavar='VERB')
    p = topic.add_parser('list', help='output a list of available topics')
    p.add_argument('-t', '--show-types', action='store_true', help='also show each topic\'s type')
    p.add_argument('-c', '--count-topics', action='store_true', help='only the number of topics')
    p.add_argument('-v', '--verbose', action='store_true', help='publishers and subscribers of each')
    p.add_argument('--include-hidden-topics', action='store_true', help='hidden topics as well')
    _discovery(p)
    p = topic.add_parser('info', help='print information about a topic')
    p.add_argument('topic_name', help='topic to get info on (e.g. /effort_command)')
    p.add_argument('-v', '--verbose', action='store_true',
                   help='each publisher and subscription: node name and namespace, type, type hash, GID, QoS')
    _discovery(p)
    _pub_parser(topic)
    p = topic.add_parser('echo', help='output messages from a topic')
    p.add_argument('topic_name', help='topic to listen to (e.g. /joint_states)')
    p.add_argument('message_type', nargs='?', help='its type (e.g. sensor_msgs/msg/JointState); '
                   'default: the type the graph shows')
    p.add_argument('--once', action='store_true', help='print the first message received and exit')
    p.add_argument('--timeout', metavar='N', type=float, default=None, help='stop after N s')
    p.add_argument('--field', help='print only this field (a.b for a sub-field)')
    p.add_argument('--full-length', '-f', action='store_true', help='do not truncate arrays and strings')
    p.add_argument('--truncate-length', '-l', type=int, default=128, metavar='N',
                   help='truncate arrays and strings after N elements (default %(default)s)')
    p.add_argument('--no-arr', action='store_true', help='do not print array fields')
    p.add_argument('--no-str', action='store_true', help='do not print string fields')
    p.add_argument('--flow-style', action='store_true', help='print collections in flow style')
    p.add_argument('--qos-reliability', choices=('reliable', 'best_effort'))
    p.add_argument('--qos-durability', choices=('volatile', 'transient_local'))
    p.add_argument('--qos-depth', type=int, metavar='N')
    _discovery(p, sim_time=True)
    p = topic.add_parser('hz', help='print the average publishing rate')
    p.add_argument('topic_name', nargs='+', help='topics to listen to')
    p.add_argument('--window', '-w', dest='window_size', type=int, default=10000, metavar='WINDOW',
                   help='messages to average over (default %(default)s)')
    p.add_argument('--wall-time', action='store_true', help='measure in wall time whatever the node\'s clock')
    _discovery(p, sim_time=True)


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f'expected a number > 0, got {text}')
    return value


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'expected a whole number >= 0, got {text}')
    return value


def _pub_parser(topic) -> None:
    p = topic.add_parser('pub', help='publish a message to a topic')
    p.add_argument('topic_name', help='topic to publish to (e.g. /chatter)')
    p.add_argument('message_type', help='its type (e.g. std_msgs/msg/String)')
    p.add_argument('values', nargs='?', default='{}',
                   help='the message\'s fields, YAML (e.g. "data: hello"); default: the type\'s defaults')
    p.add_argument('-r', '--rate', metavar='N', type=_positive, default=1.0, help='Hz (default: 1)')
    p.add_argument('-p', '--print', metavar='N', dest='print_nth', type=int, default=1,
                   help='only print every N-th message published (default: 1)')
    once = p.add_mutually_exclusive_group()
    once.add_argument('-1', '--once', action='store_true', help='publish one message and exit')
    once.add_argument('-t', '--times', type=_count, default=0, help='publish this many and exit')
    p.add_argument('-w', '--wait-matching-subscriptions', type=_count, default=None, metavar='N',
                   help='wait for N matching subscriptions first (default 1 with --once or --times, else 0)')
    p.add_argument('--max-wait-time-secs', type=_positive, default=None, metavar='S',
                   help='wait for them at most S s')
    p.add_argument('--keep-alive', metavar='S', type=_positive, default=0.1,
                   help='stay S s after the last message (default: 0.1)')
    p.add_argument('--qos-reliability', choices=('reliable', 'best_effort'))
    p.add_argument('--qos-durability', choices=('volatile', 'transient_local'))
    p.add_argument('--qos-depth', type=int, metavar='N')
    _discovery(p, sim_time=True)


def _parser() -> argparse.ArgumentParser:
    text = __doc__.replace('``', '')   # the help shows plain text, not reStructuredText
    parser = argparse.ArgumentParser(prog=PROG, description=text.split('\n\n')[0],
                                     epilog=text.split('\n\n', 1)[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    verbs = parser.add_subparsers(dest='group', required=True, metavar='{node,param,topic}')
    node = verbs.add_parser('node', help='nodes').add_subparsers(dest='verb', required=True, metavar='VERB')
    p = node.add_parser('list', help='output a list of available nodes')
    p.add_argument('-a', '--all', action='store_true', help='hidden nodes as well')
    p.add_argument('-c', '--count-nodes', action='store_true', help='only the number of nodes')
    _discovery(p)
    p = node.add_parser('info', help='output information about a node')
    _node_arguments(p)
    p.add_argument('--include-hidden', action='store_true', help='hidden topics and services as well')
    _param_parsers(verbs)
    _topic_parsers(verbs)
    return parser


def _check(args) -> None:
    """Robot2RError for argument values argparse lets through."""
    for name in ('spin_time', 'timeout'):
        value = getattr(args, name, None)
        if value is not None and not value >= 0:
            raise Robot2RError(f'--{name.replace("_", "-")}: expected seconds >= 0, got {value:g}')
    for name in ('truncate_length', 'qos_depth', 'window_size'):
        value = getattr(args, name, None)
        if value is not None and value < (0 if name == 'truncate_length' else 1):
            raise Robot2RError(f'--{name.replace("_", "-")}: too small, got {value}')


def _run(args, session) -> int:
    from robot_2r.rosctl.session import LIST_WAIT
    spin = getattr(args, 'spin_time', None)
    with session:
        if args.group == 'node':
            return _node(args, session, LIST_WAIT if spin is None else spin)
        if args.group == 'topic':
            return _topic(args, session, spin)
        return _param(args, session, LIST_WAIT if spin is None else spin)


def _node(args, session, spin: float) -> int:
    from robot_2r.rosctl import node
    if args.verb == 'list':
        return node.node_list(session, spin_time=spin, all_=args.all, count=args.count_nodes)
    return node.node_info(session, args.node_name, timeout=args.timeout, include_hidden=args.include_hidden)


def _topic(args, session, spin: float | None) -> int:
    from robot_2r.rosctl import pub, topic
    from robot_2r.rosctl.session import LIST_WAIT, LOOKUP_WAIT
    wait = LOOKUP_WAIT if spin is None else spin
    if args.verb == 'list':
        return topic.topic_list(session, spin_time=LIST_WAIT if spin is None else spin,
                                show_types=args.show_types, count=args.count_topics,
                                verbose=args.verbose, include_hidden=args.include_hidden_topics)
    if args.verb == 'info':
        return topic.topic_info(session, args.topic_name, wait=wait, verbose=args.verbose)
    qos = {'reliability': getattr(args, 'qos_reliability', None), 'durability': getattr(args, 'qos_durability', None),
           'depth': getattr(args, 'qos_depth', None)}
    if args.verb == 'pub':
        return pub.publish(session, args.topic_name, args.message_type, args.values,
                           times=1 if args.once else args.times, rate=args.rate, print_nth=args.print_nth,
                           wait_matching=args.wait_matching_subscriptions, max_wait=args.max_wait_time_secs,
                           keep_alive=args.keep_alive, qos=qos)
    if args.verb == 'echo':
        yaml_options = {'truncate_length': None if args.full_length else args.truncate_length,
                        'no_arr': args.no_arr, 'no_str': args.no_str, 'flow_style': args.flow_style}
        return topic.echo(session, args.topic_name, args.message_type, wait=wait, once=args.once,
                          timeout=args.timeout, field=args.field, qos=qos, yaml_options=yaml_options)
    return topic.hz(session, list(args.topic_name), wait=wait, window=args.window_size, wall_time=args.wall_time)


def _param(args, session, spin: float) -> int:
    from robot_2r.rosctl import param
    from robot_2r.rosctl.session import LOOKUP_WAIT
    if args.verb == 'list':
        return param.list_(session, args.node_name, timeout=LOOKUP_WAIT if args.timeout is None
                           else args.timeout, spin_time=spin,
                           param_type=args.param_type, regex=args.filter, prefixes=args.param_prefixes)
    if args.verb == 'get':
        return param.get(session, args.node_name, args.parameter_name, timeout=args.timeout,
                         hide_type=args.hide_type)
    if args.verb == 'describe':
        return param.describe(session, args.node_name, args.parameter_names, timeout=args.timeout)
    if args.verb == 'set':
        return param.set_(session, args.node_name, args.parameter_name, args.value, timeout=args.timeout)
    return param.dump(session, args.node_name, timeout=args.timeout)


def _own_stdout() -> None:
    """Keep stdout for what the command prints: the process's file descriptor 1 goes to
    stderr from now on, and ``sys.stdout`` to a copy of the real one. Fast DDS 2 (Jazzy)
    writes its own error lines (a shared-memory port it cannot lock, say) to descriptor
    1, and they would land in the middle of an echo's YAML."""
    import os
    try:
        sys.stdout.flush()
        ours = os.dup(sys.stdout.fileno())
        os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real descriptors (captured, say)
        return
    sys.stdout = os.fdopen(ours, 'w', buffering=1 if os.isatty(ours) else -1,
                           encoding=sys.stdout.encoding, errors=sys.stdout.errors)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module docstring); returns the exit code."""
    try:
        return _main(argv)
    except KeyboardInterrupt:  # Ctrl-C before the session's own handler is in place
        print(f'{PROG}: stopped by a signal', file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None) -> int:
    import re

    from robot_2r.rosctl.session import Session, Stopped
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help is 0, a usage error 2 (argparse printed it)
        return int(exc.code or 0)
    try:
        _check(args)
        if getattr(args, 'filter', None):
            re.compile(args.filter)
    except re.error as err:
        print(f'{PROG}: error: --filter: not a regular expression: {err}', file=sys.stderr)
        return 2
    except Robot2RError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return 2
    if argv is None:   # the command itself, not a call from a program of the user's
        _own_stdout()
    try:
        from robot_2r.environment import check_ros
        check_ros()
        session = Session(use_sim_time=getattr(args, 'use_sim_time', False))
    except Robot2RError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return 2
    try:
        return _run(args, session)
    except Stopped as err:
        print(f'{PROG}: {err}', file=sys.stderr)
        return 130
    except BrokenPipeError:  # `| head`: the reader has gone, nothing more to say
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit
        return 0
    except Robot2RError as err:
        print(f'{PROG}: error: {" ".join(str(err).splitlines())}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    raise SystemExit(main())
