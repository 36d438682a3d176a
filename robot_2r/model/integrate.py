"""Fixed-step integration of the plant: classic RK4 with the inputs held over the step.

The state is (q, qd) in rad and rad/s. Over one step of ``dt`` seconds the actuator torque
``tau`` (N m) and the external joint torque ``tau_ext`` = J(q_k)^T F_k (N m, F_k the contact
force on point C at the step's start) are held constant, as a zero-order hold, exactly as a
digital controller and a sampled contact sensor would apply them. Viscous joint friction
``-b qd`` (b a constant 2x2 matrix, N m s/rad) is physics, not an input, so it is evaluated
at every RK4 stage.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot_2r.model.arm import ArmParameters

Vector = NDArray[np.float64]


def rk4_step(q: ArrayLike, qd: ArrayLike, tau: ArrayLike, dt: float, params: ArmParameters, *,
             tau_ext: ArrayLike | None = None, b: ArrayLike | None = None,
             substeps: int = 1) -> tuple[Vector, Vector]:
    """Advance (q, qd) by ``dt`` seconds with classic RK4, ``substeps`` equal sub-steps,
    ``tau + tau_ext`` held constant. Returns the new (q, qd).

    >>> q, qd = rk4_step([0.0, 0.0], [0.0, 0.0], [15.69064, 3.92266], 1e-3, ArmParameters())
    >>> bool(np.allclose(q, 0.0, atol=1e-9) and np.allclose(qd, 0.0, atol=1e-9))
    True
    """
    u1, u2 = float(tau[0]), float(tau[1])
    if tau_ext is not None:
        u1 += float(tau_ext[0])
        u2 += float(tau_ext[1])
    q1, q2, w1, w2 = rk4_floats(float(q[0]), float(q[1]), float(qd[0]), float(qd[1]), u1, u2, dt,
                                arm_constants(params), friction_rows(b), substeps)
    return np.array((q1, q2)), np.array((w1, w2))


def arm_constants(p: ArmParameters) -> tuple[float, ...]:
    """The products of the arm's parameters that :func:`rk4_floats` needs at every stage,
    computed once: each is the leading part of an expression of robot_2r.model.arm
    (``_mass_entries``, ``_coriolis``, ``_gravity``), evaluated in the same order, so an
    expression that starts from it gives the very same float."""
    return (p.l1,                                       # xi = l1 cos q2
            p.l1 * p.l1, 0.25 * p.l2 * p.l2, p.l2,      # iota = l1^2 + l2 xi + l2^2/4
            0.25 * p.m1 * p.l1 * p.l1, p.m2, p.I1, p.I2,  # m11
            0.5 * p.m2 * p.l2, 0.5 * p.l2,              # m12
            0.25 * p.m2 * p.l2 * p.l2 + p.I2,           # m22
            0.5 * p.m2 * p.l1 * p.l2,                   # h = ... sin q2 (Coriolis)
            0.5 * p.m2 * p.g * p.l2,                    # n2 = ... cos(q1 + q2)
            (0.5 * p.m1 + p.m2) * p.g * p.l1)           # n1 = ... cos q1 + n2


def friction_rows(b: ArrayLike | None) -> tuple[float, float, float, float] | None:
    """The viscous friction matrix b (2x2, N m s/rad) as (b11, b12, b21, b22), or None when
    there is none (b None or all zero)."""
    if b is None:
        return None
    rows = (float(b[0][0]), float(b[0][1]), float(b[1][0]), float(b[1][1]))
    return rows if any(rows) else None


def rk4_floats(q1: float, q2: float, w1: float, w2: float, u1: float, u2: float, dt: float,
               k: tuple[float, ...], b: tuple[float, float, float, float] | None,
               substeps: int = 1) -> tuple[float, float, float, float]:
    """:func:`rk4_step` on plain floats: (q1, q2, w1, w2) rad, rad/s after ``dt`` s under the
    joint torque (u1, u2) N m held; ``k`` is :func:`arm_constants` of the arm and ``b``
    :func:`friction_rows`. The plant's step: scalar arithmetic throughout, the arm's model
    (robot_2r.model.arm: M(q), C(q, qd) qd, N(q)) written out in each stage in the order
    those functions evaluate it, so the result is theirs to the last bit."""
    l1, l1l1, ql2l2, l2, m11c, m2, i1, i2, m12c, hl2, m22, hc, n2c, n1c = k
    cos, sin = math.cos, math.sin
    h = dt / substeps
    half = 0.5 * h
    sixth = h / 6.0

    def accel(a1: float, a2: float, v1: float, v2: float) -> tuple[float, float]:
        t1, t2 = u1, u2
        if b is not None:
            t1 -= b[0] * v1 + b[1] * v2
            t2 -= b[2] * v1 + b[3] * v2
        s = hc * sin(a2)                                  # C(q, qd) qd
        c1, c2 = -s * (2.0 * v1 * v2 + v2 * v2), s * v1 * v1
        n2 = n2c * cos(a1 + a2)                           # N(q)
        n1 = n1c * cos(a1) + n2
        xi = l1 * cos(a2)                                 # M(q)
        m11 = m11c + m2 * (l1l1 + l2 * xi + ql2l2) + i1 + i2
        m12 = m12c * (xi + hl2) + i2
        r1, r2 = t1 - c1 - n1, t2 - c2 - n2
        det = m11 * m22 - m12 * m12                       # M qdd = r
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    for _ in range(substeps):
        k1a1, k1a2 = accel(q1, q2, w1, w2)
        k2w1, k2w2 = w1 + half * k1a1, w2 + half * k1a2
        k2a1, k2a2 = accel(q1 + half * w1, q2 + half * w2, k2w1, k2w2)
        k3w1, k3w2 = w1 + half * k2a1, w2 + half * k2a2
        k3a1, k3a2 = accel(q1 + half * k2w1, q2 + half * k2w2, k3w1, k3w2)
        k4w1, k4w2 = w1 + h * k3a1, w2 + h * k3a2
        k4a1, k4a2 = accel(q1 + h * k3w1, q2 + h * k3w2, k4w1, k4w2)
        q1 += sixth * (w1 + 2.0 * k2w1 + 2.0 * k3w1 + k4w1)
        q2 += sixth * (w2 + 2.0 * k2w2 + 2.0 * k3w2 + k4w2)
        w1 += sixth * (k1a1 + 2.0 * k2a1 + 2.0 * k3a1 + k4a1)
        w2 += sixth * (k1a2 + 2.0 * k2a2 + 2.0 * k3a2 + k4a2)
    return q1, q2, w1, w2
