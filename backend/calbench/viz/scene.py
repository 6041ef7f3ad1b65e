"""The viser 3D scene of a module and of the harvester: frames, frustums, targets, error arrows.

Every function takes a viser `SceneApi` (`server.scene`) and plain data, draws, and returns the
live handles, so it is testable without a browser. Everything is in metres in the module's
world frame w (the centre of the calibration board, z up); `T_a_b` maps frame b to frame a.
Scene names form a tree, one layer per prefix, so a layer is removed by its name:

    /modules/m1/world               frame w
    /modules/m1/base                frame b (T_w_b)
    /modules/m1/cameras/right       frame r (T_w_r), with .../frustum carrying the latest image
    /modules/m1/cameras/left        frame l (T_w_r @ T_r_l), with .../frustum
    /modules/m1/arm, /modules/m1/targets/..., /modules/m1/errors/...   (see draw_arm etc.)

viser composes a child's pose with its parent's, so the parents above are identity frames and
each node carries its pose in w. viser's frustums use OpenCV's camera convention (z forward,
y down), the same as calbench's camera frames, so T_w_c is used as it is.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import viser
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import check_transform, compose, to_quat_t
from calbench.vision.camera import CameraModel
from calbench.viz.arm import draw_arm
from calbench.viz.colors import check_points, legend_ticks, viridis

MODULES = "/modules"
AXES_LENGTH = 0.1  # m: frames on a ~1 m module stay readable without hiding the targets
AXES_RADIUS = 0.004
FRUSTUM_SCALE = 0.12  # m, depth of the drawn frustum
MAX_IMAGE_WIDTH = 480  # px: images on frustums are sent over the websocket; keep them small


def module_root(module_id: str) -> str:
    """The scene name of a module's layer, '/modules/<module_id>'."""
    if not module_id or "/" in module_id:
        raise InvalidInputError(
            f"module_id must be a non-empty name without '/', got {module_id!r}"
        )
    return f"{MODULES}/{module_id}"


def pose_of(T_w_x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(wxyz quaternion (4,), position (3,) m) of a 4x4 pose, in viser's order."""
    q_xyzw, t = to_quat_t(check_transform(T_w_x))
    return np.array([q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]]), t


def _as_camera(camera: CameraModel | tuple[ArrayLike, ArrayLike], side: str) -> CameraModel:
    if isinstance(camera, CameraModel):
        cam = camera
    else:
        try:
            K, size = camera
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"cameras['{side}'] must be a CameraModel or (K (3, 3), (width, height))"
            ) from exc
        cam = CameraModel(np.asarray(K, dtype=np.float64), image_size=tuple(size))  # type: ignore[arg-type]
    if min(cam.image_size) <= 0:
        raise InvalidInputError(f"cameras['{side}'] needs its image_size (width, height) pixels")
    return cam


def frustum_image(image: ArrayLike, max_width: int = MAX_IMAGE_WIDTH) -> NDArray[np.uint8]:
    """A BGR or grey uint8 image (H, W[, 3]) as the RGB (h, w, 3) uint8 viser shows, at most
    max_width pixels wide (aspect kept)."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise InvalidInputError(
            f"image must be uint8 (H, W) grey or (H, W, 3) BGR, got {img.dtype} {img.shape}"
        )
    rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB if img.ndim == 2 else cv2.COLOR_BGR2RGB)
    if rgb.shape[1] > max_width:
        h = max(1, round(rgb.shape[0] * max_width / rgb.shape[1]))
        rgb = cv2.resize(rgb, (max_width, h), interpolation=cv2.INTER_AREA)
    return np.asarray(rgb, dtype=np.uint8)


@dataclass
class ModuleHandles:
    """The handles draw_module created; `root` is the layer's scene name."""

    root: str
    scene: Any
    world: viser.FrameHandle
    base: viser.FrameHandle
    cameras: dict[str, viser.FrameHandle] = field(default_factory=dict)
    frustums: dict[str, viser.CameraFrustumHandle] = field(default_factory=dict)
    label: viser.LabelHandle | None = None

    def set_image(self, side: str, image: ArrayLike) -> None:
        """Put the latest image (BGR uint8, e.g. with the overlay drawn) on a frustum."""
        if side not in self.frustums:
            raise InvalidInputError(f"side must be one of {sorted(self.frustums)}, got {side!r}")
        self.frustums[side].image = frustum_image(image)

    def remove(self) -> None:
        """Remove the module's whole layer (arm, targets and errors drawn under it too)."""
        self.scene.remove_by_name(self.root)


