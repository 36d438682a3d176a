"""Sweeps on real Dask clusters of real worker processes, each point a real run of the
suite: rows equal single runs of robot-2r-sim + robot-2r-analyze bit for bit; a stopped
sweep keeps its rows and resumes to the uninterrupted one; a killed worker's point is
retried once, then recorded failed."""
from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from sweepcase import DURATION, SPEC, same_rows

import robot_2r
from robot_2r.sweep.spec import params_yaml, parse_spec
from robot_2r.sweep.table import FIRST_COLUMNS, flatten


def rows_of(out: Path) -> list[dict]:
    return pq.read_table(out / 'results.parquet').to_pylist()


def single_run(tmp_path: Path, point_id: str, params: str) -> tuple[dict, dict]:
    """robot-2r-sim --params-file P, then robot-2r-analyze --out: (sim summary, metrics entry)."""
    from robot_2r import sim
    from robot_2r.analysis import cli
    params_file = tmp_path / f'{point_id}.yaml'
    params_file.write_text(params)
    bag, report = tmp_path / f'bag-{point_id}', tmp_path / f'report-{point_id}'
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert sim.main(['--scenario', SPEC['scenario'], '--duration', str(DURATION), '--params-file',
                         str(params_file), '--bag', str(bag), '--quiet', '--json']) == 0
        assert cli.main([str(bag), '--out', str(report)]) == 0
    summary = json.loads(stdout.getvalue().splitlines()[0])
    entry = json.loads((report / 'metrics.json').read_text())['runs'][0]
    return summary, entry


def test_four_points_equal_four_single_runs(local_sweep, tmp_path):
    spec = parse_spec(SPEC)
    rows = rows_of(local_sweep.out)
    assert [r['point'] for r in rows] == [p.id for p in spec.points]
    assert list(local_sweep.table['point']) == [p.id for p in spec.points]
    forces = []
    for point, row in zip(spec.points, rows):
        summary, entry = single_run(tmp_path, point.id, params_yaml(spec, point))
        expected = {k: v for k, v in flatten(entry).items() if k != 'bag' and not k.startswith('figures.')}
        assert row['status'] == 'ok' and row['failure'] is None and row['bag'] is None
        assert row['steps'] == summary['steps'] == expected.pop('steps') == round(DURATION / 0.001)
        assert row['worker'].startswith('tcp://')
        assert row['real_time_factor'] == row['steps'] * 0.001 / row['wall_time_s']
        for key, value in point.values.items():
            assert row[key] == value
        differences = [f'{k}: sweep {row.get(k)!r} != single run {v!r}' for k, v in expected.items()
                       if row.get(k, 'missing') != v]
        assert not differences, f'{point.id}:\n' + '\n'.join(differences)
        extra = set(row) - set(expected) - set(point.values) - set(FIRST_COLUMNS) - {'point', 'bag'}
        assert not extra
        forces.append(row['contact.peak_force_N'])
    # the grid's second wall is in the arm's way, the first is not: the rows tell them apart
    assert forces[0] == forces[2] == 0.0 and forces[1] > 10.0 and forces[3] > forces[1]
    assert not (local_sweep.out / 'bags').exists()
    csv = (local_sweep.out / 'results.csv').read_text().splitlines()
    assert len(csv) == 5 and csv[0].startswith('point,impedance_controller.stiffness,contact_emulator.point,steps')
    assert yaml.safe_load((local_sweep.out / 'spec.yaml').read_text()) == SPEC
    assert json.loads((local_sweep.out / 'sweep.json').read_text())['robot_2r_version'] == robot_2r.__version__
    assert (local_sweep.out / 'plots' / 'tradeoff.png').is_file()


def test_bags_are_kept_on_request(tmp_path):
    spec = {**SPEC, 'duration': 0.2, 'grid': {'contact_emulator.friction': [0.1]}}
    result = robot_2r.sweep(spec, out=tmp_path / 'out', workers=1, bags=True, plots=False)
    bag = (tmp_path / 'out' / 'bags' / 'p0000').resolve()
    row = rows_of(tmp_path / 'out')[0]
    assert result.failed == [] and row['bag'] == str(bag)
    assert (bag / 'metadata.yaml').is_file()
    from robot_2r.sweep.task import metrics_entry
    entry = flatten(metrics_entry(bag))
    assert all(row[k] == v for k, v in entry.items() if k not in ('bag', 'steps'))


