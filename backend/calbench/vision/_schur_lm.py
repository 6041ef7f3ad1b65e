"""Levenberg-Marquardt through the Schur complement, for problems with one shared block.

The unknowns split into a shared block a (m,) (intrinsics, the stereo rig) and M per-view pose
blocks b_j (6,); each view's residual rows touch only a and its own b_j, so J^T J has the
arrow shape [[U, W_1 .. W_M], [W_j^T, V_j (block diagonal)]]. Each step eliminates the pose
blocks view by view and solves the reduced system S da = -(g_a - sum_j W_j V_j^-1 g_b_j) with
S = U - sum_j W_j V_j^-1 W_j^T (Triggs et al., "Bundle adjustment: a modern synthesis", 2000),
then back-substitutes db_j = -V_j^-1 (g_b_j + W_j^T da). Damping is Marquardt's
scale-invariant A + lam diag(A). The problem is given as two callables, so the loop serves
`vision.intrinsics.bundle` and `vision.stereo.bundle` alike.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

State = TypeVar("State")


@dataclass
class NormalEquations:
    """The normal equations J^T J, J^T r in Schur form, batched over the M views.

    U (m, m) and g_a (m,) on the shared block; V (M, 6, 6), W (M, m, 6) and g_b (M, 6) on the
    poses. Views with fewer points are zero-padded, which adds nothing to the sums.
    """

    U: NDArray[np.float64]
    g_a: NDArray[np.float64]
    V: NDArray[np.float64]
    W: NDArray[np.float64]
    g_b: NDArray[np.float64]


Residuals = Sequence[NDArray[np.float64]]
Linearise = Callable[[State], tuple[Residuals, NormalEquations]]
Apply = Callable[[State, NDArray[np.float64], NDArray[np.float64]], State]


def _damped(A: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """A + lam diag(A) (Marquardt's scale-invariant damping), batched over leading axes."""
    idx = np.arange(A.shape[-1])
    out = A.copy()
    out[..., idx, idx] *= 1.0 + lam
    return out


def schur_complement(b: NormalEquations, lam: float):
    """S = U* - sum_j W_j V_j*^-1 W_j^T (m, m), the V_j*^-1 (M, 6, 6) and W_j V_j*^-1 (M, m, 6),
    with damping lam (0 gives the undamped S, whose inverse is the a block of (J^T J)^-1)."""
    Vinv = np.linalg.inv(_damped(b.V, lam))
    WV = b.W @ Vinv
    S = _damped(b.U, lam) - (WV @ b.W.transpose(0, 2, 1)).sum(axis=0)
    return S, Vinv, WV


def damped_step(b: NormalEquations, lam: float):
    """The damped Gauss-Newton step (da (m,), db (M, 6)) for J d = -r, through the Schur
    complement. Raises np.linalg.LinAlgError when the damped system is singular."""
    S, Vinv, WV = schur_complement(b, lam)
    rhs = b.g_a - (WV @ b.g_b[:, :, None]).sum(axis=0)[:, 0]
    da = -np.linalg.solve(S, rhs)
    rhs_b = b.g_b + (b.W.transpose(0, 2, 1) @ da)
    db = -(Vinv @ rhs_b[:, :, None])[:, :, 0]
    return da, db


def total_cost(res: Residuals) -> float:
    """Sum of squared residuals over the views (the residuals' unit squared, e.g. px^2)."""
    return sum(float(r @ r) for r in res)


def _lower_cost(linearise, apply, state, ne: NormalEquations, cost: float, lam: float,
                predicted_tol: float | None):
    """The first damped step from state, raising lam tenfold on failure, that lowers the cost:
    (trial, residuals, NormalEquations, cost, lam), or None when none does below lam 1e12 or
    (predicted_tol set) the step would lower the cost by less than predicted_tol of it."""
    while lam < 1e12:
        try:
            da, db = damped_step(ne, lam)
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        # -g^T d: the decrease the linearisation predicts, known before evaluating the trial
        predicted = -(ne.g_a @ da + np.sum(ne.g_b * db))
        if predicted_tol is not None and predicted < predicted_tol * cost:
            return None
        trial = apply(state, da, db)
        res_t, ne_t = linearise(trial)
        cost_t = total_cost(res_t)
        if np.isfinite(cost_t) and cost_t < cost:
            return trial, res_t, ne_t, cost_t, lam
        lam *= 10.0
    return None


def schur_levenberg_marquardt(
    linearise: Linearise,
    apply: Apply,
    state: State,
    *,
    lam0: float,
    max_iterations: int = 100,
    stop: Literal["predicted", "relative"] = "predicted",
    tol: float = 1e-12,
) -> tuple[State, Residuals, NormalEquations, int]:
    """Minimise total_cost(linearise(state)[0]) from state by damped Schur-complement steps.

    linearise(state) -> (per-view residuals, NormalEquations there); apply(state, da, db) -> the
    state moved by the step (da (m,), db (M, 6)). lam0 is the starting damping; after an
    accepted step lam falls tenfold (not below 1e-9). stop="predicted" ends when the step would
    lower the cost by less than tol of it (-g^T d, so the converged state is not evaluated
    again); stop="relative" ends after a step that lowered it by less than tol of it. Also
    ends when no step lowers the cost. Returns (state, residuals, NormalEquations, iterations).
    """
    res, ne = linearise(state)
    cost, lam = total_cost(res), lam0
    predicted_tol = tol if stop == "predicted" else None
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        step = _lower_cost(linearise, apply, state, ne, cost, lam, predicted_tol)
        if step is None:
            break
        state, res, ne, cost_t, lam = step
        decrease = (cost - cost_t) / max(cost, 1e-300)
        cost, lam = cost_t, max(lam / 10.0, 1e-9)
        if stop == "relative" and decrease < tol:
            break
    return state, res, ne, iterations
