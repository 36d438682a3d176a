#!/usr/bin/env python3
"""Start-up reliability (issue 19; not part of CI): many short --mode processes starts in a
row, half of them beside a CPU hog, each failure counted and the start-up time measured.

    .venv/bin/python scripts/starts.py --count 300
    .venv/bin/python scripts/starts.py --count 20 --keep logs/starts   # every start's stderr kept

Each start is ``robot-2r-sim --scenario contact_wall --mode processes --duration 0.2 --bag
<tmp>`` (its own free ROS domain, as a user's run takes it), one after the other, so that a
start often takes the domain the run before it has just released. Every other start runs
beside a CPU hog (``python -c 'while 1: pass'``, started just before robot-2r-sim and
killed once it has exited). A start fails when robot-2r-sim exits non-zero or the run has
not every one of its steps.

Start-up time is the wall time from launching robot-2r-sim to the plant's first step: the
plant's ``done`` log line is stamped (system clock) when the run ends and says how long it
took from the first step, so first step = stamp - that; launch = the system clock just
before the launch. It includes starting robot-2r-sim and the five node processes.

It prints, for all starts and for each half (with and without the hog), the failures and
the median, 95th percentile and maximum start-up time; failed starts' stderr is kept in
``--keep`` (a temporary folder by default, named at the end). Exit 0 when no start failed.
This script imports nothing of robot_2r, so it measures whichever robot_2r the Python that
runs it imports (PYTHONPATH=<another checkout> measures that checkout's code).
``--baseline CHECKOUT`` compares two codes on one machine at one time (its load varies):
starts alternate in pairs between this Python's robot_2r and CHECKOUT's (PYTHONPATH), each
pair one start with the hog and one without, and the figures are given for each code.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIM = str(Path(sys.executable).parent / 'robot-2r-sim')
DONE = re.compile(r'^\[INFO\] \[(\d+\.\d+)\] \[plant\]: done: (\d+) steps .* in ([0-9.]+) s of wall time from the first step')
WAITING = re.compile(r'\[plant\]: waiting for (.*)$')


def one_start(index: int, work: Path, args, hog: bool, baseline: bool = False) -> dict:
    """Run robot-2r-sim once (on ``args.baseline``'s code if ``baseline``); what happened,
    with the start-up time (s) when it ran."""
    bag = work / f'bag-{index}'
    env = {**os.environ, 'PYTHONPATH': str(args.baseline)} if baseline else None
    err_path = work / f'start-{index}.err'
    hog_proc = subprocess.Popen([sys.executable, '-c', 'while 1: pass']) if hog else None
    try:
        with open(err_path, 'w') as err:
            launched = time.time()
            begun = time.monotonic()
            done = subprocess.run([SIM, '--scenario', args.scenario, '--mode', 'processes',
                                   '--duration', str(args.duration), '--bag', str(bag), '--json'],
                                  stdout=subprocess.PIPE, stderr=err, stdin=subprocess.DEVNULL, text=True,
                                  timeout=args.timeout, check=False, env=env)
            elapsed = time.monotonic() - begun
        code = done.returncode
        out = done.stdout.strip().splitlines()
    except subprocess.TimeoutExpired:
        code, out, elapsed = 'timeout', [], args.timeout
    finally:
        if hog_proc is not None:
            hog_proc.kill()
            hog_proc.wait()
    summary = {}
    if out:
        try:
            summary = json.loads(out[-1])
        except ValueError:
            pass
    lines = err_path.read_text(errors='replace').splitlines()
    startup = None
    for line in lines:
        m = DONE.match(line)
        if m:
            startup = float(m.group(1)) - float(m.group(3)) - launched
    waits = [m.group(1) for line in lines if (m := WAITING.search(line))]
    expected = round(args.duration * 1000)  # contact_wall: dt = 1 ms
    ok = code == 0 and summary.get('steps') == expected and startup is not None
    result = {'index': index, 'hog': hog, 'baseline': baseline, 'ok': ok, 'code': code, 'startup': startup, 'elapsed': elapsed,
              'domain': summary.get('domain_id'), 'failure': summary.get('failure'),
              'last_wait': waits[-1] if waits else None}
    if not ok or args.keep_all:
        shutil.copy(err_path, args.keep / err_path.name)
    err_path.unlink()
    shutil.rmtree(bag, ignore_errors=True)
    return result


def figures(results: list[dict]) -> str:
    times = sorted(r['startup'] for r in results if r['startup'] is not None)
    failed = sum(not r['ok'] for r in results)
    if not times:
        return f'{len(results)} starts, {failed} failed'
    p95 = times[min(len(times) - 1, round(0.95 * (len(times) - 1)))]
    return (f'{len(results):4d} starts, {failed} failed; start-up median {statistics.median(times):.2f} s, '
            f'p95 {p95:.2f} s, max {times[-1]:.2f} s')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=300, help='starts in all (default 300)')
    parser.add_argument('--scenario', default='contact_wall')
    parser.add_argument('--duration', type=float, default=0.2, help='simulated s a start runs (default 0.2)')
    parser.add_argument('--timeout', type=float, default=120.0, help='s of wall time a start may take')
    parser.add_argument('--keep', type=Path, help="folder for failed starts' stderr (default: a temporary one)")
    parser.add_argument('--keep-all', action='store_true', help="keep every start's stderr, not only failures'")
    parser.add_argument('--json', type=Path, help='write every start\'s figures to this file')
    parser.add_argument('--baseline', type=Path, metavar='CHECKOUT',
                        help="alternate with starts of CHECKOUT's robot_2r (PYTHONPATH) and compare")
    args = parser.parse_args(argv)
    args.keep = args.keep or Path(tempfile.mkdtemp(prefix='robot_2r-starts-logs-'))
    args.keep.mkdir(parents=True, exist_ok=True)
    for path in [None] + ([args.baseline] if args.baseline else []):
        env = {**os.environ, 'PYTHONPATH': str(path)} if path else None
        where = subprocess.run([sys.executable, '-c', 'import robot_2r; print(robot_2r.__file__)'], env=env,
                               cwd=tempfile.gettempdir(), capture_output=True, text=True, check=False).stdout.strip()
        print(f'robot_2r   {where}' + (' (baseline)' if path else ''), flush=True)
    results = []
    with tempfile.TemporaryDirectory(prefix='robot_2r-starts-') as tmp:
        for i in range(args.count):
            r = one_start(i, Path(tmp), args, hog=i % 2 == 1, baseline=bool(args.baseline) and (i // 2) % 2 == 1)
            results.append(r)
            state = 'ok' if r['ok'] else f'FAILED ({r["code"]}: {r["failure"] or r["last_wait"]})'
            startup = f'{r["startup"]:.2f} s' if r['startup'] is not None else '-'
            print(f'start {i + 1:4d}/{args.count} {"baseline " if r["baseline"] else ""}{"hog " if r["hog"] else "    "}'
                  f'domain {r["domain"]} start-up {startup:>7} {state}', flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    print()
    codes = [(' (this checkout)' if args.baseline else '', False)] + \
        ([(f' (baseline {args.baseline})', True)] if args.baseline else [])
    for label, baseline in codes:
        ours = [r for r in results if r['baseline'] == baseline]
        print(f'all        {figures(ours)}{label}')
        print(f'no hog     {figures([r for r in ours if not r["hog"]])}{label}')
        print(f'CPU hog    {figures([r for r in ours if r["hog"]])}{label}')
    print(f'logs       {args.keep}')
    return 0 if all(r['ok'] for r in results) else 1


if __name__ == '__main__':
    raise SystemExit(main())
