"""Every picture is produced from bags and is a valid PNG (or GIF) of sensible size."""
from __future__ import annotations

import numpy as np
import pytest
from pngcheck import assert_gif, assert_png

from robot_2r.analysis import figures
from robot_2r.analysis.bag import load_run
from robot_2r.errors import Robot2RError


@pytest.fixture(scope='module')
def runs(sim_bags):
    return {name: load_run(bag) for name, bag in sim_bags.items()}


@pytest.mark.parametrize('contact', ['contact_wall', 'contact_box', 'contact_disk'])
def test_fig_3_3c_with_each_object(tmp_path, runs, contact):
    path = figures.trajectories(runs['free'], runs[contact], tmp_path / f'{contact}.png')
    w, h = assert_png(path)
    assert w > h     # the ellipse and the reach from (0.8, 0): wider than tall


def test_fig_3_3c_with_one_run_only(tmp_path, runs):
    assert_png(figures.trajectories(runs['free'], None, tmp_path / 'free.png'))
    assert_png(figures.trajectories(None, runs['contact_wall'], tmp_path / 'wall.png'))
    with pytest.raises(Robot2RError):
        figures.trajectories(None, None, tmp_path / 'none.png')


@pytest.mark.parametrize('name', ['free', 'contact_wall'])
def test_time_series_figures(tmp_path, runs, name):
    run = runs[name]
    assert_png(figures.tracking_error(run, tmp_path / 'err.png'))
    assert_png(figures.torques(run, tmp_path / 'torques.png'))
    if run.has_contact:
        assert_png(figures.contact(run, tmp_path / 'contact.png'))
    else:
        with pytest.raises(Robot2RError, match='no contact'):
            figures.contact(run, tmp_path / 'contact.png')


def test_animation(tmp_path, runs):
    run = runs['contact_wall']
    path = figures.animate(run, tmp_path / 'arm.gif', fps=25, seconds=1.0)
    assert_gif(path, frames=26)      # 0, 40, ..., 1000 ms


def test_half_plane_clipping():
    poly = figures._clip_half_plane((-1, 1, -1, 1), (-0.2, 0.0), (1.0, 0.0))
    xs = sorted(set(np.round(poly[:, 0], 12)))
    assert xs == [-1.0, -0.2] and len(poly) == 4
    tilted = figures._clip_half_plane((0, 1, 0, 1), (0.5, 0.5), (1.0, 1.0))
    assert len(tilted) == 3       # the lower-left triangle
