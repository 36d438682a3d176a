"""Benchmark of the bag analysis: a 60 s run (60,000 steps, every topic) read, analysed and
drawn, with the wall time of each stage and the peak memory.

    .venv/bin/python benchmarks/bench_analysis.py                 # bags in a temporary folder
    .venv/bin/python benchmarks/bench_analysis.py --keep /tmp/b   # write once, reuse after
    .venv/bin/python benchmarks/bench_analysis.py --duration 10 --gif
    .venv/bin/python benchmarks/bench_analysis.py --write-contact-bag DIR --duration 60
    .venv/bin/python benchmarks/bench_analysis.py --measure DIR/contact_wall-60s   # one JSON line

The last two are the stages benchmarks/bench_graph.py runs, each in a fresh process, so
that the peak RSS it reports is that of the load + metrics alone.

The bags come from the closed loop of the pure model (test/analysis/synthetic.py), written
as the bag recorder writes them: a contact run (wall: 11 topics, 660,000 messages at 60 s)
and a free run (7 topics) for Fig. 3.3c. Writing them is not part of the measurement.
"""
from __future__ import annotations

import argparse
import gc
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / 'test' / 'analysis'))
sys.path.insert(0, str(ROOT))

import synthetic  # noqa: E402

from robot_2r.analysis import figures, metrics  # noqa: E402
from robot_2r.analysis.bag import load_run  # noqa: E402


def _bag(folder: Path, scenario: str, duration: float) -> Path:
    path = folder / f'{scenario}-{duration:g}s'
    if (path / 'metadata.yaml').is_file():
        print(f'reusing {path}')
        return path
    shutil.rmtree(path, ignore_errors=True)
    t0 = time.perf_counter()
    rec = synthetic.simulate(synthetic.resolved_config(scenario), duration)
    t1 = time.perf_counter()
    synthetic.write_bag(path, rec)
    t2 = time.perf_counter()
    size = sum(f.stat().st_size for f in path.iterdir()) / 1e6
    print(f'wrote {path} ({rec.n} steps, {size:.0f} MB): model {t1 - t0:.1f} s, '
          f'bag {t2 - t1:.1f} s')
    return path


def write_contact_bag(folder: Path, duration: float) -> Path:
    """Write (or reuse) the contact_wall bag of ``duration`` simulated seconds in ``folder``;
    its path, ``folder / 'contact_wall-<duration>s'``."""
    return _bag(folder, 'contact_wall', duration)


def measure_analysis(path: Path) -> dict:
    """Load + metrics of the bag at ``path`` in this process: wall times (s), max RSS before
    and after (MB, Linux ru_maxrss), steps, topics, messages and the bag's size (MB)."""
    gc.collect()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    run = load_run(path)
    t1 = time.perf_counter()
    metrics.compute(run)
    t2 = time.perf_counter()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    messages = sum(i.count for i in run.topics.values())
    return {'load_s': t1 - t0, 'metrics_s': t2 - t1, 'total_s': t2 - t0,
            'max_rss_mb': rss1, 'rss_before_mb': rss0, 'steps': run.n,
            'topics': len(run.topics), 'messages': messages,
            'bag_mb': sum(f.stat().st_size for f in path.iterdir()) / 1e6}


