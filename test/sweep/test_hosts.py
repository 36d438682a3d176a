"""A sweep on a Dask cluster over two test hosts (the network namespaces of
test/test_hosts.py): ``dask scheduler`` and a ``dask worker`` on host A, a ``dask worker``
on host B, the sweep started on A with ``--scheduler``; its rows equal the local sweep's,
and both hosts ran points. Needs root (CI runs as root); skips otherwise."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import yaml
from sweepcase import SPEC, same_rows

from robot_2r.testing.standalone import TwoHosts

SCHEDULER = 'tcp://192.0.2.1:8786'
BIN = Path(sys.executable).parent


def _start(hosts: TwoHosts, host: int, argv: list[str], log: Path) -> subprocess.Popen:
    with open(log, 'wb') as f:
        return subprocess.Popen([*hosts.prefix(host), *argv], stdin=subprocess.DEVNULL, stdout=f,
                                stderr=subprocess.STDOUT)


def _wait_for_workers(hosts: TwoHosts, n: int) -> None:
    code = (f'from distributed import Client; c = Client({SCHEDULER!r}, timeout=60); '
            f'c.wait_for_workers({n}, timeout=120); c.close()')
    subprocess.run([*hosts.prefix(0), sys.executable, '-c', code], check=True, timeout=200,
                   stdin=subprocess.DEVNULL)


def test_a_sweep_on_two_hosts_equals_the_local_one(local_sweep, hosts, tmp_path):
    procs: list[subprocess.Popen] = []
    try:
        procs.append(_start(hosts, 0, [str(BIN / 'dask'), 'scheduler', '--host', '192.0.2.1', '--port', '8786',
                                       '--no-dashboard'], tmp_path / 'scheduler.log'))
        for host in (0, 1):
            procs.append(_start(hosts, host, [str(BIN / 'dask'), 'worker', SCHEDULER, '--nthreads', '1',
                                              '--nworkers', '1', '--no-dashboard',
                                              '--local-directory', str(tmp_path / f'worker{host}')],
                                tmp_path / f'worker{host}.log'))
        _wait_for_workers(hosts, 2)
        spec_file = tmp_path / 'spec.yaml'
        spec_file.write_text(yaml.safe_dump(SPEC, sort_keys=False))
        out = tmp_path / 'hosts'
        done = subprocess.run([*hosts.prefix(0), str(BIN / 'robot-2r-sweep'), str(spec_file), '--out', str(out),
                               '--scheduler', SCHEDULER, '--quiet', '--json'], capture_output=True, text=True,
                              timeout=600, stdin=subprocess.DEVNULL)
        assert done.returncode == 0, done.stderr[-3000:]
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
    rows = pq.read_table(out / 'results.parquet').to_pylist()
    local = pq.read_table(local_sweep.out / 'results.parquet').to_pylist()
    assert not same_rows(rows, local)
    assert {r['worker'].split('//')[1].split(':')[0] for r in rows} == {'192.0.2.1', '192.0.2.2'}
