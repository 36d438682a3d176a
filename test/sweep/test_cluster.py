"""The embedded cluster (robot_2r.sweep.cluster), as a sweep's engine makes it: its workers
are forked from the forkserver with what a run needs already imported, the environment
Dask's nanny gives a worker, SIGINT ignored and unblocked once the plugin ran; and no
more workers than the runs to do."""
from __future__ import annotations

import os
import signal
import sys

import cloudpickle

import robot_2r
from robot_2r.sweep import cluster
from robot_2r.sweep.engine import Engine

# pytest imports this file under a name no worker can import: its functions go by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def _worker_facts(preload=cluster.PRELOAD) -> dict:
    """In a worker (imports nothing of robot_2r: what it holds, it held before)."""
    return {'ppid': os.getppid(), 'preloaded': [m for m in preload if m in sys.modules],
            'omp': os.environ.get('OMP_NUM_THREADS'), 'hashseed': os.environ.get('PYTHONHASHSEED'),
            'sigint_ignored': signal.getsignal(signal.SIGINT) == signal.SIG_IGN,
            'sigint_blocked': signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set())}


def test_workers_are_forked_from_the_preloaded_forkserver():
    from multiprocessing import forkserver
    engine = Engine(workers=2, scheduler=None, client=None)
    try:
        engine.client.wait_for_workers(2, timeout=120)
        facts = engine.client.run(_worker_facts)
        server = forkserver._forkserver._forkserver_pid
    finally:
        engine.close()
    assert len(facts) == 2
    for f in facts.values():
        assert f['ppid'] == server, (f, server)   # forked by the forkserver, not spawned
        assert f['preloaded'] == list(cluster.PRELOAD), f   # before any task imported them
        assert f['omp'] == '1' and f['hashseed'], f   # Dask's pre-spawn environment
        assert f['sigint_ignored'] and not f['sigint_blocked'], f


def test_no_more_workers_than_points(tmp_path):
    spec = {'scenario': 'free', 'duration': 0.05, 'grid': {'trajectory_generator.ax': [0.2]}}
    result = robot_2r.sweep(spec, out=tmp_path / 'out', workers=2, plots=False)
    assert result.failed == [] and len(result.table) == 1
    engine = Engine(workers=2, scheduler=None, client=None, at_most=1)
    try:
        assert len(engine.client.scheduler_info()['workers']) == 1
    finally:
        engine.close()


def test_after_an_environment_change_workers_are_spawned_with_it(monkeypatch):
    from multiprocessing import forkserver
    cluster.start_forkserver()
    monkeypatch.setenv('ROBOT_2R_TEST_MARK', 'changed')
    engine = Engine(workers=1, scheduler=None, client=None)
    try:
        engine.client.wait_for_workers(1, timeout=120)
        seen = engine.client.run(lambda: (os.getppid(), os.environ.get('ROBOT_2R_TEST_MARK')))
    finally:
        engine.close()
    ((ppid, mark),) = seen.values()
    assert mark == 'changed' and ppid != forkserver._forkserver._forkserver_pid
