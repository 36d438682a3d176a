"""Running a sweep on Dask distributed: :func:`sweep`.

The engine: an embedded :class:`distributed.LocalCluster` (one single-threaded worker
process per core, or ``workers``), an existing cluster's scheduler (``scheduler``, or
Dask's own configuration ``scheduler-address``: ``dask scheduler`` / ``dask worker`` on
other machines, dask-jobqueue, dask-kubernetes), or the caller's ``client``. The spec is
parsed once here; each worker gets plain values (:func:`robot_2r.sweep.task.run_point`,
submitted as worker threads free: as many points in flight as the cluster has threads),
and the rows are written here as the futures complete (``as_completed``), so a row is on
disk as soon as its run has ended.

A worker that dies during a run (SIGKILL, out of memory) is replaced by its nanny, and the
scheduler runs the point once more on a live worker (``allowed-failures`` = 1, set on the
scheduler for the sweep); a second death records the point ``failed`` (KilledWorker). Stopping
(``stop_event`` set, Ctrl-C): no new run starts, the running ones stop between steps (a Dask
event they watch), their partial results are dropped, the rows so far stay; ``resume=True``
then runs only the points without a row.
"""
from __future__ import annotations

import functools
import math
import os
import sys
import threading
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robot_2r.arguments import writable_folder
from robot_2r.errors import Robot2RError
from robot_2r.sweep import table as tbl
from robot_2r.sweep.cluster import dask_config, local_cluster, start_forkserver
from robot_2r.sweep.progress import ProgressLine
from robot_2r.sweep.spec import SweepSpec, load_spec, parse_spec
from robot_2r.sweep.task import make_task

__all__ = ['ALLOWED_FAILURES', 'STOP_GRACE', 'Engine', 'PointRunner', 'SweepResult', 'check_engine_args', 'cores',
           'sweep']

ALLOWED_FAILURES = 1    # a point is retried once after its worker died, then recorded failed
STOP_GRACE = 5.0        # s of wall time the running points get to stop after a stop request
POLL = 0.5              # s at most between looks at the stop request and the progress line
WORKER_MEMORY = 200e6   # bytes a worker process may hold (about 130 MB running in-process points)
MEMORY_SHARE = 0.8      # of the memory available, the most the workers may take


@dataclass
class SweepResult:
    """What a sweep did.

    Attributes:
        table: every row so far (this run's and, resumed, the earlier ones), in point order,
            a pandas DataFrame (see :mod:`robot_2r.sweep.table` for the columns), made on
            first use (pandas' import is 0.3 s that ``robot-2r-sweep`` itself never needs).
        out: the sweep's folder (results.parquet, results.csv, spec.yaml, plots/, bags/).
        failed: the ids of the points whose run failed.
        points: the number of points in the spec.
        rows: the number of rows (points with a row).
        stopped: the signal name when the sweep was stopped before every point ran, else None.
        dashboard: the Dask dashboard's address, if it has one.
    """

    out: Path
    failed: list[str]
    points: int
    rows: int
    stopped: str | None = None
    dashboard: str | None = None
    frame: Callable[[], Any] | None = field(default=None, repr=False, compare=False)   # makes ``table``

    @functools.cached_property
    def table(self):
        """The rows as a pandas DataFrame (class doc)."""
        return self.frame()

    @property
    def missing(self) -> int:
        """Points without a row (a stopped sweep's; ``resume=True`` runs them)."""
        return self.points - self.rows

    def summary(self) -> dict[str, Any]:
        """The figures as plain JSON-able values (``robot-2r-sweep --json``); ``results``
        is the results.parquet file, None while no point has a row."""
        results = self.out / tbl.ResultsTable.PARQUET
        return {'out': str(self.out), 'points': self.points, 'rows': self.rows,
                'failed': self.failed, 'missing': self.missing, 'stopped': self.stopped,
                'results': str(results) if results.is_file() else None, 'dashboard': self.dashboard}


def _spec(spec: SweepSpec | Mapping | str | os.PathLike) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, Mapping):
        return parse_spec(dict(spec))
    return load_spec(spec)


def _default_out(spec: SweepSpec) -> Path:
    return Path('sweeps') / f'{Path(spec.scenario).stem}-{time.strftime("%Y%m%d-%H%M%S")}'


