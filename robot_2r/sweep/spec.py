"""Sweep specs: a YAML file (or mapping) naming a scenario, a duration and the parameters
to vary, expanded into points and validated, every point, before any run (pure: no Dask,
no ROS).

    scenario: contact_wall          # a scenario name or file, as robot-2r-sim takes
    duration: 2.0                   # s of simulated time per run
    mode: in-process                # or processes
    fixed:                          # the same overrides in every point (optional)
      contact_emulator.damping: 40.0
    grid:                           # every combination of these
      impedance_controller.stiffness: [[300.0, 0.0, 0.0, 300.0], [900.0, 0.0, 0.0, 900.0]]
      contact_emulator.stiffness: [1000.0, 10000.0]
    zip:                            # lists of one length, taken together
      trajectory_generator.ax: [0.2, 0.3]
      trajectory_generator.ay: [0.1, 0.15]
    samples:                        # count points drawn with numpy's default_rng(seed)
      count: 50
      seed: 1
      uniform:                                                   # low, high, or a word of
        contact_emulator.friction: [0.0, 0.6]                    # robot_2r.sweep.space
        impedance_controller.stiffness: {diagonal: [100.0, 3000.0], log: true}
      choice: {contact_emulator.shape: [half_plane, box]}        # one of the values

Each key is a parameter as the validation errors name it: ``node.param``, or ``/**.m1`` for
the shared arm parameters. The points are the product of the grid's combinations, the zip's
rows and the samples (each section optional, at least one given; a key in one section
only); point ids are ``p0000``, ``p0001``, ... in that order (the grid's last key varying
fastest, as in :func:`itertools.product`), so a spec always expands to the same points.

A point runs what ``robot-2r-sim --scenario S --duration T --params-file P`` runs, ``P``
holding the fixed overrides and the point's values (:func:`params_yaml`).

    >>> spec = parse_spec({'scenario': 'free', 'duration': 0.5,
    ...                    'grid': {'trajectory_generator.ax': [0.2, 0.3]}})
    >>> [(p.id, p.values) for p in spec.points]
    [('p0000', {'trajectory_generator.ax': 0.2}), ('p0001', {'trajectory_generator.ax': 0.3})]
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError
from robot_2r.sweep import space

__all__ = ['MODES', 'Point', 'SweepSpec', 'check_overrides', 'load_spec', 'nest', 'params_yaml', 'parse_key',
           'parse_spec', 'read_spec', 'run_settings']

MODES = ('in-process', 'processes')
TOP_KEYS = ('scenario', 'duration', 'mode', 'diagnostics', 'fixed', 'grid', 'zip', 'samples')
SAMPLE_KEYS = ('count', 'seed', 'uniform', 'choice')
MAX_POINTS = 1_000_000


@dataclass(frozen=True)
class Point:
    """One run of a sweep: its id and the swept parameters' values ({key: value})."""

    id: str
    values: dict[str, Any]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: what each run shares, and its points.

    Attributes:
        scenario: the scenario name or file, as ``robot-2r-sim --scenario`` takes it.
        duration: s of simulated time per run.
        mode: ``'in-process'`` or ``'processes'``.
        diagnostics: False runs each point with ``--no-diagnostics``.
        fixed: overrides every point shares ({key: value}).
        parameters: the swept keys, in column order (grid, zip, then samples).
        points: every point, in id order.
        source: the spec as given (a plain mapping), written to ``DIR/spec.yaml``.
    """

    scenario: str
    duration: float
    mode: str
    diagnostics: bool
    fixed: dict[str, Any]
    parameters: tuple[str, ...]
    points: tuple[Point, ...]
    source: dict = field(repr=False)
    grid_keys: tuple[str, ...] = ()   # the swept keys of the grid section (heatmaps)

    def overrides(self, point: Point) -> cfg.Config:
        """The point's parameter overrides as {node: {param: value}} (fixed ones included)."""
        return nest({**self.fixed, **point.values})


