"""config.load / config.validate directly (issue 7): the defaults file is the schema, every
scenario validates, and every kind of bad value is refused with one line naming the field."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError


def test_robot_2r_yaml_equals_the_schema_defaults():
    """config/robot_2r.yaml holds every parameter of the schema, each at its default (same
    value, same type), and nothing else: the file and the table cannot drift apart."""
    from_file = cfg.read_params_file(cfg.config_dir() / 'robot_2r.yaml')
    defaults = cfg.defaults()
    assert from_file == defaults
    for node, values in defaults.items():
        for name, value in values.items():
            assert type(from_file[node][name]) is type(value), f'{node}.{name}'


@pytest.mark.parametrize('scenario', cfg.scenarios())
def test_every_scenario_validates(scenario):
    config = cfg.load(scenario=scenario)
    assert cfg.validate(config) == config  # validated output is a fixed point
    assert set(config) == set(cfg.SCHEMA)


def test_the_scenarios_are_the_ones_shipped():
    assert cfg.scenarios() == ['contact_box', 'contact_disk', 'contact_wall', 'free']


def layer(node: str, **values) -> cfg.Config:
    return {node: values}


def check(config_layer: cfg.Config) -> str:
    with pytest.raises(Robot2RError) as err:
        cfg.validate(cfg.merge(cfg.defaults(), config_layer))
    message = str(err.value)
    assert '\n' not in message
    return message


BAD_VALUES = [
    (layer(cfg.SHARED, m1=0.0), '/**.m1: must be positive, got 0.0'),
    (layer(cfg.SHARED, m2=-2.0), '/**.m2: must be positive, got -2.0'),
    (layer(cfg.SHARED, l1=0.0), '/**.l1: must be positive, got 0.0'),
    (layer(cfg.SHARED, l2=-0.4), '/**.l2: must be positive, got -0.4'),
    (layer(cfg.SHARED, dt=0.0), '/**.dt: must be positive, got 0.0'),
    (layer(cfg.SHARED, dt=-0.001), '/**.dt: must be positive, got -0.001'),
    (layer(cfg.SHARED, dt=1.5e-10), '/**.dt: step 1.5e-10 s is not a positive whole number of nanoseconds'),
    (layer(cfg.SHARED, m1=math.nan), '/**.m1: must be finite, got nan'),
    (layer(cfg.SHARED, g=math.inf), '/**.g: must be finite, got inf'),
    (layer(cfg.SHARED, m1='2.0'), "/**.m1: expected a number, got '2.0'"),
    (layer(cfg.SHARED, m1=True), '/**.m1: expected a number, got True'),
    (layer('plant', substeps=1.5), 'plant.substeps: expected a whole number, got 1.5'),
    (layer('plant', initial_position=[0.0]), 'plant.initial_position: expected 2 numbers, got 1'),
    (layer('plant', friction=[0.0] * 5), 'plant.friction: expected 4 numbers, got 5'),
    (layer('plant', initial_velocity=[0.0, 'x']), "plant.initial_velocity: expected a list of numbers, got [0.0, 'x']"),
    (layer('plant', torque_limit=[10.0, 0.0]), 'plant.torque_limit: each limit must be positive'),
    (layer('plant', duration=0.0005), 'plant.duration: 0.0005 s is shorter than one step (/**.dt = 0.001 s)'),
    (layer('plant', use_contact='yes'), "plant.use_contact: expected true or false, got 'yes'"),
    (layer('plant', dureation=5.0), 'plant.dureation: unknown parameter'),
    (layer('plant', m1=1.0), 'plant.m1: unknown parameter (it belongs under /**)'),
    (layer('impedance_controller', stiffness=[600.0, 10.0, 0.0, 600.0]),
     'impedance_controller.stiffness: must be symmetric, got [600.0, 10.0, 0.0, 600.0]'),
    (layer('impedance_controller', stiffness=[600.0, 0.0, 0.0, 0.0]),
     'impedance_controller.stiffness: must be positive definite, got [600.0, 0.0, 0.0, 0.0]'),
    (layer('impedance_controller', damping=[100.0, 0.0, 0.0, -1.0]),
     'impedance_controller.damping: must be positive definite, got [100.0, 0.0, 0.0, -1.0]'),
    (layer('impedance_controller', damping=[1.0, 2.0, 3.0, 1.0]),
     'impedance_controller.damping: must be symmetric, got [1.0, 2.0, 3.0, 1.0]'),
    (layer('trajectory_generator', ax=0.7),
     'trajectory_generator.ax/ay/bx/by: the target ellipse spans radii 0.400..0.863 m, outside '
     'the reachable annulus |l1 - l2| <= r <= l1 + l2 = 0.000..0.800 m'),
    (layer('contact_emulator', stiffness=-1.0), 'contact_emulator.stiffness: must be >= 0, got -1.0'),
    (layer('contact_emulator', shape='sphere'),
     "contact_emulator.shape: must be one of half_plane, box, disk, got 'sphere'"),
    (layer('bag_recorder', storage='rosbag'), "bag_recorder.storage: must be one of mcap, sqlite3, got 'rosbag'"),
    (layer('bag_recorder', topics=['/clock', '/nope']),
     "bag_recorder.topics: '/nope' is no topic of the suite: give its message type too, as /nope:pkg/msg/Type"),
    (layer('bag_recorder', topics=['clock']), "bag_recorder.topics: 'clock' is not an absolute topic name"),
    (layer('bag_recorder', topics=['/x:std_msgs/String']),
     "bag_recorder.topics: '/x:std_msgs/String': 'std_msgs/String' is not a message type pkg/msg/Type"),
    (layer('bag_recorder', topics=['/clock:std_msgs/msg/String']),
     'bag_recorder.topics: /clock carries rosgraph_msgs/msg/Clock, not std_msgs/msg/String'),
    (layer('bag_recorder', topics=['/clock', '/clock:rosgraph_msgs/msg/Clock']),
     'bag_recorder.topics: /clock is listed twice'),
    (layer('planet', duration=5.0), 'planet: unknown node'),
]


@pytest.mark.parametrize('bad, message', BAD_VALUES, ids=[m.split(':')[0] + '-' + str(i) for i, (_, m) in enumerate(BAD_VALUES)])
def test_validate_refuses_bad_values_naming_the_field(bad, message):
    assert check(bad).startswith(message)


def test_ellipse_inside_the_inner_hole_is_refused():
    bad = {cfg.SHARED: {'l2': 0.2}, 'trajectory_generator': {'ax': 0.05, 'ay': 0.05, 'by': 0.1}}
    assert check(bad) == ('trajectory_generator.ax/ay/bx/by: the target ellipse spans radii 0.050..0.150 m, '
                          'outside the reachable annulus |l1 - l2| <= r <= l1 + l2 = 0.200..0.600 m')


def test_contact_geometry_is_checked_only_when_contact_is_used():
    zero_normal = {'contact_emulator': {'normal': [0.0, 0.0]}}
    cfg.validate(cfg.merge(cfg.defaults(), zero_normal))  # unused: fine
    message = check({**zero_normal, 'plant': {'use_contact': True}})
    assert message.startswith('contact_emulator: ')


def test_validate_raises_only_robot2r_errors_whatever_the_value():
    """Every parameter against a battery of wrong values: a Robot2RError of one line or a
    valid configuration, never another exception (which would print a traceback)."""
    wrong = ['x', True, None, [], {}, [1.0], [1, 2, 3, 4, 5], math.nan, math.inf, -1, 0, 1e308,
             2 ** 70, '1.0', ['a', 'b'], [math.nan] * 4, [0.0] * 4, [-1.0] * 4]
    for node, specs in cfg.SCHEMA.items():
        for spec in specs:
            for value in wrong:
                for use_contact in (False, True):
                    layers = {node: {spec.name: value}}
                    layers.setdefault('plant', {}).setdefault('use_contact', use_contact)
                    try:
                        cfg.validate(cfg.merge(cfg.defaults(), layers))
                    except Robot2RError as err:
                        assert '\n' not in str(err)


def write(tmp_path: Path, text: str | bytes, name: str = 'p.yaml') -> Path:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


@pytest.mark.parametrize('text, message', [
    ('plant:\n  ros__parameters: [unclosed\n', "is not valid YAML: expected ',' or ']', but got '<stream end>' at line 3"),
    ('plant:\n  ros__parameters:\n    duration: 1.0\n    duration: 2.0\n', "is not valid YAML: duplicate key 'duration' at line 4"),
    (b'\xff\xfe\x00\x01', 'is not a text file'),
    ('- 1\n- 2\n', 'expected "node_name: ros__parameters: ..." mappings'),
    ('planet:\n  ros__parameters:\n    duration: 5.0\n', "unknown node section 'planet'"),
    ('plant:\n  duration: 5.0\n', 'plant: expected a single "ros__parameters:" mapping'),
    ('plant:\n  ros__parameters: {}\n/plant:\n  ros__parameters: {}\n', "node section '/plant' given twice"),
])
def test_params_file_layout_errors_are_one_line(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(Robot2RError) as err:
        cfg.load(params_files=[str(path)])
    assert str(err.value).startswith("--params-file: ")
    assert message in str(err.value) and '\n' not in str(err.value)


def test_missing_files_and_unknown_scenarios_are_named(tmp_path):
    with pytest.raises(Robot2RError, match=r"^--params-file: no such file '.*nope\.yaml'$"):
        cfg.load(params_files=[str(tmp_path / 'nope.yaml')])
    with pytest.raises(Robot2RError, match=r"^--scenario: unknown scenario 'nope' \(known: contact_box, "):
        cfg.load(scenario='nope')
    with pytest.raises(Robot2RError, match=r"^--scenario: no such file '.*gone\.yaml'$"):
        cfg.load(scenario=str(tmp_path / 'gone.yaml'))


def test_yaml_1_2_exponents_are_numbers_and_quoted_numbers_are_not(tmp_path):
    """``dt: 1e-3`` is a float (YAML 1.2, as the ROS parser reads it), ``m1: "2.0"`` is a
    string and refused."""
    ok = write(tmp_path, '/**:\n  ros__parameters:\n    dt: 1e-3\n    m1: 2E+0\n')
    config = cfg.load(params_files=[str(ok)])
    assert config[cfg.SHARED]['dt'] == 0.001 and config[cfg.SHARED]['m1'] == 2.0
    bad = write(tmp_path, '/**:\n  ros__parameters:\n    m1: "2.0"\n', 'bad.yaml')
    with pytest.raises(Robot2RError, match=r"^/\*\*\.m1: expected a number, got '2\.0'$"):
        cfg.load(params_files=[str(bad)])


def test_layers_apply_in_order_and_values_are_coerced(tmp_path):
    first = write(tmp_path, 'plant:\n  ros__parameters:\n    duration: 3\n    substeps: 2.0\n', 'a.yaml')
    second = write(tmp_path, '/plant:\n  ros__parameters:\n    duration: 4.5\n', 'b.yaml')
    config = cfg.load(scenario='contact_wall', params_files=[str(first), str(second)])
    assert config['plant']['duration'] == 4.5 and config['plant']['substeps'] == 2
    assert type(config['plant']['substeps']) is int
    assert config['plant']['use_contact'] is True  # from the scenario
