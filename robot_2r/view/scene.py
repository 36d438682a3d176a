"""The arm's plane as the view draws it: pure functions from a state and a configuration to
points (m, frame base: x right, y up, z out of the plane, z = 0) and colours. No viser, no
ROS: :mod:`robot_2r.view.page` puts these on viser scene nodes, updated in place.

A :class:`Frame` is what the view shows at one step t_k: the state q (rad), the command
tau (N m) answering it, the contact force F (N, of the object on C) at t_k, the target
p~(t_k) (m) and the ellipse and object in effect.

    >>> from robot_2r.model.arm import ArmParameters
    >>> arm_points((0.0, 0.0), ArmParameters()).tolist()
    [[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.8, 0.0, 0.0]]
    >>> force_arrow((0.8, 0.0), (-50.0, 0.0)).round(3).tolist()
    [[0.8, 0.0, 0.0], [0.7, 0.0, 0.0]]
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_2r.model.arm import ArmParameters, elbow_position, forward_kinematics
from robot_2r.model.contact import Box, Disk, HalfPlane
from robot_2r.model.trajectory import Ellipse

__all__ = ['COLOURS', 'FORCE_SCALE', 'TRACE_LENGTH', 'WALL_SPAN', 'Frame', 'arm_points', 'ellipse_points',
           'force_arrow', 'object_outline']

FORCE_SCALE = 0.002   # m of arrow per N of contact force (as the RViz markers: 50 N -> 0.1 m)
TRACE_LENGTH = 90     # frames of the end effector's recent trace (3 s at 30 frames a second)
WALL_SPAN = 2.0       # m of a half-plane's face drawn, centred on its point

COLOURS = {   # RGB 0..255
    'link': (30, 30, 40), 'joint': (230, 120, 30), 'effector': (30, 110, 220),
    'trace': (120, 170, 240), 'target': (220, 40, 40), 'ellipse': (230, 140, 140),
    'object': (90, 150, 90), 'force': (200, 30, 160),
}


@dataclass(frozen=True)
class Frame:
    """What the view shows of step k (t_k = ``t`` s).

    Attributes:
        k, t: the step and its time (s).
        q, qd: joint angles (rad) and rates (rad/s) at t_k.
        tau: the commanded torque (N m) answering the state t_k (NaN when not known).
        force: the contact force (N, frame base) on C at t_k; None in a run without contact.
        target: p~(t_k) (m).
        ellipse: the target ellipse in effect; shape: the object in effect (None: none).
        wall: s of wall time since the first step (0 for a bag), for the real-time factor.
    """

    k: int
    t: float
    q: tuple[float, float]
    qd: tuple[float, float]
    tau: tuple[float, float]
    force: tuple[float, float] | None
    target: tuple[float, float]
    ellipse: Ellipse | None
    shape: HalfPlane | Box | Disk | None
    wall: float = 0.0

    def effector(self, arm: ArmParameters) -> np.ndarray:
        """Point C (m) = FK(q)."""
        return forward_kinematics(self.q, arm)

    def tracking_error(self, arm: ArmParameters) -> float:
        """|p~(t_k) - FK(q_k)| (m)."""
        c = self.effector(arm)
        return math.hypot(self.target[0] - c[0], self.target[1] - c[1])


def _xyz(points) -> np.ndarray:
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return np.column_stack((pts, np.zeros(len(pts))))


def arm_points(q, arm: ArmParameters) -> np.ndarray:
    """(3, 3): joint A (the base origin), joint B (the elbow) and point C, m."""
    return _xyz([(0.0, 0.0), elbow_position(q, arm), forward_kinematics(q, arm)])


def ellipse_points(ellipse: Ellipse, n: int = 120) -> np.ndarray:
    """(n + 1, 3): the target ellipse of eq. 3.12, closed (the last point is the first)."""
    phase = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return _xyz(np.column_stack((ellipse.ax * np.cos(phase) + ellipse.bx,
                                 ellipse.ay * np.sin(phase) + ellipse.by)))


def object_outline(shape: HalfPlane | Box | Disk, n: int = 96) -> np.ndarray:
    """(m, 3): the object's outline as a polyline (m): a half-plane's face (WALL_SPAN long,
    with short hatches on the solid side), a box's four sides, a disk's circle; closed
    outlines end where they begin."""
    if isinstance(shape, HalfPlane):
        (px, py), (nx, ny) = shape.point, shape.normal
        tx, ty = -ny, nx   # along the face
        half = WALL_SPAN / 2.0
        pts = [(px - half * tx, py - half * ty), (px + half * tx, py + half * ty)]
        for s in np.linspace(-half, half, 21):   # hatches into the object, 0.03 m deep
            base = (px + s * tx, py + s * ty)
            pts += [base, (base[0] - 0.03 * (nx + tx), base[1] - 0.03 * (ny + ty))]
        return _xyz(pts)
    if isinstance(shape, Box):
        (cx, cy), (hx, hy) = shape.center, shape.half_extents
        return _xyz([(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy),
                     (cx - hx, cy - hy)])
    (cx, cy), r = shape.center, shape.radius
    phase = np.linspace(0.0, 2.0 * math.pi, n + 1)
    return _xyz(np.column_stack((cx + r * np.cos(phase), cy + r * np.sin(phase))))


def outline_segments(points: np.ndarray, shape) -> np.ndarray:
    """(s, 2, 3): :func:`object_outline`'s points as line segments (a half-plane's are its
    face, then its hatches, pairwise; the others', consecutive)."""
    if isinstance(shape, HalfPlane):
        return points.reshape(-1, 2, 3)
    return np.stack((points[:-1], points[1:]), axis=1)


def force_arrow(c, force, scale: float = FORCE_SCALE) -> np.ndarray:
    """(2, 3): the contact force as an arrow from C (m), ``scale`` m per N."""
    cx, cy = float(c[0]), float(c[1])
    return _xyz([(cx, cy), (cx + scale * float(force[0]), cy + scale * float(force[1]))])
