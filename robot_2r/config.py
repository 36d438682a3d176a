"""Parameter schema, scenario files and validation (pure Python, no ROS import).

Every parameter of every node is declared here once, with its type, range, default and
description; the nodes declare their ROS parameters from this table and ``robot-2r-sim``
validates a run's whole configuration against it before any node starts. Configuration
files use the ROS 2 parameter-file layout (``node_name: ros__parameters: ...``); the
section ``/**`` reaches every node and holds the arm's physical parameters.

Resolution order, later wins: schema defaults, ``config/robot_2r.yaml`` (Table 3.1), the
scenario file, each ``--params-file``.
"""
from __future__ import annotations

import copy
import json
import math
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from robot_2r.arguments import readable_file
from robot_2r.errors import Robot2RError

SHARED = '/**'
NODES = ('plant', 'trajectory_generator', 'impedance_controller', 'contact_emulator',
         'arm_display', 'bag_recorder')


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ROS type name, default, inclusive range (numbers), description."""

    name: str
    type: str                      # 'double' | 'integer' | 'bool' | 'string' | 'double_array' | 'string_array'
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    length: int | None = None      # arrays of a fixed length
    choices: tuple[str, ...] | None = None
    positive: bool = False         # strictly > low (low is then 0)
    live: bool = False             # settable during a run (applied at a step); else read-only


def _d(name, default, description, low=None, high=None, positive=False, live=False):
    return ParamSpec(name, 'double', float(default), description, low, high, positive=positive, live=live)


INF = math.inf
ARM = (
    _d('m1', 2.0, 'kg, point mass at the middle of link 1', 0.0, INF, positive=True),
    _d('m2', 2.0, 'kg, point mass at the middle of link 2', 0.0, INF, positive=True),
    _d('l1', 0.4, 'm, length of link 1 (A to B)', 0.0, INF, positive=True),
    _d('l2', 0.4, 'm, length of link 2 (B to C)', 0.0, INF, positive=True),
    _d('g', 9.80665, 'm/s^2, gravity along -y of the base frame', 0.0, INF),
    _d('I1', 0.0, 'kg m^2, rotational inertia of link 1 about its centre', 0.0, INF),
    _d('I2', 0.0, 'kg m^2, rotational inertia of link 2 about its centre', 0.0, INF),
)
SHARED_SPECS = (ParamSpec('use_sim_time', 'bool', True, 'follow /clock (always true in the suite)'),) + ARM + (
    _d('dt', 0.001, 's, the lockstep step: integration, control and contact sampling (a whole number of ns)', 0.0, 1.0, positive=True),
    ParamSpec('wait_for_readers', 'bool', False,
              'lockstep: every 500 steps each writer of the run waits until every matched reader has '
              'acknowledged all it wrote, so the run paces to its slowest reader and none loses a sample '
              '(a stopped one fails the run after plant.stall_timeout)'),)

SCHEMA: dict[str, tuple[ParamSpec, ...]] = {
    SHARED: SHARED_SPECS,
    'plant': (
        ParamSpec('substeps', 'integer', 1, 'RK4 sub-steps per step', 1, 1000),
        _d('duration', 10.0, 's of simulated time to run; 0 runs until stopped', 0.0, 1e7),
        ParamSpec('initial_position', 'double_array', [0.0, 0.0], 'rad, initial q', length=2),
        ParamSpec('initial_velocity', 'double_array', [0.0, 0.0], 'rad/s, initial qd', length=2),
        ParamSpec('friction', 'double_array', [0.0] * 4,
                  'N m s/rad, viscous friction b, 2x2 row-major; joints suffer -b qd', length=4, live=True),
        ParamSpec('torque_limit', 'double_array', [1000.0, 1000.0],
                  'N m, actuator limit per joint; commands beyond it are saturated', length=2, live=True),
        ParamSpec('use_contact', 'bool', False, 'wait for /contact/wrench every step and apply it'),
        ParamSpec('publish_diagnostics', 'bool', True,
                  'with contact: publish J^T F applied over each step on /plant/external_effort'),
        _d('real_time_factor', 0.0, '0: lockstep; > 0: free-running paced by the wall clock at this factor', 0.0, 1000.0),
        _d('watchdog_timeout', 0.05, 's of wall time without a fresh command before the watchdog trips (free-running)', 0.0, 60.0, positive=True, live=True),
        _d('watchdog_damping', 2.0, 'N m s/rad, joint damping of the watchdog safe mode (gravity held, joints braked)', 0.0, INF,
           live=True),
        ParamSpec('expect_nodes', 'string_array', [],
                  'nodes of the suite whose readiness reports the first step also waits for '
                  '(robot-2r-sim names those it runs); empty: the ROS graph alone decides'),
        _d('start_timeout', 30.0, 's of wall time to wait for the graph to be ready before giving up', 0.0, 3600.0, positive=True),
        ParamSpec('summary_path', 'string', '', 'file the plant writes its run summary to (JSON) when it stops; empty: none'),
        _d('stall_timeout', 10.0, 's of wall time to wait for an answer in lockstep before giving up; 0 waits forever', 0.0, 1e6),
    ),
    'trajectory_generator': (
        _d('ax', 0.3, 'm, amplitude of the target ellipse along x (eq. 3.12)', live=True),
        _d('ay', 0.1, 'm, amplitude along y', live=True),
        _d('f', math.pi, 'rad/s, angular frequency', live=True),
        _d('bx', 0.0, 'm, centre x', live=True),
        _d('by', 0.5, 'm, centre y', live=True),
    ),
    'impedance_controller': (
        ParamSpec('stiffness', 'double_array', [600.0, 0.0, 0.0, 600.0],
                  'N/m, stiffness K of eq. 3.11, 2x2 row-major, symmetric positive definite, or zero '
                  '(pure damping)', length=4,
                  live=True),
        ParamSpec('damping', 'double_array', [100.0, 0.0, 0.0, 100.0],
                  'N s/m, damping D of eq. 3.11, 2x2 row-major, symmetric positive definite', length=4, live=True),
        ParamSpec('friction_estimate', 'double_array', [0.0] * 4,
                  'N m s/rad, b_hat of the friction compensation +b_hat qd, 2x2 row-major', length=4, live=True),
        ParamSpec('publish_diagnostics', 'bool', True, 'publish F and the three torque terms each step'),
    ),
    'contact_emulator': (
        ParamSpec('shape', 'string', 'half_plane', 'the object: half_plane, box or disk',
                  choices=('half_plane', 'box', 'disk')),
        ParamSpec('point', 'double_array', [-0.2, 0.0], 'm, a point on the half-plane face', length=2, live=True),
        ParamSpec('normal', 'double_array', [1.0, 0.0], 'outward normal of the half-plane', length=2, live=True),
        ParamSpec('center', 'double_array', [-0.3, 0.5], 'm, centre of the box or disk', length=2, live=True),
        ParamSpec('half_extents', 'double_array', [0.1, 0.1], 'm, half sizes of the box', length=2, live=True),
        _d('radius', 0.1, 'm, radius of the disk', 0.0, INF, positive=True, live=True),
        _d('stiffness', 1e4, 'N/m, penalty stiffness k', 0.0, INF, live=True),
        _d('damping', 30.0, 'N s/m, penalty damping d', 0.0, INF, live=True),
        _d('friction', 0.3, 'Coulomb friction coefficient mu', 0.0, 10.0, live=True),
        _d('slip_velocity', 1e-3, 'm/s, regularisation of Coulomb friction', 0.0, INF, positive=True, live=True),
        _d('damping_depth', 1e-3, 'm, depth over which the damping term is ramped in', 0.0, INF, positive=True,
           live=True),
        ParamSpec('publish_diagnostics', 'bool', True,
                  'publish penetration, signed distance and the contact flag on /contact/state each step'),
    ),
    'arm_display': (
        _d('display_rate', 30.0, 'Hz of simulation time: how often the arm markers are published '
           '(every round(1 / (display_rate dt)) steps)', 0.0, 1e6, positive=True, live=True),
        ParamSpec('show_contact_force', 'bool', False,
                  'wait for /contact/wrench at each display step and draw it (robot-2r-sim sets it '
                  'with contact)'),
    ),
    'bag_recorder': (
        ParamSpec('bag_path', 'string', '', "folder of the bag to write; '' picks bags/run-<wall time>"),
        ParamSpec('storage', 'string', 'mcap', 'rosbag2 storage plugin', choices=('mcap', 'sqlite3')),
        ParamSpec('expected_steps', 'integer', 0,
                  'stop once every per-step topic holds this many messages; 0 records until stopped', 0, 10**9),
        ParamSpec('topics', 'string_array', [], 'topics to record, each once: a topic of the suite by name, any other '
                  'as NAME:TYPE (pkg/msg/Type); empty: the suite topics of this run'),
        ParamSpec('run_config', 'string', '', 'JSON of the run configuration, stored in the bag metadata'),
    ),
}
# Nodes that use the arm model get the shared /** parameters declared too (the trajectory
# generator needs l1, l2 to check its ellipse against the reachable annulus); the others get
# use_sim_time and dt (the step grid their input gating checks stamps against).
NODE_USES_SHARED = {'plant': True, 'trajectory_generator': True, 'impedance_controller': True,
                    'contact_emulator': True, 'arm_display': True, 'bag_recorder': False}
_GRID_ONLY = ('use_sim_time', 'dt')

Config = dict[str, dict[str, Any]]


def specs_for(node: str) -> tuple[ParamSpec, ...]:
    """Every parameter a node declares: its own and, for model users, the shared arm."""
    own = SCHEMA[node]
    shared = SHARED_SPECS if NODE_USES_SHARED[node] else tuple(s for s in SHARED_SPECS if s.name in _GRID_ONLY)
    return shared + own


def defaults() -> Config:
    """Every parameter at its schema default: {section: {name: value}}."""
    return {node: {s.name: s.default for s in specs} for node, specs in SCHEMA.items()}


def config_dir() -> Path:
    """The folder of robot_2r.yaml and the scenarios: the source tree, else an install."""
    env = os.environ.get('ROBOT_2R_CONFIG_DIR')
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parent.parent / 'config')
    candidates.append(Path(sys.prefix) / 'share' / 'robot_2r' / 'config')
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / 'robot_2r' / 'config')
    for cand in candidates:
        if (cand / 'robot_2r.yaml').is_file():
            return cand
    raise Robot2RError('config: cannot find robot_2r.yaml (set ROBOT_2R_CONFIG_DIR)')


def scenarios() -> list[str]:
    """The scenario names in the config folder ('free', 'contact_wall', ...)."""
    return sorted(p.stem for p in config_dir().glob('*.yaml') if p.stem != 'robot_2r')


def scenario_path(name_or_file: str) -> Path:
    """The YAML file of a scenario name, or the file given; Robot2RError naming --scenario if none."""
    path = Path(name_or_file)
    if path.suffix in ('.yaml', '.yml') or os.sep in name_or_file:
        return readable_file('--scenario', name_or_file)
    path = config_dir() / f'{name_or_file}.yaml'
    if not path.is_file():
        raise Robot2RError(f'--scenario: unknown scenario {name_or_file!r} '
                           f'(known: {", ".join(scenarios())})')
    return path


class _Rules:
    """Two fixes for parameter files on PyYAML's safe loader: ``1e-3`` is a number (as in
    YAML 1.2 and the ROS parameter parser; YAML 1.1 reads it as a string), and a key given
    twice in one mapping is an error instead of silently keeping the last value."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r}',
                    key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


