"""Render planar calibration targets through a distorted camera, by casting one ray per sample.

Every pixel centre (u, v) is undistorted once per camera to a normalised ray (x, y, 1) by a
Newton inverse of OpenCV's distortion model (accurate to far below 1e-4 px), together with the
ray's Jacobian d(x, y)/d(u, v); the grid is cached, since it does not depend on the pose. For a
pose T_c_w the ray meets the target plane z = 0 at (X, Y) = dehomog(H^-1 (x, y, 1)) with
H = [r1 r2 t] of T_c_w. The pattern is point-sampled at every pixel centre (for speed by
cv2.remap's nearest neighbour in a texture of one texel per square, or per half pitch plus one
wrapped dot cell whose texels near the dot's edge say "unsure"); pixels whose 3x3
neighbourhood holds more than one label (background, paper, ink) lie on an edge and are
re-evaluated with `supersample` x `supersample` sub-samples, each carrying the exact coverage of
its sub-pixel box by the locally linearised edge (the box distribution of the edge function over
the box has a trapezoid CDF), and averaged: a box filter over the pixel. A straight edge is thus
rendered with its exact pixel coverage, so corners and dot centres agree with `project_points`
(see tests/vision/test_render.py). Then the lighting gain, a Gaussian blur and seeded noise.
Only the target's bounding box (from a coarse grid of rays) is evaluated.

Decisions: the checkerboard's top-left square is dark, the board carries a white margin of one
square; dot targets are dark dots on white paper of the target's `extent`; outside the paper,
and for rays that miss the plane or fall outside the invertible part of the distortion, the
background is grey. A target seen from behind is blank paper. Pixel (0, 0) is the centre of the
top-left pixel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RectBivariateSpline

from calbench.errors import InvalidInputError
from calbench.vision.camera import CameraModel
from calbench.vision.targets import Checkerboard, CircularDotArray, DotGrid, PlanarTarget

_BACKGROUND, _PAPER, _INK, _UNSURE = 0, 1, 2, 3
_DOT_CELL = 255  # a dot grid cell whose label the fine dot texture decides
_DOT_TEXELS = 256  # texels per pitch of the dot texture (small enough to stay in cache)
_COARSE = 8  # stride of the coarse grid that finds the target's bounding box


@dataclass(frozen=True)
class Lighting:
    """Radiometry of a rendered scene: grey levels (0-255) and a smooth gain field.

    The gain at pixel (u, v) is `(1 + gradient[0] * (u - cx) / W + gradient[1] * (v - cy) / H)
    * (1 - vignetting * (r / r_max)^2)`, with (cx, cy) the image centre, r the distance to it
    and r_max the half diagonal: vignetting = 0.3 darkens the corners by 30 %.
    """

    paper: float = 225.0
    ink: float = 25.0
    background: float = 128.0
    vignetting: float = 0.0
    gradient: tuple[float, float] = (0.0, 0.0)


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

    def targets(u, v):
        du, dv = u - K[0, 2], v - K[1, 2]
        return (A_inv[0, 0] * du + A_inv[0, 1] * dv).ravel(), (A_inv[1, 1] * dv).ravel()

    # Solve a coarse grid fully (OpenCV's fixed-point undistortion as its start); its cubic
    # spline starts every pixel so close that one Newton step converges (error ~ step^2).
    step = _COARSE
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
    ax_u, ax_v = np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64)
    x, y = (
        RectBivariateSpline(cv[:, 0], cu[0], c.reshape(cu.shape))(ax_v, ax_u).ravel()
        for c in (x, y)
    )
    u, v = np.meshgrid(ax_u, ax_v)
    (j00, j01, j10, j11), last = _newton_undistort(dist, *targets(u, v), x, y, 1e-6)
    det = j00 * j11 - j01 * j10
    valid = ((last < 1e-6) & (det > 0) & np.isfinite(x) & np.isfinite(y)).reshape(height, width)
    # d(x, y)/d(u, v) = inverse(d(xd, yd)/d(x, y)) @ A_inv
    safe = np.where(valid.ravel(), det, 1.0)
    i00, i01, i10, i11 = j11 / safe, -j01 / safe, -j10 / safe, j00 / safe
    jac = (
        np.stack(
            [
                i00 * A_inv[0, 0],
                i00 * A_inv[0, 1] + i01 * A_inv[1, 1],
                i10 * A_inv[0, 0],
                i10 * A_inv[0, 1] + i11 * A_inv[1, 1],
            ],
            axis=-1,
        )
        .astype(np.float32)
        .reshape(height, width, 4)
    )
    xy = np.stack([x, y], axis=-1).reshape(height, width, 2)
    xy[~valid] = 0.0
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


def _paper_extent(target: PlanarTarget) -> tuple[float, float]:
    w, h = target.extent
    if isinstance(target, Checkerboard):
        return (w + 2 * target.square, h + 2 * target.square)
    return (w, h)


def _to_target(Hinv: NDArray[np.float64], x: NDArray, y: NDArray):
    """Target-plane coordinates (X, Y) of normalised rays, and w > 0 where the ray hits."""
    w = Hinv[2, 0] * x + Hinv[2, 1] * y + Hinv[2, 2]
    hit = w > 1e-9
    w_safe = np.where(hit, w, 1.0)
    X = (Hinv[0, 0] * x + Hinv[0, 1] * y + Hinv[0, 2]) / w_safe
    Y = (Hinv[1, 0] * x + Hinv[1, 1] * y + Hinv[1, 2]) / w_safe
    return X, Y, w_safe, hit


def _label_frame(target: PlanarTarget) -> NDArray[np.float64]:
    """Affine (3, 3) from target-plane (X, Y, 1) to the texel coordinates of the target's cell
    texture (`_cells`; texel c spans c -+ 0.5, as cv2.remap's nearest neighbour rounds):
    squares plus a margin cell for a checkerboard, half-pitch cells for a dot grid; metres for
    other targets."""
    if isinstance(target, Checkerboard):
        cell, (ew, eh) = target.square, target.extent
        ox, oy = ew / (2 * cell) + 0.5, eh / (2 * cell) + 0.5  # one margin cell, half a texel
    elif isinstance(target, DotGrid):
        cell, (ew, eh) = target.pitch / 2, target.extent
        ox, oy = ew / (2 * cell) - 0.5, eh / (2 * cell) - 0.5
    else:
        return np.eye(3)
    return np.array([[1 / cell, 0, ox], [0, 1 / cell, oy], [0, 0, 1]])


@lru_cache(maxsize=16)
def _cells(target: Checkerboard | DotGrid, front: bool) -> NDArray[np.uint8]:
    """Label of every cell: checkerboard squares (top-left dark) with a margin cell around;
    dot grid half-pitch cells, `_DOT_CELL` where a dot may be (the margin is plain paper)."""
    if isinstance(target, Checkerboard):
        cells = np.full((target.rows + 3, target.cols + 3), _PAPER, dtype=np.uint8)
        if front:
            j, i = np.mgrid[0 : target.rows + 1, 0 : target.cols + 1]
            cells[1:-1, 1:-1][(i + j) % 2 == 0] = _INK
        return cells
    cells = np.full((2 * target.rows + 2, 2 * target.cols + 2), _PAPER, dtype=np.uint8)
    if front:
        cells[1:-1, 1:-1] = _DOT_CELL
    return cells


@lru_cache(maxsize=8)
def _dot_texture(radius_over_pitch: float) -> NDArray[np.uint8]:
    """One pitch cell, dot in the middle, `_DOT_TEXELS` texels a side; texels within a texel
    of the dot's edge are `_UNSURE` (nearest-neighbour lookup may pick the wrong side)."""
    c = (np.arange(_DOT_TEXELS) + 0.5) / _DOT_TEXELS - 0.5
    dist = np.hypot(*np.meshgrid(c, c))
    tex = np.where(dist < radius_over_pitch, _INK, _PAPER).astype(np.uint8)
    tex[np.abs(dist - radius_over_pitch) < 1.0 / _DOT_TEXELS] = _UNSURE
    return tex


def _point_labels(target: PlanarTarget, xy32, Hinv, front: bool) -> NDArray[np.uint8]:
    """Label (background, paper, ink, or unsure) of the pattern at the exact points where the
    rays xy32 (h, w, 2) meet the target plane (Hinv: normalised ray to target plane)."""
    if isinstance(target, Checkerboard | DotGrid):
        P = cv2.perspectiveTransform(xy32, _label_frame(target) @ Hinv)
        labels = cv2.remap(_cells(target, front), P, None, cv2.INTER_NEAREST,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=_BACKGROUND)  # fmt: skip
        if isinstance(target, Checkerboard) or not front:
            return labels
        # Dots repeat every pitch: a wrapped texture of one cell, the dot at pitch (0, 0).
        # Cell coordinates c (half pitches) to texels: dot i at u = (c - ox) / 2 + (cols - 1) / 2
        # = i, texel (u + 1/2) n - 1/2.
        n, frame = _DOT_TEXELS, _label_frame(target)
        ox = n * ((target.cols - 1) / 2 - frame[0, 2] / 2) + n / 2 - 0.5
        oy = n * ((target.rows - 1) / 2 - frame[1, 2] / 2) + n / 2 - 0.5
        P = cv2.transform(P, np.array([[n / 2, 0, ox], [0, n / 2, oy]]))
        dots = cv2.remap(_dot_texture(target.dot_radius / target.pitch), P, None,
                         cv2.INTER_NEAREST, borderMode=cv2.BORDER_WRAP)  # fmt: skip
        return cv2.min(labels, dots)
    P = cv2.perspectiveTransform(xy32, Hinv)
    X, Y = P[..., 0], P[..., 1]
    pw, ph = _paper_extent(target)
    paper = (np.abs(X) < pw / 2) & (np.abs(Y) < ph / 2)
    labels = paper.astype(np.uint8)
    if front:
        cx, cy = _nearest_dot(target, X, Y)
        labels[paper & ((X - cx) ** 2 + (Y - cy) ** 2 < target.dot_radius**2)] = _INK
    return labels


def _nearest_dot(target: DotGrid | CircularDotArray, X, Y):
    """Centre of the dot nearest to (X, Y) (for a ring array: nearest ring, then angle)."""
    if isinstance(target, DotGrid):
        x0 = -(target.cols - 1) / 2 * target.pitch
        y0 = -(target.rows - 1) / 2 * target.pitch
        i = np.clip(np.rint((X - x0) / target.pitch), 0, target.cols - 1)
        j = np.clip(np.rint((Y - y0) / target.pitch), 0, target.rows - 1)
        return x0 + i * target.pitch, y0 + j * target.pitch
    radii = ([0.0] if target.centre_dot else []) + list(target.radii)
    counts = ([1] if target.centre_dot else []) + list(target.counts)
    order = np.argsort(radii)
    radii_s = np.asarray(radii)[order]
    counts_s = np.asarray(counts)[order]
    rho = np.hypot(X, Y)
    ring = np.searchsorted((radii_s[1:] + radii_s[:-1]) / 2, rho)
    r, n = radii_s[ring], counts_s[ring]
    k = np.rint(np.arctan2(Y, X) * n / (2 * np.pi))
    theta = 2 * np.pi * k / n
    return r * np.cos(theta), r * np.sin(theta)


def _box_cdf(d, a, b):
    """P(d + a U + b V > 0) for U, V uniform on [-1, 1]: the covered fraction of a box."""
    p = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-12)
    q = np.maximum(np.minimum(np.abs(a), np.abs(b)), 1e-9 * p)
    t = np.clip(d, -(p + q), p + q)
    low = (t + p + q) ** 2 / (8 * p * q)
    high = 1 - (p + q - t) ** 2 / (8 * p * q)
    return np.where(t < q - p, low, np.where(t > p - q, high, 0.5 + t / (2 * p)))


