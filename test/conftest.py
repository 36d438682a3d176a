"""Shared fixtures: every ROS test gets its own Context on a ROS domain of its own."""
from __future__ import annotations

import os

import pytest

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


@pytest.fixture
def ros_context():
    from robot_2r.testing import isolated_context
    with isolated_context() as context:
        yield context


@pytest.fixture
def executor(ros_context):
    from robot_2r.nodes._common import make_executor
    ex = make_executor(ros_context)
    yield ex
    ex.shutdown(timeout_sec=1.0)