def _set_allowed_failures(dask_scheduler=None, n: int = ALLOWED_FAILURES) -> int:
    """On the scheduler: retry a task once after its worker died (then KilledWorker)."""
    dask_scheduler.allowed_failures = n
    return n


def cores() -> int:
    """The cores this process may run on (its CPU affinity, else the machine's): the
    embedded cluster's most workers without ``oversubscribe``."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:   # not Linux
        return os.cpu_count() or 1


def _available_memory() -> int | None:
    """Bytes of memory available to new processes (Linux MemAvailable), or None."""
    try:
        with open('/proc/meminfo') as f:
            for line in f:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _check_workers(workers: int | None, oversubscribe: bool, address: str | None, client) -> None:
    """Robot2RError for more embedded workers than cores, unless ``oversubscribe``: each
    runs a simulation flat out, so more only share the cores; and, oversubscribed too, for
    more than the memory available holds (:data:`WORKER_MEMORY` each, with a margin)."""
    if workers is None or address or client is not None:
        return
    n = cores()
    if workers > n and not oversubscribe:
        raise Robot2RError(f'--workers: {workers} is more than the {n} cores of this machine; give at most '
                           f'{n}, or add --oversubscribe to start {workers} worker processes anyway')
    available = _available_memory()
    if available is not None and workers * WORKER_MEMORY > MEMORY_SHARE * available:
        most = max(1, int(MEMORY_SHARE * available // WORKER_MEMORY))
        raise Robot2RError(f'--workers: {workers} worker processes need about '
                           f'{workers * WORKER_MEMORY / 1e9:.0f} GB, more than this machine has free '
                           f'({available / 1e9:.1f} GB); give at most {most}')


def check_engine_args(workers: int | None, scheduler: str | None, client, oversubscribe: bool = False) -> str | None:
    """The scheduler to reach (None: the client given, or a LocalCluster); Robot2RError
    for workers or a scheduler that cannot be (more embedded workers than cores without
    ``oversubscribe``, or than the free memory holds), before any worker starts."""
    address = scheduler or (None if client is not None else dask_config('scheduler-address', None))
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise Robot2RError(f'--workers: must be a whole number >= 1, got {workers!r}')
    if workers is not None and (address or client is not None):
        raise Robot2RError('--workers: the cluster of --scheduler (or the client given) has its own workers')
    if scheduler is not None and (not isinstance(scheduler, str) or '://' not in scheduler):
        raise Robot2RError(f'--scheduler: expected an address such as tcp://HOST:8786, got {scheduler!r}')
    _check_workers(workers, oversubscribe, address, client)
    return address


class Engine:
    """The Dask client of a sweep or a study, and the cluster it made (closed by :meth:`close`).

    ``workers``: processes of an embedded LocalCluster (default one per core; more than
    :func:`cores` only with ``oversubscribe``; no more than ``at_most``, the runs to do),
    with Dask's dashboard unless they can run every run at once (one round: nothing to
    watch that the progress line does not say, and the dashboard's 0.5 s start is most of
    a small sweep's wait);
    ``scheduler``: an existing cluster's address; ``client``: the caller's (not closed here)."""

    def __init__(self, *, workers: int | None, scheduler: str | None, client, oversubscribe: bool = False,
                 at_most: int | None = None):
        from distributed import Client
        self._asked, self._threads = 0.0, 1
        self.cluster = None
        self._dashboard = True
        self.own_client = client is None
        address = check_engine_args(workers, scheduler, client, oversubscribe)
        if client is not None:
            self.client = client
        elif address:
            try:
                self.client = Client(address, timeout='10s')
            except (OSError, TimeoutError, ValueError) as err:
                raise Robot2RError(f'--scheduler: cannot reach the Dask scheduler at {address}: '
                                   f'{" ".join(str(err).split())}') from err
        else:
            n = max(1, min(workers or cores(), at_most or math.inf))   # no worker without a run to do
            self._dashboard = at_most is None or at_most > n
            try:
                self.cluster = local_cluster(n, dashboard=self._dashboard)
            except (OSError, RuntimeError, TimeoutError) as err:
                raise Robot2RError(f'--workers: cannot start a LocalCluster of {n} workers: '
                                   f'{" ".join(str(err).split())}') from err
            self.client = Client(self.cluster)
            from robot_2r.sweep.plugin import IgnoreInterrupt
            self.client.register_plugin(IgnoreInterrupt())
        self.client.run_on_scheduler(_set_allowed_failures)

    @property
    def dashboard(self) -> str | None:
        """The Dask dashboard's address, or None."""
        if not self._dashboard:
            return None
        try:
            return self.client.dashboard_link
        except Exception:  # noqa: BLE001 - no dashboard (bokeh missing, or a remote one off)
            return None

    def threads(self) -> int:
        """The cluster's worker threads now (at least 1: points wait for workers to come),
        asked of the scheduler at most once a second."""
        now = time.monotonic()
        if now - self._asked > 1.0:
            self._asked = now
            try:
                self._threads = max(1, sum(self.client.nthreads().values()))
            except Exception:  # noqa: BLE001 - the scheduler busy: the last count holds
                pass
        return self._threads

    def close(self) -> None:
        """Close the client and cluster made here; Dask's complaints about the connections
        that closing ends (logged tracebacks) are not the user's concern."""
        import logging
        logger = logging.getLogger('distributed')
        level = logger.level
        logger.setLevel(logging.CRITICAL)
        try:
            if self.own_client:
                self.client.close(timeout=10)
            if self.cluster is not None:
                self.cluster.close(timeout=10)
        finally:
            logger.setLevel(level)