def _nearest_step(x, a, b, first: float, pitch: float, n: int):
    """Index m of the nearest of the n + 1 edges first + k pitch, and the box fraction beyond
    it (the box is smaller than a step, so only the nearest edge is seen)."""
    m = np.clip(np.rint((x - first) / pitch), 0, n).astype(np.intp)
    return m, _box_cdf(x - (first + m * pitch), a, b)


def _fractional(c):
    return (c > 1e-6) & (c < 1 - 1e-6)


def _coverage(target: PlanarTarget, X, Y, jX, jY, need_paper: bool, need_ink: bool):
    """Paper and ink coverage of the boxes around (X, Y) (jX, jY: the (a, b) half-box extents
    of X and Y), and where the box holds a corner or a curved edge (to be supersampled).

    need_paper / need_ink False: the boxes are known to lie on paper / to hold no ink."""
    if need_paper:
        pw, ph = _paper_extent(target)
        step = np.array([0.0, 1.0, 0.0])
        mx, cx = _nearest_step(X, *jX, -pw / 2, pw, 1)
        my, cy = _nearest_step(Y, *jY, -ph / 2, ph, 1)
        paper = (step[mx] + (step[mx + 1] - step[mx]) * cx) * (
            step[my] + (step[my + 1] - step[my]) * cy
        )
        corner = _fractional(cx) & _fractional(cy)
    else:
        paper, corner = np.ones_like(X), np.zeros(X.shape, dtype=bool)
    if not need_ink:
        return paper, np.zeros_like(paper), corner
    if isinstance(target, Checkerboard):
        ink, ink_corner = _checker_ink(target, X, Y, jX, jY)
        return paper, np.minimum(ink, paper), corner | ink_corner
    dx, dy = _nearest_dot(target, X, Y)
    ex, ey = X - dx, Y - dy
    r = np.maximum(np.hypot(ex, ey), 1e-12)
    nx, ny = ex / r, ey / r
    ink = _box_cdf(target.dot_radius - r, nx * jX[0] + ny * jY[0], nx * jX[1] + ny * jY[1])
    return paper, np.minimum(ink, paper), corner | _fractional(ink)


