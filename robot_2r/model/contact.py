"""Penalty-based contact of point C with an external object (chapter 3, Fig. 3.3b).

Frames and units: every position is in the base frame ``base`` (m), velocities in m/s,
forces in N on point C, energies in J. Pure numpy and ``math``: no ROS import.

Shapes (immutable, validated on construction):

* :class:`HalfPlane` -- a wall: a ``point`` on its face and the outward unit ``normal``;
  the object occupies the side opposite the normal.
* :class:`Box` -- an axis-aligned rectangle, ``center`` and positive ``half_extents``.
* :class:`Disk` -- ``center`` and positive ``radius``.

:func:`signed_distance` gives the distance of a point to the object's surface (> 0 outside,
< 0 inside) and the outward unit normal at the closest surface point. The penetration is
``delta = max(0, -distance)`` and its rate ``delta_dot = -(v . n)``.

The force law of :func:`contact_force` (``k`` stiffness, ``d`` damping, ``mu`` friction,
``v_s`` slip velocity, ``h`` damping depth, all in :class:`ContactParameters`)::

    s(delta) = 3 x^2 - 2 x^3,  x = min(delta / h, 1)       C1 ramp of the damping term
    Fn       = max(0, k delta + s(delta) d delta_dot)      normal force, never pulls
    t        = (-n_y, n_x)                                 tangent: n turned by +90 degrees
    v_t      = v . t                                       sliding velocity
    Ft       = -mu Fn v_t / sqrt(v_t^2 + v_s^2)            regularised Coulomb friction
    F        = Fn n + Ft t                                 force on point C

Properties (tested in ``test/model/test_contact.py``): F = 0 exactly out of contact;
Fn -> 0 as delta -> 0+ (the spring starts at 0 and ``s(0) = s'(0) = 0``, so there is no
impulse at first touch even at speed); Fn >= 0; ``Ft v_t <= 0`` and ``|Ft| <= mu Fn``
(strictly below ``mu Fn`` whenever Fn > 0: the regularisation tends to the Coulomb bound
for ``|v_t| >> v_s`` and never reaches it); at rest a push F gives delta = F / k. The
contact is passive: with the stored energy ``0.5 k delta^2`` (:func:`contact_potential_energy`)
the rate of change of kinetic plus stored energy it causes is
``F . v + k delta delta_dot = -s d delta_dot^2 + Ft v_t <= 0`` (while the clamp is active
Fn = Ft = 0 and the point is withdrawing, so it is ``k delta delta_dot < 0``): the contact
only ever dissipates.

Worked example: the default wall (face x = -0.2 m), the tip 1 mm inside and at rest; the
1 mm depth equals the default damping depth, and only the spring acts: 1e4 * 1e-3 = 10 N
along +x.

>>> wall = HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0))
>>> r = contact_force((-0.201, 0.3), (0.0, 0.0), wall, ContactParameters())
>>> r.in_contact, round(r.penetration, 12), np.round(r.force, 9).tolist()
(True, 0.001, [10.0, 0.0])
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot_2r.errors import Robot2RError
from robot_2r.model.arm import finite_float_fields
from robot_2r.model.arm import finite_number as _number

Vector = NDArray[np.float64]


def _pair(name: str, value: Any) -> tuple[float, float]:
    """``value`` as a pair of finite floats, or a Robot2RError naming ``name``."""
    if isinstance(value, (str, bytes)):
        raise Robot2RError(f'{name}: expected two numbers, got {value!r}')
    try:
        items = list(value)
    except TypeError as err:
        raise Robot2RError(f'{name}: expected two numbers, got {value!r}') from err
    if len(items) != 2:
        raise Robot2RError(f'{name}: expected two numbers, got {value!r}')
    return _number(f'{name}[0]', items[0]), _number(f'{name}[1]', items[1])


@dataclass(frozen=True)
class HalfPlane:
    """A wall: the line through ``point`` (m, base frame) normal to ``normal``.

    The object occupies the side opposite the outward ``normal``; the normal is stored
    normalised (a zero normal is an error).

    >>> HalfPlane(point=(-0.2, 0), normal=(2, 0))
    HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0))
    """

    point: tuple[float, float]    # m, a point on the face, base frame
    normal: tuple[float, float]   # outward normal (unitless), normalised on construction

    def __post_init__(self) -> None:
        object.__setattr__(self, 'point', _pair('point', self.point))
        nx, ny = _pair('normal', self.normal)
        norm = math.hypot(nx, ny)
        if norm == 0.0:
            raise Robot2RError(f'normal: must be non-zero, got {self.normal!r}')
        object.__setattr__(self, 'normal', (nx / norm, ny / norm))


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangle: ``center`` (m, base frame) and ``half_extents`` (m, > 0)."""

    center: tuple[float, float]        # m, base frame
    half_extents: tuple[float, float]  # m, half width along x and half height along y

    def __post_init__(self) -> None:
        object.__setattr__(self, 'center', _pair('center', self.center))
        hx, hy = _pair('half_extents', self.half_extents)
        if hx <= 0.0 or hy <= 0.0:
            raise Robot2RError(f'half_extents: must be positive, got {self.half_extents!r}')
        object.__setattr__(self, 'half_extents', (hx, hy))


