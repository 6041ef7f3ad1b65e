"""The viser scene: the handles each draw function creates, their poses and colours, removal by
prefix, and the initial camera that keeps everything in view."""

from __future__ import annotations

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.geometry.se3 import compose, from_rotvec_t
from calbench.vision.camera import CameraModel
from calbench.viz.colors import viridis
from calbench.viz.scene import (
    ModuleScene,
    draw_error_arrows,
    draw_harvester,
    draw_module,
    draw_target,
    draw_view_poses,
    harvester_points,
    pose_of,
)
from calbench.viz.view import fit_camera

K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
CAMERAS = {"right": CameraModel(K, image_size=(640, 480)), "left": (K, (640, 480))}
T_W_B = from_rotvec_t([0.0, 0.0, 0.3], [0.2, -0.1, -0.9])
T_W_R = from_rotvec_t([np.pi, 0.0, 0.0], [0.07, 0.05, -0.65])  # looking up at the board
T_R_L = from_rotvec_t([0.0, 0.02, 0.0], [-0.12, 0.0, 0.0])


def _module(scene, module_id="m1", **kw):
    return draw_module(
        scene, module_id, T_w_b=T_W_B, T_w_r=T_W_R, T_r_l=T_R_L, cameras=CAMERAS, **kw
    )


def test_module_frames_sit_at_their_poses(scene):
    h = _module(scene)
    assert scene.get_handle_by_name("/modules/m1/base") is h.base
    np.testing.assert_allclose(h.base.position, T_W_B[:3, 3])
    np.testing.assert_allclose(h.world.position, 0.0)
    np.testing.assert_allclose(h.cameras["right"].position, T_W_R[:3, 3])
    np.testing.assert_allclose(h.cameras["left"].position, compose(T_W_R, T_R_L)[:3, 3])
    # wxyz encodes the rotation: rotate the x axis with it and compare with T_w_r's column.
    w, x, y, z = h.cameras["right"].wxyz
    x_axis = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    np.testing.assert_allclose(x_axis, T_W_R[:3, 0], atol=1e-12)


def test_frustum_field_of_view_and_image(scene):
    bgr = np.zeros((480, 640, 3), np.uint8)
    bgr[..., 0] = 255  # pure blue in BGR
    h = _module(scene, image_right=bgr)
    fr = h.frustums["right"]
    assert scene.get_handle_by_name("/modules/m1/cameras/right/frustum") is fr
    assert fr.fov == pytest.approx(2 * np.arctan(240 / 800))
    assert fr.aspect == pytest.approx(640 / 480)
    assert fr.image.shape == (360, 480, 3)  # downscaled to 480 px wide, aspect kept
    np.testing.assert_array_equal(fr.image[0, 0], [0, 0, 255])  # RGB for the browser
    assert h.frustums["left"].image is None
    grey = np.full((48, 64), 200, np.uint8)
    h.set_image("left", grey)
    np.testing.assert_array_equal(h.frustums["left"].image[5, 5], [200, 200, 200])


def test_module_bad_input_names_the_shape(scene):
    with pytest.raises(InvalidInputError, match="4x4"):
        draw_module(scene, "m1", T_w_b=np.eye(3), T_w_r=T_W_R, T_r_l=T_R_L, cameras=CAMERAS)
    with pytest.raises(InvalidInputError, match="'left'"):
        draw_module(scene, "m1", T_w_b=T_W_B, T_w_r=T_W_R, T_r_l=T_R_L,
                    cameras={"right": CAMERAS["right"]})
    with pytest.raises(InvalidInputError, match="BGR"):
        _module(scene, image_left=np.zeros((4, 4, 3), np.float32))


def test_remove_by_prefix_takes_the_whole_module_only(scene):
    h1 = _module(scene, "m1")
    _module(scene, "m2")
    draw_target(scene, "/modules/m1/targets/plate", np.zeros((3, 3)))
    h1.remove()
    for name in ("/modules/m1/base", "/modules/m1/cameras/left/frustum",
                 "/modules/m1/targets/plate"):
        assert scene.get_handle_by_name(name) is None
    assert scene.get_handle_by_name("/modules/m2/cameras/left/frustum") is not None


def test_target_points_are_kept_to_float32(scene):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(13 * 17, 3)) + [0.0, 0.0, 0.8]
    h = draw_target(scene, "/modules/m1/targets/dots", pts, color=(10, 20, 30))
    assert h.points.dtype == np.float32
    np.testing.assert_allclose(h.points, pts, atol=1e-6)  # float16 would be off by ~1 mm
    np.testing.assert_array_equal(h.colors, [10, 20, 30])
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        draw_target(scene, "/modules/m1/targets/bad", pts[:, :2])


def test_board_grid_joins_neighbouring_corners(scene):
    u, v = np.meshgrid(np.arange(9) * 0.08, np.arange(6) * 0.08)  # 9 x 6 corners, row by row
    pts = np.column_stack([u.ravel(), v.ravel(), np.zeros(54)])
    draw_target(scene, "/modules/m1/targets/board", pts, grid_shape=(9, 6))
    seg = scene.get_handle_by_name("/modules/m1/targets/board/grid").points
    assert seg.shape == (6 * 8 + 9 * 5, 2, 3)
    lengths = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    np.testing.assert_allclose(lengths, 0.08, atol=1e-6)  # neighbours only, never a diagonal
    with pytest.raises(InvalidInputError, match="cols \\* rows = 54"):
        draw_target(scene, "/modules/m1/targets/b2", pts, grid_shape=(6, 6))