class _Loader(_Rules, yaml.SafeLoader):
    """The rules on the pure-Python loader: its error messages are the ones shown."""


class _FastLoader(_Rules, getattr(yaml, 'CSafeLoader', yaml.SafeLoader)):
    """The rules on libyaml's parser (about 10x faster; the same values): a text it
    refuses is parsed again by :class:`_Loader` for the message."""


_FLOAT_1_2 = __import__('re').compile(
    r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$')
for _cls in (_Loader, _FastLoader):
    _cls.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    _cls.add_implicit_resolver('tag:yaml.org,2002:float', _FLOAT_1_2, list('-+0123456789'))


def _yaml_problem(err: yaml.YAMLError) -> str:
    """A YAML error as one line: what is wrong and where."""
    mark = getattr(err, 'problem_mark', None)
    problem = getattr(err, 'problem', None) or str(err).splitlines()[0]
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
    return f'{problem}{where}'


_PARSED: dict[str, Any] = {}   # a parameter file's text -> what YAML made of it (the last few)


def _parsed(text: str) -> Any:
    """``text`` as YAML (the suite's loader), a copy of what it gave before for the same
    text: a sweep's worker reads the same scenario and defaults for every point."""
    if text not in _PARSED:
        if len(_PARSED) >= 32:
            _PARSED.pop(next(iter(_PARSED)))
        try:
            _PARSED[text] = yaml.load(text, Loader=_FastLoader) or {}
        except yaml.YAMLError:
            _PARSED[text] = yaml.load(text, Loader=_Loader) or {}   # raises it, in its words
    return copy.deepcopy(_PARSED[text])


def read_params_file(path: Path, field: str | None = None) -> Config:
    """Read a ROS 2 parameter file into {node: {param: value}}, checking its layout.
    Errors start with ``field`` (default: the file's path)."""
    label = field or str(path)
    try:
        data = _parsed(Path(path).read_text())
    except OSError as err:
        raise Robot2RError(f'{label}: cannot read {str(path)!r}: {err.strerror}') from err
    except UnicodeDecodeError as err:
        raise Robot2RError(f'{label}: {str(path)!r} is not a text file ({err.reason})') from err
    except yaml.YAMLError as err:
        raise Robot2RError(f'{label}: {str(path)!r} is not valid YAML: {_yaml_problem(err)}') from err
    if not isinstance(data, dict):
        raise Robot2RError(f'{label}: expected "node_name: ros__parameters: ..." mappings '
                           f'in {str(path)!r}, got a {type(data).__name__}')
    out: Config = {}
    for node, section in data.items():
        node_name = str(node).lstrip('/') if node != SHARED else SHARED
        if node_name not in SCHEMA:
            raise Robot2RError(f'{label}: unknown node section {node!r} (known: {", ".join(SCHEMA)})')
        if not isinstance(section, dict) or set(section) != {'ros__parameters'} \
                or not isinstance(section['ros__parameters'], dict):
            raise Robot2RError(f'{label}: {node}: expected a single "ros__parameters:" mapping')
        if node_name in out:
            raise Robot2RError(f'{label}: node section {node!r} given twice')
        out[node_name] = dict(section['ros__parameters'])
    return out


def _coerce(node: str, spec: ParamSpec, value: Any) -> Any:
    field = f'{node}.{spec.name}'
    if spec.type == 'bool':
        if not isinstance(value, bool):
            raise Robot2RError(f'{field}: expected true or false, got {value!r}')
        return value
    if spec.type == 'string':
        if not isinstance(value, str):
            raise Robot2RError(f'{field}: expected a string, got {value!r}')
        if spec.choices and value not in spec.choices:
            raise Robot2RError(f'{field}: must be one of {", ".join(spec.choices)}, got {value!r}')
        return value
    if spec.type == 'string_array':
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise Robot2RError(f'{field}: expected a list of strings, got {value!r}')
        return list(value)
    if spec.type == 'double_array':
        if not isinstance(value, (list, tuple)) or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise Robot2RError(f'{field}: expected a list of numbers, got {value!r}')
        if spec.length is not None and len(value) != spec.length:
            raise Robot2RError(f'{field}: expected {spec.length} numbers, got {len(value)}')
        values = [float(v) for v in value]
        if not all(math.isfinite(v) for v in values):
            raise Robot2RError(f'{field}: every element must be finite, got {value!r}')
        return values
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Robot2RError(f'{field}: expected a number, got {value!r}')
    if spec.type == 'integer':
        if isinstance(value, float) and not value.is_integer():
            raise Robot2RError(f'{field}: expected a whole number, got {value!r}')
        value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise Robot2RError(f'{field}: must be finite, got {value!r}')
    if spec.positive and value <= (spec.low or 0):
        raise Robot2RError(f'{field}: must be positive, got {value!r}')
    if spec.low is not None and value < spec.low:
        raise Robot2RError(f'{field}: must be >= {spec.low:g}, got {value!r}')
    if spec.high is not None and value > spec.high:
        raise Robot2RError(f'{field}: must be <= {spec.high:g}, got {value!r}')
    return value


def merge(base: Config, *layers: Config) -> Config:
    """A copy of ``base`` with each layer's values on top (later wins), section by section."""
    out = {node: dict(values) for node, values in base.items()}
    for layer in layers:
        for node, values in layer.items():
            out.setdefault(node, {}).update(values)
    return out


def validate(config: Config) -> Config:
    """Check every field of a merged configuration and return it with values coerced to
    their declared types. Raises Robot2RError naming the first bad field."""
    clean: Config = {}
    for node, values in config.items():
        if node not in SCHEMA:
            raise Robot2RError(f'{node}: unknown node (known: {", ".join(SCHEMA)})')
        specs = {s.name: s for s in SCHEMA[node]}
        shared_names = {s.name for s in SHARED_SPECS}
        clean[node] = {}
        for name, value in values.items():
            if not isinstance(name, str) or name not in specs:
                hint = ' (it belongs under /**)' if name in shared_names and node != SHARED else ''
                raise Robot2RError(f'{node}.{name}: unknown parameter{hint}')
            clean[node][name] = _coerce(node, specs[name], value)
    for node in SCHEMA:
        clean.setdefault(node, {})
        for spec in SCHEMA[node]:
            clean[node].setdefault(spec.name, spec.default)
    _check_cross_fields(clean)
    return clean


def validate_node(node: str, values: dict[str, Any]) -> dict[str, Any]:
    """Check one node's flat parameters (the shared ones it declares and its own) as a
    node does at start, and return them coerced; Robot2RError naming the first bad field."""
    shared_names = {s.name for s in SHARED_SPECS}
    config = {SHARED: {k: v for k, v in values.items() if k in shared_names},
              node: {k: v for k, v in values.items() if k not in shared_names}}
    checked = validate(config)
    return node_parameters(checked, node) | {'use_sim_time': values.get('use_sim_time', True)}


def live_names(node: str) -> frozenset[str]:
    """The parameters of ``node`` that may be set during a run (``ParamSpec.live``)."""
    return frozenset(s.name for s in specs_for(node) if s.live)


def check_change(node: str, values: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """The node's flat parameters ``values`` with ``changes`` applied, checked as at start
    (range, length, finite, cross-field rules); Robot2RError naming the field if a change
    is to a read-only parameter or the result is invalid."""
    live = live_names(node)
    for name in changes:
        if name not in live:
            raise Robot2RError(f'{node}.{name}: read-only during a run (the run\'s structure rests '
                               f'on it); live: {", ".join(sorted(live)) or "none"}')
    return validate_node(node, {**values, **changes})


def _check_spd(field: str, flat: list[float], *, zero_ok: bool = False) -> None:
    """Symmetric positive definite (or, with ``zero_ok``, exactly zero), else Robot2RError."""
    m = np.array(flat).reshape(2, 2)
    if zero_ok and not m.any():
        return
    if not np.allclose(m, m.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(m).max()))):
        raise Robot2RError(f'{field}: must be symmetric, got {flat}')
    if np.linalg.eigvalsh(m).min() <= 0.0:
        raise Robot2RError(f'{field}: must be positive definite, got {flat}')


