"""Tests of the pure contact module: geometry, the penalty force law, passivity, config."""
from __future__ import annotations

import math
import subprocess
import sys
import timeit

import numpy as np
import pytest

from robot_2r.errors import Robot2RError
from robot_2r.model.contact import (Box, ContactParameters, ContactResult, Disk, HalfPlane,
                                    contact_force, contact_potential_energy, shape_from_config,
                                    signed_distance)

WALL = HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0))   # the default scenario's wall
BOX = Box(center=(0.1, 0.6), half_extents=(0.2, 0.05))
DISK = Disk(center=(-0.1, 0.5), radius=0.15)
TILTED = HalfPlane(point=(0.1, -0.3), normal=(1.0, 2.0))
SHAPES = [WALL, TILTED, BOX, DISK]
SHAPE_IDS = ['wall', 'tilted', 'box', 'disk']
PARAMS = ContactParameters()


def _sample_points(shape, rng, n, side):
    """Random points (n, 2) strictly outside (side > 0) or inside (side < 0) the shape,
    within about 0.3 m of its surface."""
    points = []
    while len(points) < n:
        p = rng.uniform(-0.6, 0.9, size=2)
        d, _ = signed_distance(p, shape)
        if side * d > 1e-9 and abs(d) < 0.3:
            points.append(p)
    return np.array(points)


# ----------------------------------------------------------------------------- geometry

def test_half_plane_distance_and_normal():
    d, n = signed_distance((0.3, 5.0), WALL)
    assert d == pytest.approx(0.5) and n.tolist() == [1.0, 0.0]
    d, n = signed_distance((-0.25, -1.0), WALL)
    assert d == pytest.approx(-0.05) and n.tolist() == [1.0, 0.0]
    d, _ = signed_distance((-0.2, 0.7), WALL)
    assert d == 0.0
    # The tilted wall: normal stored normalised, distance along it.
    assert TILTED.normal == pytest.approx((1 / math.sqrt(5), 2 / math.sqrt(5)))
    d, n = signed_distance((0.1 + 1.0, -0.3 + 2.0), TILTED)
    assert d == pytest.approx(math.sqrt(5)) and np.linalg.norm(n) == pytest.approx(1.0)
    d, _ = signed_distance((0.1 + 2.0, -0.3 - 1.0), TILTED)   # along the face
    assert d == pytest.approx(0.0, abs=1e-15)


def test_default_wall_is_clear_of_start_pose_and_crossed_by_target():
    assert signed_distance((0.8, 0.0), WALL)[0] == pytest.approx(1.0)   # q = (0, 0)
    assert signed_distance((-0.3, 0.5), WALL)[0] == pytest.approx(-0.1)  # ellipse's far left


@pytest.mark.parametrize('p, dist, normal', [
    # outside, facing each edge (centre (0.1, 0.6), half extents (0.2, 0.05))
    ((0.5, 0.6), 0.2, (1.0, 0.0)),
    ((-0.3, 0.62), 0.2, (-1.0, 0.0)),
    ((0.0, 0.75), 0.1, (0.0, 1.0)),
    ((0.25, 0.5), 0.05, (0.0, -1.0)),
    # outside, nearest a corner: (0.3, 0.65) + (0.03, 0.04)
    ((0.33, 0.69), 0.05, (0.6, 0.8)),
    ((-0.13, 0.51), 0.05, (-0.6, -0.8)),
    # on a face, on a corner (a tie goes to x)
    ((0.3, 0.6), 0.0, (1.0, 0.0)),
    ((0.2, 0.65), 0.0, (0.0, 1.0)),
    ((-0.1, 0.55), 0.0, (-1.0, 0.0)),
    # inside: the face of least penetration
    ((0.28, 0.6), -0.02, (1.0, 0.0)),
    ((0.0, 0.64), -0.01, (0.0, 1.0)),
    ((0.0, 0.56), -0.01, (0.0, -1.0)),
    ((-0.09, 0.6), -0.01, (-1.0, 0.0)),
    ((0.1, 0.6), -0.05, (0.0, 1.0)),   # at the centre: the short half extent, + face
])
def test_box_distance_and_normal(p, dist, normal):
    d, n = signed_distance(p, BOX)
    assert d == pytest.approx(dist, abs=1e-12)
    assert n == pytest.approx(normal, abs=1e-12)


