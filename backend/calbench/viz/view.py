"""Where the viser camera starts: a view that fits the scene.

`fit_camera` looks at the centre of the points' bounding box from an oblique direction, far
enough that their bounding sphere fits the vertical field of view, and sets it as the server's
initial camera (new clients and "Reset View"), on every connected client, or on one client.
The browser tests embed viser in an iframe and take screenshots after connecting, so the
first view has to show the module without anyone orbiting. Metres, world frame, z up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.viz.colors import check_points

# From the side and a little above: the cameras under the board, the arm and the board all
# stay apart in the image (straight down would stack them).
DEFAULT_DIRECTION = (1.0, -1.3, 0.8)
MIN_RADIUS = 0.05  # m: a single point still gets a sensible distance


@dataclass(frozen=True)
class CameraPose:
    """A viewer camera: position and look_at (3,) metres in the world frame; up (3,)."""

    position: NDArray[np.float64]
    look_at: NDArray[np.float64]
    up: NDArray[np.float64]


def fitting_pose(
    points_w: ArrayLike,
    *,
    fov: float = np.deg2rad(75.0),
    direction: ArrayLike = DEFAULT_DIRECTION,
    up: ArrayLike = (0.0, 0.0, 1.0),
    margin: float = 1.15,
) -> CameraPose:
    """The camera pose that keeps points_w (N, 3) metres in view with a vertical field of
    view fov (rad), looking along -direction at the centre of their bounding box."""
    pts = check_points(points_w, 3, "points_w", "metres in the world frame")
    if len(pts) == 0:
        raise InvalidInputError("points_w must hold at least one point (N >= 1, 3)")
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    if not np.linalg.norm(d) > 0:
        raise InvalidInputError("direction must be a non-zero (3,) vector")
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    radius = max(float(np.linalg.norm(pts - centre, axis=1).max()), MIN_RADIUS)
    # The bounding sphere seen under the half-angle fov/2 just touches the view's edges.
    distance = margin * radius / np.sin(0.5 * fov)
    position = centre + distance * d / np.linalg.norm(d)
    return CameraPose(position, centre, np.asarray(up, dtype=np.float64).reshape(3))


def fit_camera(
    target: viser.ViserServer | viser.ClientHandle | Any,
    points_w: ArrayLike,
    *,
    direction: ArrayLike = DEFAULT_DIRECTION,
    up: ArrayLike = (0.0, 0.0, 1.0),
    margin: float = 1.15,
) -> CameraPose:
    """Point the viewer so the scene fills the view; return the pose set.

    target: a ViserServer (sets its initial camera, which new clients and "Reset View" use,
    and moves every connected client) or a ClientHandle (moves that client's camera);
    points_w: (N, 3) metres in the world frame, the points to keep in view (see
    scene.harvester_points); direction: from the look-at point towards the camera.
    """
    if hasattr(target, "initial_camera"):
        cam = target.initial_camera
        pose = fitting_pose(points_w, fov=cam.fov, direction=direction, up=up, margin=margin)
        cam.position = pose.position
        cam.look_at = pose.look_at
        cam.up = pose.up
        for client in target.get_clients().values():
            _move_client(client, pose)
        return pose
    if hasattr(target, "camera"):
        pose = fitting_pose(
            points_w, fov=target.camera.fov, direction=direction, up=up, margin=margin
        )
        _move_client(target, pose)
        return pose
    raise InvalidInputError(
        f"target must be a viser.ViserServer or ClientHandle, got {type(target).__name__}"
    )


def _move_client(client: Any, pose: CameraPose) -> None:
    # viser's position setter shifts look_at along with it, so look_at goes last.
    with client.atomic():
        client.camera.up_direction = pose.up
        client.camera.position = pose.position
        client.camera.look_at = pose.look_at
