"""The commands' fixed costs as a user times them, start to exit (issue 27, point 5):

1. ``robot-2r-sweep`` of one 0.1 s contact_wall point (``--workers 1``, plots on, the
   default): the whole command, when the point's row came (``1/1 done``) and the exit;
   goal under 2 s.
2. ``robot-2r-sim --scenario contact_wall`` (10 s, in-process, recording): the whole
   command against the stepping it reports (``--json``'s ``wall_time_s``), and when its
   first line came (imports and configuration done).

Each is run ``--rounds`` times, interleaved; printed: the medians. The machine is shared:
compare figures of one run. ``PYTHONPATH=/path/to/other/checkout`` times another version
with the same commands (the console scripts import robot_2r from it).

    .venv/bin/python benchmarks/bench_startup.py [--rounds 5] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

BIN = Path(sys.executable).parent
RESULTS = Path(__file__).resolve().parent / 'results' / 'bench_startup.json'
SPEC = """scenario: contact_wall
duration: 0.1
grid:
  impedance_controller.stiffness: [[600.0, 0.0, 0.0, 600.0]]
"""


def _timed(command: list[str], marks: dict[str, str]) -> dict[str, float]:
    """Run ``command``; the wall time from its start to each mark (the first stderr line
    holding that text) and to its exit (``exit``), and its stdout as ``stdout``."""
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: dict[str, float] = {}
    errors: list[str] = []

    def read() -> None:
        for line in proc.stderr:
            errors.append(line)
            for name, text in marks.items():
                if name not in seen and text in line:
                    seen[name] = time.perf_counter() - start
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    out = proc.stdout.read()
    proc.wait()
    seen['exit'] = time.perf_counter() - start
    reader.join(timeout=10)
    if proc.returncode != 0:
        raise RuntimeError(f'{command[0]} exit {proc.returncode}: {"".join(errors)[-2000:]}')
    seen['stdout'] = out
    return seen


def sweep_once(folder: Path, i: int) -> dict[str, float]:
    spec = folder / 'one.yaml'
    spec.write_text(SPEC)
    got = _timed([str(BIN / 'robot-2r-sweep'), str(spec), '--out', str(folder / f'sweep{i}'), '--workers', '1'],
                 {'row': '1/1 done'})
    got.pop('stdout')
    return got


def sim_once(folder: Path, i: int) -> dict[str, float]:
    got = _timed([str(BIN / 'robot-2r-sim'), '--scenario', 'contact_wall', '--bag', str(folder / f'bag{i}'),
                  '--json'], {'first_line': 'robot-2r-sim: contact_wall'})
    got['stepping'] = json.loads(got.pop('stdout').splitlines()[-1])['wall_time']
    return got


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--json', type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    runs: dict[str, list[dict]] = {'sweep': [], 'sim': []}
    with tempfile.TemporaryDirectory(prefix='robot_2r-bench-startup-') as tmp:
        folder = Path(tmp)
        sim_once(folder, -1)   # warm-up: the page cache, the first participant
        for i in range(args.rounds):
            runs['sweep'].append(sweep_once(folder, i))
            runs['sim'].append(sim_once(folder, i))
    medians = {kind: {k: statistics.median(r[k] for r in rs if k in r) for k in rs[0]} for kind, rs in runs.items()}
    s, m = medians['sweep'], medians['sim']
    print(f'1-point sweep of 0.1 s, start to exit: {s["exit"]:.2f} s (goal < 2 s); the row at '
          f'{s.get("row", float("nan")):.2f} s')
    print(f'robot-2r-sim contact_wall 10 s, start to exit: {m["exit"]:.2f} s for {m["stepping"]:.2f} s of '
          f'stepping (fixed {m["exit"] - m["stepping"]:.2f} s); first line at {m["first_line"]:.2f} s')
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({'rounds': args.rounds, 'median_s': medians, 'runs': runs}, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
