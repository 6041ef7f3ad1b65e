"""The workflow's next-view hint (workflow/view_hint.py): its words say where the board goes
and how it is turned, and the views it chooses give a smaller uncertainty than random views,
predicted and measured by calibrating.

The measured test: the 640x400 camera of the simulated kiwifruit module (the simulator's
strong barrel lens), the 9x6, 80 mm board, corners with 0.1 px noise (seeded). A hinted set
starts from 3 random views (`candidate_poses`, the printed board inside the image) and adds
7 hints, each from a quick fit of the noisy views so far, as the route does; the random set
is 10 such random views. Each set is then calibrated over DRAWS fresh noise draws: measured,
the RMS over draws of the focal/principal-point error against the truth; predicted, the
Cramér-Rao RMS projection std over the image. Over SEEDS seeds, the median hinted figure is
below the median random one, both kinds. A scratch run over 10 seeds (one noise draw each)
gave medians 0.165 against 0.193 px (measured K error) and 0.30 against 0.50 px (predicted
projection std); bench/bench_hint_calibrated.py measures it on rendered images.
"""

from __future__ import annotations

import numpy as np

from calbench.geometry.se3 import from_rotvec_t
from calbench.vision.camera import CameraModel, project_points
from calbench.vision.intrinsics import (
    ViewHint,
    calibrate_intrinsics,
    candidate_poses,
    cramer_rao_covariance,
    next_best_view,
    projection_std,
)
from calbench.vision.targets import Checkerboard
from calbench.workflow.view_hint import HINT_DISTORTION, _T_o_c, board_outline, hint_view

BOARD = Checkerboard()
CAMERA = CameraModel(np.array([[343.7, 0, 317.7], [0, 342.8, 191.9], [0, 0, 1]]),
                     [-0.196, 0.0999, -0.0005, -0.0001, -0.0203], (640, 400))  # fmt: skip
DISTANCE = 0.6
NOISE = 0.1
SEEDS = 3
DRAWS = 20


def _detect(T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return project_points(CAMERA, BOARD.object_points(), T) + rng.normal(0, NOISE, (54, 2))


def _fit(uv: list[np.ndarray]):
    return calibrate_intrinsics([BOARD.object_points()] * len(uv), uv, CAMERA.image_size,
                                distortion=HINT_DISTORTION, reject_outliers=False)  # fmt: skip


def _measured(Ts: list[np.ndarray], rng: np.random.Generator) -> float:
    errs = []
    for _ in range(DRAWS):
        K = _fit([_detect(T, rng) for T in Ts]).camera.K
        errs += [K[0, 0] - CAMERA.K[0, 0], K[1, 1] - CAMERA.K[1, 1], K[0, 2] - CAMERA.K[0, 2],
                 K[1, 2] - CAMERA.K[1, 2]]  # fmt: skip
    return float(np.sqrt(np.mean(np.square(errs))))


def _predicted(Ts: list[np.ndarray]) -> float:
    C = NOISE**2 * cramer_rao_covariance(CAMERA, Ts, [BOARD.object_points()] * len(Ts))
    return float(np.sqrt(np.mean(projection_std(CAMERA, C, DISTANCE) ** 2)))


def test_ten_hinted_views_are_more_certain_than_ten_random_ones_measured_and_predicted() -> None:
    obj, outline = BOARD.object_points(), board_outline(BOARD)
    figures = []
    for s in range(SEEDS):
        rng = np.random.default_rng(s)
        random = candidate_poses(CAMERA, obj, DISTANCE, 10, np.random.default_rng(100 + s),
                                 outline=outline)  # fmt: skip
        hinted = candidate_poses(CAMERA, obj, DISTANCE, 3, np.random.default_rng(200 + s),
                                 outline=outline)  # fmt: skip
        uv = [_detect(T, rng) for T in hinted]
        while len(hinted) < 10:
            fit = _fit(uv)
            hint = next_best_view(fit.camera, list(fit.T_c_g), obj, distortion=HINT_DISTORTION,
                                  pixel_std=fit.rms_px, seed=len(hinted), outline=outline)
            hinted.append(hint.T_c_g)
            uv.append(_detect(hint.T_c_g, rng))
        figures.append([_measured(hinted, rng), _measured(random, rng), _predicted(hinted),
                        _predicted(random)])  # fmt: skip
    m_hinted, m_random, p_hinted, p_random = np.median(figures, axis=0)
    assert m_hinted < m_random, figures
    assert p_hinted < p_random, figures


def test_the_words_say_where_the_board_goes_and_how_it_is_turned() -> None:
    # centre in the upper left third, its left edge turned 30 deg towards the camera
    T = from_rotvec_t([0.0, -np.radians(30.0), 0.0], [-0.35, -0.2, 1.1])
    centre = project_points(CAMERA, np.zeros((1, 3)), T)[0]
    hint = ViewHint(T_c_g=T, centre_px=centre, distance_m=1.1, tilt_rad=np.radians(30.0),
                    tilt_axis=np.array([0.0, 1.0]), current_px=0.42, predicted_px=0.31)
    got = hint_view(hint, CAMERA, board_outline(BOARD), "left")
    assert got["text"] == ("put the board's centre in the upper left of the left image, about "
                           "1.1 m from the camera, turned about 30 deg about the vertical axis, "
                           "its left edge nearer the camera: predicted projection std 0.42 -> "
                           "0.31 px")  # fmt: skip
    np.testing.assert_allclose(got["outline_px"],
                               project_points(CAMERA, board_outline(BOARD), T), atol=0.05)


def test_the_other_camera_is_placed_from_the_views_both_saw() -> None:
    right = CameraModel(CAMERA.K * [[1.01], [1.01], [1]], [-0.18, 0.09, 0.0, 0.0, -0.02],
                        (640, 400))  # fmt: skip
    T_r_l = from_rotvec_t([0.01, -0.03, 0.005], [-0.12, 0.002, 0.001])
    obj = BOARD.object_points()
    Ts = candidate_poses(CAMERA, obj, DISTANCE, 4, np.random.default_rng(5),
                         outline=board_outline(BOARD), also_seen_by=[(right, T_r_l)])  # fmt: skip
    pixels = [[project_points(CAMERA, obj, T) for T in Ts],
              [project_points(right, obj, T_r_l @ T) for T in Ts]]
    np.testing.assert_allclose(_T_o_c(CAMERA, right, obj, pixels), T_r_l, atol=1e-6)
