"""Impedance control with gravity and friction compensation (eqs. 3.9-3.11).

    tau   = tau_g + tau_f + tau_i                          (3.9)
    tau_g = N(q)                                           gravity compensation
    tau_f = b_hat qd                                       friction compensation (erratum below)
    tau_i = J(q)^T F                                       (3.10)
    F     = K (p~ - p) + D (v~ - v),  p = fk(q), v = J qd  (3.11)

Erratum: the chapter writes ``tau_f^T = -b(q) qd``. That is the viscous friction torque the
joints suffer; the torque that compensates it is ``+b_hat qd``, with ``b_hat`` the
controller's own estimate of b (N m s/rad). F is the virtual spring-damper force on point C
(N, base frame); K (N/m) and D (N s/m) are 2x2 matrices, isotropic 600 and 100 in Table 3.1.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot_2r.model.arm import ArmParameters, forward_kinematics, gravity_vector, jacobian

Vector = NDArray[np.float64]


@dataclass(frozen=True)
class ControlTerms:
    """One evaluation of the control law: the total torque and its parts."""

    tau: Vector      # N m, total joint torque command (3.9)
    tau_g: Vector    # N m, gravity compensation N(q)
    tau_f: Vector    # N m, friction compensation b_hat qd
    tau_i: Vector    # N m, impedance torque J^T F (3.10)
    force: Vector    # N, virtual force F on point C, base frame (3.11)
    p: Vector        # m, end-effector position from the measured q
    v: Vector        # m/s, end-effector velocity J qd


@dataclass(frozen=True)
class ImpedanceGains:
    """Stiffness K (N/m), damping D (N s/m), friction estimate b_hat (N m s/rad), all 2x2."""

    K: Vector
    D: Vector
    b_hat: Vector

    @classmethod
    def isotropic(cls, k: float = 600.0, d: float = 100.0, b_hat: float = 0.0) -> 'ImpedanceGains':
        eye = np.eye(2)
        return cls(K=k * eye, D=d * eye, b_hat=b_hat * eye)


def impedance_control(q: ArrayLike, qd: ArrayLike, p_target: ArrayLike, v_target: ArrayLike,
                      params: ArmParameters, gains: ImpedanceGains) -> ControlTerms:
    """Evaluate the control law of eqs. 3.9-3.11 at the measured state (q, qd).

    At Table 3.1, q = qd = 0 and the target (0.3, 0.5) at rest: p = (0.8, 0),
    F = 600 * (-0.5, 0.5) = (-300, 300) N, J = [[0, 0], [0.8, 0.4]], so
    tau_i = J^T F = (240, 120) N m and tau = N(0) + tau_i = (255.69064, 123.92266) N m.

    >>> terms = impedance_control([0, 0], [0, 0], [0.3, 0.5], [0, 0], ArmParameters(),
    ...                           ImpedanceGains.isotropic())
    >>> np.round(terms.tau, 9).tolist()
    [255.69064, 123.92266]
    """
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    jac = jacobian(q, params)
    p = forward_kinematics(q, params)
    v = jac @ qd
    force = gains.K @ (np.asarray(p_target, dtype=float) - p) \
        + gains.D @ (np.asarray(v_target, dtype=float) - v)
    tau_g = gravity_vector(q, params)
    tau_f = gains.b_hat @ qd
    tau_i = jac.T @ force
    return ControlTerms(tau=tau_g + tau_f + tau_i, tau_g=tau_g, tau_f=tau_f, tau_i=tau_i,
                        force=force, p=p, v=v)
