"""Tests of robot_2r.model.integrate.rk4_step: the RK4 scheme itself, inputs held over the
step, friction inside the stages, energy conservation of the free arm (double pendulum)
and the order of convergence."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from robot_2r.model import ArmParameters, forward_dynamics, gravity_vector, rk4_step, total_energy

TABLE_31 = ArmParameters()
# Uniform rods of Table 3.1's masses and lengths: I = m l^2 / 12 about each link's centre.
RODS = ArmParameters(I1=2.0 * 0.4 ** 2 / 12, I2=2.0 * 0.4 ** 2 / 12)
ZERO = np.zeros(2)


def random_state(rng, qd_max=5.0):
    return rng.uniform(-np.pi, np.pi, 2), rng.uniform(-qd_max, qd_max, 2)


def random_friction(rng):
    """A symmetric positive definite 2x2 viscous friction matrix, N m s/rad."""
    a = rng.uniform(-1.0, 1.0, (2, 2))
    return a @ a.T + rng.uniform(0.05, 1.0) * np.eye(2)


def textbook_rk4(q, qd, u, dt, params, b):
    """Classic RK4 on y = (q, qd), y' = (qd, M^-1 (u - b qd - C qd - N)), written out."""
    def f(y):
        return np.concatenate((y[2:], forward_dynamics(y[:2], y[2:], u - b @ y[2:], params)))
    y = np.concatenate((q, qd))
    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    y = y + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[:2], y[2:]


def simulate(q, qd, dt, steps, params, tau=ZERO, substeps=1):
    """States after each of ``steps`` steps, shape (steps, 4)."""
    out = np.empty((steps, 4))
    for k in range(steps):
        q, qd = rk4_step(q, qd, tau, dt, params, substeps=substeps)
        out[k, :2], out[k, 2:] = q, qd
    return out


def energy_scale(q0, params):
    """Energy scale of a free swing started at rest at q0: E0 - P_min, the energy above
    the stable rest state (both links hanging down, P_min = -g (m1 l1/2 + m2 (l1 + l2/2))).
    It is the largest kinetic energy the swing can reach, so it measures the motion's size
    independently of where P = 0 is put."""
    p_min = -params.g * (params.m1 * params.l1 / 2 + params.m2 * (params.l1 + params.l2 / 2))
    return total_energy(q0, ZERO, params) - p_min


@functools.cache   # two tests share one 10 s run
def max_energy_drift(q0, dt, seconds, params, substeps=1):
    q0 = np.asarray(q0, dtype=float)
    e0 = total_energy(q0, ZERO, params)
    traj = simulate(q0, ZERO, dt, round(seconds / dt), params, substeps=substeps)
    return max(abs(total_energy(s[:2], s[2:], params) - e0) for s in traj)


# --------------------------------------------------------------------------------------
# The scheme
# --------------------------------------------------------------------------------------

def test_one_step_equals_textbook_rk4_with_friction_in_every_stage(rng, arm):
    for _ in range(100):
        p = arm()
        q, qd = random_state(rng)
        tau = rng.uniform(-20, 20, 2)
        b = random_friction(rng)
        dt = rng.uniform(1e-4, 1e-2)
        got = rk4_step(q, qd, tau, dt, p, b=b)
        want = textbook_rk4(q, qd, tau, dt, p, b)
        np.testing.assert_allclose(np.concatenate(got), np.concatenate(want),
                                   rtol=1e-12, atol=1e-12)


def test_tau_ext_is_added_to_tau_and_held(rng, arm):
    for _ in range(50):
        p = arm()
        q, qd = random_state(rng)
        tau, tau_ext = rng.uniform(-20, 20, 2), rng.uniform(-20, 20, 2)
        a = rk4_step(q, qd, tau, 1e-3, p, tau_ext=tau_ext)
        b = rk4_step(q, qd, tau + tau_ext, 1e-3, p)
        np.testing.assert_array_equal(np.concatenate(a), np.concatenate(b))
        # ...and it does move the arm.
        c = rk4_step(q, qd, tau, 1e-3, p)
        assert not np.array_equal(np.concatenate(a), np.concatenate(c))


def test_substeps_two_equal_two_half_steps(rng, arm):
    # Same arithmetic in the same order, so the results are bit-identical.
    for _ in range(50):
        p = arm()
        q, qd = random_state(rng)
        tau, tau_ext = rng.uniform(-20, 20, 2), rng.uniform(-5, 5, 2)
        b = random_friction(rng)
        dt = 1e-3
        one = rk4_step(q, qd, tau, dt, p, tau_ext=tau_ext, b=b, substeps=2)
        half = rk4_step(q, qd, tau, dt / 2, p, tau_ext=tau_ext, b=b)
        two = rk4_step(*half, tau, dt / 2, p, tau_ext=tau_ext, b=b)
        np.testing.assert_array_equal(np.concatenate(one), np.concatenate(two))
        # And differs from a single full step (so substeps is not ignored).
        full = rk4_step(q, qd, tau, dt, p, tau_ext=tau_ext, b=b)
        assert not np.array_equal(np.concatenate(one), np.concatenate(full))


