"""The next-view hint of a board step (issue 10, point 4): from the step's captures so far,
where the technician should put the board next so that the camera's projection over the image
becomes most certain (`vision.intrinsics.next_best_view`), in the technician's words and as
the board's outline in the image.

Per camera ("left" or "right"): the views in which that camera saw the whole board (in the
stereo step, the views both cameras saw whole, and the hinted pose must keep the board in
both images, through T_o_c fitted from those views). The camera is the needed step's result
where it is done (the stereo step uses the intrinsics), else a quick fit of the views so far
(k1k2p1p2k3, no outlier rejection); the pixel noise is that fit's reprojection RMS (or the
result's). Fewer than MIN_VIEWS views, or views that do not yet fix the camera, give an answer
saying what to capture, not an error: the wizard asks after every capture.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlmodel import Session

from calbench.errors import ConflictError, DegenerateDataError
from calbench.geometry.rigid import fit_rigid
from calbench.geometry.se3 import transform_points
from calbench.io.camera_format import camera_from_dict
from calbench.store import sessions as session_repo
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.intrinsics import MIN_VIEWS, calibrate_intrinsics, next_best_view
from calbench.vision.intrinsics.next_view import ViewHint
from calbench.vision.stereo import board_pose
from calbench.workflow import sessions

HINT_DISTORTION = "k1k2p1p2k3"
"""The lens model of the quick fit and of the predicted uncertainty."""

SIDES = ("left", "right")


def board_outline(board: Any) -> NDArray[np.float64]:
    """The printed board's corners (4, 3) m in its frame (its `extent` about the centre), in
    order around it: what must be inside the image for the detector to find it whole."""
    w, h = board.extent
    return np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]]) / 2


def _views(db: Session, session_id: int, name: str, sides: tuple[str, ...], n_points: int
           ) -> tuple[list[list[NDArray[np.float64]]], tuple[int, int] | None, int]:  # fmt: skip
    """Per side, the pixels (N, 2) of the kept captures in which every side in `sides` saw
    the whole board; the image size; and the number of kept captures."""
    per_side: list[list[NDArray[np.float64]]] = [[] for _ in sides]
    size = None
    caps = session_repo.list_captures(db, session_id=session_id, step_name=name,
                                      include_dropped=False)
    for c in caps:
        found = c.meta.get("detections", {})
        if all(found.get(s, {}).get("found") and found[s].get("n") == n_points for s in sides):
            for k, s in enumerate(sides):
                per_side[k].append(np.asarray(found[s]["points"], dtype=np.float64))
            size = tuple(c.meta["image_size"])
    return per_side, size, len(caps)


def _known_camera(db: Session, session_id: int, needs: tuple[str, ...],
                  side: str) -> tuple[CameraModel, float] | None:
    """The side's camera and reprojection RMS (px) from a needed step's done result."""
    for need in needs:
        _, _, step = sessions.get_step(db, session_id, need)
        doc = sessions.result_document(db, step) if step.state == "done" else None
        if doc is not None and side in doc:
            return camera_from_dict(doc[side]), float(doc[side].get("rms_px", 1.0))
    return None


def step_hint(db: Session, session_id: int, name: str, side: str) -> dict[str, Any]:
    """The hint for `side`'s camera of board step `name`: {"step", "side", "views", "needed"
    (what to capture first, or None), "hint" (None, or the pose T_c_g, centre_px, distance_m,
    tilt_deg, tilt_axis, current_px, predicted_px, pixel_std_px, outline_px (4, 2): the
    printed board's corners in the image, image_size, text: the technician's words),
    "fit_ms": the time of the camera fit and the search}. ConflictError for a step without
    board views."""
    cal, spec, _ = sessions.get_step(db, session_id, name)
    if spec.capture != "views":
        raise ConflictError(f"step {name} takes no board views: there is no next view to hint")
    board = sessions.step_target(db, cal, spec)
    obj = board.object_points()
    other = SIDES[1 - SIDES.index(side)]
    # the stereo step's views count only where both cameras saw the whole board
    sides = (side, other) if spec.solver == "stereo" else (side,)
    pixels, size, n_caps = _views(db, session_id, name, sides, board.n_points)
    out: dict[str, Any] = {"step": name, "side": side, "views": len(pixels[0]), "needed": None,
                           "hint": None, "fit_ms": None}
    who = "both cameras see" if len(sides) == 2 else f"the {side} camera sees"
    if len(pixels[0]) < MIN_VIEWS:
        out["needed"] = (f"capture at least {MIN_VIEWS} views in which {who} the whole board "
                         f"({len(pixels[0])} so far), each tilted a different way; then the "
                         "hint says where to put it next")
        return out
    assert size is not None
    t0 = time.perf_counter()
    try:
        hint, camera, noise = _hint(db, session_id, spec.needs, side, other, pixels, obj,
                                    board, size, n_caps)
    except DegenerateDataError as exc:
        out["needed"] = (f"the views so far do not fix the {side} camera yet ({exc}): capture "
                         "another view, tilted differently and in another part of the image")
        return out
    out["fit_ms"] = round(1e3 * (time.perf_counter() - t0), 1)
    out["hint"] = {**hint_view(hint, camera, board_outline(board), side),
                   "pixel_std_px": round(noise, 4)}
    return out


def _hint(db, session_id: int, needs: tuple[str, ...], side: str, other: str,
          pixels: list[list[NDArray[np.float64]]], obj: NDArray[np.float64], board,
          size: tuple[int, int], seed: int) -> tuple[ViewHint, CameraModel, float]:
    known = _known_camera(db, session_id, needs, side)
    if known is None:
        fit = calibrate_intrinsics([obj] * len(pixels[0]), pixels[0], size,
                                   distortion=HINT_DISTORTION, reject_outliers=False)
        camera, noise, T_c_g = fit.camera, fit.rms_px, list(fit.T_c_g)
    else:
        camera, noise = known
        T_c_g = [board_pose(camera, obj, uv) for uv in pixels[0]]
    also = []
    if len(pixels) == 2:
        cam_o = _known_camera(db, session_id, needs, other)
        if cam_o is not None:
            also = [(cam_o[0], _T_o_c(camera, cam_o[0], obj, pixels))]
    # seeded by the captures, not the views found: after a view in which the board was
    # missed, the next hint is another pose
    hint = next_best_view(camera, T_c_g, obj, distortion=HINT_DISTORTION, pixel_std=noise,
                          seed=seed, outline=board_outline(board), also_seen_by=also)
    return hint, camera, noise


def _T_o_c(camera: CameraModel, camera_o: CameraModel, obj: NDArray[np.float64],
           pixels: list[list[NDArray[np.float64]]]) -> NDArray[np.float64]:
    """The other camera's pose T_o_c (4, 4) from the views both saw: the board points of
    every view in either camera's frame (PnP), one rigid fit."""
    p_c, p_o = [], []
    for uv_c, uv_o in zip(pixels[0], pixels[1], strict=True):
        p_c.append(transform_points(board_pose(camera, obj, uv_c), obj))
        p_o.append(transform_points(board_pose(camera_o, obj, uv_o), obj))
    return fit_rigid(np.vstack(p_c), np.vstack(p_o)).T_dst_src