@dataclass(frozen=True)
class Disk:
    """A disk: ``center`` (m, base frame) and ``radius`` (m, > 0)."""

    center: tuple[float, float]   # m, base frame
    radius: float                 # m

    def __post_init__(self) -> None:
        object.__setattr__(self, 'center', _pair('center', self.center))
        radius = _number('radius', self.radius)
        if radius <= 0.0:
            raise Robot2RError(f'radius: must be positive, got {self.radius!r}')
        object.__setattr__(self, 'radius', radius)


Shape = HalfPlane | Box | Disk


def signed_distance_floats(px: float, py: float, shape: Shape) -> tuple[float, float, float]:
    """:func:`signed_distance` of the point (px, py) (m, base frame) as plain floats: the
    signed distance (m) and the outward unit normal (nx, ny), the same bits."""
    if type(shape) is HalfPlane:
        nx, ny = shape.normal
        ox, oy = shape.point
        return (px - ox) * nx + (py - oy) * ny, nx, ny
    if type(shape) is Disk:
        cx, cy = shape.center
        rx, ry = px - cx, py - cy
        r = math.hypot(rx, ry)
        if r == 0.0:
            # At the centre every direction is closest: report the fixed normal +x.
            return -shape.radius, 1.0, 0.0
        return r - shape.radius, rx / r, ry / r
    if type(shape) is Box:
        cx, cy = shape.center
        hx, hy = shape.half_extents
        rx, ry = px - cx, py - cy
        sx = 1.0 if rx >= 0.0 else -1.0   # on the centre line: the + face
        sy = 1.0 if ry >= 0.0 else -1.0
        qx, qy = abs(rx) - hx, abs(ry) - hy
        if qx > 0.0 or qy > 0.0:
            # Outside: the closest point is on an edge (one q > 0) or a corner (both > 0).
            ex, ey = max(qx, 0.0), max(qy, 0.0)
            dist = math.hypot(ex, ey)
            return dist, sx * ex / dist, sy * ey / dist
        # Inside or on the surface: the face of least penetration; a tie goes to x.
        if qx >= qy:
            return qx, sx, 0.0
        return qy, 0.0, sy
    raise Robot2RError(f'shape: expected HalfPlane, Box or Disk, got {type(shape).__name__}')


def signed_distance(p: ArrayLike, shape: Shape) -> tuple[float, Vector]:
    """Signed distance (m) of point ``p`` (m, base frame) to the surface of ``shape``, and the
    outward unit normal (base frame) at the closest surface point.

    The distance is > 0 outside the object, < 0 inside (the penetration is its negative)
    and 0 on the surface. Where the distance is differentiable the normal is its gradient.
    At the few points where the closest surface point is not unique the normal is chosen
    by a fixed rule: inside a box, the face of least penetration (a tie, e.g. on a
    diagonal or at a corner, goes to the x face, and on a centre line to the + face); at
    a disk's centre, +x.

    >>> d, n = signed_distance((0.5, 0.5), Box(center=(0.0, 0.0), half_extents=(0.2, 0.1)))
    >>> round(d, 12), np.round(n, 12).tolist()   # outside, nearest the corner (0.2, 0.1)
    (0.5, [0.6, 0.8])
    >>> d, n = signed_distance((0.15, 0.0), Box(center=(0.0, 0.0), half_extents=(0.2, 0.1)))
    >>> round(d, 12), n.tolist()                 # inside, 5 cm from the right face
    (-0.05, [1.0, 0.0])
    >>> d, n = signed_distance((0.0, 0.0), Disk(center=(0.0, 1.0), radius=0.5))
    >>> d, n.tolist()                            # below the disk: normal -y
    (0.5, [0.0, -1.0])
    """
    d, nx, ny = signed_distance_floats(float(p[0]), float(p[1]), shape)
    return d, np.array((nx, ny))


