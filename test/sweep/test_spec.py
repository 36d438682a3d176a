"""Sweep specs: expansion into points, and every error named in one line before any run
(the spec module is pure: no Dask, no ROS)."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from robot_2r import config as cfg
from robot_2r.errors import Robot2RError
from robot_2r.sweep.spec import load_spec, params_yaml, parse_spec

K1, K2 = [300.0, 0.0, 0.0, 300.0], [900.0, 0.0, 0.0, 900.0]


def spec(**sections):
    return {'scenario': 'contact_wall', 'duration': 0.5, **sections}


def test_grid_is_every_combination_last_key_fastest():
    s = parse_spec(spec(grid={'impedance_controller.stiffness': [K1, K2],
                              'contact_emulator.stiffness': [1000.0, 10000.0]}))
    assert [p.id for p in s.points] == ['p0000', 'p0001', 'p0002', 'p0003']
    assert [(p.values['impedance_controller.stiffness'][0], p.values['contact_emulator.stiffness'])
            for p in s.points] == [(300.0, 1000.0), (300.0, 10000.0), (900.0, 1000.0), (900.0, 10000.0)]
    assert s.parameters == ('impedance_controller.stiffness', 'contact_emulator.stiffness')
    assert s.grid_keys == s.parameters


def test_zip_takes_lists_together_and_crosses_the_grid():
    s = parse_spec(spec(grid={'contact_emulator.friction': [0.1, 0.2]},
                        zip={'trajectory_generator.ax': [0.2, 0.25, 0.3], 'trajectory_generator.ay': [0.1, 0.12, 0.15]}))
    assert len(s.points) == 6
    assert s.points[1].values == {'contact_emulator.friction': 0.1, 'trajectory_generator.ax': 0.25,
                                  'trajectory_generator.ay': 0.12}


def test_samples_are_seeded_and_within_range():
    section = {'count': 20, 'seed': 7, 'uniform': {'contact_emulator.friction': [0.0, 0.6]},
               'choice': {'contact_emulator.shape': ['half_plane', 'box']}}
    a, b = parse_spec(spec(samples=section)), parse_spec(spec(samples=section))
    assert [p.values for p in a.points] == [p.values for p in b.points]
    frictions = [p.values['contact_emulator.friction'] for p in a.points]
    assert all(0.0 <= f <= 0.6 for f in frictions) and len(set(frictions)) == 20
    assert {p.values['contact_emulator.shape'] for p in a.points} == {'half_plane', 'box'}
    c = parse_spec(spec(samples={**section, 'seed': 8}))
    assert [p.values for p in c.points] != [p.values for p in a.points]


def test_params_file_holds_the_fixed_and_the_points_values(tmp_path):
    s = parse_spec(spec(fixed={'/**.m1': 2.5}, grid={'contact_emulator.stiffness': [1000.0]}))
    path = tmp_path / 'p.yaml'
    path.write_text(params_yaml(s, s.points[0]))
    assert cfg.read_params_file(path) == {'/**': {'m1': 2.5}, 'contact_emulator': {'stiffness': 1000.0}}
    loaded = cfg.load(scenario='contact_wall', params_files=[str(path)])
    assert loaded['/**']['m1'] == 2.5 and loaded['contact_emulator']['stiffness'] == 1000.0


@pytest.mark.parametrize('source, message', [
    (spec(grid={'impedance_controller.stifness': [K1]}), 'impedance_controller.stifness: unknown parameter'),
    (spec(grid={'impedance_controller.m1': [1.0]}), 'impedance_controller.m1: unknown parameter (it belongs under /**'),
    (spec(grid={'robot.stiffness': [1.0]}), "robot.stiffness: unknown node 'robot'"),
    (spec(grid={'stiffness': [1.0]}), 'stiffness: a parameter key is node.param'),
    (spec(grid={'contact_emulator.stiffness': [-1.0]}), 'contact_emulator.stiffness: must be >= 0, got -1.0 '
                                                        '(point p0000: contact_emulator.stiffness=-1.0)'),
    (spec(grid={'/**.m1': [2.0, 0.0]}), '/**.m1: must be positive, got 0.0 (point p0001'),
    (spec(grid={'impedance_controller.stiffness': [[1.0, 2.0]]}),
     'impedance_controller.stiffness: expected 4 numbers, got 2'),
    (spec(grid={'impedance_controller.damping': [[100.0, 5.0, 0.0, 100.0]]}),
     'impedance_controller.damping: must be symmetric'),
    (spec(grid={'contact_emulator.friction': []}), 'grid.contact_emulator.friction: expected a non-empty list'),
    (spec(grid={'contact_emulator.friction': 0.3}), 'grid.contact_emulator.friction: expected a non-empty list'),
    (spec(zip={'trajectory_generator.ax': [0.2, 0.3], 'trajectory_generator.ay': [0.1]}),
     'zip: every list must have one length, got trajectory_generator.ax: 2, trajectory_generator.ay: 1'),
    (spec(samples={'count': 5, 'seed': 1, 'uniform': {'contact_emulator.friction': [0.0, 20.0]}}),
     'contact_emulator.friction: must be <= 10'),
    (spec(samples={'count': 5, 'uniform': {'contact_emulator.friction': [0.0, 0.5]}}), 'samples.seed: missing'),
    (spec(samples={'count': 5, 'seed': 1, 'uniform': {'contact_emulator.shape': [0, 1]}}),
     'samples.uniform.contact_emulator.shape: uniform needs a number parameter'),
    (spec(samples={'count': 5, 'seed': 1, 'uniform': {'contact_emulator.friction': [0.5, 0.1]}}),
     'samples.uniform.contact_emulator.friction: low must be <= high'),
    (spec(grid={'contact_emulator.friction': [0.1]}, zip={'contact_emulator.friction': [0.2]}),
     'contact_emulator.friction: swept in two sections'),
    (spec(fixed={'contact_emulator.friction': 0.1}, grid={'contact_emulator.friction': [0.2]}),
     'contact_emulator.friction: both fixed and swept'),
    (spec(), 'spec: nothing to sweep'),
    ({**spec(grid={'/**.m1': [2.0]}), 'duration': 0}, 'duration: must be a positive number of seconds, got 0'),
    ({**spec(grid={'/**.m1': [2.0]}), 'mode': 'threads'}, 'mode: must be one of in-process, processes'),
    ({**spec(grid={'/**.m1': [2.0]}), 'scenario': 'nowhere'}, "scenario: unknown scenario 'nowhere' (known: "),
    (None, 'spec is empty: a spec names a scenario, a duration and grid, zip or samples'),
    (['free', 1.0], 'spec: expected a mapping (scenario, duration, grid, ...), got a list'),
    ({**spec(grid={'/**.m1': [2.0]}), 'grids': {}}, 'grids: unknown spec key'),
    (spec(grid={'trajectory_generator.ax': [0.3, 0.9]}), 'trajectory_generator.ax/ay/bx/by: the target ellipse spans'),
])
def test_a_bad_spec_names_the_key(source, message):
    with pytest.raises(Robot2RError) as err:
        parse_spec(source)
    assert message in str(err.value)
    assert '\n' not in str(err.value) and '--scenario' not in str(err.value)


@pytest.mark.parametrize('text, message', [
    ('', '{path} is empty: a spec names a scenario, a duration and grid, zip or samples'),
    ('# a comment only\n', '{path} is empty: a spec names a scenario, a duration and grid, zip or samples'),
    ('- free\n- 1.0\n', '{path}: expected a mapping (scenario, duration, grid, ...), got a list'),
    ('just words\n', "{path}: expected a mapping (scenario, duration, grid, ...), got the text 'just words'"),
    ('scenario: nowhere\nduration: 1\ngrid: {/**.m1: [2.0]}\n',
     "{path}: scenario: unknown scenario 'nowhere' (known: contact_box, contact_disk, contact_wall, free)"),
], ids=['empty', 'a comment only', 'a list', 'text', 'unknown scenario'])
def test_a_spec_file_refusal_names_the_path_once(tmp_path, text, message):
    path = tmp_path / 'spec.yaml'
    path.write_text(text)
    with pytest.raises(Robot2RError) as err:
        load_spec(path)
    assert str(err.value) == message.format(path=path)
    assert str(err.value).count(str(path)) == 1


def test_a_file_error_names_the_file(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('scenario: free\nduration: 1\ngrid: {/**.m1: [1.0, 1.0}\n')
    with pytest.raises(Robot2RError, match=r'bad\.yaml: not valid YAML'):
        load_spec(path)
    path.write_text('scenario: free\nduration: 1\ngrid:\n  /**.m1: [1.0]\n  /**.m1: [2.0]\n')
    with pytest.raises(Robot2RError, match=r"bad\.yaml: not valid YAML: duplicate key '/\*\*\.m1'"):
        load_spec(path)


def test_the_command_exits_2_with_one_line_before_any_run(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(textwrap.dedent("""\
        scenario: contact_wall
        duration: 0.5
        grid:
          contact_emulator.stiffness: [1000.0, -5.0]
        """))
    out = tmp_path / 'out'
    done = subprocess.run([sys.executable, '-m', 'robot_2r.sweep.cli', str(path), '--out', str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.splitlines() == [
        f'robot-2r-sweep: error: {path}: contact_emulator.stiffness: must be >= 0, got -5.0 '
        '(point p0001: contact_emulator.stiffness=-5.0)']
    assert not out.exists()
    good = tmp_path / 'good.yaml'
    good.write_text('scenario: free\nduration: 0.5\ngrid: {/**.m1: [2.0]}\n')
    done = subprocess.run([sys.executable, '-m', 'robot_2r.sweep.cli', str(good), '--out', str(out),
                           '--workers', '0'], capture_output=True, text=True, timeout=120)
    assert (done.returncode, done.stderr.splitlines()) == (
        2, ['robot-2r-sweep: error: --workers: must be a whole number >= 1, got 0'])
    assert not out.exists()


@pytest.mark.parametrize('name', ['robot_2r.sweep.spec', 'robot_2r.sweep.table'])
def test_worked_examples(name):
    import doctest
    import importlib
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
