"""robot-2r-sweep as a user runs it: a machine it cannot take down (--workers above the
cores refused before a worker starts), a stop at any moment (the cluster's start included)
in one line with 128 + N, --out checked before the cluster starts, a summary that names
only the files there are. Real processes, a real LocalCluster."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import robot_2r
from robot_2r.errors import Robot2RError
from robot_2r.sweep.engine import cores

SPEC = {'scenario': 'free', 'duration': 0.2, 'grid': {'trajectory_generator.ax': [0.2, 0.25]}}


def spec_file(tmp_path: Path) -> Path:
    path = tmp_path / 'spec.yaml'
    path.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    return path


def command(*args) -> list[str]:
    return [sys.executable, '-m', 'robot_2r.sweep.cli', *map(str, args)]


def children(pid: int) -> set[int]:
    """The processes ``pid`` has started and that still run (from /proc)."""
    found = set()
    try:
        for task in os.listdir(f'/proc/{pid}/task'):
            with open(f'/proc/{pid}/task/{task}/children') as f:
                found.update(int(c) for c in f.read().split())
    except (FileNotFoundError, ProcessLookupError):
        pass
    return found


def watch(proc: subprocess.Popen, timeout: float) -> set[int]:
    """Every child process seen while ``proc`` runs (looked at every 10 ms)."""
    seen: set[int] = set()
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        seen |= children(proc.pid)
        time.sleep(0.01)
    return seen


def test_more_workers_than_cores_is_refused_before_a_worker_starts(tmp_path):
    n = cores() + 1
    out = tmp_path / 'out'
    proc = subprocess.Popen(command(spec_file(tmp_path), '--out', out, '--workers', n), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    seen = watch(proc, 120)
    _, stderr = proc.communicate(timeout=60)
    assert (proc.returncode, stderr.splitlines()) == (2, [
        f'robot-2r-sweep: error: --workers: {n} is more than the {cores()} cores of this machine; '
        f'give at most {cores()}, or add --oversubscribe to start {n} worker processes anyway'])
    assert not seen, f'processes started: {seen}'
    assert not out.exists()
    with pytest.raises(Robot2RError, match=f'--workers: {n} is more than the {cores()} cores'):
        robot_2r.sweep(SPEC, out=out, workers=n)
    assert not out.exists()


def test_oversubscribed_beyond_the_memory_is_refused_too(tmp_path):
    out = tmp_path / 'out'
    done = subprocess.run(command(spec_file(tmp_path), '--out', out, '--workers', 1000, '--oversubscribe'),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith('robot-2r-sweep: error: --workers: 1000 worker processes need about 200 GB, '
                           'more than this machine has free ('), line
    assert not out.exists()


def test_oversubscribe_starts_them_anyway(tmp_path):
    n = cores() + 1
    result = robot_2r.sweep(SPEC, out=tmp_path / 'out', workers=n, oversubscribe=True, plots=False)
    assert result.failed == [] and len(result.table) == 2
    assert len(set(result.table['worker'])) >= 1


@pytest.mark.parametrize('out', ['/proc/robot_2r-sweep', '{file}/sub'], ids=['in /proc', 'under a file'])
def test_out_is_checked_before_the_cluster_starts(tmp_path, out):
    (tmp_path / 'file').write_text('a file')
    out = out.format(file=tmp_path / 'file')
    proc = subprocess.Popen(command(spec_file(tmp_path), '--out', out, '--workers', 1), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    seen = watch(proc, 120)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2, stderr
    (line,) = stderr.splitlines()
    assert line.startswith('robot-2r-sweep: error: --out: '), line
    assert not seen, f'processes started before --out was refused: {seen}'


def _cmdline(pid: int) -> bytes:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            return f.read()
    except FileNotFoundError:
        return b''


def _workers(pid: int) -> list[int]:
    """The Dask worker processes of the sweep ``pid``: those its forkserver forked, or
    spawned ones (a replacement)."""
    found = []
    for child in children(pid):
        line = _cmdline(child)
        if b'spawn_main' in line:
            found.append(child)
        elif b'multiprocessing.forkserver' in line:
            found.extend(children(child))
    return found


def _stop_during_start(tmp_path: Path, signum: int, group: bool):
    """Start the command, send ``signum`` as soon as its first worker process exists (the
    cluster is starting: the workers import Dask for a second or more); (return code,
    stdout, stderr, seconds from the signal to the end)."""
    out = tmp_path / 'out'
    proc = subprocess.Popen(command(spec_file(tmp_path), '--out', out, '--workers', 1, '--quiet'),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _workers(proc.pid)
            if workers:
                break
            time.sleep(0.005)
        assert proc.poll() is None and workers, 'no worker process started'
        (os.killpg(proc.pid, signum) if group else proc.send_signal(signum))
        asked = time.monotonic()
        stdout, stderr = proc.communicate(timeout=90)
        return proc.returncode, stdout, stderr, time.monotonic() - asked, out
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.mark.parametrize('signum, group', [(signal.SIGINT, True), (signal.SIGTERM, False)],
                         ids=['Ctrl-C: SIGINT to the process group', 'SIGTERM to the command'])
def test_a_stop_while_the_cluster_starts_is_one_line(tmp_path, signum, group):
    code, stdout, stderr, took, out = _stop_during_start(tmp_path, signum, group)
    name = signal.Signals(signum).name
    assert code == 128 + signum, stderr
    assert 'Traceback' not in stderr and 'Error' not in stderr, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'robot-2r-sweep: stopped by a signal ({name})'), stderr
    assert took < 20.0, f'{took:.1f} s from the signal to the end'
    # the summary names no file that is not there
    assert stdout.splitlines()[-1] == f'results  none yet in {out} (no point has a row)'
    assert not (out / 'results.parquet').exists()
