"""The arm in the 3D view: its links as a polyline through the joint origins, updatable.

`arm_link_points(arm, q, T_w_b)` gives the joint origins of any calbench arm at joints q in the
world frame, from the models' public interface only: a DH chain's `frame_transforms`, and for
the kiwifruit arm (seed 000 Eq. 18) and the RV-M1 (seed 002 Eq. 4-10) the link geometry
rebuilt from their named parameters and their tool point (so the drawn tip is exactly the
modelled one). `draw_arm` draws such points and returns an ArmHandle whose `update(points)`
moves the drawing as the arm moves. Metres; frames as in DESIGN.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import check_transform, transform_points
from calbench.robot.dh import DHChain
from calbench.robot.kiwifruit import KiwifruitArm
from calbench.robot.model import ArmModel, as_joint_batch
from calbench.robot.rvm1 import RVM1Arm
from calbench.viz.colors import check_points

LINK_COLOR = (230, 120, 20)  # orange: apart from the frames' RGB axes and the grey frustums
JOINT_COLOR = (60, 60, 60)


def arm_link_points(
    arm: ArmModel, q: ArrayLike, T_w_b: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Joint origins from the base to the tool point, (K, 3) metres in the world frame.

    arm: any calbench arm model; q: (n_joints,) joint readings in rad; T_w_b: (4, 4) the base
    in the world (identity: points in the base frame). The first point is the base origin, the
    last the model's tool point. Arms of another kind are drawn as base origin -> tool point.
    """
    batch = as_joint_batch(q, len(arm.joint_names))
    if len(batch) != 1:
        raise InvalidInputError(f"q must be one configuration (n_joints,), got {batch.shape}")
    tool = arm.tool_points(batch)[0]
    if isinstance(arm, DHChain):
        origins = arm.frame_transforms(batch)[:, 0, :3, 3]
        pts_b = np.vstack([origins, tool])
    elif isinstance(arm, KiwifruitArm):
        pts_b = _kiwifruit_points(arm.parameter_dict, batch[0], tool)
    elif isinstance(arm, RVM1Arm):
        pts_b = _rvm1_points(arm.parameter_dict, batch[0], tool)
    else:
        pts_b = np.vstack([np.zeros(3), tool])
    if T_w_b is None:
        return pts_b
    return transform_points(check_transform(T_w_b, "T_w_b"), pts_b)


def _kiwifruit_points(p: dict[str, float], q: NDArray[np.float64], tool: NDArray[np.float64]):
    """Base, shoulder (top of l1), elbow (end of l2), end of l3, pick point; base frame, z up."""
    t1 = q[0] + p["theta1_offset"]
    t2 = q[1] + p["theta2_offset"]
    radial = np.array([np.sin(t1), np.cos(t1), 0.0])
    lateral = np.array([np.cos(t1), -np.sin(t1), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    shoulder = p["l1"] * up
    elbow = shoulder + p["l2"] * (np.sin(t2) * radial + np.cos(t2) * up)
    # Eq. 18: the pick point is the end of link 3 plus the offsets g (lateral, radial, up); the
    # end of link 3 follows from the tool point without re-solving the four-bar linkage.
    end3 = tool - p["g1"] * lateral - p["g2"] * radial - p["g3"] * up
    return np.vstack([np.zeros(3), shoulder, elbow, end3, tool])


def _rvm1_points(p: dict[str, float], q: NDArray[np.float64], tool: NDArray[np.float64]):
    """Shoulder (the base origin), elbow, wrist pitch axis, grip centre; base frame, y up."""
    t1 = q[0] + p["waist_offset"]
    a = q[1] + p["shoulder_offset"]
    b = a - (q[2] + p["elbow_offset"])
    radial = np.array([np.sin(t1), 0.0, np.cos(t1)])
    up = np.array([0.0, 1.0, 0.0])
    elbow = p["L1"] * (np.sin(a) * radial + np.cos(a) * up)
    wrist = elbow + p["L2"] * (np.sin(b) * radial + np.cos(b) * up)
    return np.vstack([np.zeros(3), elbow, wrist, tool])


def _segments(points: NDArray[np.float64]) -> NDArray[np.float32]:
    return np.stack([points[:-1], points[1:]], axis=1).astype(np.float32)


@dataclass
class ArmHandle:
    """The drawn arm: `links` (K-1 segments) and `joints` (K points) under `root`."""

    root: str
    scene: Any
    links: viser.LineSegmentsHandle
    joints: viser.PointCloudHandle

    def update(self, link_points_w: ArrayLike) -> None:
        """Move the drawing to new joint origins (K, 3) metres in the world frame."""
        pts = _check_links(link_points_w)
        # Colours are per segment / per point in viser: resend them in case K changed.
        self.links.points = _segments(pts)
        self.links.colors = np.tile(np.array(LINK_COLOR, np.uint8), (len(pts) - 1, 2, 1))
        self.joints.points = pts.astype(np.float32)
        self.joints.colors = np.tile(np.array(JOINT_COLOR, np.uint8), (len(pts), 1))

    def remove(self) -> None:
        self.scene.remove_by_name(self.root)


def _check_links(link_points_w: ArrayLike) -> NDArray[np.float64]:
    pts = check_points(link_points_w, 3, "link_points_w", "metres in the world frame")
    if len(pts) < 2:
        raise InvalidInputError(
            f"link_points_w needs at least 2 points (K >= 2, 3), got {pts.shape}"
        )
    return pts


def draw_arm(
    scene: viser.SceneApi,
    name: str,
    link_points_w: ArrayLike,
    *,
    thickness: float = 0.012,
) -> ArmHandle:
    """Draw an arm's links as a polyline through its joint origins.

    link_points_w: (K, 3) metres in the world frame, base first and tool point last (see
    arm_link_points); thickness: link width in metres. Names: <name>/links (K-1, 2, 3)
    segments, <name>/joints (K points). Returns an ArmHandle; `.update(points)` moves it.
    """
    pts = _check_links(link_points_w)
    links = scene.add_line_segments(
        f"{name}/links", _segments(pts), np.array(LINK_COLOR, np.uint8), thickness=thickness
    )
    joints = scene.add_point_cloud(
        f"{name}/joints", pts.astype(np.float32), np.array(JOINT_COLOR, np.uint8),
        point_size=1.6 * thickness, point_shape="circle", precision="float32",
    )
    return ArmHandle(name, scene, links, joints)
