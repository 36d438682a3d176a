"""The embedded cluster of a sweep or a study: a :class:`distributed.LocalCluster` whose
worker processes are forked from a forkserver that has imported what a run needs.

A spawned worker is a new interpreter that imports Dask (about 1 s on this machine) and,
at its first point, rclpy and the suite (another 0.5 s): most of a small sweep's wait.
:func:`start_forkserver`, called as a sweep or study begins (before the caller has
imported Dask itself), starts multiprocessing's forkserver with :data:`PRELOAD` imported
there, on another core while the caller goes on; :func:`local_cluster` then has its
nannies fork each worker from it, with those modules loaded. The forkserver holds no
thread, no ROS context and no DDS participant: a worker makes its own (robot_2r.run.warm).
A worker its nanny restarts later (after a death), or a cluster made after this process's
environment changed, is spawned as Dask does by default. The forkserver lives as long as
the process that started it.

Ctrl-C: the forkserver and every worker begin with SIGINT blocked (:func:`interrupt_blocked`;
a mask is inherited across fork and exec), until
:class:`~robot_2r.sweep.plugin.IgnoreInterrupt` ignores it in a worker and unblocks it,
so a Ctrl-C at the terminal while they import ends none of them with a traceback.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import warnings

__all__ = ['PRELOAD', 'dask_config', 'defaults_only', 'interrupt_blocked', 'local_cluster', 'serve_dashboard',
           'start_forkserver']

# What a worker imports for its first point (robot_2r.sweep.task.run_point and what it calls).
PRELOAD = ('distributed', 'distributed.nanny', 'rclpy', 'robot_2r.sweep.task', 'robot_2r.sweep.plugin',
           'robot_2r.run', 'robot_2r.run.warm', 'robot_2r.run.in_process', 'robot_2r.nodes',
           'robot_2r.analysis.bag', 'robot_2r.analysis.metrics', 'robot_2r.memory_bag')
_STARTED: list[dict] = []   # the environment and folder the forkserver was started with, once started
_PREFIXES = tuple({sys.prefix, sys.base_prefix, sys.exec_prefix})   # a new interpreter's own sys.path
# distributed.yaml's distributed.nanny.pre-spawn-environ (2025-2026 releases), for a user
# configuration that does not set it (Dask's own defaults load only with its import)
_PRE_SPAWN = {'MALLOC_TRIM_THRESHOLD_': 65536, 'OMP_NUM_THREADS': 1, 'MKL_NUM_THREADS': 1, 'OPENBLAS_NUM_THREADS': 1}


@contextlib.contextmanager
def interrupt_blocked():
    """SIGINT blocked in this thread for the block, and so in every thread started in it
    and every process those threads start (a signal mask is inherited by threads and kept
    across fork and exec); a SIGINT that comes meanwhile waits, and is handled as the block
    ends. The mask is this thread's only: the process's other threads still take signals."""
    if not hasattr(signal, 'pthread_sigmask'):
        yield
        return
    # multiprocessing starts its resource tracker with the first process, and unblocks
    # SIGINT in the starting thread after it (resource_tracker.ensure_running): started
    # here first, it leaves the mask alone.
    from multiprocessing import resource_tracker
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def defaults_only() -> bool:
    """Whether Dask's configuration, once Dask is imported, can hold nothing but its own
    defaults: Dask not imported yet, no ``DASK_*`` environment variable, no file in the
    folders Dask reads its configuration from (``dask.config.paths``, as Dask 2026.11 lists
    them). Then :func:`dask_config` need not import Dask (0.2 s) to know a value."""
    if 'dask' in sys.modules or any(k.startswith('DASK_') for k in os.environ):
        return False
    import site
    folders = ['/etc/dask', os.path.join(sys.prefix, 'etc', 'dask'),
               *[os.path.join(prefix, 'etc', 'dask') for prefix in site.PREFIXES],
               os.path.join(os.path.expanduser('~'), '.config', 'dask')]
    for folder in folders:
        try:
            if any(name.endswith(('.yaml', '.yml', '.json')) for name in os.listdir(folder)):
                return False
        except OSError:   # no such folder
            continue
    return True


def dask_config(key: str, default):
    """``dask.config.get(key, default)``; ``default`` without importing Dask when its
    configuration holds only its defaults (:func:`defaults_only`) and ``default`` is Dask's
    own default for ``key`` (the caller's word; test_cluster checks the ones used here)."""
    if defaults_only():
        return default
    import dask
    return dask.config.get(key, default=default)


def _worker_environment() -> dict[str, str]:
    """What Dask's nanny sets in the environment before it starts a worker
    (``distributed.nanny.pre-spawn-environ``, and a fixed PYTHONHASHSEED), as it computes
    it: a forked worker has the forkserver's environment, so the forkserver starts with it."""
    config = dask_config('distributed.nanny.pre-spawn-environ', _PRE_SPAWN)
    env = {k: os.environ.get(k, str(v)) for k, v in config.items() if v is not None}
    if env.get('PYTHONHASHSEED') in (None, '0'):
        env['PYTHONHASHSEED'] = '6640'
    return env


def start_forkserver() -> None:
    """Start the forkserver the embedded cluster's workers are forked from (once a
    process; module doc), with SIGINT blocked, and return: it imports :data:`PRELOAD` on
    its own while the caller goes on."""
    if _STARTED or not hasattr(os, 'fork'):
        return
    import multiprocessing
    from multiprocessing import forkserver
    os.environ.update(_worker_environment())   # the nanny would set it here too, before its first worker
    multiprocessing.set_forkserver_preload(list(PRELOAD))
    # Python 3.11's forkserver ignores the sys.path it is sent: this process's own entries
    # (a script's folder, a sys.path.insert) reach it as PYTHONPATH, as a spawned worker
    # gets them
    kept = os.environ.get('PYTHONPATH')
    own = [p for p in sys.path if p and not any(p.startswith(prefix) for prefix in _PREFIXES)]
    os.environ['PYTHONPATH'] = os.pathsep.join(own + ([kept] if kept else []))
    try:
        with interrupt_blocked():
            forkserver.ensure_running()
    finally:
        if kept is None:
            del os.environ['PYTHONPATH']
        else:
            os.environ['PYTHONPATH'] = kept
    _STARTED.append({'env': dict(os.environ), 'cwd': os.getcwd()})


def _forkable() -> bool:
    """Whether workers may be forked from the forkserver: it runs, and this process's
    environment and working folder are still those it was started with (a worker forked
    from it has those; after a change, a spawned worker gets the new ones, as without the
    forkserver)."""
    return bool(_STARTED) and {**os.environ, **_worker_environment()} == _STARTED[0]['env'] \
        and os.getcwd() == _STARTED[0]['cwd']


def local_cluster(n: int, *, dashboard: bool = True):
    """Worker processes (n) with one thread each (a run is single-threaded Python), forked
    from the forkserver (started here if :func:`start_forkserver` was not called), no
    statistical profiler; ``dashboard``: Dask's dashboard on :8787 (or a free port), its
    pages served a moment after the cluster stands (:func:`serve_dashboard`).

    The cluster is made with SIGINT blocked (:func:`interrupt_blocked`): its event loop's
    thread, and so a worker process it spawns later (a replacement), begins with SIGINT
    blocked too. The caller's own Ctrl-C, if one came during the start, is handled once
    the cluster stands (1-3 s for two workers), and the sweep then stops as at any other
    moment."""
    import logging

    import dask
    from distributed import LocalCluster
    start_forkserver()
    method = 'forkserver' if _forkable() else 'spawn'
    # Dask's statistical profiler keeps an hour of each worker's call stacks: ~1 MB a run of
    # the suite's, for nothing a sweep reads (docs/performance.md, Sweeps).
    with dask.config.set({'distributed.worker.profile.enabled': False,
                          'distributed.worker.multiprocessing-method': method}), interrupt_blocked(), \
            warnings.catch_warnings():
        # 8787 taken (another sweep, another Dask): a free port, which the dashboard line names
        warnings.filterwarnings('ignore', message='Port 8787 is already in use', category=UserWarning)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=':8787' if dashboard else None,
                               scheduler_kwargs={'dashboard': False}, silence_logs=logging.ERROR)
    if dashboard:
        serve_dashboard(cluster)
    return cluster


def serve_dashboard(cluster) -> threading.Thread:
    """Put the Dask dashboard's pages (Bokeh's) on the embedded scheduler's HTTP server,
    which the cluster started without them: importing them takes about 0.5 s, which a
    cluster's start then no longer waits for (most of a small sweep's). A thread imports
    them, then the scheduler's event loop adds them, as the scheduler would have at its
    start (``distributed.dashboard.scheduler.connect``); until then the address answers
    Dask's other routes (/health, /info) and 404 for the dashboard's. Returns the thread."""
    def run() -> None:
        try:
            from distributed.dashboard import scheduler as pages
        except ImportError:   # no Bokeh: Dask's own routes only, as Dask would serve
            return
        sched = cluster.scheduler
        if getattr(sched, 'http_application', None) is None or cluster.status.name != 'running':
            return

        def connect() -> None:
            pages.connect(sched.http_application, sched.http_server, sched, prefix='/')   # the Scheduler's default
        with contextlib.suppress(RuntimeError):   # the loop closed meanwhile (the sweep is over)
            cluster.loop.add_callback(connect)
    thread = threading.Thread(target=run, name='robot_2r-dashboard', daemon=True)
    thread.start()
    return thread