class _Progress(ProgressLine):
    """Points done, failed, running and the time left."""

    def __init__(self, total: int, enabled: bool):
        super().__init__(enabled)
        self.total = total
        self.done = self.failed = self.running = 0

    def text(self) -> str:
        left = self.total - self.done
        if self.done:
            eta = (time.monotonic() - self.start) / self.done * left
            left_text = f'{int(eta // 60)}:{int(eta % 60):02d} left'
        else:
            left_text = 'time left unknown'
        return f'robot-2r-sweep: {self.done}/{self.total} done, {self.failed} failed, {self.running} running, {left_text}'


def _tasks(spec: SweepSpec, points, out: Path, bags: bool, cold: bool = False) -> list[dict[str, Any]]:
    """What run_point takes for each point."""
    return [make_task(p.id, scenario=spec.scenario, duration=spec.duration, mode=spec.mode,
                      diagnostics=spec.diagnostics, overrides={**spec.fixed, **p.values},
                      bag=(out / 'bags' / p.id).resolve() if bags else None, cold=cold)
            for p in points]


def _lost(point: str, err: BaseException) -> dict[str, Any]:
    """The outcome of a point whose task raised (its worker died twice: KilledWorker)."""
    name = type(err).__name__
    text = ' '.join(str(err).split())
    if name == 'KilledWorker':
        text = f'its worker died during the run {ALLOWED_FAILURES + 1} times (KilledWorker)'
    return {'status': 'failed', 'failure': f'{name}: {text}' if name != 'KilledWorker' else text}


