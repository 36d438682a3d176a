"""Running a study: :func:`tune` asks Optuna for trials and runs them as a sweep runs its
points (:class:`robot_2r.sweep.engine.PointRunner`, :func:`robot_2r.sweep.task.run_point`).

Ask and tell with trials in flight: as many trials are asked as the cluster has free worker
threads, each is submitted as one run, and each is told as its run ends, then the next is
asked (TPE with ``constant_liar``, so trials asked while others run spread out). With one
worker the study is sequential, so a seeded one gives the same trials every time.

A range's bounds are in reach: each range dimension is asked of Optuna over the range widened
by ``EDGE`` (15 %) of its width on each side, in its own scale (log(value) for a log range),
and the number drawn is clipped back into the box (:func:`drawn_range`, :func:`clip`). A
sampler drawing inside a box only nears its bounds; clipped, a bound has positive
probability (EDGE / (1 + 2 EDGE), 11.5 % a bound under a uniform draw) and TPE learns
to put its mass there when the best trials sit on it, as a grid holds its bounds exactly.
Optuna's ``params`` keep the number drawn (outside the box, for a clipped one); the
trial's ``values``, its run, its row and best.yaml hold the clipped number actually run.

The study is Optuna's RDB storage: ``DIR/study.db`` (SQLite) by default, any SQLAlchemy URL
with ``storage``. A trial is written when it is told; its user attributes hold its row
(``row``: the sweep's columns, :func:`robot_2r.sweep.table.row`), its constraint values
(``constraints``: {``KEY <= X``: value}, <= 0 where met; the same values are the trial's
Optuna constraints, ``Trial.set_constraint``, which TPE and NSGA-II read) and ``feasible``;
a failed run is a FAIL trial with its ``failure``. A study is counted by its finished
trials (COMPLETE, or FAIL from the run itself). Stopping (``stop_event`` set, Ctrl-C,
SIGTERM): no new trial is asked, the running ones stop between steps and are told FAIL
with user attribute ``stopped`` (the signal's name); they do not count, so ``resume=True``
asks new trials until the study has its count of finished ones. A process killed outright
(SIGKILL) leaves its trials in flight RUNNING in the storage: they do not count either.
"""
from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robot_2r.errors import Robot2RError
from robot_2r.sweep import table as tbl
from robot_2r.sweep.cluster import start_forkserver
from robot_2r.sweep.engine import STOP_GRACE, Engine, PointRunner, check_engine_args
from robot_2r.sweep.progress import ProgressLine
from robot_2r.sweep.task import make_task
from robot_2r.tune.spec import TuneSpec, load_spec, metric_value, parse_spec

__all__ = ['EDGE', 'TuneResult', 'best_trials', 'clip', 'counted', 'drawn_range', 'feasible', 'open_study', 'params_file', 'trial_id', 'trials_frame', 'tune']

POLL = 0.5   # s at most between looks at the stop request and the progress line
# A range's bounds reached: Optuna draws from the range widened by EDGE of its width on each
# side (in its own scale) and the number is clipped back, so a bound has probability
# EDGE / (1 + 2 EDGE) under a uniform draw, and TPE can learn to put its mass there.
EDGE = 0.15


@dataclass
class TuneResult:
    """What a study found.

    Attributes:
        study: the :class:`optuna.study.Study` (its storage holds every trial).
        best: the best feasible finished trial (one objective), else None.
        front: the feasible Pareto front (several objectives; one objective: [best]).
        trials: the finished trials as a pandas DataFrame, one row a trial in number order,
            with the sweep's columns (``point`` is the trial id ``t0042``) and ``feasible``.
        out: the study's folder (study.db by default, spec.yaml, best.yaml or pareto/, plots/).
        stopped: the signal's name when the study was stopped before its count, else None.
        spec: the validated spec.
        files: the parameter files written ({trial id: path}): best.yaml or pareto/<trial>.yaml.
    """

    study: Any
    best: Any
    front: list
    trials: Any
    out: Path
    stopped: str | None
    spec: TuneSpec
    files: dict[str, str]

    @property
    def finished(self) -> int:
        """The study's finished trials (COMPLETE, or FAIL from the run)."""
        return len(self.trials)

    def summary(self) -> dict[str, Any]:
        """The figures as plain JSON-able values (``robot-2r-tune --json``)."""
        def trial(t) -> dict[str, Any]:
            return {'trial': trial_id(t.number), 'values': list(t.values),
                    'params': t.user_attrs.get('values'), 'file': self.files.get(trial_id(t.number))}
        rows = self.trials
        return {'out': str(self.out), 'trials': self.spec.trials, 'finished': self.finished,
                'feasible': int(rows['feasible'].sum()) if len(rows) else 0,
                'failed': int((rows['status'] != 'ok').sum()) if len(rows) else 0,
                'objectives': [f'{o.direction} {o.key}' for o in self.spec.objectives],
                'best': trial(self.best) if self.best is not None else None,
                'front': [trial(t) for t in self.front], 'stopped': self.stopped}


