"""`calbench sim dataset`: a synthetic calibration data set written from the simulator.

DIR/truth.json          the ground truth (format "calbench/sim-truth@1"): the published
                        calibration document's keys (module_id, stereo = calbench/stereo@1 with
                        F and E, T_w_r, robot = calbench/robot@1 mapping the encoder readings of
                        kinematic.json to the tool point, T_b_w), "encoder_offsets" (rad, true
                        angle - reading, per joint), and beyond FORMATS.md: preset, seed, for
                        Robonaut "camera_chain" (robot@1, readings to the eye frame),
                        "camera_encoder_offsets" and "T_eye_camera" (the right camera in the eye
                        frame), "views" (true board pose T_c_t of every image, by file name) and
                        "kinematic_true_points" (the true tool points of kinematic.json's samples).
DIR/intrinsics/left|right/img_NNN.png   checkerboard views (9x6 inner corners, 80 mm), tilted
                        15-40 deg and spread over each camera's field.
DIR/stereo/left|right/pair_NNN.png      the same board poses seen by both cameras.
DIR/kinematic.json      calbench/kinematic-dataset@1 with the nominal arm (and nominal neck).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import cv2
import numpy as np
import typer
from tqdm import tqdm

from calbench.cli import sim_app
from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, invert
from calbench.hardware.sim import PRESETS, SimModule, SimTruth, build_modules
from calbench.hardware.sim.views import board_views
from calbench.io._document import write_bytes_atomic
from calbench.io.kinematic_format import dataset_to_dict, write_json
from calbench.io.robot_format import robot_to_dict
from calbench.io.stereo_format import stereo_to_dict
from calbench.vision.stereo import StereoRig
from calbench.vision.targets import Checkerboard

TRUTH_FORMAT = "calbench/sim-truth@1"


def truth_to_dict(truth: SimTruth) -> dict[str, Any]:
    """The simulator's ground truth in the shape of the published calibration document
    (FORMATS.md) plus "encoder_offsets" (and the camera chain of a module with a neck)."""
    rig = truth.stereo
    doc: dict[str, Any] = {
        "format": TRUTH_FORMAT,
        "module_id": truth.module_id,
        # every stereo@1 key; rms_px and epipolar_rms_px are null: the truth was not fitted
        "stereo": stereo_to_dict(StereoRig(rig.left, rig.right, rig.T_r_l)),
        "T_w_r": truth.T_w_r.tolist(),
        "robot": robot_to_dict(truth.robot),
        "T_b_w": truth.T_b_w.tolist(),
        "encoder_offsets": truth.encoder_offsets.tolist(),
    }
    if truth.camera_chain is not None and truth.camera_encoder_offsets is not None:
        doc["camera_chain"] = robot_to_dict(truth.camera_chain)
        doc["camera_encoder_offsets"] = truth.camera_encoder_offsets.tolist()
    return doc


def _distance_range(module: SimModule, board: Checkerboard) -> tuple[float, float]:
    """Board distances at which the board spans about 90 % to 55 % of the image width."""
    camera = module.spec.rig.right
    fill = board.extent[0] * camera.fx / camera.image_size[0]
    return (1.1 * fill, 1.8 * fill)


def _write(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, data = cv2.imencode(path.suffix, image)
    if not ok:
        raise InvalidInputError(f"could not encode image {path}")
    write_bytes_atomic(path, data.tobytes())


def write_dataset(
    module: SimModule,
    out: Path,
    *,
    views: int,
    stereo_views: int,
    samples: int,
    seed: int,
    progress: bool = True,
) -> dict[str, Any]:
    """Write the data set of `module` into `out` (module docstring); returns truth.json's dict."""
    board = Checkerboard()
    rng = np.random.default_rng([seed, 11])
    rig = module.spec.rig
    near_far = _distance_range(module, board)
    T_l_r = invert(rig.T_r_l)
    jobs: list[tuple[str, Any, np.ndarray]] = []
    for side, camera in (("left", rig.left), ("right", rig.right)):
        for k, T in enumerate(board_views(camera, board, views, rng, distance=near_far)):
            jobs.append((f"intrinsics/{side}/img_{k:03d}.png", camera, T))
    pairs = board_views(rig.right, board, stereo_views, rng, distance=near_far,
                        also_seen_by=[(rig.left, T_l_r)])
    for k, T_r_t in enumerate(pairs):
        jobs.append((f"stereo/left/pair_{k:03d}.png", rig.left, compose(T_l_r, T_r_t)))
        jobs.append((f"stereo/right/pair_{k:03d}.png", rig.right, T_r_t))
    poses = {}
    for name, camera, T in tqdm(jobs, desc="rendering", unit="image", disable=not progress):
        _write(out / name, module.rig.target_image(camera, board, T))
        poses[name] = {"T_c_t": T.tolist()}
    kin = module.kinematic_samples(samples, rng)
    write_json(out / "kinematic.json", dataset_to_dict(kin.dataset))
    truth = module.truth()
    doc = truth_to_dict(truth)
    doc.update(preset=module.spec.preset, seed=seed, views=poses,
               kinematic_true_points=kin.true_points.tolist())
    if module.spec.neck is not None:
        doc["T_eye_camera"] = module.spec.neck.T_e_r.tolist()
    write_json(out / "truth.json", doc)
    return doc


@sim_app.command("dataset")
def sim_dataset_command(
    out: Annotated[Path, typer.Option("--out", help="Directory to write the data set into.")],
    preset: Annotated[str, typer.Option("--preset", help="kiwifruit, robonaut or rvm1.")] = (
        "kiwifruit"
    ),
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulated truth and noise.")] = 0,
    views: Annotated[int, typer.Option("--views", help="Intrinsics views per camera.")] = 20,
    stereo_views: Annotated[int, typer.Option("--stereo-views", help="Stereo pairs.")] = 12,
    samples: Annotated[int, typer.Option("--samples", help="Kinematic samples.")] = 60,
    camera_scale: Annotated[
        float | None,
        typer.Option("--camera-scale", help="Image size relative to the preset's real cameras "
                     "(kiwifruit default 1/3 of 1920x1200; 1 = full size)."),
    ] = None,
) -> None:
    """Write a synthetic calibration data set (truth, images, kinematic samples) into OUT."""
    if preset not in PRESETS or preset == "harvester":
        raise InvalidInputError(f"unknown preset '{preset}'; choose kiwifruit, robonaut or rvm1")
    if views < 3 or stereo_views < 1 or samples < 1:
        raise InvalidInputError("--views must be >= 3, --stereo-views and --samples >= 1")
    module = build_modules(preset, seed, speed_factor=1e6, camera_scale=camera_scale)["m1"]
    doc = write_dataset(module, out, views=views, stereo_views=stereo_views, samples=samples,
                        seed=seed)
    n_kin = len(doc["kinematic_true_points"])
    w, h = module.spec.rig.right.image_size
    typer.echo(
        f"wrote {preset} data set (seed {seed}) to {out}: {2 * views} intrinsics images, "
        f"{stereo_views} stereo pairs ({w}x{h}), {n_kin} kinematic samples, truth.json"
    )
