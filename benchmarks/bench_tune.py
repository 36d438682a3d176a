"""Benchmark of tuning (robot_2r.tune) against brute force: does a study find, in fewer runs,
gains at least as good as the best point of a grid over the same box?

    .venv/bin/python benchmarks/bench_tune.py                          # 100 trials vs a 256-point grid
    .venv/bin/python benchmarks/bench_tune.py --trials 10 --values 2 --duration 0.5   # a quick look
    .venv/bin/python benchmarks/bench_tune.py --json out.json

The task: contact_wall (the wall at x = -0.2 m, reached after about 0.7-1 s), the controller's
stiffness and damping diagonals searched (4 numbers: K11, K22 in [100, 3000] N/m on a log
scale, D11, D22 in [5, 200] N s/m), one objective (minimise ``tracking.rms_m``) under a
peak-contact-force limit (``contact.peak_force_N`` <= 60 N, which the stiffest gains break).
In one run of this script, on one embedded LocalCluster of ``--workers`` workers each time:

1. the study: ``--trials`` trials (TPE, seeded), its best feasible value and wall time;
2. the grid: ``--values`` values a number over the same box (geometric for the stiffness,
   as the search's log scale, linear for the damping): ``values**4`` points as one
   robot-2r-sweep, its best feasible point (the same limit) and wall time.

Printed: both bests, their ratio, the runs and wall time of each. Not a timed test.
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import robot_2r  # noqa: E402

K_BOX, D_BOX = (100.0, 3000.0), (5.0, 200.0)
FORCE_LIMIT = 60.0
OBJECTIVE, LIMITED = 'tracking.rms_m', 'contact.peak_force_N'


def study_spec(duration: float, trials: int, seed: int) -> dict:
    return {'scenario': 'contact_wall', 'duration': duration,
            'search': {'impedance_controller.stiffness': {'diagonal': list(K_BOX), 'log': True},
                       'impedance_controller.damping': {'diagonal': list(D_BOX)}},
            'objectives': [{'minimize': OBJECTIVE}],
            'constraints': {LIMITED: {'max': FORCE_LIMIT}},
            'trials': trials, 'sampler': 'tpe', 'seed': seed, 'study': 'bench'}


def grid_spec(duration: float, values: int) -> dict:
    ks = [float(k) for k in np.geomspace(*K_BOX, values)]
    ds = [float(d) for d in np.linspace(*D_BOX, values)]
    return {'scenario': 'contact_wall', 'duration': duration,
            'grid': {'impedance_controller.stiffness': [[a, 0.0, 0.0, b] for a, b in itertools.product(ks, ks)],
                     'impedance_controller.damping': [[a, 0.0, 0.0, b] for a, b in itertools.product(ds, ds)]}}


def best_feasible(rows) -> tuple[float | None, dict | None]:
    ok = [r for r in rows if r['status'] == 'ok' and r.get(LIMITED) is not None and r[LIMITED] <= FORCE_LIMIT]
    if not ok:
        return None, None
    best = min(ok, key=lambda r: r[OBJECTIVE])
    return best[OBJECTIVE], best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--trials', type=int, default=100)
    parser.add_argument('--values', type=int, default=4, help='grid values a number (4: 256 points)')
    parser.add_argument('--duration', type=float, default=1.5, help='s of simulated time a run')
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--json', metavar='FILE')
    args = parser.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix='robot_2r-bench-tune-'))
    t0 = time.monotonic()
    study = robot_2r.tune(study_spec(args.duration, args.trials, args.seed), out=out / 'study',
                          workers=args.workers, plots=False)
    study_wall = time.monotonic() - t0
    study_rows = study.trials.to_dict('records')
    study_best = study.best.values[0] if study.best is not None else None
    t0 = time.monotonic()
    grid = robot_2r.sweep(grid_spec(args.duration, args.values), out=out / 'grid', workers=args.workers, plots=False)
    grid_wall = time.monotonic() - t0
    grid_best, grid_row = best_feasible(grid.table.to_dict('records'))
    figures = {
        'duration_s': args.duration, 'workers': args.workers, 'force_limit_N': FORCE_LIMIT,
        'study': {'trials': len(study_rows), 'feasible': int(study.trials['feasible'].sum()),
                  'failed': int((study.trials['status'] != 'ok').sum()), 'wall_s': study_wall,
                  'best_rms_m': study_best, 'best_trial': f't{study.best.number:04d}' if study.best else None,
                  'best_params': study.best.user_attrs['values'] if study.best else None},
        'grid': {'points': len(grid.table), 'feasible': sum(r['status'] == 'ok' and r[LIMITED] <= FORCE_LIMIT
                                                            for r in grid.table.to_dict('records')),
                 'failed': len(grid.failed), 'wall_s': grid_wall, 'best_rms_m': grid_best,
                 'best_params': None if grid_row is None else
                 {k: grid_row[k] for k in ('impedance_controller.stiffness', 'impedance_controller.damping')}},
    }
    ratio = study_best / grid_best if study_best is not None and grid_best else None
    figures['study_over_grid'] = ratio
    print(f'task: contact_wall {args.duration} s, minimise {OBJECTIVE} with {LIMITED} <= {FORCE_LIMIT} N, '
          f'{args.workers} workers')
    for name in ('study', 'grid'):
        f = figures[name]
        runs = f.get('trials', f.get('points'))
        best = 'none feasible' if f['best_rms_m'] is None else f'{f["best_rms_m"] * 1e3:.3f} mm'
        print(f'{name:6s} {runs:4d} runs, {f["feasible"]:4d} feasible, {f["failed"]} failed, '
              f'{f["wall_s"]:7.1f} s wall ({f["wall_s"] / max(runs, 1):.2f} s a run): best {best}  {f["best_params"]}')
    if ratio is not None:
        print(f'study best / grid best = {ratio:.3f} ({"at least as good" if ratio <= 1 else "worse"}); '
              f'wall time study / grid = {study_wall / grid_wall:.2f}')
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
