"""Kinematics and dynamics of the planar 2R arm (chapter 3, eqs. 3.1-3.8), corrected.

Frames and units: base frame ``base`` at joint A, x to the right, y up, gravity along -y.
Angles in rad, ``q1`` measured from the x axis, ``q2`` relative to link 1. Lengths in m,
masses in kg, torques in N m, forces in N. Each link's mass is a point mass at mid-link;
optional rotational inertias ``I1``, ``I2`` (kg m^2) about each link's centre extend the
model, and with both 0 the results are the chapter's model with its errata corrected.

Errata in the printed chapter, derived from its own Lagrangian (see ``test/model``):

* ``M22`` is printed ``0.5 m2 l2^2``; for a point mass at mid-link it is ``0.25 m2 l2^2``
  (the printed tau_2 carries the same slip in its qdd2 coefficient).
* In ``v2^2`` the cross term is printed ``(l1 l2 cos q2 + l2^2/4) q1d q2d``; it is
  ``(l1 l2 cos q2 + l2^2/2) q1d q2d``. :func:`kinetic_energy` sums the two point masses'
  velocities directly, so it carries no such term to get wrong.
* In ``dL/dq1`` the printed ``- m2 g l2/2 - cos(q1+q2)`` is ``- m2 g (l2/2) cos(q1+q2)``.

M11, M12, C(q, qd) qd and N(q) as printed are right. All functions are pure and
allocation-light (scalar ``math`` inside, one small array out) because the plant and the
controller call them thousands of times per simulated second.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot_2r.errors import Robot2RError

G_STANDARD = 9.80665  # m/s^2, the chapter's g

Vector = NDArray[np.float64]
Matrix = NDArray[np.float64]


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of the 2R arm (Table 3.1 defaults).

    Example (Table 3.1)::

        >>> ArmParameters()
        ArmParameters(m1=2.0, m2=2.0, l1=0.4, l2=0.4, g=9.80665, I1=0.0, I2=0.0)
    """

    m1: float = 2.0   # kg, point mass at the middle of link AB
    m2: float = 2.0   # kg, point mass at the middle of link BC
    l1: float = 0.4   # m, length of link AB
    l2: float = 0.4   # m, length of link BC
    g: float = G_STANDARD  # m/s^2, gravity along -y
    I1: float = 0.0   # kg m^2, rotational inertia of link 1 about its centre
    I2: float = 0.0   # kg m^2, rotational inertia of link 2 about its centre

    def __post_init__(self) -> None:
        finite_float_fields(self)
        for name in ('m1', 'm2', 'l1', 'l2'):
            if getattr(self, name) <= 0.0:
                raise Robot2RError(f'{name}: must be positive, got {getattr(self, name)!r}')
        for name in ('g', 'I1', 'I2'):
            if getattr(self, name) < 0.0:
                raise Robot2RError(f'{name}: must be non-negative, got {getattr(self, name)!r}')

    @property
    def reach(self) -> tuple[float, float]:
        """Inner and outer radius (m) of the reachable annulus of point C."""
        return abs(self.l1 - self.l2), self.l1 + self.l2


