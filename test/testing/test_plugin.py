"""robot_2r.testing's pytest plugin: the fixtures a user's tests get (ros_context,
executor, suite), here used as a user would, with no import of a private module."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402

from robot_2r import config as cfg  # noqa: E402
from robot_2r.nodes import ImpedanceController  # noqa: E402


def test_the_plugin_is_registered(pytestconfig):
    assert pytestconfig.pluginmanager.has_plugin('robot_2r')


def test_suite_runs_the_whole_suite_on_the_fixtures_domain(suite, ros_context):
    run = suite('free', duration=0.05)
    assert set(run.nodes) == {'plant', 'trajectory_generator', 'impedance_controller'}
    assert run.nodes['plant'].context is ros_context
    assert run.spin_until_done()
    assert run.plant.k == 50


def test_a_node_of_ones_own_takes_a_role_left_out(suite, executor, ros_context):
    """The suite without its controller, and a controller built by the test in its place:
    the arm ends where the whole suite's does."""
    whole = suite('free', duration=0.05)
    assert whole.spin_until_done()
    expected = whole.plant.q.copy()
    whole.destroy()
    run = suite('free', duration=0.05, without=('impedance_controller',))
    assert 'impedance_controller' not in run.nodes
    params = cfg.node_parameters(run.config, 'impedance_controller')
    mine = ImpedanceController(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items() if v != []])
    executor.add_node(mine)
    try:
        assert run.spin_until_done(max_spins=200_000)
        assert run.plant.k == 50
        np.testing.assert_array_equal(run.plant.q, expected)
    finally:
        executor.remove_node(mine)
        mine.destroy_node()
