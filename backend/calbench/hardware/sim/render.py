"""Render planar calibration targets through a distorted camera, by casting one ray per sample.

Every pixel centre has a cached normalised ray (x, y, 1) and ray Jacobian d(x, y)/d(u, v)
(hardware/sim/rays.py). For a pose T_c_g the ray meets the target plane z = 0 at
(X, Y) = dehomog(H^-1 (x, y, 1)) with H = [r1 r2 t] of T_c_g. The pattern is point-sampled at
every pixel centre by cv2.remap's nearest neighbour in a label texture: one texel per square for
a checkerboard (exact), a fine texture of the whole target for dot targets whose texels near an
edge say "unsure". Pixels whose 3x3 neighbourhood holds more than one label (background, paper,
ink) or an unsure one lie on an edge and are re-evaluated: the exact coverage of the pixel's box
by the locally linearised edge (the box distribution of the edge function over the box has a
trapezoid CDF), and where the box holds a corner or a dot's curved edge, `supersample` x
`supersample` such sub-pixel boxes averaged: a box filter over the pixel. A straight edge is
thus rendered with its exact pixel coverage, so corners and dot centres agree with
`project_points` (see tests/vision/test_render.py). Then the lighting gain, a Gaussian blur and
seeded noise. Only the target's bounding box (from a coarse grid of rays) is evaluated.

`point_samples` n > 0 renders aliased edges instead, as a sensor without an optical low-pass
filter behind a sharp lens sees them: each pixel is the mean of n x n point samples of the
sharp pattern (the pixel centres of the same camera at n times the resolution), so an edge's
grey level takes only n^2 + 1 values and moves in steps along the edge; then the same lighting,
blur and noise.

Decisions: the checkerboard's top-left square is dark, the board carries a white margin of one
square; dot targets are dark dots on white paper of the target's `extent`; outside the paper,
and for rays that miss the plane or fall outside the invertible part of the distortion, the
background is grey. A target seen from behind is blank paper. Pixel (0, 0) is the centre of the
top-left pixel.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import InvalidInputError
from calbench.hardware.sim.rays import RayGrid, ray_grid
from calbench.vision.camera import CameraModel
from calbench.vision.targets import Checkerboard, CircularDotArray, DotGrid, PlanarTarget

__all__ = ["Lighting", "RayGrid", "ray_grid", "render_stereo_pair", "render_target"]

# Labels of the point samples; the two unsure ones mark texels near a dot's / the paper's edge.
_BACKGROUND, _PAPER, _INK, _UNSURE, _PAPER_UNSURE = 0, 1, 2, 3, 4
_TEXELS_MAX = 4_000_000  # texels of a dot target's label texture (a few MB, built once)
_CHUNK_SAMPLES = 32768  # sub-samples evaluated at once (a few 100 kB per temporary array)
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


def _checker_frame(target: Checkerboard) -> NDArray[np.float64]:
    """Affine (3, 3) from target-plane (X, Y, 1) to the texel coordinates of `_cells` (texel c
    spans c -+ 0.5, as cv2.remap's nearest neighbour rounds): one square, one margin cell."""
    cell, (ew, eh) = target.square, target.extent
    ox, oy = ew / (2 * cell) + 0.5, eh / (2 * cell) + 0.5  # one margin cell, half a texel
    return np.array([[1 / cell, 0, ox], [0, 1 / cell, oy], [0, 0, 1]])


@lru_cache(maxsize=16)
def _cells(target: Checkerboard, front: bool) -> NDArray[np.uint8]:
    """Label of every checkerboard square (top-left dark), with a paper margin cell around."""
    cells = np.full((target.rows + 3, target.cols + 3), _PAPER, dtype=np.uint8)
    if front:
        j, i = np.mgrid[0 : target.rows + 1, 0 : target.cols + 1]
        cells[1:-1, 1:-1][(i + j) % 2 == 0] = _INK
    return cells


@lru_cache(maxsize=8)
def _dot_texture(
    target: DotGrid | CircularDotArray, front: bool
) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
    """Label texture (uint8) of a dot target and the affine (3, 3) from the target plane to its
    texel coordinates. A texel holds the label of its centre, or `_UNSURE` / `_PAPER_UNSURE`
    within a texel of a dot's / the paper's edge: a nearest-neighbour lookup lands within
    sqrt(2) / 2 texel of the centre, so every sure label it returns is exact."""
    pw, ph = target.extent
    t = max(target.dot_radius / 16, float(np.sqrt(pw * ph / _TEXELS_MAX)))
    nx, ny = int(np.ceil(pw / t)) + 3, int(np.ceil(ph / t)) + 3  # a rim of background texels
    X = ((np.arange(nx) - (nx - 1) / 2) * t).astype(np.float32)[None, :]
    Y = ((np.arange(ny) - (ny - 1) / 2) * t).astype(np.float32)[:, None]
    paper = (np.abs(X) < pw / 2) & (np.abs(Y) < ph / 2)
    tex = paper.astype(np.uint8)
    if front:
        cx, cy = _nearest_dot(target, X, Y)
        r = np.hypot(X - cx, Y - cy)
        tex[paper & (r < target.dot_radius)] = _INK
        tex[np.abs(r - target.dot_radius) < t] = _UNSURE
    # Not the distance to the paper's outline near its corners, but never more than it.
    tex[np.minimum(np.abs(pw / 2 - np.abs(X)), np.abs(ph / 2 - np.abs(Y))) < t] = _PAPER_UNSURE
    frame = np.array([[1 / t, 0, (nx - 1) / 2], [0, 1 / t, (ny - 1) / 2], [0, 0, 1]])
    return tex, frame


def _point_labels(target: PlanarTarget, xy32, Hinv, front: bool) -> NDArray[np.uint8]:
    """Label (background, paper, ink, or unsure) of the pattern at the exact points where the
    rays xy32 (h, w, 2) meet the target plane (Hinv: normalised ray to target plane)."""
    if isinstance(target, Checkerboard):
        tex, frame = _cells(target, front), _checker_frame(target)
    else:
        tex, frame = _dot_texture(target, front)
    P = cv2.perspectiveTransform(xy32, frame @ Hinv)
    labels: NDArray[np.uint8] = cv2.remap(  # type: ignore[assignment]  # uint8 in, uint8 out
        tex, P, None, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=_BACKGROUND
    )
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
    k = np.clip(np.rint((x - first) / pitch), 0, n)
    return k.astype(np.intp), _box_cdf(x - (first + k * pitch), a, b)


def _fractional(c):
    return (c > 1e-6) & (c < 1 - 1e-6)


def _coverage(target: PlanarTarget, X, Y, jX, jY, need_paper: bool, need_ink: bool):
    """Paper and ink coverage of the boxes around (X, Y) (jX, jY: the (a, b) half-box extents
    of X and Y), and where the box holds a corner or a curved edge (to be supersampled).

    need_paper / need_ink False: the boxes are known to lie on paper / to hold no ink."""
    if need_paper:
        pw, ph = _paper_extent(target)
        step = np.array([0.0, 1.0, 0.0], dtype=X.dtype)
        mx, cx = _nearest_step(X, jX[0], jX[1], -pw / 2, pw, 1)
        my, cy = _nearest_step(Y, jY[0], jY[1], -ph / 2, ph, 1)
        paper = (step[mx] + (step[mx + 1] - step[mx]) * cx) * (
            step[my] + (step[my + 1] - step[my]) * cy
        )
        corner = _fractional(cx) & _fractional(cy)
    else:
        paper, corner = 1.0, np.zeros(X.shape, dtype=bool)
    if not need_ink:
        return paper, 0.0, corner
    if isinstance(target, Checkerboard):
        ink, ink_corner = _checker_ink(target, X, Y, jX, jY)
        return paper, np.minimum(ink, paper) if need_paper else ink, corner | ink_corner
    dx, dy = _nearest_dot(target, X, Y)
    ex, ey = X - dx, Y - dy
    r = np.maximum(np.hypot(ex, ey), 1e-12)
    nx, ny = ex / r, ey / r
    R = target.dot_radius
    ink = _box_cdf(R - r, nx * jX[0] + ny * jY[0], nx * jX[1] + ny * jY[1])
    # Sub-boxes see the dot's edge at other normals. All of them are wholly inked where the box
    # lies in the disc (r + reach <= R), and all are blank where it lies beyond R + h^2 / (2 R)
    # (h: a sub-box's reach), the most a sub-box's tangent line can cut into the disc; 2 %
    # more reach covers the projective bend across the box.
    reach = 1.02 * np.maximum(np.hypot(jX[0] + jX[1], jY[0] + jY[1]),
                              np.hypot(jX[0] - jX[1], jY[0] - jY[1]))  # fmt: skip
    curved = (r + reach > R) & (r - reach < R + reach * reach / (2 * R))
    return paper, np.minimum(ink, paper) if need_paper else ink, corner | curved


def _checker_ink(target: Checkerboard, X, Y, jX, jY):
    """Dark fraction: the mean of inside_x inside_y (1 + s_x s_y) / 2, s = +-1 per square,
    taken as a product of the two axes' box means; and where a box holds a corner."""
    inside, signed, fractional = [], [], []
    for coord, jac, n, e in (
        (X, jX, target.cols + 1, target.extent[0]),
        (Y, jY, target.rows + 1, target.extent[1]),
    ):
        m, c = _nearest_step(coord, jac[0], jac[1], -e / 2, target.square, n)
        box = np.concatenate([[0.0], np.ones(n), [0.0]]).astype(X.dtype)
        sign = np.concatenate([[0.0], (-1.0) ** np.arange(n), [0.0]]).astype(X.dtype)
        inside.append(box[m] + (box[m + 1] - box[m]) * c)
        signed.append(sign[m] + (sign[m + 1] - sign[m]) * c)
        fractional.append(_fractional(c))
    ink = (inside[0] * inside[1] + signed[0] * signed[1]) / 2
    return ink, fractional[0] & fractional[1]


def pose_homography(T_c_g: ArrayLike):
    """The inverse of the plane's homography H = [r1 r2 t] of a pose T_c_g (4, 4; None when
    the plane is seen edge-on) and whether the camera faces the printed side; InvalidInputError
    for a pose that is not a finite 4x4."""
    T = np.asarray(T_c_g, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInputError(f"T_c_g must be a finite 4x4 transform, got shape {T.shape}")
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


def _render_levels(camera, target, T_c_g, supersample: int, lighting: Lighting):
    """Grey levels (H, W) float32 of the sharp, evenly lit image, and the box (x0, y0, x1, y1)
    outside which it is uniform background."""
    rays = ray_grid(camera)
    h, w = rays.valid.shape
    levels = np.array([lighting.background, lighting.paper, lighting.ink], dtype=np.float32)
    out = np.full((h, w), lighting.background, dtype=np.float32)
    Hinv, front = pose_homography(T_c_g)
    if Hinv is None:
        return out, (0, 0, 0, 0)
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
    for border, at_border in (
        (np.s_[0, :], y0 == 0), (np.s_[-1, :], y1 == h), (np.s_[:, 0], x0 == 0),
        (np.s_[:, -1], x1 == w),
    ):  # fmt: skip
        if at_border:
            lo[border], hi[border] = _BACKGROUND, _INK
    region = cv2.LUT(labels, np.resize(levels, 256).astype(np.float32)).reshape(labels.shape)
    # A straight edge through a pixel's box leaves some of the 3x3 centres (whose hull holds
    # the box) on either side (a 4-neighbourhood would do for edges, not for corners). A pixel
    # whose 3x3 labels agree is covered by its label; the others are on an edge, and their
    # neighbours' labels say which coverage (paper, ink) can be fractional.
    edge = np.flatnonzero((lo != hi) | (hi >= _UNSURE))  # flat indices into the box
    lo_e, hi_e = lo.reshape(-1)[edge], hi.reshape(-1)[edge]
    ink_only = (lo_e >= _PAPER) & (hi_e <= _UNSURE)
    paper_only = hi_e == _PAPER
    pixel = (edge // (x1 - x0) + y0) * w + edge % (x1 - x0) + x0  # flat indices into the image
    flat_region = region.reshape(-1)
    for need_paper, need_ink, mask in (
        (False, True, ink_only),
        (True, False, paper_only),
        (True, True, ~(ink_only | paper_only)),
    ):
        if mask.any():
            flat_region[edge[mask]] = _edge_levels(
                rays, Hinv, target, pixel[mask], supersample, lighting,
                need_paper, need_ink and front,
            )  # fmt: skip
    out[y0:y1, x0:x1] = region
    return out, (x0, y0, x1, y1)


def _edge_levels(rays, Hinv, target, pixel, s: int, lighting: Lighting, *needs: bool):
    """Box-filtered grey level of the listed pixels (flat indices): exact coverage of the whole
    pixel by a straight edge, and s x s analytically covered sub-pixels where the pixel holds a
    corner or a curved edge."""
    levels, complex_ = _chunked_box_levels(rays, Hinv, target, pixel, 1, lighting, *needs)
    if s > 1 and complex_.any():
        levels[complex_], _ = _chunked_box_levels(
            rays, Hinv, target, pixel[complex_], s, lighting, *needs
        )
    return levels


def _chunked_box_levels(rays, Hinv, target, pixel, s: int, *args):
    """`_box_levels` in chunks of pixels whose (s * s, chunk) temporaries stay in the cache."""
    n = max(1, _CHUNK_SAMPLES // (s * s))
    parts = [_box_levels(rays, Hinv, target, pixel[i : i + n], s, *args)
             for i in range(0, pixel.size, n)]  # fmt: skip
    if not parts:
        return np.zeros(0, np.float32), np.zeros(0, bool)
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _box_levels(rays, Hinv, target, pixel, s: int, lighting: Lighting, *needs: bool):
    """Mean grey level of the s x s sub-boxes of the listed pixels (all sub-boxes at once,
    arrays (s * s, N)), and where a sub-box holds a corner or a curved edge."""
    xy = np.take(rays.xy.reshape(-1, 2), pixel, axis=0)
    jac = np.take(rays.jac.reshape(-1, 4), pixel, axis=0).astype(np.float64)
    # The pixel in the target plane: d(X, Y)/d(u, v) at its centre (the homography's Jacobian
    # chained with the ray's) spans its sub-boxes, each a fraction 1 / s of it wide.
    X, Y, wh, hit = _to_target(Hinv, xy[:, 0], xy[:, 1])
    dXx, dXy = (Hinv[0, 0] - X * Hinv[2, 0]) / wh, (Hinv[0, 1] - X * Hinv[2, 1]) / wh
    dYx, dYy = (Hinv[1, 0] - Y * Hinv[2, 0]) / wh, (Hinv[1, 1] - Y * Hinv[2, 1]) / wh
    # Coverage needs no more than float32: it resolves 1e-7 of the target (~1e-4 px).
    dX = [(dXx * jac[:, k] + dXy * jac[:, k + 2]).astype(np.float32) for k in (0, 1)]
    dY = [(dYx * jac[:, k] + dYy * jac[:, k + 2]).astype(np.float32) for k in (0, 1)]
    X, Y = X.astype(np.float32), Y.astype(np.float32)
    offsets = ((np.arange(s) + 0.5) / s - 0.5).astype(np.float32)
    ou, ov = np.tile(offsets, s)[:, None], np.repeat(offsets, s)[:, None]
    if s > 1:
        X, Y = X + dX[0] * ou + dX[1] * ov, Y + dY[0] * ou + dY[1] * ov
    half = np.float32(0.5 / s)
    paper, ink, corner = _coverage(
        target, X, Y, (half * dX[0], half * dX[1]), (half * dY[0], half * dY[1]), *needs
    )
    level = (lighting.paper - lighting.background) * paper - (lighting.paper - lighting.ink) * ink
    level = np.broadcast_to(level, X.shape)
    if s > 1:
        level, corner = level.mean(axis=0), corner.any(axis=0)
    total = np.where(hit & np.take(rays.valid.reshape(-1), pixel), level, 0.0)
    return (lighting.background + total).astype(np.float32), corner


@lru_cache(maxsize=8)
def _gain_field(width: int, height: int, vignetting: float, gx: float, gy: float):
    u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    du, dv = u - (width - 1) / 2, v - (height - 1) / 2
    r2 = (du * du + dv * dv) / (((width - 1) / 2) ** 2 + ((height - 1) / 2) ** 2)
    return ((1 + gx * du / width + gy * dv / height) * (1 - vignetting * r2)).astype(np.float32)


def render_target(
    camera: CameraModel,
    target: PlanarTarget,
    T_c_g: ArrayLike,
    *,
    supersample: int = 3,
    blur_sigma_px: float = 0.0,
    noise_std: float = 0.0,
    lighting: Lighting | None = None,
    rng: np.random.Generator | None = None,
    point_samples: int = 0,
) -> NDArray[np.uint8]:
    """Render `target` posed at T_c_g (4, 4; target frame to camera, metres) as seen by `camera`.

    Returns a uint8 BGR image (H, W, 3) of `camera.image_size`. Edge pixels are box filtered
    from supersample x supersample analytically covered sub-pixels (see the module docstring);
    `blur_sigma_px` is the std in pixels of a Gaussian blur (defocus), `noise_std` the std in
    grey levels of additive Gaussian pixel noise drawn from `rng` (default: seeded with 0), and
    `lighting` the grey levels and gain field (default `Lighting()`, even lighting).
    point_samples n > 0: aliased, each pixel the mean of n x n point samples (module docstring;
    `supersample` is then unused).
    """
    check_options(supersample, blur_sigma_px, noise_std)
    if point_samples < 0:
        raise InvalidInputError(f"point_samples must be >= 0, got {point_samples}")
    seed = _noise_seed(noise_std, rng if rng is not None else np.random.default_rng(0))
    return _render(camera, target, T_c_g, int(supersample), blur_sigma_px, noise_std,
                   lighting or Lighting(), seed, int(point_samples))  # fmt: skip


def render_stereo_pair(
    camera_l: CameraModel,
    camera_r: CameraModel,
    T_l_g: ArrayLike,
    T_r_g: ArrayLike,
    target: PlanarTarget,
    *,
    supersample: int = 3,
    blur_sigma_px: float = 0.0,
    noise_std: float = 0.0,
    lighting: Lighting | None = None,
    rng: np.random.Generator | None = None,
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Render the left and right images of one target pose; options as `render_target`.

    T_l_g, T_r_g: (4, 4) target frame to each camera. With one `rng` the left image's noise is
    drawn first, so a seeded pair is reproducible (and equals two `render_target` calls). The
    right image renders in a second thread (numpy and OpenCV release the GIL).
    """
    check_options(supersample, blur_sigma_px, noise_std)
    rng = rng if rng is not None else np.random.default_rng(0)
    seeds = [_noise_seed(noise_std, rng) for _ in range(2)]
    common = (int(supersample), blur_sigma_px, noise_std, lighting or Lighting())
    with ThreadPoolExecutor(max_workers=1) as pool:
        right = pool.submit(_render, camera_r, target, T_r_g, *common, seeds[1])
        left = _render(camera_l, target, T_l_g, *common, seeds[0])
        return left, right.result()


def check_options(supersample: int, blur_sigma_px: float, noise_std: float) -> None:
    """InvalidInputError for a supersampling below 1 or a negative blur or noise."""
    if supersample < 1:
        raise InvalidInputError(f"supersample must be >= 1, got {supersample}")
    if blur_sigma_px < 0 or noise_std < 0:
        raise InvalidInputError("blur_sigma_px and noise_std must be >= 0")


def _noise_seed(noise_std: float, rng: np.random.Generator) -> int | None:
    return int(rng.integers(2**31 - 1)) if noise_std > 0 else None


def _point_sampled_levels(camera: CameraModel, target: PlanarTarget, T_c_g, n: int,
                          lighting: Lighting) -> NDArray[np.float32]:  # fmt: skip
    """Grey levels (H, W) float32: each pixel the mean of n x n point samples of the sharp
    pattern, at the pixel centres of the camera n times finer (u' = n (u + 0.5) - 0.5)."""
    w, h = camera.image_size
    S = np.array([[n, 0, (n - 1) / 2], [0, n, (n - 1) / 2], [0, 0, 1]], dtype=np.float64)
    rays = ray_grid(CameraModel(S @ camera.K, camera.dist, (n * w, n * h)))
    Hinv, front = pose_homography(T_c_g)
    if Hinv is None:
        return np.full((h, w), lighting.background, dtype=np.float32)
    labels = _point_labels(target, rays.xy32, Hinv, front)
    labels[~_to_target(Hinv, rays.xy[..., 0], rays.xy[..., 1])[3] | ~rays.valid] = _BACKGROUND
    levels = np.array([lighting.background, lighting.paper, lighting.ink], dtype=np.float32)
    fine = levels[np.minimum(labels, _INK)]  # a checkerboard's texture holds no unsure labels
    return fine.reshape(h, n, w, n).mean(axis=(1, 3), dtype=np.float32)


def _render(camera, target, T_c_g, supersample: int, blur_sigma_px: float, noise_std: float,
            lighting: Lighting, seed: int | None, point_samples: int = 0
            ) -> NDArray[np.uint8]:  # fmt: skip
    if point_samples:
        img = _point_sampled_levels(camera, target, T_c_g, point_samples, lighting)
        x0, y0, (x1, y1) = 0, 0, camera.image_size
    else:
        img, (x0, y0, x1, y1) = _render_levels(camera, target, T_c_g, supersample, lighting)
    h, w = img.shape
    if lighting.vignetting or any(lighting.gradient):
        img *= _gain_field(w, h, float(lighting.vignetting), *map(float, lighting.gradient))
        x0, y0, x1, y1 = 0, 0, w, h
    if blur_sigma_px > 0:
        # Outside the target's box the image is uniform, which the blur keeps: blur the box and
        # a rim wider than the kernel (OpenCV's reaches 4 sigma for float images).
        r = int(np.ceil(4 * blur_sigma_px)) + 2
        box = np.s_[max(0, y0 - r) : y1 + r, max(0, x0 - r) : x1 + r]
        img[box] = cv2.GaussianBlur(img[box], (0, 0), blur_sigma_px,
                                    borderType=cv2.BORDER_REPLICATE)  # fmt: skip
    if seed is not None:
        # OpenCV's generator (per thread), seeded from rng, is four times faster than numpy's.
        noise = np.empty_like(img)
        cv2.setRNGSeed(seed)
        cv2.randn(noise, 0.0, float(noise_std))  # type: ignore[call-overload]  # stubs want arrays
        img += noise
    np.add(img, 0.5, out=img)
    grey = np.clip(img, 0, 255, out=img).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
