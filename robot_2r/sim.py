"""robot-2r-sim: start the node suite without ``launch``, run it to --duration simulated
seconds, close the bag and print a summary.

    robot-2r-sim --scenario free --duration 10 --bag bags/free
    robot-2r-sim --scenario contact_wall --mode processes
    robot-2r-sim --scenario free --real-time 1.0          # free-running, paced by the wall clock

Isolation: unless ROS_DOMAIN_ID is set, each run takes a ROS domain of its own (the lowest
free one from 100 down, held by a lock file for the run's life), so two runs at once on one
machine do not hear each other; discovery stays on this machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the user sets that variable. Set
ROS_DOMAIN_ID yourself to join a run with your own tools; the summary prints the domain.

Exit codes: 0 done; 1 the run failed (a node died, stalled or the bag is short); 2 bad
configuration, arguments or environment, reported in one line (``robot-2r-sim: error:
<field>: <reason>``) before any node starts; 128 + N when stopped by signal N (130 for
Ctrl-C / SIGINT, 143 for SIGTERM, 129 for SIGHUP), with the one line ``robot-2r-sim:
stopped by a signal (SIGINT) ...``. Every failure ends in one such line on stderr.

Stopping: SIGINT, SIGTERM or SIGHUP to robot-2r-sim stops the run cleanly: the plant stops
stepping, every node finishes the callback it is in and waits until its readers have
acknowledged what it published, and the recorder, stopped last, takes what the middleware
still holds for it and closes the bag (metadata.yaml counts = the messages in the mcap;
the bag holds the plant's last state and every answer sent to it). In ``--mode
processes`` the nodes run in sessions of their own (a Ctrl-C at the terminal reaches
robot-2r-sim only, which stops them in that order), and each gets SIGTERM from the kernel
should robot-2r-sim itself die (PR_SET_PDEATHSIG), so no node outlives it. A second signal
while stopping is ignored: the stop is bounded anyway (SIGKILL 5 s after SIGINT).

Faults (``--mode processes``): a node that dies stops the run; the others are stopped as
above within a few seconds (SIGINT, then SIGKILL after 5 s) and the last line names the
node, e.g. ``robot-2r-sim: run failed: node impedance_controller died (signal 9)``. In
free-running mode (``--real-time``) a dead trajectory_generator or impedance_controller
does not stop the run: the plant's watchdog holds the arm (gravity compensated, joints
braked) for the rest of it, a line says so at once, and the run still ends with exit 1
naming the node. A recorder killed without closing its bag (SIGKILL) leaves an mcap file
without footer or metadata.yaml that no reader opens; robot-2r-sim then rebuilds the bag in
place from its complete chunks (robot_2r.recover; by hand: ``robot-2r-recover BAG``). The
chunk the recorder was still filling (<= 1 MiB, about a second of simulated time) is lost;
the line says how many messages were recovered.

Run file: ``--run-file PATH`` (or the environment variable ROBOT_2R_RUN_FILE) makes
robot-2r-sim write, once every node is started, a JSON file: {"pid", "mode", "domain_id",
"bag", "nodes": {node: pid}, "state": "running"} (in --mode processes also "workdir" and
"params_file"); it is rewritten with "state": "done" and "exit_code" at the end. In-process, every node's pid is robot-2r-sim's own. Tools and tests
use it to find a run's processes.

Without a node: ``--without impedance_controller`` (repeatable: trajectory_generator,
contact_emulator too; lockstep or free-running, either mode) does not start that node, so
your own can take its place on the run's ROS domain. In lockstep the plant waits for its
first answer; free-running, the plant holds the arm (gravity compensated, joints braked)
until its first command arrives.

Pace (``--real-time``): a free-running run that falls behind its factor says so, in its
progress lines and its summary (the pace achieved and the worst lag behind the wall clock).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from robot_2r import topics
from robot_2r.arguments import Parser, plain_help, say, stoppable
from robot_2r.errors import Robot2RError
from robot_2r.run import MODES, simulate
from robot_2r.run.plan import OPTIONAL_NODES
from robot_2r.run.result import RunResult, StopRequest
from robot_2r.run.runfile import RUN_FILE_ENV, finish_run_file

__all__ = ['main', 'parse_args', 'report']



def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line of robot-2r-sim; a bad argument raises Robot2RError (one line)."""
    return _parser().parse_args(argv)


