"""Camera intrinsics from views of a planar target: Zhang's closed form, then bundle adjustment.

What is estimated from what: from M views of a planar target (object points (N_j, 3) with z = 0
in the target frame w, their detected pixels (N_j, 2)), the camera matrix K (fx, fy, cx, cy;
zero skew), the lens distortion (OpenCV's k1, k2, p1, p2, k3[, k4, k5, k6], a chosen subset
free) and every view's pose T_c_g.

1. Initial estimate (seed 000 §3.1, `vision.intrinsics.zhang`): per view a normalised-DLT homography
   (Eq. 3-4); the closed form for D = K^-T K^-1 from 2M linear equations (Eq. 6-7), K by
   Cholesky (Eq. 8); each view's R, t from K^-1 H (Eq. 9). Pixels are first scaled to about
   [-1, 1] so that the 2M x 6 system is well conditioned. When the closed form is not positive
   definite (nearly degenerate view sets) OpenCV's `initCameraMatrix2D` (principal point at
   the centre) is used.
2. Refinement (`vision.intrinsics.bundle`): Levenberg-Marquardt on the reprojection residuals
   r = project(K, dist, T_c_w_j, X_i) - u_ij over the state (fx, fy, cx, cy, free distortion;
   rvec_j, tvec_j for every view). The Jacobian is block-sparse (each view's rows touch its
   own 6 pose columns and the shared intrinsics), so each step solves the normal equations
   through the Schur complement on the intrinsics: S = U - sum_j W_j V_j^-1 W_j^T. Derivatives
   are `cv2.projectPoints`' analytic ones. Chosen over `cv2.calibrateCamera` seeded from step
   1 by measurement (50 views, 0.2 px noise): both reach the same minimum (fx equal to 1e-4
   px), this one in 32 ms against 58 ms.
3. Evidence: per-view RMS (OpenCV's RMS: sqrt of the mean squared point distance); outlier
   views (RMS > 3x the median and 0.1 px above it) rejected one at a time with the reason; the
   distortion model chosen from AUTO_LADDER by Akaike's criterion on a Wald statistic of the
   richest model's fit (distortion="auto", see `_select_model`); the parameter covariance
   sigma^2 S^-1 with sigma^2 = sum r^2 / (2N - n_parameters) (the Cramér-Rao form; it agrees
   with `calibrateCameraExtended`'s std).
   DegenerateDataError for fewer than 3 usable views, and when the covariance shows f or the
   principal point undetermined (all views facing the camera squarely), after one restart from
   OpenCV's `initCameraMatrix2D` (principal point at the centre): with few views the bundle
   started from the closed form can slide down a valley to a principal point far off the
   image, where the restart finds the determined minimum.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from calbench.errors import DegenerateDataError, InvalidInputError, SolverError
from calbench.geometry import so3
from calbench.geometry.se3 import from_rotvec_t, rotation_angle, to_rotvec_t
from calbench.vision.camera import CameraModel
from calbench.vision.intrinsics.bundle import (
    BundleState,
    NormalEquations,
    intrinsic_vector,
    levenberg_marquardt,
    reprojection_residuals,
    schur_complement,
    total_cost,
)
from calbench.vision.intrinsics.zhang import homography_dlt as homography_dlt
from calbench.vision.intrinsics.zhang import initial_estimate
from calbench.vision.intrinsics.zhang import pose_from_homography as pose_from_homography
from calbench.vision.intrinsics.zhang import zhang_closed_form as zhang_closed_form

DISTORTION_MODELS: dict[str, tuple[int, ...]] = {
    "none": (),
    "k1": (0,),
    "k1k2": (0, 1),
    "k1k2p1p2": (0, 1, 2, 3),
    "k1k2p1p2k3": (0, 1, 2, 3, 4),
    "rational": (0, 1, 2, 3, 4, 5, 6, 7),
}
"""Free distortion coefficients (indices in OpenCV's order k1 k2 p1 p2 k3 k4 k5 k6) by name."""

AUTO_LADDER = ("k1k2p1p2", "k1k2p1p2k3")
"""Nested models distortion="auto" chooses from. Tangential terms stay free as in OpenCV's
default: dropping them when small but real biased f by 10 % of its std on 8-view sets."""

AUTO_PENALTY = 2.0
"""Akaike's penalty per coefficient: a richer model is kept when the Wald statistic of its
extra coefficients exceeds AUTO_PENALTY x their number."""

DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
MIN_VIEWS = 3


@dataclass(frozen=True)
class IntrinsicsResult:
    """The calibrated camera and its evidence.

    camera: K, dist (5 or 8 coefficients), image_size. T_c_g: one (4, 4) pose per used view
    (target frame w to camera, metres). used: indices of the input views that were used, in
    the order of T_c_g; rejected: (index, reason) for the others. per_view_rms: (M,) pixels;
    rms_px: over all used points. std: "fx", "fy", "cx", "cy" in pixels and "dist" (one per
    coefficient of camera.dist, 0.0 for held-fixed ones). residuals: per used view (N_j, 2)
    pixels, projected minus observed. covariance: of the free intrinsic parameters, named in
    parameter_names. model_selection: (model, Wald statistic, threshold) per model
    tried by distortion="auto".
    """

    camera: CameraModel
    T_c_g: tuple[NDArray[np.float64], ...]
    used: tuple[int, ...]
    rejected: tuple[tuple[int, str], ...]
    per_view_rms: NDArray[np.float64]
    rms_px: float
    std: dict[str, object]
    distortion_model: str
    residuals: tuple[NDArray[np.float64], ...] = ()
    covariance: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    parameter_names: tuple[str, ...] = ()
    iterations: int = 0
    model_selection: tuple[tuple[str, float, float], ...] = ()


def _check_views(
    object_points: Sequence[ArrayLike], image_points: Sequence[ArrayLike]
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    if len(object_points) != len(image_points):
        raise InvalidInputError(
            f"got {len(object_points)} object-point views but {len(image_points)} image-point views"
        )
    objs, imgs = [], []
    for j, (o, u) in enumerate(zip(object_points, image_points, strict=True)):
        o = np.asarray(o, dtype=np.float64).reshape(-1, 3)
        u = np.asarray(u, dtype=np.float64).reshape(-1, 2)
        if len(o) != len(u):
            raise InvalidInputError(f"view {j}: {len(o)} object points but {len(u)} image points")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(u))):
            raise InvalidInputError(f"view {j}: points contain NaN or infinite values")
        if len(o) and np.abs(o[:, 2]).max() > 1e-9 * max(1.0, np.abs(o).max()):
            raise InvalidInputError(f"view {j}: object points must be planar (z = 0)")
        objs.append(o)
        imgs.append(u)
    return objs, imgs


