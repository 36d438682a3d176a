"""Live parameters (robot_2r/nodes/live.py): a set is checked by the schema, refused with
its reason when bad or read-only, applied at a step boundary and recorded on
/robot_2r/parameter_changes; robot-2r-replay --check-controller reproduces a bag with a
change bit for bit; the arm markers match forward kinematics of the recorded states.

Every run is over real topics, on a ROS domain of its own."""
from __future__ import annotations

import json
import threading

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402

import robot_2r  # noqa: E402
from robot_2r import config as cfg  # noqa: E402
from robot_2r import replay, topics  # noqa: E402
from robot_2r.analysis.bag import load_run  # noqa: E402
from robot_2r.errors import Robot2RError  # noqa: E402
from robot_2r.model.arm import ArmParameters, elbow_position, forward_kinematics, jacobian  # noqa: E402
from robot_2r.model.simtime import seconds_from_ns  # noqa: E402
from robot_2r.testing import read_bag_messages, spin_until  # noqa: E402

K600 = [600.0, 0.0, 0.0, 600.0]
ZERO = [0.0, 0.0, 0.0, 0.0]
DT_NS = 1_000_000


def _forces_expected(run, K: np.ndarray, D: np.ndarray) -> np.ndarray:
    """F = K (p~ - p) + D (v~ - v) of eq. 3.11 at every step, from the recorded q, qd, p~, v~."""
    arm = run.arm
    out = np.empty((run.n, 2))
    for k in range(run.n):
        p = forward_kinematics(run.q[k], arm)
        v = jacobian(run.q[k], arm) @ run.qd[k]
        out[k] = K @ (run.p_target[k] - p) + D @ (run.v_target[k] - v)
    return out


def _check_stiffness_change(bag, *, at_step: int | None = None) -> int:
    """The bag's one controller change (K600 -> 0) and its recorded force law, step by step:
    the K = 600 law before the change's step, F = D (v~ - v) from it on. Returns the step."""
    run = load_run(bag)
    [change] = [c for c in run.parameter_changes if c['node'] == 'impedance_controller']
    assert (change['name'], change['old'], change['new']) == ('stiffness', K600, ZERO)
    k = change['step']
    assert change['stamp_ns'] == k * DT_NS and run.stamp_ns[k] == k * DT_NS
    if at_step is not None:
        assert k == at_step
    assert 0 < k < run.n - 1
    D = np.diag([100.0, 100.0])
    before = _forces_expected(run, np.diag([600.0, 600.0]), D)
    after = _forces_expected(run, np.zeros((2, 2)), D)
    np.testing.assert_allclose(run.force[:k], before[:k], rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.force[k:], after[k:], rtol=0, atol=1e-9)
    # The change shows: at its step the K = 600 law no longer holds (the arm is off target).
    assert np.abs(run.force[k] - before[k]).max() > 1e-3
    return k


def _assert_replays_bit_for_bit(bag) -> None:
    result = replay.check_controller(bag)
    assert result.failure is None, result.failure
    assert result.identical, '\n'.join(result.lines())


def test_schema_marks_every_parameter_live_or_read_only():
    live = {n: sorted(cfg.live_names(n)) for n in cfg.NODES}
    assert live['impedance_controller'] == ['damping', 'friction_estimate', 'stiffness']
    assert live['trajectory_generator'] == ['ax', 'ay', 'bx', 'by', 'f']
    assert live['plant'] == ['friction', 'torque_limit', 'watchdog_damping', 'watchdog_timeout']
    assert 'shape' not in live['contact_emulator'] and 'radius' in live['contact_emulator']
    assert not any(s.live for s in cfg.SHARED_SPECS)
    assert '| read-only |' in cfg.parameter_table() and '| live |' in cfg.parameter_table()


def test_a_scheduled_change_lands_on_its_step_and_replays_bit_for_bit(tmp_path):
    bag = tmp_path / 'bag'
    result = robot_2r.simulate('free', duration=0.3, bag=bag,
                               parameter_schedule={0.123: {'impedance_controller': {'stiffness': ZERO}}})
    assert result.ok, result.failure
    _check_stiffness_change(bag, at_step=123)
    _assert_replays_bit_for_bit(bag)
    from robot_2r.analysis import cli
    out = tmp_path / 'report'
    assert cli.main([str(bag), '--out', str(out)]) == 0
    [m] = json.loads((out / 'metrics.json').read_text())['runs']
    assert m['parameter_changes'] == [{'node': 'impedance_controller', 'name': 'stiffness',
                                       'old': K600, 'new': ZERO, 'step': 123,
                                       't': seconds_from_ns(123 * DT_NS)}]


