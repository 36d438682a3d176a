"""examples/: nodes that know only the topic contract take a role in a lockstep run.

Each example is checked three ways: its control (or target, or contact) law against the
suite's model, one message at a time; its closed loop, run in lockstep with the rest of
the suite (in-process and as a process of its own, twice each), against an independent
monolithic loop of the same law built from robot_2r.model (to 1e-9 rad); and the two bags
of the same run against each other, field by field. The monolithic loop itself is checked
against a suite run that needs no example (the full suite, free motion).
"""
from __future__ import annotations

import ast
import importlib.util
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

import robot_2r  # noqa: E402
from robot_2r.domain import DomainLock, ros_environment  # noqa: E402
from robot_2r.model.arm import ArmParameters, forward_kinematics, gravity_vector  # noqa: E402
from robot_2r.model.closed_loop import PlantSettings, plant_step  # noqa: E402
from robot_2r.model.control import ImpedanceGains, impedance_control  # noqa: E402
from robot_2r.model.simtime import seconds_from_ns  # noqa: E402
from robot_2r.model.trajectory import Ellipse, target  # noqa: E402
from robot_2r.testing import isolated_context, message_fields, read_bag_messages  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / 'examples'
DT_NS = 1_000_000          # config/robot_2r.yaml: dt 0.001 s
DURATION = 0.5             # s of simulated time per lockstep run
STEPS = 500
ARM = ArmParameters()      # Table 3.1, as config/robot_2r.yaml
SETTINGS = PlantSettings(arm=ARM, dt_ns=DT_NS, torque_limit=(1000.0, 1000.0))
GAINS = ImpedanceGains.isotropic(600.0, 100.0)  # impedance_controller's defaults

# The parameters each example runs with in the lockstep tests (not all defaults, so that
# passing them is tested too).
PD = {'q_ref': [0.3, 1.2], 'kp': 80.0, 'kd': 8.0}
EIGHT = {'bx': 0.0, 'by': 0.5, 'ax': 0.12, 'ay': 0.08, 'w': math.pi / 2}
FLOOR = {'y0': 0.45, 'k': 2000.0}



def load_example(name: str):
    """examples/<name>.py as a module, loaded from its path (examples/ is no package)."""
    spec = importlib.util.spec_from_file_location(f'examples_{name}', EXAMPLES / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --- the laws, written again from robot_2r.model -----------------------------------------

def pd_law(q, qd, *, q_ref, kp, kd):
    """tau = N(q) + kp (q_ref - q) - kd qd (N m), N from the suite's model."""
    return gravity_vector(q, ARM) + kp * (np.asarray(q_ref) - q) - kd * np.asarray(qd)


def figure_eight(t, *, bx, by, ax, ay, w):
    """Target position (m) and its exact time derivative (m/s) at t s."""
    return (np.array((bx + ax * math.sin(w * t), by + ay * math.sin(2 * w * t))),
            np.array((ax * w * math.cos(w * t), 2 * ay * w * math.cos(2 * w * t))))


def floor_force(q, *, y0, k):
    """Force (N) of the floor y = y0 (a linear spring, no friction) on point C."""
    y = forward_kinematics(q, ARM)[1]
    return np.array((0.0, k * (y0 - y) if y < y0 else 0.0))


def monolithic(control, steps, *, settings=SETTINGS, q0=(0.0, 0.0), qd0=(0.0, 0.0), contact=None):
    """The lockstep loop without ROS: tau_k = control(t_k, q_k, qd_k), the contact force
    F_k = contact(q_k), both held over [t_k, t_k+1) by the plant's step (RK4). Returns q_k
    for k = 0..steps, shape (steps + 1, 2)."""
    q, qd = np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float)
    path = [q]
    for k in range(steps):
        t = seconds_from_ns(k * settings.dt_ns)
        force = None if contact is None else contact(q)
        q, qd, *_ = plant_step(q, qd, control(t, q, qd), force, settings)
        path.append(q)
    return np.array(path)


def pd_reference(steps=STEPS, settings=SETTINGS):
    return monolithic(lambda t, q, qd: pd_law(q, qd, **PD), steps, settings=settings)


def eight_reference(steps=STEPS):
    return monolithic(lambda t, q, qd: impedance_control(q, qd, *figure_eight(t, **EIGHT), ARM, GAINS).tau,
                      steps)


