"""Hand-eye calibration: synthetic truth at the Cramer-Rao floor, and the two real data sets."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.geometry.se3 import from_rotvec_t, invert, rotation_angle
from calbench.io.handeye_format import handeye_to_dict
from calbench.solve.handeye import (
    calibrate_hand_eye,
    calibrate_robot_world_hand_eye,
    hand_eye_floor,
)
from calbench.solve.handeye_closed_form import closed_form_axxb, park_martin
from shared_data import SHARED_DATA

DATA = SHARED_DATA
CAMODOCAL = DATA / "camodocal-artag-eye-to-hand"


def read_camodocal_pairs() -> tuple[np.ndarray, np.ndarray]:
    """(T_base_ee (42, 4, 4), T_camera_tag (42, 4, 4)) of TransformPairsInput.yml."""
    fs = cv2.FileStorage(str(CAMODOCAL / "TransformPairsInput.yml"), cv2.FILE_STORAGE_READ)
    n = int(fs.getNode("frameCount").real())
    T1 = np.array([fs.getNode(f"T1_{i}").mat() for i in range(n)])
    T2 = np.array([fs.getNode(f"T2_{i}").mat() for i in range(n)])
    fs.release()
    return T1, T2


def read_camodocal_reference() -> np.ndarray:
    """The published T_ee_tag (4, 4)."""
    path = CAMODOCAL / "camodocal_reference_CalibratedTransform.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    T = fs.getNode("ArmTipToMarkerTagTransform").mat()
    fs.release()
    return T


def perturb_poses(
    T: np.ndarray, sigma_rot: float, sigma_trans: float, rng: np.random.Generator
) -> np.ndarray:
    """Right-multiplied rotation noise (rad) and additive translation noise (m) on (N, 4, 4)."""
    out = T.copy()
    noise = Rotation.from_rotvec(rng.normal(0.0, sigma_rot, (len(T), 3))).as_matrix()
    out[:, :3, :3] = T[:, :3, :3] @ noise
    out[:, :3, 3] += rng.normal(0.0, sigma_trans, (len(T), 3))
    return out


SR, ST = np.radians(0.5), 1e-3
X_TRUE = from_rotvec_t([0.3, -0.5, 1.2], [0.05, -0.03, 0.10])
Z_TRUE = from_rotvec_t([0.1, 0.2, -0.3], [0.6, 0.1, 0.2])


def _poses(n: int, rng: np.random.Generator, setup: str = "eye_in_hand"):
    """True hand poses (n, 4, 4) and target-in-camera poses consistent with X_TRUE, Z_TRUE."""
    H = from_rotvec_t(rng.normal(0, 0.6, (n, 3)), rng.uniform(-0.3, 0.3, (n, 3)) + [0.3, 0, 0.5])
    A = H if setup == "eye_in_hand" else invert(H)
    return H, invert(X_TRUE) @ invert(A) @ Z_TRUE


def _errors(X):
    return rotation_angle(X[:3, :3] @ X_TRUE[:3, :3].T), np.linalg.norm(X[:3, 3] - X_TRUE[:3, 3])


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_refinement_reaches_the_floor_and_beats_the_closed_form(setup):
    rng = np.random.default_rng(0)
    H, B = _poses(20, rng, setup)
    floor = hand_eye_floor(H, B, X_TRUE, Z_TRUE, (SR, ST, SR, ST), setup=setup)
    f_rot, f_t = np.sqrt(np.trace(floor[:3, :3])), np.sqrt(np.trace(floor[3:6, 3:6]))
    ref, park = [], []
    for _ in range(40):
        res = calibrate_hand_eye(
            perturb_poses(H, SR, ST, rng), perturb_poses(B, SR, ST, rng), setup=setup,
            sigma_rot=SR, sigma_trans=ST,
        )
        ref.append(_errors(res.X))
        park.append(_errors(res.X_closed_form))
    ref_rms = np.sqrt(np.mean(np.square(ref), axis=0))
    park_rms = np.sqrt(np.mean(np.square(park), axis=0))
    # 40 draws: the RMS of a chi(3)-like error is within ~20 % of its expectation
    assert ref_rms[0] < 1.3 * f_rot and ref_rms[1] < 1.3 * f_t
    assert ref_rms[0] < park_rms[0] and ref_rms[1] < park_rms[1]
    # the reported std is the floor evaluated at the estimate
    assert res.std_X[0] == pytest.approx(np.sqrt(np.trace(floor[:3, :3]) / 3), rel=0.2)


def test_single_draw_within_a_few_predicted_std_also_with_estimated_noise():
    rng = np.random.default_rng(1)
    H, B = _poses(20, rng)
    res = calibrate_hand_eye(perturb_poses(H, SR, ST, rng), perturb_poses(B, SR, ST, rng))
    e_rot, e_t = _errors(res.X)
    s_rot, s_t = res.std_X
    assert e_rot < 4 * np.sqrt(3) * s_rot and e_t < 4 * np.sqrt(3) * s_t
    assert res.sigma[1] == pytest.approx(ST, rel=0.5)
    assert np.median(res.mahalanobis) == pytest.approx(np.sqrt(6), rel=0.3)


def test_robot_world_closed_form_refines_to_the_same_solution():
    rng = np.random.default_rng(2)
    H, B = _poses(20, rng)
    Hn, Bn = perturb_poses(H, SR, ST, rng), perturb_poses(B, SR, ST, rng)
    a = calibrate_hand_eye(Hn, Bn, sigma_rot=SR, sigma_trans=ST)
    b = calibrate_robot_world_hand_eye(Hn, Bn, sigma_rot=SR, sigma_trans=ST)
    # different seeds, whitening linearised at each: equal to a small fraction of the std
    s_rot, s_t = a.std_X
    assert rotation_angle(a.X[:3, :3] @ b.X[:3, :3].T) < 0.05 * s_rot
    assert np.linalg.norm(a.X[:3, 3] - b.X[:3, 3]) < 0.05 * s_t
    assert b.method == "SHAH"


def test_robust_mode_lists_and_drops_an_outlier_pair():
    rng = np.random.default_rng(3)
    H, B = _poses(20, rng)
    Hn, Bn = perturb_poses(H, SR, ST, rng), perturb_poses(B, SR, ST, rng)
    Bn[7] = from_rotvec_t([0.0, 0.3, 0.0], [0.0, 0.0, 0.2]) @ Bn[7]
    plain = calibrate_hand_eye(Hn, Bn, sigma_rot=SR, sigma_trans=ST)
    robust = calibrate_hand_eye(Hn, Bn, sigma_rot=SR, sigma_trans=ST, robust=True)
    assert robust.outliers == (7,)
    assert robust.weights[7] == 0.0
    assert _errors(robust.X)[1] < 0.5 * _errors(plain.X)[1]


def test_bad_input_is_refused_with_a_clear_message():
    rng = np.random.default_rng(4)
    H, B = _poses(5, rng)
    with pytest.raises(InvalidInputError, match="same N"):
        calibrate_hand_eye(H, B[:4])
    with pytest.raises(InvalidInputError, match="setup"):
        calibrate_hand_eye(H, B, setup="eye_on_head")
    with pytest.raises(InvalidInputError, match="method"):
        calibrate_hand_eye(H, B, method="NOPE")
    H_flat = H.copy()
    H_flat[:, :3, :3] = np.eye(3)
    with pytest.raises(DegenerateDataError, match="rotate"):
        calibrate_hand_eye(H_flat, B)
    with pytest.raises(DegenerateDataError, match="at least 3"):
        calibrate_hand_eye(H[:2], B[:2])
    H_axis = from_rotvec_t(np.outer(np.linspace(0, 1, 5), [0, 0, 1.0]), H[:, :3, 3])
    with pytest.raises(DegenerateDataError, match="one axis"):
        calibrate_hand_eye(H_axis, B)


@pytest.mark.usefixtures("shared_data")
def test_camodocal_eye_to_hand_flags_pair_36_and_matches_the_references():
    T_base_ee, T_cam_tag = read_camodocal_pairs()
    published = read_camodocal_reference()
    ref = json.loads((CAMODOCAL / "reference_opencv_results.json").read_text())
    ref = ref["opencv-python-headless 5.1.0.95"]
    park36 = ref["opencv_hand_eye_without_pair36"]["PARK"]
    res = calibrate_hand_eye(T_base_ee, T_cam_tag, setup="eye_to_hand", robust=True)
    assert res.frames == ("T_base_cam", "T_hand_target")
    assert handeye_to_dict(res)["outliers"] == [36]
    assert res.outliers == (36,)
    T_ee_tag = res.Z
    R_park = Rotation.from_quat(park36["quat_xyzw"]).as_matrix()
    assert np.degrees(rotation_angle(T_ee_tag[:3, :3] @ R_park.T)) < 2.0
    assert np.degrees(rotation_angle(T_ee_tag[:3, :3] @ published[:3, :3].T)) < 10.0
    assert np.linalg.norm(T_ee_tag[:3, 3] - published[:3, 3]) < 0.030
    cam_ref = np.array(park36["camera_in_base_m"])
    assert np.linalg.norm(res.X[:3, 3] - cam_ref) < 0.02


@pytest.mark.parametrize("setup", ["eye_in_hand", "eye_to_hand"])
def test_numpy_park_martin_gives_opencv_park(setup):
    rng = np.random.default_rng(5)
    H, B = _poses(12, rng, setup)
    A = H if setup == "eye_in_hand" else invert(H)
    assert np.abs(park_martin(A, B) - X_TRUE).max() < 1e-9
    assert np.abs(park_martin(A, B) - closed_form_axxb(A, B, "PARK")).max() < 1e-9
    Hn, Bn = perturb_poses(H, SR, ST, rng), perturb_poses(B, SR, ST, rng)
    ours = calibrate_hand_eye(Hn, Bn, setup=setup, sigma_rot=SR, sigma_trans=ST)
    cv = calibrate_hand_eye(Hn, Bn, setup=setup, method="PARK", refine=False)
    assert ours.method == "PARK_NUMPY" and cv.method == "PARK"
    # the same pairs and formulas: equal to rounding, far inside the predicted std
    s_rot, s_t = ours.std_X
    X0, X_cv = ours.X_closed_form, cv.X_closed_form
    assert rotation_angle(X0[:3, :3] @ X_cv[:3, :3].T) < 1e-6 * s_rot
    assert np.linalg.norm(X0[:3, 3] - X_cv[:3, 3]) < 1e-6 * s_t


def test_estimated_noise_is_unbiased_and_the_reported_std_matches_the_spread():
    rng = np.random.default_rng(6)
    H, B = _poses(20, rng)
    floor = hand_eye_floor(H, B, X_TRUE, Z_TRUE, (SR, ST, SR, ST))
    f_rot, f_t = np.sqrt(np.trace(floor[:3, :3])), np.sqrt(np.trace(floor[3:6, 3:6]))
    errors, reported, sigma = [], [], []
    for _ in range(100):
        res = calibrate_hand_eye(perturb_poses(H, SR, ST, rng), perturb_poses(B, SR, ST, rng))
        errors.append(_errors(res.X))
        reported.append(np.sqrt(3) * np.array(res.std_X))
        sigma.append(np.array(res.sigma) / [SR, ST, SR, ST])
    rms = np.sqrt(np.mean(np.square(errors), axis=0))
    # 100 draws: the RMS of a chi(3)-like error is within ~12 % (3 std) of its expectation
    assert rms[0] < 1.2 * f_rot and rms[1] < 1.2 * f_t
    # the reported std is the spread: the moment estimate gave 1.16-1.33 in rotation
    ratio = rms / np.sqrt(np.mean(np.square(reported), axis=0))
    assert np.all((ratio > 0.85) & (ratio < 1.2))
    # each noise std, estimated from 20 pairs, has a relative std of 0.12-0.24, so its mean
    # over 100 draws one of 0.01-0.02; REML leaves the robot rotation about 10 % low (the
    # moment estimate: 0.57-0.67, 1.26-1.55 in translation, and exactly 0 in some draws)
    mean = np.mean(sigma, axis=0)
    assert np.all(np.abs(mean[:3] - 1) < 0.15)
    assert np.min(sigma, axis=0)[0] > 0.1