def sweep(spec: SweepSpec | Mapping | str | os.PathLike, *, out: str | os.PathLike | None = None,
          workers: int | None = None, scheduler: str | None = None, client=None, resume: bool = False,
          bags: bool = False, quiet: bool = True, stop_event: threading.Event | None = None,
          plots: bool = True, oversubscribe: bool = False, cold: bool = False) -> SweepResult:
    """Run every point of a sweep spec on Dask and return the table.

    Args:
        spec: a spec file, a mapping (as the file holds it) or a parsed :class:`SweepSpec`.
        out: the sweep's folder (default ``sweeps/<scenario>-<time>``); must hold no sweep
            unless ``resume``.
        workers: worker processes of the embedded LocalCluster (default: one per core; more
            than :func:`cores` only with ``oversubscribe``).
        scheduler: a Dask scheduler's address (``tcp://HOST:8786``) to run on instead.
        client: a ``distributed.Client`` of the caller's to run on (not closed here).
        resume: run only the points without a row in ``out`` (the spec must be the same).
        bags: keep each run's bag as ``out/bags/<point>/`` (on a cluster, on the worker's
            host: give ``out`` on a shared file system); else no bag is left behind.
        quiet: False prints the dashboard's address and a progress line on stderr.
        stop_event: set it (from a signal handler, say) to stop the sweep.
        plots: write ``out/plots/`` at the end.
        oversubscribe: allow more ``workers`` than the machine has cores.
        cold: each point on a graph of its own, its metrics read back from its bag file, as
            ``robot-2r-sim`` + ``robot-2r-analyze`` (the same rows, slower); by default a
            worker keeps its nodes between in-process points (robot_2r.run.warm).

    Raises:
        Robot2RError: a bad spec, argument, ``out`` or scheduler, before a worker starts.
    """
    spec = _spec(spec)
    # a bad argument stops the sweep before anything is written or started
    address = check_engine_args(workers, scheduler, client, oversubscribe)
    out = Path(out) if out is not None else _default_out(spec)
    results = tbl.ResultsTable(out, spec, resume=resume)
    writable_folder('--out', out)
    todo = [p for p in spec.points if p.id not in results.done]
    values = {p.id: p.values for p in spec.points}
    if todo and address is None and client is None:
        start_forkserver()   # the workers' imports, on another core while Dask is imported here
    engine = Engine(workers=workers, scheduler=scheduler, client=client, oversubscribe=oversubscribe,
                    at_most=len(todo)) if todo else None
    try:
        results.begin()
    except BaseException:
        if engine is not None:
            engine.close()
        raise
    progress = _Progress(len(spec.points), not quiet)
    progress.done = len(results.rows)
    progress.failed = sum(r['status'] != 'ok' for r in results.rows)
    stopped = None
    dashboard = engine.dashboard if engine is not None else None
    closing = None
    try:
        if engine is not None:
            if not quiet and dashboard:
                print(f'robot-2r-sweep: {len(todo)} of {len(spec.points)} points; Dask dashboard '
                      f'{dashboard}', file=sys.stderr, flush=True)
            preimport(plots)
            stopped = _run(engine, spec, todo, values, results, out, bags, progress, stop_event, cold)
    except BaseException:
        if engine is not None:
            engine.close()
        raise
    finally:
        results.flush()   # every row in results.parquet and .csv, however the sweep ended
        progress.end()
    try:
        if engine is not None:   # the cluster closes while the plots are drawn
            closing = threading.Thread(target=engine.close, name='robot_2r-sweep-close')
            closing.start()
        if plots and results.rows and stopped is None:   # a stopped sweep draws once resumed to its end
            from robot_2r.sweep import plots as plotting
            plotting.write_plots(out / 'plots', spec, results.ordered())
    finally:
        if closing is not None:
            closing.join()
    ordered = results.ordered()
    failed = [r['point'] for r in ordered if r['status'] != 'ok']
    return SweepResult(out=out, failed=failed, points=len(spec.points), rows=len(ordered), stopped=stopped,
                       dashboard=dashboard, frame=results.frame)


def preimport(plots: bool) -> None:
    """Import what writing the rows (pyarrow) and the plots (matplotlib) takes, and
    draw matplotlib's first figure (:func:`robot_2r.sweep.plots.warm_up`), in a thread of
    its own while the first points run: not on the way from the last row to the exit, nor
    before the cluster stands (Dask's import here, on the way to it, would share the
    interpreter with them)."""
    def run() -> None:
        import pyarrow.parquet  # noqa: F401 - the first row's
        if plots:
            from robot_2r.sweep.plots import warm_up
            warm_up()
    threading.Thread(target=run, name='robot_2r-sweep-imports', daemon=True).start()


