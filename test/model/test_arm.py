"""Tests of robot_2r.model.arm: kinematics (eqs. 3.1-3.3), dynamics (3.4-3.8), energies,
the chapter's errata (docs/model.md, Errata) and ArmParameters validation.

Where a test differentiates numerically, the step sizes and tolerances are chosen from the
finite-difference error (truncation ~h^2, rounding ~eps*|f|/h) and the tolerance is scaled
by the size of the quantities compared.
"""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from robot_2r.errors import Robot2RError
from robot_2r.model import (
    ArmParameters,
    coriolis_matrix,
    coriolis_vector,
    external_torque,
    forward_dynamics,
    forward_kinematics,
    gravity_vector,
    inverse_dynamics,
    jacobian,
    kinetic_energy,
    link_mass_positions,
    mass_matrix,
    potential_energy,
    total_energy,
)

TABLE_31 = ArmParameters(m1=2.0, m2=2.0, l1=0.4, l2=0.4, g=9.80665)
G = 9.80665
E = np.eye(2)


# --------------------------------------------------------------------------------------
# Helpers: a Lagrangian written from scratch, the chapter's printed formulas, and the
# Euler-Lagrange torque of any Lagrangian by finite differences.
# --------------------------------------------------------------------------------------

def hand_positions(q, p):
    """Mid-link point-mass positions, written out by hand (Fig. 3.1)."""
    q1, q2 = q
    x1, y1 = 0.5 * p.l1 * math.cos(q1), 0.5 * p.l1 * math.sin(q1)
    x2 = p.l1 * math.cos(q1) + 0.5 * p.l2 * math.cos(q1 + q2)
    y2 = p.l1 * math.sin(q1) + 0.5 * p.l2 * math.sin(q1 + q2)
    return (x1, y1), (x2, y2)


def hand_velocities(q, qd, p):
    """Time derivatives of hand_positions by the chain rule, by hand."""
    q1, q2 = q
    w1, w12 = qd[0], qd[0] + qd[1]
    vx1, vy1 = -0.5 * p.l1 * math.sin(q1) * w1, 0.5 * p.l1 * math.cos(q1) * w1
    vx2 = -p.l1 * math.sin(q1) * w1 - 0.5 * p.l2 * math.sin(q1 + q2) * w12
    vy2 = p.l1 * math.cos(q1) * w1 + 0.5 * p.l2 * math.cos(q1 + q2) * w12
    return (vx1, vy1), (vx2, vy2)


def hand_lagrangian(q, qd, p):
    """L = K - P from scratch: two point masses plus each link's spin about its centre
    (link 1 turns at qd1, link 2 at qd1 + qd2), gravity along -y, P = 0 at y = 0."""
    (vx1, vy1), (vx2, vy2) = hand_velocities(q, qd, p)
    (_, y1), (_, y2) = hand_positions(q, p)
    k = 0.5 * p.m1 * (vx1 ** 2 + vy1 ** 2) + 0.5 * p.m2 * (vx2 ** 2 + vy2 ** 2) \
        + 0.5 * p.I1 * qd[0] ** 2 + 0.5 * p.I2 * (qd[0] + qd[1]) ** 2
    return k - p.g * (p.m1 * y1 + p.m2 * y2)


def model_lagrangian(q, qd, p):
    return kinetic_energy(q, qd, p) - potential_energy(q, p)


def euler_lagrange_torque(lagrangian, q, qd, qdd, p, hq=1e-5, hv=0.1):
    """tau = d/dt(dL/dqd) - dL/dq with every derivative taken numerically:

    d/dt(dL/dqd) = (d2L/dqd dq) qd + (d2L/dqd2) qdd.

    Central differences throughout. L is quadratic in qd, so differences in qd are exact
    for any step (hv = 0.1 keeps rounding small); differences in q use hq = 1e-5.
    """
    q, qd, qdd = (np.asarray(a, dtype=float) for a in (q, qd, qdd))

    def L(a, b):
        return lagrangian(a, b, p)

    dl_dq = np.array([(L(q + hq * E[i], qd) - L(q - hq * E[i], qd)) / (2 * hq)
                      for i in range(2)])
    h_vv = np.empty((2, 2))
    h_vq = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            di, dj = hv * E[i], hv * E[j]
            h_vv[i, j] = (L(q, qd + di + dj) - L(q, qd + di - dj)
                          - L(q, qd - di + dj) + L(q, qd - di - dj)) / (4 * hv * hv)
            dq = hq * E[j]
            h_vq[i, j] = (L(q + dq, qd + di) - L(q + dq, qd - di)
                          - L(q - dq, qd + di) + L(q - dq, qd - di)) / (4 * hq * hv)
    return h_vv @ qdd + h_vq @ qd - dl_dq


def torque_scale(q, qd, qdd, p):
    """Size of the terms of eq. 3.8, to scale absolute tolerances."""
    return (1.0 + np.linalg.norm(mass_matrix(q, p)) * np.linalg.norm(qdd)
            + np.linalg.norm(coriolis_vector(q, qd, p)) + np.linalg.norm(gravity_vector(q, p)))


