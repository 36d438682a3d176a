"""One point of a sweep or one trial of a study, run on a Dask worker: the plain, picklable
task function that both :func:`robot_2r.sweep.sweep` and :func:`robot_2r.tune` call (through
:class:`robot_2r.sweep.engine.PointRunner`), and :func:`make_task`, which builds its input.

:func:`run_point` takes plain values (the point's parameter file as text, the scenario,
duration and mode) and runs exactly what ``robot-2r-sim --scenario S --duration T
--params-file P`` runs, then computes the bag's metrics as ``robot-2r-analyze`` writes them
to metrics.json. It never raises for a failed run: the outcome says ``failed`` and why.

Isolation on a worker's host: a sweep's run always takes a free ROS domain of its own
(the domain locks of :mod:`robot_2r.domain`; ``ROS_DOMAIN_ID`` is ignored), discovery stays
on the host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no static peers), so runs never
hear each other however many workers share a machine or a domain number. The suite's
nodes log warnings and errors only (hundreds of runs' start and end lines would bury them).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ['STOP_POLL', 'isolate', 'make_task', 'metrics_entry', 'quiet_nodes', 'run_point']

STOP_POLL = 0.2  # s of wall time between looks at the sweep's stop event


def make_task(point: str, *, scenario: str, duration: float, overrides: Mapping[str, Any],
              mode: str = 'in-process', diagnostics: bool = True, bag: str | os.PathLike | None = None,
              stop: str | None = None, cold: bool = False) -> dict[str, Any]:
    """The plain values :func:`run_point` takes for one run.

    Args:
        point: the point's (or trial's) id, ``p0007`` or ``t0042``: letters and digits.
        scenario: a scenario name or file, as ``robot-2r-sim --scenario`` takes it.
        duration: s of simulated time.
        overrides: the run's parameter overrides keyed as a spec names them
            ({``node.param``: value}, fixed and varied ones alike); they become the
            ``--params-file`` text (:func:`robot_2r.config.to_params_yaml`).
        mode: ``in-process`` or ``processes``, as ``robot-2r-sim --mode``.
        diagnostics: False runs with ``--no-diagnostics``.
        bag: the folder to keep the run's bag in (absolute), or None for none.
        stop: the Dask event that stops the run between steps (set by the runner).
        cold: True builds the run's nodes, Context and domain anew (and reads its metrics
            back from the bag file) as ``robot-2r-sim`` does; False (in-process) runs it on
            the worker's warm suite (robot_2r.run.warm): the same rows, a fraction of the
            fixed cost.

    >>> task = make_task('p0000', scenario='free', duration=0.5, overrides={'trajectory_generator.ax': 0.2})
    >>> task['params'].splitlines()
    ['trajectory_generator:', '  ros__parameters: {ax: 0.2}']
    """
    from robot_2r import config as cfg
    from robot_2r.sweep.spec import nest
    if not point.isalnum():
        raise ValueError(f'point id {point!r}: letters and digits only')
    return {'point': point, 'scenario': scenario, 'duration': float(duration), 'mode': mode,
            'diagnostics': diagnostics, 'params': cfg.to_params_yaml(nest(dict(overrides))),
            'bag': None if bag is None else str(bag), 'stop': stop, 'cold': bool(cold)}


def isolate(env: dict | None = None) -> None:
    """This process's environment as a sweep's runs need it: no ``ROS_DOMAIN_ID`` (each run
    takes a free domain), discovery on this host only."""
    env = os.environ if env is None else env
    env.pop('ROS_DOMAIN_ID', None)
    env.pop('ROS_STATIC_PEERS', None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def quiet_nodes() -> None:
    """The suite's node loggers at WARN in this process (rcutils keeps the levels across
    the runs' Contexts)."""
    import rclpy.logging

    from robot_2r.run.plan import NODE_ORDER
    for name in NODE_ORDER:
        rclpy.logging.set_logger_level(name, rclpy.logging.LoggingSeverity.WARN)


def metrics_entry(bag) -> dict[str, Any]:
    """The bag's entry in robot-2r-analyze's metrics.json (default settings), exactly as
    that file holds it: NaN and inf as None, through JSON. ``bag``: the bag's folder, or a
    recording in memory (robot_2r.memory_bag.MemoryBag: the same decoding, the same bits)."""
    from robot_2r.analysis import metrics
    from robot_2r.analysis.bag import load_memory, load_run
    run = load_run(bag) if isinstance(bag, (str, os.PathLike)) else load_memory(bag)
    return json.loads(json.dumps(metrics.json_safe(metrics.compute(run))))