def floor_start():
    """Joint angles (q2 > 0) putting C at the ellipse's start (0.3, 0.5), above the
    floor, so that the run does not begin inside it."""
    x, y = 0.3, 0.5
    c2 = (x * x + y * y - ARM.l1 ** 2 - ARM.l2 ** 2) / (2 * ARM.l1 * ARM.l2)
    q2 = math.acos(c2)
    q1 = math.atan2(y, x) - math.atan2(ARM.l2 * math.sin(q2), ARM.l1 + ARM.l2 * math.cos(q2))
    return [q1, q2]


def floor_reference(steps=STEPS):
    ellipse = Ellipse()
    return monolithic(lambda t, q, qd: impedance_control(q, qd, *target(t, ellipse), ARM, GAINS).tau,
                      steps, q0=floor_start(), contact=lambda q: floor_force(q, **FLOOR))


# --- the examples are plain rclpy ---------------------------------------------------------

@pytest.mark.parametrize('name', ['pd_controller', 'figure_eight', 'spring_floor'])
def test_an_example_imports_nothing_of_robot_2r(name):
    source = (EXAMPLES / f'{name}.py').read_text()
    tree = ast.parse(source)
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert not {m for m in imported if m.split('.')[0] == 'robot_2r'}
    assert ast.get_docstring(tree) and 'def main(' in source
    assert len(source.splitlines()) <= 90


class _Capture:
    """Stands in for a publisher: keeps what would have been published."""

    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)


def _build(module, cls, params, context):
    from rclpy.parameter import Parameter
    return getattr(module, cls)(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])


def _joint_state(sec, nanosec, q, qd):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.name = ['joint1', 'joint2']
    msg.position, msg.velocity, msg.effort = list(q), list(qd), [0.0, 0.0]
    return msg


def test_the_pd_controller_answers_with_the_pd_law():
    with isolated_context() as context:
        node = _build(load_example('pd_controller'), 'PdController', PD, context)
        node.pub = _Capture()
        rng = np.random.default_rng(1)
        for k in range(20):
            q, qd = rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
            node.on_state(_joint_state(k, 1000 * k, q, qd))
            cmd = node.pub.sent[-1]
            assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (k, 1000 * k)
            assert list(cmd.name) == ['joint1', 'joint2'] and not cmd.position and not cmd.velocity
            assert np.allclose(cmd.effort, pd_law(q, qd, **PD), rtol=0, atol=1e-12)
        node.destroy_node()


def test_the_pd_controller_defaults_are_table_3_1():
    with isolated_context() as context:
        node = load_example('pd_controller').PdController(context=context)
        node.pub = _Capture()
        node.on_state(_joint_state(0, 0, [0.0, 0.0], [0.0, 0.0]))
        q_ref = np.array((0.5, 1.0))
        expected = gravity_vector([0, 0], ARM) + node.kp * q_ref
        assert np.allclose(node.pub.sent[-1].effort, expected, rtol=0, atol=1e-12)
        node.destroy_node()


def test_the_pd_reference_converges_and_agrees_with_itself_at_smaller_steps():
    """The reference loop at dt, dt / 2 and dt / 4 (the law sampled more often): a
    zero-order hold is first order in dt, so the gap halves with the step; and once settled
    the arm holds q_ref (gravity is cancelled exactly)."""
    def settings(div):
        return PlantSettings(arm=ARM, dt_ns=DT_NS // div, torque_limit=(1000.0, 1000.0))
    coarse, half, quarter = (pd_reference(3000 * div, settings(div)) for div in (1, 2, 4))
    gap1, gap2 = np.max(np.abs(coarse - half[::2])), np.max(np.abs(half - quarter[::2]))
    assert gap1 < 5e-3 and 1.6 < gap1 / gap2 < 2.4
    assert np.allclose(coarse[-1], PD['q_ref'], atol=1e-4)
    assert np.max(np.abs(coarse[:STEPS + 1] - pd_reference())) == 0.0  # deterministic


def test_the_figure_eight_answers_each_clock_with_its_target():
    from rosgraph_msgs.msg import Clock
    with isolated_context() as context:
        node = _build(load_example('figure_eight'), 'FigureEight', EIGHT, context)
        node.pub_pose, node.pub_twist = _Capture(), _Capture()
        for ns in (0, 1_000_000, 123_456_789, 2_000_000_000, 7_999_000_000):
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
            node.on_clock(msg)
            pose, twist = node.pub_pose.sent[-1], node.pub_twist.sent[-1]
            p, v = figure_eight(seconds_from_ns(ns), **EIGHT)
            for m in (pose, twist):
                assert (m.header.stamp.sec, m.header.stamp.nanosec) == divmod(ns, 1_000_000_000)
                assert m.header.frame_id == 'base'
            o = pose.pose.orientation
            assert (pose.pose.position.x, pose.pose.position.y) == tuple(p) and pose.pose.position.z == 0.0
            assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, 0.0, 1.0)
            assert (twist.twist.linear.x, twist.twist.linear.y) == tuple(v)
            a = twist.twist.angular
            assert (twist.twist.linear.z, a.x, a.y, a.z) == (0.0, 0.0, 0.0, 0.0)
        node.destroy_node()