def _checker_ink(target: Checkerboard, X, Y, jX, jY):
    """Dark fraction: the mean of inside_x inside_y (1 + s_x s_y) / 2, s = +-1 per square,
    taken as a product of the two axes' box means; and where a box holds a corner."""
    inside, signed, fractional = [], [], []
    for coord, jac, n, e in (
        (X, jX, target.cols + 1, target.extent[0]),
        (Y, jY, target.rows + 1, target.extent[1]),
    ):
        m, c = _nearest_step(coord, *jac, -e / 2, target.square, n)
        box = np.concatenate([[0.0], np.ones(n), [0.0]])
        sign = np.concatenate([[0.0], (-1.0) ** np.arange(n), [0.0]])
        inside.append(box[m] + (box[m + 1] - box[m]) * c)
        signed.append(sign[m] + (sign[m + 1] - sign[m]) * c)
        fractional.append(_fractional(c))
    ink = (inside[0] * inside[1] + signed[0] * signed[1]) / 2
    return ink, fractional[0] & fractional[1]


def _pose_homography(T_c_w: ArrayLike):
    T = np.asarray(T_c_w, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInputError(f"T_c_w must be a finite 4x4 transform, got shape {T.shape}")
    H = np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])
    front = float(T[:3, 2] @ T[:3, 3]) > 0  # the camera centre lies at z < 0 in the target
    if abs(np.linalg.det(H)) < 1e-15:
        return None, front
    return np.linalg.inv(H), front


