"""Pose-stream files: the ETH CSV layout and the CamOdoCal transform pairs, and bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calbench.errors import InvalidInputError
from calbench.io.pose_streams_format import read_pose_csv, read_transform_pairs
from shared_data import SHARED_DATA

ETH = SHARED_DATA / "ethz-robot-arm-sr300-eye-in-hand"
CAMODOCAL = SHARED_DATA / "camodocal-artag-eye-to-hand"


@pytest.mark.usefixtures("shared_data")
def test_the_eth_streams_read_with_their_counts_and_first_pose() -> None:
    hand = read_pose_csv(ETH / "robot_arm_complete_bag_color_and_ir_base_link_sr300_hinge.csv")
    eye = read_pose_csv(ETH / "robot_arm_complete_bag_color_and_ir_target_ir.csv")
    assert len(hand) == 2817 and len(eye) == 1703  # the README's counts
    assert hand.times is not None and hand.times[0] == 1487321563.68
    np.testing.assert_allclose(hand.poses[0, :3, 3], [0.617706133479, 0.0325781567496,
                                                      0.89193495921])
    q = [0.534764115264, -0.514214591398, -0.496530801764, -0.450630511528]
    np.testing.assert_allclose(hand.poses[0, :3, :3], Rotation.from_quat(q).as_matrix(),
                               atol=1e-12)


@pytest.mark.usefixtures("shared_data")
def test_the_camodocal_pairs_read_as_two_untimed_streams() -> None:
    robot, camera = read_transform_pairs(CAMODOCAL / "TransformPairsInput.yml")
    assert len(robot) == len(camera) == 42 and robot.times is None
    np.testing.assert_allclose(robot.poses[0, 0, :], [0.63848318753984534, 0.76753379672568189,
                                                      0.056842678621069898, 0.61211838349307879])
    np.testing.assert_allclose(camera.poses[:, 3], np.tile([0, 0, 0, 1], (42, 1)))


def test_header_comments_and_white_space_are_accepted(tmp_path: Path) -> None:
    path = tmp_path / "p.txt"
    path.write_text("# recorded by hand\nt x y z qx qy qz qw\n"
                    "0.0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 1\n\n0.2, 1, 2, 3, 0, 0, 1, 0\n")
    s = read_pose_csv(path)
    np.testing.assert_array_equal(s.times, [0.0, 0.1, 0.2])
    np.testing.assert_allclose(s.poses[2, :3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-15)


@pytest.mark.parametrize(("rows", "match"), [
    ("0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 1\n0.2 1 2 3 0 0 1\n", "line 3: 7 values"),
    ("0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 2\n0.2 1 2 3 0 0 0 1\n", "line 2: quaternion of length"),
    ("0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 1\n", "line 3: time"),
    ("0 1 2 3 0 0 0 1\n0.1 1 x 3 0 0 0 1\n0.2 1 2 3 0 0 0 1\n", "line 2: not a number"),
    ("0 1 2 3 0 0 0 1\n0.1 1 nan 3 0 0 0 1\n0.2 1 2 3 0 0 0 1\n", "line 2: NaN"),
])
def test_bad_rows_are_refused_naming_the_line(tmp_path: Path, rows: str, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(rows)
    with pytest.raises(InvalidInputError, match=match):
        read_pose_csv(path)


def test_a_pairs_file_without_frame_count_or_a_matrix_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pairs.yml"
    path.write_text("%YAML:1.0\nframeCount: 1\nT1_0: !!opencv-matrix\n   rows: 4\n   cols: 4\n"
                    "   dt: d\n   data: [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., "
                    "0., 1.]\n")
    with pytest.raises(InvalidInputError, match="T2_0 is missing"):
        read_transform_pairs(path)
    path.write_text("%YAML:1.0\nsomething: 3\n")
    with pytest.raises(InvalidInputError, match="no frameCount"):
        read_transform_pairs(path)
    with pytest.raises(InvalidInputError, match="no such file"):
        read_transform_pairs(tmp_path / "absent.yml")
