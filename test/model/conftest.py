"""Shared fixtures for the model-core tests: seeded random generators and random arms.

Every random draw comes from ``numpy.random.default_rng`` seeded with a fixed number mixed
with the test's name, so each test sees its own reproducible stream.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from robot_2r.model import ArmParameters

SEED = 20240531


def random_arm(rng: np.random.Generator, inertia: bool = True) -> ArmParameters:
    """An arm with masses 0.2-5 kg, lengths 0.1-1.5 m, g 1-20 m/s^2 and, unless
    ``inertia`` is False, link inertias I = (0.01..0.5) m l^2 about each link's centre."""
    m1, m2 = rng.uniform(0.2, 5.0, 2)
    l1, l2 = rng.uniform(0.1, 1.5, 2)
    g = rng.uniform(1.0, 20.0)
    i1 = rng.uniform(0.01, 0.5) * m1 * l1 * l1 if inertia else 0.0
    i2 = rng.uniform(0.01, 0.5) * m2 * l2 * l2 if inertia else 0.0
    return ArmParameters(m1=m1, m2=m2, l1=l1, l2=l2, g=g, I1=i1, I2=i2)


@pytest.fixture
def rng(request: pytest.FixtureRequest) -> np.random.Generator:
    return np.random.default_rng([SEED, zlib.crc32(request.node.name.encode())])


@pytest.fixture
def cases(rng: np.random.Generator):
    """``cases(n)``: n tuples (params, q, qd, qdd) with random arms (every fourth one the
    chapter's pure point-mass arm, I1 = I2 = 0), q in [-2pi, 2pi] rad, qd in [-5, 5] rad/s,
    qdd in [-20, 20] rad/s^2."""
    def make(n: int):
        out = []
        for k in range(n):
            params = random_arm(rng, inertia=(k % 4 != 0))
            q = rng.uniform(-2 * np.pi, 2 * np.pi, 2)
            qd = rng.uniform(-5.0, 5.0, 2)
            qdd = rng.uniform(-20.0, 20.0, 2)
            out.append((params, q, qd, qdd))
        return out
    return make


@pytest.fixture
def arm(rng: np.random.Generator):
    """``arm(inertia=True)``: one random arm drawn from the test's generator."""
    return lambda inertia=True: random_arm(rng, inertia)