def draw_module(
    scene: viser.SceneApi,
    module_id: str,
    *,
    T_w_b: ArrayLike,
    T_w_r: ArrayLike,
    T_r_l: ArrayLike,
    cameras: Mapping[str, CameraModel | tuple[ArrayLike, ArrayLike]],
    image_right: ArrayLike | None = None,
    image_left: ArrayLike | None = None,
    frustum_scale: float = FRUSTUM_SCALE,
) -> ModuleHandles:
    """Draw a module's world, base and camera frames and its two camera frustums.

    T_w_b, T_w_r, T_r_l: (4, 4) poses in metres (base and right camera in the world, left
    camera in the right camera's frame); cameras: {"right": ..., "left": ...}, each a
    CameraModel or (K (3, 3) px, (width, height) px), giving each frustum's field of view and
    aspect; image_right, image_left: the latest BGR uint8 images (H, W, 3), drawn on the
    frustums. Names: /modules/<module_id>/{world, base, cameras/right[/frustum], cameras/left
    [/frustum], label}.
    """
    root = module_root(module_id)
    T_w_r = check_transform(T_w_r, "T_w_r")
    T_w_l = compose(T_w_r, check_transform(T_r_l, "T_r_l"))
    missing = {"right", "left"} - set(cameras)
    if missing:
        raise InvalidInputError(f"cameras must have 'right' and 'left' entries, missing {missing}")
    world = scene.add_frame(
        f"{root}/world", axes_length=2 * AXES_LENGTH, axes_radius=AXES_RADIUS
    )
    wxyz, pos = pose_of(check_transform(T_w_b, "T_w_b"))
    base = scene.add_frame(
        f"{root}/base", axes_length=AXES_LENGTH, axes_radius=AXES_RADIUS, wxyz=wxyz, position=pos
    )
    handles = ModuleHandles(root, scene, world, base)
    images = {"right": image_right, "left": image_left}
    for side, T_w_c in (("right", T_w_r), ("left", T_w_l)):
        cam = _as_camera(cameras[side], side)
        width, height = cam.image_size
        wxyz, pos = pose_of(T_w_c)
        name = f"{root}/cameras/{side}"
        handles.cameras[side] = scene.add_frame(
            name, axes_length=0.5 * AXES_LENGTH, axes_radius=0.5 * AXES_RADIUS,
            wxyz=wxyz, position=pos,
        )
        image = images[side]
        handles.frustums[side] = scene.add_camera_frustum(
            f"{name}/frustum",
            fov=float(2.0 * np.arctan2(0.5 * height, cam.fy)),  # viser wants the vertical fov
            aspect=width / height,
            scale=frustum_scale,
            thickness=0.002,
            color=(40, 40, 40) if side == "right" else (90, 90, 160),
            image=None if image is None else frustum_image(image),
        )
    handles.label = scene.add_label(
        f"{root}/label", module_id, position=T_w_r[:3, 3] + np.array([0.0, 0.0, -0.05])
    )
    return handles


