"""Warm runs (robot_2r.run.warm, behind robot_2r.sweep.task.run_point): real nodes kept on a
real Context between runs and re-initialised in place. Each point's metrics equal, bit for
bit, the cold single run's (its bag read back by robot-2r-analyze's code), whatever ran on
the process before: other points in either order, a run that failed at start-up, one that
stalled mid-run, one stopped between steps, another scenario's node set."""
from __future__ import annotations

import hashlib
import threading
from pathlib import Path

import pytest

from robot_2r.run import warm
from robot_2r.run.result import StopRequest
from robot_2r.sweep.task import make_task, run_point

DURATION = 0.3
WALL_FAR = {'impedance_controller.stiffness': [300.0, 0.0, 0.0, 300.0], 'contact_emulator.point': [-0.2, 0.0]}
WALL_NEAR = {'impedance_controller.stiffness': [900.0, 0.0, 0.0, 900.0], 'contact_emulator.point': [0.5, 0.0],
             'contact_emulator.stiffness': 3000.0, 'plant.substeps': 2}
POINTS = {'near': ('contact_wall', WALL_NEAR), 'far': ('contact_wall', WALL_FAR),
          'free': ('free', {'trajectory_generator.ax': 0.15, 'impedance_controller.damping': [30.0, 0.0, 0.0, 30.0]})}


@pytest.fixture(autouse=True)
def fresh_process():
    """Every test starts as a fresh worker would, and leaves nothing behind."""
    warm.forget()
    yield
    warm.forget()


def point(name: str, *, cold: bool = False, bag=None, **more) -> dict:
    scenario, overrides = POINTS[name]
    outcome = run_point(make_task(name, scenario=scenario, duration=DURATION, overrides={**overrides, **more},
                                  cold=cold, bag=bag))
    assert outcome['status'] == 'ok', outcome['failure']
    return outcome


@pytest.fixture(scope='module')
def cold():
    """Each point's metrics from a cold run (a new graph, its bag file read back)."""
    warm.forget()
    return {name: point(name, cold=True)['metrics'] for name in POINTS}


def same(a: dict, b: dict) -> list[str]:
    """The metrics that differ (the scratch bag's name aside)."""
    return [f'{k}: {a.get(k)!r} != {b.get(k)!r}' for k in sorted(set(a) | set(b)) if k != 'bag' and a.get(k) != b.get(k)]


def test_points_in_two_orders_equal_the_cold_runs(cold):
    first = {}
    for name in ('near', 'far', 'near'):
        first.setdefault(name, []).append(point(name)['metrics'])
    suite = warm.suite()
    plant = suite.nodes['plant']
    warm.forget()
    second = {name: point(name)['metrics'] for name in ('far', 'near')}
    for name in ('near', 'far'):
        for got in first[name] + [second[name]]:
            assert not same(got, cold[name]), name
    assert first['near'][0]['contact']['peak_force_N'] > 10.0 and first['far'][0]['contact']['peak_force_N'] == 0.0
    # the suite was kept: the same nodes ran the three points of the first order
    assert plant.k == round(DURATION / 0.001) and warm.suite() is not suite


def test_the_nodes_are_kept_and_their_state_is_new(cold):
    point('near')
    suite = warm.suite()
    nodes = dict(suite.nodes)
    subscriptions = {name: list(node.subscriptions) for name, node in nodes.items()}
    publishers = {name: list(node.publishers) for name, node in nodes.items()}
    assert not any(node.reinitialised for node in nodes.values())   # built for the first point
    point('far')
    assert all(node.reinitialised for node in nodes.values())   # the plant then starts without READY_HOLD
    assert warm.suite() is suite and suite.nodes == nodes
    assert {name: list(node.subscriptions) for name, node in nodes.items()} == subscriptions
    assert {name: list(node.publishers) for name, node in nodes.items()} == publishers
    plant = nodes['plant']
    # the far point's parameters, read-only ones too, and a new plant's counters
    assert plant.get_parameter('substeps').value == 1 and plant.params['substeps'] == 1
    assert list(nodes['contact_emulator'].get_parameter('point').value) == [-0.2, 0.0]
    assert plant.k == round(DURATION / 0.001) and plant.resends == 0 and plant.rejections.counts == {}


def test_a_point_after_a_failed_a_stalled_and_a_stopped_run_equals_a_fresh_one(cold, tmp_path):
    # failed at start-up: 1 us to find the graph ready
    failed = run_point(make_task('failed', scenario='contact_wall', duration=DURATION,
                                 overrides={**WALL_NEAR, 'plant.start_timeout': 1e-6}))
    assert failed['status'] == 'failed' and 'start-up' in failed['failure']
    assert not same(point('near')['metrics'], cold['near'])
    # stalled mid-run: 1 us without progress
    stalled = run_point(make_task('stalled', scenario='contact_wall', duration=5.0,
                                  overrides={**WALL_FAR, 'plant.stall_timeout': 1e-6}))
    assert stalled['status'] == 'failed' and 'stalled' in stalled['failure'], stalled
    assert not same(point('near')['metrics'], cold['near'])
    # stopped between steps (as a sweep's stop does), a long run cut short
    params = tmp_path / 'params.yaml'
    from robot_2r.config import to_params_yaml
    from robot_2r.sweep.spec import nest
    params.write_text(to_params_yaml(nest(WALL_NEAR)))
    stop = StopRequest()
    timer = threading.Timer(0.5, stop.request, args=(2,))
    timer.start()
    try:
        cut = warm.simulate_warm('contact_wall', duration=30.0, bag=tmp_path / 'cut', keep_bag=False,
                                 params_files=[str(params)], stop_event=stop)
    finally:
        timer.cancel()
    assert cut.result.signal == 2 and 0 < cut.result.steps < 30000
    assert not same(point('far')['metrics'], cold['far'])
    assert not same(point('near')['metrics'], cold['near'])


def test_another_node_set_rebuilds_and_equals_the_cold_run(cold):
    point('near')
    contact = warm.suite()
    assert not same(point('free')['metrics'], cold['free'])
    free = warm.suite()
    assert free is not contact and 'contact_emulator' not in free.nodes
    assert not same(point('near')['metrics'], cold['near'])
    assert warm.suite() is not free


def test_diagnostics_off_rebuilds(cold):
    point('near')
    suite = warm.suite()
    scenario, overrides = POINTS['near']
    lean = run_point(make_task('lean', scenario=scenario, duration=DURATION, overrides=overrides, diagnostics=False))
    assert lean['status'] == 'ok' and warm.suite() is not suite   # fewer endpoints: built anew
    assert not same(point('near')['metrics'], cold['near'])


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_a_kept_bag_is_the_single_runs_byte_for_byte(tmp_path):
    one, two, three = (tmp_path / n / 'bag' for n in ('cold', 'warm-first', 'warm-after'))
    cold = point('near', cold=True, bag=one)
    point('far')
    after = point('near', bag=three)
    warm.forget()
    first = point('near', bag=two)
    assert digest(one) == digest(two) == digest(three)
    assert not same(after['metrics'], cold['metrics']) and not same(first['metrics'], cold['metrics'])


def test_a_saturating_point_after_another_one_runs(cold):
    """The plant's throttled saturation warning on a plant re-initialised in place: rclpy
    refuses another throttle clock at the same call site, which failed every saturating
    point after the first on a worker."""
    for _ in range(2):
        outcome = point('far', **{'plant.torque_limit': [2.0, 2.0]})
        assert outcome['metrics']['torques']['peak_applied_Nm'] == [2.0, 2.0]
