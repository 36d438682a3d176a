"""Tests of robot_2r.model.control: the impedance law with gravity and friction
compensation (eqs. 3.9-3.11) and the friction-compensation sign erratum."""
from __future__ import annotations

import numpy as np

from robot_2r.model import (
    ArmParameters,
    Ellipse,
    ImpedanceGains,
    forward_dynamics,
    forward_kinematics,
    gravity_vector,
    impedance_control,
    jacobian,
    rk4_step,
    target,
)

TABLE_31 = ArmParameters()


def spd(rng, lo, hi):
    """A random symmetric positive definite 2x2 matrix with eigenvalues in [lo, hi]."""
    c, s = np.cos(a := rng.uniform(0, np.pi)), np.sin(a)
    rot = np.array(((c, -s), (s, c)))
    return rot @ np.diag(rng.uniform(lo, hi, 2)) @ rot.T


def random_gains(rng):
    return ImpedanceGains(K=spd(rng, 10, 2000), D=spd(rng, 1, 200), b_hat=spd(rng, 0.01, 2))


def random_situation(rng, arm):
    p = arm()
    q = rng.uniform(-np.pi, np.pi, 2)
    qd = rng.uniform(-5, 5, 2)
    p_target = rng.uniform(-1, 1, 2) * (p.l1 + p.l2)
    v_target = rng.uniform(-2, 2, 2)
    return p, q, qd, p_target, v_target


def test_worked_example_table_31():
    # q = qd = 0, target (0.3, 0.5) at rest: p = (0.8, 0), v = 0,
    # F = 600 (0.3 - 0.8, 0.5 - 0) + 100 (0 - 0) = (-300, 300) N,
    # J(0) = [[0, 0], [0.8, 0.4]] so tau_i = J^T F = (0*-300 + 0.8*300, 0*-300 + 0.4*300)
    # = (240, 120) N m; tau_g = N(0) = (15.69064, 3.92266); tau_f = b_hat * 0 = 0;
    # tau = (255.69064, 123.92266) N m.
    t = impedance_control([0, 0], [0, 0], [0.3, 0.5], [0, 0], TABLE_31,
                          ImpedanceGains.isotropic())
    np.testing.assert_allclose(t.p, (0.8, 0.0), atol=1e-15)
    np.testing.assert_allclose(t.v, (0.0, 0.0), atol=0)
    np.testing.assert_allclose(t.force, (-300.0, 300.0), rtol=1e-13)
    np.testing.assert_allclose(t.tau_i, (240.0, 120.0), rtol=1e-13)
    np.testing.assert_allclose(t.tau_g, (15.69064, 3.92266), rtol=1e-13)
    np.testing.assert_array_equal(t.tau_f, (0.0, 0.0))
    np.testing.assert_allclose(t.tau, (255.69064, 123.92266), rtol=1e-13)
    # With motion and friction: qd = (1, -1), target velocity 0, b_hat = 0.5 I:
    # v = J qd = (0, 0.8 - 0.4) = (0, 0.4) m/s, F = (-300, 300 - 100*0.4) = (-300, 260) N,
    # tau_i = (0.8*260, 0.4*260) = (208, 104), tau_f = 0.5 (1, -1) = (0.5, -0.5),
    # tau = (15.69064 + 0.5 + 208, 3.92266 - 0.5 + 104) = (224.19064, 107.42266) N m.
    t = impedance_control([0, 0], [1, -1], [0.3, 0.5], [0, 0], TABLE_31,
                          ImpedanceGains.isotropic(b_hat=0.5))
    np.testing.assert_allclose(t.v, (0.0, 0.4), atol=1e-15)
    np.testing.assert_allclose(t.force, (-300.0, 260.0), rtol=1e-13)
    np.testing.assert_allclose(t.tau_f, (0.5, -0.5), rtol=1e-15)
    np.testing.assert_allclose(t.tau, (224.19064, 107.42266), rtol=1e-13)


def test_isotropic_gains_are_table_31_by_default():
    g = ImpedanceGains.isotropic()
    np.testing.assert_array_equal(g.K, 600.0 * np.eye(2))
    np.testing.assert_array_equal(g.D, 100.0 * np.eye(2))
    np.testing.assert_array_equal(g.b_hat, np.zeros((2, 2)))