def trial_id(number: int) -> str:
    """The id of trial ``number`` (its run's point id): ``t0042``."""
    return f't{number:04d}'


def feasible(trial) -> bool:
    """A finished trial met every constraint (its ``constraints`` all <= 0)."""
    return all(c <= 0 for c in trial.user_attrs.get('constraints', {}).values())


def _sampler(spec: TuneSpec):
    """The spec's sampler; the constraints reach TPE and NSGA-II through each trial's
    ``set_constraint`` values (Optuna 5's way; ``constraints_func`` is deprecated there)."""
    import optuna
    name = spec.sampler_name
    if name == 'tpe':
        return optuna.samplers.TPESampler(seed=spec.seed, constant_liar=True, multivariate=True)
    if name == 'nsga2':
        return optuna.samplers.NSGAIISampler(seed=spec.seed)
    if name == 'cmaes':
        return optuna.samplers.CmaEsSampler(seed=spec.seed)
    return optuna.samplers.RandomSampler(seed=spec.seed)


def _comparable(source: Mapping) -> dict:
    return {k: v for k, v in source.items() if k != 'trials'}


def open_study(spec: TuneSpec, storage: str, *, resume: bool):
    """Create the study in ``storage`` (or load it, ``resume``), quietly; Robot2RError when
    it exists and ``resume`` is False, or is missing or another spec's when resuming."""
    import json
    import warnings

    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings('ignore', category=optuna.exceptions.ExperimentalWarning)
    try:
        names = optuna.get_all_study_names(storage)
    except Exception as err:  # noqa: BLE001 - SQLAlchemy's many errors: one line
        raise Robot2RError(f'--storage: cannot open {storage}: {" ".join(str(err).split())[:200]}') from None
    sampler = _sampler(spec)
    if resume:
        if spec.study not in names:
            raise Robot2RError(f'--resume: {storage} holds no study {spec.study!r}')
        study = optuna.load_study(study_name=spec.study, storage=storage, sampler=sampler)
        kept = study.user_attrs.get('spec')
        if kept is not None and _comparable(json.loads(kept)) != _comparable(json.loads(json.dumps(spec.source))):
            raise Robot2RError(f'--resume: the spec differs from study {spec.study!r}\'s (only trials may change); '
                               'resume with that spec, or start another study')
        return study
    if spec.study in names:
        raise Robot2RError(f'--out: {storage} holds study {spec.study!r} already; --resume it, or choose '
                           'another --out (or the spec\'s study: name)')
    from robot_2r import __version__
    study = optuna.create_study(study_name=spec.study, storage=storage, sampler=sampler,
                                directions=[o.direction for o in spec.objectives])
    study.set_user_attr('spec', json.dumps(spec.source))
    study.set_user_attr('robot_2r_version', __version__)
    study.set_metric_names([o.key for o in spec.objectives])
    return study


def drawn_range(d) -> tuple[float, float]:
    """The range Optuna draws a range dimension ``d`` from: [low, high] widened on each side
    by ``EDGE`` times its width in the dimension's own scale (of log(value) on a log scale):
    [low - EDGE w, high + EDGE w], or [low e^-EDGE w, high e^EDGE w] with w = log(high/low)."""
    if d.log:
        w = EDGE * (math.log(d.high) - math.log(d.low))
        return math.exp(math.log(d.low) - w), math.exp(math.log(d.high) + w)
    w = EDGE * (d.high - d.low)
    return d.low - w, d.high + w


def clip(d, x: float) -> float:
    """A number drawn from :func:`drawn_range` put back into [low, high]: the bound beyond it."""
    return min(max(float(x), d.low), d.high)


def _suggest(trial, spec: TuneSpec) -> dict[str, Any]:
    """The trial's numbers, one per dimension of the search, asked of Optuna: a choice as it
    is; a range drawn from :func:`drawn_range` and clipped to the box (:func:`clip`), so each
    bound has positive probability (Optuna's ``params`` keep the number drawn; the values
    run, the row and best.yaml hold the clipped one)."""
    numbers = {}
    for term in spec.terms:
        for d in term.dimensions:
            if d.choices is not None:
                numbers[d.name] = trial.suggest_categorical(d.name, list(d.choices))
            else:
                low, high = drawn_range(d)
                numbers[d.name] = clip(d, trial.suggest_float(d.name, low, high, log=d.log))
    return numbers