def finite_number(name: str, value: Any) -> float:
    """``value`` as a finite float, or a Robot2RError naming ``name``. Booleans and strings
    are refused rather than read as numbers (True is no mass, '2.0' no length)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise Robot2RError(f'{name}: expected a number, got {value!r}')
    try:
        result = float(value)
    except (TypeError, ValueError) as err:
        raise Robot2RError(f'{name}: expected a number, got {value!r}') from err
    if not math.isfinite(result):
        raise Robot2RError(f'{name}: must be finite, got {value!r}')
    return result


def finite_float_fields(instance) -> None:
    """Turn every field of a frozen dataclass into a finite float, or raise Robot2RError
    naming the field (shared by ArmParameters, the trajectory's Ellipse and the contact
    parameters)."""
    for f in fields(instance):
        object.__setattr__(instance, f.name, finite_number(f.name, getattr(instance, f.name)))


def _q(q: ArrayLike) -> tuple[float, float]:
    return float(q[0]), float(q[1])


def forward_kinematics(q: ArrayLike, params: ArmParameters) -> Vector:
    """Position p = (Cx, Cy) of point C in the base frame, m (eq. 3.1).

    >>> forward_kinematics([0.0, 0.0], ArmParameters()).tolist()
    [0.8, 0.0]
    """
    q1, q2 = _q(q)
    q12 = q1 + q2
    return np.array((params.l1 * math.cos(q1) + params.l2 * math.cos(q12),
                     params.l1 * math.sin(q1) + params.l2 * math.sin(q12)))


def elbow_position(q: ArrayLike, params: ArmParameters) -> Vector:
    """Position of joint B (the elbow) in the base frame, m: l1 (cos q1, sin q1)."""
    q1, _ = _q(q)
    return np.array((params.l1 * math.cos(q1), params.l1 * math.sin(q1)))


def jacobian(q: ArrayLike, params: ArmParameters) -> Matrix:
    """Analytical Jacobian J(q) = dp/dq of point C, m/rad (eq. 3.3); v = J(q) qd (eq. 3.2)."""
    q1, q2 = _q(q)
    q12 = q1 + q2
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
    l1, l2 = params.l1, params.l2
    return np.array(((-l1 * s1 - l2 * s12, -l2 * s12),
                     (l1 * c1 + l2 * c12, l2 * c12)))


def _mass_entries(q2: float, p: ArmParameters) -> tuple[float, float, float]:
    # xi = l1 cos q2 and iota = l1^2 + l2 xi + l2^2/4 as in the chapter's eq. 3.8.
    xi = p.l1 * math.cos(q2)
    iota = p.l1 * p.l1 + p.l2 * xi + 0.25 * p.l2 * p.l2
    m11 = 0.25 * p.m1 * p.l1 * p.l1 + p.m2 * iota + p.I1 + p.I2
    m12 = 0.5 * p.m2 * p.l2 * (xi + 0.5 * p.l2) + p.I2
    # Erratum: the chapter prints 0.5 m2 l2^2; the mid-link point mass gives 0.25 m2 l2^2.
    m22 = 0.25 * p.m2 * p.l2 * p.l2 + p.I2
    return m11, m12, m22


def mass_matrix(q: ArrayLike, params: ArmParameters) -> Matrix:
    """Inertia matrix M(q), kg m^2 (eq. 3.8, with M22 = 0.25 m2 l2^2 corrected).

    Worked example at Table 3.1 and q = (0, 0): xi = 0.4, iota = 0.16 + 0.16 + 0.04 = 0.36,
    M11 = 0.25*2*0.16 + 2*0.36 = 0.8, M12 = 0.5*2*0.4*(0.4 + 0.2) = 0.24,
    M22 = 0.25*2*0.16 = 0.08.

    >>> np.round(mass_matrix([0.0, 0.0], ArmParameters()), 12).tolist()
    [[0.8, 0.24], [0.24, 0.08]]
    """
    m11, m12, m22 = _mass_entries(float(q[1]), params)
    return np.array(((m11, m12), (m12, m22)))


def _coriolis(q2: float, qd1: float, qd2: float, p: ArmParameters) -> tuple[float, float]:
    h = 0.5 * p.m2 * p.l1 * p.l2 * math.sin(q2)
    return -h * (2.0 * qd1 * qd2 + qd2 * qd2), h * qd1 * qd1


def coriolis_vector(q: ArrayLike, qd: ArrayLike, params: ArmParameters) -> Vector:
    """Coriolis and centrifugal torques C(q, qd) qd, N m (eq. 3.8, as printed)."""
    return np.array(_coriolis(float(q[1]), float(qd[0]), float(qd[1]), params))


def coriolis_matrix(q: ArrayLike, qd: ArrayLike, params: ArmParameters) -> Matrix:
    """A Coriolis matrix C(q, qd) built from Christoffel symbols, so that Mdot - 2C is
    skew-symmetric and C(q, qd) qd equals :func:`coriolis_vector`, N m s."""
    h = 0.5 * params.m2 * params.l1 * params.l2 * math.sin(float(q[1]))
    qd1, qd2 = float(qd[0]), float(qd[1])
    return np.array(((-h * qd2, -h * (qd1 + qd2)),
                     (h * qd1, 0.0)))


def _gravity(q1: float, q2: float, p: ArmParameters) -> tuple[float, float]:
    n2 = 0.5 * p.m2 * p.g * p.l2 * math.cos(q1 + q2)
    return (0.5 * p.m1 + p.m2) * p.g * p.l1 * math.cos(q1) + n2, n2


def gravity_vector(q: ArrayLike, params: ArmParameters) -> Vector:
    """Potential forces N(q) = dP/dq, N m (eq. 3.8, as printed).

    Worked example at Table 3.1 and q = (0, 0): N1 = (1 + 2) * 9.80665 * 0.4 + 0.5 * 2 *
    9.80665 * 0.4 = 15.69064 N m, N2 = 3.92266 N m.

    >>> np.round(gravity_vector([0.0, 0.0], ArmParameters()), 9).tolist()
    [15.69064, 3.92266]
    """
    q1, q2 = _q(q)
    return np.array(_gravity(q1, q2, params))


def _solve_2x2(m11: float, m12: float, m22: float, r1: float, r2: float) -> tuple[float, float]:
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def external_torque(q: ArrayLike, f_ext: ArrayLike, params: ArmParameters) -> Vector:
    """Joint torques J(q)^T f of a force f (N, base frame) acting on point C, N m."""
    q1, q2 = _q(q)
    return np.array(external_torque_floats(q1, q2, float(f_ext[0]), float(f_ext[1]), params))


def external_torque_floats(q1: float, q2: float, fx: float, fy: float,
                           params: ArmParameters) -> tuple[float, float]:
    """:func:`external_torque` on plain floats: J(q)^T (fx, fy), N m."""
    q12 = q1 + q2
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
    l1, l2 = params.l1, params.l2
    return ((-l1 * s1 - l2 * s12) * fx + (l1 * c1 + l2 * c12) * fy,
            -l2 * s12 * fx + l2 * c12 * fy)


def end_effector_mobility(q: ArrayLike, params: ArmParameters) -> Matrix:
    """J M^-1 J^T (1/kg): the acceleration of point C per newton applied at C, base frame."""
    q1, q2 = _q(q)
    _px, _py, _j11, _j12, _j21, _j22, a, off, d = end_effector_terms(q1, q2, params)
    return np.array(((a, off), (off, d)))


def end_effector_terms(q1: float, q2: float, params: ArmParameters) -> tuple[float, ...]:
    """Point C's kinematics at (q1, q2) rad as plain floats, for the contact emulator's
    step: its position (px, py) m (:func:`forward_kinematics`), the Jacobian's entries
    j11, j12, j21, j22 m/rad (:func:`jacobian`, row by row) and the mobility J M^-1 J^T
    1/kg as (m11, m12, m22) (:func:`end_effector_mobility`, symmetric), each computed as
    those functions compute it, to the last bit, from one evaluation of the sines.

    >>> end_effector_terms(0.0, 0.0, ArmParameters())[:6]
    (0.8, 0.0, -0.0, -0.0, 0.8, 0.4)
    """
    q12 = q1 + q2
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
    l1, l2 = params.l1, params.l2
    j11, j12, j21, j22 = -l1 * s1 - l2 * s12, -l2 * s12, l1 * c1 + l2 * c12, l2 * c12
    m11, m12, m22 = _mass_entries(q2, params)
    det = m11 * m22 - m12 * m12
    a11, a12, a22 = m22 / det, -m12 / det, m11 / det   # M^-1, symmetric
    # rows of J M^-1
    r11, r12 = j11 * a11 + j12 * a12, j11 * a12 + j12 * a22
    r21, r22 = j21 * a11 + j22 * a12, j21 * a12 + j22 * a22
    off = r11 * j21 + r12 * j22
    px, py = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
    return px, py, j11, j12, j21, j22, r11 * j11 + r12 * j12, off, r21 * j21 + r22 * j22


def forward_dynamics(q: ArrayLike, qd: ArrayLike, tau: ArrayLike, params: ArmParameters,
                     f_ext: ArrayLike | None = None) -> Vector:
    """Joint accelerations qdd, rad/s^2, from M qdd + C qd + N = tau + J^T f_ext (eq. 3.8).

    ``tau`` are the joint torques (N m), ``f_ext`` an optional force (N) on point C in the
    base frame, for example the contact force of the external object.
    """
    q1, q2 = _q(q)
    qd1, qd2 = float(qd[0]), float(qd[1])
    c1, c2 = _coriolis(q2, qd1, qd2, params)
    n1, n2 = _gravity(q1, q2, params)
    r1 = float(tau[0]) - c1 - n1
    r2 = float(tau[1]) - c2 - n2
    if f_ext is not None:
        e1, e2 = external_torque(q, f_ext, params)
        r1 += e1
        r2 += e2
    m11, m12, m22 = _mass_entries(q2, params)
    return np.array(_solve_2x2(m11, m12, m22, r1, r2))


def inverse_dynamics(q: ArrayLike, qd: ArrayLike, qdd: ArrayLike,
                     params: ArmParameters) -> Vector:
    """Joint torques tau = M(q) qdd + C(q, qd) qd + N(q), N m (eq. 3.8)."""
    q1, q2 = _q(q)
    qd1, qd2 = float(qd[0]), float(qd[1])
    a1, a2 = float(qdd[0]), float(qdd[1])
    m11, m12, m22 = _mass_entries(q2, params)
    c1, c2 = _coriolis(q2, qd1, qd2, params)
    n1, n2 = _gravity(q1, q2, params)
    return np.array((m11 * a1 + m12 * a2 + c1 + n1, m12 * a1 + m22 * a2 + c2 + n2))


def link_mass_positions(q: ArrayLike, params: ArmParameters) -> tuple[Vector, Vector]:
    """Positions (m, base frame) of the two point masses at mid-link."""
    q1, q2 = _q(q)
    q12 = q1 + q2
    p1 = np.array((0.5 * params.l1 * math.cos(q1), 0.5 * params.l1 * math.sin(q1)))
    p2 = np.array((params.l1 * math.cos(q1) + 0.5 * params.l2 * math.cos(q12),
                   params.l1 * math.sin(q1) + 0.5 * params.l2 * math.sin(q12)))
    return p1, p2


def kinetic_energy(q: ArrayLike, qd: ArrayLike, params: ArmParameters) -> float:
    """Kinetic energy K (J) summed from the point masses' velocities and the link spins
    (eq. 3.5, without the chapter's v2^2 cross-term slip)."""
    q1, q2 = _q(q)
    qd1, qd2 = float(qd[0]), float(qd[1])
    q12 = q1 + q2
    l1, l2 = params.l1, params.l2
    v1x, v1y = -0.5 * l1 * math.sin(q1) * qd1, 0.5 * l1 * math.cos(q1) * qd1
    v2x = -l1 * math.sin(q1) * qd1 - 0.5 * l2 * math.sin(q12) * (qd1 + qd2)
    v2y = l1 * math.cos(q1) * qd1 + 0.5 * l2 * math.cos(q12) * (qd1 + qd2)
    translation = 0.5 * params.m1 * (v1x * v1x + v1y * v1y) \
        + 0.5 * params.m2 * (v2x * v2x + v2y * v2y)
    rotation = 0.5 * params.I1 * qd1 * qd1 + 0.5 * params.I2 * (qd1 + qd2) ** 2
    return translation + rotation


def potential_energy(q: ArrayLike, params: ArmParameters) -> float:
    """Gravitational potential energy P = m1 g h1 + m2 g h2 (J), zero at y = 0 (eq. 3.6)."""
    p1, p2 = link_mass_positions(q, params)
    return float(params.g * (params.m1 * p1[1] + params.m2 * p2[1]))


def total_energy(q: ArrayLike, qd: ArrayLike, params: ArmParameters) -> float:
    """Total mechanical energy K + P of the arm, J."""
    return kinetic_energy(q, qd, params) + potential_energy(q, params)
