"""Tests of robot_2r.model.simtime: simulation time as integer nanoseconds."""
from __future__ import annotations

import pytest

from robot_2r.model.simtime import NS_PER_S, seconds_from_ns, step_ns


def test_seconds_from_ns_examples():
    assert seconds_from_ns(0) == 0.0
    assert seconds_from_ns(1) == 1e-9
    assert seconds_from_ns(1_500_000_000) == 1.5
    assert seconds_from_ns(2 * NS_PER_S) == 2.0
    assert seconds_from_ns(1_000_000) == 0.001
    assert isinstance(seconds_from_ns(3), float)


def test_seconds_from_ns_reads_like_a_ros_stamp(rng):
    # A ROS stamp is (sec, nanosec) and is read as sec + nanosec * 1e-9; k steps of dt and
    # the stamp of that instant must give the same float, bit for bit.
    for ns in rng.integers(0, 10 ** 13, 1000).tolist():
        sec, nanosec = ns // NS_PER_S, ns % NS_PER_S
        assert seconds_from_ns(ns) == sec + nanosec * 1e-9
        assert abs(seconds_from_ns(ns) - ns / NS_PER_S) <= 1e-15 * (1 + ns / NS_PER_S)


def test_seconds_from_ns_is_monotonic_over_steps():
    dt = step_ns(1e-3)
    times = [seconds_from_ns(k * dt) for k in range(20_000)]
    assert all(a < b for a, b in zip(times, times[1:]))
    assert times[10_000] == 10.0


@pytest.mark.parametrize('dt, ns', [(1e-3, 1_000_000), (0.001, 1_000_000), (5e-4, 500_000),
                                    (2.5e-4, 250_000), (1e-9, 1), (1.0, NS_PER_S),
                                    (0.1, 100_000_000), (0.01, 10_000_000), (3, 3 * NS_PER_S)])
def test_step_ns_valid(dt, ns):
    got = step_ns(dt)
    assert got == ns and type(got) is int


@pytest.mark.parametrize('dt', [0.0, -0.0, -1e-3, 1e-10, 4e-10, 1.5e-9, 1.0000005e-3,
                                float('nan'), float('inf'), float('-inf')])
def test_step_ns_rejects_bad_steps(dt):
    with pytest.raises(ValueError, match='not a positive whole number of nanoseconds'):
        step_ns(dt)