def test_box_tie_on_diagonal_goes_to_x():
    square = Box(center=(0.0, 0.0), half_extents=(0.1, 0.1))
    d, n = signed_distance((-0.05, 0.05), square)
    assert d == pytest.approx(-0.05) and n.tolist() == [-1.0, 0.0]
    d, n = signed_distance((0.0, 0.0), square)
    assert d == pytest.approx(-0.1) and n.tolist() == [1.0, 0.0]
    dyadic = Box(center=(0.5, 0.25), half_extents=(0.25, 0.125))   # exact in binary
    for corner, normal in [((0.75, 0.375), [1.0, 0.0]), ((0.25, 0.125), [-1.0, 0.0])]:
        d, n = signed_distance(corner, dyadic)
        assert d == 0.0 and n.tolist() == normal


@pytest.mark.parametrize('p, dist, normal', [
    ((0.2, 0.5), 0.15, (1.0, 0.0)),
    ((-0.1, 0.2), 0.15, (0.0, -1.0)),
    ((-0.1 + 0.09, 0.5 - 0.12), 0.0, (0.6, -0.8)),   # on the circle
    ((-0.1 - 0.06, 0.5 + 0.08), -0.05, (-0.6, 0.8)),
    ((-0.1, 0.5), -0.15, (1.0, 0.0)),                 # the centre: fixed normal +x
])
def test_disk_distance_and_normal(p, dist, normal):
    d, n = signed_distance(p, DISK)
    assert d == pytest.approx(dist, abs=1e-12)
    assert n == pytest.approx(normal, abs=1e-12)


def _on_medial_axis(p, shape, eps=1e-4):
    """True near the points where the signed distance is not differentiable."""
    if isinstance(shape, Disk):
        return math.hypot(p[0] - shape.center[0], p[1] - shape.center[1]) < eps
    if isinstance(shape, Box):
        rx, ry = p[0] - shape.center[0], p[1] - shape.center[1]
        qx, qy = abs(rx) - shape.half_extents[0], abs(ry) - shape.half_extents[1]
        inside = qx < eps and qy < eps
        return inside and (abs(qx - qy) < eps or abs(rx) < eps or abs(ry) < eps)
    return False


@pytest.mark.parametrize('shape', SHAPES, ids=SHAPE_IDS)
def test_normal_is_gradient_of_signed_distance(shape):
    rng = np.random.default_rng(7)
    h = 1e-7
    checked = 0
    for p in np.concatenate([_sample_points(shape, rng, 200, +1),
                             _sample_points(shape, rng, 200, -1)]):
        if _on_medial_axis(p, shape):
            continue
        _, n = signed_distance(p, shape)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-12)
        grad = [(signed_distance(p + h * e, shape)[0] - signed_distance(p - h * e, shape)[0])
                / (2 * h) for e in np.eye(2)]
        assert grad == pytest.approx(n.tolist(), abs=1e-6), p
        checked += 1
    assert checked > 350


@pytest.mark.parametrize('shape', SHAPES, ids=SHAPE_IDS)
def test_distance_is_one_lipschitz_and_normal_points_to_surface(shape):
    # Moving from p by -d * n lands on the surface (away from the medial axis).
    rng = np.random.default_rng(11)
    for p in np.concatenate([_sample_points(shape, rng, 100, +1),
                             _sample_points(shape, rng, 100, -1)]):
        if _on_medial_axis(p, shape, eps=1e-3):
            continue
        d, n = signed_distance(p, shape)
        assert signed_distance(p - d * n, shape)[0] == pytest.approx(0.0, abs=1e-12)
        q = p + rng.normal(size=2) * 0.01
        assert abs(signed_distance(q, shape)[0] - d) <= np.linalg.norm(q - p) + 1e-12


def test_signed_distance_rejects_unknown_shape():
    with pytest.raises(Robot2RError, match='shape'):
        signed_distance((0.0, 0.0), object())


# ----------------------------------------------------------------------- shape validation