def test_terms_follow_the_control_law(rng, arm):
    for _ in range(200):
        p, q, qd, pt, vt = random_situation(rng, arm)
        g = random_gains(rng)
        t = impedance_control(q, qd, pt, vt, p, g)
        jac = jacobian(q, p)
        pos = forward_kinematics(q, p)
        np.testing.assert_allclose(t.p, pos, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(t.v, jac @ qd, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(t.force, g.K @ (pt - pos) + g.D @ (vt - jac @ qd),
                                   rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(t.tau_g, gravity_vector(q, p), rtol=1e-14, atol=1e-13)
        np.testing.assert_allclose(t.tau_f, g.b_hat @ qd, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(t.tau_i, jac.T @ t.force, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(t.tau, t.tau_g + t.tau_f + t.tau_i, rtol=1e-14, atol=1e-12)


def test_power_balance_joint_and_end_effector(rng, arm):
    # Eq. 3.10: tau_i . qd = F . v, to rounding.
    for _ in range(300):
        p, q, qd, pt, vt = random_situation(rng, arm)
        t = impedance_control(q, qd, pt, vt, p, random_gains(rng))
        joint, tip = t.tau_i @ qd, t.force @ t.v
        scale = np.abs(t.tau_i) @ np.abs(qd) + np.abs(t.force) @ np.abs(t.v)
        assert abs(joint - tip) <= 1e-13 * scale


def test_spring_pulls_toward_target_and_damper_opposes_velocity(rng, arm):
    for _ in range(100):
        p, q, qd, pt, _ = random_situation(rng, arm)
        g = random_gains(rng)
        at_rest = impedance_control(q, (0.0, 0.0), pt, (0.0, 0.0), p, g)
        assert at_rest.force @ (pt - at_rest.p) > 0.0        # K positive definite
        on_target = impedance_control(q, qd, forward_kinematics(q, p), (0.0, 0.0), p, g)
        assert on_target.force @ on_target.v <= 0.0           # D positive definite


def test_zero_error_gives_zero_force_and_compensation_only(rng, arm):
    for _ in range(200):
        p, q, qd, _, _ = random_situation(rng, arm)
        g = random_gains(rng)
        t = impedance_control(q, qd, forward_kinematics(q, p), jacobian(q, p) @ qd, p, g)
        np.testing.assert_allclose(t.force, 0.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(t.tau_i, 0.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(t.tau, gravity_vector(q, p) + g.b_hat @ qd,
                                   rtol=1e-13, atol=1e-12)


def test_erratum_friction_compensation_cancels_plant_friction(rng, arm):
    # The plant applies friction -b qd; the controller's tau_f = +b_hat qd. With b_hat == b
    # the arm with friction accelerates exactly like the frictionless arm driven without
    # compensation (b_hat = 0). The chapter's sign (tau_f = -b qd) would double the friction
    # instead, which the last assertion shows is far off.
    for _ in range(200):
        p, q, qd, pt, vt = random_situation(rng, arm)
        b = spd(rng, 0.05, 3.0)
        base = random_gains(rng)
        comp = ImpedanceGains(K=base.K, D=base.D, b_hat=b)
        none = ImpedanceGains(K=base.K, D=base.D, b_hat=np.zeros((2, 2)))
        tau_comp = impedance_control(q, qd, pt, vt, p, comp).tau
        tau_none = impedance_control(q, qd, pt, vt, p, none).tau
        with_friction = forward_dynamics(q, qd, tau_comp - b @ qd, p)
        frictionless = forward_dynamics(q, qd, tau_none, p)
        np.testing.assert_allclose(with_friction, frictionless, rtol=1e-9, atol=1e-9)
        # The same through the plant's own friction model (inside rk4_step): over a
        # vanishing step the velocity change per second is the acceleration (Richardson
        # extrapolation of two steps removes the O(h) term).
        def rate(h):
            return (rk4_step(q, qd, tau_comp, h, p, b=b)[1] - qd) / h
        h = 1e-6
        np.testing.assert_allclose(2.0 * rate(h / 2) - rate(h), frictionless, rtol=1e-6, atol=1e-6)
        # Compensation injects power: qd . tau_f = qd^T b qd >= 0.
        assert impedance_control(q, qd, pt, vt, p, comp).tau_f @ qd >= 0.0
        # Wrong sign: tau_f = -b qd leaves -2 b qd of friction uncancelled.
        wrong = forward_dynamics(q, qd, tau_none - b @ qd - b @ qd, p)
        if np.linalg.norm(b @ qd) > 0.1:
            assert np.abs(wrong - frictionless).max() > 1e-3


def test_closed_loop_regulates_to_a_static_target_despite_friction():
    # Table 3.1 arm with joint friction b = 0.5 I, compensated (b_hat = b), controller at
    # 1 kHz with zero-order hold, static target (0.3, 0.5) inside the workspace. Gravity
    # and friction are cancelled, so the closed loop is the arm plus a spring-damper on C:
    # it comes to rest with C on the target.
    b = 0.5 * np.eye(2)
    gains = ImpedanceGains.isotropic(b_hat=0.5)
    q, qd = np.zeros(2), np.zeros(2)
    goal = np.array((0.3, 0.5))
    for _ in range(4000):
        t = impedance_control(q, qd, goal, (0.0, 0.0), TABLE_31, gains)
        q, qd = rk4_step(q, qd, t.tau, 1e-3, TABLE_31, b=b)
    assert np.linalg.norm(forward_kinematics(q, TABLE_31) - goal) < 1e-4
    assert np.abs(qd).max() < 1e-3


def test_closed_loop_tracks_table_31_ellipse():
    # Table 3.1 end to end: start at q = 0 (C at (0.8, 0)), follow eq. 3.12 at 1 kHz. After
    # the 2 s transient, C stays within 2 cm of the moving target (measured ~1.0 cm: the
    # spring-damper lags the target moving at up to 0.94 m/s) and never leaves the reach.
    ellipse = Ellipse()
    gains = ImpedanceGains.isotropic()
    q, qd = np.zeros(2), np.zeros(2)
    dt, worst = 1e-3, 0.0
    for k in range(4000):
        pt, vt = target(k * dt, ellipse)
        t = impedance_control(q, qd, pt, vt, TABLE_31, gains)
        q, qd = rk4_step(q, qd, t.tau, dt, TABLE_31)
        if k >= 2000:
            worst = max(worst, np.linalg.norm(forward_kinematics(q, TABLE_31)
                                              - target((k + 1) * dt, ellipse)[0]))
    assert worst < 0.02