def _check_cross_fields(cfg: Config) -> None:
    from robot_2r.model.simtime import step_ns
    from robot_2r.model.trajectory import Ellipse
    try:
        step_ns(cfg[SHARED]['dt'])
    except ValueError as err:
        raise Robot2RError(f'/**.dt: {err}') from err
    ctl = cfg['impedance_controller']
    _check_spd('impedance_controller.stiffness', ctl['stiffness'], zero_ok=True)  # 0: pure damping
    _check_spd('impedance_controller.damping', ctl['damping'])
    arm = arm_parameters(cfg[SHARED])
    inner, outer = arm.reach
    r_min, r_max = Ellipse(**cfg['trajectory_generator']).radius_range()
    if r_max > outer or r_min < inner:
        raise Robot2RError(
            f'trajectory_generator.ax/ay/bx/by: the target ellipse spans radii {r_min:.3f}..{r_max:.3f} m, '
            f'outside the reachable annulus |l1 - l2| <= r <= l1 + l2 = {inner:.3f}..{outer:.3f} m')
    if any(v <= 0.0 for v in cfg['plant']['torque_limit']):
        raise Robot2RError('plant.torque_limit: each limit must be positive')
    plant = cfg['plant']
    steps = round(plant['duration'] * 1e9) // step_ns(cfg[SHARED]['dt'])
    if plant['duration'] > 0 and steps < 1:
        raise Robot2RError(f'plant.duration: {plant["duration"]!r} s is shorter than one step '
                           f'(/**.dt = {cfg[SHARED]["dt"]!r} s)')
    # expect_nodes is not checked against the suite's names: a user's own node (a different
    # controller, a test peer) may take part in the handshake.
    _check_recorded_topics(cfg['bag_recorder']['topics'])
    contact = cfg['contact_emulator']
    if plant['use_contact']:
        contact_shape(contact)


