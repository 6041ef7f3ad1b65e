"""A synthetic calibration data set of a simulated module, written to a directory.

DIR/truth.json          the ground truth (`hardware.sim.truth_format`, "calbench/sim-truth@1")
                        and beyond it: preset, seed, for Robonaut "T_eye_camera" (the right
                        camera in the eye frame), "views" (true board pose "T_c_t" of every
                        image, by file name; the wire name keeps the letter the data sets were
                        published with, the code's T_c_g) and "kinematic_true_points" (the true
                        tool points of kinematic.json's samples).
DIR/intrinsics/left|right/img_NNN.png   checkerboard views (9x6 inner corners, 80 mm), tilted
                        15-40 deg and spread over each camera's field.
DIR/stereo/left|right/pair_NNN.png      the same board poses seen by both cameras.
DIR/kinematic.json      calbench/kinematic-dataset@1 with the nominal arm (and nominal neck).

`dataset_views` draws the board poses of every image (no rendering, no files), `write_dataset`
renders and writes them with the kinematic samples and the truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from calbench.geometry.se3 import compose, invert
from calbench.hardware.sim.module import SimModule
from calbench.hardware.sim.truth_format import truth_to_dict
from calbench.hardware.sim.views import board_views
from calbench.io.images import write_image
from calbench.io.kinematic_format import dataset_to_dict, write_json
from calbench.vision.camera import CameraModel
from calbench.vision.targets import Checkerboard


@dataclass(frozen=True)
class DatasetView:
    """One image of the data set: its path relative to DIR, the true camera that sees the
    board, and the board's pose T_c_g (4, 4) in that camera, metres."""

    name: str
    camera: CameraModel
    T_c_g: NDArray[np.float64]


def distance_range(module: SimModule, board: Checkerboard) -> tuple[float, float]:
    """Board distances (m) at which the board spans about 90 % to 55 % of the image width."""
    camera = module.spec.rig.right
    fill = board.extent[0] * camera.fx / camera.image_size[0]
    return (1.1 * fill, 1.8 * fill)


def dataset_views(
    module: SimModule, board: Checkerboard, *, views: int, stereo_views: int,
    rng: np.random.Generator,
) -> list[DatasetView]:
    """The board poses of the data set's images: `views` per camera for the intrinsics, then
    `stereo_views` pairs seen by both cameras (left image first)."""
    rig = module.spec.rig
    near_far = distance_range(module, board)
    T_l_r = invert(rig.T_r_l)
    out: list[DatasetView] = []
    for side, camera in (("left", rig.left), ("right", rig.right)):
        for k, T in enumerate(board_views(camera, board, views, rng, distance=near_far)):
            out.append(DatasetView(f"intrinsics/{side}/img_{k:03d}.png", camera, T))
    pairs = board_views(rig.right, board, stereo_views, rng, distance=near_far,
                        also_seen_by=[(rig.left, T_l_r)])
    for k, T_r_g in enumerate(pairs):
        out.append(DatasetView(f"stereo/left/pair_{k:03d}.png", rig.left, compose(T_l_r, T_r_g)))
        out.append(DatasetView(f"stereo/right/pair_{k:03d}.png", rig.right, T_r_g))
    return out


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
    """Write the data set of `module` into `out` (module docstring); returns truth.json's dict.

    views: intrinsics images per camera; stereo_views: pairs; samples: kinematic samples
    asked for; progress: a tqdm bar while rendering.
    """
    board = Checkerboard()
    rng = np.random.default_rng([seed, 11])
    jobs = dataset_views(module, board, views=views, stereo_views=stereo_views, rng=rng)
    poses = {}
    for job in tqdm(jobs, desc="rendering", unit="image", disable=not progress):
        write_image(out / job.name, module.rig.target_image(job.camera, board, job.T_c_g))
        poses[job.name] = {"T_c_t": job.T_c_g.tolist()}
    kin = module.kinematic_samples(samples, rng)
    write_json(out / "kinematic.json", dataset_to_dict(kin.dataset))
    doc = truth_to_dict(module.truth())
    doc.update(preset=module.spec.preset, seed=seed, views=poses,
               kinematic_true_points=kin.true_points.tolist())
    if module.spec.neck is not None:
        doc["T_eye_camera"] = module.spec.neck.T_e_r.tolist()
    write_json(out / "truth.json", doc)
    return doc
