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
import warnings

__all__ = ['PRELOAD', 'interrupt_blocked', 'local_cluster', 'start_forkserver']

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


def _worker_environment() -> dict[str, str]:
    """What Dask's nanny sets in the environment before it starts a worker
    (``distributed.nanny.pre-spawn-environ``, and a fixed PYTHONHASHSEED), as it computes
    it: a forked worker has the forkserver's environment, so the forkserver starts with it."""
    import dask
    config = dask.config.get('distributed.nanny.pre-spawn-environ', default=_PRE_SPAWN)   # without Dask's import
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


def local_cluster(n: int):
    """Worker processes (n) with one thread each (a run is single-threaded Python), forked
    from the forkserver (started here if :func:`start_forkserver` was not called), the
    dashboard on :8787 (or a free port), no statistical profiler.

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
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=':8787',
                            silence_logs=logging.ERROR)