def counted(study) -> list:
    """The study's finished trials: COMPLETE, or FAIL from the run (not a stopped one)."""
    from optuna.trial import TrialState
    return [t for t in study.get_trials(deepcopy=False)
            if t.state == TrialState.COMPLETE or (t.state == TrialState.FAIL and 'stopped' not in t.user_attrs
                                                   and 'row' in t.user_attrs)]


def _tell(study, trial, spec: TuneSpec, values: dict, outcome: dict):
    """Tell one trial its run's outcome; the FrozenTrial if it counts (finished, not
    stopped), else None."""
    from optuna.trial import TrialState
    if outcome.get('status') == 'stopped':
        trial.set_user_attr('stopped', outcome.get('stopped_by', 'a stop request'))
        study.tell(trial, state=TrialState.FAIL)
        return None
    row = tbl.row(trial_id(trial.number), values, outcome)
    trial.set_user_attr('row', row)
    failure = outcome.get('failure') if outcome.get('status') != 'ok' else None
    objective = []
    if failure is None:
        for o in spec.objectives:
            v = metric_value(row, o.key)
            if v is None or isinstance(v, bool) or not math.isfinite(float(v)):
                failure = f'objective {o.key} is {v!r}'
                break
            objective.append(float(v))
    limits: dict[str, float] = {}
    if failure is None:
        for c in spec.constraints:
            v = metric_value(row, c.key)
            if v is None or (isinstance(v, list) and None in v):
                failure = f'constraint {c.key} is {v!r}'
                break
            limits.update(c.violations(v))
    if failure is not None:
        trial.set_user_attr('failure', failure)
        return study.tell(trial, state=TrialState.FAIL)
    for name, value in limits.items():
        trial.set_constraint(name, value)
    trial.set_user_attr('constraints', limits)
    trial.set_user_attr('feasible', all(c <= 0 for c in limits.values()))
    return study.tell(trial, objective)


class _Progress(ProgressLine):
    """Trials done, feasible, running, best so far."""

    def __init__(self, spec: TuneSpec, enabled: bool):
        super().__init__(enabled)
        self.spec = spec
        self.done = self.feasible = self.running = 0
        self.best: tuple[str, list[float]] | None = None

    def add(self, trial) -> None:
        self.done += 1
        if trial.state.name != 'COMPLETE' or not feasible(trial):
            return
        self.feasible += 1
        if len(self.spec.objectives) == 1:
            sign = 1 if self.spec.objectives[0].direction == 'minimize' else -1
            if self.best is None or sign * trial.values[0] < sign * self.best[1][0]:
                self.best = (trial_id(trial.number), list(trial.values))

    def text(self) -> str:
        best = ''
        if self.best is not None:
            best = f', best {self.spec.objectives[0].key} {self.best[1][0]:.6g} ({self.best[0]})'
        elif len(self.spec.objectives) == 1:
            best = ', no feasible trial yet'
        return f'robot-2r-tune: {self.done}/{self.spec.trials} done, {self.feasible} feasible, {self.running} running{best}'


def _run(study, spec: TuneSpec, runner: PointRunner, progress: _Progress, stop_event) -> str | None:
    """Ask, submit, collect, tell until the study has its count; the stop's reason if stopped."""
    in_flight: dict[str, tuple[Any, dict]] = {}
    stopped = None
    deadline = math.inf

    def top_up() -> None:
        done = len(counted(study))   # the storage's count: a study shared by several machines
        while stopped is None and not (stop_event is not None and stop_event.is_set()) \
                and done + len(in_flight) < spec.trials and runner.slots():
            trial = study.ask()
            values = spec.values(_suggest(trial, spec))
            trial.set_user_attr('values', values)
            task = make_task(trial_id(trial.number), scenario=spec.scenario, duration=spec.duration,
                             overrides=spec.overrides(values), mode=spec.mode, diagnostics=spec.diagnostics)
            runner.submit(task)
            in_flight[task['point']] = (trial, values)
        progress.running = len(in_flight)
    try:
        top_up()
        while in_flight:
            if stopped is None and stop_event is not None and stop_event.is_set():
                stopped = getattr(stop_event, 'name', None) or 'a stop request'
                runner.stop()
                deadline = time.monotonic() + STOP_GRACE
            if time.monotonic() > deadline:
                break
            ended = runner.collect(POLL)
            for point, outcome in ended:
                trial, values = in_flight.pop(point)
                if stopped is not None and outcome.get('status') == 'stopped':
                    outcome = {**outcome, 'stopped_by': stopped}
                told = _tell(study, trial, spec, values, outcome)
                if told is not None:
                    progress.add(told)
            top_up()
            progress.show(force=bool(ended) and not progress.tty)
    except KeyboardInterrupt:
        stopped = stopped or 'SIGINT'
        runner.stop()
    finally:
        runner.cancel()
        _fail_left(study, in_flight, stopped or 'an error')
    return stopped


