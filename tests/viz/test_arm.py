"""The arm's drawn links: joint origins of each arm kind match its model, and the drawing moves."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, transform_points
from calbench.robot.presets import kiwifruit_arm_nominal, robonaut_arm_nominal, rvm1_nominal
from calbench.viz.arm import LINK_COLOR, arm_link_points, draw_arm

T_W_B = from_rotvec_t([0.1, -0.2, 0.3], [0.3, -0.2, -1.0])


def _lengths(points):
    return np.linalg.norm(np.diff(points, axis=0), axis=1)


def test_kiwifruit_links_have_the_model_lengths():
    arm = kiwifruit_arm_nominal()
    p = arm.parameter_dict
    q = np.array([0.3, 0.2, -0.4])
    pts = arm_link_points(arm, q, T_W_B)
    assert pts.shape == (5, 3)
    np.testing.assert_allclose(pts[-1], transform_points(T_W_B, arm.tool_points(q[None]))[0])
    np.testing.assert_allclose(pts[0], T_W_B[:3, 3])
    # base -> shoulder is l1, shoulder -> elbow l2, and elbow -> end of link 3 comes out l3:
    # the elbow is rebuilt from theta2 and the end of link 3 from the four-bar's tool point.
    np.testing.assert_allclose(_lengths(pts)[:3], [p["l1"], p["l2"], p["l3"]], rtol=1e-9)


def test_rvm1_links_have_the_model_lengths():
    arm = rvm1_nominal()
    p = arm.parameter_dict
    q = np.array([0.4, 0.3, -0.8, -0.5, 0.2])
    pts = arm_link_points(arm, q)
    np.testing.assert_allclose(pts[-1], arm.tool_points(q[None])[0])
    np.testing.assert_allclose(_lengths(pts), [p["L1"], p["L2"], p["L3"]], rtol=1e-9)


def test_dh_chain_points_are_its_frame_origins():
    arm = robonaut_arm_nominal()
    q = np.linspace(-0.5, 0.5, arm.n_joints)
    pts = arm_link_points(arm, q)
    origins = arm.frame_transforms(q[None])[:, 0, :3, 3]
    assert pts.shape == (arm.n_joints + 2, 3)
    np.testing.assert_allclose(pts[:-1], origins)
    np.testing.assert_allclose(pts[-1], arm.tool_points(q[None])[0])


def test_arm_link_points_wants_one_configuration():
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        arm_link_points(kiwifruit_arm_nominal(), [0.1, 0.2])
    with pytest.raises(InvalidInputError, match="one configuration"):
        arm_link_points(kiwifruit_arm_nominal(), np.zeros((2, 3)))


def test_draw_arm_then_update_moves_links_and_joints(scene):
    arm = kiwifruit_arm_nominal()
    pts0 = arm_link_points(arm, [0.0, 0.1, -0.2], T_W_B)
    h = draw_arm(scene, "/modules/m1/arm", pts0)
    assert scene.get_handle_by_name("/modules/m1/arm/links") is h.links
    np.testing.assert_allclose(h.links.points[:, 0], pts0[:-1], atol=1e-6)
    np.testing.assert_allclose(h.links.points[:, 1], pts0[1:], atol=1e-6)
    np.testing.assert_array_equal(h.links.colors, LINK_COLOR)
    pts1 = arm_link_points(arm, [0.5, 0.3, -0.1], T_W_B)
    h.update(pts1)
    np.testing.assert_allclose(h.joints.points, pts1, atol=1e-6)
    np.testing.assert_allclose(h.links.points[-1, 1], pts1[-1], atol=1e-6)
    assert not np.allclose(pts0, pts1)
    h.update(pts1[:3])  # fewer points: segments and colours follow
    assert h.links.points.shape == (2, 2, 3) and h.links.colors.shape == (2, 2, 3)
    with pytest.raises(InvalidInputError, match="at least 2"):
        h.update(pts1[:1])
    h.remove()
    assert scene.get_handle_by_name("/modules/m1/arm/joints") is None