def test_gravity_held_arm_stays_at_rest(rng, arm):
    for _ in range(50):
        p = arm()
        q = rng.uniform(-np.pi, np.pi, 2)
        qn, qdn = rk4_step(q, ZERO, gravity_vector(q, p), 1e-3, p, substeps=3)
        np.testing.assert_allclose(qn, q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qdn, 0.0, rtol=0, atol=1e-10)


def test_inputs_not_mutated_and_lists_accepted():
    q, qd, tau = np.array([0.1, 0.2]), np.array([0.3, -0.4]), np.array([1.0, 2.0])
    copies = q.copy(), qd.copy(), tau.copy()
    a = rk4_step(q, qd, tau, 1e-3, TABLE_31, tau_ext=tau, b=np.eye(2))
    for x, y in zip((q, qd, tau), copies):
        np.testing.assert_array_equal(x, y)
    b = rk4_step(q.tolist(), qd.tolist(), tau.tolist(), 1e-3, TABLE_31, tau_ext=tau.tolist(),
                 b=np.eye(2).tolist())
    np.testing.assert_array_equal(np.concatenate(a), np.concatenate(b))


def test_friction_dissipates_energy(rng, arm):
    # With tau = 0 and b positive definite, dE/dt = -qd^T b qd <= 0: the energy never rises
    # (beyond integration error) and the arm loses most of its energy above the rest state.
    for _ in range(3):
        p = arm()
        b = random_friction(rng)
        q, qd = random_state(rng, qd_max=2.0)
        e_prev = e0 = total_energy(q, qd, p)
        for _ in range(2000):
            q, qd = rk4_step(q, qd, ZERO, 1e-3, p, b=b)
            e = total_energy(q, qd, p)
            assert e <= e_prev + 1e-9 * (1 + abs(e0))
            e_prev = e
        assert e < e0


# --------------------------------------------------------------------------------------
# Double pendulum: no torque, no friction
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize('name, params, q0, substeps', [
    # Uniform rods (I = m l^2/12), released at rest from q = (0.3, 0.5) rad: link 1 0.3 rad
    # above the horizontal. The motion is chaotic: a 1e-9 rad change of q1 grows to ~0.1 rad
    # within the 10 s. Measured drift: 7e-8 of the scale.
    ('uniform rods, chaotic', RODS, (0.3, 0.5), 1),
    # Table 3.1's point masses (I = 0) from the same chaotic start. With no link inertia,
    # link 2 can spin about its own mass point almost for free (smallest eigenvalue of M is
    # 0.0073 kg m^2 at q2 = 0) and reaches ~70 rad/s, so one 1 ms step is too coarse for 1e-6
    # (see test_point_mass_energy_drift_at_1ms); two RK4 sub-steps per 1 ms step suffice
    # (measured 2.9e-7).
    ('Table 3.1 point masses, chaotic', TABLE_31, (0.3, 0.5), 2),
    # Table 3.1's point masses, a milder (not chaotic) swing, one step per 1 ms: measured
    # 1.2e-7 of the scale.
    ('Table 3.1 point masses, mild', TABLE_31, (-0.37, -1.2), 1),
])
def test_free_arm_conserves_energy_over_10s_at_1ms(name, params, q0, substeps):
    drift = max_energy_drift(q0, 1e-3, 10.0, params, substeps=substeps)
    scale = energy_scale(q0, params)
    assert scale > 7.0   # J: a large swing, not a small oscillation about the rest state
    assert drift < 1e-6 * scale, f'{name}: max |E - E0| = {drift:.3e} J, scale {scale:.3f} J'


def test_point_mass_energy_drift_at_1ms():
    # Pins the known behaviour behind the parametrisation above: Table 3.1 point masses,
    # chaotic start, one RK4 step per 1 ms. Measured max drift 2.5e-4 J = 1.15e-5 of the
    # 22 J scale; halving the step (substeps=2) cuts it ~40x here (fourth-order global
    # error, helped by the chaotic path visiting its fastest states differently).
    q0 = (0.3, 0.5)
    scale = energy_scale(q0, TABLE_31)
    coarse = max_energy_drift(q0, 1e-3, 10.0, TABLE_31)
    assert coarse < 2e-5 * scale
    fine = max_energy_drift(q0, 1e-3, 10.0, TABLE_31, substeps=2)
    assert fine < coarse / 10


