"""The target ellipse p~(t) of eq. 3.12 and its exact time derivative.

p~(t) = (Ax cos(f t) + Bx, Ay sin(f t) + By), in m, base frame; f in rad/s; t in s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot_2r.model.arm import finite_float_fields


@dataclass(frozen=True)
class Ellipse:
    """Target ellipse of eq. 3.12 (Table 3.1 defaults)."""

    ax: float = 0.3        # m, amplitude along x
    ay: float = 0.1        # m, amplitude along y
    f: float = math.pi     # rad/s, angular frequency
    bx: float = 0.0        # m, centre x
    by: float = 0.5        # m, centre y

    def __post_init__(self) -> None:
        finite_float_fields(self)

    def radius_range(self, samples: int = 3600) -> tuple[float, float]:
        """Smallest and largest distance (m) of the ellipse from the base origin."""
        phase = np.linspace(0.0, 2.0 * math.pi, samples, endpoint=False)
        r = np.hypot(self.ax * np.cos(phase) + self.bx, self.ay * np.sin(phase) + self.by)
        return float(r.min()), float(r.max())


def target(t: float, ellipse: Ellipse) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Target position p~ (m) and velocity v~ = dp~/dt (m/s) at time ``t`` s (eq. 3.12).

    >>> p, v = target(0.0, Ellipse())
    >>> p.tolist(), np.round(v, 12).tolist()
    ([0.3, 0.5], [-0.0, 0.314159265359])
    """
    px, py, vx, vy = target_floats(t, ellipse)
    return np.array((px, py)), np.array((vx, vy))


def target_floats(t: float, ellipse: Ellipse) -> tuple[float, float, float, float]:
    """:func:`target` as plain floats (px, py, vx, vy), m and m/s: the trajectory
    generator's step.

    >>> target_floats(0.0, Ellipse())[:2]
    (0.3, 0.5)
    """
    ft = ellipse.f * t
    c, s = math.cos(ft), math.sin(ft)
    return (ellipse.ax * c + ellipse.bx, ellipse.ay * s + ellipse.by,
            -ellipse.ax * ellipse.f * s, ellipse.ay * ellipse.f * c)