_TOPIC_NAME = re.compile(r'/[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')
_TYPE_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*/msg/[A-Z][A-Za-z0-9]*')


def _check_recorded_topics(entries: list[str]) -> None:
    """bag_recorder.topics: each a topic of the suite by name, or any topic as NAME:TYPE
    (robot_2r.topics.recorded_topic), each once."""
    from robot_2r import topics
    seen = set()
    for entry in entries:
        name, kind = topics.recorded_topic(entry)
        if not _TOPIC_NAME.fullmatch(name):
            raise Robot2RError(f'bag_recorder.topics: {entry!r} is not an absolute topic name')
        if kind is None:
            raise Robot2RError(f'bag_recorder.topics: {name!r} is no topic of the suite: give its message type '
                               f'too, as {name}:pkg/msg/Type (the suite\'s: {", ".join(topics.TYPES)})')
        if not _TYPE_NAME.fullmatch(kind):
            raise Robot2RError(f'bag_recorder.topics: {entry!r}: {kind!r} is not a message type pkg/msg/Type')
        if name in topics.TYPES and kind != topics.TYPES[name]:
            raise Robot2RError(f'bag_recorder.topics: {name} carries {topics.TYPES[name]}, not {kind}')
        if name in seen:
            raise Robot2RError(f'bag_recorder.topics: {name} is listed twice')
        seen.add(name)


