"""Which parameters a data set can determine: column scaling and a rank-revealing test.

The linearised model (seed 000 Eq. 14-15) dy = J dx determines dx only along the column
space of J. Columns are first scaled to unit norm (so metres and radians compare), then taken
in a priority order and kept when they add a direction to the span of those kept before: a
Householder QR without pivoting in that order, whose diagonal |R_kk| is the sine of the
angle between column k and the span of the earlier ones. The order decides which member of
a dependent set is dropped: the base pose and the tool point come first, so for a serial arm
measured at its tool point the first joint's offset and d are absorbed by the base and the
last joint's by the tool (ANCHORS.md: 31 of 37 for a standard-DH 7-DOF arm), and those are
the ones held.

`split_identifiable` runs the test twice: at generic configurations (seeded, within the joint
limits: what the model can ever determine from tool points, held and listed) and on the data
(what this data set determines; a shortfall is a DegenerateDataError naming the parameter).
`cramer_rao_floor` is the precision an efficient estimator reaches with a set of
configurations: the RMS prediction error at other configurations from sigma^2 (J^T J)^-1.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calbench.errors import DegenerateDataError, InvalidInputError
from calbench.robot.model import ArmModel
from calbench.solve.kinematic_methods import Problem
from calbench.solve.kinematic_model import (
    Group,
    KinematicDataset,
    Layout,
    ParameterMask,
    free_groups,
    group_matrix,
)

RANK_TOL = 1e-6
ZERO_COLUMN = 1e-10


@dataclass(frozen=True)
class Identifiability:
    """kept: indices of the identifiable columns, in input order; dropped: the others;
    sine: (M,) the sine of each column's angle to the span of the kept columns before it
    (0 for an exactly dependent column); rank: len(kept)."""

    kept: NDArray[np.int64]
    dropped: NDArray[np.int64]
    sine: NDArray[np.float64]

    @property
    def rank(self) -> int:
        return int(self.kept.size)


def identifiable_columns(J: NDArray[np.float64], *, tol: float = RANK_TOL) -> Identifiability:
    """Split the columns of J (R, M) into identifiable ones and dependent ones, in order.

    J: the stacked (weighted) Jacobian of the residuals with respect to the candidate
    parameters, columns in priority order (earlier columns are kept in preference). A column
    is dropped when, after unit scaling, its distance to the span of the kept earlier columns
    is below `tol`, or when its norm is below ZERO_COLUMN times the largest (no effect).
    """
    norms = np.linalg.norm(J, axis=0)
    # A parameter without effect gives a column of rounding noise, whose unit scaling would
    # be a random direction: treat it as zero (e.g. a joint offset with the tool on its axis).
    zero = norms <= ZERO_COLUMN * max(float(norms.max(initial=0.0)), np.finfo(float).tiny)
    scaled = np.where(zero, 0.0, J / np.where(zero, 1.0, norms))
    # |R_kk| of the QR of the scaled columns in order is column k's distance to the span of
    # columns 0..k-1; a dropped column lies (within tol) in that span, so it adds nothing.
    if scaled.shape[0] < scaled.shape[1]:  # fewer equations than parameters: pad, R is square
        scaled = np.vstack([scaled, np.zeros((scaled.shape[1] - scaled.shape[0], J.shape[1]))])
    sine = np.abs(np.diag(np.linalg.qr(scaled, mode="r")))
    sine = np.where(zero, 0.0, sine)
    kept = np.flatnonzero(sine > tol)
    kept_arr = kept.astype(np.int64)
    dropped = np.setdiff1d(np.arange(J.shape[1]), kept_arr)
    return Identifiability(kept=kept_arr, dropped=dropped, sine=sine)


def _generic_joints(model: ArmModel, n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    lo = np.clip(np.asarray(model.lower, np.float64), -np.pi, np.pi)
    hi = np.clip(np.asarray(model.upper, np.float64), -np.pi, np.pi)
    return rng.uniform(lo, hi, (n, lo.size))


def places_tool(robot: ArmModel, joints: NDArray[np.float64]) -> bool:
    """Whether the model gives a finite tool point at every configuration of joints (N, n)."""
    try:
        with np.errstate(invalid="ignore"):
            return bool(np.all(np.isfinite(robot.tool_points(joints))))
    except InvalidInputError:
        return False


_STRUCTURAL: dict[tuple[object, ...], Identifiability] = {}
_STRUCTURAL_LOCK = threading.Lock()  # solver jobs may run in threads


def _structural(problem: Problem, tol: float) -> Identifiability:
    """The rank test at 2F (>= 30) seeded random configurations within the joint limits.

    It depends only on the nominal models and the free set, so it is kept for the next
    calibration of the same arm (the daily variant repeats it every power cycle)."""
    ds, G = problem.layout.dataset, problem.G
    chains = [ds.robot] if ds.camera_chain is None else [ds.robot, ds.camera_chain]
    key = (tol, G.tobytes(), G.shape, *(
        (type(m).__qualname__, getattr(m, "convention", None), tuple(m.parameter_names),
         np.asarray(m.parameters).tobytes(),
         np.asarray(m.lower).tobytes(), np.asarray(m.upper).tobytes()) for m in chains))
    with _STRUCTURAL_LOCK:
        found = _STRUCTURAL.get(key)
    if found is not None:
        return found
    rng = np.random.default_rng(0)
    n = max(2 * G.shape[1], 30)
    joints = _generic_joints(ds.robot, 3 * n, rng)
    if not places_tool(ds.robot, joints):  # keep configurations where the linkages close
        joints = joints[[places_tool(ds.robot, q[None]) for q in joints]]
    if len(joints) < n:
        raise DegenerateDataError(
            f"the nominal {ds.robot.name!r} places its tool at too few configurations "
            "within its joint limits to test identifiability"
        )
    joints = joints[:n]
    generic = KinematicDataset(
        robot=ds.robot, joints=joints, points=np.zeros((n, 3)),
        camera_chain=ds.camera_chain,
        camera_joints=None if ds.camera_chain is None else _generic_joints(
            ds.camera_chain, n, rng))
    # the measurement frame's rotation does not change the rank: identity will do
    jac = Problem(Layout(generic, np.eye(4)), G).jacobian(np.zeros(G.shape[1]))
    found = identifiable_columns(jac, tol=tol)
    with _STRUCTURAL_LOCK:
        if len(_STRUCTURAL) >= 64:
            _STRUCTURAL.pop(next(iter(_STRUCTURAL)))
        _STRUCTURAL[key] = found
    return found


def split_identifiable(problem: Problem, groups: list[Group], tol: float = RANK_TOL
                       ) -> tuple[NDArray[np.int64], tuple[str, ...]]:
    """Indices of the kept groups and the names held as unidentifiable, or an error.

    A group the model cannot determine from tool points at any configurations (the rank test
    at generic configurations in the joint limits) is held and listed; one the model could
    determine but this data set does not (too few or too alike configurations) is an error.
    """
    layout, ds = problem.layout, problem.layout.dataset
    x0 = np.zeros(problem.G.shape[1])
    on_data = identifiable_columns(problem.jacobian(x0), tol=tol)
    structural = _structural(problem, tol)
    names = [[layout.candidates[i] for i, _ in g] for g in groups]
    if 3 * ds.n_samples <= structural.rank:
        raise DegenerateDataError(
            f"{ds.n_samples} samples give {3 * ds.n_samples} equations, too few for the "
            f"{structural.rank} identifiable parameters: measure at least "
            f"{structural.rank // 3 + 1} configurations (3 equations each)"
        )
    missing = np.setdiff1d(on_data.dropped, structural.dropped)
    if missing.size:
        raise DegenerateDataError(
            f"the {ds.n_samples} samples do not determine {', '.join(names[missing[0]])}"
            f"{f' and {missing.size - 1} more' if missing.size > 1 else ''}: measure more "
            "configurations, spread over every joint's range"
        )
    unidentifiable = tuple(n for k in structural.dropped for n in names[k])
    return np.setdiff1d(np.arange(len(groups)), structural.dropped), unidentifiable


def cramer_rao_floor(
    dataset: KinematicDataset,
    held_out: KinematicDataset,
    sigma: float,
    variant: str | ParameterMask = "full",
    *,
    ties: Sequence[Sequence[str]] = (),
    tol: float = RANK_TOL,
) -> float:
    """RMS distance (m) between predicted and true tool points at held_out's configurations
    that an efficient estimator reaches on average, calibrating `variant` from dataset's
    configurations with isotropic noise sigma (m per axis, scaled by 1/sqrt(weight)).

    The linearisation is taken at the data sets' models and base pose: give the true ones
    (and the same T_m_b) for the Cramér-Rao bound sqrt(mean tr(J_h C J_h^T)),
    C = sigma^2 (J^T W J)^-1 over the identifiable parameters (ANCHORS.md's "floor").
    """
    layout = Layout(dataset, dataset.T_m_b)
    _, groups = free_groups(layout, variant, ties)
    problem = Problem(layout, group_matrix(groups, len(layout.candidates)))
    kept, _ = split_identifiable(problem, groups, tol)
    problem = problem.restricted(kept)
    x0 = np.zeros(kept.size)
    J = problem.jacobian(x0)
    C = sigma**2 * np.linalg.inv(J.T @ J)
    held_layout = Layout(held_out, dataset.T_m_b)
    if held_layout.candidates != layout.candidates:
        raise InvalidInputError("the held-out data set must have the same models")
    held = Problem(held_layout, problem.G)
    J_h = held.jacobian(x0) / np.repeat(held.sqrt_w, 3)[:, None]
    return float(np.sqrt(np.einsum("ij,jk,ik->", J_h, C, J_h) / held_out.n_samples))
