"""Dense depth from a calibrated stereo pair, in the right camera's image (the stereo frame).

Seed 001's BallFinder ran on the depth maps of the stereo rig; `depth_map` makes one for
`calbench.vision.locate.sphere.find_sphere_in_depth`. The pair is rectified (`rectify_stereo`), and
cv2.StereoSGBM computes the disparity d = u_l - u_r with the RIGHT rectified image as the
reference: both images are mirrored left-right so the right image plays SGBM's left one, and
the result is mirrored back. This was chosen over reprojecting the left-referenced cloud
(cv2.reprojectImageTo3D) into the right image and z-buffering it, which leaves holes where the
splatted points are sparser than the pixels. Each pixel of the unrectified right image is
then mapped to its rectified position (undistort, rotate by R_r, project by P_r), the
disparity is interpolated there bilinearly (NaN if any of the four neighbours has no match,
so no depth is blended across a gap), and turned into the depth along the rectified axis by
the Q matrix (Z = Q[2,3] / (d Q[3,2] + Q[3,3]), the two rectified frames differ by a shift
along x only), and finally into the depth z along the right camera's own optical axis:
z = Z / (R_r x)_z for the pixel's normalised ray x = (x, y, 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.vision.camera import CameraModel, undistort_points
from calbench.vision.detect.gray import to_gray
from calbench.vision.stereo.rectify import Rectification, rectify_stereo


@dataclass(frozen=True, eq=False)
class DepthMap:
    """depth: (H, W) float64 metres along the right camera's optical axis, in the right
    camera's (unrectified, distorted) image, NaN where no match; valid_fraction: share of
    the pixels with a finite depth, in [0, 1]."""

    depth: NDArray[np.float64]
    valid_fraction: float


def _check_image(image: ArrayLike, camera: CameraModel, name: str) -> NDArray[np.uint8]:
    img = np.asarray(image)
    w, h = camera.image_size
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or img.shape[:2] != (h, w):
        raise InvalidInputError(
            f"{name} image must be uint8 (H, W) or (H, W, 3) with (W, H) = {(w, h)} of its "
            f"camera, got {img.dtype} {img.shape}"
        )
    return to_gray(img)


def _right_disparity(
    rect_l: NDArray[np.uint8], rect_r: NDArray[np.uint8], num_disparities: int, block_size: int
) -> NDArray[np.float64]:
    """Disparity u_l - u_r (px, NaN where none) at each rectified right pixel (H, W)."""
    sgbm = cv2.StereoSGBM.create(
        minDisparity=0,
        numDisparities=num_disparities,
        blockSize=block_size,
        P1=8 * block_size**2,
        P2=32 * block_size**2,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )

    def right_referenced(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> NDArray[np.float64]:
        raw = sgbm.compute(np.ascontiguousarray(b[:, ::-1]), np.ascontiguousarray(a[:, ::-1]))
        out = raw[:, ::-1].astype(np.float64) / 16.0  # SGBM's fixed point: 4 fractional bits
        out[out <= 0] = np.nan
        return out

    # 3WAY aggregates its paths from above only, which pulled sphere centres ~1.3 mm down the
    # image (tests/hardware/sim/test_sphere_render.py); the mean with the upside-down pair's
    # disparity cancels that (at twice the cost, a third of the 8-path MODE_HH's)
    d = (right_referenced(rect_l, rect_r)
         + right_referenced(rect_l[::-1], rect_r[::-1])[::-1]) / 2
    d[d <= 0] = np.nan
    return d


def _sample_bilinear(
    image: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Bilinear samples of image (H, W) at (u, v); NaN outside or beside a NaN."""
    h, w = image.shape
    inside = (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    u0 = np.clip(np.floor(u), 0, w - 2).astype(np.intp)
    v0 = np.clip(np.floor(v), 0, h - 2).astype(np.intp)
    a, b = np.clip(u - u0, 0, 1), np.clip(v - v0, 0, 1)
    out = (
        (1 - a) * (1 - b) * image[v0, u0]
        + a * (1 - b) * image[v0, u0 + 1]
        + (1 - a) * b * image[v0 + 1, u0]
        + a * b * image[v0 + 1, u0 + 1]
    )
    return np.where(inside, out, np.nan)


def _unrectify_depth(
    rect: Rectification, camera_r: CameraModel, disparity: NDArray[np.float64]
) -> NDArray[np.float64]:
    w, h = camera_r.image_size
    us, vs = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    xy = undistort_points(camera_r, np.column_stack([us.ravel(), vs.ravel()]))
    ray = np.column_stack([xy, np.ones(len(xy))]) @ rect.R_r.T
    uv = (ray[:, :2] / ray[:, 2:]) @ rect.P_r[:2, :2].T + rect.P_r[:2, 2]
    d = _sample_bilinear(disparity, uv[:, 0], uv[:, 1])
    Q = rect.Q
    with np.errstate(divide="ignore", invalid="ignore"):
        Z = Q[2, 3] / (d * Q[3, 2] + Q[3, 3])
        z = Z / ray[:, 2]
    z[~(z > 0)] = np.nan
    return z.reshape(h, w)


def depth_map(
    camera_l: CameraModel,
    camera_r: CameraModel,
    T_r_l: ArrayLike,
    left: ArrayLike,
    right: ArrayLike,
    *,
    num_disparities: int = 64,
    block_size: int = 5,
    min_depth: float | None = None,
    max_depth: float | None = None,
    alpha: float = 0.0,
) -> DepthMap:
    """Depth map of the right camera from a stereo pair (rectify + cv2.StereoSGBM).

    camera_l, camera_r: the calibrated cameras (same image_size); T_r_l: (4, 4) left to right
    camera, metres, the right camera beside the left along x (a horizontal rig); left, right:
    uint8 images (H, W) or (H, W, 3) BGR. num_disparities: searched disparities 0 to
    num_disparities - 1 in rectified pixels (a multiple of 16; the nearest depth found is
    f B / num_disparities); block_size: odd SGBM window, pixels; min_depth, max_depth: metres,
    depths outside are set to NaN; alpha: rectification crop (see `rectify_stereo`; with 0
    some border pixels of the right image have no rectified counterpart and stay NaN). SGBM
    leaves the last num_disparities columns of the rectified right image unmatched (their
    search range leaves the left image), so keep num_disparities just above f B / z_min.
    Returns depth (H, W) float64 metres along the right camera's optical axis z at each
    pixel of its unrectified image (the frame `find_sphere_in_depth` takes with camera_r),
    NaN where no match. The depth precision is sigma_z = z^2 sigma_d / (f B) for a disparity
    precision sigma_d (a fraction of a pixel) and the rectified focal f, baseline B.
    """
    if camera_l.image_size != camera_r.image_size:
        raise InvalidInputError(
            f"the cameras' image sizes differ: {camera_l.image_size} and {camera_r.image_size}"
        )
    if num_disparities < 16 or num_disparities % 16:
        raise InvalidInputError(f"num_disparities must be a multiple of 16, got {num_disparities}")
    if block_size < 1 or block_size % 2 == 0:
        raise InvalidInputError(f"block_size must be odd and positive, got {block_size}")
    img_l = _check_image(left, camera_l, "left")
    img_r = _check_image(right, camera_r, "right")
    rect = rectify_stereo(camera_l, camera_r, T_r_l, alpha=alpha)
    if abs(rect.P_r[1, 3]) > abs(rect.P_r[0, 3]):
        raise InvalidInputError("the rig is vertical; depth_map needs a horizontal stereo rig")
    rect_l, rect_r = rect.remap(img_l, img_r)
    disparity = _right_disparity(rect_l, rect_r, num_disparities, block_size)
    z = _unrectify_depth(rect, camera_r, disparity)
    with np.errstate(invalid="ignore"):
        if min_depth is not None:
            z[z < min_depth] = np.nan
        if max_depth is not None:
            z[z > max_depth] = np.nan
    return DepthMap(z, float(np.mean(np.isfinite(z))))