@dataclass
class _Fit:
    model: str
    free: tuple[int, ...]
    state: BundleState
    residuals: list[NDArray[np.float64]]
    blocks: NormalEquations
    iterations: int

    @property
    def cost(self) -> float:
        return total_cost(self.residuals)

    @property
    def n_obs(self) -> int:
        return sum(len(r) for r in self.residuals)

    @property
    def n_params(self) -> int:
        return 4 + len(self.free) + 6 * len(self.residuals)

    @property
    def sigma2(self) -> float:
        return self.cost / max(self.n_obs - self.n_params, 1)

    def per_view_rms(self) -> NDArray[np.float64]:
        return np.array([np.sqrt(2.0 * float(r @ r) / len(r)) for r in self.residuals])

    def unit_covariance(self) -> NDArray[np.float64]:
        """(J^T J)^-1 on the intrinsics (the covariance per unit pixel variance)."""
        S = schur_complement(self.blocks, 0.0)[0]
        d = 1.0 / np.sqrt(np.maximum(np.diag(S), 1e-300))
        try:
            inv = np.linalg.inv(S * np.outer(d, d))
        except np.linalg.LinAlgError:
            return np.full_like(S, np.inf)
        return inv * np.outer(d, d)


def _fit(objs, imgs, st: BundleState, model: str, max_iterations: int) -> _Fit:
    free = DISTORTION_MODELS[model]
    st = st.copy()
    fixed = [i for i in range(len(st.dist)) if i not in free]
    st.dist[fixed] = 0.0
    st, res, blocks, it = levenberg_marquardt(objs, imgs, st, free, max_iterations)
    if not (np.all(np.isfinite(st.K)) and np.all(np.isfinite(st.dist))):
        raise SolverError("intrinsics refinement diverged (non-finite parameters)")
    return _Fit(model, free, st, res, blocks, it)