def printed_mass_matrix(q, p):
    """M(q) of eq. 3.8 exactly as the chapter prints it (M22 = 0.5 m2 l2^2)."""
    xi = p.l1 * math.cos(q[1])
    iota = p.l1 ** 2 + p.l2 * xi + 0.25 * p.l2 ** 2
    m12 = 0.5 * p.m2 * p.l2 * (xi + 0.5 * p.l2)
    return np.array(((0.25 * p.m1 * p.l1 ** 2 + p.m2 * iota, m12), (m12, 0.5 * p.m2 * p.l2 ** 2)))


def printed_coriolis(q, qd, p):
    s2 = math.sin(q[1])
    return np.array((-0.5 * p.m2 * p.l1 * p.l2 * s2 * (2 * qd[0] * qd[1] + qd[1] ** 2),
                     0.5 * p.m2 * p.l1 * p.l2 * s2 * qd[0] ** 2))


def printed_gravity(q, p):
    c12 = math.cos(q[0] + q[1])
    return np.array(((0.5 * p.m1 + p.m2) * p.g * p.l1 * math.cos(q[0])
                     + 0.5 * p.m2 * p.g * p.l2 * c12,
                     0.5 * p.m2 * p.g * p.l2 * c12))


def point_mass_arms(rng, n):
    """The chapter's arm (I1 = I2 = 0) with random masses, lengths and g."""
    for _ in range(n):
        m1, m2 = rng.uniform(0.2, 5.0, 2)
        l1, l2 = rng.uniform(0.1, 1.5, 2)
        yield ArmParameters(m1=m1, m2=m2, l1=l1, l2=l2, g=rng.uniform(1.0, 20.0))


# --------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------

def test_jacobian_is_derivative_of_forward_kinematics(cases):
    h = 1e-6
    for p, q, _, _ in cases(300):
        fd = np.column_stack([(forward_kinematics(q + h * E[j], p)
                               - forward_kinematics(q - h * E[j], p)) / (2 * h)
                              for j in range(2)])
        np.testing.assert_allclose(jacobian(q, p), fd, rtol=0, atol=1e-8 * (p.l1 + p.l2))


def test_forward_kinematics_matches_hand_geometry_and_reach(cases):
    for p, q, _, _ in cases(200):
        tip = forward_kinematics(q, p)
        elbow = p.l1 * np.array((math.cos(q[0]), math.sin(q[0])))
        # The tip is l2 from the elbow, the elbow l1 from the base.
        assert math.isclose(np.linalg.norm(tip - elbow), p.l2, rel_tol=1e-12)
        inner, outer = p.reach
        assert inner - 1e-12 <= np.linalg.norm(tip) <= outer + 1e-12
        # Mass 2 lies halfway along link 2, mass 1 halfway along link 1.
        m1_pos, m2_pos = link_mass_positions(q, p)
        np.testing.assert_allclose(m1_pos, 0.5 * elbow, atol=1e-14)
        np.testing.assert_allclose(m2_pos, 0.5 * (elbow + tip), atol=1e-14)
        (x1, y1), (x2, y2) = hand_positions(q, p)
        np.testing.assert_allclose(np.concatenate((m1_pos, m2_pos)), (x1, y1, x2, y2),
                                   atol=1e-14)


def test_worked_kinematics_at_table_31():
    # q = (0, 0): both links along x, C = (l1 + l2, 0) = (0.8, 0);
    # J = [[-l1 sin0 - l2 sin0, -l2 sin0], [l1 cos0 + l2 cos0, l2 cos0]] = [[0, 0], [0.8, 0.4]].
    np.testing.assert_allclose(forward_kinematics([0, 0], TABLE_31), (0.8, 0.0), atol=1e-15)
    np.testing.assert_allclose(jacobian([0, 0], TABLE_31), [[0, 0], [0.8, 0.4]], atol=1e-15)
    # q = (pi/2, -pi/2): link 1 straight up, link 2 horizontal; C = (0 + 0.4, 0.4 + 0) =
    # (0.4, 0.4); s1 = 1, c1 = 0, s12 = 0, c12 = 1 so
    # J = [[-0.4*1 - 0.4*0, -0.4*0], [0.4*0 + 0.4*1, 0.4*1]] = [[-0.4, 0], [0.4, 0.4]].
    q = (math.pi / 2, -math.pi / 2)
    np.testing.assert_allclose(forward_kinematics(q, TABLE_31), (0.4, 0.4), atol=1e-15)
    np.testing.assert_allclose(jacobian(q, TABLE_31), [[-0.4, 0], [0.4, 0.4]], atol=1e-15)


def test_external_torque_is_jacobian_transpose_times_force(cases, rng):
    for p, q, _, _ in cases(200):
        f = rng.uniform(-100, 100, 2)
        np.testing.assert_allclose(external_torque(q, f, p), jacobian(q, p).T @ f,
                                   rtol=1e-13, atol=1e-12)


