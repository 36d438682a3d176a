"""Fixed-step integration of the plant: classic RK4 with the inputs held over the step.

The state is (q, qd) in rad and rad/s. Over one step of ``dt`` seconds the actuator torque
``tau`` (N m) and the external joint torque ``tau_ext`` = J(q_k)^T F_k (N m, F_k the contact
force on point C at the step's start) are held constant, as a zero-order hold, exactly as a
digital controller and a sampled contact sensor would apply them. Viscous joint friction
``-b qd`` (b a constant 2x2 matrix, N m s/rad) is physics, not an input, so it is evaluated
at every RK4 stage.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot_2r.model.arm import ArmParameters, _coriolis, _gravity, _mass_entries, _solve_2x2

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
    # Scalar arithmetic throughout: the plant calls this every step, and small numpy
    # arrays cost more in overhead (~25 us a step) than the sums themselves.
    q1, q2 = float(q[0]), float(q[1])
    w1, w2 = float(qd[0]), float(qd[1])
    u1, u2 = float(tau[0]), float(tau[1])
    if tau_ext is not None:
        u1 += float(tau_ext[0])
        u2 += float(tau_ext[1])
    if b is None:
        b11 = b12 = b21 = b22 = 0.0
    else:
        (b11, b12), (b21, b22) = ((float(b[0][0]), float(b[0][1])), (float(b[1][0]), float(b[1][1])))
    friction = b is not None and (b11 or b12 or b21 or b22)
    h = dt / substeps
    half = 0.5 * h
    sixth = h / 6.0

    def accel(a1: float, a2: float, v1: float, v2: float) -> tuple[float, float]:
        t1, t2 = u1, u2
        if friction:
            t1 -= b11 * v1 + b12 * v2
            t2 -= b21 * v1 + b22 * v2
        c1, c2 = _coriolis(a2, v1, v2, params)
        n1, n2 = _gravity(a1, a2, params)
        m11, m12, m22 = _mass_entries(a2, params)
        return _solve_2x2(m11, m12, m22, t1 - c1 - n1, t2 - c2 - n2)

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
    q, qd = np.array((q1, q2)), np.array((w1, w2))
    return q, qd
