"""Study specs (robot_2r.tune.spec): what a valid one holds, and every refusal one line,
from the API and as robot-2r-tune's exit 2 before any trial."""
from __future__ import annotations

import pytest
import yaml
from tunecase import SPEC, spec

from robot_2r.errors import Robot2RError
from robot_2r.tune import cli
from robot_2r.tune.spec import Constraint, metric_keys, metric_value, parse_spec

K = 'impedance_controller.stiffness'


def test_a_spec_is_its_search_objectives_and_constraints():
    s = parse_spec(spec(constraints={'contact.peak_force_N': {'max': 30.0},
                                     'torques.peak_command_Nm': {'max': 40.0, 'min': 0.0}}))
    assert s.parameters == (K, 'impedance_controller.damping')
    assert [d.name for t in s.terms for d in t.dimensions] == [f'{K}[0]', f'{K}[3]', 'impedance_controller.damping[0]',
                                                               'impedance_controller.damping[3]']
    assert s.sampler_name == 'tpe' and s.trials == 5 and s.seed == 1 and s.study == 'robot_2r'
    assert parse_spec(spec(objectives=[{'minimize': 'tracking.rms_m'}, {'minimize': 'contact.peak_force_N'}])
                      ).sampler_name == 'nsga2'
    assert parse_spec(SPEC, trials=9).trials == 9
    values = s.values({f'{K}[0]': 1.0, f'{K}[3]': 2.0, 'impedance_controller.damping[0]': 3.0,
                       'impedance_controller.damping[3]': 4.0})
    assert s.overrides(values) == {'contact_emulator.point': [0.5, 0.0], K: [1.0, 0.0, 0.0, 2.0],
                                   'impedance_controller.damping': [3.0, 0.0, 0.0, 4.0]}
    assert s.constraints[1].violations([10.0, 45.0]) == {'torques.peak_command_Nm <= 40.0': 5.0,
                                                         'torques.peak_command_Nm >= 0.0': -10.0}


def test_the_known_metrics_follow_the_metrics_module():
    contact, free = metric_keys('contact_wall'), metric_keys('free')
    assert contact['torques.peak_command_Nm'] is True and contact['tracking.rms_m'] is False
    assert 'contact.peak_force_N' in contact and 'contact.peak_force_N' not in free
    row = {'torques.peak_command_Nm': [3.0, 4.0], 'tracking.rms_m': 0.1}
    assert metric_value(row, 'torques.peak_command_Nm[1]') == 4.0 and metric_value(row, 'tracking.rms_m') == 0.1
    assert Constraint('x', None, 1.0).violations(0.25) == {'x <= 1.0': -0.75}


@pytest.mark.parametrize('changes, message', [
    ({'search': {'impedance_controller.stifness': {'diagonal': [1.0, 2.0]}}},
     'search.impedance_controller.stifness: unknown parameter'),
    ({'search': {'/**.m1': {'range': [1.0, 3.0]}}}, 'search./**.m1: /**.m1 is read-only'),
    ({'search': {'plant.initial_position': {'range': [0.0, 1.0]}}}, 'search.plant.initial_position: '),
    ({'search': {K: {'diagonal': [-100.0, 3000.0]}}}, 'must be positive definite'),
    ({'search': {'contact_emulator.friction': {'range': [-0.5, 0.5]}}}, 'contact_emulator.friction: must be >= 0'),
    ({'search': {K: {'diagonal': [3000.0, 100.0]}}}, f'search.{K}.diagonal: low must be <= high'),
    ({'objectives': [{'minimize': 'tracking.rms'}]}, 'objectives[0]: tracking.rms names no metric of a contact_wall run'),
    ({'objectives': [{'minimize': 'torques.peak_command_Nm'}]}, 'name one element'),
    ({'objectives': [{'lower': 'tracking.rms_m'}]}, 'objectives[0]: expected {minimize: KEY}'),
    ({'objectives': []}, 'objectives: expected a list'),
    ({'constraints': {'contact.peak_forc_N': {'max': 30.0}}}, 'constraints.contact.peak_forc_N: contact.peak_forc_N '
                                                             'names no metric'),
    ({'constraints': {'contact.peak_force_N': {'below': 30.0}}}, 'constraints.contact.peak_force_N: expected {max'),
    ({'scenario': 'free', 'constraints': {'contact.peak_force_N': {'max': 30.0}}}, 'names no metric of a free run'),
    ({'trials': 0}, 'trials: must be a whole number >= 1, got 0'),
    ({'trials': None}, 'trials: must be a whole number >= 1, got None'),
    ({'sampler': 'bayes'}, 'sampler: must be one of'),
    ({'sampler': 'cmaes', 'constraints': {'contact.peak_force_N': {'max': 30.0}}}, 'cmaes takes one objective'),
    ({'scenario': 'nowhere'}, "scenario: unknown scenario 'nowhere'"),
    ({'budget': 3}, 'budget: unknown spec key'),
    ({'fixed': {'plant.duration': 3.0}}, "plant.duration: the spec's duration sets it"),
    ({'fixed': {K: [1.0, 0.0, 0.0, 1.0]}}, f'search.{K}: both fixed and searched'),
])
def test_a_bad_spec_is_one_line_naming_it(changes, message):
    with pytest.raises(Robot2RError) as err:
        parse_spec(spec(**changes))
    assert message in str(err.value) and '\n' not in str(err.value)