def _parser() -> Parser:
    paragraphs = __doc__.split('\n\n')
    parser = Parser(prog='robot-2r-sim', description=plain_help(paragraphs[0]),
                     epilog=plain_help('\n\n'.join(p for p in paragraphs
                                                   if p.startswith(('Exit codes', 'Run file', 'Pace')))),
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='free', help='scenario name in config/ or a YAML file (default: free)')
    parser.add_argument('--duration', type=float,
                        help='simulated seconds (default: the config, 10 s); 0 runs until stopped (Ctrl-C)')
    parser.add_argument('--bag', help='bag folder to write (default: bags/<scenario>-<time>)')
    parser.add_argument('--no-bag', action='store_true', help='run without recording')
    parser.add_argument('--no-diagnostics', action='store_true',
                        help='lean graph for batch runs: only the contract topics each step (no '
                        f'{", ".join(topics.STEP_TOPICS_EXTRAS)}); robot-2r-analyze recomputes the contact '
                        'state from q')
    parser.add_argument('--display', action='store_true',
                        help='also run the arm display: /robot_2r/arm_markers for RViz and Foxglove, '
                        'recorded (about 10 %% slower)')
    parser.add_argument('--view', action='store_true',
                        help='serve the run\'s page in the browser (address printed at the start): the arm, '
                        'plots, live parameters, pause, step and pace; lockstep paced at 1x real time; '
                        'the page stays up after the last step until Ctrl-C')
    parser.add_argument('--view-paused', action='store_true',
                        help='with --view: start paused, the first step waits for Resume or Step on the page')
    parser.add_argument('--view-port', type=int, default=8080, metavar='PORT', help='the page\'s port (default 8080)')
    parser.add_argument('--view-host', default='127.0.0.1', metavar='ADDR',
                        help='the address to serve the page on (default 127.0.0.1, this machine only); '
                        'elsewhere the page is view-only unless --view-control')
    parser.add_argument('--view-control', action='store_true',
                        help='allow steering from the page when served beyond 127.0.0.1 (anyone who reaches '
                        'the port can then change parameters and pause the run)')
    parser.add_argument('--mode', choices=MODES, default='in-process',
                        help='in-process: every node in one executor (the default, fastest); '
                        'processes: one OS process per node')
    parser.add_argument('--real-time', type=float, metavar='FACTOR', default=None,
                        help='free-running, paced by the wall clock at FACTOR x real time')
    parser.add_argument('--wait-for-readers', action='store_true',
                        help='lockstep paced to the slowest reader: every 500 steps the writers wait until '
                        'every matched reader (outside the run too) has acknowledged all, so none loses a '
                        'sample; a stopped reader fails the run after stall_timeout')
    parser.add_argument('--params-file', action='append', default=[], metavar='FILE',
                        help='ROS 2 parameter file with overrides (repeatable)')
    parser.add_argument('--quiet', action='store_true',
                        help="warnings and errors only: no header, progress lines or nodes' INFO lines")
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--run-file', metavar='PATH', default=os.environ.get(RUN_FILE_ENV) or None,
                        help=f'write the run\'s pids and domain here as JSON (default: ${RUN_FILE_ENV})')
    parser.add_argument('--without', action='append', default=[], choices=OPTIONAL_NODES, metavar='NODE',
                        help=f'do not start NODE ({", ".join(OPTIONAL_NODES)}): bring your own on the '
                        'run\'s domain, lockstep or free-running; repeatable')
    return parser