def _target_bbox(rays: RayGrid, Hinv, target: PlanarTarget):
    """Pixel bounding box (x0, y0, x1, y1) of the paper from a coarse grid of rays, and whether
    every ray there surely meets the plane in front of the camera."""
    h, w = rays.valid.shape
    c = rays.xy[::_COARSE, ::_COARSE]
    X, Y, wh, hit = _to_target(Hinv, c[..., 0], c[..., 1])
    all_hit = bool(hit.all()) and float(wh.min()) > 0.05 * float(np.abs(wh).max())
    pw, ph = _paper_extent(target)
    inside = hit & (np.abs(X) < pw / 2) & (np.abs(Y) < ph / 2)
    if not inside.any():
        return (0, 0, w, h), all_hit  # too small for the coarse grid to see: look everywhere
    rows, cols = np.nonzero(inside)
    # The paper may reach almost a coarse step beyond the outermost samples inside it; an edge
    # pixel there and its 3x3 neighbours lie within two more pixels.
    box = (
        max(0, (cols.min() - 1) * _COARSE - 2),
        max(0, (rows.min() - 1) * _COARSE - 2),
        min(w, (cols.max() + 1) * _COARSE + 3),
        min(h, (rows.max() + 1) * _COARSE + 3),
    )
    return box, all_hit