@dataclass(frozen=True)
class ContactParameters:
    """Penalty contact parameters (defaults k = 1e4, d = 30, mu = 0.3: docs/model.md).

    >>> ContactParameters(friction=-1.0)
    Traceback (most recent call last):
        ...
    robot_2r.errors.Robot2RError: friction: must be non-negative, got -1.0
    """

    stiffness: float = 1e4        # N/m, k
    damping: float = 30.0         # N s/m, d
    friction: float = 0.3         # Coulomb coefficient mu (unitless)
    slip_velocity: float = 1e-3   # m/s, v_s: regularisation velocity of the friction
    damping_depth: float = 1e-3   # m, h: penetration over which the damping is ramped in

    def __post_init__(self) -> None:
        finite_float_fields(self)
        for name in ('stiffness', 'damping', 'friction'):
            if getattr(self, name) < 0.0:
                raise Robot2RError(f'{name}: must be non-negative, got {getattr(self, name)!r}')
        for name in ('slip_velocity', 'damping_depth'):
            if getattr(self, name) <= 0.0:
                raise Robot2RError(f'{name}: must be positive, got {getattr(self, name)!r}')


@dataclass(frozen=True)
class ContactResult:
    """One evaluation of the contact at point C (all vectors in the base frame)."""

    force: Vector            # N, (2,) force the object exerts on point C
    penetration: float       # m, delta = max(0, -distance) >= 0
    distance: float          # m, signed distance to the surface (> 0 outside)
    in_contact: bool         # distance <= 0 (touching counts, with zero force)
    normal: Vector           # (2,) outward unit normal at the closest surface point
    normal_force: float      # N, Fn >= 0, along ``normal``
    tangential_force: float  # N, Ft, signed along ``tangent``

    @property
    def tangent(self) -> Vector:
        """Unit tangent t = normal turned by +90 degrees, the direction of Ft."""
        return np.array((-self.normal[1], self.normal[0]))


def contact_force(p: ArrayLike, v: ArrayLike, shape: Shape,
                  params: ContactParameters, *, mobility: ArrayLike | None = None,
                  dt: float | None = None) -> ContactResult:
    """Contact force on point C at position ``p`` (m) moving at ``v`` (m/s), base frame.

    With ``mobility`` (J M^-1 J^T, 1/kg: how point C accelerates per newton, see
    :func:`robot_2r.model.arm.end_effector_mobility`) and ``dt`` (s, the step over which the
    force will be held), friction is capped at ``m_t |v_t| / dt``, m_t = 1 / (t^T mobility t)
    the arm's effective mass along the tangent t: the most a held force can take out of the sliding momentum in
    one step without reversing it. Without the cap, the regularised law's slope
    ``mu Fn / slip_velocity`` (thousands of N s/m) held for 1 ms overshoots and chatters at
    stiction, pumping energy in; the cap keeps sampled friction dissipative.

    Where the arm is singular (q2 = 0 or pi: the arm stretched or folded) and the tangent
    lies along the arm, t^T mobility t = 0: the effective mass along t is infinite. A force
    along t then gives point C no acceleration at all (J^T t = 0: it maps to no joint
    torque, the links take it), so no held friction force can reverse the sliding in one
    step and the cap, ``m_t |v_t| / dt``, is infinite: friction is the regularised law
    alone, finite and bounded by ``mu Fn``. The same holds for a computed t^T mobility t
    that rounding made zero or negative (it is never physically negative), and it is the
    limit of the cap as q2 -> 0 (m_t grows as 1 / q2^2 while v_t = t . J qd shrinks as q2,
    so the cap grows as 1 / q2).

    Implements the force law of the module docstring. Out of contact (distance > 0) the
    force is exactly zero and ``in_contact`` is False. Exactly on the surface (distance 0)
    the point is in contact but the force is zero (delta = 0 and the damping ramp is 0).

    Worked example: the default wall, the tip 2 mm inside (past the 1 mm damping depth,
    so s = 1), pressing in at 0.1 m/s and sliding up at 0.5 m/s:
    Fn = 1e4 * 0.002 + 30 * 0.1 = 23 N along +x; t = (0, 1), v_t = 0.5 m/s, so
    Ft = -0.3 * 23 * 0.5 / sqrt(0.5^2 + 1e-3^2) = -6.89998... N along y.

    >>> wall = HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0))
    >>> r = contact_force((-0.202, 0.4), (-0.1, 0.5), wall, ContactParameters())
    >>> round(r.normal_force, 9), round(r.tangential_force, 6), np.round(r.force, 6).tolist()
    (23.0, -6.899986, [23.0, -6.899986])
    >>> contact_force((-0.1, 0.4), (-0.1, 0.5), wall, ContactParameters()).force.tolist()
    [0.0, 0.0]
    """
    mob = None
    if mobility is not None and dt is not None:
        mob = (float(mobility[0][0]), float(mobility[0][1]), float(mobility[1][0]), float(mobility[1][1]))
    fx, fy, delta, dist, in_contact, nx, ny, fn, ft = contact_floats(
        float(p[0]), float(p[1]), float(v[0]), float(v[1]), shape, params, mob, dt)
    return ContactResult(force=np.array((fx, fy)), penetration=delta, distance=dist,
                         in_contact=in_contact, normal=np.array((nx, ny)), normal_force=fn,
                         tangential_force=ft)