def _line(text: str) -> None:
    """One line on stderr, whatever the message holds."""
    say('robot-2r-sim', text)


def main(argv: list[str] | None = None) -> int:
    """robot-2r-sim: run the suite once; returns the exit code (see the module docstring)."""
    return stoppable(_main, argv, 'robot-2r-sim')


def _main(argv: list[str] | None, stop_event: StopRequest) -> int:
    try:
        args = parse_args(argv)
        view = False
        if args.view:
            from robot_2r.view import ViewSettings
            view = ViewSettings(host=args.view_host, port=args.view_port, paused=args.view_paused,
                                control=True if args.view_control else None)
        elif args.view_paused or args.view_control or args.view_host != '127.0.0.1' or args.view_port != 8080:
            raise Robot2RError('--view-port, --view-host, --view-control, --view-paused: need --view')
        result = simulate(args.scenario, mode=args.mode, duration=args.duration, bag=args.bag,
                          record=not args.no_bag, quiet=args.quiet, real_time=args.real_time,
                          diagnostics=not args.no_diagnostics, params_files=args.params_file,
                          display=args.display, view=view, wait_for_readers=args.wait_for_readers,
                          without=args.without, stop_event=stop_event, run_file=args.run_file)
    except Robot2RError as err:
        _line(f'error: {err}')
        return 2
    code = report(result, as_json=args.json)
    finish_run_file(args.run_file, code)
    return code


def report(result: RunResult, *, as_json: bool = False) -> int:
    """Print the summary (stdout) and, when the run failed, one line saying why (stderr).
    Returns the exit code: 0 done, 1 failed, 128 + N stopped by signal N."""
    summary = result.summary()
    if as_json:
        print(json.dumps(summary), flush=True)
    else:
        _print_summary(result, summary)
    failure = result.failure
    if result.signal:
        if result.steps == 0 and failure and failure.endswith('before the run started'):
            _line(failure)
        else:
            closed = result.bag is not None and (result.bag / 'metadata.yaml').is_file()
            _line(f'{failure} at t = {result.sim_time:.3f} s' + (f'; bag {result.bag} closed' if closed else ''))
        return 128 + result.signal
    if failure:
        _line(f'run failed: {failure}')
        return 1
    return 0


def _print_summary(result: RunResult, summary: dict) -> None:
    print(f'steps             {result.steps}')
    print(f'simulated time    {result.sim_time:.3f} s in {result.wall_time:.2f} s wall')
    print(f'real-time factor  {result.real_time_factor:.2f}')
    print(f'bag               {result.bag if result.bag else "(none)"}')
    if result.rms_tracking_error is not None:
        print(f'RMS tracking err  {result.rms_tracking_error * 1000:.3f} mm')
    if summary['rejected']:
        print(f'rejected messages {summary["rejected"]}')
    if summary['saturated_steps']:
        print(f'saturated steps   {summary["saturated_steps"]}')
    if summary['real_time_asked']:
        held = ('fell behind it, worst lag ' if summary['behind'] else 'held, worst lag ') + \
            f'{summary["worst_lag_s"]:.3f} s'
        asked = f'the {summary["real_time_asked"]:g}x asked'
        if summary['pace_asked_last'] is not None:   # the view's Pace changed it during the run
            last = summary['pace_asked_last']
            asked = f'{summary["real_time_asked"]:g}x asked, then ' + (f'{last:g}x' if last else 'as fast as it goes')
        print(f'pace              {result.real_time_factor:.2f}x of {asked}: {held}')
    if summary['held_steps']:
        print(f'held steps        {summary["held_steps"]} (before the first command)')
    if summary['watchdog_steps']:
        print(f'watchdog steps    {summary["watchdog_steps"]}')
    if summary['strangers']:
        print(f'strangers         {summary["strangers"]} other publishers on the plant\'s inputs '
              '(their messages dropped)')
    sys.stdout.flush()


if __name__ == '__main__':
    raise SystemExit(main())
