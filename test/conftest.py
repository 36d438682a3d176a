"""Shared fixtures. ``ros_context``, ``executor`` and ``suite`` (each ROS test on a Context
and ROS domain of its own) come from robot_2r's pytest plugin, robot_2r.testing.plugin;
``hosts`` (two network namespaces) is here, for test_hosts.py and sweep/test_hosts.py."""
from __future__ import annotations

import os

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


def _run(tmp_path_factory, name: str, *args: str):
    from robot_2r import sim
    bag = tmp_path_factory.mktemp(name) / name
    assert sim.main(['--bag', str(bag), '--quiet', *args]) == 0
    return bag


@pytest.fixture(scope='session')
def free_bag(tmp_path_factory):
    """A real 10 s run of the free scenario (Table 3.1), in-process."""
    return _run(tmp_path_factory, 'free', '--scenario', 'free', '--duration', '10')


@pytest.fixture(scope='session')
def wall_bag(tmp_path_factory):
    """A real 10 s run of the contact_wall scenario, in-process."""
    return _run(tmp_path_factory, 'contact_wall', '--scenario', 'contact_wall', '--duration', '10')


@pytest.fixture
def hosts():
    """Two test hosts (robot_2r.testing.standalone.TwoHosts), deleted after the test;
    skips where network namespaces cannot be made (not root, no iproute2)."""
    from robot_2r.testing.standalone import TwoHosts, two_hosts_skip_reason
    reason = two_hosts_skip_reason()
    if reason:
        pytest.skip(reason)
    try:
        made = TwoHosts().__enter__()
    except OSError as e:
        pytest.skip(f'cannot make network namespaces: {e}')
    try:
        yield made
    finally:
        made.delete()