def nest(values: dict[str, Any]) -> cfg.Config:
    """Overrides keyed as a spec names them ({``node.param``: value}) as {node: {param: value}}.

    >>> nest({'impedance_controller.stiffness': [1.0, 0.0, 0.0, 1.0], '/**.m1': 2.0})
    {'impedance_controller': {'stiffness': [1.0, 0.0, 0.0, 1.0]}, '/**': {'m1': 2.0}}
    """
    out: cfg.Config = {}
    for key, value in values.items():
        node, name = parse_key(key)
        out.setdefault(node, {})[name] = value
    return out


def parse_key(key: Any) -> tuple[str, str]:
    """(section, parameter) of a key ``node.param`` or ``/**.param``; Robot2RError naming
    the key when it is not one of the schema's parameters."""
    if not isinstance(key, str) or '.' not in key:
        raise Robot2RError(f'{key}: a parameter key is node.param (or /**.param for the arm), got {key!r}')
    node, name = key.split('.', 1)
    if node not in cfg.SCHEMA:
        raise Robot2RError(f'{key}: unknown node {node!r} (known: {", ".join(cfg.SCHEMA)})')
    names = {s.name for s in cfg.SCHEMA[node]}
    if name not in names:
        shared = {s.name for s in cfg.SHARED_SPECS}
        hint = f' (it belongs under /**: /**.{name})' if name in shared and node != cfg.SHARED else ''
        raise Robot2RError(f'{key}: unknown parameter{hint}')
    return node, name


def _spec_of(key: str) -> cfg.ParamSpec:
    node, name = parse_key(key)
    return next(s for s in cfg.SCHEMA[node] if s.name == name)


def _mapping(where: str, value: Any) -> dict:
    if not isinstance(value, dict) or not value:
        raise Robot2RError(f'{where}: expected a mapping of parameter keys, got {value!r}')
    return value


def _values(where: str, key: str, values: Any) -> list:
    """A key's list of values in a grid or zip (each a value of the parameter)."""
    parse_key(key)
    if not isinstance(values, list) or not values:
        raise Robot2RError(f'{where}.{key}: expected a non-empty list of values, got {values!r}')
    return values


def _grid(section: Any) -> tuple[list[str], list[tuple]]:
    grid = _mapping('grid', section)
    keys = list(grid)
    columns = [_values('grid', k, grid[k]) for k in keys]
    return keys, list(itertools.product(*columns))


def _zip(section: Any) -> tuple[list[str], list[tuple]]:
    table = _mapping('zip', section)
    keys = list(table)
    columns = [_values('zip', k, table[k]) for k in keys]
    lengths = {len(c) for c in columns}
    if len(lengths) > 1:
        sizes = ', '.join(f'{k}: {len(c)}' for k, c in zip(keys, columns))
        raise Robot2RError(f'zip: every list must have one length, got {sizes}')
    return keys, list(zip(*columns))