@pytest.mark.parametrize('build, field', [
    (lambda: HalfPlane(point=(0.0, 0.0), normal=(0.0, 0.0)), 'normal'),
    (lambda: HalfPlane(point=(0.0, float('nan')), normal=(1.0, 0.0)), 'point'),
    (lambda: HalfPlane(point=(0.0, 0.0, 0.0), normal=(1.0, 0.0)), 'point'),
    (lambda: HalfPlane(point=(0.0, 0.0), normal=(1.0, float('inf'))), 'normal'),
    (lambda: HalfPlane(point='ab', normal=(1.0, 0.0)), 'point'),
    (lambda: Box(center=(0.0, 0.0), half_extents=(0.1, 0.0)), 'half_extents'),
    (lambda: Box(center=(0.0, 0.0), half_extents=(-0.1, 0.2)), 'half_extents'),
    (lambda: Box(center=(0.0,), half_extents=(0.1, 0.1)), 'center'),
    (lambda: Box(center=(0.0, 'x'), half_extents=(0.1, 0.1)), 'center'),
    (lambda: Disk(center=(0.0, 0.0), radius=0.0), 'radius'),
    (lambda: Disk(center=(0.0, 0.0), radius=-1.0), 'radius'),
    (lambda: Disk(center=(0.0, 0.0), radius=float('nan')), 'radius'),
    (lambda: Disk(center=None, radius=1.0), 'center'),
])
def test_shape_validation_names_the_field(build, field):
    with pytest.raises(Robot2RError, match=field):
        build()


def test_shapes_store_float_tuples_and_are_frozen():
    box = Box(center=[0, 1], half_extents=np.array([0.5, 0.25]))
    assert box.center == (0.0, 1.0) and box.half_extents == (0.5, 0.25)
    assert all(type(x) is float for x in box.center + box.half_extents)
    with pytest.raises(AttributeError):
        box.center = (1.0, 1.0)
    assert HalfPlane(point=(0, 0), normal=(0, -3)).normal == (0.0, -1.0)


# ------------------------------------------------------------------ contact parameters

def test_contact_parameter_defaults():
    p = ContactParameters()
    assert (p.stiffness, p.damping, p.friction, p.slip_velocity, p.damping_depth) == \
        (1e4, 30.0, 0.3, 1e-3, 1e-3)
    assert ContactParameters(stiffness=0, damping=0, friction=0).stiffness == 0.0


@pytest.mark.parametrize('field, value', [
    ('stiffness', -1.0), ('damping', -0.1), ('friction', -0.3),
    ('slip_velocity', 0.0), ('slip_velocity', -1e-3), ('damping_depth', 0.0),
    ('stiffness', float('inf')), ('damping', float('nan')), ('friction', 'lots'),
    ('damping_depth', None), ('slip_velocity', True),
])
def test_contact_parameter_validation_names_the_field(field, value):
    with pytest.raises(Robot2RError, match=field):
        ContactParameters(**{field: value})


# ------------------------------------------------------------------------- the force law

@pytest.mark.parametrize('shape', SHAPES, ids=SHAPE_IDS)
def test_no_force_out_of_contact(shape):
    rng = np.random.default_rng(1)
    for p in _sample_points(shape, rng, 300, +1):
        v = rng.normal(scale=5.0, size=2)
        r = contact_force(p, v, shape, PARAMS)
        assert isinstance(r, ContactResult)
        assert not r.in_contact
        assert r.force.tolist() == [0.0, 0.0]
        assert r.normal_force == 0.0 and r.tangential_force == 0.0 and r.penetration == 0.0
        assert r.distance > 0.0


def test_on_the_surface_in_contact_with_zero_force():
    r = contact_force((-0.2, 0.4), (-3.0, 2.0), WALL, PARAMS)
    assert r.in_contact and r.distance == 0.0 and r.penetration == 0.0
    assert r.force.tolist() == [0.0, 0.0] and r.normal_force == 0.0


def test_result_fields_are_consistent():
    rng = np.random.default_rng(2)
    for shape in SHAPES:
        for p in _sample_points(shape, rng, 100, -1):
            v = rng.normal(scale=0.5, size=2)
            r = contact_force(p, v, shape, PARAMS)
            d, n = signed_distance(p, shape)
            assert r.in_contact and r.distance == d and r.penetration == -d
            assert r.normal.tolist() == n.tolist()
            t = r.tangent
            assert float(t @ n) == pytest.approx(0.0, abs=1e-15)
            assert r.force == pytest.approx(r.normal_force * n + r.tangential_force * t,
                                            abs=1e-9)
            assert float(r.force @ n) == pytest.approx(r.normal_force, abs=1e-9)