def _timed(label: str, func, timings: list[tuple[str, float]]):
    t0 = time.perf_counter()
    result = func()
    timings.append((label, time.perf_counter() - t0))
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='simulated seconds (default 60)')
    parser.add_argument('--keep', metavar='DIR', help='write the bags here and reuse them next time')
    parser.add_argument('--gif', action='store_true', help='also time the GIF (10 s of motion)')
    parser.add_argument('--trace-memory', action='store_true',
                        help='also measure the Python heap peak with tracemalloc (slow: a second pass)')
    parser.add_argument('--write-contact-bag', metavar='DIR',
                        help='only write (or reuse) the contact bag in DIR, then exit')
    parser.add_argument('--measure', metavar='BAG',
                        help='only load + analyse BAG and print the figures as one JSON line')
    args = parser.parse_args(argv)
    if args.write_contact_bag:
        write_contact_bag(Path(args.write_contact_bag), args.duration)
        return 0
    if args.measure:
        print(json.dumps(measure_analysis(Path(args.measure))))
        return 0

    tmp = None
    if args.keep:
        folder = Path(args.keep)
        folder.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix='bench_analysis_')
        folder = Path(tmp.name)
    try:
        wall = _bag(folder, 'contact_wall', args.duration)
        free = _bag(folder, 'free', args.duration)
        out = folder / 'figures'
        out.mkdir(exist_ok=True)

        gc.collect()
        rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB
        timings: list[tuple[str, float]] = []
        t_start = time.perf_counter()
        run = _timed('load contact bag', lambda: load_run(wall), timings)
        m = _timed('metrics', lambda: metrics.compute(run), timings)
        free_run = _timed('load free bag', lambda: load_run(free), timings)
        _timed('metrics (free)', lambda: metrics.compute(free_run), timings)
        _timed('Fig. 3.3c', lambda: figures.trajectories(free_run, run, out / 'fig3_3c.png'), timings)
        _timed('tracking error figure', lambda: figures.tracking_error(run, out / 'err.png'), timings)
        _timed('torques figure', lambda: figures.torques(run, out / 'torques.png'), timings)
        _timed('contact figure', lambda: figures.contact(run, out / 'contact.png'), timings)
        if args.gif:
            _timed('GIF (10 s, 25 fps)', lambda: figures.animate(run, out / 'arm.gif'), timings)
        total = time.perf_counter() - t_start
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        peak = None
        if args.trace_memory:
            # On a pass of its own: tracemalloc slows allocation-heavy code several-fold.
            del run, free_run
            gc.collect()
            tracemalloc.start()
            run = load_run(wall)
            m = metrics.compute(run)
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()

        messages = sum(info.count for info in run.topics.values())
        print(f'\ncontact bag: {run.n} steps, {len(run.topics)} topics, {messages} messages, '
              f'decoded: {sorted({i.decoded for i in run.topics.values() if i.decoded})}')
        width = max(len(label) for label, _ in timings)
        for label, seconds in timings:
            print(f'  {label.ljust(width)}  {seconds:7.3f} s')
        load = timings[0][1]
        print(f'  {"total".ljust(width)}  {total:7.3f} s')
        print(f'load rate: {messages / load / 1e3:.0f} k messages/s; '
              f'load + metrics of the {args.duration:g} s contact bag: {load + timings[1][1]:.2f} s')
        print(f'peak memory: max RSS {rss:.0f} MB ({rss_before:.0f} MB before loading)'
              + ('' if peak is None else f'; Python heap peak {peak / 1e6:.0f} MB (tracemalloc) '
                 'to load + analyse the contact bag'))
        tr, ct, pb = m['tracking'], m['contact'], m['power_balance']
        print(f'metrics: RMS after 1 s {tr["rms_after_settle_m"] * 1e3:.2f} mm, converged '
              f'{tr["time_to_converge_s"]} s, peak contact {ct["peak_force_N"]:.1f} N, '
              f'{ct["episodes"]} contacts, power balance rel {pb["relative_difference"]:.1e}')
        print(f'figures in {out}' + ('' if args.keep else ' (temporary, use --keep to look at them)'))
    finally:
        if tmp is not None:
            tmp.cleanup()
    return 0


def run_analysis(duration: float, keep: str | None) -> dict:
    """For benchmarks/bench_graph.py: write the bag in one subprocess (not timed), load + analyse it in a fresh one, so the
    peak RSS is that of the analysis alone."""
    tmp = None
    if keep:
        folder = Path(keep)
        folder.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix='bench_graph_analysis_')
        folder = Path(tmp.name)
    try:
        t0 = time.perf_counter()
        script = [sys.executable, str(Path(__file__).resolve())]
        subprocess.run([*script, '--write-contact-bag', str(folder), '--duration', repr(duration)],
                       check=True, stdout=subprocess.DEVNULL)
        write_s = time.perf_counter() - t0
        path = folder / f'contact_wall-{duration:g}s'
        done = subprocess.run([*script, '--measure', str(path)],
                              check=True, capture_output=True, text=True)
        out = json.loads(done.stdout.strip().splitlines()[-1])
        out.update(duration_s=duration, write_bag_s=write_s)
        return out
    finally:
        if tmp is not None:
            tmp.cleanup()


if __name__ == '__main__':
    sys.exit(main())
