"""The cached grid of normalised rays of every pixel centre of a camera, through its distortion.

Every pixel centre (u, v) is undistorted to a normalised ray (x, y, 1) by a Newton inverse of
OpenCV's distortion model (accurate to far below 1e-4 px), together with the ray's Jacobian
d(x, y)/d(u, v). A coarse grid is solved fully, from OpenCV's fixed-point undistortion; its
cubic spline starts every pixel so close that one or two Newton steps converge. The grid does not
depend on any pose, so the renderer (hardware/sim/render.py) casts every image's rays from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RectBivariateSpline

from calbench.errors import InvalidInputError
from calbench.vision.camera import CameraModel

_SPLINE_STEP = 8  # px between the knots of the fully solved coarse grid
_BLOCK_ROWS = 32  # image rows solved at once on the full grid


@dataclass(frozen=True)
class RayGrid:
    """The rays of every pixel centre of one camera (see `ray_grid`); arrays (H, W, ...)."""

    xy: NDArray[np.float64]  # (H, W, 2) normalised ray of every pixel centre
    xy32: NDArray[np.float32]  # the same in float32, for the fast point labels
    jac: NDArray[np.float32]  # (H, W, 4) dx/du, dx/dv, dy/du, dy/dv
    valid: NDArray[np.bool_]  # (H, W) the distortion is invertible there
    all_valid: bool


def _distort(dist: NDArray[np.float64], x: NDArray, y: NDArray):
    """OpenCV's distortion of normalised (x, y) and its Jacobian (4 arrays)."""
    k1, k2, p1, p2, k3 = dist[:5]
    k4, k5, k6 = dist[5:8] if dist.size == 8 else (0.0, 0.0, 0.0)
    r2 = x * x + y * y
    num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    radial = num / den
    d_radial = (k1 + r2 * (2 * k2 + 3 * k3 * r2)) * den - num * (k4 + r2 * (2 * k5 + 3 * k6 * r2))
    d_radial /= den * den
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    j00 = radial + 2 * x * x * d_radial + 2 * p1 * y + 6 * p2 * x
    j01 = 2 * x * y * d_radial + 2 * p1 * x + 2 * p2 * y
    j10 = 2 * x * y * d_radial + 2 * p1 * x + 2 * p2 * y
    j11 = radial + 2 * y * y * d_radial + 6 * p1 * y + 2 * p2 * x
    return xd, yd, (j00, j01, j10, j11)


def _newton_undistort(dist, xt, yt, x, y, tol: float):
    """Solve distort(x, y) = (xt, yt) by Newton from (x, y) (flat arrays, updated in place).

    Returns the Jacobian (4 arrays) of the distortion at each point's last evaluation and the
    last step's size: converged where it is below `tol` (the error after it is ~ its square)."""
    jac = np.zeros((4, x.size))
    last = np.full(x.size, np.inf)
    active: slice | NDArray[np.intp] = slice(None)  # a slice while all points iterate: no copies
    for _ in range(30):
        xa, ya = x[active], y[active]
        xd, yd, (j00, j01, j10, j11) = _distort(dist, xa, ya)
        ex, ey = xd - xt[active], yd - yt[active]
        det = j00 * j11 - j01 * j10
        det = np.where(np.abs(det) < 1e-12, 1e-12, det)
        # Damping keeps Newton inside the invertible zone where barrel distortion folds over.
        step_x = np.clip((j11 * ex - j01 * ey) / det, -0.5, 0.5)
        step_y = np.clip((j00 * ey - j10 * ex) / det, -0.5, 0.5)
        x[active], y[active] = xa - step_x, ya - step_y
        for k, j in enumerate((j00, j01, j10, j11)):
            jac[k, active] = j
        last[active] = np.maximum(np.abs(step_x), np.abs(step_y))
        pending = np.nonzero(~(last < tol))[0]
        if pending.size == 0:
            break
        active = pending
    return jac, last