@pytest.mark.parametrize('speed', [0.01, 0.1, 1.0, 5.0])
def test_force_continuous_through_first_touch(speed):
    # Tip crossing the wall face at a fixed approach speed, while sliding along it.
    k, d, h, mu = PARAMS.stiffness, PARAMS.damping, PARAMS.damping_depth, PARAMS.friction
    depths = np.linspace(-1e-6, 1e-6, 2001)
    step = depths[1] - depths[0]
    v = (-speed, 0.2)
    forces = np.array([contact_force((-0.2 - delta, 0.4), v, WALL, PARAMS).force
                       for delta in depths])
    normal = forces[:, 0]
    assert np.all(normal[depths <= 0] == 0.0)
    # dFn/d delta = k + d delta_dot s'(delta) with s' <= 1.5 / h, and here (delta <= 1e-6)
    # s' <= 6 delta / h^2: the jump per step exceeds k * step only by a tiny amount.
    slope = k + d * speed * 6.0 * 1e-6 / h ** 2
    jumps = np.abs(np.diff(normal))
    assert jumps.max() <= slope * step * (1 + 1e-9) + 1e-15
    assert np.abs(np.diff(forces, axis=0)).max() <= math.hypot(1, mu) * slope * step + 1e-15
    if speed <= 0.1:   # the brief's bound: no jump larger than k * step plus tiny
        assert jumps.max() <= k * step * 1.002
    # The force right after touch is that of the spring plus a vanishing damping term.
    first = contact_force((-0.2 - 1e-9, 0.4), v, WALL, PARAMS).normal_force
    assert first <= k * 1e-9 * (1 + 1e-3) + 1e-12


def test_damping_ramp_is_smooth_and_complete():
    k, d, h = PARAMS.stiffness, PARAMS.damping, PARAMS.damping_depth
    rate = 0.2   # m/s into the wall
    for delta, ramp in [(0.0, 0.0), (0.25 * h, 0.15625), (0.5 * h, 0.5), (h, 1.0),
                        (3 * h, 1.0)]:
        fn = contact_force((-0.2 - delta, 0.0), (-rate, 0.0), WALL, PARAMS).normal_force
        assert fn == pytest.approx(k * delta + ramp * d * rate, abs=1e-12)
    # C1 at delta = h: one-sided slopes agree.
    eps = 1e-9
    f = [contact_force((-0.2 - x, 0.0), (-rate, 0.0), WALL, PARAMS).normal_force
         for x in (h - eps, h, h + eps)]
    assert (f[1] - f[0]) / eps == pytest.approx((f[2] - f[1]) / eps, rel=1e-4)


@pytest.mark.parametrize('shape', SHAPES, ids=SHAPE_IDS)
def test_never_pulls(shape):
    rng = np.random.default_rng(3)
    clamped = 0
    for p in _sample_points(shape, rng, 400, -1):
        _, n = signed_distance(p, shape)
        v = n * rng.uniform(0.0, 100.0) + rng.normal(scale=2.0, size=2)  # leaving fast
        r = contact_force(p, v, shape, PARAMS)
        assert r.normal_force >= 0.0
        assert float(r.force @ n) >= -1e-12
        if r.normal_force == 0.0:
            clamped += 1
            assert r.force.tolist() == [0.0, 0.0]
    assert clamped > 0   # the clamp was exercised
    # 0.1 mm deep and leaving at 50 m/s: the damper would pull; the clamp gives zero.
    p = _sample_points(shape, rng, 1, -1)[0]
    d0, n = signed_distance(p, shape)
    r = contact_force(p - (d0 + 1e-4) * n, 50.0 * n, shape, PARAMS)
    assert r.in_contact and r.normal_force == 0.0 and r.force.tolist() == [0.0, 0.0]


@pytest.mark.parametrize('shape', SHAPES, ids=SHAPE_IDS)
def test_friction_opposes_sliding_and_is_bounded(shape):
    rng = np.random.default_rng(4)
    params = ContactParameters(friction=0.7, slip_velocity=0.01)
    for p in _sample_points(shape, rng, 400, -1):
        v = rng.normal(scale=rng.choice([1e-4, 1e-2, 1.0]), size=2)
        r = contact_force(p, v, shape, params)
        v_t = float(v @ r.tangent)
        assert r.tangential_force * v_t <= 0.0
        assert abs(r.tangential_force) <= params.friction * r.normal_force * (1 + 1e-12)
        assert float(r.force @ v) <= r.normal_force * float(v @ r.normal) + 1e-12