@pytest.mark.parametrize('params', [EIGHT, {'bx': 0.0, 'by': 0.5, 'ax': 0.15, 'ay': 0.08, 'w': math.pi / 2}])
def test_the_figure_eight_velocity_is_its_derivative_and_stays_in_reach(params):
    h = 1e-6
    for t in np.linspace(0.0, 4.0, 81):
        p, v = figure_eight(t, **params)
        numeric = (figure_eight(t + h, **params)[0] - figure_eight(t - h, **params)[0]) / (2 * h)
        assert np.allclose(v, numeric, rtol=0, atol=1e-8)
        inner, outer = ARM.reach
        assert inner + 0.3 < np.hypot(*p) < outer - 0.15


def test_the_spring_floor_answers_with_the_floor_force():
    with isolated_context() as context:
        node = _build(load_example('spring_floor'), 'SpringFloor', FLOOR, context)
        node.pub = _Capture()
        for k, q in enumerate([(0.0, 0.0), floor_start(), (0.9, 1.0), (0.5, 1.9), (2.0, -0.3)]):
            node.on_state(_joint_state(1, k, q, (0.1, -0.2)))
            wrench = node.pub.sent[-1]
            assert (wrench.header.stamp.sec, wrench.header.stamp.nanosec) == (1, k)
            assert wrench.header.frame_id == 'base'
            f, tq = wrench.wrench.force, wrench.wrench.torque
            assert np.allclose((f.x, f.y), floor_force(np.array(q), **FLOOR), rtol=0, atol=1e-12)
            assert (f.z, tq.x, tq.y, tq.z) == (0.0, 0.0, 0.0, 0.0)
        assert node.pub.sent[1].wrench.force.y == 0.0           # above the floor: exactly zero
        assert node.pub.sent[0].wrench.force.y == pytest.approx(900.0)  # C at y = 0
        node.destroy_node()


def test_the_monolithic_loop_matches_a_suite_run(tmp_path):
    """The harness itself (the loop, the stamps, the bag reading) on a run needing no
    example: the full suite, free motion, against the same loop with the suite's ellipse."""
    result = robot_2r.simulate('free', duration=0.2, bag=tmp_path / 'suite')
    assert result.ok, result.failure
    ellipse = Ellipse()
    reference = monolithic(
        lambda t, q, qd: impedance_control(q, qd, *target(t, ellipse), ARM, GAINS).tau, 200)
    assert _path_error(result.bag, reference, 200) < 1e-9


@pytest.mark.parametrize('name', ['pd_controller', 'figure_eight', 'spring_floor'])
def test_an_example_process_exits_cleanly_on_ctrl_c(name):
    lock = DomainLock(use_env=False)
    proc = subprocess.Popen([sys.executable, str(EXAMPLES / f'{name}.py')],
                            env=ros_environment(lock.domain_id),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        topic = {'pd_controller': '/effort_command', 'figure_eight': '/target_pose',
                 'spring_floor': '/contact/wrench'}[name]
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=lock.domain_id)
        try:
            node = rclpy.create_node('probe', context=context)
            deadline = time.monotonic() + 20.0
            while node.count_publishers(topic) == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert node.count_publishers(topic) == 1, f'{name} never published {topic}'
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=10)[0].decode(errors='replace')
        assert proc.returncode == 0, out
        assert 'Traceback' not in out
    finally:
        _stop(proc)
        lock.release()


