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

from robot_2r.model.arm import ArmParameters, forward_dynamics

Vector = NDArray[np.float64]


def plant_acceleration(q: Vector, qd: Vector, tau: Vector, params: ArmParameters,
                       b: NDArray[np.float64] | None = None) -> Vector:
    """qdd (rad/s^2) of the arm driven by ``tau`` (N m) with viscous friction ``-b qd``."""
    if b is not None:
        tau = tau - b @ qd
    return forward_dynamics(q, qd, tau, params)


def rk4_step(q: ArrayLike, qd: ArrayLike, tau: ArrayLike, dt: float, params: ArmParameters, *,
             tau_ext: ArrayLike | None = None, b: ArrayLike | None = None,
             substeps: int = 1) -> tuple[Vector, Vector]:
    """Advance (q, qd) by ``dt`` seconds with classic RK4, ``substeps`` equal sub-steps,
    ``tau + tau_ext`` held constant. Returns the new (q, qd).

    >>> q, qd = rk4_step([0.0, 0.0], [0.0, 0.0], [15.69064, 3.92266], 1e-3, ArmParameters())
    >>> bool(np.allclose(q, 0.0, atol=1e-9) and np.allclose(qd, 0.0, atol=1e-9))
    True
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    u = np.asarray(tau, dtype=float)
    if tau_ext is not None:
        u = u + np.asarray(tau_ext, dtype=float)
    bm = None if b is None else np.asarray(b, dtype=float)
    h = dt / substeps
    half = 0.5 * h
    for _ in range(substeps):
        k1v = plant_acceleration(q, qd, u, params, bm)
        k1q = qd
        k2q = qd + half * k1v
        k2v = plant_acceleration(q + half * k1q, k2q, u, params, bm)
        k3q = qd + half * k2v
        k3v = plant_acceleration(q + half * k2q, k3q, u, params, bm)
        k4q = qd + h * k3v
        k4v = plant_acceleration(q + h * k3q, k4q, u, params, bm)
        q = q + (h / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        qd = qd + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return q, qd