def test_friction_regularisation_values():
    # Fn = k * 0.002 = 20 N at rest in the normal direction; v_s = 1e-3 m/s.
    mu, vs = PARAMS.friction, PARAMS.slip_velocity
    for v_t in (0.0, 1e-4, 1e-3, 0.1, -0.1, 10.0):
        r = contact_force((-0.202, 0.0), (0.0, v_t), WALL, PARAMS)
        assert r.normal_force == pytest.approx(20.0)
        assert r.tangential_force == pytest.approx(-mu * 20.0 * v_t / math.hypot(v_t, vs))
    # Sliding fast: the Coulomb force mu Fn opposing the motion (+y slide -> -y force).
    r = contact_force((-0.202, 0.0), (0.0, 10.0), WALL, PARAMS)
    assert r.force[1] == pytest.approx(-mu * 20.0, rel=1e-6)
    assert contact_force((-0.202, 0.0), (0.0, 0.0), WALL, PARAMS).tangential_force == 0.0


@pytest.mark.parametrize('q1', [0.0, 0.7, -2.1])
@pytest.mark.parametrize('slide', [0.0, 0.2, -3.0])
def test_friction_cap_at_the_singularity_along_the_arm_is_no_cap(q1, slide):
    """q2 = 0 and the tangent along the arm: J M^-1 J^T gives no mobility along t (infinite
    effective mass; exactly 0 at q1 = 0, rounding elsewhere), so a held friction force cannot
    reverse the sliding and is the regularised law alone: finite, |Ft| < mu Fn, no division
    by zero. ``slide`` is the velocity along the arm (m/s, 0 for a state the arm can reach)."""
    from robot_2r.model.arm import ArmParameters, end_effector_mobility, forward_kinematics
    arm = ArmParameters()
    q = (q1, 0.0)
    mob = end_effector_mobility(q, arm)
    along = np.array((math.cos(q1), math.sin(q1)))            # the arm's direction
    normal = (along[1], -along[0])                            # tangent (-n_y, n_x) = along
    tip = forward_kinematics(q, arm)
    wall = HalfPlane(point=tuple(tip + 0.002 * np.array(normal)), normal=normal)  # 2 mm in
    v = slide * along - 0.05 * np.array(normal)               # pressing in at 0.05 m/s
    r = contact_force(tip, v, wall, PARAMS, mobility=mob, dt=1e-3)
    free = contact_force(tip, v, wall, PARAMS)
    assert np.allclose(r.tangent, along, atol=1e-15)
    assert np.all(np.isfinite(r.force)) and math.isfinite(r.tangential_force)
    assert r.normal_force == free.normal_force > 0.0
    assert r.tangential_force == free.tangential_force          # not capped
    assert abs(r.tangential_force) < PARAMS.friction * r.normal_force


def test_friction_cap_ignores_a_mobility_rounded_below_zero():
    """t^T mobility t is never negative; computed a hair below zero it means the same as 0
    (no cap), not a negative cap that would flip and inflate the force."""
    mob = np.array(((1.5, 0.0), (0.0, -1e-20)))               # WALL: t = (0, 1)
    r = contact_force((-0.202, 0.0), (-0.01, 0.3), WALL, PARAMS, mobility=mob, dt=1e-3)
    free = contact_force((-0.202, 0.0), (-0.01, 0.3), WALL, PARAMS)
    assert r.tangential_force == free.tangential_force
    assert abs(r.tangential_force) < PARAMS.friction * r.normal_force
    # near the singularity the cap does not bind either: it grows as 1 / q2
    from robot_2r.model.arm import ArmParameters, end_effector_mobility
    mob = end_effector_mobility((math.pi / 2, 1e-6), ArmParameters())   # arm along +y
    r = contact_force((-0.202, 0.0), (-0.01, 0.3), WALL, PARAMS, mobility=mob, dt=1e-3)
    assert r.tangential_force == free.tangential_force