def _render_levels(camera, target, T_c_w, supersample: int, lighting: Lighting):
    """Grey levels (H, W) float32 of the sharp, evenly lit image."""
    rays = ray_grid(camera)
    h, w = rays.valid.shape
    levels = np.array([lighting.background, lighting.paper, lighting.ink], dtype=np.float32)
    out = np.full((h, w), lighting.background, dtype=np.float32)
    Hinv, front = _pose_homography(T_c_w)
    if Hinv is None:
        return out
    (x0, y0, x1, y1), all_hit = _target_bbox(rays, Hinv, target)
    xy = rays.xy[y0:y1, x0:x1]
    labels = _point_labels(target, rays.xy32[y0:y1, x0:x1], Hinv, front)
    if not all_hit:
        labels[_to_target(Hinv, xy[..., 0], xy[..., 1])[3] == 0] = _BACKGROUND
    if not rays.all_valid:
        labels[~rays.valid[y0:y1, x0:x1]] = _BACKGROUND
    kernel = np.ones((3, 3), np.uint8)
    lo, hi = cv2.erode(labels, kernel), cv2.dilate(labels, kernel)
    # An edge may cross the outer half of an image border pixel without reaching a centre.
    for edge, at_border in (
        (np.s_[0, :], y0 == 0), (np.s_[-1, :], y1 == h), (np.s_[:, 0], x0 == 0),
        (np.s_[:, -1], x1 == w),
    ):  # fmt: skip
        if at_border:
            lo[edge], hi[edge] = _BACKGROUND, _INK
    region = cv2.LUT(labels, np.resize(levels, 256).astype(np.float32)).reshape(labels.shape)
    # A straight edge through a pixel's box leaves some of the 3x3 centres (whose hull holds
    # the box) on either side (a 4-neighbourhood would do for edges, not for corners). A pixel
    # whose 3x3 labels agree is covered by its label; the others are on an edge, and their
    # neighbours' labels say which coverage (paper, ink) can be fractional.
    rows, cols = np.nonzero((lo != hi) | (hi == _UNSURE))
    lo_e, hi_e = lo[rows, cols], hi[rows, cols]
    for need_paper, need_ink, mask in (
        (False, True, lo_e >= _PAPER),
        (True, False, hi_e == _PAPER),
        (True, True, (lo_e == _BACKGROUND) & (hi_e >= _INK)),
    ):
        if mask.any():
            r, c = rows[mask], cols[mask]
            region[r, c] = _edge_levels(
                rays, Hinv, target, r + y0, c + x0, supersample, lighting,
                need_paper, need_ink and front,
            )  # fmt: skip
    out[y0:y1, x0:x1] = region
    return out


def _edge_levels(rays, Hinv, target, rows, cols, s: int, lighting: Lighting, *needs: bool):
    """Box-filtered grey level of the listed pixels: exact coverage of the whole pixel by a
    straight edge, and s x s analytically covered sub-pixels where the pixel holds a corner or
    a curved edge."""
    if s > 1 and needs[1] and not isinstance(target, Checkerboard):  # dot edges are all curved
        return _box_levels(rays, Hinv, target, rows, cols, s, lighting, *needs)[0]
    levels, complex_ = _box_levels(rays, Hinv, target, rows, cols, 1, lighting, *needs)
    if s > 1 and complex_.any():
        levels[complex_], _ = _box_levels(
            rays, Hinv, target, rows[complex_], cols[complex_], s, lighting, *needs
        )
    return levels