def wait_for_rows(path: Path, n: int, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            rows = pq.read_table(path).num_rows
            if rows >= n:
                return rows
        except OSError:
            pass
        time.sleep(0.1)
    raise AssertionError(f'no {n} rows in {path} within {timeout} s')


# Long enough points that the signal, sent once the first row is on disk, finds points
# left: a warm 0.4 s point takes about 0.1 s, so SPEC's whole sweep would be over by then.
LONG_SPEC = {**SPEC, 'duration': 4.0}


@pytest.fixture(scope='module')
def long_sweep(tmp_path_factory):
    """LONG_SPEC swept without a stop, on two workers: what a stopped and resumed sweep must equal."""
    result = robot_2r.sweep(LONG_SPEC, out=tmp_path_factory.mktemp('sweep') / 'long', workers=2)
    assert result.failed == [] and len(result.table) == 4
    return result


@pytest.mark.parametrize('signum, group', [(signal.SIGTERM, False), (signal.SIGINT, True)],
                         ids=['SIGTERM to the command', 'Ctrl-C: SIGINT to its process group'])
def test_a_signal_keeps_the_rows_and_resume_runs_the_rest(long_sweep, tmp_path, signum, group):
    spec_file = tmp_path / 'spec.yaml'
    spec_file.write_text(yaml.safe_dump(LONG_SPEC, sort_keys=False))
    out = tmp_path / 'out'
    command = [sys.executable, '-m', 'robot_2r.sweep.cli', str(spec_file), '--out', str(out), '--workers', '1',
               '--quiet']
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=group)
    try:
        wait_for_rows(out / 'results.parquet', 1, timeout=240)
        if group:   # as the terminal sends it: the workers get it too
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)
        asked = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        took = time.monotonic() - asked
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signum, stderr
    name = signal.Signals(signum).name
    assert stderr.splitlines()[-1].startswith(f'robot-2r-sweep: stopped by a signal ({name}): ')
    assert 'Traceback' not in stderr, stderr
    assert took < 15.0, f'took {took:.1f} s to stop'
    first = rows_of(out)
    assert 1 <= len(first) < 4 and all(r['status'] == 'ok' for r in first)

    resumed = robot_2r.sweep(spec_file, out=out, workers=1, resume=True)
    rows = rows_of(out)
    assert resumed.failed == [] and [r['point'] for r in rows] == ['p0000', 'p0001', 'p0002', 'p0003']
    kept = {r['point']: r for r in rows}
    assert all(kept[r['point']] == r for r in first)   # the finished rows were not run again
    assert not same_rows(rows, rows_of(long_sweep.out))


def _workdirs(scratch: Path, point: str) -> set[Path]:
    """The scratch folders of the point's runs that have started so far (each holds the
    run's parameter file; a warm run writes no bag file to look for)."""
    try:
        return {p.parent for p in scratch.glob(f'**/robot_2r-sweep-{point}-*/params.yaml')}
    except FileNotFoundError:   # a folder deleted while globbing (a worker closing)
        return set()


def _worker_pid(client, not_in: set[int]) -> tuple[str, int]:
    """The one worker's address and pid, once it is one not in ``not_in`` (a replacement)."""
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        try:
            pids = {a: p for a, p in client.run(os.getpid).items() if p not in not_in}
        except Exception:  # noqa: BLE001 - asked while the killed one was still listed
            pids = {}
        if pids:
            return next(iter(pids.items()))
        time.sleep(0.05)
    raise AssertionError('no worker came back')


def _killer(client, scratch: Path, plan: list[tuple[str, int]], killed: list[str]) -> None:
    """SIGKILL the worker running each point of ``plan`` that many times, each time the
    moment its run has started (its pid asked before, so that no round trip to the workers
    lets a short run end first, under load)."""
    seen: set[Path] = set()
    dead: set[int] = set()
    for point, times in plan:
        for _ in range(times):
            address, pid = _worker_pid(client, dead)
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline and not _workdirs(scratch, point) - seen:
                time.sleep(0.02)
            seen |= _workdirs(scratch, point)
            os.kill(pid, signal.SIGKILL)
            dead.add(pid)
            killed.append(address)


def test_a_killed_worker_is_replaced_and_its_point_retried_once(tmp_path):
    from distributed import Client, LocalCluster
    scratch = tmp_path / 'scratch'
    # 4 s: a run steps for about 0.6 s (in one process, 7x real time) after a start of
    # 0.1-1 s (warm or a fresh worker's first), so the kill, within 20 ms of the run's
    # scratch folder appearing, comes while it runs
    spec = {'scenario': 'contact_wall', 'duration': 4.0, 'zip': {'contact_emulator.friction': [0.1, 0.2]}}
    killed: list[str] = []
    with LocalCluster(n_workers=1, threads_per_worker=1, local_directory=str(scratch),
                      dashboard_address=None) as cluster, Client(cluster) as client:
        killer = threading.Thread(target=_killer, args=(client, scratch, [('p0000', 1), ('p0001', 2)], killed))
        killer.start()
        result = robot_2r.sweep(spec, out=tmp_path / 'out', client=client, plots=False)
        killer.join(timeout=60)
    assert len(killed) == 3, killed
    first, second = rows_of(tmp_path / 'out')
    assert first['status'] == 'ok' and first['steps'] == 4000 and first['worker'] not in killed[:1]
    assert second['status'] == 'failed' and 'KilledWorker' in second['failure'], second['failure']
    assert second['failure'] == 'its worker died during the run 2 times (KilledWorker)'
    assert result.failed == ['p0001']


def test_a_failed_run_is_a_row_and_the_sweep_goes_on(tmp_path):
    spec_file = tmp_path / 'spec.yaml'
    # 1 us to find every node ready: the second point's plant gives up before its first step
    spec_file.write_text(yaml.safe_dump({'scenario': 'free', 'duration': 0.2,
                                         'zip': {'plant.start_timeout': [30.0, 1e-6, 30.0]}}, sort_keys=False))
    out = tmp_path / 'out'
    done = subprocess.run([sys.executable, '-m', 'robot_2r.sweep.cli', str(spec_file), '--out', str(out),
                           '--workers', '1', '--quiet', '--json'], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    assert done.stderr.splitlines()[-1] == 'robot-2r-sweep: 1 of 3 points failed: p0001 (their rows say why)'
    assert json.loads(done.stdout)['failed'] == ['p0001']
    ok, failed, after = rows_of(out)
    assert ok['status'] == after['status'] == 'ok' and ok['tracking.rms_m'] == after['tracking.rms_m']
    assert failed['status'] == 'failed' and failed['steps'] == 0 and failed['tracking.rms_m'] is None
    assert failed['failure'] and '\n' not in failed['failure'] and failed['worker'] == ok['worker']