@lru_cache(maxsize=8)
def _ray_grid_cached(K_bytes: bytes, dist_bytes: bytes, width: int, height: int) -> RayGrid:
    K = np.frombuffer(K_bytes).reshape(3, 3)
    dist = np.frombuffer(dist_bytes)
    A_inv = np.linalg.inv(K[:2, :2])

    def targets(
        u: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        du, dv = u - K[0, 2], v - K[1, 2]
        return (A_inv[0, 0] * du + A_inv[0, 1] * dv).ravel(), (A_inv[1, 1] * dv).ravel()

    # Solve a coarse grid fully (OpenCV's fixed-point undistortion as its start); its cubic
    # spline starts every pixel so close that one Newton step converges (error ~ step^2).
    step = _SPLINE_STEP
    cu, cv = np.meshgrid(
        np.arange(0, width + step, step, dtype=np.float64),
        np.arange(0, height + step, step, dtype=np.float64),
    )
    start = cv2.undistortPoints(
        np.stack([cu, cv], axis=-1).reshape(-1, 1, 2), K, dist,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 10, 1e-12),
    ).reshape(-1, 2)  # fmt: skip
    x, y = start[:, 0].copy(), start[:, 1].copy()
    _newton_undistort(dist, *targets(cu, cv), x, y, 1e-12)
    splines = [RectBivariateSpline(cv[:, 0], cu[0], c.reshape(cu.shape)) for c in (x, y)]
    ax_u = np.arange(width, dtype=np.float64)
    xy = np.empty((height, width, 2))
    jac = np.empty((height, width, 4), dtype=np.float32)
    valid = np.empty((height, width), dtype=bool)
    # Row blocks keep Newton's temporaries in the cache (the whole grid is tens of MB a array).
    for r0 in range(0, height, _BLOCK_ROWS):
        rows = np.arange(r0, min(height, r0 + _BLOCK_ROWS), dtype=np.float64)
        x, y = (spline(rows, ax_u).ravel() for spline in splines)
        u, v = np.meshgrid(ax_u, rows)
        (j00, j01, j10, j11), last = _newton_undistort(dist, *targets(u, v), x, y, 1e-6)
        det = j00 * j11 - j01 * j10
        ok = (last < 1e-6) & (det > 0) & np.isfinite(x) & np.isfinite(y)
        # d(x, y)/d(u, v) = inverse(d(xd, yd)/d(x, y)) @ A_inv
        safe = np.where(ok, det, 1.0)
        i00, i01, i10, i11 = j11 / safe, -j01 / safe, -j10 / safe, j00 / safe
        block = np.s_[r0 : r0 + rows.size]
        jac[block] = np.stack(
            [
                i00 * A_inv[0, 0],
                i00 * A_inv[0, 1] + i01 * A_inv[1, 1],
                i10 * A_inv[0, 0],
                i10 * A_inv[0, 1] + i11 * A_inv[1, 1],
            ],
            axis=-1,
        ).reshape(rows.size, width, 4)
        xy[block] = np.stack([np.where(ok, x, 0.0), np.where(ok, y, 0.0)], axis=-1).reshape(
            rows.size, width, 2
        )
        valid[block] = ok.reshape(rows.size, width)
    return RayGrid(
        xy=xy, xy32=xy.astype(np.float32), jac=jac, valid=valid, all_valid=bool(valid.all())
    )


def ray_grid(camera: CameraModel) -> RayGrid:
    """The cached ray grid of a camera: for every pixel centre the normalised ray (x, y) with
    z = 1 in the camera frame through the lens distortion, its Jacobian d(x, y)/d(u, v) and
    whether the distortion is invertible there (reprojects to the pixel within 1e-6 px)."""
    w, h = camera.image_size
    if w <= 0 or h <= 0:
        raise InvalidInputError(f"camera image_size must be positive, got {camera.image_size}")
    return _ray_grid_cached(camera.K.tobytes(), camera.dist.tobytes(), w, h)
