"""Sweep plots a reader can use: axis labels that say what a list parameter's value is,
and a trade-off whose colour and marker are the swept parameters that explain it (the
real sweep of sweepcase.SPEC, and rows whose answer is known)."""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from sweepcase import SPEC

from robot_2r.sweep import plots
from robot_2r.sweep.spec import parse_spec

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'analysis'))
from pngcheck import assert_png  # noqa: E402  (test/analysis's picture check)

K = 'impedance_controller.stiffness'
OBJECT = 'contact_emulator.stiffness'


@pytest.mark.parametrize('key, values, label, ticks', [
    (K, [[300.0, 0.0, 0.0, 300.0], [900.0, 0.0, 0.0, 900.0]],
     'impedance_controller.stiffness: diagonal K11 = K22 (N/m)', ['300', '900']),
    (K, [[300.0, 0.0, 0.0, 300.0], [300.0, 0.0, 0.0, 900.0]], 'impedance_controller.stiffness: K22 (N/m)',
     ['300', '900']),
    ('impedance_controller.damping', [[20.0, 0.0, 0.0, 20.0], [40.0, 0.0, 0.0, 40.0]],
     'impedance_controller.damping: diagonal D11 = D22 (N s/m)', ['20', '40']),
    ('contact_emulator.point', [[-0.2, 0.0], [0.5, 0.0]], 'contact_emulator.point: x (m)', ['-0.2', '0.5']),
    ('plant.torque_limit', [[50.0, 20.0], [80.0, 20.0]], 'plant.torque_limit: joint 1 (N m)', ['50', '80']),
    (OBJECT, [1000.0, 5000.0], 'contact_emulator.stiffness (N/m)', ['1000', '5000']),
    ('contact_emulator.friction', [0.1, 0.3], 'contact_emulator.friction', ['0.1', '0.3']),
    (K, [[600.0, 0.0, 0.0, 300.0], [900.0, 0.0, 0.0, 900.0], [500.0, 50.0, 50.0, 500.0]],
     'impedance_controller.stiffness (N/m)', ['diag(600, 300)', 'diag(900, 900)', '[500 50; 50 500]']),
])
def test_an_axis_label_says_what_the_value_is(key, values, label, ticks):
    got_label, xs, got_ticks = plots.axis(key, values)
    assert (got_label, got_ticks) == (label, ticks)
    assert '[0]' not in got_label and '=[' not in got_label


def rows_of(points, force, error):
    return [{'point': p.id, **p.values, 'status': 'ok', 'contact.peak_force_after_settle_N': f,
             'tracking.rms_after_settle_m': e} for p, f, e in zip(points, force, error)]


def test_the_tradeoff_shows_the_parameters_that_explain_it():
    """The walk's study: the gain swept first, the object's stiffness second. The object's
    stiffness sets the force, so it is the colour; the gain sets the error, the marker."""
    spec = parse_spec({'scenario': 'contact_box', 'duration': 2.0, 'grid': {
        K: [[300.0, 0.0, 0.0, 300.0], [600.0, 0.0, 0.0, 600.0], [900.0, 0.0, 0.0, 900.0]],
        OBJECT: [1000.0, 5000.0, 20000.0],
        'contact_emulator.friction': [0.1, 0.3]}})
    points = spec.points
    force = [p.values[OBJECT] / 100 + p.values['contact_emulator.friction'] for p in points]
    error = [30e-3 - p.values[K][0] * 2e-5 + p.values['contact_emulator.friction'] * 1e-4 for p in points]
    rows = rows_of(points, force, error)
    colour, marker = plots.encodings(spec, rows, force, [e * 1e3 for e in error])
    assert colour[0] == OBJECT and marker[0] == K
    fig = plots.tradeoff_figure(spec, rows)
    try:
        ax, bar = fig.axes
        assert ax.get_xlabel() == 'peak contact force after the transient (N)'
        assert ax.get_ylabel() == 'RMS tracking error after the transient (mm)'
        assert bar.get_ylabel() == 'contact_emulator.stiffness (N/m)'
        legend = ax.get_legend()
        assert legend.get_title().get_text() == 'impedance_controller.stiffness: diagonal K11 = K22 (N/m)'
        assert [t.get_text() for t in legend.get_texts()] == ['300', '600', '900']
        assert len({tuple(c.get_paths()[0].vertices.round(3).ravel()) for c in ax.collections}) == 3
    finally:
        plt.close(fig)


def test_the_real_sweeps_plots(local_sweep):
    """sweepcase's grid: the wall far or in the arm's way sets the force (colour), the gain
    is the marker; every picture is one a reader can look at (looked at, too: a 2 x 2
    grid's heatmaps and the trade-off)."""
    import pyarrow.parquet as pq
    spec = parse_spec(SPEC)
    rows = pq.read_table(local_sweep.out / 'results.parquet').to_pylist()
    fig = plots.tradeoff_figure(spec, rows)
    try:
        ax, bar = fig.axes
        assert bar.get_ylabel() == 'contact_emulator.point: x (m)'
        assert ax.get_legend().get_title().get_text() == \
            'impedance_controller.stiffness: diagonal K11 = K22 (N/m)'
    finally:
        plt.close(fig)
    for png in (local_sweep.out / 'plots').glob('*.png'):
        assert_png(png)
    # 0.4 s runs end inside the 1 s transient: whole-run figures, and no after-settle pictures
    assert ax.get_xlabel() == 'peak contact force, whole run (N)'
    names = {p.name for p in (local_sweep.out / 'plots').glob('*.png')}
    assert 'tradeoff.png' in names and 'contact.peak_force_after_settle_N.png' not in names


def test_worked_examples():
    import doctest
    result = doctest.testmod(plots, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