@pytest.mark.parametrize('schedule, message', [
    ({0.0005: {'impedance_controller': {'stiffness': ZERO}}}, 'not on the step grid'),
    ({0.3: {'impedance_controller': {'stiffness': ZERO}}}, 'outside the run'),
    ({0.1: {'plant': {'m1': 3.0}}}, 'plant.m1: read-only'),
    ({0.1: {'impedance_controller': {'damping': [-1.0, 0.0, 0.0, -1.0]}}}, 'must be positive definite'),
])
def test_a_bad_schedule_is_refused_before_the_run(tmp_path, schedule, message):
    with pytest.raises(Robot2RError, match=message):
        robot_2r.simulate('free', duration=0.3, bag=tmp_path / 'bag', parameter_schedule=schedule)
    assert not (tmp_path / 'bag').exists()


def test_set_parameters_in_process_applies_from_the_next_step(suite, executor, tmp_path):
    run = suite('free', duration=0.4, record=True, bag=tmp_path / 'bag')
    ctl = run.nodes['impedance_controller']
    assert spin_until(executor, lambda: run.plant.k >= 150, max_spins=100_000)
    set_at = ctl.answered_ns // DT_NS
    [res] = ctl.set_parameters([Parameter('stiffness', value=ZERO)])
    assert res.successful, res.reason
    assert run.spin_until_done()
    run.nodes['bag_recorder'].close()
    k = _check_stiffness_change(tmp_path / 'bag')
    assert k == set_at + 1     # the first step the controller handled after the set returned
    np.testing.assert_array_equal(ctl.gains.K, np.zeros((2, 2)))


def test_free_running_a_set_applies_from_the_plants_next_step(suite, executor, tmp_path):
    """Free-running (paced by the wall clock): a live torque limit set on the plant between
    two steps is recorded at the plant's next step and holds from it: every torque applied
    over a step from there on is within the new limit, while before it some were not."""
    run = suite('free', duration=0.6, real_time_factor=1.0, record=True, bag=tmp_path / 'bag')
    plant = run.plant
    assert spin_until(executor, lambda: plant.k >= 200, max_spins=100_000)
    k_set = plant.k
    [res] = plant.set_parameters([Parameter('torque_limit', value=[2.0, 2.0])])
    assert res.successful, res.reason
    assert spin_until(executor, lambda: plant.k >= 500, max_spins=200_000)
    run.nodes['bag_recorder'].drain(executor)
    run.nodes['bag_recorder'].close()
    bag = load_run(tmp_path / 'bag')
    [change] = [c for c in bag.parameter_changes if c['name'] == 'torque_limit']
    k = change['step']
    assert change['node'] == 'plant' and change['new'] == [2.0, 2.0] and k in (k_set, k_set + 1)
    efforts = bag.effort_applied      # row j: the torque applied over the step ending at t_j
    assert np.abs(efforts[1:k + 1]).max() > 2.0
    assert np.abs(efforts[k + 1:]).max() <= 2.0


@pytest.mark.parametrize('node, name, value, reason', [
    ('plant', 'm1', 3.0, 'read-only'),
    ('plant', 'dt', 0.002, 'read-only'),
    ('impedance_controller', 'damping', [-100.0, 0.0, 0.0, -100.0], 'must be positive definite'),
    ('impedance_controller', 'stiffness', [600.0, 1.0, 0.0, 600.0], 'must be symmetric'),
    ('impedance_controller', 'stiffness', [600.0, 0.0, 0.0, -600.0], 'must be positive definite'),
    ('impedance_controller', 'stiffness', [600.0, 0.0], 'expected 4 numbers'),
    ('impedance_controller', 'publish_diagnostics', False, 'read-only'),
    ('trajectory_generator', 'ax', 0.9, 'outside the reachable annulus'),
    ('plant', 'torque_limit', [10.0, -1.0], 'each limit must be positive'),
])
def test_a_read_only_or_bad_set_is_refused_and_changes_nothing(suite, executor, node, name, value, reason):
    run = suite('free', duration=0.2)
    target = run.nodes[node]
    before = target.get_parameter(name).value
    [res] = target.set_parameters([Parameter(name, value=value)])
    assert not res.successful and reason in res.reason, res.reason
    assert target.get_parameter(name).value == before
    assert not target.live.armed
    assert run.spin_until_done()
    assert target.live.applied == []
    if node == 'impedance_controller':
        np.testing.assert_array_equal(target.gains.K, np.diag([600.0, 600.0]))


