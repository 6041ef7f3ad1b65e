"""Solvers of the kinematic least-squares problem: LM, the seed's Gauss-Newton and Nelder-Mead.

State vector x: one value per free group (a parameter or a tie group) of the Layout, the
deltas from the start; candidate deltas are G @ x. Residual: r_i = sqrt(w_i) (p_i(x) - y_i),
(3N,) metres, cost 1/2 sum rho(r^2). Jacobian: the Layout's analytic chain rule, times G.
- "lm": scipy.optimize.least_squares, Levenberg-Marquardt ('lm', or 'trf' for robust losses),
  analytic Jacobian, x_scale="jac".
- "lm-fd": the same with 2-point finite differences (a baseline for the benchmark).
- "gauss-newton": seed 000 Eq. 24: dx = (A^T A)^-1 A^T dQ, x += dx, until the step is small.
- "nelder-mead": seed 001: the simplex method on the sum of distances sum_i sqrt(w_i) |p_i - y_i|.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from calbench.errors import SolverError
from calbench.robot.dh import DHChain
from calbench.solve.kinematic_model import Layout, State

METHODS = ("lm", "lm-fd", "gauss-newton", "nelder-mead")
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
INFEASIBLE = 1e3  # m: the residual of a sample the model cannot place (a trial step too far)


class Problem:
    """The residual and Jacobian of a Layout restricted to free groups G (C, F).

    When only joint offsets of a DH arm are free (the 'offsets' variant, open chain), an
    offset is a shift of the joint reading: the residual then needs no new model, and one
    sweep gives the points and the joint Jacobian (the offsets' columns).
    """

    def __init__(self, layout: Layout, G: NDArray[np.float64]) -> None:
        self.layout = layout
        self.G = G
        ds = layout.dataset
        self.sqrt_w = np.sqrt(ds.weights)
        self.y = ds.points
        self._x: NDArray[np.float64] | None = None
        self._state: State | None = None
        self.S = self._joint_shift_map()
        self._robot = layout.dataset.robot
        self._joints = layout.dataset.joints
        self._jac_x: NDArray[np.float64] | None = None
        self._jac = np.zeros((0, 0))
        self._res_x: NDArray[np.float64] | None = None
        self._res = np.zeros(0)
        self.n_residuals = 0  # evaluations of the model (cache hits not counted)

    def _joint_shift_map(self) -> NDArray[np.float64] | None:
        """(n_joints, F) joint shifts per free value, or None when the fast path is unsafe."""
        layout, ds = self.layout, self.layout.dataset
        if ds.camera_chain is not None or not isinstance(ds.robot, DHChain):
            return None
        offsets = ds.robot.offset_parameter_indices
        where = {int(k): pos for pos, k in enumerate(layout.arm_index)}
        rows = [layout.arm_slot + where[int(k)] for k in offsets]
        used = np.flatnonzero(np.any(self.G != 0.0, axis=1))
        if used.size == 0 or not set(used.tolist()) <= set(rows):
            return None
        return self.G[rows]

    def state(self, x: NDArray[np.float64]) -> State:
        """The models and base pose at free values x (F,), cached for the last x."""
        if self._x is None or not np.array_equal(x, self._x):
            self._state = self.layout.state(self.G @ x)
            self._x = x.copy()
        assert self._state is not None
        return self._state

    def restricted(self, kept: NDArray[np.int64]) -> Problem:
        """The problem on the free groups `kept`, reusing what is known at x = 0."""
        out = Problem(self.layout, self.G[:, kept])
        if self._jac_x is not None and not np.any(self._jac_x):
            out._jac, out._jac_x = self._jac[:, kept], np.zeros(kept.size)
        if self._res_x is not None and not np.any(self._res_x):
            out._res, out._res_x = self._res, np.zeros(kept.size)
        return out

    def residual(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """sqrt(w_i) (p_i(x) - y_i) stacked, (3N,) m; INFEASIBLE where no point exists."""
        if self._res_x is not None and np.array_equal(x, self._res_x):
            return self._res
        self.n_residuals += 1
        if self.S is not None:
            # one sweep gives the points and the Jacobian, which LM asks for at the same x
            robot = self._robot
            assert isinstance(robot, DHChain)
            p_b, Jq = robot.tool_points_and_jacobian_joints(self._joints + self.S @ x)
            T = self.layout.T0
            p = p_b @ T[:3, :3].T + T[:3, 3]
            J = (T[:3, :3] @ Jq) @ self.S
            self._jac = (J * self.sqrt_w[:, None, None]).reshape(-1, self.G.shape[1])
            self._jac_x = x.copy()
        else:
            p = self.layout.predict(self.state(x))
        r = ((p - self.y) * self.sqrt_w[:, None]).ravel()
        self._res = np.where(np.isfinite(r), r, INFEASIBLE)
        self._res_x = x.copy()
        return self._res

    def jacobian(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """d residual / d x, (3N, F), analytic (the Layout's chain rule, or joint shifts)."""
        if self._jac_x is not None and np.array_equal(x, self._jac_x):
            return self._jac
        if self.S is not None:
            self.residual(x)
            return self._jac
        J = self.layout.jacobian(self.state(x)) @ self.G
        self._jac = (J * self.sqrt_w[:, None, None]).reshape(-1, self.G.shape[1])
        self._jac_x = x.copy()
        return self._jac


@dataclass(frozen=True)
class Solution:
    x: NDArray[np.float64]
    evaluations: int
    iterations: int
    f_scale: float | None


def solve(
    problem: Problem,
    *,
    method: str,
    loss: str,
    f_scale: float | None,
    max_evaluations: int | None,
) -> Solution:
    """Minimise the problem from x = 0 by `method`; see the module docstring.

    Solution.evaluations counts the model evaluations (finite differences included)."""
    start = problem.n_residuals
    sol = _solve(problem, method=method, loss=loss, f_scale=f_scale,
                 max_evaluations=max_evaluations)
    return replace(sol, evaluations=problem.n_residuals - start)


def _solve(problem: Problem, *, method: str, loss: str, f_scale: float | None,
           max_evaluations: int | None) -> Solution:
    x0 = np.zeros(problem.G.shape[1])
    if x0.size == 0:
        return Solution(x0, 0, 0, None)
    if method == "nelder-mead":
        return _nelder_mead(problem, x0, max_evaluations)
    if method == "gauss-newton":
        return _gauss_newton(problem, x0, max_evaluations or 50)
    jac = problem.jacobian if method == "lm" else "2-point"
    if loss == "linear":
        res = least_squares(problem.residual, x0, jac=jac, method="lm", x_scale="jac",
                            max_nfev=max_evaluations)
        return _checked(res, None)
    # A robust loss needs 'trf'; start it from the linear fit and scale it from its residuals.
    lin = least_squares(problem.residual, x0, jac=jac, method="lm", x_scale="jac",
                        max_nfev=max_evaluations)
    if f_scale is None:
        r = lin.fun.reshape(-1, 3)
        f_scale = max(2.5 * 1.4826 * float(np.median(np.abs(r - np.median(r, axis=0)))), 1e-9)
    res = least_squares(problem.residual, lin.x, jac=jac, method="trf", x_scale="jac",
                        loss=loss, f_scale=f_scale, max_nfev=max_evaluations)
    return _checked(res, f_scale)


def _checked(res: object, f_scale: float | None) -> Solution:
    if not np.all(np.isfinite(res.x)):  # type: ignore[attr-defined]
        raise SolverError(f"least squares failed: {res.message}")  # type: ignore[attr-defined]
    njev = res.njev if res.njev is not None else res.nfev  # type: ignore[attr-defined]
    return Solution(res.x, int(res.nfev), int(njev), f_scale)  # type: ignore[attr-defined]


def _gauss_newton(problem: Problem, x0: NDArray[np.float64], max_iter: int) -> Solution:
    x = x0.copy()
    for it in range(1, max_iter + 1):
        A = problem.jacobian(x)
        dQ = -problem.residual(x)
        dx = np.linalg.lstsq(A, dQ, rcond=None)[0]  # Eq. 24b, without forming (A^T A)^-1
        x = x + dx  # Eq. 24c
        if not np.all(np.isfinite(x)) or np.any(problem.residual(x) == INFEASIBLE):
            raise SolverError("Gauss-Newton diverged (seed 000 Eq. 24): use method 'lm'")
        if np.linalg.norm(dx) <= 1e-10 * (1.0 + np.linalg.norm(x)):
            return Solution(x, it, it, None)
    return Solution(x, max_iter, max_iter, None)


def _nelder_mead(problem: Problem, x0: NDArray[np.float64], max_evaluations: int | None
                 ) -> Solution:
    def sum_of_distances(x: NDArray[np.float64]) -> float:
        return float(np.sum(np.linalg.norm(problem.residual(x).reshape(-1, 3), axis=1)))

    # Simplex edges of about 1 mm / 1 mrad: deltas start at zero, where scipy's default
    # (5 % of each coordinate) would give a degenerate simplex.
    simplex = np.vstack([x0, x0 + 1e-3 * np.eye(x0.size)])
    options = {"initial_simplex": simplex, "xatol": 1e-9, "fatol": 1e-12}
    if max_evaluations is not None:
        options |= {"maxfev": max_evaluations, "maxiter": max_evaluations}
    res = minimize(sum_of_distances, x0, method="Nelder-Mead", options=options)
    return Solution(res.x, int(res.nfev), int(res.nit), None)


def covariance(problem: Problem, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """sigma^2 (J^T J)^-1 of the free values (F, F), sigma^2 from the residuals at x."""
    J = problem.jacobian(x)
    r = problem.residual(x)
    dof = max(r.size - J.shape[1], 1)
    sigma2 = float(r @ r) / dof
    return sigma2 * np.linalg.pinv(J.T @ J)
