"""Simulation time kept as integer nanoseconds, so stamps are exact and every node and
the pure reference turn a stamp into the same float seconds."""
from __future__ import annotations

import math

NS_PER_S = 1_000_000_000


def seconds_from_ns(ns: int) -> float:
    """Float seconds of an integer-nanosecond time, computed the way a ROS stamp is read
    (sec + nanosec * 1e-9), so that a stamp and a count of steps agree bit for bit.

    >>> seconds_from_ns(1_500_000_000)
    1.5
    """
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec + nanosec * 1e-9


def step_ns(dt: float) -> int:
    """The step ``dt`` (s) as whole nanoseconds; dt must be a whole number of ns."""
    if not math.isfinite(dt):  # round() would raise OverflowError (inf) or a bare ValueError (nan)
        raise ValueError(f'step {dt!r} s is not a positive whole number of nanoseconds')
    ns = round(dt * NS_PER_S)
    if ns <= 0 or abs(ns - dt * NS_PER_S) > 1e-3:
        raise ValueError(f'step {dt!r} s is not a positive whole number of nanoseconds')
    return ns