def test_error_arrows_run_from_measured_towards_predicted(scene):
    measured = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]])
    predicted = measured + [[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.0, 0.004, 0.0]]
    h = draw_error_arrows(scene, "/modules/m1/errors/plate", measured, predicted,
                          exaggeration=10.0)
    seg = h.segments.points
    assert seg.shape == (3, 2, 3)
    np.testing.assert_allclose(seg[:, 0], measured, atol=1e-7)
    np.testing.assert_allclose(seg[:, 1], measured + 10.0 * (predicted - measured), atol=1e-7)
    np.testing.assert_allclose(h.errors_mm, [0.0, 1.0, 4.0], atol=1e-9)
    # Colour by size: no error purple, the largest yellow, per segment end.
    np.testing.assert_array_equal(h.segments.colors[0, 0], [68, 1, 84])
    np.testing.assert_array_equal(h.segments.colors[2, 1], [253, 231, 37])
    np.testing.assert_array_equal(h.segments.colors[1, 0], viridis([1.0], 0.0, 4.0)[0])
    assert h.legend[0][0] == 0.0 and h.legend[-1][0] == pytest.approx(4.0)
    assert h.label is not None and h.label.text == "max 4.0 mm (drawn x10)"
    h.remove()
    assert scene.get_handle_by_name("/modules/m1/errors/plate/segments") is None
    with pytest.raises(InvalidInputError, match="shape of measured_w"):
        draw_error_arrows(scene, "/e", measured, predicted[:2])


def test_harvester_draws_four_modules_and_the_camera_sees_them_all(server, scene):
    modules = []
    for i in range(4):
        T_h = from_rotvec_t([0.0, 0.0, 0.0], [1.2 * i, 0.0, 0.0])  # modules side by side
        modules.append(ModuleScene(
            f"m{i + 1}", compose(T_h, T_W_B), compose(T_h, T_W_R), T_R_L, CAMERAS,
            link_points_w=compose(T_h, T_W_B)[:3, 3] + np.array([[0, 0, 0], [0, 0, 0.5]]),
            targets_w={"plate": np.array([[1.2 * i, 0.0, 0.0]])},
        ))
    handles = draw_harvester(scene, modules)
    assert sorted(handles) == ["m1", "m2", "m3", "m4"]
    np.testing.assert_allclose(handles["m4"].base.position, [3.6 + 0.2, -0.1, -0.9])
    assert scene.get_handle_by_name("/modules/m3/arm/links") is not None
    assert scene.get_handle_by_name("/modules/m2/targets/plate") is not None

    pts = harvester_points(modules)
    pose = fit_camera(server, pts)
    np.testing.assert_allclose(server.initial_camera.position, pose.position)
    np.testing.assert_allclose(server.initial_camera.look_at, pose.look_at)
    view = pose.look_at - pose.position
    view /= np.linalg.norm(view)
    rays = pts - pose.position
    angles = np.arccos(rays @ view / np.linalg.norm(rays, axis=1))
    half_fov = 0.5 * server.initial_camera.fov
    assert angles.max() < half_fov  # everything inside the view ...
    assert angles.max() > 0.4 * half_fov  # ... and not a speck in the middle of it

    with pytest.raises(InvalidInputError, match="unique"):
        draw_harvester(scene, [modules[0], modules[0]])


def test_pose_of_is_viser_wxyz():
    wxyz, pos = pose_of(from_rotvec_t([0.0, 0.0, np.pi / 2], [1.0, 2.0, 3.0]))
    np.testing.assert_allclose(wxyz, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-12)
    np.testing.assert_allclose(pos, [1.0, 2.0, 3.0])


def test_view_poses_are_one_batched_node(scene):
    T = np.stack([from_rotvec_t([0.0, 0.1 * i, 0.0], [0.0, 0.0, 0.7 + 0.01 * i]) for i in range(5)])
    h = draw_view_poses(scene, "/modules/m1/targets/views", T)
    np.testing.assert_allclose(h.batched_positions, T[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(h.batched_wxyzs[3], pose_of(T[3])[0], atol=1e-6)
    with pytest.raises(InvalidInputError, match="4x4"):
        draw_view_poses(scene, "/modules/m1/targets/bad", np.zeros((5, 3, 4)))


class _FakeCamera:
    """Behaves as viser's CameraHandle does: setting position drags look_at along."""

    fov = np.deg2rad(60.0)

    def __init__(self):
        self.position = np.zeros(3)
        self._look_at = np.array([0.0, 0.0, -1.0])
        self.up_direction = np.array([0.0, 1.0, 0.0])

    def __setattr__(self, key, value):
        if key == "position" and "position" in self.__dict__:
            self._look_at = self._look_at + (np.asarray(value) - self.__dict__["position"])
        object.__setattr__(self, key, np.asarray(value, dtype=float))

    @property
    def look_at(self):
        return self._look_at

    @look_at.setter
    def look_at(self, value):
        object.__setattr__(self, "_look_at", np.asarray(value, dtype=float))


class _FakeClient:
    def __init__(self):
        self.camera = _FakeCamera()

    def atomic(self):
        import contextlib

        return contextlib.nullcontext()


def test_fit_camera_on_a_client_ends_looking_at_the_centre():
    client = _FakeClient()
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.2]])
    pose = fit_camera(client, pts)
    np.testing.assert_allclose(client.camera.position, pose.position)
    np.testing.assert_allclose(client.camera.look_at, [0.5, 0.25, 0.1])
    np.testing.assert_allclose(client.camera.up_direction, [0.0, 0.0, 1.0])
    # The client's narrower field of view puts the camera farther away than 75 degrees would.
    assert np.linalg.norm(pose.position - pose.look_at) == pytest.approx(
        1.15 * np.linalg.norm([0.5, 0.25, 0.1]) / np.sin(np.deg2rad(30.0)))
    with pytest.raises(InvalidInputError, match="ViserServer or ClientHandle"):
        fit_camera(object(), pts)