def contact_floats(px: float, py: float, vx: float, vy: float, shape: Shape, params: ContactParameters,
                   mobility: tuple[float, float, float, float] | None = None,
                   dt: float | None = None) -> tuple:
    """:func:`contact_force` on plain floats, the contact emulator's step: point C at (px, py)
    m moving at (vx, vy) m/s; ``mobility`` row by row (m11, m12, m21, m22) 1/kg, the cap's
    (used with ``dt``). Returns (fx, fy, penetration, distance, in_contact, nx, ny, Fn, Ft):
    the fields of :class:`ContactResult` (force (fx, fy) N, normal (nx, ny)), the same floats."""
    if not (math.isfinite(px) and math.isfinite(py)):
        raise Robot2RError(f'p: must be finite, got ({px!r}, {py!r})')
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise Robot2RError(f'v: must be finite, got ({vx!r}, {vy!r})')
    dist, nx, ny = signed_distance_floats(px, py, shape)
    if dist > 0.0:
        return 0.0, 0.0, 0.0, dist, False, nx, ny, 0.0, 0.0
    delta = -dist
    delta_dot = -(vx * nx + vy * ny)
    x = delta / params.damping_depth
    ramp = 1.0 if x >= 1.0 else x * x * (3.0 - 2.0 * x)
    fn = params.stiffness * delta + ramp * params.damping * delta_dot
    if fn < 0.0:
        fn = 0.0
    # Tangent t = (-ny, nx); regularised Coulomb: smooth, odd in v_t, |Ft| < mu Fn.
    v_t = -vx * ny + vy * nx
    ft = -params.friction * fn * v_t / math.sqrt(v_t * v_t
                                                  + params.slip_velocity * params.slip_velocity)
    if mobility is not None and dt is not None:
        tx, ty = -ny, nx
        m11, m12, m21, m22 = mobility
        inv_mass = (tx * (m11 * tx + m12 * ty)
                    + ty * (m21 * tx + m22 * ty))
        held = inv_mass * dt   # s/kg; <= 0: infinite effective mass along t, no cap
        if held > 0.0:
            cap = abs(v_t) / held
            if abs(ft) > cap:
                ft = math.copysign(cap, ft)
    return fn * nx - ft * ny, fn * ny + ft * nx, delta, dist, True, nx, ny, fn, ft


def contact_potential_energy(penetration: float, params: ContactParameters) -> float:
    """Energy stored in the contact spring, 0.5 k delta^2 (J), ``penetration`` delta in m.

    A negative penetration (not touching) stores nothing.

    >>> contact_potential_energy(0.002, ContactParameters())    # 0.5 * 1e4 * 0.002^2
    0.02
    """
    delta = max(0.0, float(penetration))
    return 0.5 * params.stiffness * delta * delta


_SHAPE_KINDS: dict[str, type] = {'half_plane': HalfPlane, 'box': Box, 'disk': Disk}


def shape_from_config(kind: str, **config: Any) -> Shape:
    """Build a shape from configuration: ``kind`` is 'half_plane', 'box' or 'disk' and the
    keyword arguments are that shape's fields (lists from YAML are accepted for pairs).

    >>> shape_from_config('disk', center=[0.0, 0.6], radius=0.1)
    Disk(center=(0.0, 0.6), radius=0.1)
    >>> shape_from_config('cone', radius=1.0)
    Traceback (most recent call last):
        ...
    robot_2r.errors.Robot2RError: kind: expected one of 'half_plane', 'box', 'disk', got 'cone'
    """
    cls = _SHAPE_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        allowed = ', '.join(repr(k) for k in _SHAPE_KINDS)
        raise Robot2RError(f'kind: expected one of {allowed}, got {kind!r}')
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(config) - set(names))
    if unknown:
        raise Robot2RError(f'{unknown[0]}: not a field of {kind} (fields: {", ".join(names)})')
    missing = [name for name in names if name not in config]
    if missing:
        raise Robot2RError(f'{missing[0]}: missing, {kind} needs {", ".join(names)}')
    return cls(**config)