@pytest.mark.parametrize('push', [0.5, 10.0, 40.0])
def test_static_penetration_is_force_over_stiffness(push):
    k = PARAMS.stiffness
    # Equilibrium: at rest and delta = F/k the contact answers exactly F.
    r = contact_force((-0.2 - push / k, 0.3), (0.0, 0.0), WALL, PARAMS)
    assert r.normal_force == pytest.approx(push, rel=1e-12)
    assert r.penetration == pytest.approx(push / k, rel=1e-9)
    # Dynamics: a 1 kg point pushed into the wall by F settles at delta = F/k. The point
    # has its own viscous damping c (as the controller's D gives the arm's tip): for a
    # light push (delta << damping_depth) the contact's own damping is ramped out.
    x, v, m, c, dt = -0.2, 0.0, 1.0, 20.0, 1e-4

    def acc(x_, v_):
        return (contact_force((x_, 0.3), (v_, 0.0), WALL, PARAMS).force[0] - push
                - c * v_) / m
    for _ in range(15000):   # 1.5 s, the contact's decay time is about 0.07 s
        k1x, k1v = v, acc(x, v)
        k2x, k2v = v + 0.5 * dt * k1v, acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k3x, k3v = v + 0.5 * dt * k2v, acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k4x, k4v = v + dt * k3v, acc(x + dt * k3x, v + dt * k3v)
        x += dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v += dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    assert -0.2 - x == pytest.approx(push / k, rel=1e-6)
    assert abs(v) < 1e-8


def test_rejects_non_finite_state():
    with pytest.raises(Robot2RError, match='p'):
        contact_force((float('nan'), 0.0), (0.0, 0.0), WALL, PARAMS)
    with pytest.raises(Robot2RError, match='v'):
        contact_force((0.0, 0.0), (0.0, float('inf')), WALL, PARAMS)


# --------------------------------------------------------------------- energy, passivity

def test_contact_potential_energy():
    assert contact_potential_energy(0.0, PARAMS) == 0.0
    assert contact_potential_energy(-0.01, PARAMS) == 0.0
    assert contact_potential_energy(0.003, PARAMS) == pytest.approx(0.5 * 1e4 * 9e-6)
    # Its derivative is the spring force k delta.
    h = 1e-8
    for delta in (1e-4, 2e-3):
        de = (contact_potential_energy(delta + h, PARAMS)
              - contact_potential_energy(delta - h, PARAMS)) / (2 * h)
        assert de == pytest.approx(PARAMS.stiffness * delta, rel=1e-5)


# Energy the integrator may appear to create in one step, relative to the initial energy.
# RK4 is exact to O(dt^5) where the force is smooth; at its kinks (first touch, the clamp
# engaging and releasing) a step errs by about 1e-8 E0 at dt = 2e-5 s, while the damper
# removes about 3e-4 E0 per step in contact. A contact that gave energy back would show
# increases of that order, far above this bound.
ENERGY_TOL = 2e-7


def _bounce(shape, p0, v0, params, mass=1.0, dt=2e-5, t_max=0.5):
    """Integrate a free point mass (RK4) against ``shape`` through one approach, press and
    release; return the energy after each step (0.5 m |v|^2 + 0.5 k delta^2, J), the final
    position and velocity, and whether it touched."""
    p, v = np.array(p0, float), np.array(v0, float)

    def acc(p_, v_):
        return contact_force(p_, v_, shape, params).force / mass

    def energy(p_, v_):
        delta = -signed_distance(p_, shape)[0]
        return 0.5 * mass * float(v_ @ v_) + contact_potential_energy(delta, params)
    energies = [energy(p, v)]
    touched = False
    for _ in range(int(t_max / dt)):
        k1p, k1v = v, acc(p, v)
        k2p, k2v = v + 0.5 * dt * k1v, acc(p + 0.5 * dt * k1p, v + 0.5 * dt * k1v)
        k3p, k3v = v + 0.5 * dt * k2v, acc(p + 0.5 * dt * k2p, v + 0.5 * dt * k2v)
        k4p, k4v = v + dt * k3v, acc(p + dt * k3p, v + dt * k3v)
        p = p + dt / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        energies.append(energy(p, v))
        d = signed_distance(p, shape)[0]
        touched = touched or d < 0
        if touched and d > 2e-3:     # released and clear again: the cycle is closed
            break
    return np.array(energies), p, v, touched


