"""benchmarks/bench_sweep.py still runs end to end (a smoke test at a tiny size: figures
are for `make bench`, never asserted here; only that every stage ran and reported)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_sweep_runs_every_stage(tmp_path):
    out = tmp_path / 'bench.json'
    proc = subprocess.run([sys.executable, str(ROOT / 'benchmarks' / 'bench_sweep.py'), '--points', '2',
                           '--duration', '0.2', '--memory-points', '4', '--memory-duration', '0.2',
                           '--json', str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads(out.read_text())
    assert report['throughput']['workers_1']['points'] == report['throughput']['workers_2']['points'] == 2
    assert report['throughput']['workers_1']['failed'] == report['throughput']['workers_2']['failed'] == 0
    assert report['memory']['points'] == 4 and report['memory']['samples'] > 0
    assert report['throughput']['workers_2_cold']['points'] == 2 and report['throughput']['workers_2_cold']['cold']
    assert 'speedup 2 workers / 1' in proc.stdout and 'engine overhead per point' in proc.stdout
    assert 'warm / --cold, 2 workers' in proc.stdout
    assert 'worker memory over 4 points' in proc.stdout
