"""The plant's step and the monolithic closed loop (pure model, no ROS).

:func:`plant_step` is the one step the ``plant`` node takes; :func:`simulate` runs the same
discrete-time closed loop the node suite runs in lockstep (target and control law evaluated
at t_k from the state at t_k, contact force from the state at t_k, torque and external
torque held over [t_k, t_k+1)), so a bag can be checked against it message by message, and
it is the speed ceiling of a Python implementation.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robot_2r.model.arm import (
    ArmParameters,
    end_effector_mobility,
    external_torque_floats,
    forward_kinematics,
    gravity_vector,
    jacobian,
)
from robot_2r.model.control import ImpedanceGains, impedance_control
from robot_2r.model.integrate import arm_constants, friction_rows, rk4_floats
from robot_2r.model.simtime import seconds_from_ns
from robot_2r.model.trajectory import Ellipse, target

Vector = NDArray[np.float64]
_ZERO2 = np.zeros(2)
_ZERO2.flags.writeable = False


@dataclass(frozen=True)
class PlantSettings:
    """What the plant needs besides the arm: step (integer ns), RK4 sub-steps, viscous
    friction b (2x2, N m s/rad) and the actuator torque limit per joint (N m)."""

    arm: ArmParameters
    dt_ns: int = 1_000_000
    substeps: int = 1
    friction: Vector = field(default_factory=lambda: np.zeros((2, 2)))
    torque_limit: Vector = field(default_factory=lambda: np.array([np.inf, np.inf]))

    @property
    def dt(self) -> float:
        """The step in seconds."""
        return self.dt_ns * 1e-9

    @property
    def has_friction(self) -> bool:
        """Whether any element of b is non-zero."""
        return self._has_friction

    def __post_init__(self) -> None:
        object.__setattr__(self, 'torque_limit', tuple(float(v) for v in self.torque_limit))
        object.__setattr__(self, '_has_friction', bool(np.any(np.asarray(self.friction) != 0.0)))
        # what plant_step_floats needs every step, computed once
        object.__setattr__(self, '_constants', arm_constants(self.arm))
        object.__setattr__(self, '_friction_rows', friction_rows(self.friction) if self._has_friction else None)


def saturate(tau: Vector, limit: Vector) -> tuple[Vector, bool]:
    """Clip each joint torque to +-limit (N m); also say whether any was clipped."""
    t1, t2 = float(tau[0]), float(tau[1])
    c1 = min(max(t1, -limit[0]), limit[0])
    c2 = min(max(t2, -limit[1]), limit[1])
    return np.array((c1, c2)), (c1 != t1 or c2 != t2)


def plant_step(q: Vector, qd: Vector, tau_command: Vector, force: Vector | None,
               settings: PlantSettings) -> tuple[Vector, Vector, Vector, Vector, bool]:
    """One plant step from t_k to t_k+1.

    Returns (q, qd) at t_k+1, the actuator torque applied (the saturated command, N m), the
    external joint torque applied, J(q_k)^T F_k (N m, zero without a force), and whether
    the command was saturated.
    """
    f = None if force is None else (float(force[0]), float(force[1]))
    q1, q2, w1, w2, a1, a2, e1, e2, saturated = plant_step_floats(
        float(q[0]), float(q[1]), float(qd[0]), float(qd[1]), float(tau_command[0]), float(tau_command[1]),
        f, settings)
    tau_ext = _ZERO2 if f is None else np.array((e1, e2))
    return np.array((q1, q2)), np.array((w1, w2)), np.array((a1, a2)), tau_ext, saturated


def plant_step_floats(q1: float, q2: float, w1: float, w2: float, t1: float, t2: float,
                      force: tuple[float, float] | None, settings: PlantSettings) -> tuple:
    """:func:`plant_step` on plain floats, the plant node's step: the state (q1, q2) rad,
    (w1, w2) rad/s, the command (t1, t2) N m and the contact force (fx, fy) N or None.
    Returns (q1, q2, w1, w2) at t_k+1, the torque applied (a1, a2), the external torque
    (e1, e2) (0.0 without a force) and whether the command was saturated: the very floats
    :func:`plant_step` returns in its arrays."""
    lim1, lim2 = settings.torque_limit
    a1 = min(max(t1, -lim1), lim1)
    a2 = min(max(t2, -lim2), lim2)
    u1, u2 = a1, a2
    if force is None:
        e1 = e2 = 0.0
    else:
        e1, e2 = external_torque_floats(q1, q2, force[0], force[1], settings.arm)
        u1 += e1
        u2 += e2
    q1, q2, w1, w2 = rk4_floats(q1, q2, w1, w2, u1, u2, settings.dt, settings._constants,
                                settings._friction_rows, settings.substeps)
    return q1, q2, w1, w2, a1, a2, e1, e2, (a1 != t1 or a2 != t2)


def safe_torque(q: Vector, qd: Vector, arm: ArmParameters, damping: float) -> Vector:
    """The watchdog's safe behaviour: hold the arm against gravity and brake the joints,
    tau = N(q) - damping * qd (N m)."""
    return gravity_vector(q, arm) - damping * np.asarray(qd, dtype=float)


def simulate(*, settings: PlantSettings, ellipse: Ellipse, gains: ImpedanceGains, steps: int,
             q0=(0.0, 0.0), qd0=(0.0, 0.0), contact=None) -> dict[str, Vector]:
    """Run the discrete closed loop for ``steps`` steps; ``contact`` is None or a pair
    (shape, ContactParameters). Returns arrays indexed by step k (t_k = k dt):
    t, q, qd (state at t_k), tau (command at t_k), applied (torque over the step ending at
    t_k, zeros at k = 0), p_target, v_target, force (F of eq. 3.11), wrench (contact force),
    tau_ext (external torque over the step ending at t_k) and q_final, qd_final at t_steps."""
    if contact is not None:
        from robot_2r.model.contact import contact_force
    arm = settings.arm
    q = np.asarray(q0, dtype=float)
    qd = np.asarray(qd0, dtype=float)
    out = {name: np.zeros((steps, 2)) for name in
           ('q', 'qd', 'tau', 'applied', 'p_target', 'v_target', 'force', 'wrench', 'tau_ext',
            'tau_g', 'tau_f', 'tau_i')}
    out['t'] = np.zeros(steps)
    applied = np.zeros(2)
    applied_ext = np.zeros(2)
    for k in range(steps):
        ns = k * settings.dt_ns
        t = seconds_from_ns(ns)
        p_t, v_t = target(t, ellipse)
        terms = impedance_control(q, qd, p_t, v_t, arm, gains)
        wrench = None
        if contact is not None:
            shape, cparams = contact
            wrench = contact_force(forward_kinematics(q, arm), jacobian(q, arm) @ qd,
                                   shape, cparams, mobility=end_effector_mobility(q, arm),
                                   dt=settings.dt).force
        out['t'][k] = t
        out['q'][k], out['qd'][k] = q, qd
        out['applied'][k], out['tau_ext'][k] = applied, applied_ext
        out['p_target'][k], out['v_target'][k] = p_t, v_t
        out['tau'][k], out['force'][k] = terms.tau, terms.force
        out['tau_g'][k], out['tau_f'][k], out['tau_i'][k] = terms.tau_g, terms.tau_f, terms.tau_i
        if wrench is not None:
            out['wrench'][k] = wrench
        q, qd, applied, applied_ext, _ = plant_step(q, qd, terms.tau, wrench, settings)
    out['q_final'], out['qd_final'] = q, qd
    return out
