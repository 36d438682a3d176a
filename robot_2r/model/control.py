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

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robot_2r.model.arm import ArmParameters, _gravity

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

    def __post_init__(self) -> None:
        # The same matrices as nested float tuples, for the scalar control law.
        for name, rows in (('K', 'K_rows'), ('D', 'D_rows'), ('b_hat', 'b_rows')):
            m = np.asarray(getattr(self, name), dtype=float).reshape(2, 2)
            object.__setattr__(self, rows, ((float(m[0, 0]), float(m[0, 1])),
                                            (float(m[1, 0]), float(m[1, 1]))))

    @classmethod
    def isotropic(cls, k: float = 600.0, d: float = 100.0, b_hat: float = 0.0) -> ImpedanceGains:
        """Gains K = k I (N/m), D = d I (N s/m), b_hat = b_hat I (N m s/rad)."""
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
    (g1, g2, f1, f2, i1, i2, fx, fy, px, py, vx, vy) = impedance_floats(
        float(q[0]), float(q[1]), float(qd[0]), float(qd[1]), float(p_target[0]), float(p_target[1]),
        float(v_target[0]), float(v_target[1]), params, gains)
    return ControlTerms(tau=np.array((g1 + f1 + i1, g2 + f2 + i2)), tau_g=np.array((g1, g2)),
                        tau_f=np.array((f1, f2)), tau_i=np.array((i1, i2)),
                        force=np.array((fx, fy)), p=np.array((px, py)), v=np.array((vx, vy)))


def impedance_floats(q1: float, q2: float, w1: float, w2: float, ptx: float, pty: float,
                     vtx: float, vty: float, params: ArmParameters, gains: ImpedanceGains) -> tuple[float, ...]:
    """:func:`impedance_control` on plain floats, the controller node's step: the state
    (q1, q2) rad, (w1, w2) rad/s and the target (ptx, pty) m, (vtx, vty) m/s. Returns
    (g1, g2, f1, f2, i1, i2, fx, fy, px, py, vx, vy): tau_g, tau_f, tau_i (N m), F (N), p
    (m), v (m/s); tau = tau_g + tau_f + tau_i, summed in that order.

    >>> impedance_floats(0.0, 0.0, 0.0, 0.0, 0.3, 0.5, 0.0, 0.0, ArmParameters(),
    ...                  ImpedanceGains.isotropic())[6:8]
    (-300.0, 300.0)
    """
    # Scalar arithmetic: 2x2 numpy products cost more in overhead than the sums themselves,
    # and the controller evaluates this every step.
    q12 = q1 + q2
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
    l1, l2 = params.l1, params.l2
    j11, j12 = -l1 * s1 - l2 * s12, -l2 * s12
    j21, j22 = l1 * c1 + l2 * c12, l2 * c12
    px, py = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
    vx, vy = j11 * w1 + j12 * w2, j21 * w1 + j22 * w2
    ex, ey = ptx - px, pty - py
    dx, dy = vtx - vx, vty - vy
    (k11, k12), (k21, k22) = gains.K_rows
    (d11, d12), (d21, d22) = gains.D_rows
    (b11, b12), (b21, b22) = gains.b_rows
    fx = k11 * ex + k12 * ey + d11 * dx + d12 * dy
    fy = k21 * ex + k22 * ey + d21 * dx + d22 * dy
    g1, g2 = _gravity(q1, q2, params)
    f1, f2 = b11 * w1 + b12 * w2, b21 * w1 + b22 * w2
    i1, i2 = j11 * fx + j21 * fy, j12 * fx + j22 * fy
    return g1, g2, f1, f2, i1, i2, fx, fy, px, py, vx, vy
