"""The sweep's files (robot_2r.sweep.table): every row journalled the moment it comes, the
tables rewritten when due and always at the end, a resume reading what the tables lack
from the journal; and, over real processes, a SIGKILLed sweep losing no finished row."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import yaml
from sweepcase import SPEC

import robot_2r
from robot_2r.sweep import table as tbl
from robot_2r.sweep.spec import parse_spec


def _row(point: str, k: float) -> dict:
    return {'point': point, 'impedance_controller.stiffness': [k, 0.0, 0.0, k], 'status': 'ok', 'failure': None,
            'steps': np.int64(400), 'tracking.rms_m': k * 1e-6, 'contact.peak_force_N': float('nan'), 'bag': None}


def _parquet(out) -> list[dict]:
    return pq.read_table(out / tbl.ResultsTable.PARQUET).to_pylist()


def _csv_points(out) -> list[str]:
    with open(out / tbl.ResultsTable.CSV, newline='') as f:
        return [r['point'] for r in csv.DictReader(f)]


def test_a_row_not_yet_tabled_is_journalled_and_resume_reads_it(tmp_path, monkeypatch):
    """The first row is tabled at once; with rewrites made rare, a later one is only in the
    journal (as after a SIGKILL between two rewrites): a resume has it, a line cut short is
    no row, and a flush tables every row in point order."""
    spec = parse_spec(SPEC)
    out = tmp_path / 'out'
    table = tbl.ResultsTable(out, spec)
    table.begin()
    table.add(_row('p0002', 900.0))
    assert [r['point'] for r in _parquet(out)] == ['p0002'] and _csv_points(out) == ['p0002']
    monkeypatch.setattr(tbl, 'WRITE_SHARE', 1e-9)   # the next rewrite due in ages
    table.write()
    table.add(_row('p0000', 300.0))
    assert [r['point'] for r in _parquet(out)] == ['p0002']   # not tabled yet ...
    journal = (out / tbl.ResultsTable.JOURNAL).read_text().splitlines()
    assert [json.loads(line)['point'] for line in journal] == ['p0002', 'p0000']   # ... but journalled
    with open(out / tbl.ResultsTable.JOURNAL, 'a') as f:
        f.write('{"point": "p0001", "status": "o')   # a line a kill cut short
    resumed = tbl.ResultsTable(out, spec, resume=True)
    assert resumed.done == {'p0000', 'p0002'}
    got = {r['point']: r for r in resumed.rows}
    assert got['p0000']['impedance_controller.stiffness'] == [300.0, 0.0, 0.0, 300.0]
    assert got['p0000']['steps'] == 400 and np.isnan(got['p0000']['contact.peak_force_N'])
    table.flush()
    assert [r['point'] for r in _parquet(out)] == ['p0000', 'p0002'] and _csv_points(out) == ['p0000', 'p0002']


def test_a_new_sweep_refuses_a_folder_holding_only_a_journal(tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    (out / tbl.ResultsTable.JOURNAL).write_text('')
    try:
        tbl.ResultsTable(out, parse_spec(SPEC))
    except robot_2r.Robot2RError as err:
        assert 'holds a sweep already' in str(err)
    else:
        raise AssertionError('a folder with a journal taken for a new sweep')


def test_a_sigkilled_sweep_loses_no_finished_row(tmp_path):
    """robot-2r-sweep SIGKILLed (it and its workers) once a row is journalled: --resume
    runs only the points without a row, and every journalled row is in the resumed table
    unchanged."""
    spec_file = tmp_path / 'spec.yaml'
    spec_file.write_text(yaml.safe_dump({**SPEC, 'duration': 4.0}, sort_keys=False))
    out = tmp_path / 'out'
    proc = subprocess.Popen([sys.executable, '-m', 'robot_2r.sweep.cli', str(spec_file), '--out', str(out),
                             '--workers', '1', '--quiet', '--no-plots'], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    journal = out / tbl.ResultsTable.JOURNAL
    try:
        deadline = time.monotonic() + 240
        while not (journal.is_file() and journal.read_text().count('\n') >= 1):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, 'no row journalled'
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    kept = [json.loads(line) for line in journal.read_text().splitlines()]
    assert 1 <= len(kept) < 4
    resumed = robot_2r.sweep(spec_file, out=out, workers=1, resume=True, plots=False)
    assert resumed.failed == [] and len(resumed.table) == 4
    rows = {r['point']: r for r in _parquet(out)}
    for r in kept:   # not run again: the same figures, the run's own timings too
        assert {k: rows[r['point']].get(k) for k in r} == r, r['point']
    assert _csv_points(out) == ['p0000', 'p0001', 'p0002', 'p0003']