@pytest.mark.parametrize('changes, message', [
    ({'search': {'impedance_controller.stifness': {'diagonal': [1.0, 2.0]}}}, 'unknown parameter'),
    ({'search': {'/**.dt': {'range': [0.001, 0.002]}}}, 'read-only'),
    ({'search': {K: {'diagonal': [-100.0, 3000.0]}}}, 'positive definite'),
    ({'objectives': [{'minimize': 'tracking.rms'}]}, 'names no metric'),
    ({'constraints': {'contact.force': {'max': 30.0}}}, 'names no metric'),
    ({'trials': 0}, 'trials: must be a whole number >= 1'),
])
def test_the_command_refuses_a_bad_spec_with_exit_2_and_one_line(tmp_path, capsys, changes, message):
    path = tmp_path / 'spec.yaml'
    path.write_text(yaml.safe_dump(spec(**changes), sort_keys=False))
    assert cli.main([str(path), '--out', str(tmp_path / 'out'), '--quiet']) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'robot-2r-tune: error: {path}: ') and message in lines[0], lines
    assert lines[0].count(str(path)) == 1
    assert not (tmp_path / 'out').exists()   # refused before anything was written


def test_the_command_refuses_bad_arguments_in_one_line(tmp_path, capsys):
    path = tmp_path / 'spec.yaml'
    path.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    for argv, message in (([str(path), '--trials', '0'], '--trials: must be a whole number >= 1'),
                          ([str(path), '--workers', '0'], '--workers: must be a whole number >= 1'),
                          ([str(path), '--workers', '1000'], 'add --oversubscribe'),   # as a sweep
                          ([str(path), '--scheduler', 'nowhere'], '--scheduler: expected an address'),
                          ([str(tmp_path / 'none.yaml')], 'cannot read the spec'),
                          ([str(path), '--storage', 'nosuchdb://x'], '--storage: cannot open')):
        assert cli.main(argv + ['--out', str(tmp_path / 'out'), '--quiet']) == 2, argv
        lines = capsys.readouterr().err.splitlines()
        assert len(lines) == 1 and message in lines[0], (argv, lines)
    empty = tmp_path / 'empty.yaml'
    empty.write_text('')
    assert cli.main([str(empty)]) == 2
    assert 'expected a mapping (scenario, duration, search, objectives, ...), got an empty file' in \
        capsys.readouterr().err


def test_the_spec_of_design_md_section_12_is_valid():
    import re
    from pathlib import Path
    text = (Path(__file__).resolve().parents[2] / 'docs' / 'design.md').read_text()
    section = text[text.index('## 12. Tuning'):]
    block = re.search(r'```yaml\n(.*?)```', section, re.S).group(1)
    s = parse_spec(yaml.safe_load(block))
    assert s.sampler_name == 'nsga2' and s.trials == 200 and len(s.constraints) == 2
    assert [t.word for t in s.terms] == ['diagonal', 'diagonal', 'range', 'choice']
