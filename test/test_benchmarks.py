"""The benchmarks still run end to end (a smoke test: figures are for `make bench`, never
asserted here; only that every stage ran and reported what it measures)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_bench_graph_runs_every_stage_and_writes_its_json(tmp_path):
    out = tmp_path / 'bench.json'
    proc = subprocess.run([sys.executable, str(ROOT / 'benchmarks' / 'bench_graph.py'), '--duration', '0.3',
                           '--repeat', '1', '--skip-analysis', '--json', str(out)],
                          capture_output=True, text=True, timeout=300)
    failures = ({k: r.get('failure') or r.get('repeats', {}).get('failures')
                 for k, r in json.loads(out.read_text()).get('graph', {}).items()} if out.is_file() else {})
    assert proc.returncode == 0, (failures, proc.stdout[-2000:] + proc.stderr[-2000:])
    res = json.loads(out.read_text())
    assert set(res['floor']) == {'in_process', 'in_process_spin_once', 'processes'}
    assert all(r['n'] == 300 for r in res['floor'].values())
    topics_per_step = {'in_process': 10, 'in_process_lean': 6, 'in_process_no_bag': 0, 'in_process_display': 10,
                       'processes': 10, 'processes_lean': 6, 'processes_no_bag': 0}
    assert set(res['graph']) == set(topics_per_step)
    for key, run in res['graph'].items():
        assert run['failure'] is None and run['steps'] == 300, key
        assert run['recorded_step_topics'] == topics_per_step[key], key
        if topics_per_step[key]:
            frames = 11 if key.endswith('_display') else 0  # the display's steps 0, 33, ..., 297 + the ellipse
            assert run['bag_messages'] == 300 * topics_per_step[key] + 1 + frames, key  # + the latched object
    cpu = res['graph']['processes']['cpu_per_step_us']
    assert set(cpu) == {'bag_recorder', 'trajectory_generator', 'impedance_controller',
                        'contact_emulator', 'plant', 'total'}, res['graph']['processes']['cpu_sampling']
    assert set(res['floor']['processes']['cpu_per_round_trip_us']) == {'A', 'B', 'total'}
    assert 'processes RTF >= 1' in res['targets'] and res['model']['rk4_step']['us'] > 0
    local = res['local']  # the floor through the local bus: no DDS write between its two nodes
    assert local['floor_local']['n'] == 300 and local['floor_local']['written_to_dds'] == 0
    assert {'task_per_message_us', 'timer_per_message_us', 'one_queue_us'} <= set(local['wakeups'])
    assert 'full graph in-process / monolithic <= 4 (median/mean)' in res['targets']
    paired = res['graph']['in_process']['repeats']['paired_us']  # the monolithic loop before the run
    assert len(paired) == 1 and paired[0] > 0
    assert res['ratios']['full graph / monolithic timed just before, in-process (median/mean, median of repeats)'] > 0
    assert 'targets (issue 6)' in proc.stdout


def test_bench_analysis_runs(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / 'benchmarks' / 'bench_analysis.py'), '--duration', '1',
                           '--keep', str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert 'peak memory' in proc.stdout and 'load contact bag' in proc.stdout


def test_bench_startup_times_both_commands(tmp_path):
    out = tmp_path / 'startup.json'
    proc = subprocess.run([sys.executable, str(ROOT / 'benchmarks' / 'bench_startup.py'), '--rounds', '1',
                           '--json', str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    res = json.loads(out.read_text())['median_s']
    assert {'row', 'exit'} <= set(res['sweep']) and res['sweep']['row'] < res['sweep']['exit']
    assert res['sim']['stepping'] < res['sim']['exit'] and '1-point sweep' in proc.stdout