def _fail_left(study, in_flight: dict, reason: str) -> None:
    """The trials still in flight told FAIL, ``stopped``: they do not count."""
    from optuna.trial import TrialState
    for trial, _ in in_flight.values():
        try:
            trial.set_user_attr('stopped', reason)
            study.tell(trial, state=TrialState.FAIL)
        except Exception:  # noqa: BLE001 - told already, or the storage gone: it stays RUNNING
            pass
    in_flight.clear()


def best_trials(study, spec: TuneSpec) -> tuple[Any, list]:
    """The best feasible COMPLETE trial (one objective; else None) and the feasible Pareto
    front (several objectives; one objective: [best] or [])."""
    from optuna.trial import TrialState
    done = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)) if feasible(t)]
    signs = [1 if o.direction == 'minimize' else -1 for o in spec.objectives]
    keyed = [(tuple(s * v for s, v in zip(signs, t.values)), t) for t in done]
    if len(signs) == 1:
        if not keyed:
            return None, []
        best = min(keyed, key=lambda kt: (kt[0], kt[1].number))[1]
        return best, [best]

    def dominates(a, b) -> bool:
        return all(x <= y for x, y in zip(a, b)) and any(x < y for x, y in zip(a, b))
    front = [t for k, t in keyed if not any(dominates(k2, k) for k2, _ in keyed)]
    return None, sorted(front, key=lambda t: t.number)


def trials_frame(study):
    """The finished trials' rows (the sweep's columns and ``feasible``) as a DataFrame."""
    import pandas as pd
    rows = []
    for t in sorted(counted(study), key=lambda t: t.number):
        row = dict(t.user_attrs['row'])
        row['feasible'] = t.state.name == 'COMPLETE' and feasible(t)
        rows.append(row)
    columns: dict[str, None] = {}
    for r in rows:
        columns.update(dict.fromkeys(r))
    return pd.DataFrame({c: pd.Series([r.get(c) for r in rows], dtype=object) for c in columns}
                        if rows else {'point': [], 'status': [], 'feasible': []}).infer_objects()


def params_file(spec: TuneSpec, values: Mapping[str, Any], trial) -> str:
    """The ROS 2 parameter file of a trial: fixed overrides, its values and the duration, so
    that ``robot-2r-sim --scenario S --params-file F`` runs that trial's run again."""
    from robot_2r import config as cfg
    from robot_2r.sweep.spec import nest
    head = (f'# trial {trial_id(trial.number)} of study {spec.study!r}: '
            + ', '.join(f'{o.key} {v!r}' for o, v in zip(spec.objectives, trial.values)) + '\n'
            f'# robot-2r-sim --scenario {spec.scenario} --duration {spec.duration!r} --mode {spec.mode}'
            + ('' if spec.diagnostics else ' --no-diagnostics') + ' --params-file THIS_FILE\n')
    return head + cfg.to_params_yaml(nest({**spec.overrides(dict(values)), 'plant.duration': spec.duration}))


def _write_answers(out: Path, spec: TuneSpec, best, front) -> dict[str, str]:
    """best.yaml (one objective) or pareto/<trial>.yaml (several), stale ones removed;
    {trial id: file}."""
    import shutil
    (out / 'best.yaml').unlink(missing_ok=True)
    shutil.rmtree(out / 'pareto', ignore_errors=True)
    if best is not None:
        path = out / 'best.yaml'
        path.write_text(params_file(spec, best.user_attrs['values'], best))
        return {trial_id(best.number): str(path)}
    files = {}
    if front:
        (out / 'pareto').mkdir()
        for t in front:
            path = out / 'pareto' / f'{trial_id(t.number)}.yaml'
            path.write_text(params_file(spec, t.user_attrs['values'], t))
            files[trial_id(t.number)] = str(path)
    return files


