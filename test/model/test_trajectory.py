"""Tests of robot_2r.model.trajectory: the target ellipse of eq. 3.12."""
from __future__ import annotations

import math

import numpy as np
import pytest

from robot_2r.errors import Robot2RError
from robot_2r.model import ArmParameters, Ellipse, target


def random_ellipse(rng):
    return Ellipse(ax=rng.uniform(-1, 1), ay=rng.uniform(-1, 1), f=rng.uniform(0.1, 20),
                   bx=rng.uniform(-1, 1), by=rng.uniform(-1, 1))


def test_velocity_is_derivative_of_position(rng):
    for _ in range(300):
        e = random_ellipse(rng)
        t = rng.uniform(-100, 100)
        h = 1e-6
        dp = (target(t + h, e)[0] - target(t - h, e)[0]) / (2 * h)
        _, v = target(t, e)
        # Truncation ~ h^2 f^3 |A| / 6, rounding ~ eps |p| / h (t up to 100 s).
        np.testing.assert_allclose(v, dp, rtol=0, atol=1e-7 * (1 + e.f ** 3) + 1e-8)


def test_formula_and_table_31_values():
    e = Ellipse()
    assert (e.ax, e.ay, e.f, e.bx, e.by) == (0.3, 0.1, math.pi, 0.0, 0.5)
    # t = 0: p = (0.3 cos 0 + 0, 0.1 sin 0 + 0.5) = (0.3, 0.5); v = (-0.3 pi sin 0,
    # 0.1 pi cos 0) = (0, 0.314159...).
    p, v = target(0.0, e)
    np.testing.assert_allclose(p, (0.3, 0.5), atol=1e-15)
    np.testing.assert_allclose(v, (0.0, 0.1 * math.pi), atol=1e-15)
    # t = 0.5 s: f t = pi/2, p = (0, 0.6), v = (-0.3 pi, 0).
    p, v = target(0.5, e)
    np.testing.assert_allclose(p, (0.0, 0.6), atol=1e-15)
    np.testing.assert_allclose(v, (-0.3 * math.pi, 0.0), atol=1e-15)
    # t = 1 s: f t = pi, p = (-0.3, 0.5), the far left of the ellipse (the wall of the
    # contact scenario is at x = -0.2).
    p, _ = target(1.0, e)
    np.testing.assert_allclose(p, (-0.3, 0.5), atol=1e-15)


def test_period_is_two_pi_over_f(rng):
    for _ in range(50):
        e = random_ellipse(rng)
        t = rng.uniform(0, 10)
        period = 2 * math.pi / e.f
        for a, b in zip(target(t, e), target(t + period, e)):
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_radius_range_table_31_inside_reach():
    # r^2 = 0.09 cos^2 + (0.1 sin + 0.5)^2 = 0.34 + 0.1 s - 0.08 s^2 with s = sin(phase):
    # smallest at s = -1: 0.16 -> r = 0.4 (the point (0, 0.4), on the sample grid);
    # largest at s = 0.1/0.16 = 0.625: 0.34 + 0.0625 - 0.03125 = 0.37125 -> r = 0.60930...
    lo, hi = Ellipse().radius_range()
    assert math.isclose(lo, 0.4, rel_tol=1e-12)
    assert math.isclose(hi, math.sqrt(0.37125), rel_tol=1e-6)
    inner, outer = ArmParameters().reach   # (0, 0.8)
    assert inner < lo < hi < outer


def test_radius_range_matches_dense_sampling(rng):
    for _ in range(20):
        e = random_ellipse(rng)
        ts = np.linspace(0, 2 * math.pi / e.f, 20001)
        # eq. 3.12 evaluated on the dense grid (vectorised; spot-checked against target()).
        x, y = e.ax * np.cos(e.f * ts) + e.bx, e.ay * np.sin(e.f * ts) + e.by
        for k in (0, 777, 12345):
            np.testing.assert_allclose(target(ts[k], e)[0], (x[k], y[k]), atol=1e-15)
        r = np.hypot(x, y)
        lo, hi = e.radius_range()
        # r changes by at most max(|ax|, |ay|) per radian of phase, and each grid's extreme
        # is within half a grid step of the true one: 2 pi / 3600 and 2 pi / 20000.
        bound = max(abs(e.ax), abs(e.ay)) * math.pi * (1 / 3600 + 1 / 20000) + 1e-12
        assert abs(lo - min(r)) <= bound and abs(hi - max(r)) <= bound
        assert lo <= hi


@pytest.mark.parametrize('field', ['ax', 'ay', 'f', 'bx', 'by'])
@pytest.mark.parametrize('value', [float('nan'), float('inf'), 'wide', None, False, '0.3'])
def test_ellipse_rejects_non_finite(field, value):
    with pytest.raises(Robot2RError, match=rf'^{field}: '):
        Ellipse(**{field: value})
