"""robot-2r-sweep: run every point of a sweep spec on Dask, one row a run.

    robot-2r-sweep stiffness.yaml --out sweeps/stiffness               # a LocalCluster, a worker a core
    robot-2r-sweep stiffness.yaml --out sweeps/stiffness --workers 2
    robot-2r-sweep stiffness.yaml --out sweeps/stiffness --workers 8 --oversubscribe  # more than the cores
    robot-2r-sweep stiffness.yaml --out sweeps/stiffness --scheduler tcp://HOST:8786
    robot-2r-sweep stiffness.yaml --out sweeps/stiffness --resume      # only the points without a row

The spec (docs/design.md, section 11) names a scenario, a duration, a mode and the
parameters to vary (grid, zip, samples); it is validated whole, every point, before any
run. Each point runs what ``robot-2r-sim --scenario S --duration T --params-file P`` runs;
its row holds the point's values, the run's figures and every metric robot-2r-analyze
writes to metrics.json. Written to --out as each run ends: results.parquet, results.csv,
spec.yaml, sweep.json; at the end plots/; with --bags, bags/<point>/.

Exit codes: 0 every point ran and none failed; 1 some point failed (its row says why); 2 a
bad spec, argument, --out or scheduler, or --workers above the machine's cores without
--oversubscribe (or above what its free memory holds), one line naming it (``robot-2r-sweep: error: <key>: <reason>``) before a
worker starts; 128 + N when stopped by signal N (130 Ctrl-C, 143 SIGTERM), at any moment,
the cluster's start included: the running points stop within seconds, every finished row
is kept, --resume runs the rest.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from robot_2r.arguments import Parser, refused, say, stoppable
from robot_2r.errors import Robot2RError
from robot_2r.run.result import StopRequest

__all__ = ['main', 'parse_args']

PROG = 'robot-2r-sweep'


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line; a bad argument raises Robot2RError (one line)."""
    paragraphs = __doc__.split('\n\n')
    parser = Parser(prog=PROG, description=paragraphs[0], epilog=paragraphs[-1],
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('spec', metavar='SPEC.yaml', help='the sweep spec')
    parser.add_argument('--out', metavar='DIR', help='the sweep folder (default: sweeps/<scenario>-<time>)')
    parser.add_argument('--workers', type=int, metavar='N',
                        help='worker processes of the embedded LocalCluster (default: one per core; '
                        'at most one per core without --oversubscribe)')
    parser.add_argument('--oversubscribe', action='store_true',
                        help='allow --workers above the machine\'s cores (they share the cores)')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='run on an existing Dask cluster (tcp://HOST:8786; default: Dask\'s '
                        'scheduler-address configuration, else a LocalCluster)')
    parser.add_argument('--resume', action='store_true', help='run only the points of --out without a row')
    parser.add_argument('--bags', action='store_true', help='keep each run\'s bag as DIR/bags/<point>/')
    parser.add_argument('--no-plots', action='store_true', help='do not write DIR/plots/')
    parser.add_argument('--cold', action='store_true',
                        help='build each point\'s nodes anew and read its metrics from its bag file '
                             '(same rows; by default a worker keeps its nodes between points)')
    parser.add_argument('--quiet', action='store_true', help='no dashboard address, no progress line')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    return parser.parse_args(None if argv is None else list(argv))


def _line(text: str) -> None:
    say(PROG, text)


def main(argv: Sequence[str] | None = None) -> int:
    """Console script entry point; returns the exit code (see the module docstring)."""
    return stoppable(_main, argv, PROG)


def _files(out: Path) -> str:
    """The sweep's result files that exist, as the summary names them."""
    from robot_2r.sweep.table import ResultsTable
    names = [n for n in (ResultsTable.PARQUET, ResultsTable.CSV) if (out / n).is_file()]
    if (out / 'plots').is_dir() and any((out / 'plots').glob('*.png')):
        names.append('plots/')
    if not names:
        return f'none yet in {out} (no point has a row)'
    return f'{out / names[0]}' + (f' (and {", ".join(names[1:])})' if names[1:] else '')


def _main(argv, stop: StopRequest) -> int:
    from robot_2r.sweep.engine import sweep
    try:
        args = parse_args(argv)
        result = sweep(args.spec, out=args.out, workers=args.workers, scheduler=args.scheduler,
                       resume=args.resume, bags=args.bags, quiet=args.quiet, stop_event=stop,
                       plots=not args.no_plots, oversubscribe=args.oversubscribe, cold=args.cold)
    except Robot2RError as err:
        return refused(PROG, err, stop, 'point')
    summary = result.summary()
    if args.json:
        print(json.dumps(summary), flush=True)
    else:
        print(f'points   {result.points} ({result.rows} with a row, {len(result.failed)} failed)')
        print(f'results  {_files(result.out)}')
    if result.stopped:
        _line(f'stopped by a signal ({result.stopped}): {result.rows} of {result.points} points have a row '
              f'in {result.out}; --resume runs the rest')
        return 128 + (stop.signum or signal.SIGINT)
    if result.failed:
        _line(f'{len(result.failed)} of {result.points} points failed: {", ".join(result.failed[:10])}'
              + (' ...' if len(result.failed) > 10 else '') + ' (their rows say why)')
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
