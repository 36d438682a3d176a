"""Metrics with known answers: synthetic paths with a known error, known force profiles."""
from __future__ import annotations

import math

import numpy as np
import pytest
import synthetic

from robot_2r.analysis import metrics
from robot_2r.analysis.bag import load_run
from robot_2r.model import ArmParameters, forward_kinematics, jacobian

DT = 1e-3


def _run(tmp_path, rec, name='bag'):
    return load_run(synthetic.write_bag(tmp_path / name, rec))


def test_vectorised_kinematics_equal_the_model():
    rng = np.random.default_rng(3)
    q = rng.uniform(-math.pi, math.pi, size=(50, 2))
    qd = rng.normal(size=(50, 2))
    f = rng.normal(size=(50, 2))
    arm = ArmParameters(l1=0.45, l2=0.3)
    p = metrics.end_effector(q, arm.l1, arm.l2)
    jac = metrics.jacobians(q, arm.l1, arm.l2)
    v = metrics.end_effector_velocity(q, qd, arm.l1, arm.l2)
    tau = metrics.joint_torque_of_force(q, f, arm.l1, arm.l2)
    for k in range(len(q)):
        np.testing.assert_allclose(p[k], forward_kinematics(q[k], arm), rtol=0, atol=1e-15)
        np.testing.assert_allclose(jac[k], jacobian(q[k], arm), rtol=0, atol=1e-15)
        np.testing.assert_allclose(v[k], jacobian(q[k], arm) @ qd[k], rtol=0, atol=1e-14)
        np.testing.assert_allclose(tau[k], jacobian(q[k], arm).T @ f[k], rtol=0, atol=1e-14)


def test_constant_offset_gives_that_error_everywhere(tmp_path):
    rec = synthetic.tracking_recording(2.0, lambda t: np.stack((0.003 + 0 * t, 0 * t), axis=1))
    m = metrics.compute(_run(tmp_path, rec))
    tr = m['tracking']
    for key in ('rms_m', 'max_m', 'rms_after_settle_m', 'max_after_settle_m', 'final_m'):
        assert tr[key] == pytest.approx(0.003, abs=1e-12), key
    assert tr['time_within_threshold_s'] == 0.0        # inside 5 mm from the first sample
    m2 = metrics.compute(_run(tmp_path, rec, 'again'), threshold=0.002)
    assert m2['tracking']['time_within_threshold_s'] is None   # never inside 2 mm
    assert m['kind'] == 'free' and m['contact'] is None


def test_sinusoidal_error_rms(tmp_path):
    amp, w = 0.004, 2 * math.pi * 1.5
    rec = synthetic.tracking_recording(2.0, lambda t: np.stack((amp * np.sin(w * t), 0 * t), axis=1))
    run = _run(tmp_path, rec)
    tr = metrics.compute(run)['tracking']
    e = np.abs(amp * np.sin(w * run.t))
    assert tr['rms_m'] == pytest.approx(math.sqrt(np.mean(e * e)), abs=1e-12)
    assert tr['rms_m'] == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    assert tr['max_m'] == pytest.approx(amp, rel=1e-6)
    after = run.t >= 1.0
    assert tr['rms_after_settle_m'] == pytest.approx(math.sqrt(np.mean(e[after] ** 2)), abs=1e-12)


def test_decaying_error_time_within_threshold_and_convergence(tmp_path):
    a, tau = 0.1, 0.25
    rec = synthetic.tracking_recording(5.0, lambda t: np.stack((a * np.exp(-t / tau), 0 * t), axis=1))
    run = _run(tmp_path, rec)
    tr = metrics.compute(run, threshold=0.005, converge_tol=0.001)['tracking']
    # |e| = a exp(-t/tau) <= 5 mm from t = tau ln(a / 5 mm), to one step.
    assert tr['time_within_threshold_s'] == pytest.approx(tau * math.log(a / 0.005), abs=DT)
    # Period T = 2 s: |p(t) - p(t+T)| = a exp(-t/tau) (1 - exp(-T/tau)) <= 1 mm.
    period = 2.0
    expect = tau * math.log(a * (1 - math.exp(-period / tau)) / 0.001)
    assert tr['time_to_converge_s'] == pytest.approx(expect, abs=DT)
    assert tr['max_m'] == pytest.approx(a, abs=1e-12)


def test_convergence_needs_a_full_period(tmp_path):
    rec = synthetic.tracking_recording(1.5, lambda t: np.zeros((len(t), 2)))
    assert metrics.compute(_run(tmp_path, rec))['tracking']['time_to_converge_s'] is None


def test_convergence_to_a_fixed_target(tmp_path):
    # f = 0: the target stands still and the steady state is the final position.
    cfg = synthetic.with_offset_config(synthetic.resolved_config('free'),
                                       trajectory_generator={'f': 0.0})
    a, tau = 0.05, 0.2
    rec = synthetic.tracking_recording(2.0, lambda t: np.stack((0 * t, a * np.exp(-t / tau)), axis=1),
                                       config=cfg)
    run = _run(tmp_path, rec)
    final = a * math.exp(-2.0 / tau)
    expect = tau * math.log(a / (0.001 + final))   # |off(t) - off(end)| <= 1 mm
    assert metrics.target_period(run) is None
    assert metrics.compute(run)['tracking']['time_to_converge_s'] == pytest.approx(expect, abs=2 * DT)