def load(*, scenario: str | None = None, params_files: tuple[str, ...] | list[str] = (),
         overrides: Config | None = None) -> Config:
    """Resolve and validate a run's configuration (see the module docstring)."""
    layers = [read_params_file(config_dir() / 'robot_2r.yaml')]
    if scenario:
        layers.append(read_params_file(scenario_path(scenario), '--scenario'))
    for path in params_files:
        readable_file('--params-file', path)
        layers.append(read_params_file(Path(path), '--params-file'))
    if overrides:
        layers.append(overrides)
    return validate(merge(defaults(), *layers))


def node_parameters(config: Config, node: str) -> dict[str, Any]:
    """The flat parameters one node receives: the shared section and its own."""
    shared = config[SHARED] if NODE_USES_SHARED[node] else {k: config[SHARED][k] for k in _GRID_ONLY}
    return {**shared, **config[node]}


def to_params_yaml(config: Config) -> str:
    """The configuration as a ROS 2 parameter file (types explicit: floats stay floats)."""
    # An empty list has no type a ROS parameter file can carry; the schema default applies.
    clean = {node: {k: v for k, v in values.items() if v != []} for node, values in config.items()}
    return yaml.safe_dump({node: {'ros__parameters': values} for node, values in clean.items()},
                          sort_keys=False, default_flow_style=None)