def _spec(spec, trials: int | None) -> TuneSpec:
    if isinstance(spec, TuneSpec):
        if trials is None:
            return spec
        spec = spec.source
    if isinstance(spec, Mapping):
        return parse_spec(dict(spec), trials=trials)
    return load_spec(spec, trials=trials)


def _prepare_out(spec: TuneSpec, out, storage: str | None) -> tuple[Path, str]:
    out = Path(out) if out is not None else Path('tunes') / f'{Path(spec.scenario).stem}-{time.strftime("%Y%m%d-%H%M%S")}'
    if out.exists() and not out.is_dir():
        raise Robot2RError(f'--out: {out} exists and is not a folder')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise Robot2RError(f'--out: cannot create {str(out)!r}: {err.strerror}') from err
    if not os.access(out, os.W_OK):
        raise Robot2RError(f'--out: {out} is not writable')
    return out, storage or f'sqlite:///{(out / "study.db").resolve()}'


def tune(spec: TuneSpec | Mapping | str | os.PathLike, *, out: str | os.PathLike | None = None,
         trials: int | None = None, workers: int | None = None, scheduler: str | None = None, client=None,
         storage: str | None = None, resume: bool = False, quiet: bool = True,
         stop_event: threading.Event | None = None, plots: bool = True, oversubscribe: bool = False) -> TuneResult:
    """Run a study: trials of a spec's search on Dask until it has ``trials`` finished ones.

    Args:
        spec: a spec file, a mapping (as the file holds it) or a parsed :class:`TuneSpec`.
        out: the study's folder (default ``tunes/<scenario>-<time>``).
        trials: the count of finished trials (default: the spec's ``trials``).
        workers: worker processes of the embedded LocalCluster (default: one per core).
        scheduler: a Dask scheduler's address (``tcp://HOST:8786``) to run on instead.
        client: a ``distributed.Client`` of the caller's to run on (not closed here).
        storage: an SQLAlchemy URL for the study (default ``sqlite:///DIR/study.db``).
        resume: go on with the study in the storage (the same spec; trials may differ).
        quiet: False prints the dashboard's address and a progress line on stderr.
        stop_event: set it (from a signal handler, say) to stop the study.
        plots: write ``out/plots/`` at the end.
        oversubscribe: allow more ``workers`` than the machine has cores (as :func:`robot_2r.sweep`).

    Raises:
        Robot2RError: a bad spec, argument, storage or scheduler, before any trial.
    """
    import pandas  # noqa: F401 - the trials' table: imported now, not in the seconds after a stop
    import yaml
    spec = _spec(spec, trials)
    address = check_engine_args(workers, scheduler, client, oversubscribe)
    created = out is not None and not Path(out).exists()
    out, url = _prepare_out(spec, out, storage)
    try:
        study = open_study(spec, url, resume=resume)
    except Robot2RError:
        if created:   # made just now for this study: nothing of it is left behind
            import shutil
            shutil.rmtree(out, ignore_errors=True)
        raise
    (out / 'spec.yaml').write_text(yaml.safe_dump(spec.source, sort_keys=False))
    progress = _Progress(spec, not quiet)
    for t in sorted(counted(study), key=lambda t: t.number):
        progress.add(t)
    stopped = getattr(stop_event, 'name', None) or 'a stop request' if stop_event is not None and stop_event.is_set() \
        else None
    if len(counted(study)) < spec.trials and not (stop_event is not None and stop_event.is_set()):
        if address is None and client is None:
            start_forkserver()   # the workers' imports, on another core (robot_2r.sweep.cluster)
        engine = Engine(workers=workers, scheduler=scheduler, client=client, oversubscribe=oversubscribe,
                        at_most=spec.trials - len(counted(study)))
        try:
            if not quiet and engine.dashboard:
                print(f'robot-2r-tune: {spec.trials - progress.done} trials to run; Dask dashboard '
                      f'{engine.dashboard}', file=sys.stderr, flush=True)
            if stop_event is not None and stop_event.is_set():   # stopped while the cluster started
                stopped = getattr(stop_event, 'name', None) or 'a stop request'
            else:
                stopped = _run(study, spec, PointRunner(engine, kind='tune'), progress, stop_event)
        finally:
            progress.end()
            engine.close()
    best, front = best_trials(study, spec)
    files = _write_answers(out, spec, best, front)
    frame = trials_frame(study)
    if plots and len(frame) and stopped is None:   # a stopped study draws once resumed to its end
        from robot_2r.tune import plots as plotting
        plotting.write_plots(out / 'plots', study, spec)
    return TuneResult(study=study, best=best, front=front, trials=frame, out=out, stopped=stopped, spec=spec,
                      files=files)