def draw_target(
    scene: viser.SceneApi,
    name: str,
    points_w: ArrayLike,
    *,
    grid_shape: tuple[int, int] | None = None,
    color: tuple[int, int, int] = (30, 30, 30),
    point_size: float = 0.008,
) -> viser.PointCloudHandle:
    """Draw a checkerboard's corners or a dot grid's dots where they were measured.

    points_w: (N, 3) metres in the world frame; grid_shape: (cols, rows) with N = cols * rows
    and the points row by row (the detectors' order), to join neighbours with thin lines so
    the board reads as a board (<name>/grid); color: RGB 0-255; point_size: metres. Returns
    the point cloud handle (named as given, e.g. '/modules/m1/targets/plate').
    """
    pts = check_points(points_w, 3, "points_w", "metres in the world frame")
    if grid_shape is not None:
        cols, rows = (int(g) for g in grid_shape)
        if cols * rows != len(pts) or cols < 1 or rows < 1:
            raise InvalidInputError(
                f"grid_shape (cols, rows) = {grid_shape} needs cols * rows = {len(pts)} points"
            )
        grid = pts.reshape(rows, cols, 3)
        segments = np.concatenate([
            np.stack([grid[:, :-1], grid[:, 1:]], axis=2).reshape(-1, 2, 3),
            np.stack([grid[:-1, :], grid[1:, :]], axis=2).reshape(-1, 2, 3),
        ])
        if len(segments):
            scene.add_line_segments(
                f"{name}/grid", segments.astype(np.float32), (150, 150, 150),
                thickness=0.25 * point_size,
            )
    # float32: float16 would round millimetre detail away at a metre from the origin.
    return scene.add_point_cloud(
        name, pts.astype(np.float32), np.asarray(color, dtype=np.uint8),
        point_size=point_size, point_shape="circle", precision="float32",
    )


def draw_view_poses(
    scene: viser.SceneApi, name: str, T_w_g: ArrayLike, *, axes_length: float = 0.05
) -> viser.BatchedAxesHandle:
    """Draw the target's pose in each captured view as a small set of axes.

    T_w_g: (V, 4, 4) the target (board, grid, fixture) in the world frame in each view,
    metres. One batched node (named as given), so fifty views cost one scene node.
    """
    T = check_transform(T_w_g, "T_w_g").reshape(-1, 4, 4)
    poses = [pose_of(t) for t in T]
    wxyzs = np.array([w for w, _ in poses]).reshape(-1, 4)
    positions = np.array([p for _, p in poses]).reshape(-1, 3)
    return scene.add_batched_axes(
        name, wxyzs.astype(np.float32), positions.astype(np.float32),
        axes_length=axes_length, axes_radius=0.08 * axes_length,
    )


@dataclass
class ErrorArrowsHandle:
    """Error arrows drawn by draw_error_arrows.

    errors_mm: (N,) distance measured -> predicted in mm; vmax_mm: the error drawn yellow;
    legend: (value mm, (r, g, b)) pairs of the colour map; exaggeration: drawn length over
    true length.
    """

    root: str
    scene: Any
    segments: viser.LineSegmentsHandle
    dots: viser.PointCloudHandle
    label: viser.LabelHandle | None
    errors_mm: NDArray[np.float64]
    vmax_mm: float
    legend: tuple[tuple[float, tuple[int, ...]], ...]
    exaggeration: float

    def remove(self) -> None:
        self.scene.remove_by_name(self.root)


def draw_error_arrows(
    scene: viser.SceneApi,
    name: str,
    measured_w: ArrayLike,
    predicted_w: ArrayLike,
    *,
    exaggeration: float = 1.0,
    vmax_mm: float | None = None,
    thickness: float = 0.002,
) -> ErrorArrowsHandle:
    """Draw a line from each measured point towards its predicted point, coloured by error.

    measured_w, predicted_w: (N, 3) metres in the world frame. Each segment starts at the
    measured point and ends at measured + exaggeration * (predicted - measured), so millimetre
    errors can be seen at the scale of a module. Colour: Viridis of the error |predicted -
    measured| in mm from 0 (purple) to vmax_mm (yellow; default the largest error). Names:
    <name>/segments (N, 2, 3), <name>/measured (the points), <name>/label (the largest error).
    """
    m = check_points(measured_w, 3, "measured_w", "metres in the world frame")
    p = check_points(predicted_w, 3, "predicted_w", "metres in the world frame")
    if m.shape != p.shape:
        raise InvalidInputError(
            f"predicted_w must have the shape of measured_w {m.shape}, got {p.shape}"
        )
    if not exaggeration > 0:
        raise InvalidInputError(f"exaggeration must be positive, got {exaggeration}")
    errors_mm = 1e3 * np.linalg.norm(p - m, axis=1)
    vmax = float(errors_mm.max(initial=0.0)) if vmax_mm is None else float(vmax_mm)
    colours = viridis(errors_mm, 0.0, vmax)
    segments = np.stack([m, m + exaggeration * (p - m)], axis=1).astype(np.float32)
    seg_handle = scene.add_line_segments(
        f"{name}/segments", segments, np.repeat(colours[:, None, :], 2, axis=1),
        thickness=thickness,
    )
    dots = scene.add_point_cloud(
        f"{name}/measured", m.astype(np.float32), colours, point_size=2.5 * thickness,
        point_shape="circle", precision="float32",
    )
    label = None
    if len(m):
        worst = int(np.argmax(errors_mm))
        text = f"max {errors_mm[worst]:.1f} mm" + (
            f" (drawn x{exaggeration:g})" if exaggeration != 1.0 else ""
        )
        label = scene.add_label(f"{name}/label", text, position=segments[worst, 1])
    return ErrorArrowsHandle(
        name, scene, seg_handle, dots, label, errors_mm, vmax, legend_ticks(0.0, vmax),
        float(exaggeration),
    )