def _number(where: str, value: Any, *, whole: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise Robot2RError(f'{where}: expected a {"whole " if whole else ""}number, got {value!r}')
    if whole and isinstance(value, float) and not value.is_integer():
        raise Robot2RError(f'{where}: expected a whole number, got {value!r}')
    return value


def _samples(section: Any) -> tuple[list[str], list[tuple]]:
    import numpy as np
    if not isinstance(section, dict):
        raise Robot2RError(f'samples: expected a mapping with count, seed, uniform and/or choice, got {section!r}')
    for key in section:
        if key not in SAMPLE_KEYS:
            raise Robot2RError(f'samples.{key}: unknown key (known: {", ".join(SAMPLE_KEYS)})')
    count = int(_number('samples.count', section.get('count'), whole=True))
    if not 1 <= count <= MAX_POINTS:
        raise Robot2RError(f'samples.count: must be 1..{MAX_POINTS}, got {count}')
    if 'seed' not in section:
        raise Robot2RError('samples.seed: missing (a whole number, so that the points are the same every time)')
    seed = int(_number('samples.seed', section['seed'], whole=True))
    if seed < 0:
        raise Robot2RError(f'samples.seed: must be >= 0, got {seed}')
    uniform = section.get('uniform') or {}
    choice = section.get('choice') or {}
    if not uniform and not choice:
        raise Robot2RError('samples: give uniform: {key: [low, high]} and/or choice: {key: [values]}')
    ranges = _mapping('samples.uniform', uniform) if uniform else {}
    options = _mapping('samples.choice', choice) if choice else {}
    keys = list(ranges) + list(options)
    rng = np.random.default_rng(seed)
    columns = []
    for key, bounds in ranges.items():
        where = f'samples.uniform.{key}'
        if isinstance(bounds, dict):   # a word of robot_2r.sweep.space: diagonal, scale, elements, ...
            term = space.parse_term('samples.uniform', key, bounds)
            if term.word == 'choice':
                raise Robot2RError(f'{where}: a choice goes under samples.choice')
            columns.append(space.sample(term, rng, count))
            continue
        spec = _spec_of(key)
        if spec.type != 'double':
            raise Robot2RError(f'{where}: uniform needs a number parameter ({spec.type}); use choice for '
                               f'the others, or {{diagonal: [low, high]}} (or isotropic, scale, elements) for a matrix')
        low, high = space.bounds(where, bounds)
        columns.append([float(v) for v in rng.uniform(low, high, count)])
    for key, values in options.items():
        values = _values('samples.choice', key, values)
        columns.append([values[int(i)] for i in rng.integers(0, len(values), count)])
    return keys, list(zip(*columns))


def _sections(source: dict) -> tuple[list[str], list[tuple], tuple[str, ...]]:
    """The swept keys and the value rows of the product of grid, zip and samples."""
    parts = []
    grid_keys: tuple[str, ...] = ()
    if 'grid' in source:
        parts.append(_grid(source['grid']))
        grid_keys = tuple(parts[-1][0])
    if 'zip' in source:
        parts.append(_zip(source['zip']))
    if 'samples' in source:
        parts.append(_samples(source['samples']))
    if not parts:
        raise Robot2RError('spec: nothing to sweep: give grid, zip and/or samples')
    keys: list[str] = []
    for section_keys, _ in parts:
        for key in section_keys:
            if key in keys:
                raise Robot2RError(f'{key}: swept in two sections; give each key once')
            keys.append(key)
    total = math.prod(len(rows) for _, rows in parts)
    if total > MAX_POINTS:
        raise Robot2RError(f'spec: {total} points is more than {MAX_POINTS}')
    rows = [sum(combo, ()) for combo in itertools.product(*(rows for _, rows in parts))]
    return keys, rows, grid_keys


def run_settings(source: dict) -> tuple[str, float, str, bool]:
    """The run settings a sweep spec and a study spec share, checked: ``scenario`` (a name
    or file; the error names the spec's key), ``duration`` (s, > 0), ``mode`` and
    ``diagnostics``; Robot2RError naming the key."""
    scenario = source.get('scenario')
    if not isinstance(scenario, str) or not scenario:
        raise Robot2RError(f'scenario: expected a scenario name or file, got {scenario!r}')
    try:
        cfg.scenario_path(scenario)
    except Robot2RError as err:   # worded for robot-2r-sim's --scenario: here it is the spec's key
        raise Robot2RError('scenario: ' + str(err).removeprefix('--scenario: ')) from None
    duration = source.get('duration')
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not math.isfinite(duration) \
            or duration <= 0:
        raise Robot2RError(f'duration: must be a positive number of seconds, got {duration!r}')
    mode = source.get('mode', 'in-process')
    if mode not in MODES:
        raise Robot2RError(f'mode: must be one of {", ".join(MODES)}, got {mode!r}')
    diagnostics = source.get('diagnostics', True)
    if not isinstance(diagnostics, bool):
        raise Robot2RError(f'diagnostics: expected true or false, got {diagnostics!r}')
    return scenario, float(duration), mode, diagnostics


def parse_spec(source: Any, *, label: str = 'spec') -> SweepSpec:
    """Expand and validate a sweep spec (a mapping, as read from YAML): every key, every
    value, and every point's whole configuration as robot-2r-sim would check it.

    Raises:
        Robot2RError: one line naming the key (and the point, for a point's value).
    """
    _top(source, label)
    for key in source:
        if key not in TOP_KEYS:
            raise Robot2RError(f'{key}: unknown spec key (known: {", ".join(TOP_KEYS)})')
    scenario, duration, mode, diagnostics = run_settings(source)
    fixed = dict(_mapping('fixed', source['fixed'])) if 'fixed' in source else {}
    for key in fixed:
        parse_key(key)
    keys, rows, grid_keys = _sections(source)
    for key in keys:
        if key in fixed:
            raise Robot2RError(f'{key}: both fixed and swept; give it once')
    width = max(4, len(str(len(rows) - 1)))
    points = tuple(Point(f'p{i:0{width}d}', dict(zip(keys, row))) for i, row in enumerate(rows))
    spec = SweepSpec(scenario=scenario, duration=duration, mode=mode, diagnostics=diagnostics,
                     fixed=fixed, parameters=tuple(keys), points=points, source=dict(source),
                     grid_keys=grid_keys)
    _check_points(spec)
    return spec


def _top(source: Any, label: str) -> None:
    """Robot2RError unless the document is a mapping (an empty one, or one of another kind)."""
    if source is None:
        raise Robot2RError(f'{label} is empty: a spec names a scenario, a duration and grid, zip or samples')
    if not isinstance(source, dict):
        raise Robot2RError(f'{label}: expected a mapping (scenario, duration, grid, ...), got {_kind(source)}')


def _kind(value: Any) -> str:
    """What a YAML document holds, in words: a list, the text 'abc', the number 3."""
    if isinstance(value, list):
        return 'a list'
    if isinstance(value, str):
        return f'the text {value!r}'
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return f'the number {value!r}'
    return repr(value)


def _check_points(spec: SweepSpec) -> None:
    """Every point's configuration validated as robot-2r-sim does (config.load), each
    distinct one once; a bad one names the point and its values."""
    seen = set()
    for point in spec.points:
        overrides = spec.overrides(point)
        frozen = repr(sorted((n, sorted(v.items())) for n, v in overrides.items()))
        if frozen in seen:
            continue
        seen.add(frozen)
        values = ', '.join(f'{k}={v!r}' for k, v in point.values.items())
        check_overrides(spec.scenario, spec.duration, overrides, where=f'point {point.id}: {values}')


def check_overrides(scenario: str, duration: float, overrides: cfg.Config, *, where: str) -> cfg.Config:
    """The whole configuration of a run of ``scenario`` for ``duration`` s with ``overrides``
    ({node: {param: value}}), validated as robot-2r-sim validates it (config.load); a bad
    one raises Robot2RError with its reason and ``(where)``."""
    layer = cfg.merge(overrides, {'plant': {'duration': duration}})
    try:
        return cfg.load(scenario=scenario, overrides=layer)
    except Robot2RError as err:
        raise Robot2RError(f'{err} ({where})') from None


def params_yaml(spec: SweepSpec, point: Point) -> str:
    """The point's overrides as the ROS 2 parameter file robot-2r-sim takes (--params-file)."""
    return cfg.to_params_yaml(spec.overrides(point))


def read_spec(path: str | Path) -> Any:
    """The YAML document of a spec file (a sweep's or a study's), as read; Robot2RError,
    ``'<path>: <reason>'``, when it cannot be read or is not valid YAML."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise Robot2RError(f'{path}: cannot read the spec: {err.strerror}') from err
    try:
        return yaml.load(text, Loader=cfg._Loader)
    except yaml.YAMLError as err:
        raise Robot2RError(f'{path}: not valid YAML: {cfg._yaml_problem(err)}') from err


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file (:func:`parse_spec`); errors name the file."""
    source = read_spec(path)
    _top(source, str(path))
    try:
        return parse_spec(source)
    except Robot2RError as err:   # the path once, then what is wrong
        raise Robot2RError(f'{path}: {err}') from None