# --------------------------------------------------------------------------------------
# Order of convergence
# --------------------------------------------------------------------------------------

def test_global_error_is_fourth_order():
    # What is tested: the GLOBAL error of a fixed horizon. RK4's local (one-step) error is
    # O(h^5); over a fixed horizon T the T/h steps add up to a global error O(h^4), so
    # halving dt cuts it by 2^4 = 16. The error is measured as the largest state error over
    # the whole horizon (a single end-time value can pass near zero by chance), against a
    # reference at dt = 1/8 ms whose own error is (1/8)^4 < 3e-4 of the 1 ms error.
    # Arm with link inertias, released at rest from q = (-1.2, 0.8) rad, T = 1 s; measured
    # ratios 15.9 and 15.9. (The point-mass arm's fast mode is not yet asymptotic at 4 ms,
    # so it is not the right system to measure an order on.)
    p = ArmParameters(I1=0.01, I2=0.02)
    q0 = np.array((-1.2, 0.8))
    ref_dt, seconds = 1e-3 / 8, 1.0
    ref = simulate(q0, ZERO, ref_dt, round(seconds / ref_dt), p)
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        k = round(dt / ref_dt)
        traj = simulate(q0, ZERO, dt, round(seconds / dt), p)
        errors.append(np.abs(traj - ref[k - 1::k]).max())
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(12.0 < r < 20.0 for r in ratios), (errors, ratios)


def test_local_error_is_fifth_order(rng, arm):
    # What is tested: the ONE-STEP error, O(h^5), so halving h cuts it by 2^5 = 32. The
    # exact one-step solution is approximated by 64 RK4 sub-steps (error ~64^-4 of the
    # single step's). At h = 4 ms and 2 ms the one-step errors are ~1e-11 and ~3e-13,
    # well above rounding. Measured ratios over 40 random arms and states: 30.0 to 35.7.
    ratios = []
    for _ in range(40):
        p = arm()
        q, qd = random_state(rng, qd_max=3.0)
        tau = rng.uniform(-5, 5, 2)
        errs = []
        for h in (4e-3, 2e-3):
            exact = np.concatenate(rk4_step(q, qd, tau, h, p, substeps=64))
            errs.append(np.linalg.norm(np.concatenate(rk4_step(q, qd, tau, h, p)) - exact))
        ratios.append(errs[0] / errs[1])
    assert all(26.0 < r < 38.0 for r in ratios), ratios
    assert 30.0 < float(np.median(ratios)) < 34.0


def composed_rk4(q, qd, u, dt, params, b, substeps):
    """The RK4 step with each stage's acceleration composed of robot_2r.model.arm's own
    functions (C(q, qd) qd, N(q), M(q) and the 2x2 solve), as floats in the same order."""
    from robot_2r.model.arm import _coriolis, _gravity, _mass_entries, _solve_2x2
    q1, q2, w1, w2 = float(q[0]), float(q[1]), float(qd[0]), float(qd[1])
    u1, u2 = float(u[0]), float(u[1])
    (b11, b12), (b21, b22) = b

    def accel(a1, a2, v1, v2):
        t1 = u1 - (b11 * v1 + b12 * v2)
        t2 = u2 - (b21 * v1 + b22 * v2)
        c1, c2 = _coriolis(a2, v1, v2, params)
        n1, n2 = _gravity(a1, a2, params)
        m11, m12, m22 = _mass_entries(a2, params)
        return _solve_2x2(m11, m12, m22, t1 - c1 - n1, t2 - c2 - n2)

    h = dt / substeps
    half, sixth = 0.5 * h, h / 6.0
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
    return [q1, q2], [w1, w2]


def test_the_inlined_model_equals_the_arm_functions_bit_for_bit(rng, arm):
    """rk4_step evaluates M, C qd and N written out with the arm's constants taken once:
    the very floats of the arm module's functions, stage by stage, with and without
    friction, over 1-3 sub-steps."""
    for i in range(300):
        p = arm(inertia=bool(i % 2))
        q, qd = random_state(rng)
        tau = rng.uniform(-300, 300, 2)
        b = random_friction(rng) if i % 3 else np.zeros((2, 2))
        dt, substeps = rng.uniform(1e-4, 1e-2), int(rng.integers(1, 4))
        got = rk4_step(q, qd, tau, dt, p, b=b, substeps=substeps)
        want = composed_rk4(q, qd, tau, dt, p, b, substeps)
        assert [got[0].tolist(), got[1].tolist()] == list(want)
