"""The predicted-vs-measured overlay of seed 001's GenVisCalData, for the board steps: on a
captured image, the detected points (measured, red), where the previous calibration puts them
(blue) and where the step's new calibration puts them (green), each from the board's pose
fitted (PnP) with that calibration's camera, so the difference shows the camera model's error
over the image, not the pose's."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlmodel import Session

from calbench.errors import ConflictError, NotFoundError
from calbench.io.camera_format import camera_from_dict
from calbench.io.images import decode_image
from calbench.store import modules as module_repo
from calbench.store import sessions as session_repo
from calbench.store.blobs import BlobStore
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.stereo import board_pose, target_points
from calbench.viz.overlay import overlay_points
from calbench.workflow import sessions
from calbench.workflow.targets import board_words


def _predicted(camera: CameraModel | None, obj: NDArray[np.float64],
               uv: NDArray[np.float64]) -> NDArray[np.float64] | None:
    if camera is None:
        return None
    T_c_g = board_pose(camera, obj, uv)
    return project_points(camera, obj @ T_c_g[:3, :3].T + T_c_g[:3, 3])


def _camera(doc: dict[str, Any] | None, side: str) -> CameraModel | None:
    if doc is None or side not in doc:
        return None
    return camera_from_dict(doc[side])


def capture_overlay(
    db: Session, blobs: BlobStore, session_id: int, name: str, seq: int, side: str
) -> tuple[NDArray[np.uint8], dict[str, Any]]:
    """The image of capture `seq` (`side`) and its overlay's points (viz.overlay_points):
    measured, before (the module's published calibration, or none), after (the step's
    result, or none before it is solved)."""
    cal, spec, step = sessions.get_step(db, session_id, name)
    if spec.capture not in ("views", "pose"):
        raise ConflictError(f"step {name} has no images to draw an overlay on")
    capture = next((c for c in session_repo.list_captures(db, session_id=session_id,
                                                          step_name=name) if c.seq == seq), None)
    if capture is None or side not in capture.images:
        raise NotFoundError(f"step {name} of session {session_id} has no {side} image {seq}")
    image = decode_image(blobs.get(capture.images[side]), f"capture {seq} ({side})")
    board = sessions.step_target(db, cal, spec)
    found = target_points(image, board)
    if found is None:
        raise ConflictError(f"{board_words(board)} is not found in {side} image {seq}")
    obj, uv = found
    result = sessions.result_document(db, step)
    after_doc = result if result is not None and "left" in result else None
    published = module_repo.current_publication(db, module_id=cal.module_id)
    before_doc = None if published is None else published.document.get("stereo")
    points = overlay_points(uv, _predicted(_camera(before_doc, side), obj, uv),
                            _predicted(_camera(after_doc, side), obj, uv))
    return image, points
