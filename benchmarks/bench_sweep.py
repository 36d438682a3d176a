"""Benchmark of sweeps on Dask (robot_2r.sweep): throughput, the engine's overhead per
point, and a worker's memory over a long sweep.

    .venv/bin/python benchmarks/bench_sweep.py                    # what make bench runs
    .venv/bin/python benchmarks/bench_sweep.py --points 4 --duration 0.3 --memory-points 20  # a quick look
    .venv/bin/python benchmarks/bench_sweep.py --memory-points 0                            # no memory test
    .venv/bin/python benchmarks/bench_sweep.py --json out.json

1. Throughput: a 16-point 4 x 4 grid of 2 s contact_wall runs (controller stiffness x wall
   stiffness) on an embedded LocalCluster of 1 and then 2 workers (the engine's own
   cluster settings: a single-threaded worker process each), in one run of this script:
   points per minute, and their ratio (goal >= 1.7 on 2 cores). The clusters' start is
   timed apart (it is paid once a sweep, not a point).
2. Engine overhead per point: in the 1-worker sweep, the wall time per point seen by the
   client (the sweep's wall time over its points) less the point's own time on its worker
   (``task_time_s``: the run with its start-up, and the metrics): what Dask, the
   submission and the writing of the rows add, measured in the same sweep (goal < 5 %
   of ``task_time_s``).
3. Memory: a 1000-point sweep on one worker (0.2 s runs by default: the memory test is
   about the number of warm runs, not their length), the worker's RSS sampled every 0.5 s
   with the number of rows done; flat if the mean RSS over the last quarter of the points
   is within 10 % of the first quarter's.
4. Warm against cold: the same 16 points on 2 workers with ``cold=True`` (each point's
   graph built anew and its metrics read back from its bag file, as before warm points):
   the throughput ratio (goal >= 2x), and a warm point's time on its worker over its
   stepping time (goal <= 1.5x).
5. ``--long-points N``: a sweep of N 2 s points on two workers, run once and reported
   (1000: a study's size; goal under 6 minutes).
6. ``--against PATH``: the same 16-point throughput measure of the code checked out at
   PATH (the code before warm points, say), its own bench_sweep.py run with
   ``PYTHONPATH=PATH`` in this run, after the measures above: the 2-worker throughput
   ratio of this code over that one (goal >= 2x).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from robot_2r.sweep import sweep  # noqa: E402
from robot_2r.sweep.cluster import local_cluster  # noqa: E402

STIFFNESS = [[k, 0.0, 0.0, k] for k in (300.0, 600.0, 900.0, 1200.0)]
WALL = [1000.0, 3000.0, 10000.0, 30000.0]


def grid_spec(points: int, duration: float) -> dict:
    """A 4 x 4 grid (or its first ``points`` points as a zip) of contact_wall runs."""
    pairs = [(k, w) for k in STIFFNESS for w in WALL][:points]
    return {'scenario': 'contact_wall', 'duration': duration,
            'zip': {'impedance_controller.stiffness': [p[0] for p in pairs],
                    'contact_emulator.stiffness': [p[1] for p in pairs]}}


def _cluster(n: int):
    from distributed import Client
    t0 = time.perf_counter()
    cluster = local_cluster(n)
    client = Client(cluster)
    client.wait_for_workers(n)
    return cluster, client, time.perf_counter() - t0


def throughput(spec: dict, workers: int, folder: Path, cold: bool = False) -> dict:
    cluster, client, start = _cluster(workers)
    try:
        t0 = time.perf_counter()
        result = sweep(spec, out=folder / f'w{workers}{"-cold" if cold else ""}', client=client, plots=False,
                       cold=cold)
        wall = time.perf_counter() - t0
    finally:
        client.close()
        cluster.close()
    n = len(result.table)
    return {'workers': workers, 'cold': cold, 'points': n, 'failed': len(result.failed), 'wall_s': wall,
            'cluster_start_s': start, 'points_per_minute': 60.0 * n / wall,
            'mean_run_wall_s': float(result.table['wall_time_s'].mean()),
            'mean_task_s': float(result.table['task_time_s'].mean()),
            'task_over_stepping': float((result.table['task_time_s'] / result.table['wall_time_s']).mean())}


def long_sweep(points: int, duration: float, folder: Path) -> dict:
    """A ``points``-point sweep of ``duration`` s contact_wall runs on two workers (a study's
    size: run once and reported)."""
    spec = {'scenario': 'contact_wall', 'duration': duration,
            'samples': {'count': points, 'seed': 2, 'uniform': {'contact_emulator.friction': [0.0, 0.6]}}}
    t0 = time.perf_counter()
    result = sweep(spec, out=folder / 'long', workers=2, plots=False)
    wall = time.perf_counter() - t0
    return {'points': points, 'duration_s': duration, 'failed': len(result.failed), 'wall_s': wall,
            'mean_task_s': float(result.table['task_time_s'].mean()),
            'mean_run_wall_s': float(result.table['wall_time_s'].mean())}


def against(path: Path, points: int, duration: float, folder: Path) -> dict:
    """The 2-worker throughput of the code at ``path``, by its own bench_sweep.py (no
    memory test), in a process of its own."""
    import subprocess
    out = folder / 'against.json'
    env = {**os.environ, 'PYTHONPATH': str(path)}
    subprocess.run([sys.executable, str(path / 'benchmarks' / 'bench_sweep.py'), '--points', str(points),
                    '--duration', str(duration), '--memory-points', '0', '--json', str(out)], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    commit = subprocess.run(['git', '-C', str(path), 'rev-parse', '--short', 'HEAD'], capture_output=True,
                            text=True).stdout.strip()
    two = json.loads(out.read_text())['throughput']['workers_2']
    return {'path': str(path), 'commit': commit, 'points_per_minute': two['points_per_minute'],
            'workers_2': two}


def memory(points: int, duration: float, folder: Path) -> dict:
    """One worker's RSS over a sweep of ``points`` runs, against the rows done."""
    import pyarrow.parquet as pq
    spec = {'scenario': 'contact_wall', 'duration': duration,
            'samples': {'count': points, 'seed': 1, 'uniform': {'contact_emulator.friction': [0.0, 0.6]}}}
    cluster, client, _ = _cluster(1)
    out = folder / 'memory'
    samples: list[tuple[int, float, str]] = []
    stop = threading.Event()

    def sample() -> None:
        import psutil
        while not stop.wait(0.5):
            try:
                rss = client.run(lambda: psutil.Process().memory_info().rss)
                rows = pq.read_metadata(out / 'results.parquet').num_rows if (out / 'results.parquet').exists() else 0
            except Exception:  # noqa: BLE001 - a file being replaced, say: the next sample
                continue
            for address, value in rss.items():
                samples.append((rows, value / 2**20, address))
    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    try:
        t0 = time.perf_counter()
        result = sweep(spec, out=out, client=client, plots=False)
        wall = time.perf_counter() - t0
    finally:
        stop.set()
        sampler.join()
        client.close()
        cluster.close()
    quarter = points / 4
    first = [m for rows, m, _ in samples if rows < quarter]
    last = [m for rows, m, _ in samples if rows >= points - quarter]
    mean_first = sum(first) / len(first) if first else float('nan')   # nan: no sample there (a tiny sweep)
    mean_last = sum(last) / len(last) if last else float('nan')
    return {'points': points, 'duration_s': duration, 'failed': len(result.failed), 'wall_s': wall,
            'workers_seen': sorted({a for _, _, a in samples}), 'samples': len(samples),
            'rss_first_quarter_MiB': mean_first, 'rss_last_quarter_MiB': mean_last,
            'rss_max_MiB': max((m for _, m, _ in samples), default=float('nan')), 'growth': mean_last / mean_first - 1.0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--points', type=int, default=16)
    parser.add_argument('--duration', type=float, default=2.0)
    parser.add_argument('--memory-points', type=int, default=1000, help='0: no memory test')
    parser.add_argument('--memory-duration', type=float, default=0.2)
    parser.add_argument('--long-points', type=int, default=0,
                        help='also a sweep of this many 2 s points on two workers (1000: a study\'s size)')
    parser.add_argument('--against', metavar='PATH', help='a checkout of other code to measure in this run')
    parser.add_argument('--json', metavar='FILE')
    args = parser.parse_args()
    spec = grid_spec(args.points, args.duration)
    report: dict = {'cpus': os.cpu_count(), 'load_before': os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix='bench_sweep-') as tmp:
        folder = Path(tmp)
        one = throughput(spec, 1, folder)
        two = throughput(spec, 2, folder)
        two_cold = throughput(spec, 2, folder, cold=True)
        report['throughput'] = {'workers_1': one, 'workers_2': two, 'workers_2_cold': two_cold,
                                'speedup': two['points_per_minute'] / one['points_per_minute'],
                                'warm_over_cold': two['points_per_minute'] / two_cold['points_per_minute']}
        per_point = one['wall_s'] / one['points']
        report['overhead'] = {'task_s': one['mean_task_s'], 'sweep_per_point_s': per_point,
                              'overhead_s': per_point - one['mean_task_s'],
                              'overhead_fraction': (per_point - one['mean_task_s']) / one['mean_task_s']}
        if args.against:
            report['against'] = against(Path(args.against), args.points, args.duration, folder)
            report['against']['ratio'] = two['points_per_minute'] / report['against']['points_per_minute']
        if args.memory_points:
            report['memory'] = memory(args.memory_points, args.memory_duration, folder)
        if args.long_points:
            report['long'] = long_sweep(args.long_points, args.duration, folder)
    report['load_after'] = os.getloadavg()
    t, o, m = report['throughput'], report['overhead'], report.get('memory')
    print(f'sweep benchmark: {args.points} points of {args.duration:g} s contact_wall, {os.cpu_count()} cpus, '
          f'load {report["load_before"][0]:.1f} -> {report["load_after"][0]:.1f}')
    for key in ('workers_1', 'workers_2', 'workers_2_cold'):
        r = t[key]
        print(f'  --workers {r["workers"]}{" --cold" if r["cold"] else ""}: {r["points_per_minute"]:6.1f} points/min '
              f'({r["wall_s"]:.1f} s, cluster start {r["cluster_start_s"]:.1f} s apart, a point {r["mean_task_s"]:.2f} s '
              f'on its worker, {r["mean_run_wall_s"]:.2f} s of it stepping: {r["task_over_stepping"]:.2f}x, '
              f'{r["failed"]} failed)')
    print(f'  speedup 2 workers / 1: {t["speedup"]:.2f}x (goal >= 1.7x)')
    print(f'  warm / --cold, 2 workers: {t["warm_over_cold"]:.2f}x (goal >= 2x); a warm point '
          f'{t["workers_1"]["task_over_stepping"]:.2f}x its stepping time (goal <= 1.5x)')
    print(f'  engine overhead per point: {o["overhead_s"] * 1e3:+.0f} ms = {o["overhead_fraction"] * 100:+.1f} % '
          f'of the point\'s time on its worker ({o["task_s"]:.2f} s; goal < 5 %)')
    if m:
        print(f'  worker memory over {m["points"]} points of {m["duration_s"]:g} s: {m["rss_first_quarter_MiB"]:.0f} MiB '
              f'(first quarter) -> {m["rss_last_quarter_MiB"]:.0f} MiB (last), {m["growth"] * 100:+.1f} % '
              f'(goal within 10 %), max {m["rss_max_MiB"]:.0f} MiB, {len(m["workers_seen"])} worker(s), '
              f'{m["failed"]} failed')
    if report.get('against'):
        r = report['against']
        print(f'  the code at {r["path"]} ({r["commit"]}), --workers 2: {r["points_per_minute"]:.1f} points/min; '
              f'this code {r["ratio"]:.2f}x that (goal >= 2x)')
    if report.get('long'):
        r = report['long']
        print(f'  {r["points"]} points of {r["duration_s"]:g} s on 2 workers: {r["wall_s"] / 60:.1f} min '
              f'(a point {r["mean_task_s"]:.2f} s on its worker, {r["mean_run_wall_s"]:.2f} s stepping), '
              f'{r["failed"]} failed')
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
