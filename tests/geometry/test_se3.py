"""SE(3) helpers: round trips, composition order, and the projection onto SO(3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import (
    check_transform,
    compose,
    from_quat_t,
    from_rotvec_t,
    invert,
    nearest_rotation,
    rotation_angle,
    to_quat_t,
    to_rotvec_t,
    transform_points,
)
from calbench.geometry.so3 import skew


def _random_transforms(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return from_rotvec_t(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))


def test_rotvec_and_quaternion_round_trips() -> None:
    T = _random_transforms(20)
    np.testing.assert_allclose(from_rotvec_t(*to_rotvec_t(T)), T, atol=1e-12)
    np.testing.assert_allclose(from_quat_t(*to_quat_t(T)), T, atol=1e-12)


def test_invert_and_compose_read_destination_first() -> None:
    T_a_b, T_b_c = _random_transforms(2, seed=1)
    p_c = np.random.default_rng(2).normal(size=(5, 3))
    p_a = transform_points(compose(T_a_b, T_b_c), p_c)
    np.testing.assert_allclose(p_a, transform_points(T_a_b, transform_points(T_b_c, p_c)))
    np.testing.assert_allclose(invert(T_a_b) @ T_a_b, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(invert(_random_transforms(4)), np.linalg.inv(_random_transforms(4)),
                               atol=1e-12)  # fmt: skip


def test_rotation_angle_and_skew() -> None:
    R = Rotation.from_rotvec([0.0, 0.0, 2.5]).as_matrix()
    assert rotation_angle(R) == pytest.approx(2.5)
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-0.5, 0.3, 2.0])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


def test_nearest_rotation_recovers_a_rotation_from_a_perturbed_matrix() -> None:
    rng = np.random.default_rng(3)
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    noisy = R + 1e-3 * rng.normal(size=(3, 3))
    Q = nearest_rotation(noisy)
    np.testing.assert_allclose(Q @ Q.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(Q) == pytest.approx(1.0)
    assert rotation_angle(Q @ R.T) < 3e-3
    # a reflection is turned into the closest proper rotation, not returned
    assert np.linalg.det(nearest_rotation(-R)) == pytest.approx(1.0)


def test_check_transform_names_the_problem() -> None:
    with pytest.raises(InvalidInputError, match="T_w_r must be a 4x4 transform"):
        check_transform(np.eye(3), "T_w_r")
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        check_transform(bad)


def test_check_transform_accepts_rounded_rigid_transforms() -> None:
    T = _random_transforms(5, seed=3)
    rounded = np.round(T, 5)  # a document written with five decimals, as formats.md shows
    np.testing.assert_array_equal(check_transform(rounded), rounded)
    np.testing.assert_array_equal(check_transform(rounded[2], "T_r_l"), rounded[2])


def test_check_transform_refuses_what_is_not_a_rotation() -> None:
    scaled = np.eye(4)
    scaled[:3, :3] *= 1.001
    with pytest.raises(InvalidInputError, match=r"T_r_l is not a rigid transform: its rotation "
                       r"is not orthonormal \(\|R\^T R - I\| = 0\.002"):
        check_transform(scaled, "T_r_l")
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(InvalidInputError, match=r"reflection \(determinant -1\)"):
        check_transform(mirror)
    projective = np.eye(4)
    projective[3, 2] = 0.5
    with pytest.raises(InvalidInputError, match="its last row is 0 0 0.5 1, not 0 0 0 1"):
        check_transform(projective)


def test_check_transform_names_the_first_bad_pose_of_a_batch() -> None:
    T = _random_transforms(4, seed=4)
    T[2, :3, 0] *= -1.0
    with pytest.raises(InvalidInputError, match=r"T_c_g\[2\] is not a rigid transform"):
        check_transform(T, "T_c_g")