# --------------------------------------------------------------------------------------
# Inertia matrix, Coriolis terms, energies
# --------------------------------------------------------------------------------------

def test_mass_matrix_symmetric_positive_definite(cases):
    for p, q, _, _ in cases(300):
        m = mass_matrix(q, p)
        assert m[0, 1] == m[1, 0]
        eig = np.linalg.eigvalsh(m)
        assert eig.min() > 0.0
        # The smallest eigenvalue is bounded away from zero relative to the largest: the
        # 2x2 determinant of the point-mass arm is 1/16 m1 m2 l1^2 l2^2 + m2^2 l1^2 l2^2
        # sin^2(q2)/4 > 0 (plus inertia terms), so M is never singular.
        assert np.linalg.det(m) >= (p.m1 * p.m2 * p.l1 ** 2 * p.l2 ** 2 / 16.0) * (1 - 1e-12)


def test_mass_matrix_depends_on_q2_only(cases, rng):
    for p, q, _, _ in cases(50):
        shifted = (q[0] + rng.uniform(-10, 10), q[1])
        np.testing.assert_allclose(mass_matrix(shifted, p), mass_matrix(q, p), rtol=1e-14)


def test_quadratic_form_of_mass_matrix_is_kinetic_energy(cases):
    # kinetic_energy sums 1/2 m |v|^2 of each point mass (and the link spins) directly,
    # so this ties M(q) to the mechanics rather than to itself.
    for p, q, qd, _ in cases(300):
        k = kinetic_energy(q, qd, p)
        assert math.isclose(0.5 * qd @ mass_matrix(q, p) @ qd, k, rel_tol=1e-12, abs_tol=1e-14)
        (vx1, vy1), (vx2, vy2) = hand_velocities(q, qd, p)
        k_hand = 0.5 * p.m1 * (vx1 ** 2 + vy1 ** 2) + 0.5 * p.m2 * (vx2 ** 2 + vy2 ** 2) \
            + 0.5 * p.I1 * qd[0] ** 2 + 0.5 * p.I2 * (qd[0] + qd[1]) ** 2
        assert math.isclose(k, k_hand, rel_tol=1e-12, abs_tol=1e-14)


def test_hand_velocities_are_derivatives_of_hand_positions(cases):
    # Guards the from-scratch Lagrangian used below: d/dt of the positions along qd.
    h = 1e-6
    for p, q, qd, _ in cases(100):
        plus = np.ravel(hand_positions(q + h * qd, p))
        minus = np.ravel(hand_positions(q - h * qd, p))
        np.testing.assert_allclose(np.ravel(hand_velocities(q, qd, p)), (plus - minus) / (2 * h),
                                   atol=1e-7 * (1 + np.abs(qd).max()) * (p.l1 + p.l2))


def test_mdot_minus_two_c_is_skew_symmetric(cases):
    h = 1e-6
    for p, q, qd, _ in cases(300):
        mdot = (mass_matrix(q + h * qd, p) - mass_matrix(q - h * qd, p)) / (2 * h)
        s = mdot - 2.0 * coriolis_matrix(q, qd, p)
        scale = 1.0 + p.m2 * p.l1 * p.l2 * np.abs(qd).max()
        np.testing.assert_allclose(s + s.T, 0.0, atol=1e-7 * scale)
        # Consequence used for passivity: qd^T (Mdot - 2C) qd = 0.
        assert abs(qd @ s @ qd) <= 1e-7 * scale * (1 + qd @ qd)


def test_coriolis_matrix_times_qd_is_coriolis_vector(cases):
    for p, q, qd, _ in cases(300):
        np.testing.assert_allclose(coriolis_matrix(q, qd, p) @ qd, coriolis_vector(q, qd, p),
                                   rtol=1e-12, atol=1e-12)


def test_coriolis_vector_is_quadratic_and_zero_at_rest(cases, rng):
    for p, q, qd, _ in cases(100):
        assert np.all(coriolis_vector(q, (0.0, 0.0), p) == 0.0)
        a = rng.uniform(-3, 3)
        np.testing.assert_allclose(coriolis_vector(q, a * qd, p),
                                   a * a * coriolis_vector(q, qd, p), rtol=1e-12, atol=1e-12)


def test_gravity_vector_is_gradient_of_potential_energy(cases):
    h = 1e-6
    for p, q, _, _ in cases(200):
        grad = np.array([(potential_energy(q + h * E[i], p) - potential_energy(q - h * E[i], p))
                         / (2 * h) for i in range(2)])
        scale = p.g * (p.m1 + p.m2) * (p.l1 + p.l2)
        np.testing.assert_allclose(gravity_vector(q, p), grad, atol=1e-8 * scale)


