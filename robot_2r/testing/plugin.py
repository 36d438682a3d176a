"""The pytest plugin of robot_2r (registered through the ``pytest11`` entry point, so it is
active wherever robot_2r is installed): fixtures for tests that spin real nodes.

* ``ros_context``: an rclpy Context on a ROS domain of its own, shut down after the test.
* ``executor``: the events executor on that Context.
* ``suite``: a factory, ``suite('free', without=('impedance_controller',), **params)``,
  that builds the suite's nodes on that Context, adds them to ``executor`` and returns a
  :class:`robot_2r.testing.Suite`; the nodes are closed and destroyed after the test.

    def test_my_controller(suite, executor, ros_context):
        run = suite('free', duration=0.05, without=('impedance_controller',), record=False)
        executor.add_node(MyController(context=ros_context))
        assert run.spin_until_done(max_spins=20_000)

At start-up it also points Fast DDS at the suite's profile (robot_2r.fastdds: short
heartbeats, and type information left out of discovery so that another DDS hears the
suite), unless you have a profile of your own: Fast DDS reads it once, at the test
process's first participant, whichever test creates it.
"""
from __future__ import annotations

import pytest


def pytest_configure(config):
    """The suite's Fast DDS profile, before any test creates a participant."""
    from robot_2r.fastdds import use_suite_profile
    use_suite_profile()


@pytest.fixture
def ros_context():
    """An initialised rclpy Context on a free ROS domain of its own."""
    from robot_2r.testing import isolated_context
    with isolated_context() as context:
        yield context


@pytest.fixture
def executor(ros_context):
    """The events executor (else the single-threaded one) on ``ros_context``."""
    from robot_2r.testing import make_executor
    ex = make_executor(ros_context)
    yield ex
    ex.shutdown(timeout_sec=1.0)


@pytest.fixture
def suite(ros_context, executor, tmp_path):
    """A factory of in-process suites on ``ros_context``, spun by ``executor``."""
    from robot_2r.testing import Suite
    built: list[Suite] = []

    def make(scenario: str = 'free', *, without=(), record: bool = False, bag=None,
             extra_nodes=(), display: bool = False, **plant_or_node_params) -> Suite:
        run = Suite(ros_context, executor, scenario, without=without, record=record,
                    bag=bag or tmp_path / f'bag{len(built)}', extra_nodes=extra_nodes,
                    params=plant_or_node_params, display=display)
        built.append(run)
        return run
    yield make
    for run in reversed(built):
        run.destroy()