def _set_over_the_service(domain: int, run_file, values: list) -> list:
    """From a test node on the run's domain: wait for the run to step, then set the
    controller's parameters through /impedance_controller/set_parameters."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rosgraph_msgs.msg import Clock

    from robot_2r.testing import make_executor
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('live_param_tester', context=context)
    executor = make_executor(context)
    executor.add_node(node)
    try:
        clocks = []
        node.create_subscription(Clock, topics.CLOCK, clocks.append, topics.DATA_QOS)
        client = node.create_client(SetParameters, '/impedance_controller/set_parameters')
        assert spin_until(executor, lambda: client.service_is_ready() and len(clocks) > 100,
                          max_spins=200_000, timeout_sec=0.05)
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values]))
        assert spin_until(executor, future.done, max_spins=200_000, timeout_sec=0.05)
        return list(future.result().results)
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_set_over_the_service_in_processes_mode(tmp_path):
    from robot_2r.domain import DomainLock
    lock = DomainLock()
    bag = tmp_path / 'bag'
    out = {}
    try:
        thread = threading.Thread(target=lambda: out.update(result=robot_2r.simulate(
            'free', mode='processes', duration=6.0, bag=bag, domain_id=lock.domain_id,
            run_file=str(tmp_path / 'run.json'))))
        thread.start()
        try:
            bad, good = _set_over_the_service(lock.domain_id, tmp_path / 'run.json',
                                              [('m1', 5.0), ('stiffness', ZERO)])
        finally:
            thread.join(timeout=120)
    finally:
        lock.release()
    assert not bad.successful and 'read-only' in bad.reason
    assert good.successful, good.reason
    assert out['result'].ok, out['result'].failure
    _check_stiffness_change(bag)
    _assert_replays_bit_for_bit(bag)


def test_arm_markers_match_forward_kinematics_of_the_recorded_states(tmp_path):
    bag = tmp_path / 'bag'
    assert robot_2r.simulate('contact_wall', duration=0.5, bag=bag, display=True).ok
    msgs = read_bag_messages(bag, topics=[topics.JOINT_STATES, topics.ARM_MARKERS, topics.CONTACT_MARKERS,
                                          topics.TARGET_MARKERS])
    # the object and the ellipse are on their latched topics, recorded too
    assert [m.ns for m in msgs[topics.CONTACT_MARKERS][0][1].markers] == ['contact_object']
    assert [m.ns for m in msgs[topics.TARGET_MARKERS][0][1].markers] == ['target_ellipse']
    states = {ns: m for ns, m in msgs[topics.JOINT_STATES]}
    arm = ArmParameters(**{k: v for k, v in load_run(bag).config['/**'].items()
                           if k in ('m1', 'm2', 'l1', 'l2', 'g', 'I1', 'I2')})
    frames = msgs[topics.ARM_MARKERS]
    assert [ns for ns, _ in frames] == [k * 33 * DT_NS for k in range(len(frames))]  # 30 Hz: every 33 steps
    assert len(frames) == 16
    for ns, array in frames:
        by_ns = {m.ns: m for m in array.markers}
        assert {'links', 'joints', 'target', 'contact_force'} == set(by_ns)
        links = by_ns['links']
        assert links.header.frame_id == 'base' and links.type == 4  # LINE_STRIP
        assert all(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == ns for m in array.markers)
        q = states[ns].position
        points = np.array([(p.x, p.y) for p in links.points])
        expected = np.array([(0.0, 0.0), elbow_position(q, arm), forward_kinematics(q, arm)])
        np.testing.assert_allclose(points, expected, rtol=0, atol=1e-9)
        assert by_ns['contact_force'].type == 0  # ARROW, from C
        start = by_ns['contact_force'].points[0]
        assert abs(start.x - expected[2][0]) < 1e-9 and abs(start.y - expected[2][1]) < 1e-9