def to_json(config: Config) -> str:
    """The configuration as JSON, keys sorted."""
    return json.dumps(config, sort_keys=True)


# Builders from flat node parameters to the model's objects ------------------------------

def arm_parameters(values: dict[str, Any]):
    """The model's ArmParameters from flat node parameters (m1, m2, l1, l2, g, I1, I2)."""
    from robot_2r.model.arm import ArmParameters
    return ArmParameters(**{s.name: values[s.name] for s in ARM})


def ellipse(values: dict[str, Any]):
    """The target Ellipse of eq. 3.12 from the trajectory generator's parameters."""
    from robot_2r.model.trajectory import Ellipse
    return Ellipse(ax=values['ax'], ay=values['ay'], f=values['f'], bx=values['bx'], by=values['by'])


def gains(values: dict[str, Any]):
    """The controller's ImpedanceGains (K, D, b_hat as 2x2) from its parameters."""
    from robot_2r.model.control import ImpedanceGains
    return ImpedanceGains(K=np.array(values['stiffness'], dtype=float).reshape(2, 2),
                          D=np.array(values['damping'], dtype=float).reshape(2, 2),
                          b_hat=np.array(values['friction_estimate'], dtype=float).reshape(2, 2))


def contact_shape(values: dict[str, Any]):
    """The contact object (HalfPlane, Box or Disk) from the contact emulator's parameters."""
    from robot_2r.model.contact import shape_from_config
    kind = values['shape']
    if kind == 'half_plane':
        fields = {'point': tuple(values['point']), 'normal': tuple(values['normal'])}
    elif kind == 'box':
        fields = {'center': tuple(values['center']), 'half_extents': tuple(values['half_extents'])}
    else:
        fields = {'center': tuple(values['center']), 'radius': values['radius']}
    try:
        return shape_from_config(kind, **fields)
    except Robot2RError as err:
        raise Robot2RError(f'contact_emulator: {err}') from err


def contact_parameters(values: dict[str, Any]):
    """The penalty law's ContactParameters from the contact emulator's parameters."""
    from robot_2r.model.contact import ContactParameters
    try:
        return ContactParameters(stiffness=values['stiffness'], damping=values['damping'],
                                 friction=values['friction'], slip_velocity=values['slip_velocity'],
                                 damping_depth=values['damping_depth'])
    except Robot2RError as err:
        raise Robot2RError(f'contact_emulator.{err}') from err


# The parameter table of docs/design.md ---------------------------------------------------

def parameter_table() -> str:
    """Every parameter of :data:`SCHEMA` as the Markdown table of docs/design.md (section,
    name, type, default as JSON, accepted range, live or read-only, description);
    test/test_docs.py checks that the document holds exactly this table."""
    from robot_2r.paramtable import markdown_table
    return markdown_table(SCHEMA)