def _place(uv: NDArray[np.float64], size: tuple[int, int]) -> str:
    """Where a pixel lies in the image, in thirds: "upper left", "the centre", ..."""
    v = ("upper", "", "lower")[min(2, int(3 * uv[1] / size[1]))]
    u = ("left", "", "right")[min(2, int(3 * uv[0] / size[0]))]
    if v and u:
        return f"the {v} {u}"
    return f"the {v or u} part" if v or u else "the centre"


def _turn(hint: ViewHint, outline: NDArray[np.float64], camera: CameraModel) -> str:
    """How the board is turned, in words: about which image axis and which edge nearer."""
    deg = float(np.degrees(hint.tilt_rad))
    if deg < 5.0:
        return "facing the camera squarely"
    a = np.abs(hint.tilt_axis)
    axis = ("the vertical axis" if a[1] > np.cos(np.radians(30)) else
            "the horizontal axis" if a[0] > np.cos(np.radians(30)) else "a diagonal axis")
    # the image direction in which the board comes nearer: the depth's fall across its corners
    p = transform_points(hint.T_c_g, outline)
    uv = project_points(camera, p)
    slope = np.linalg.lstsq(np.column_stack([uv - uv.mean(axis=0), np.ones(4)]), p[:, 2],
                            rcond=None)[0][:2]
    d = -slope / np.linalg.norm(slope)
    names = [n for n, ok in (("top", d[1] < -0.38), ("bottom", d[1] > 0.38),
                             ("left", d[0] < -0.38), ("right", d[0] > 0.38)) if ok]
    near = f"its {' '.join(names)} {'corner' if len(names) == 2 else 'edge'} nearer the camera"
    return f"turned about {deg:.0f} deg about {axis}, {near}"


def hint_view(hint: ViewHint, camera: CameraModel, outline: NDArray[np.float64],
              side: str) -> dict[str, Any]:
    """A ViewHint as the API's JSON, with the outline's pixels (outline (4, 3) m in the board
    frame) and the technician's words."""
    size = camera.image_size
    text = (f"put the board's centre in {_place(hint.centre_px, size)} of the {side} image, "
            f"about {hint.distance_m:.1f} m from the camera, {_turn(hint, outline, camera)}: "
            f"predicted projection std {hint.current_px:.2f} -> {hint.predicted_px:.2f} px")
    return {
        "T_c_g": np.round(hint.T_c_g, 6).tolist(),
        "centre_px": np.round(hint.centre_px, 1).tolist(),
        "distance_m": round(hint.distance_m, 3),
        "tilt_deg": round(float(np.degrees(hint.tilt_rad)), 1),
        "tilt_axis": np.round(hint.tilt_axis, 3).tolist(),
        "current_px": round(hint.current_px, 4),
        "predicted_px": round(hint.predicted_px, 4),
        "outline_px": np.round(project_points(camera, outline, hint.T_c_g), 1).tolist(),
        "image_size": list(size),
        "text": text,
    }