@dataclass(frozen=True)
class ModuleScene:
    """What draw_harvester draws of one module (poses in the harvester's shared world frame).

    The fields are draw_module's arguments; link_points_w: the arm's joint origins (N, 3) m,
    or None; targets_w: {name: (N, 3) m} point sets drawn under .../targets/<name>;
    target_grids: {name: (cols, rows)} for the targets that are boards (see draw_target).
    """

    module_id: str
    T_w_b: NDArray[np.float64]
    T_w_r: NDArray[np.float64]
    T_r_l: NDArray[np.float64]
    cameras: Mapping[str, CameraModel | tuple[ArrayLike, ArrayLike]]
    image_right: NDArray[np.uint8] | None = None
    image_left: NDArray[np.uint8] | None = None
    link_points_w: NDArray[np.float64] | None = None
    targets_w: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)
    target_grids: Mapping[str, tuple[int, int]] = field(default_factory=dict)


def draw_harvester(
    scene: viser.SceneApi, modules: Sequence[ModuleScene]
) -> dict[str, ModuleHandles]:
    """Draw every module of a harvester (typically four) in their shared world frame.

    Each module's frames, frustums, arm (/modules/<id>/arm) and targets
    (/modules/<id>/targets/<name>) are drawn with draw_module, draw_arm and draw_target; the
    scene's up direction is set to +z. Returns {module_id: ModuleHandles}.
    """
    ids = [m.module_id for m in modules]
    if len(set(ids)) != len(ids):
        raise InvalidInputError(f"module ids must be unique, got {ids}")
    scene.set_up_direction("+z")
    out: dict[str, ModuleHandles] = {}
    for m in modules:
        handles = draw_module(
            scene, m.module_id, T_w_b=m.T_w_b, T_w_r=m.T_w_r, T_r_l=m.T_r_l, cameras=m.cameras,
            image_right=m.image_right, image_left=m.image_left,
        )
        if m.link_points_w is not None:
            draw_arm(scene, f"{handles.root}/arm", m.link_points_w)
        for target, pts in m.targets_w.items():
            draw_target(scene, f"{handles.root}/targets/{target}", pts,
                        grid_shape=m.target_grids.get(target))
        out[m.module_id] = handles
    return out


def harvester_points(modules: Sequence[ModuleScene]) -> NDArray[np.float64]:
    """Every point worth keeping in view (frame origins, arm, targets), (N, 3) m, for
    fit_camera."""
    pts: list[NDArray[np.float64]] = []
    for m in modules:
        pts.append(np.asarray(m.T_w_b, dtype=np.float64)[None, :3, 3])
        T_w_r = np.asarray(m.T_w_r, dtype=np.float64)
        pts.append(T_w_r[None, :3, 3])
        pts.append(compose(T_w_r, m.T_r_l)[None, :3, 3])
        pts.append(np.zeros((1, 3)))
        if m.link_points_w is not None:
            pts.append(np.asarray(m.link_points_w, dtype=np.float64).reshape(-1, 3))
        pts.extend(np.asarray(t, dtype=np.float64).reshape(-1, 3) for t in m.targets_w.values())
    return np.concatenate(pts) if pts else np.zeros((0, 3))
