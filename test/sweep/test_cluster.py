"""The embedded cluster (robot_2r.sweep.cluster), as a sweep's engine makes it, each case
in a Python process of its own (a forkserver is one a process, started with the
environment of its time: the test process's has changed by now): its workers are forked
from the forkserver with what a run needs already imported, the environment Dask's nanny
gives a worker, SIGINT ignored and unblocked once the plugin ran; after the environment
changed, workers are spawned with the new one; never more workers than runs to do."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import robot_2r

SCRIPT = textwrap.dedent('''
    import json, os, signal, sys
    from multiprocessing import forkserver
    from robot_2r.sweep import cluster
    from robot_2r.sweep.engine import Engine

    def facts(preload=cluster.PRELOAD):   # in a worker: imports nothing of robot_2r
        return {'ppid': os.getppid(), 'preloaded': [m for m in preload if m in sys.modules],
                'omp': os.environ.get('OMP_NUM_THREADS'), 'hashseed': os.environ.get('PYTHONHASHSEED'),
                'mark': os.environ.get('ROBOT_2R_TEST_MARK'),
                'sigint_ignored': signal.getsignal(signal.SIGINT) == signal.SIG_IGN,
                'sigint_blocked': signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set())}

    if __name__ == '__main__':
        workers, change, at_most = int(sys.argv[1]), sys.argv[2] == 'change', int(sys.argv[3]) or None
        cluster.start_forkserver()
        if change:
            os.environ['ROBOT_2R_TEST_MARK'] = 'changed'
        engine = Engine(workers=workers, scheduler=None, client=None, at_most=at_most)
        try:
            engine.client.wait_for_workers(min(workers, at_most or workers), timeout=120)
            seen = engine.client.run(facts)
            print(json.dumps({'server': forkserver._forkserver._forkserver_pid,
                              'workers': list(seen.values())}))
        finally:
            engine.close()
''')


def _cluster_facts(tmp_path, workers: int, change: bool = False, at_most: int = 0) -> dict:
    script = tmp_path / 'cluster_case.py'
    script.write_text(SCRIPT)
    done = subprocess.run([sys.executable, str(script), str(workers), 'change' if change else 'same', str(at_most)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def test_workers_are_forked_from_the_preloaded_forkserver(tmp_path):
    from robot_2r.sweep import cluster
    got = _cluster_facts(tmp_path, 2)
    assert len(got['workers']) == 2
    for f in got['workers']:
        assert f['ppid'] == got['server'], got   # forked by the forkserver, not spawned
        assert f['preloaded'] == list(cluster.PRELOAD), f   # before any task imported them
        assert f['omp'] == '1' and f['hashseed'], f   # Dask's pre-spawn environment
        assert f['sigint_ignored'] and not f['sigint_blocked'], f


def test_after_an_environment_change_workers_are_spawned_with_it(tmp_path):
    got = _cluster_facts(tmp_path, 1, change=True)
    ((f,),) = [got['workers']]
    assert f['mark'] == 'changed' and f['ppid'] != got['server'], got
    assert f['sigint_ignored'] and not f['sigint_blocked'], f


def test_no_more_workers_than_points(tmp_path):
    spec = {'scenario': 'free', 'duration': 0.05, 'grid': {'trajectory_generator.ax': [0.2]}}
    result = robot_2r.sweep(spec, out=tmp_path / 'out', workers=2, plots=False)
    assert result.failed == [] and len(result.table) == 1
    assert len(_cluster_facts(tmp_path, 2, at_most=1)['workers']) == 1


DASHBOARD = textwrap.dedent('''
    import json, sys, time, urllib.error, urllib.request
    from robot_2r.sweep.engine import Engine

    if __name__ == '__main__':
        engine = Engine(workers=1, scheduler=None, client=None, at_most=int(sys.argv[1]))
        try:
            link, status = engine.dashboard, None
            deadline = time.monotonic() + 60
            while link and status != 200 and time.monotonic() < deadline:
                try:
                    with urllib.request.urlopen(link, timeout=5) as page:
                        status, body = page.status, page.read().decode()
                except urllib.error.HTTPError as err:   # 404 until the pages are on
                    status, body = err.code, ''
                    time.sleep(0.1)
            print(json.dumps({'link': link, 'status': status, 'bokeh': 'Bokeh' in body if link else None}))
        finally:
            engine.close()
''')


def test_the_dashboard_is_served_for_a_sweep_of_more_than_one_round(tmp_path):
    """More points than workers: the dashboard's address, and Bokeh's status page there once
    its pages are on (they come a moment after the cluster: serve_dashboard); every point at
    once (one round): no dashboard."""
    script = tmp_path / 'dashboard_case.py'
    script.write_text(DASHBOARD)
    got = {}
    for points in (3, 1):
        done = subprocess.run([sys.executable, str(script), str(points)], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
        got[points] = json.loads(done.stdout.splitlines()[-1])
    assert got[3]['link'].endswith('/status') and got[3]['status'] == 200 and got[3]['bokeh'], got
    assert got[1] == {'link': None, 'status': None, 'bokeh': None}, got


def test_dasks_defaults_are_known_without_importing_it(tmp_path):
    """With no Dask configuration anywhere, the values the cluster needs before Dask's import
    (the nanny's pre-spawn environment, the scheduler address) are Dask's own defaults; a
    DASK_ variable, or Dask imported, sends the cluster to Dask's configuration instead."""
    code = textwrap.dedent('''
        import json, os, sys
        from robot_2r.sweep import cluster
        before = cluster.defaults_only()
        import dask, distributed  # noqa: F401 - distributed's defaults load with it
        print(json.dumps({'before': before, 'after': cluster.defaults_only(),
                          'pre_spawn': dask.config.get('distributed.nanny.pre-spawn-environ'),
                          'ours': cluster._PRE_SPAWN, 'address': dask.config.get('scheduler-address', None)}))
    ''')
    env = {k: v for k, v in os.environ.items() if not k.startswith('DASK_')}
    env['HOME'] = str(tmp_path)   # no ~/.config/dask of the user's
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout)
    assert got['before'] is True and got['after'] is False, got
    assert got['pre_spawn'] == got['ours'] and got['address'] is None, got
    env['DASK_SCHEDULER_ADDRESS'] = 'tcp://192.0.2.1:8786'
    done = subprocess.run([sys.executable, '-c', 'from robot_2r.sweep import cluster; print(cluster.defaults_only())'],
                          capture_output=True, text=True, timeout=120, env=env)
    assert done.stdout.strip() == 'False', done.stderr