def _pulses(n):
    """Two rectangular pushes along +x: 20 N on steps [200, 500), 50 N on [1200, 1300)."""
    force = np.zeros((n, 2))
    force[200:500, 0] = 20.0
    force[1200:1300, 0] = 50.0
    return force, force[:, 0] / 1e4        # penetration F / k, k = 1e4 N/m


def test_known_force_profile(tmp_path):
    n = 2001
    force, pen = _pulses(n)
    rec = synthetic.tracking_recording(2.0, lambda t: np.zeros((len(t), 2)), contact=(force, pen))
    m = metrics.compute(_run(tmp_path, rec))
    c = m['contact']
    assert m['kind'] == 'contact'
    assert c['peak_force_N'] == 50.0
    assert c['peak_force_at_s'] == 1.2
    assert c['mean_force_in_contact_N'] == pytest.approx((20 * 300 + 50 * 100) / 400, abs=1e-12)
    assert c['max_penetration_m'] == 0.005
    assert c['time_in_contact_s'] == pytest.approx(0.4, abs=1e-12)
    assert c['episodes'] == 2
    assert c['first_contact_s'] == 0.2
    assert c['intervals_s'] == [[0.2, 0.5], [1.2, 1.3]]
    assert c['contact_fraction'] == pytest.approx(400 / n)
    # The external effort of the plant is J^T F of the previous step.
    assert m['consistency']['external_effort_vs_contact_Nm'] == pytest.approx(0.0, abs=1e-12)


def test_peaks_after_the_transient(tmp_path):
    """The start-up's pushes (the first 1 s) set the whole-run peaks; the peaks after
    settle_s are those of the rest: the contact's 30 N at 1.5 s, the command's 12 N m."""
    n = 2001
    force = np.zeros((n, 2))
    force[200:500, 0] = 80.0                # an impact inside the transient
    force[1400:1600, 1] = -30.0             # the steady contact, 30 N in magnitude
    force[1500, 1] = -31.0
    rec = synthetic.tracking_recording(2.0, lambda t: np.zeros((len(t), 2)), contact=(force, force[:, 0] / 1e4))
    rec.tau_command = np.zeros((n, 2))
    rec.tau_command[0] = [281.0, -136.0]    # the first step, 0.7 m from the target
    rec.tau_command[999] = [0.0, 90.0]      # the transient's last step (t = 0.999 s)
    rec.tau_command[1000:, 0] = 6.0 * np.sin(np.arange(n - 1000) * 0.01)
    rec.tau_command[1234, 0] = -12.0
    rec.tau_command[1700, 1] = -7.5
    m = metrics.compute(_run(tmp_path, rec))
    c, tq = m['contact'], m['torques']
    assert (c['peak_force_N'], c['peak_force_at_s']) == (80.0, 0.2)
    assert (c['peak_force_after_settle_N'], c['peak_force_after_settle_at_s']) == (31.0, 1.5)
    assert tq['peak_command_Nm'] == [281.0, 136.0]
    assert tq['peak_command_after_settle_Nm'] == [12.0, 7.5]
    later = metrics.compute(_run(tmp_path, rec, 'again'), settle=1.6)   # the window follows settle
    assert later['contact']['peak_force_after_settle_N'] == 0.0
    assert later['torques']['peak_command_after_settle_Nm'][1] == 7.5
    short = metrics.compute(_run(tmp_path, rec, 'short'), settle=5.0)   # no sample after it
    assert short['contact']['peak_force_after_settle_N'] is None
    assert short['contact']['peak_force_after_settle_at_s'] is None
    assert short['torques']['peak_command_after_settle_Nm'] is None


def test_power_balance_agrees_to_rounding(tmp_path, sim_bags):
    for name, bag in sim_bags.items():
        pb = metrics.compute(load_run(bag))['power_balance']
        assert pb['peak_power_W'] > 1.0, name
        assert pb['relative_difference'] < 1e-12, name


def test_power_balance_and_consistency_catch_a_wrong_term(tmp_path, sim_recordings):
    rec = sim_recordings['free']
    rec.terms = rec.terms.copy()
    rec.terms[100:, 4] *= 1.01          # tau_i1 off by 1 %
    m = metrics.compute(_run(tmp_path, rec))
    assert m['power_balance']['relative_difference'] > 1e-4
    assert m['consistency']['command_vs_terms_Nm'] > 1e-3


def test_simulated_runs_are_self_consistent(sim_bags):
    for name, bag in sim_bags.items():
        m = metrics.compute(load_run(bag))
        for key, value in m['consistency'].items():
            assert value < 1e-9, (name, key)
        assert m['torques']['peak_command_Nm'] == pytest.approx([280.8233812287, 136.4890306144])


def test_contact_intervals():
    t = np.arange(10) * 0.1
    flag = np.array([1, 1, 0, 0, 1, 0, 0, 0, 1, 1], dtype=bool)
    spans = metrics.contact_intervals(t, flag, 0.1)
    np.testing.assert_allclose(spans, [(0.0, 0.2), (0.4, 0.5), (0.8, 1.0)], atol=1e-12)
    assert metrics.contact_intervals(t, np.zeros(10, bool), 0.1) == []


def test_time_within_and_first_time_staying():
    t = np.arange(6) * 1.0
    assert metrics.time_within(t, np.array([9, 1, 9, 1, 1, 1.0]), 2.0) == 3.0
    assert metrics.time_within(t, np.array([1, 1, 1, 1, 1, 9.0]), 2.0) is None
    assert metrics.time_within(t, np.array([1, np.nan, 1, 1, 1, 1.0]), 2.0) == 0.0