# --- in lockstep with the rest of the suite -----------------------------------------------

def _payloads(bag):
    return {topic: [(ns, message_fields(msg)) for ns, msg in messages]
            for topic, messages in read_bag_messages(bag).items()}


def _path_error(bag, reference, steps) -> float:
    """Largest |q - q_ref| (rad) over the bag's /joint_states, matched by stamp."""
    states = read_bag_messages(bag, topics=['/joint_states'])['/joint_states']
    assert len(states) >= steps
    worst = 0.0
    for ns, msg in states:
        k, rest = divmod(ns, DT_NS)
        stamp = msg.header.stamp
        assert rest == 0 and stamp.sec * 1_000_000_000 + stamp.nanosec == ns
        worst = max(worst, float(np.max(np.abs(np.asarray(msg.position) - reference[k]))))
    return worst


def _stop(proc, grace=10.0):
    """Stop an example process: SIGINT, then SIGKILL after ``grace`` s; its return code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=grace)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
    return proc.returncode


# name: (class, its parameters, scenario, the suite node it replaces, params file, reference)
CASES = {
    'pd_controller': ('PdController', PD, 'free', 'impedance_controller', None, pd_reference),
    'figure_eight': ('FigureEight', EIGHT, 'free', 'trajectory_generator', None, eight_reference),
    'spring_floor': ('SpringFloor', FLOOR, 'contact_wall', 'contact_emulator',
                     {'plant': {'ros__parameters': {'initial_position': floor_start()}}}, floor_reference),
}


def _params_files(case, tmp_path):
    layer = CASES[case][4]
    if layer is None:
        return ()
    import yaml
    path = tmp_path / 'start.yaml'
    path.write_text(yaml.safe_dump(layer))
    return (str(path),)


def _run_in_process(name, bag, tmp_path):
    cls, params, scenario, role, _, _ = CASES[name]
    module = load_example(name)
    return robot_2r.simulate(scenario, duration=DURATION, bag=bag, without=(role,),
                             params_files=_params_files(name, tmp_path),
                             extra_nodes=[lambda context: _build(module, cls, params, context)])


def _ros_arg(value):
    return f'[{", ".join(repr(float(v)) for v in value)}]' if isinstance(value, list) else repr(value)


def _run_processes(name, bag, tmp_path):
    _, params, scenario, role, _, _ = CASES[name]
    lock = DomainLock(use_env=False)
    argv = [sys.executable, str(EXAMPLES / f'{name}.py'), '--ros-args']
    for k, v in params.items():
        argv += ['-p', f'{k}:={_ros_arg(v)}']
    proc = subprocess.Popen(argv, env=ros_environment(lock.domain_id),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        result = robot_2r.simulate(scenario, mode='processes', duration=DURATION, bag=bag, without=(role,),
                                   params_files=_params_files(name, tmp_path), domain_id=lock.domain_id)
        if result.ok:   # the example ends with the run, by itself
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                pytest.fail(f'{name} still running 20 s after the run ended')
            out = proc.stdout.read().decode(errors='replace')
            assert proc.returncode == 0 and 'Traceback' not in out, out
        return result
    finally:
        _stop(proc)
        lock.release()


@pytest.mark.parametrize('mode', ['in-process', 'processes'])
@pytest.mark.parametrize('name', list(CASES))
def test_an_example_takes_its_role_in_lockstep(name, mode, tmp_path):
    """Run twice: the same bag field by field, and the recorded joint path equals the
    monolithic loop of the same law to 1e-9 rad."""
    run = _run_in_process if mode == 'in-process' else _run_processes
    bags = []
    for attempt in ('a', 'b'):
        bag = tmp_path / f'{name}-{attempt}'
        result = run(name, bag, tmp_path)
        assert result.ok and result.steps == STEPS, result.failure
        bags.append(bag)
    first, second = _payloads(bags[0]), _payloads(bags[1])
    contract = ['/clock', '/joint_states', '/target_pose', '/target_twist', '/effort_command']
    contract += ['/contact/wrench'] if name == 'spring_floor' else []
    assert {t: len(first.get(t, ())) for t in contract} == {t: STEPS for t in contract}
    assert first == second
    assert _path_error(bags[0], CASES[name][5](), STEPS) < 1e-9