def _select_model(objs, imgs, st: BundleState, models: Sequence[str], max_iterations: int):
    """Fit the richest model of a nested ladder; keep the simplest model whose left-out
    coefficients are jointly insignificant in that fit, and refit it.

    The statistic is the Wald statistic W = theta_s^T C_s^-1 theta_s of the left-out
    coefficients theta_s (C_s their block of the richest fit's covariance); they are dropped
    when W <= AUTO_PENALTY x len(theta_s) (Akaike's criterion). This threshold also minimises
    the mean squared error of every intrinsic: dropping a coefficient of true value theta
    biases fx by theta Cov(fx, k)/Var(k) and saves Cov(fx, k)^2/Var(k) of variance, so it pays
    while theta^2/Var(k) < 1, and W - 1 is the unbiased estimate of theta^2/Var(k). One fit,
    instead of one per model. Returns (chosen fit, richest fit, (model, statistic, threshold)
    per model).
    """
    richest = _fit(objs, imgs, st, models[-1], max_iterations)
    if len(models) == 1:
        return richest, richest, ()
    cov = richest.unit_covariance() * richest.sigma2
    theta = intrinsic_vector(richest.state, richest.free)
    table, chosen_model = [], models[-1]
    for model in models:
        left_out = [4 + k for k, i in enumerate(richest.free) if i not in DISTORTION_MODELS[model]]
        stat, limit = 0.0, 0.0
        if left_out:
            sub = theta[left_out]
            # pinv: a singular block (unobservable coefficients) counts as insignificant.
            stat = float(sub @ np.linalg.pinv(cov[np.ix_(left_out, left_out)]) @ sub)
            limit = AUTO_PENALTY * len(left_out)
        table.append((model, stat, limit))
        if stat <= limit and chosen_model == models[-1]:
            chosen_model = model
    if chosen_model == models[-1]:
        return richest, richest, tuple(table)
    return _fit(objs, imgs, richest.state, chosen_model, max_iterations), richest, tuple(table)


def _check_observable(fit: _Fit, image_size: tuple[int, int]) -> NDArray[np.float64]:
    """Unit covariance of the intrinsics; DegenerateDataError when the focal lengths or the
    principal point are not determined (views that all face the camera squarely: f trades
    against the distance and the principal point against the translation).

    The std is judged at the larger of the fit's noise and 0.1 px, so that noise-free data
    cannot hide a singular problem: limits 5 % of f, and 5 % of the image size.
    """
    cov = fit.unit_covariance()
    sigma = max(np.sqrt(fit.sigma2), 0.1)
    std = np.sqrt(np.abs(np.diag(cov)[:4])) * sigma
    K = fit.state.K
    rel_f = std[:2] / np.array([K[0, 0], K[1, 1]])
    pp = std[2:4]
    if np.all(np.isfinite(std)) and rel_f.max() < 0.05 and pp.max() < 0.05 * max(image_size):
        return cov
    tilt = max(np.degrees(rotation_angle(_tilt_rotation(rv))) for rv in fit.state.rvecs)
    what = "focal length" if rel_f.max() >= 0.05 else "principal point"
    how = "the board faces the camera squarely in all of them" if tilt < 10 else "too few"
    raise DegenerateDataError(
        f"the {what} is not determined by these views (std of f {100 * rel_f.max():.0f} %, of "
        f"the principal point {pp.max():.0f} px): {how} (largest tilt {tilt:.1f} deg); add "
        "views with the board tilted 20-45 deg about different axes"
    )


