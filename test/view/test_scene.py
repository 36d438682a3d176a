"""The view's pure scene (robot_2r.view.scene) against the model, and its doctests."""
from __future__ import annotations

import doctest
import math

import numpy as np

from robot_2r.model.arm import ArmParameters, elbow_position, forward_kinematics
from robot_2r.model.contact import Box, Disk, HalfPlane, signed_distance
from robot_2r.model.trajectory import Ellipse, target_floats
from robot_2r.view import scene


def test_doctests():
    assert doctest.testmod(scene).failed == 0


def test_arm_points_are_the_base_the_elbow_and_fk():
    arm = ArmParameters(l1=0.5, l2=0.3)
    for q in ((0.3, -1.1), (2.0, 0.4), (-0.7, 2.9)):
        a, b, c = scene.arm_points(q, arm)
        np.testing.assert_allclose(a, 0.0)
        np.testing.assert_allclose(b[:2], elbow_position(q, arm))
        np.testing.assert_allclose(c[:2], forward_kinematics(q, arm))
        assert b[2] == c[2] == 0.0


def test_ellipse_points_lie_on_the_target_path():
    ellipse = Ellipse(ax=0.25, ay=0.1, f=2.0, bx=0.05, by=0.45)
    pts = scene.ellipse_points(ellipse, n=60)
    np.testing.assert_allclose(pts[0], pts[-1])
    for t in np.linspace(0.0, math.pi, 7):   # the target at any t is on the drawn curve
        px, py = target_floats(t, ellipse)[:2]
        assert np.min(np.hypot(pts[:, 0] - px, pts[:, 1] - py)) < 0.25 * 2 * math.pi / 60


def test_object_outlines_lie_on_the_objects_surface():
    for shape in (Box(center=(-0.3, 0.5), half_extents=(0.1, 0.05)), Disk(center=(0.2, 0.4), radius=0.12)):
        pts = scene.object_outline(shape)
        np.testing.assert_allclose(pts[0], pts[-1])
        for p in pts:
            assert abs(signed_distance(p[:2], shape)[0]) < 1e-3
    wall = HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0))
    segs = scene.outline_segments(scene.object_outline(wall), wall)
    face = segs[0]
    assert np.allclose(face[:, 0], -0.2) and abs(face[1, 1] - face[0, 1]) == scene.WALL_SPAN
    assert all(signed_distance(s[1, :2], wall)[0] < 0 for s in segs[1:])   # hatches inside the wall


def test_force_arrow_is_scaled_in_newtons():
    arrow = scene.force_arrow((0.1, 0.2), (30.0, -40.0))
    np.testing.assert_allclose(np.linalg.norm(arrow[1] - arrow[0]), 50.0 * scene.FORCE_SCALE)


def test_frame_tracking_error():
    arm = ArmParameters()
    frame = scene.Frame(k=0, t=0.0, q=(0.0, 0.0), qd=(0.0, 0.0), tau=(0.0, 0.0), force=None,
                        target=(0.8, 0.3), ellipse=None, shape=None)
    assert math.isclose(frame.tracking_error(arm), 0.3)