@pytest.mark.parametrize('speed', [0.05, 0.5, 3.0])
def test_wall_bounce_is_passive_1dof(speed):
    # Head-on: a 1-DOF mass approaching the wall, pressing in, released by the spring.
    energies, p, v, touched = _bounce(WALL, (-0.199, 0.0), (-speed, 0.0), PARAMS)
    assert touched and v[0] > 0.0 and p[0] > -0.2          # came back out
    increases = np.diff(energies)
    assert increases.max() <= ENERGY_TOL * energies[0]     # never gains energy
    assert increases[increases > 0].sum() <= ENERGY_TOL * energies[0]
    assert energies[-1] < energies[0]                      # and the damper took some
    restitution = v[0] / speed
    assert 0.0 < restitution < 1.0


@pytest.mark.parametrize('shape, p0, v0', [
    (WALL, (-0.199, 0.0), (-0.4, 0.3)),
    (TILTED, (0.1 + 0.002, -0.3), (-0.3, -0.6)),
    (DISK, (-0.1 + 0.151, 0.5), (-0.5, 0.2)),
    (BOX, (0.1, 0.6 + 0.051), (0.3, -0.4)),
], ids=['wall', 'tilted', 'disk', 'box'])
def test_sliding_bounce_is_passive(shape, p0, v0):
    # Oblique impacts: damping and friction both at work, total energy never grows.
    energies, p, v, touched = _bounce(shape, p0, v0, PARAMS)
    assert touched and signed_distance(p, shape)[0] > 0
    assert np.diff(energies).max() <= ENERGY_TOL * energies[0]
    assert energies[-1] < 0.99 * energies[0]


def test_friction_alone_dissipates():
    # Without damping the normal bounce is elastic; friction must still take energy.
    params = ContactParameters(damping=0.0, friction=0.5)
    energies, _, v, _ = _bounce(WALL, (-0.199, 0.0), (-0.3, 0.4), params)
    assert np.diff(energies).max() <= ENERGY_TOL * energies[0]
    assert v[0] == pytest.approx(0.3, rel=1e-4)        # normal speed restored
    assert 0.0 < v[1] < 0.4                             # sliding slowed down


# ------------------------------------------------------------------------ configuration

def test_shape_from_config_builds_each_kind():
    assert shape_from_config('half_plane', point=[-0.2, 0.0], normal=[1, 0]) == WALL
    assert shape_from_config('box', center=[0.1, 0.6], half_extents=[0.2, 0.05]) == BOX
    assert shape_from_config('disk', center=(-0.1, 0.5), radius=0.15) == DISK


@pytest.mark.parametrize('kind, config, named', [
    ('wall', {'point': (0, 0), 'normal': (1, 0)}, 'kind'),
    ('', {}, 'kind'),
    (None, {}, 'kind'),
    ('Disk', {'center': (0, 0), 'radius': 1.0}, 'kind'),
    ('disk', {'center': (0, 0), 'radius': 1.0, 'colour': 'red'}, 'colour'),
    ('disk', {'center': (0, 0)}, 'radius'),
    ('box', {'center': (0, 0)}, 'half_extents'),
    ('half_plane', {'point': (0, 0), 'normal': (0, 0)}, 'normal'),
    ('box', {'center': (0, 0), 'half_extents': (0.1, -1)}, 'half_extents'),
    ('disk', {'center': (0, 0, 0), 'radius': 1.0}, 'center'),
])
def test_shape_from_config_errors_name_the_culprit(kind, config, named):
    with pytest.raises(Robot2RError, match=named):
        shape_from_config(kind, **config)


# ---------------------------------------------------------------------- purity and speed

def test_module_imports_no_ros():
    code = ('import sys, robot_2r.model.contact; '
            'sys.exit(1 if any(m.split(".")[0] == "rclpy" for m in sys.modules) else 0)')
    assert subprocess.run([sys.executable, '-c', code], check=False).returncode == 0


def test_contact_force_is_fast():
    p, v = np.array((-0.201, 0.4)), np.array((-0.1, 0.5))
    n = 2000
    best = min(timeit.repeat(lambda: contact_force(p, v, WALL, PARAMS), number=n,
                             repeat=5)) / n
    assert best < 25e-6, f'{best * 1e6:.1f} us per call'