def _tilt_rotation(rvec: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation taking the optical axis to the board normal (its tilt, without the spin)."""
    n = so3.exp(rvec)[:, 2]
    z = np.array([0.0, 0.0, 1.0 if n[2] >= 0 else -1.0])
    axis = np.cross(z, n)
    angle = np.arctan2(np.linalg.norm(axis), abs(n[2]))
    return so3.exp(axis / max(np.linalg.norm(axis), 1e-300) * angle)


def _outlier(fit: _Fit, factor: float) -> tuple[int, str] | None:
    rms = fit.per_view_rms()
    med = float(np.median(rms))
    worst = int(np.argmax(rms))
    if rms[worst] > factor * med and rms[worst] - med > 0.1:
        return worst, (
            f"per-view RMS {rms[worst]:.2f} px is {rms[worst] / med:.1f}x the median "
            f"{med:.2f} px of the views"
        )
    return None


def calibrate_intrinsics(
    object_points: Sequence[ArrayLike],
    image_points: Sequence[ArrayLike],
    image_size: tuple[int, int],
    *,
    distortion: str = "auto",
    initial: CameraModel | None = None,
    reject_outliers: bool = True,
    outlier_factor: float = 3.0,
    max_iterations: int = 100,
) -> IntrinsicsResult:
    """Calibrate one camera from M views of a planar target (module docstring, seed 000 §3.1).

    object_points: per view (N_j, 3) metres in the target frame (z = 0); image_points: per view
    (N_j, 2) pixels; image_size: (width, height). distortion: "auto" (the richest of
    AUTO_LADDER the data support) or a key of DISTORTION_MODELS ("rational" for k1-k6).
    initial: a starting camera instead of Zhang's closed form. Views with fewer than 4 points
    are skipped; with reject_outliers, views whose RMS exceeds outlier_factor x the median are
    rejected one at a time. Raises DegenerateDataError for fewer than 3 usable views or an
    unobservable principal point.
    """
    objs, imgs = _check_views(object_points, image_points)
    w, h = int(image_size[0]), int(image_size[1])
    if w <= 0 or h <= 0:
        raise InvalidInputError(f"image_size must be (width, height) > 0, got {image_size}")
    if distortion != "auto" and distortion not in DISTORTION_MODELS:
        raise InvalidInputError(
            f"unknown distortion model {distortion!r}; use 'auto' or one of "
            f"{', '.join(DISTORTION_MODELS)}"
        )
    models = AUTO_LADDER if distortion == "auto" else (distortion,)
    rejected: list[tuple[int, str]] = []
    keep = []
    for j, o in enumerate(objs):
        if len(o) < 4:
            rejected.append((j, f"only {len(o)} points; a view needs at least 4"))
        else:
            keep.append(j)

    def require_views() -> None:
        if len(keep) < MIN_VIEWS:
            raise DegenerateDataError(
                f"intrinsic calibration needs at least {MIN_VIEWS} usable views of the target, "
                f"got {len(keep)}"
            )

    require_views()
    n_dist = 8 if "rational" in models else 5
    sel_o, sel_u = [objs[j] for j in keep], [imgs[j] for j in keep]
    K0, rvecs, tvecs = initial_estimate(sel_o, sel_u, (w, h))
    dist0 = np.zeros(n_dist)
    if initial is not None:
        K0 = initial.K.copy()
        dist0[: min(n_dist, len(initial.dist))] = initial.dist[:n_dist]
        rvecs, tvecs = _poses_for(sel_o, sel_u, K0, dist0)
    st = BundleState(K0, dist0, rvecs, tvecs)
    while True:
        sel_o, sel_u = [objs[j] for j in keep], [imgs[j] for j in keep]
        chosen, richest, table = _select_model(sel_o, sel_u, st, models, max_iterations)
        bad = _outlier(richest, outlier_factor) if reject_outliers else None
        if bad is None or len(keep) <= MIN_VIEWS:
            break
        rejected.append((keep[bad[0]], bad[1]))
        del keep[bad[0]]
        st = chosen.state.copy()
        del st.rvecs[bad[0]], st.tvecs[bad[0]]
    try:
        return _result(chosen, table, keep, rejected, (w, h))
    except DegenerateDataError:
        if initial is not None:
            raise
        # Few views can leave a valley in which the bundle, started from Zhang's closed form,
        # slides to a principal point far off the image (OpenCV's four ChArUco tutorial
        # photos: cy = -104 px). Started again from OpenCV's initCameraMatrix2D (principal
        # point at the centre) it may find a determined minimum; if not, the first refusal
        # stands.
        start = _centred_start(objs, imgs, (w, h), keep)
        if start is None:
            raise
        try:
            return calibrate_intrinsics(
                object_points, image_points, image_size, distortion=distortion, initial=start,
                reject_outliers=reject_outliers, outlier_factor=outlier_factor,
                max_iterations=max_iterations,
            )  # fmt: skip
        except DegenerateDataError:
            pass
        raise


def _centred_start(objs, imgs, size: tuple[int, int], keep) -> CameraModel | None:
    """OpenCV's initCameraMatrix2D camera (principal point at the centre, no distortion) from
    the kept views, or None when it has no finite focal length."""
    obj32 = [objs[j].astype(np.float32) for j in keep]
    img32 = [imgs[j].astype(np.float32) for j in keep]
    K = np.asarray(cv2.initCameraMatrix2D(obj32, img32, size), dtype=np.float64)
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
        return None
    return CameraModel(K, np.zeros(5), size)


def _poses_for(objs, imgs, K, dist):
    rvecs, tvecs = [], []
    for o, u in zip(objs, imgs, strict=True):
        ok, rv, tv = cv2.solvePnP(o, u, K, dist)
        if not ok:
            raise DegenerateDataError("could not find a view's pose from the initial camera")
        rvecs.append(rv.ravel())
        tvecs.append(tv.ravel())
    return rvecs, tvecs


def _result(fit: _Fit, table, keep, rejected, image_size) -> IntrinsicsResult:
    cov_unit = _check_observable(fit, image_size)
    cov = cov_unit * fit.sigma2
    std_all = np.sqrt(np.abs(np.diag(cov)))
    st = fit.state
    dist_std = np.zeros(len(st.dist))
    dist_std[list(fit.free)] = std_all[4:]
    std: dict[str, object] = {k: float(std_all[i]) for i, k in enumerate(("fx", "fy", "cx", "cy"))}
    std["dist"] = [float(s) for s in dist_std]
    T_c_g = tuple(from_rotvec_t(np.array(st.rvecs), np.array(st.tvecs)))
    n_points = fit.n_obs // 2
    return IntrinsicsResult(
        camera=CameraModel(st.K.copy(), st.dist.copy(), image_size),
        T_c_g=T_c_g,
        used=tuple(keep),
        rejected=tuple(sorted(rejected)),
        per_view_rms=fit.per_view_rms(),
        rms_px=float(np.sqrt(fit.cost / n_points)),
        std=std,
        distortion_model=fit.model,
        residuals=tuple(r.reshape(-1, 2) for r in fit.residuals),
        covariance=cov,
        parameter_names=("fx", "fy", "cx", "cy") + tuple(DIST_NAMES[i] for i in fit.free),
        iterations=fit.iterations,
        model_selection=table,
    )


def intrinsic_information(
    camera: CameraModel,
    T_c_g: Sequence[ArrayLike],
    object_points: Sequence[ArrayLike],
    *,
    distortion: str = "k1k2p1p2k3",
) -> NDArray[np.float64]:
    """J^T J at unit pixel noise on (fx, fy, cx, cy, free distortion), marginal over the views'
    poses (the Schur complement of the bundle's normal equations, m x m), at the given camera
    and view poses (T_c_g (4, 4) per view, object points (N_j, 3) metres) for the free
    coefficients of `distortion` (a key of DISTORTION_MODELS). A sum over the views: each
    view's pose only couples to its own rows."""
    free = DISTORTION_MODELS[distortion]
    n_dist = 8 if max(free, default=0) >= 5 else 5
    dist = np.zeros(n_dist)
    dist[: min(n_dist, len(camera.dist))] = camera.dist[:n_dist]
    poses = [np.asarray(T, dtype=np.float64) for T in T_c_g]
    rvecs, tvecs = to_rotvec_t(np.array(poses))
    st = BundleState(camera.K.copy(), dist, list(rvecs), list(tvecs))
    objs = [np.asarray(o, dtype=np.float64).reshape(-1, 3) for o in object_points]
    imgs = [np.zeros((len(o), 2)) for o in objs]
    _, blocks = reprojection_residuals(objs, imgs, st, free)
    S: NDArray[np.float64] = schur_complement(blocks, 0.0)[0]
    return S


def cramer_rao_covariance(
    camera: CameraModel,
    T_c_g: Sequence[ArrayLike],
    object_points: Sequence[ArrayLike],
    *,
    distortion: str = "k1k2p1p2k3",
    pixel_std: float = 1.0,
) -> NDArray[np.float64]:
    """The Cramér-Rao floor pixel_std^2 (J^T J)^-1 on (fx, fy, cx, cy, free distortion).

    At the given camera and view poses (T_c_g (4, 4) per view, object points (N_j, 3) metres),
    for the free coefficients of `distortion` (a key of DISTORTION_MODELS), with the poses
    estimated too (the intrinsic block of the inverse of the full information matrix). No
    method can estimate the intrinsics with less variance from such views at that pixel noise.
    """
    S = intrinsic_information(camera, T_c_g, object_points, distortion=distortion)
    return np.asarray(pixel_std**2 * np.linalg.inv(S), dtype=np.float64)