def _box_levels(rays, Hinv, target, rows, cols, s: int, lighting: Lighting, *needs: bool):
    xy = rays.xy[rows, cols]
    jac = rays.jac[rows, cols].astype(np.float64)
    valid = rays.valid[rows, cols]
    # The box of a sub-pixel in the target plane: d(X, Y)/d(u, v) at the pixel centre (the
    # homography's Jacobian chained with the ray's), a fraction of a pixel wide.
    X, Y, wh, _ = _to_target(Hinv, xy[:, 0], xy[:, 1])
    half = 0.5 / s
    dXx, dXy = (Hinv[0, 0] - X * Hinv[2, 0]) / wh, (Hinv[0, 1] - X * Hinv[2, 1]) / wh
    dYx, dYy = (Hinv[1, 0] - Y * Hinv[2, 0]) / wh, (Hinv[1, 1] - Y * Hinv[2, 1]) / wh
    jX = (
        half * (dXx * jac[:, 0] + dXy * jac[:, 2]),
        half * (dXx * jac[:, 1] + dXy * jac[:, 3]),
    )
    jY = (
        half * (dYx * jac[:, 0] + dYy * jac[:, 2]),
        half * (dYx * jac[:, 1] + dYy * jac[:, 3]),
    )
    offsets = (np.arange(s) + 0.5) / s - 0.5
    total = np.zeros(rows.size)
    complex_ = np.zeros(rows.size, dtype=bool)
    for ov in offsets:
        for ou in offsets:
            x = xy[:, 0] + jac[:, 0] * ou + jac[:, 1] * ov
            y = xy[:, 1] + jac[:, 2] * ou + jac[:, 3] * ov
            X, Y, _, hit = _to_target(Hinv, x, y)
            paper, ink, corner = _coverage(target, X, Y, jX, jY, *needs)
            total += np.where(
                hit & valid,
                (lighting.paper - lighting.background) * paper
                - (lighting.paper - lighting.ink) * ink,
                0.0,
            )
            complex_ |= corner
    return (lighting.background + total / (s * s)).astype(np.float32), complex_


@lru_cache(maxsize=8)
def _gain_field(width: int, height: int, vignetting: float, gx: float, gy: float):
    u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    du, dv = u - (width - 1) / 2, v - (height - 1) / 2
    r2 = (du * du + dv * dv) / (((width - 1) / 2) ** 2 + ((height - 1) / 2) ** 2)
    return ((1 + gx * du / width + gy * dv / height) * (1 - vignetting * r2)).astype(np.float32)


def render_target(
    camera: CameraModel,
    target: PlanarTarget,
    T_c_w: ArrayLike,
    *,
    supersample: int = 3,
    blur_sigma_px: float = 0.0,
    noise_std: float = 0.0,
    lighting: Lighting | None = None,
    rng: np.random.Generator | None = None,
) -> NDArray[np.uint8]:
    """Render `target` posed at T_c_w (4, 4; target frame to camera, metres) as seen by `camera`.

    Returns a uint8 BGR image (H, W, 3) of `camera.image_size`. Edge pixels are box filtered
    from supersample x supersample analytically covered sub-pixels (see the module docstring);
    `blur_sigma_px` is the std in pixels of a Gaussian blur (defocus), `noise_std` the std in
    grey levels of additive Gaussian pixel noise drawn from `rng` (default: seeded with 0), and
    `lighting` the grey levels and gain field (default `Lighting()`, even lighting).
    """
    if supersample < 1:
        raise InvalidInputError(f"supersample must be >= 1, got {supersample}")
    if blur_sigma_px < 0 or noise_std < 0:
        raise InvalidInputError("blur_sigma_px and noise_std must be >= 0")
    lighting = lighting or Lighting()
    img = _render_levels(camera, target, T_c_w, int(supersample), lighting)
    if lighting.vignetting or any(lighting.gradient):
        h, w = img.shape
        img *= _gain_field(w, h, float(lighting.vignetting), *map(float, lighting.gradient))
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
    if noise_std > 0:
        rng = rng if rng is not None else np.random.default_rng(0)
        # OpenCV's generator, seeded from rng, is four times faster than numpy's normals.
        noise = np.empty_like(img)
        cv2.setRNGSeed(int(rng.integers(2**31 - 1)))
        cv2.randn(noise, 0.0, float(noise_std))
        img += noise
    grey = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)


def render_stereo_pair(
    camera_l: CameraModel,
    camera_r: CameraModel,
    T_l_w: ArrayLike,
    T_r_w: ArrayLike,
    target: PlanarTarget,
    **options,
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Render the left and right images of one target pose; `options` as `render_target`.

    T_l_w, T_r_w: (4, 4) target frame to each camera. With one `rng` the left image's noise is
    drawn first, so a seeded pair is reproducible.
    """
    if options.get("noise_std", 0) > 0 and options.get("rng") is None:
        options["rng"] = np.random.default_rng(0)
    left = render_target(camera_l, target, T_l_w, **options)
    right = render_target(camera_r, target, T_r_w, **options)
    return left, right
