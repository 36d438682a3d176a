"""Study specs: the search space, the objectives and the constraints of a tuning study,
validated whole before any trial, as a sweep's spec is (pure: no Optuna, no Dask, no ROS).

    scenario: contact_wall                # a scenario name or file, as robot-2r-sim takes
    duration: 3.0                         # s of simulated time per trial
    mode: in-process                      # or processes
    fixed:                                # the same overrides in every trial (optional)
      contact_emulator.stiffness: 5000.0
    search:                               # the words of robot_2r.sweep.space
      impedance_controller.stiffness: {diagonal: [100.0, 3000.0], log: true}
      impedance_controller.damping: {diagonal: [5.0, 200.0]}
      contact_emulator.friction: {range: [0.0, 0.6]}
      trajectory_generator.shape: [circle, figure8]     # a list: one of the values
    objectives:                           # metrics.json keys, as the sweep's columns name them
      - minimize: tracking.rms_m
      - maximize: tracking.time_within_threshold_s
    constraints:                          # a trial that breaks one is infeasible, never best
      contact.peak_force_N: {max: 30.0}
      torques.peak_command_Nm: {max: 40.0}   # a list: every element
    trials: 200                           # finished trials the study ends with
    sampler: auto                         # tpe, nsga2, cmaes, random; auto: tpe for one
                                          # objective, nsga2 for several
    seed: 1                               # the sampler's seed (optional; none: unseeded)
    study: contact-gains                  # the study's name in its storage (optional)

A metric key names a number of the run's metrics.json entry flattened with dots (the
sweep's columns: :func:`robot_2r.sweep.table.flatten`); a list metric (two joints) is named
whole for a constraint (every element must meet it) or by element, ``KEY[i]``, for an
objective. The known keys are those :func:`robot_2r.analysis.metrics.compute` gives for a
run of the spec's scenario (:func:`metric_keys`), so a key that no run would have is refused
before the first trial. A searched parameter must be a live one (a gain: settable during
a run, docs/design.md section 5); the arm, ``dt`` and the run's structure go under ``fixed``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError
from robot_2r.sweep import space
from robot_2r.sweep.spec import check_overrides, nest, read_spec, run_settings

__all__ = ['DIRECTIONS', 'SAMPLERS', 'Constraint', 'Objective', 'TuneSpec', 'load_spec', 'metric_keys',
           'metric_value', 'parse_spec']

TOP_KEYS = ('scenario', 'duration', 'mode', 'diagnostics', 'fixed', 'search', 'objectives', 'constraints',
            'trials', 'sampler', 'seed', 'study')
SAMPLERS = ('auto', 'tpe', 'nsga2', 'cmaes', 'random')
DIRECTIONS = ('minimize', 'maximize')
MAX_TRIALS = 1_000_000
DEFAULT_STUDY = 'robot_2r'
_INDEXED = re.compile(r'^(?P<key>.+)\[(?P<index>\d+)\]$')


@dataclass(frozen=True)
class Objective:
    """One objective: the metric key (``KEY`` or ``KEY[i]``) and ``minimize``/``maximize``."""

    key: str
    direction: str


@dataclass(frozen=True)
class Constraint:
    """One limit on a metric: ``low`` <= value <= ``high`` (None: no bound that side)."""

    key: str
    low: float | None
    high: float | None

    def violations(self, value: Any) -> dict[str, float]:
        """Optuna's constraint values of ``value`` (a number or list), named ``KEY <= X`` or
        ``KEY >= X``: <= 0 where it is met, the amount it misses by otherwise (the largest
        over a list's elements)."""
        values = value if isinstance(value, list) else [value]
        out = {}
        if self.high is not None:
            out[f'{self.key} <= {self.high!r}'] = max(float(v) - self.high for v in values)
        if self.low is not None:
            out[f'{self.key} >= {self.low!r}'] = max(self.low - float(v) for v in values)
        return out


@dataclass(frozen=True)
class TuneSpec:
    """A validated study spec (see the module docstring)."""

    scenario: str
    duration: float
    mode: str
    diagnostics: bool
    fixed: dict[str, Any]
    terms: tuple[space.Term, ...]
    objectives: tuple[Objective, ...]
    constraints: tuple[Constraint, ...]
    trials: int
    sampler: str
    seed: int | None
    study: str
    source: dict = field(repr=False)

    @property
    def parameters(self) -> tuple[str, ...]:
        """The searched keys, in the spec's order (the trials' parameter columns)."""
        return tuple(t.key for t in self.terms)

    @property
    def sampler_name(self) -> str:
        """The sampler used: ``auto`` resolved (tpe for one objective, nsga2 for several)."""
        if self.sampler != 'auto':
            return self.sampler
        return 'tpe' if len(self.objectives) == 1 else 'nsga2'

    def values(self, numbers: dict[str, Any]) -> dict[str, Any]:
        """The searched parameters' values ({key: value}) from a trial's numbers
        ({dimension name: number}, Optuna's params)."""
        return {t.key: t.value(numbers) for t in self.terms}

    def overrides(self, values: dict[str, Any]) -> dict[str, Any]:
        """A trial's overrides keyed as a spec names them: fixed ones, then its values."""
        return {**self.fixed, **values}


def metric_keys(scenario: str) -> dict[str, bool]:
    """The metric keys a run of ``scenario`` has ({key: whether its value is a list}): those
    of :func:`robot_2r.analysis.metrics.compute` on a still arm of a few steps with the
    scenario's configuration, so they follow the metrics module as it is."""
    import numpy as np

    from robot_2r.analysis import metrics
    from robot_2r.analysis.bag import Run
    from robot_2r.sweep.table import flatten
    config = cfg.load(scenario=scenario)
    n, contact = 20, bool(config['plant']['use_contact'])

    def zeros(width: int):
        return np.zeros((n, width))
    run = Run(path=Path('probe'), stamp_ns=np.arange(n, dtype=np.int64) * 1_000_000, t=np.arange(n) * 1e-3,
              q=zeros(2), qd=zeros(2), effort_applied=zeros(2), p_target=zeros(2), v_target=zeros(2),
              tau_command=zeros(2), force=zeros(2), terms=zeros(6), contact_force=zeros(2) if contact else None,
              contact_state=zeros(3) if contact else None, external_effort=zeros(2) if contact else None,
              config=config, config_source='bag')
    entry = flatten(metrics.json_safe(metrics.compute(run)))
    return {k: isinstance(v, list) for k, v in entry.items()
            if not isinstance(v, (str, bool)) and k not in ('parameter_changes', 'recomputed', 'topics')
            and not k.startswith('topics.')}


def metric_value(row: dict[str, Any], key: str) -> Any:
    """The value of metric ``key`` (``KEY`` or ``KEY[i]``) in a trial's row; None if absent."""
    match = _INDEXED.match(key)
    if match is None:
        return row.get(key)
    value = row.get(match['key'])
    index = int(match['index'])
    return value[index] if isinstance(value, list) and index < len(value) else None


def _check_metric(where: str, key: Any, known: dict[str, bool], scenario: str, *, whole_list: bool) -> str:
    if not isinstance(key, str) or not key:
        raise Robot2RError(f'{where}: expected a metric key such as tracking.rms_m, got {key!r}')
    match = _INDEXED.match(key)
    base = match['key'] if match else key
    if base not in known:
        near = [k for k in known if k.split('.')[-1] == base.split('.')[-1] or k.startswith(base)]
        hint = f' (did you mean {", ".join(near[:3])}?)' if near else ' (robot-2r-analyze\'s metrics.json keys, dotted)'
        raise Robot2RError(f'{where}: {key} names no metric of a {Path(scenario).stem} run{hint}')
    if match and not known[base]:
        raise Robot2RError(f'{where}: {base} is a number, not a list; name it without [{match["index"]}]')
    if known[base] and not match and not whole_list:
        raise Robot2RError(f'{where}: {key} is a list (one value a joint); name one element, {key}[0] or {key}[1]')
    return key



def _objectives(source: Any, known: dict[str, bool], scenario: str) -> tuple[Objective, ...]:
    if not isinstance(source, list) or not source:
        raise Robot2RError('objectives: expected a list such as [{minimize: tracking.rms_m}], got '
                           f'{source!r}')
    out = []
    for i, item in enumerate(source):
        where = f'objectives[{i}]'
        if not isinstance(item, dict) or len(item) != 1 or next(iter(item)) not in DIRECTIONS:
            raise Robot2RError(f'{where}: expected {{minimize: KEY}} or {{maximize: KEY}}, got {item!r}')
        direction, key = next(iter(item.items()))
        key = _check_metric(where, key, known, scenario, whole_list=False)
        if any(o.key == key for o in out):
            raise Robot2RError(f'{where}: {key} is an objective twice')
        out.append(Objective(key, direction))
    return tuple(out)


def _constraints(source: Any, known: dict[str, bool], scenario: str) -> tuple[Constraint, ...]:
    if source is None:
        return ()
    if not isinstance(source, dict):
        raise Robot2RError(f'constraints: expected a mapping {{KEY: {{max: X}}}}, got {source!r}')
    out = []
    for key, bounds in source.items():
        where = f'constraints.{key}'
        _check_metric(where, key, known, scenario, whole_list=True)
        if not isinstance(bounds, dict) or not bounds or set(bounds) - {'min', 'max'}:
            raise Robot2RError(f'{where}: expected {{max: X}}, {{min: X}} or both, got {bounds!r}')
        low, high = (None if bounds.get(b) is None else space._number(f'{where}.{b}', bounds[b])
                     for b in ('min', 'max'))
        if low is not None and high is not None and low > high:
            raise Robot2RError(f'{where}: min must be <= max, got {low!r} > {high!r}')
        out.append(Constraint(key, low, high))
    return tuple(out)


def _terms(source: Any, fixed: dict[str, Any]) -> tuple[space.Term, ...]:
    if not isinstance(source, dict) or not source:
        raise Robot2RError(f'search: expected a mapping of parameter keys to ranges, got {source!r}')
    terms = []
    for key, value in source.items():
        where = f'search.{key}'
        try:
            spec = space.param_spec(key)
        except Robot2RError as err:
            raise Robot2RError(f'search.{err}') from None
        if not spec.live:
            raise Robot2RError(f'{where}: {key} is read-only (fixed when the run starts, not a gain to '
                               'tune); put it under fixed, or sweep it with robot-2r-sweep')
        if key in fixed:
            raise Robot2RError(f'{where}: both fixed and searched; give it once')
        terms.append(space.parse_term('search', key, {'choice': value} if isinstance(value, list) else value))
    return tuple(terms)


def _check_ranges(scenario: str, duration: float, fixed: dict, terms: tuple[space.Term, ...]) -> None:
    """Every term's extremes through the parameter's own checks (config.load), the others
    at their first extreme: a range the parameter refuses is named before any trial."""
    first = {t.key: space.corners(t)[0] for t in terms}
    for term in terms:
        for value in space.corners(term):
            values = {**first, term.key: value}
            check_overrides(scenario, duration, nest({**fixed, **values}), where=f'search.{term.key} = {value!r}')


def _whole(where: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise Robot2RError(f'{where}: must be a whole number >= {low}, got {value!r}')
    return value


def parse_spec(source: Any, *, label: str = 'spec', trials: int | None = None) -> TuneSpec:
    """Validate a study spec (a mapping, as read from YAML); ``trials`` overrides its count.

    Raises:
        Robot2RError: one line naming the key.
    """
    if not isinstance(source, dict):
        what = 'an empty file' if source is None else type(source).__name__
        raise Robot2RError(f'{label}: expected a mapping (scenario, duration, search, objectives, ...), got {what}')
    for key in source:
        if key not in TOP_KEYS:
            raise Robot2RError(f'{key}: unknown spec key (known: {", ".join(TOP_KEYS)})')
    scenario, duration, mode, diagnostics = run_settings(source)
    fixed = source.get('fixed') or {}
    if not isinstance(fixed, dict):
        raise Robot2RError(f'fixed: expected a mapping of parameter keys, got {fixed!r}')
    for key in list(fixed) + list(source.get('search') or {}):
        if key == 'plant.duration':
            raise Robot2RError(f'{key}: the spec\'s duration sets it')
    terms = _terms(source.get('search'), fixed)
    known = metric_keys(scenario)
    objectives = _objectives(source.get('objectives'), known, scenario)
    constraints = _constraints(source.get('constraints'), known, scenario)
    count = _whole('--trials' if trials is not None else 'trials',
                   trials if trials is not None else source.get('trials'), 1)
    if count > MAX_TRIALS:
        raise Robot2RError(f'trials: at most {MAX_TRIALS}, got {count}')
    sampler = source.get('sampler', 'auto')
    if sampler not in SAMPLERS:
        raise Robot2RError(f'sampler: must be one of {", ".join(SAMPLERS)}, got {sampler!r}')
    if sampler == 'cmaes' and (len(objectives) > 1 or constraints):
        raise Robot2RError('sampler: cmaes takes one objective and no constraints; use tpe or nsga2')
    seed = source.get('seed')
    seed = None if seed is None else _whole('seed', seed, 0)
    name = source.get('study', DEFAULT_STUDY)
    if not isinstance(name, str) or not name.strip():
        raise Robot2RError(f'study: expected a name, got {name!r}')
    check_overrides(scenario, float(duration), nest(dict(fixed)), where='fixed')
    _check_ranges(scenario, float(duration), fixed, terms)
    return TuneSpec(scenario=scenario, duration=float(duration), mode=mode, diagnostics=diagnostics,
                    fixed=dict(fixed), terms=terms, objectives=objectives, constraints=constraints, trials=count,
                    sampler=sampler, seed=seed, study=name, source=dict(source))


def load_spec(path: str | Path, *, trials: int | None = None) -> TuneSpec:
    """Read and validate a study spec file (:func:`parse_spec`); errors name the file once."""
    source = read_spec(path)
    try:
        return parse_spec(source, label='the spec', trials=trials)
    except Robot2RError as err:
        raise Robot2RError(f'{path}: {err}') from None