def _worker():
    """The Dask worker running this task, or None outside one."""
    try:
        from distributed import get_worker
        return get_worker()
    except (ImportError, ValueError):
        return None


def _watch(stop_name: str | None, stop) -> threading.Event | None:
    """A thread setting ``stop`` once the sweep's Dask event ``stop_name`` is set; returns
    the event that ends the thread."""
    if not stop_name:
        return None
    from distributed import Event, get_client
    event = Event(stop_name, client=get_client())   # the client looked up here, in the task's thread
    done = threading.Event()

    def poll() -> None:
        while not done.wait(STOP_POLL):
            try:
                if event.is_set():
                    stop.request(2)   # as a SIGINT would: the run stops between steps
                    return
            except Exception:  # noqa: BLE001 - the scheduler gone: the sweep is over
                stop.request(2)
                return
    threading.Thread(target=poll, name='robot_2r-sweep-stop', daemon=True).start()
    return done


def run_point(task: dict[str, Any]) -> dict[str, Any]:
    """Run one point; ``task``: ``point`` (id), ``scenario``, ``duration``, ``mode``,
    ``diagnostics``, ``params`` (the parameter file's text), ``bag`` (the folder to keep the
    bag in, or None: a scratch bag, deleted), ``stop`` (the sweep's Dask event name, or None).

    Returns the outcome: ``status`` (``ok``, ``failed``, or ``stopped`` when the sweep was
    stopped during the run), ``failure``, ``steps``, ``wall_time_s``, ``real_time_factor``,
    ``worker``, ``metrics`` (the metrics.json entry, None unless ok), ``bag`` (kept, or None)
    and ``task_time_s`` (the whole task, wall time)."""
    from robot_2r.errors import Robot2RError
    from robot_2r.run import simulate
    from robot_2r.run.result import StopRequest
    from robot_2r.run.warm import simulate_warm
    start = time.monotonic()
    if hasattr(signal, 'pthread_sigmask'):   # a thread of a worker started with SIGINT blocked (engine)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})   # nodes of a processes run stop on it
    isolate()
    quiet_nodes()
    worker = _worker()
    scratch = Path(worker.local_directory) if worker is not None else Path(tempfile.gettempdir())
    workdir = Path(tempfile.mkdtemp(prefix=f'robot_2r-sweep-{task["point"]}-', dir=scratch))
    keep = task.get('bag')
    outcome: dict[str, Any] = {'status': 'failed', 'failure': None, 'steps': 0, 'wall_time_s': None,
                               'real_time_factor': None, 'metrics': None, 'bag': None,
                               'worker': worker.address if worker is not None else None}
    stop = StopRequest()
    watcher = _watch(task.get('stop'), stop)
    try:
        params = workdir / 'params.yaml'
        params.write_text(task['params'])
        bag = Path(keep) if keep else workdir / 'bag'
        if keep and bag.exists():
            shutil.rmtree(bag)   # a run of this point killed before: its bag is not this run's
        memory = None
        try:
            if task['mode'] == 'in-process' and not task.get('cold'):
                warm = simulate_warm(task['scenario'], duration=task['duration'], bag=bag, keep_bag=bool(keep),
                                     params_files=[str(params)], diagnostics=task['diagnostics'], stop_event=stop)
                result, memory = warm.result, warm.memory
            else:
                result = simulate(task['scenario'], mode=task['mode'], duration=task['duration'], bag=bag,
                                  params_files=[str(params)], diagnostics=task['diagnostics'],
                                  stop_event=stop, quiet=True)
        except Robot2RError as err:
            outcome['failure'] = ' '.join(str(err).split())
            return outcome
        outcome.update(steps=result.steps, wall_time_s=result.wall_time,
                       real_time_factor=result.real_time_factor, failure=result.failure)
        if result.signal is not None and stop.is_set():
            outcome['status'] = 'stopped'
        elif result.ok:
            try:
                outcome['metrics'] = metrics_entry(bag) if memory is None else metrics_entry(memory)
                outcome['status'] = 'ok'
            except (Robot2RError, OSError, ValueError) as err:
                outcome['failure'] = f'bag unreadable: {" ".join(str(err).split())}'
        if keep and bag.exists():
            outcome['bag'] = str(bag)
        return outcome
    finally:
        if watcher is not None:
            watcher.set()
        shutil.rmtree(workdir, ignore_errors=True)
        outcome['task_time_s'] = time.monotonic() - start
