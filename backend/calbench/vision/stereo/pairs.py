"""Consistent target labelling across the two images of each stereo pair.

A symmetric target (a checkerboard or a dot grid with no origin mark) is labelled by the
detector with a rule of its own (e.g. "point 0 nearest the top-left pixel"), and when the board
is turned by about 45 degrees or more the left and right images of one pair can be labelled
differently: the right labels are then the left ones turned by 180 degrees about the target's
centre (or by 90 degrees on a square board). Because the target frame sits at the board's
centre, such a relabelling is a rotation Rz of the object points, and it changes that pair's
apparent rig pose T_r_g inv(T_l_g) by the same rotation. So each pair's right labels are
chosen, among the target's symmetries, as the ones whose rig pose agrees with the most other
pairs (a consensus over per-view PnP poses): the rig is the same for every pair.

`stereo_views` turns per-image detections (`target_points`) of both cameras into the views
`stereo.calibrate_stereo` takes: pairs found in both images, labels aligned, restricted to the
points seen in both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calbench.geometry.se3 import invert, rotation_angle
from calbench.vision.camera import CameraModel
from calbench.vision.detect import detect_board
from calbench.vision.stereo.calibrate import board_pose
from calbench.vision.targets import Board, CharucoTarget, CircleGrid

TargetPoints = tuple[NDArray[np.float64], NDArray[np.float64]]
"""A detection: target points (N, 3) metres and their pixels (N, 2)."""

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
        T_l_g = board_pose(camera_l, object_points_l[v], image_points_l[v])
        T_r_g = board_pose(camera_r, object_points_r[v], image_points_r[v])
        # relabelled points o' = Rz(a) o are seen under the pose T_r_g Rz(-a)
        rel.append([T_r_g @ _Rz(-a) @ invert(T_l_g) for a in symmetries])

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


def board_symmetries(target: Board) -> tuple[float, ...]:
    """Rotations (rad) about the target's z axis under which its detections may be relabelled:
    none for a ChArUco board (every corner has its id) or an asymmetric circle grid of an odd
    number of rows, a half turn for one of an even number, else `target_symmetries`."""
    if isinstance(target, CharucoTarget):
        return (0.0,)
    if isinstance(target, CircleGrid) and target.asymmetric:
        return (0.0, np.pi) if target.half_turn else (0.0,)
    return target_symmetries(target.cols, target.rows)


def target_points(image: NDArray[np.uint8], target: Board) -> TargetPoints | None:
    """Detect any board in an image (`detect.detect_board`); (object points (N, 3) m, pixels
    (N, 2)) or None."""
    return detect_board(image, target).points()


def common_points(
    a: TargetPoints, b: TargetPoints
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Object points (N, 3) found in both detections and their pixels (N, 2) in each: the
    features matched by their board point, which is their id (a ChArUco pair may see two
    different parts of the board)."""
    (obj_a, uv_a), (obj_b, uv_b) = a, b
    key_a = {tuple(np.round(p, 9)): i for i, p in enumerate(obj_a)}
    pairs = [(key_a[k], j) for j, k in enumerate(map(tuple, np.round(obj_b, 9))) if k in key_a]
    ia = np.array([i for i, _ in pairs], dtype=int)
    ib = np.array([j for _, j in pairs], dtype=int)
    return np.asarray(obj_a)[ia], np.asarray(uv_a)[ia], np.asarray(uv_b)[ib]


@dataclass(frozen=True)
class StereoViews:
    """Views for `calibrate_stereo`: per view object points (N_v, 3), left and right pixels
    (N_v, 2); pairs: the index of the input pair each view comes from."""

    object_points: tuple[NDArray[np.float64], ...]
    image_points_l: tuple[NDArray[np.float64], ...]
    image_points_r: tuple[NDArray[np.float64], ...]
    pairs: tuple[int, ...]


def stereo_views(
    found_l: Sequence[TargetPoints | None],
    found_r: Sequence[TargetPoints | None],
    camera_l: CameraModel,
    camera_r: CameraModel,
    symmetries: Sequence[float] = (0.0, np.pi),
    *,
    min_points: int = 8,
) -> StereoViews:
    """The pairs whose target was found in both images, with aligned labels (see module)."""
    both = [
        (i, a, b)
        for i, (a, b) in enumerate(zip(found_l, found_r, strict=True))
        if a is not None and b is not None
    ]
    if not both:
        return StereoViews((), (), (), ())
    obj_r = align_right_labels(
        [a[0] for _, a, _ in both],
        [a[1] for _, a, _ in both],
        [b[0] for _, _, b in both],
        [b[1] for _, _, b in both],
        camera_l,
        camera_r,
        symmetries,
    )
    views: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], int]] = []
    for (i, a, b), o in zip(both, obj_r, strict=True):
        obj, uv_l, uv_r = common_points(a, (o, b[1]))
        if len(obj) >= min_points:
            views.append((obj, uv_l, uv_r, i))
    return StereoViews(
        tuple(v[0] for v in views),
        tuple(v[1] for v in views),
        tuple(v[2] for v in views),
        tuple(v[3] for v in views),
    )