class PointRunner:
    """Runs on an engine's workers, as many in flight as the cluster has worker threads: the
    one way a sweep's points and a study's trials reach :func:`robot_2r.sweep.task.run_point`.

    The caller submits a task (:func:`robot_2r.sweep.task.make_task`) while :meth:`slots` is
    above zero and collects the outcomes as they end (:meth:`collect`). A point is on a worker
    only while it runs, so a worker's death counts against the point it was running alone
    (Dask also counts the tasks queued on a dead worker), and :attr:`running` is exact.
    :meth:`stop` sets the Dask event the running points watch: they stop between steps and
    return ``status: stopped``. A task that raised (its worker died twice: KilledWorker)
    comes back as a failed outcome, never as an exception.
    """

    def __init__(self, engine: Engine, *, kind: str = 'sweep'):
        from distributed import Event, as_completed
        self.engine = engine
        run_id = uuid.uuid4().hex[:8]
        self._prefix = f'robot_2r-{kind}-{run_id}-'
        self.stop_name = f'robot_2r-{kind}-stop-{run_id}'
        self._stop = Event(self.stop_name, client=engine.client)
        self._in_flight: dict[str, Any] = {}
        self._queue = as_completed()
        self._collected: list = []   # futures whose outcomes were taken, released at the next submit or collect

    @property
    def running(self) -> int:
        """Runs submitted and not yet collected."""
        return len(self._in_flight)

    def slots(self) -> int:
        """How many more runs may be submitted now."""
        return max(0, self.engine.threads() - len(self._in_flight))

    def submit(self, task: dict[str, Any]) -> None:
        """Start one run (its ``point`` must be unique among those in flight)."""
        from robot_2r.sweep.task import run_point
        key = self._prefix + task['point']
        future = self.engine.client.submit(run_point, {**task, 'stop': self.stop_name}, key=key, pure=False)
        self._in_flight[key] = future
        self._queue.add(future)
        self._release()

    def _release(self) -> None:
        """Let Dask forget the runs collected so far: after the next submission, not before
        it (the client's stream to the scheduler sends at most once every 10 ms: a release
        sent just before would hold the next run's submission that long)."""
        for future in self._collected:
            future.release()
        self._collected.clear()

    def collect(self, timeout: float = POLL) -> list[tuple[str, dict[str, Any]]]:
        """The runs that have ended, as (point id, outcome), waiting up to ``timeout`` s for
        the first; [] if none ended by then. Cancelled runs are left out."""
        from distributed import wait
        self._release()
        if not self._queue.has_ready() and self._in_flight:
            try:   # back as soon as a run is done
                wait(list(self._in_flight.values()), timeout=timeout, return_when='FIRST_COMPLETED')
            except TimeoutError:
                pass
        if not self._queue.has_ready():
            return []
        ended = []
        for future in self._queue.next_batch(block=False):
            self._in_flight.pop(future.key, None)
            point = future.key[len(self._prefix):]
            if not future.cancelled():
                try:
                    outcome = future.result()
                except Exception as err:  # noqa: BLE001 - a lost task is a failed run, never the caller's end
                    outcome = _lost(point, err)
                ended.append((point, outcome))
            self._collected.append(future)
        return ended

    def stop(self) -> None:
        """The running points stop between steps (their outcomes say ``stopped``)."""
        self._stop.set()

    def cancel(self) -> None:
        """Cancel every run still in flight (after :meth:`stop` and its grace)."""
        self.engine.client.cancel(list(self._in_flight.values()))
        self._in_flight.clear()


def _run(engine: Engine, spec, todo, values, results, out, bags, progress, stop_event, cold=False) -> str | None:
    """Submit the points, write each row as it arrives; the stop's reason if stopped."""
    from collections import deque
    runner = PointRunner(engine)
    waiting = deque(_tasks(spec, todo, out, bags, cold))
    stopped = None
    deadline = math.inf

    def top_up() -> None:
        while waiting and runner.slots():
            runner.submit(waiting.popleft())
        progress.running = runner.running
    try:
        while waiting or runner.running:
            if stopped is None and stop_event is not None and stop_event.is_set():
                stopped = getattr(stop_event, 'name', None) or 'a stop request'
                runner.stop()    # the running points stop between steps
                waiting.clear()  # and no new one starts
                deadline = time.monotonic() + STOP_GRACE
            if time.monotonic() > deadline:
                break
            top_up()
            ended = runner.collect(POLL)
            if not ended:
                results.flush_due()
                progress.show()
                continue
            top_up()   # the freed workers start their next points before the rows are written
            for point, outcome in ended:
                _record(point, outcome, values, results, progress)
            progress.running = runner.running
            progress.show(force=not progress.tty)
    except KeyboardInterrupt:
        stopped = 'SIGINT'
        runner.stop()
    finally:
        runner.cancel()
    return stopped


def _record(point: str, outcome: dict[str, Any], values, results: tbl.ResultsTable, progress: _Progress) -> None:
    """The row of a finished run, written; a stopped run's result is dropped."""
    if outcome.get('status') == 'stopped':
        return
    results.add(tbl.row(point, values[point], outcome))
    progress.done += 1
    progress.failed += outcome.get('status') != 'ok'
