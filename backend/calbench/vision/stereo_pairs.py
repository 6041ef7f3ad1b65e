"""Consistent target labelling across the two images of each stereo pair.

A symmetric target (a checkerboard or a dot grid with no origin mark) is labelled by the
detector with a rule of its own (e.g. "point 0 nearest the top-left pixel"), and when the board
is turned by about 45 degrees or more the left and right images of one pair can be labelled
differently: the right labels are then the left ones turned by 180 degrees about the target's
centre (or by 90 degrees on a square board). Because the target frame sits at the board's
centre, such a relabelling is a rotation Rz of the object points, and it changes that pair's
apparent rig pose T_r_w inv(T_l_w) by the same rotation. So each pair's right labels are
chosen, among the target's symmetries, as the ones whose rig pose agrees with the most other
pairs (a consensus over per-view PnP poses): the rig is the same for every pair.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from calbench.errors import DegenerateDataError
from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.vision.camera import CameraModel

AGREE_DEG = 5.0
"""Two pairs agree on the rig when their relative rotations differ by less than this."""


def target_symmetries(cols: int, rows: int) -> tuple[float, ...]:
    """Rotations about the target's z axis (rad) that map a cols x rows grid onto itself."""
    return (0.0, np.pi / 2, np.pi, 3 * np.pi / 2) if cols == rows else (0.0, np.pi)


def _Rz(angle: float) -> NDArray[np.float64]:
    T = np.eye(4)
    c, s = np.cos(angle), np.sin(angle)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _pose(camera: CameraModel, obj: NDArray, uv: NDArray) -> NDArray[np.float64]:
    ok, rvec, tvec = cv2.solvePnP(obj, uv, camera.K, camera.dist)
    if not ok:
        raise DegenerateDataError("could not place a board view by PnP")
    return from_rotvec_t(rvec.ravel(), tvec.ravel())


def align_right_labels(
    object_points_l: Sequence[NDArray[np.float64]],
    image_points_l: Sequence[NDArray[np.float64]],
    object_points_r: Sequence[NDArray[np.float64]],
    image_points_r: Sequence[NDArray[np.float64]],
    camera_l: CameraModel,
    camera_r: CameraModel,
    symmetries: Sequence[float] = (0.0, np.pi),
) -> list[NDArray[np.float64]]:
    """Right object points (per pair (N_v, 3), metres) relabelled to agree with the left.

    object_points_*: per pair the target points the detector assigned to image_points_*
    (N, 2) px; symmetries: angles of the target's symmetry rotations (`target_symmetries`).
    Returns, for each pair, object_points_r rotated by the chosen symmetry (unchanged when the
    labels already agree).
    """
    V = len(object_points_l)
    rel = []  # rel[v][k]: rig pose of pair v if its right labels are turned by symmetry k
    for v in range(V):
        T_l_w = _pose(camera_l, object_points_l[v], image_points_l[v])
        T_r_w = _pose(camera_r, object_points_r[v], image_points_r[v])
        # relabelled points o' = Rz(a) o are seen under the pose T_r_w Rz(-a)
        rel.append([T_r_w @ _Rz(-a) @ invert(T_l_w) for a in symmetries])

    def agree(A: NDArray, B: NDArray) -> bool:
        return bool(np.degrees(rotation_angle(A[:3, :3].T @ B[:3, :3])) < AGREE_DEG)

    best_votes, best = -1, rel[0][0]
    for v in range(V):
        for k in range(len(symmetries)):
            votes = sum(any(agree(rel[v][k], c) for c in rel[u]) for u in range(V))
            if votes > best_votes:
                best_votes, best = votes, rel[v][k]
    out = []
    for v in range(V):
        angles = [rotation_angle(best[:3, :3].T @ c[:3, :3]) for c in rel[v]]
        k = int(np.argmin(angles))
        out.append(np.asarray(object_points_r[v]) @ _Rz(symmetries[k])[:3, :3].T)
    return out
