"""The search words shared by a sweep's samples and a study's search (robot_2r.sweep.space):
each word's value, its draws in a sweep, and its refusals."""
from __future__ import annotations

import math

import numpy as np
import pytest

from robot_2r.errors import Robot2RError
from robot_2r.sweep import space
from robot_2r.sweep.spec import parse_spec

K = 'impedance_controller.stiffness'
D = 'impedance_controller.damping'


def test_each_word_builds_the_matrix_it_names():
    diag = space.parse_term('search', K, {'diagonal': [100.0, 3000.0]})
    assert [d.name for d in diag.dimensions] == [f'{K}[0]', f'{K}[3]']
    assert diag.value({f'{K}[0]': 1.0, f'{K}[3]': 2.0}) == [1.0, 0.0, 0.0, 2.0]
    iso = space.parse_term('search', K, {'isotropic': [1.0, 9.0], 'log': True})
    assert [(d.name, d.log) for d in iso.dimensions] == [(f'{K}*', True)]
    assert iso.value({f'{K}*': 3.0}) == [3.0, 0.0, 0.0, 3.0]
    scale = space.parse_term('search', D, {'scale': [0.5, 2.0], 'matrix': [60.0, 10.0, 10.0, 40.0]})
    assert scale.value({f'{D}*': 0.5}) == [30.0, 5.0, 5.0, 20.0]
    elems = space.parse_term('search', K, {'elements': [[100.0, 200.0], 5.0, 5.0, [300.0, 400.0]]})
    assert [d.name for d in elems.dimensions] == [f'{K}[0]', f'{K}[3]']
    assert elems.value({f'{K}[0]': 150.0, f'{K}[3]': 350.0}) == [150.0, 5.0, 5.0, 350.0]
    one = space.parse_term('search', 'contact_emulator.friction', {'range': [0.0, 0.6]})
    assert one.value({'contact_emulator.friction': 0.25}) == 0.25
    assert space.corners(diag) == [[100.0, 0.0, 0.0, 100.0], [100.0, 0.0, 0.0, 3000.0],
                                   [3000.0, 0.0, 0.0, 100.0], [3000.0, 0.0, 0.0, 3000.0]]


def test_a_sweep_samples_a_diagonal_a_scale_and_elements_uniformly():
    spec = parse_spec({'scenario': 'contact_wall', 'duration': 0.5, 'samples': {
        'count': 200, 'seed': 4,
        'uniform': {K: {'diagonal': [100.0, 3000.0], 'log': True},
                    D: {'scale': [0.5, 2.0], 'matrix': [60.0, 10.0, 10.0, 40.0]},
                    'contact_emulator.friction': [0.0, 0.6]}}})
    ks = np.array([p.values[K] for p in spec.points])
    ds = np.array([p.values[D] for p in spec.points])
    assert np.all(ks[:, 1] == 0.0) and np.all(ks[:, 2] == 0.0)
    assert np.all((ks[:, [0, 3]] >= 100.0) & (ks[:, [0, 3]] <= 3000.0))
    assert not np.array_equal(ks[:, 0], ks[:, 3])             # each diagonal element its own draw
    logs = np.log(ks[:, 0])                                    # log-uniform: uniform in log k
    assert abs(np.median(logs) - (math.log(100.0) + math.log(3000.0)) / 2) < 0.4
    s = ds[:, 0] / 60.0
    assert np.allclose(ds, s[:, None] * np.array([60.0, 10.0, 10.0, 40.0]))
    assert s.min() >= 0.5 and s.max() <= 2.0 and abs(np.median(s) - 1.25) < 0.15
    again = parse_spec(spec.source)
    assert [p.values for p in again.points] == [p.values for p in spec.points]
    elements = parse_spec({'scenario': 'contact_wall', 'duration': 0.5, 'samples': {
        'count': 5, 'seed': 1, 'uniform': {K: {'elements': [[500.0, 600.0], 1.0, 1.0, [500.0, 600.0]]}}}})
    assert all(p.values[K][1:3] == [1.0, 1.0] for p in elements.points)


def test_the_list_form_draws_as_before():
    spec = parse_spec({'scenario': 'free', 'duration': 0.5, 'samples': {
        'count': 3, 'seed': 7, 'uniform': {'contact_emulator.friction': [0.0, 0.6]}}})
    assert [p.values['contact_emulator.friction'] for p in spec.points] == \
        [float(v) for v in np.random.default_rng(7).uniform(0.0, 0.6, 3)]


@pytest.mark.parametrize('key, term, message', [
    (K, {'diagonal': [3000.0, 100.0]}, f'samples.uniform.{K}.diagonal: low must be <= high'),
    (K, {'diagonal': [0.0, 100.0], 'log': True}, 'a log scale needs low > 0'),
    (K, {'diagonal': [1.0, 2.0], 'isotropic': [1.0, 2.0]}, 'give exactly one of'),
    (K, {'range': [1.0, 2.0]}, 'range needs a number parameter (double_array)'),
    ('contact_emulator.friction', {'diagonal': [0.0, 1.0]}, 'diagonal needs a square matrix parameter'),
    ('plant.initial_position', {'isotropic': [0.0, 1.0]}, 'isotropic needs a square matrix parameter'),
    (D, {'scale': [0.5, 2.0]}, f'samples.uniform.{D}.matrix: scale needs the fixed matrix'),
    (K, {'elements': [1.0, 0.0, 0.0, 1.0]}, 'no element has a range'),
    (K, {'elements': [[1.0, 2.0]]}, 'expected 4 entries'),
    (K, {'diagonal': [1.0, 2.0], 'spread': 3}, f'samples.uniform.{K}.spread: unknown key'),
    (K, {'choice': [[1.0, 0.0, 0.0, 1.0]]}, 'a choice goes under samples.choice'),
    (K, {'diagonal': [-1000.0, 100.0]}, 'must be positive definite'),   # a drawn point's own check
])
def test_a_bad_term_is_one_line_naming_it(key, term, message):
    with pytest.raises(Robot2RError) as err:
        parse_spec({'scenario': 'contact_wall', 'duration': 0.5,
                    'samples': {'count': 4, 'seed': 1, 'uniform': {key: term}}})
    assert message in str(err.value) and '\n' not in str(err.value)
