"""Benchmark of tuning (robot_2r.tune) against brute force: does a study find, in fewer runs,
gains at least as good as the best point of a grid over the same box?

    .venv/bin/python benchmarks/bench_tune.py                          # 100 trials vs a 256-point grid
    .venv/bin/python benchmarks/bench_tune.py --trials 10 --values 2 --duration 0.5   # a quick look
    .venv/bin/python benchmarks/bench_tune.py --json out.json
    .venv/bin/python benchmarks/bench_tune.py --seeds 1 2 3 --no-grid   # the study alone, three seeds

The task: contact_wall (the wall at x = -0.2 m, reached after about 0.7-1 s), the controller's
stiffness and damping diagonals searched (4 numbers: K11, K22 in [100, 3000] N/m on a log
scale, D11, D22 in [5, 200] N s/m), one objective (minimise ``tracking.rms_m``) under a
peak-contact-force limit (``contact.peak_force_N`` <= 60 N, which the stiffest gains break).
In one run of this script, on one embedded LocalCluster of ``--workers`` workers each time:

1. the study: ``--trials`` trials (``sampler: auto``, TPE for one objective, seeded; with
   ``--seeds``, one study a seed), its best feasible value and wall time;
2. the grid: ``--values`` values a number over the same box (geometric for the stiffness,
   as the search's log scale, linear for the damping): ``values**4`` points as one
   robot-2r-sweep, its best feasible point (the same limit) and wall time.

Printed: both bests, their ratio, the runs and wall time of each. Not a timed test.
``--no-grid`` leaves the grid out (it is deterministic: its best does not change from run to
run of the same code), to compare several seeds' studies with a grid best measured before.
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
            'trials': trials, 'sampler': 'auto', 'seed': seed, 'study': 'bench'}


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
    parser.add_argument('--seeds', type=int, nargs='+', metavar='SEED', help='one study a seed (instead of --seed)')
    parser.add_argument('--no-grid', action='store_true', help='run the study (or studies) only')
    parser.add_argument('--json', metavar='FILE')
    args = parser.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix='robot_2r-bench-tune-'))
    studies = [run_study(args, seed, out / f'study-{seed}') for seed in (args.seeds or [args.seed])]
    grid = None if args.no_grid else run_grid(args, out / 'grid')
    figures = {'duration_s': args.duration, 'workers': args.workers, 'force_limit_N': FORCE_LIMIT,
               'study': studies[0], 'studies': studies, 'grid': grid}
    grid_best = grid['best_rms_m'] if grid else None
    ratios = [s['best_rms_m'] / grid_best if s['best_rms_m'] is not None and grid_best else None for s in studies]
    figures['study_over_grid'] = ratios[0]
    if len(studies) > 1:
        figures['studies_over_grid'] = ratios
    print(f'task: contact_wall {args.duration} s, minimise {OBJECTIVE} with {LIMITED} <= {FORCE_LIMIT} N, '
          f'{args.workers} workers')
    for name, f in [(f'study (seed {s["seed"]})', s) for s in studies] + ([('grid', grid)] if grid else []):
        runs = f.get('trials', f.get('points'))
        best = 'none feasible' if f['best_rms_m'] is None else f'{f["best_rms_m"] * 1e3:.3f} mm'
        print(f'{name:15s} {runs:4d} runs, {f["feasible"]:4d} feasible, {f["failed"]} failed, '
              f'{f["wall_s"]:7.1f} s wall ({f["wall_s"] / max(runs, 1):.2f} s a run): best {best}  {f["best_params"]}')
    for s, ratio in zip(studies, ratios):
        if ratio is not None:
            print(f'study (seed {s["seed"]}) best / grid best = {ratio:.3f} '
                  f'({"at least as good" if ratio <= 1 else "worse"}); '
                  f'wall time study / grid = {s["wall_s"] / grid["wall_s"]:.2f}')
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + '\n')
    return 0


def run_study(args, seed: int, out: Path) -> dict:
    """One study of ``args.trials`` trials with ``seed``: its figures."""
    t0 = time.monotonic()
    study = robot_2r.tune(study_spec(args.duration, args.trials, seed), out=out, workers=args.workers, plots=False)
    wall = time.monotonic() - t0
    best = study.best
    print(f'study (seed {seed}) done: best {best.values[0] * 1e3:.3f} mm ({best.user_attrs["values"]}), '
          f'{wall:.1f} s wall' if best else f'study (seed {seed}) done: none feasible', flush=True)
    return {'seed': seed, 'trials': len(study.trials), 'feasible': int(study.trials['feasible'].sum()),
            'failed': int((study.trials['status'] != 'ok').sum()), 'wall_s': wall,
            'best_rms_m': best.values[0] if best is not None else None,
            'best_trial': f't{best.number:04d}' if best else None,
            'best_params': best.user_attrs['values'] if best else None}


def run_grid(args, out: Path) -> dict:
    """The ``args.values**4``-point grid as one sweep: its figures."""
    t0 = time.monotonic()
    grid = robot_2r.sweep(grid_spec(args.duration, args.values), out=out, workers=args.workers, plots=False)
    wall = time.monotonic() - t0
    rows = grid.table.to_dict('records')
    best, row = best_feasible(rows)
    return {'points': len(grid.table),
            'feasible': sum(r['status'] == 'ok' and r[LIMITED] <= FORCE_LIMIT for r in rows),
            'failed': len(grid.failed), 'wall_s': wall, 'best_rms_m': best,
            'best_params': None if row is None else
            {k: row[k] for k in ('impedance_controller.stiffness', 'impedance_controller.damping')}}


if __name__ == '__main__':
    sys.exit(main())
