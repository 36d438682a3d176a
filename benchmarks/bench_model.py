"""The model without ROS: the monolithic closed loop (``robot_2r.model.closed_loop.simulate``
with contact) per step, the ceiling of a Python implementation, and the model functions per
call (timeit). Run by benchmarks/bench_graph.py."""
from __future__ import annotations

import gc
import time
import timeit

SCENARIO = 'contact_wall'


def _model_setup():
    import numpy as np

    from robot_2r import config as cfg
    from robot_2r.model.closed_loop import PlantSettings
    from robot_2r.model.simtime import step_ns

    config = cfg.load(scenario=SCENARIO)
    p = cfg.node_parameters(config, 'plant')
    settings = PlantSettings(arm=cfg.arm_parameters(p), dt_ns=step_ns(p['dt']), substeps=p['substeps'],
                             friction=np.array(p['friction'], dtype=float).reshape(2, 2),
                             torque_limit=np.array(p['torque_limit'], dtype=float))
    return config, p, settings


def run_monolithic(duration: float, repeats: int = 3) -> dict:
    from robot_2r import config as cfg
    from robot_2r.model.closed_loop import simulate

    config, p, settings = _model_setup()
    ellipse = cfg.ellipse(cfg.node_parameters(config, 'trajectory_generator'))
    gains = cfg.gains(cfg.node_parameters(config, 'impedance_controller'))
    ce = cfg.node_parameters(config, 'contact_emulator')
    contact = (cfg.contact_shape(ce), cfg.contact_parameters(ce))
    steps = round(duration * 1e9) // settings.dt_ns
    times = []
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter_ns()
        out = simulate(settings=settings, ellipse=ellipse, gains=gains, steps=steps,
                       q0=p['initial_position'], qd0=p['initial_velocity'], contact=contact)
        times.append(time.perf_counter_ns() - t0)
    in_contact = int((abs(out['wrench']).sum(axis=1) > 0).sum())
    best = min(times) / steps / 1e3
    return {'steps': steps, 'repeats': repeats, 'mean_us_best': best,
            'mean_us_runs': [t / steps / 1e3 for t in times],
            'real_time_factor': settings.dt / (best * 1e-6), 'steps_in_contact': in_contact}


def run_model_functions(target_s: float = 0.04, repeats: int = 5) -> dict:
    import numpy as np

    from robot_2r import config as cfg
    from robot_2r.model import arm as A
    from robot_2r.model.closed_loop import plant_step
    from robot_2r.model.contact import contact_force
    from robot_2r.model.control import impedance_control
    from robot_2r.model.integrate import rk4_step
    from robot_2r.model.trajectory import target

    config, p, settings = _model_setup()
    arm = settings.arm
    gains = cfg.gains(cfg.node_parameters(config, 'impedance_controller'))
    ellipse = cfg.ellipse(cfg.node_parameters(config, 'trajectory_generator'))
    ce = cfg.node_parameters(config, 'contact_emulator')
    shape, cparams = cfg.contact_shape(ce), cfg.contact_parameters(ce)
    q, qd = np.array([0.4, -1.2]), np.array([0.5, -0.3])
    tau, qdd, ext = np.array([12.0, 3.0]), np.array([1.0, -2.0]), np.array([0.5, -0.2])
    b = settings.friction if settings.has_friction else None
    p_t, v_t = target(1.234, ellipse)
    mob = A.end_effector_mobility(q, arm)
    # in contact: 2 mm inside the wall (face x = -0.2 m), pressing in and sliding
    p_in, v_in = np.array([-0.202, 0.4]), np.array([-0.1, 0.5])
    p_out = np.array([-0.1, 0.4])
    force = np.array([5.0, -1.0])
    # (label, the call as shown in the report, the call, in the list)
    cases = [
        ('forward_kinematics', 'A.forward_kinematics(q, arm)',
         lambda: A.forward_kinematics(q, arm), True),
        ('jacobian', 'A.jacobian(q, arm)', lambda: A.jacobian(q, arm), True),
        ('mass_matrix', 'A.mass_matrix(q, arm)', lambda: A.mass_matrix(q, arm), True),
        ('coriolis_vector', 'A.coriolis_vector(q, qd, arm)',
         lambda: A.coriolis_vector(q, qd, arm), True),
        ('gravity_vector', 'A.gravity_vector(q, arm)', lambda: A.gravity_vector(q, arm), True),
        ('forward_dynamics', 'A.forward_dynamics(q, qd, tau, arm)',
         lambda: A.forward_dynamics(q, qd, tau, arm), True),
        ('inverse_dynamics', 'A.inverse_dynamics(q, qd, qdd, arm)',
         lambda: A.inverse_dynamics(q, qd, qdd, arm), True),
        ('rk4_step', 'rk4_step(q, qd, tau, dt, arm, tau_ext=ext, b=b, substeps=substeps)',
         lambda: rk4_step(q, qd, tau, dt, arm, tau_ext=ext, b=b, substeps=substeps), True),
        ('impedance_control', 'impedance_control(q, qd, p_t, v_t, arm, gains)',
         lambda: impedance_control(q, qd, p_t, v_t, arm, gains), True),
        ('contact_force', 'contact_force(p_in, v_in, shape, cparams, mobility=mob, dt=dt)',
         lambda: contact_force(p_in, v_in, shape, cparams, mobility=mob, dt=dt), True),
        # extras, not in the list
        ('contact_force (out of contact)',
         'contact_force(p_out, v_in, shape, cparams, mobility=mob, dt=dt)',
         lambda: contact_force(p_out, v_in, shape, cparams, mobility=mob, dt=dt), False),
        ('end_effector_mobility', 'A.end_effector_mobility(q, arm)',
         lambda: A.end_effector_mobility(q, arm), False),
        ('external_torque', 'A.external_torque(q, force, arm)',
         lambda: A.external_torque(q, force, arm), False),
        ('target', 'target(1.234, ellipse)', lambda: target(1.234, ellipse), False),
        ('plant_step', 'plant_step(q, qd, tau, force, settings)',
         lambda: plant_step(q, qd, tau, force, settings), False),
    ]
    dt, substeps = settings.dt, settings.substeps
    out = {}
    for label, call, func, listed in cases:
        # A callable, not a statement string: one Python call (~0.05 us) more per timing.
        timer = timeit.Timer(func)
        number = 1
        while (spent := timer.timeit(number)) < target_s / 10:
            number *= 2
        number = max(1, round(number * target_s / spent))
        best = min(timer.repeat(repeats, number)) / number
        out[label] = {'us': best * 1e6, 'listed': listed, 'call': call}
    return out