def test_energies_are_consistent(cases):
    for p, q, qd, _ in cases(100):
        assert kinetic_energy(q, qd, p) >= 0.0
        assert kinetic_energy(q, (0.0, 0.0), p) == 0.0
        assert total_energy(q, qd, p) == kinetic_energy(q, qd, p) + potential_energy(q, p)
        (_, y1), (_, y2) = hand_positions(q, p)
        assert math.isclose(potential_energy(q, p), p.g * (p.m1 * y1 + p.m2 * y2),
                            rel_tol=1e-12, abs_tol=1e-12)


# --------------------------------------------------------------------------------------
# Equations of motion against Euler-Lagrange (eq. 3.7)
# --------------------------------------------------------------------------------------

# Tolerance of the Euler-Lagrange comparisons: 2e-8 of the size of the torque terms; the
# finite-difference error measured over 300 random arms and states is below 1e-9 of it.

def test_inverse_dynamics_matches_numerical_euler_lagrange_of_model_energies(cases):
    for p, q, qd, qdd in cases(80):
        tau_el = euler_lagrange_torque(model_lagrangian, q, qd, qdd, p)
        np.testing.assert_allclose(inverse_dynamics(q, qd, qdd, p), tau_el, rtol=0,
                                   atol=2e-8 * torque_scale(q, qd, qdd, p))


def test_inverse_dynamics_matches_euler_lagrange_of_lagrangian_written_from_scratch(cases):
    # Independent of kinetic_energy / potential_energy: hand_lagrangian builds K and P
    # from hand-written mass positions and velocities.
    for p, q, qd, qdd in cases(80):
        assert math.isclose(hand_lagrangian(q, qd, p), model_lagrangian(q, qd, p),
                            rel_tol=1e-12, abs_tol=1e-12)
        tau_el = euler_lagrange_torque(hand_lagrangian, q, qd, qdd, p)
        np.testing.assert_allclose(inverse_dynamics(q, qd, qdd, p), tau_el, rtol=0,
                                   atol=2e-8 * torque_scale(q, qd, qdd, p))


def test_euler_lagrange_check_detects_a_wrong_model(cases):
    # The check above has teeth: the chapter's printed M22 slip (an extra 0.25 m2 l2^2 qdd2
    # in tau_2) misses the Euler-Lagrange torque by far more than the tolerance.
    checked = 0
    for p, q, qd, qdd in cases(20):
        if abs(qdd[1]) < 1.0:
            continue
        wrong = inverse_dynamics(q, qd, qdd, p) + np.array((0.0, 0.25 * p.m2 * p.l2 ** 2 * qdd[1]))
        tau_el = euler_lagrange_torque(hand_lagrangian, q, qd, qdd, p)
        assert np.abs(wrong - tau_el).max() > 1e4 * 2e-8 * torque_scale(q, qd, qdd, p)
        checked += 1
    assert checked >= 10


