"""robot-2r-tune: find the gains that meet a task's limits, a study's trials run on Dask.

    robot-2r-tune gains.yaml --out tunes/gains                      # a LocalCluster, a worker a core
    robot-2r-tune gains.yaml --out tunes/gains --trials 50 --workers 2
    robot-2r-tune gains.yaml --out tunes/gains --resume             # on to the spec's trial count
    robot-2r-tune gains.yaml --storage postgresql://HOST/studies --scheduler tcp://HOST:8786

The spec (docs/design.md, section 12) names a scenario, a duration, the parameters to
search, the objectives and the constraints (metrics.json keys); it is validated whole
before any trial. Each trial runs what ``robot-2r-sim --scenario S --duration T
--params-file P`` runs, on the sweep's Dask workers, and is written to the study (Optuna's
RDB storage: DIR/study.db, or --storage) as it ends. At the end: the best feasible trial
(or the feasible Pareto front) printed, DIR/best.yaml (or DIR/pareto/<trial>.yaml), a
parameter file that robot-2r-sim takes to run that trial again, and DIR/plots/.
``optuna-dashboard DIR/study.db`` shows the study as it runs.

Exit codes: 0 the study has its trials and a feasible one; 1 no trial is feasible (or
every run failed); 2 a bad spec, argument, storage or scheduler, one line naming it
(``robot-2r-tune: error: <key>: <reason>``) before any trial; 128 + N when stopped by
signal N (130 Ctrl-C, 143 SIGTERM): the running trials stop within seconds and are told
FAIL (they do not count), every finished trial is kept, --resume goes on to the count.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Sequence

from robot_2r.arguments import Parser, refused, say, stoppable
from robot_2r.errors import Robot2RError
from robot_2r.run.result import StopRequest

__all__ = ['main', 'parse_args']

PROG = 'robot-2r-tune'


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line; a bad argument raises Robot2RError (one line)."""
    paragraphs = __doc__.split('\n\n')
    parser = Parser(prog=PROG, description=paragraphs[0], epilog=paragraphs[-1],
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('spec', metavar='SPEC.yaml', help='the study spec')
    parser.add_argument('--out', metavar='DIR', help='the study folder (default: tunes/<scenario>-<time>)')
    parser.add_argument('--trials', type=int, metavar='N', help='finished trials to end with (default: the spec\'s)')
    parser.add_argument('--workers', type=int, metavar='N',
                        help='worker processes of the embedded LocalCluster (default: one per core)')
    parser.add_argument('--oversubscribe', action='store_true',
                        help='allow more --workers than the machine has cores (as robot-2r-sweep)')
    parser.add_argument('--scheduler', metavar='ADDRESS', help='run on an existing Dask cluster (tcp://HOST:8786)')
    parser.add_argument('--storage', metavar='URL',
                        help='the study\'s SQLAlchemy URL (default: sqlite:///DIR/study.db)')
    parser.add_argument('--resume', action='store_true', help='go on with the study to its trial count')
    parser.add_argument('--no-plots', action='store_true', help='do not write DIR/plots/')
    parser.add_argument('--quiet', action='store_true', help='no dashboard address, no progress line')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    return parser.parse_args(None if argv is None else list(argv))


def _line(text: str) -> None:
    say(PROG, text)


def _table(result) -> None:
    """The best trial, or the front, as a table: trial, objectives, searched values."""
    spec = result.spec
    rows = [result.best] if result.best is not None else result.front
    heads = ['trial'] + [o.key for o in spec.objectives] + list(spec.parameters)
    cells = [[f't{t.number:04d}'] + [f'{v:.6g}' for v in t.values]
             + [_short(t.user_attrs['values'][k]) for k in spec.parameters] for t in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(heads)]
    print('  '.join(h.ljust(w) for h, w in zip(heads, widths)))
    for c in cells:
        print('  '.join(x.ljust(w) for x, w in zip(c, widths)))


def _short(value) -> str:
    if isinstance(value, list):
        return '[' + ', '.join(f'{v:.4g}' if isinstance(v, float) else str(v) for v in value) + ']'
    return f'{value:.6g}' if isinstance(value, float) else str(value)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script entry point; returns the exit code (see the module docstring)."""
    return stoppable(_main, argv, PROG)


def _main(argv, stop: StopRequest) -> int:
    from robot_2r.tune.study import tune
    try:
        args = parse_args(argv)
        result = tune(args.spec, out=args.out, trials=args.trials, workers=args.workers, scheduler=args.scheduler,
                      storage=args.storage, resume=args.resume, quiet=args.quiet, stop_event=stop,
                      plots=not args.no_plots, oversubscribe=args.oversubscribe)
    except Robot2RError as err:
        return refused(PROG, err, stop, 'trial')
    summary = result.summary()
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        print(f'trials   {summary["finished"]} of {summary["trials"]} finished, {summary["feasible"]} feasible, '
              f'{summary["failed"]} failed')
        if result.best is not None or result.front:
            _table(result)
        files = sorted(result.files.values())
        if files:
            print(f'params   {files[0]}' + (f' (and {len(files) - 1} more)' if len(files) > 1 else ''))
        print(f'study    {result.out} (study.db unless --storage; plots/)')
    if result.stopped:
        _line(f'stopped by a signal ({result.stopped}): {summary["finished"]} of {summary["trials"]} trials '
              'finished and kept; --resume goes on')
        return 128 + (stop.signum or signal.SIGINT)
    if result.best is None and not result.front:
        _line(f'no feasible trial in {summary["finished"]} (see DIR/plots/ and the trials\' failure and '
              'constraints attributes)')
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
