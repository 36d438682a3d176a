"""benchmarks/bench_tune.py still runs end to end (a smoke test: its figures are for the
benchmark's own run, never asserted here; only that both arms ran and reported)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_tune_runs_the_study_and_the_grid(tmp_path):
    out = tmp_path / 'bench.json'
    proc = subprocess.run([sys.executable, str(ROOT / 'benchmarks' / 'bench_tune.py'), '--trials', '2',
                           '--values', '1', '--duration', '0.3', '--workers', '1', '--json', str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    res = json.loads(out.read_text())
    assert res['study']['trials'] == 2 and res['grid']['points'] == 1
    assert res['study']['failed'] == res['grid']['failed'] == 0
    assert res['study']['wall_s'] > 0 and res['grid']['wall_s'] > 0
    assert 'study ' in proc.stdout and 'grid ' in proc.stdout