def test_inverse_and_forward_dynamics_are_inverse(cases, rng):
    for p, q, qd, qdd in cases(300):
        tau = rng.uniform(-50, 50, 2)
        a = forward_dynamics(q, qd, tau, p)
        np.testing.assert_allclose(inverse_dynamics(q, qd, a, p), tau, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(forward_dynamics(q, qd, inverse_dynamics(q, qd, qdd, p), p),
                                   qdd, rtol=1e-8, atol=1e-8)
        # And forward dynamics is M^-1 (tau - C qd - N).
        np.testing.assert_allclose(
            a, np.linalg.solve(mass_matrix(q, p),
                               tau - coriolis_vector(q, qd, p) - gravity_vector(q, p)),
            rtol=1e-9, atol=1e-9)


def test_forward_dynamics_external_force_acts_as_jacobian_transpose(cases, rng):
    for p, q, qd, _ in cases(200):
        tau = rng.uniform(-50, 50, 2)
        f = rng.uniform(-200, 200, 2)
        np.testing.assert_allclose(forward_dynamics(q, qd, tau, p, f_ext=f),
                                   forward_dynamics(q, qd, tau + jacobian(q, p).T @ f, p),
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(forward_dynamics(q, qd, tau, p, f_ext=None),
                                      forward_dynamics(q, qd, tau, p))


def test_power_balance_of_forward_dynamics(cases, rng):
    # dE/dt along the motion equals the power of the joint torques plus that of the
    # external force on C: qd . tau + v . f (no friction in forward_dynamics).
    h = 1e-6
    for p, q, qd, _ in cases(100):
        tau = rng.uniform(-50, 50, 2)
        f = rng.uniform(-100, 100, 2)
        qdd = forward_dynamics(q, qd, tau, p, f_ext=f)
        de = (total_energy(q + h * qd, qd + h * qdd, p)
              - total_energy(q - h * qd, qd - h * qdd, p)) / (2 * h)
        power = qd @ tau + (jacobian(q, p) @ qd) @ f
        scale = 1.0 + abs(qd @ tau) + abs(qd @ jacobian(q, p).T @ f) \
            + abs(qd @ gravity_vector(q, p)) + abs(qd @ mass_matrix(q, p) @ qdd)
        assert abs(de - power) <= 1e-6 * scale


# --------------------------------------------------------------------------------------
# Worked numeric examples at Table 3.1 (m1 = m2 = 2 kg, l1 = l2 = 0.4 m, g = 9.80665)
# --------------------------------------------------------------------------------------

def test_worked_example_q_zero():
    # q = (0, 0): xi = l1 cos 0 = 0.4, iota = l1^2 + l2 xi + l2^2/4 = 0.16 + 0.16 + 0.04 = 0.36
    # M11 = 0.25 m1 l1^2 + m2 iota = 0.25*2*0.16 + 2*0.36 = 0.08 + 0.72 = 0.8
    # M12 = 0.5 m2 l2 (xi + 0.5 l2) = 0.5*2*0.4*(0.4 + 0.2) = 0.24
    # M22 = 0.25 m2 l2^2 = 0.25*2*0.16 = 0.08   (corrected; the printed 0.5 would give 0.16)
    np.testing.assert_allclose(mass_matrix([0, 0], TABLE_31), [[0.8, 0.24], [0.24, 0.08]],
                               rtol=0, atol=1e-15)
    # N1 = (0.5 m1 + m2) g l1 cos0 + 0.5 m2 g l2 cos0 = 3*9.80665*0.4 + 0.4*9.80665
    #    = 11.76798 + 3.92266 = 15.69064;  N2 = 0.5*2*9.80665*0.4 = 3.92266  (N m)
    np.testing.assert_allclose(gravity_vector([0, 0], TABLE_31), [15.69064, 3.92266],
                               rtol=0, atol=1e-12)
    # P(0, 0) = 0: both masses on y = 0.
    assert potential_energy([0, 0], TABLE_31) == 0.0


def test_worked_example_q_half_pi_minus_half_pi():
    # q = (pi/2, -pi/2): cos q2 = 0 so xi = 0, iota = 0.16 + 0 + 0.04 = 0.2
    # M11 = 0.08 + 2*0.2 = 0.48, M12 = 0.5*2*0.4*(0 + 0.2) = 0.08, M22 = 0.08
    # cos q1 = 0, cos(q1 + q2) = 1: N1 = 0 + 0.5*2*9.80665*0.4*1 = 3.92266, N2 = 3.92266
    q = (math.pi / 2, -math.pi / 2)
    np.testing.assert_allclose(mass_matrix(q, TABLE_31), [[0.48, 0.08], [0.08, 0.08]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(gravity_vector(q, TABLE_31), [3.92266, 3.92266],
                               rtol=0, atol=1e-12)
    # P = g (m1 l1/2 + m2 l1) = 9.80665 * (0.4 + 0.8) = 11.76798 J (both masses at y = 0.2
    # and y = 0.4).
    assert math.isclose(potential_energy(q, TABLE_31), 11.76798, rel_tol=1e-13)


def test_worked_example_q_sixth_pi_third_pi():
    # q = (pi/6, pi/3): cos q2 = 0.5 so xi = 0.2, iota = 0.16 + 0.08 + 0.04 = 0.28
    # M11 = 0.08 + 2*0.28 = 0.64, M12 = 0.5*2*0.4*(0.2 + 0.2) = 0.16, M22 = 0.08
    # cos q1 = sqrt(3)/2, q1 + q2 = pi/2 so cos(q1 + q2) = 0:
    # N1 = 3*9.80665*0.4*sqrt(3)/2 = 0.6 sqrt(3) * 9.80665 = 1.0392305 * 9.80665
    #    = 10.1913696..., N2 = 0
    q = (math.pi / 6, math.pi / 3)
    np.testing.assert_allclose(mass_matrix(q, TABLE_31), [[0.64, 0.16], [0.16, 0.08]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(gravity_vector(q, TABLE_31),
                               [0.6 * math.sqrt(3) * G, 0.0], rtol=0, atol=1e-12)
    assert math.isclose(0.6 * math.sqrt(3) * G, 10.1913696, rel_tol=1e-8)


def test_worked_example_coriolis():
    # q2 = pi/2, qd = (1, 2): h = 0.5 m2 l1 l2 sin q2 = 0.5*2*0.4*0.4*1 = 0.16
    # C qd = (-h (2 qd1 qd2 + qd2^2), h qd1^2) = (-0.16*(4 + 4), 0.16) = (-1.28, 0.16)
    np.testing.assert_allclose(coriolis_vector((0.3, math.pi / 2), (1.0, 2.0), TABLE_31),
                               [-1.28, 0.16], rtol=0, atol=1e-14)
    # At q = (0, 0) the forward dynamics of the unactuated arm at rest:
    # qdd = -M^-1 N with M = [[0.8, 0.24], [0.24, 0.08]], det = 0.064 - 0.0576 = 0.0064,
    # M^-1 = [[0.08, -0.24], [-0.24, 0.8]] / 0.0064, N = (15.69064, 3.92266):
    # qdd1 = -(0.08*15.69064 - 0.24*3.92266)/0.0064 = -(1.2552512 - 0.9414384)/0.0064
    #      = -0.3138128/0.0064 = -49.03325 (= -5 g);
    # qdd2 = -(-0.24*15.69064 + 0.8*3.92266)/0.0064 = -(-3.7657536 + 3.138128)/0.0064
    #      = 0.6276256/0.0064 = 98.0665 (= 10 g)   (rad/s^2)
    np.testing.assert_allclose(forward_dynamics([0, 0], [0, 0], [0, 0], TABLE_31),
                               [-49.03325, 98.0665], rtol=1e-12)


# --------------------------------------------------------------------------------------
# Errata of the chapter (docs/model.md, Errata), pinned
# --------------------------------------------------------------------------------------

def test_erratum_m22_is_quarter_m2_l2_squared(rng):
    for p in point_mass_arms(rng, 50):
        q = rng.uniform(-np.pi, np.pi, 2)
        m = mass_matrix(q, p)
        assert math.isclose(m[1, 1], 0.25 * p.m2 * p.l2 ** 2, rel_tol=1e-14)
        printed = printed_mass_matrix(q, p)
        assert math.isclose(printed[1, 1], 2.0 * m[1, 1], rel_tol=1e-14)   # printed is wrong
        # M11 and M12 as printed are right.
        np.testing.assert_allclose(m[0], printed[0], rtol=1e-14)
        # M22 is the second derivative of K in qd2: K(0, qd2) = 1/2 m2 (l2/2)^2 qd2^2.
        assert math.isclose(2.0 * kinetic_energy(q, (0.0, 1.0), p), m[1, 1], rel_tol=1e-13)
    # Inertia adds on top: M22 = 0.25 m2 l2^2 + I2.
    p = ArmParameters(I1=0.01, I2=0.02)
    assert math.isclose(mass_matrix([0, 0], p)[1, 1], 0.08 + 0.02, rel_tol=1e-14)


def test_erratum_printed_tau2_qdd2_coefficient(rng):
    # tau_2 = 0.5 m2 l2 (l1 c2 + 0.5 l2) qdd1 + 0.25 m2 l2^2 qdd2 + 0.5 m2 l1 l2 s2 qd1^2
    #         + 0.5 m2 g l2 cos(q1 + q2); the printed 0.5 m2 l2^2 qdd2 is off by 0.25 m2 l2^2 qdd2.
    for p in point_mass_arms(rng, 50):
        q, qd, qdd = (rng.uniform(-3, 3, 2) for _ in range(3))
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        common = (0.5 * p.m2 * p.l2 * (p.l1 * c2 + 0.5 * p.l2) * qdd[0]
                  + 0.5 * p.m2 * p.l1 * p.l2 * s2 * qd[0] ** 2
                  + 0.5 * p.m2 * p.g * p.l2 * math.cos(q[0] + q[1]))
        tau2 = inverse_dynamics(q, qd, qdd, p)[1]
        assert math.isclose(tau2, common + 0.25 * p.m2 * p.l2 ** 2 * qdd[1],
                            rel_tol=1e-12, abs_tol=1e-12)
        printed = common + 0.5 * p.m2 * p.l2 ** 2 * qdd[1]
        assert math.isclose(printed - tau2, 0.25 * p.m2 * p.l2 ** 2 * qdd[1],
                            rel_tol=1e-9, abs_tol=1e-12)
        # The printed tau_1 is right.
        tau1 = ((0.25 * p.m1 * p.l1 ** 2 + p.m2 * (p.l1 ** 2 + p.l1 * p.l2 * c2
                                                    + 0.25 * p.l2 ** 2)) * qdd[0]
                + 0.5 * p.m2 * p.l2 * (p.l1 * c2 + 0.5 * p.l2) * qdd[1]
                - 0.5 * p.m2 * p.l1 * p.l2 * s2 * (2 * qd[0] * qd[1] + qd[1] ** 2)
                + (0.5 * p.m1 + p.m2) * p.g * p.l1 * math.cos(q[0])
                + 0.5 * p.m2 * p.g * p.l2 * math.cos(q[0] + q[1]))
        assert math.isclose(inverse_dynamics(q, qd, qdd, p)[0], tau1,
                            rel_tol=1e-12, abs_tol=1e-12)


def test_printed_coriolis_and_gravity_are_right(cases):
    for p, q, qd, _ in cases(100):
        if p.I1 or p.I2:
            continue
        np.testing.assert_allclose(coriolis_vector(q, qd, p), printed_coriolis(q, qd, p),
                                   rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(gravity_vector(q, p), printed_gravity(q, p),
                                   rtol=1e-13, atol=1e-13)


def test_erratum_v2_squared_cross_term(rng):
    # v2^2 = (l1^2 + l1 l2 c2 + l2^2/4) qd1^2 + (l1 l2 c2 + l2^2/2) qd1 qd2 + l2^2/4 qd2^2;
    # the chapter prints l2^2/4 in the cross term. kinetic_energy(I = 0) = m1/2 v1^2 + m2/2
    # v2^2 with v1^2 = l1^2/4 qd1^2, so 2 (K - m1 l1^2 qd1^2 / 8) / m2 is v2^2.
    h = 1e-6
    for p in point_mass_arms(rng, 100):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-5, 5, 2)
        c2 = math.cos(q[1])
        v2sq = 2.0 * (kinetic_energy(q, qd, p) - p.m1 * p.l1 ** 2 * qd[0] ** 2 / 8.0) / p.m2
        corrected = ((p.l1 ** 2 + p.l1 * p.l2 * c2 + p.l2 ** 2 / 4) * qd[0] ** 2
                     + (p.l1 * p.l2 * c2 + p.l2 ** 2 / 2) * qd[0] * qd[1]
                     + p.l2 ** 2 / 4 * qd[1] ** 2)
        printed = ((p.l1 ** 2 + p.l1 * p.l2 * c2 + p.l2 ** 2 / 4) * qd[0] ** 2
                   + (p.l1 * p.l2 * c2 + p.l2 ** 2 / 4) * qd[0] * qd[1]
                   + p.l2 ** 2 / 4 * qd[1] ** 2)
        scale = (p.l1 + p.l2) ** 2 * (qd @ qd)
        assert abs(v2sq - corrected) <= 1e-12 * scale
        # The printed form misses (l2^2/4) qd1 qd2, which is far above rounding here.
        assert math.isclose(corrected - printed, p.l2 ** 2 / 4 * qd[0] * qd[1],
                            rel_tol=1e-6, abs_tol=1e-12 * scale)
        # Independently of kinetic_energy: |d/dt of mass 2's position|^2.
        _, plus = link_mass_positions(q + h * qd, p)
        _, minus = link_mass_positions(q - h * qd, p)
        v2 = (plus - minus) / (2 * h)
        assert abs(v2 @ v2 - corrected) <= 1e-7 * (1 + scale)
    # Table 3.1, q = (0, 0), qd = (1, 1): mass 2 sits at (0.6, 0) and moves along y at
    # l1*qd1 + (l2/2)*(qd1 + qd2) = 0.4 + 0.2*2 = 0.8 m/s, so v2^2 = 0.64. Corrected formula:
    # (0.16 + 0.16 + 0.04) + (0.16 + 0.08) + 0.04 = 0.64; printed: 0.36 + 0.20 + 0.04 = 0.60.
    # K = m1/2 (l1/2)^2 qd1^2 + m2/2 v2^2 = 0.04 + 0.64 = 0.68 J.
    assert math.isclose(kinetic_energy([0, 0], [1, 1], TABLE_31), 0.68, rel_tol=1e-13)


def test_erratum_dl_dq1_gravity_term(rng):
    # dL/dq1 = -m1 g (l1/2) c1 - m2 g l1 c1 - m2 g (l2/2) cos(q1 + q2)  (K does not depend
    # on q1). The chapter prints the last term as "- m2 g l2/2 - cos(q1 + q2)".
    h = 1e-6
    printed_off = 0
    for p in point_mass_arms(rng, 100):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-5, 5, 2)
        num = (model_lagrangian(q + h * E[0], qd, p) - model_lagrangian(q - h * E[0], qd, p)) \
            / (2 * h)
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        corrected = -p.m1 * p.g * p.l1 / 2 * c1 - p.m2 * p.g * p.l1 * c1 \
            - p.m2 * p.g * p.l2 / 2 * c12
        printed = -p.m1 * p.g * p.l1 / 2 * c1 - p.m2 * p.g * p.l1 * c1 \
            - p.m2 * p.g * p.l2 / 2 - c12
        scale = p.g * (p.m1 + p.m2) * (p.l1 + p.l2)
        assert abs(num - corrected) <= 1e-7 * scale
        assert math.isclose(-corrected, gravity_vector(q, p)[0], rel_tol=1e-12, abs_tol=1e-12)
        printed_off += abs(printed - corrected) > 1e-4 * scale
    # The printed form disagrees with the Lagrangian at (almost) every random state.
    assert printed_off >= 95
    # Table 3.1, q = (0, pi/2): corrected = -2*9.80665*0.2 - 2*9.80665*0.4 - 0 = -11.76798;
    # printed = -11.76798 - 2*9.80665*0.2 - 0 = -15.69064.
    num = (model_lagrangian((h, math.pi / 2), (0, 0), TABLE_31)
           - model_lagrangian((-h, math.pi / 2), (0, 0), TABLE_31)) / (2 * h)
    assert math.isclose(num, -11.76798, rel_tol=1e-8)


def test_printed_partials_of_lagrangian_are_right(rng):
    # docs/model.md: besides the errata, the chapter's dL/dqd1, dL/dqd2 and dL/dq2 are right.
    # dL/dqd2 = (1/2 m2 l1 l2 c2) qd1 + 1/4 m2 l2^2 qd1 + 1/4 m2 l2^2 qd2 already carries the
    # 1/4 that M22 lost in print.
    hq, hv = 1e-6, 0.1
    for p in point_mass_arms(rng, 50):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-5, 5, 2)
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        m2, l1, l2 = p.m2, p.l1, p.l2
        dl_dqd1 = (0.25 * p.m1 * l1 ** 2 * qd[0] + m2 * (l1 ** 2 + l2 ** 2 / 4) * qd[0]
                   + m2 * l1 * l2 * c2 * qd[0] + 0.5 * m2 * l1 * l2 * c2 * qd[1]
                   + 0.25 * m2 * l2 ** 2 * qd[1])
        dl_dqd2 = 0.5 * m2 * l1 * l2 * c2 * qd[0] + 0.25 * m2 * l2 ** 2 * (qd[0] + qd[1])
        dl_dq2 = (-0.5 * m2 * l1 * l2 * s2 * qd[0] ** 2 - 0.5 * m2 * l1 * l2 * s2 * qd[0] * qd[1]
                  - 0.5 * m2 * l2 * math.cos(q[0] + q[1]) * p.g)

        def L(a, b):
            return model_lagrangian(np.asarray(a), np.asarray(b), p)
        num_qd = [(L(q, qd + hv * E[i]) - L(q, qd - hv * E[i])) / (2 * hv) for i in range(2)]
        num_q2 = (L(q + hq * E[1], qd) - L(q - hq * E[1], qd)) / (2 * hq)
        scale = (p.m1 + p.m2) * (l1 + l2) * ((l1 + l2) * (qd @ qd + 1) + p.g)
        np.testing.assert_allclose(num_qd, (dl_dqd1, dl_dqd2), atol=1e-11 * scale)
        assert abs(num_q2 - dl_dq2) <= 1e-7 * scale


# --------------------------------------------------------------------------------------
# ArmParameters
# --------------------------------------------------------------------------------------

def test_arm_parameters_defaults_are_table_31():
    p = ArmParameters()
    assert (p.m1, p.m2, p.l1, p.l2, p.g, p.I1, p.I2) == (2.0, 2.0, 0.4, 0.4, G, 0.0, 0.0)
    assert p.reach == (0.0, 0.8)


def test_arm_parameters_coerce_to_float_and_are_frozen():
    p = ArmParameters(m1=3, l2=np.float32(0.5))
    assert type(p.m1) is float and type(p.l2) is float and p.m1 == 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.m1 = 1.0  # type: ignore[misc]


@pytest.mark.parametrize('field', ['m1', 'm2', 'l1', 'l2'])
@pytest.mark.parametrize('value', [0.0, -1.0, -1e-300, float('nan'), float('inf'), 'heavy', None,
                                   True, np.True_, '2.0', b'2.0'])
def test_arm_parameters_reject_non_positive_or_non_finite(field, value):
    # a bool or a numeric string is refused, not read as 1.0 or 2.0
    with pytest.raises(Robot2RError, match=rf'^{field}: '):
        ArmParameters(**{field: value})


@pytest.mark.parametrize('field', ['g', 'I1', 'I2'])
@pytest.mark.parametrize('value', [-1e-9, -9.8, float('nan'), float('-inf'), 'x'])
def test_arm_parameters_reject_negative_or_non_finite_g_and_inertia(field, value):
    with pytest.raises(Robot2RError, match=rf'^{field}: '):
        ArmParameters(**{field: value})


def test_arm_parameters_allow_zero_gravity_and_inertia():
    p = ArmParameters(g=0.0, I1=0.0, I2=0.0)
    np.testing.assert_array_equal(gravity_vector([0.3, 0.2], p), [0.0, 0.0])


# --------------------------------------------------------------------------------------
# Architecture
# --------------------------------------------------------------------------------------

def test_model_imports_nothing_of_ros():
    code = ('import sys, robot_2r.model; '
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in '
            '{"rclpy", "rosidl_runtime_py", "sensor_msgs", "geometry_msgs", "rosgraph_msgs", '
            '"std_msgs", "rosbags", "builtin_interfaces"}); '
            'print(",".join(bad)); sys.exit(1 if bad else 0)')
    run = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, f'robot_2r.model imported {run.stdout.strip()} {run.stderr}'


def test_end_effector_mobility_is_j_minv_jt_at_random_states():
    from robot_2r.model.arm import end_effector_mobility
    rng = np.random.default_rng(11)
    for _ in range(200):
        params = ArmParameters(m1=rng.uniform(0.5, 5), m2=rng.uniform(0.5, 5), l1=rng.uniform(0.1, 1),
                               l2=rng.uniform(0.1, 1), I1=rng.uniform(0, 0.1), I2=rng.uniform(0, 0.1))
        q = rng.uniform(-np.pi, np.pi, size=2)
        jac = jacobian(q, params)
        expected = jac @ np.linalg.inv(mass_matrix(q, params)) @ jac.T
        np.testing.assert_allclose(end_effector_mobility(q, params), expected, rtol=1e-10, atol=1e-12)
