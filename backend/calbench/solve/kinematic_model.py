"""The measurement model of a kinematic calibration: the data set and the parameter layout.

A sample i is a joint reading q_i (n,) rad and a measured tool point y_i (3,) m in the
measurement frame. The prediction (seed 000 Eq. 13, seed 001's P_e,i) is

    open chain:   p_i = T_m_b @ T_b_n(arm, q_i) @ tool
    closed loop:  p_i = T_e_b(neck, c_i) @ T_b_n(arm, q_i) @ tool

where in the closed loop the arm and the camera (neck) chain share the root frame, the base b,
and the eye frame e of the measuring camera is the neck's last link frame (FORMATS.md), so that
T_e_b = inv(neck.link_transforms(c_i)). The estimated quantities are deltas
x on a list of candidate parameters: the arm's named parameters, the camera chain's
("camera_chain." + name, its tool point excluded: it is not used), and a local perturbation of
the base pose, T_measurement_base = T0 @ Exp(rotvec, t), named "T_measurement_base.rotvec[k]"
and "T_measurement_base.t[k]". Ties map one free value onto several candidates (p_k = p0_k +
c_k v), so symmetric parameters stay equal (seed 001).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from calbench.errors import InvalidInputError
from calbench.geometry import so3
from calbench.geometry.se3 import check_transform, from_R_t, invert
from calbench.robot.dh import DHChain
from calbench.robot.model import ArmModel

CAMERA_PREFIX = "camera_chain."
BASE_NAMES = tuple(f"T_measurement_base.rotvec[{k}]" for k in range(3)) + tuple(
    f"T_measurement_base.t[{k}]" for k in range(3)
)
_FD_STEP = 1e-6


def _check_joints(joints: object, n: int, ids: Sequence[str], what: str) -> NDArray[np.float64]:
    arr = np.asarray(joints, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != n:
        raise InvalidInputError(f"{what} must have shape (N, {n}), got {arr.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if bad.size:
        raise InvalidInputError(f"sample {ids[bad[0]]!r}: {what} contain NaN or infinite values")
    return arr


@dataclass(frozen=True)
class KinematicDataset:
    """Joint readings and measured tool points of one kinematic calibration.

    robot: the nominal arm; joints: (N, n_joints) rad; points: (N, 3) m in the measurement
    frame; T_m_b: (4, 4) prior base pose in the measurement frame, the file's
    "T_measurement_base" (identity, and unused, in a closed loop); weights: (N,) positive;
    ids: N names; camera_chain and camera_joints (N, m) rad: the neck carrying the measuring
    camera (seed 001), both or neither.
    Validates at construction and raises InvalidInputError naming the offending sample.
    """

    robot: ArmModel
    joints: NDArray[np.float64]
    points: NDArray[np.float64]
    T_m_b: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))
    weights: NDArray[np.float64] = None  # type: ignore[assignment]  # default: ones (N,)
    ids: tuple[str, ...] = None  # type: ignore[assignment]  # default: "s000", "s001", ...
    camera_chain: ArmModel | None = None
    camera_joints: NDArray[np.float64] | None = None
    measurement_frame: str = "camera"

    def __post_init__(self) -> None:
        points = np.asarray(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise InvalidInputError(f"points must have shape (N, 3), got {points.shape}")
        n = points.shape[0]
        ids = tuple(str(i) for i in self.ids) if self.ids is not None else tuple(
            f"s{i:03d}" for i in range(n)
        )
        if len(ids) != n:
            raise InvalidInputError(f"{len(ids)} sample ids for {n} points")
        bad = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
        if bad.size:
            raise InvalidInputError(
                f"sample {ids[bad[0]]!r}: point contains NaN or infinite values"
            )
        joints = _check_joints(self.joints, len(self.robot.joint_names), ids, "joints")
        if joints.shape[0] != n:
            raise InvalidInputError(f"{joints.shape[0]} joint readings for {n} points")
        weights = np.ones(n) if self.weights is None else np.asarray(self.weights, np.float64)
        if weights.shape != (n,) or not np.all(np.isfinite(weights)) or np.any(weights <= 0):
            raise InvalidInputError("weights must be N positive finite numbers")
        T = check_transform(self.T_m_b, "T_measurement_base")
        if (self.camera_chain is None) != (self.camera_joints is None):
            raise InvalidInputError("camera_chain and camera_joints must be given together")
        camera_joints = None
        if self.camera_chain is not None:
            m = len(self.camera_chain.joint_names)
            camera_joints = _check_joints(self.camera_joints, m, ids, "camera_joints")
            if camera_joints.shape[0] != n:
                raise InvalidInputError(f"{camera_joints.shape[0]} camera joint readings for {n}")
            if not np.allclose(T, np.eye(4), atol=1e-12):
                raise InvalidInputError(
                    "with a camera_chain the arm and the chain share the root frame: "
                    "T_measurement_base must be absent (identity)"
                )
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "T_measurement_base", T)
        object.__setattr__(self, "camera_joints", camera_joints)

    @property
    def n_samples(self) -> int:
        return int(self.points.shape[0])

    def subset(self, indices: Sequence[int] | NDArray[np.int64]) -> KinematicDataset:
        """The samples at `indices`, same models and prior base pose."""
        idx = np.asarray(indices, dtype=np.int64)
        return KinematicDataset(
            robot=self.robot,
            joints=self.joints[idx],
            points=self.points[idx],
            T_m_b=self.T_m_b,
            weights=self.weights[idx],
            ids=tuple(self.ids[i] for i in idx),
            camera_chain=self.camera_chain,
            camera_joints=None if self.camera_joints is None else self.camera_joints[idx],
            measurement_frame=self.measurement_frame,
        )


@dataclass(frozen=True)
class State:
    """Models and base pose at one parameter vector; tool_points(q) computed once."""

    robot: ArmModel
    camera_chain: ArmModel | None
    T_m_b: NDArray[np.float64]
    base_delta: NDArray[np.float64]
    p_b: NDArray[np.float64]


class Layout:
    """Candidate parameters of a data set and the map from free values x to models.

    candidates: names in identifiability priority (base, tool, arm joints, camera chain);
    nominal: (C,) their values at the start (base deltas 0); T0: the base pose the base
    deltas perturb. `state` turns candidate deltas (C,) into models, `predict` and `jacobian`
    give the points (N, 3) and d points / d deltas (N, 3, C).
    """

    def __init__(self, dataset: KinematicDataset, T0: NDArray[np.float64]) -> None:
        self.dataset = dataset
        self.T0 = T0
        self.camera_joints: NDArray[np.float64] = (
            np.zeros((dataset.n_samples, 0)) if dataset.camera_joints is None
            else dataset.camera_joints
        )
        arm_names = list(dataset.robot.parameter_names)
        order = sorted(range(len(arm_names)), key=lambda i: not arm_names[i].startswith("tool"))
        self.arm_index = np.array(order, dtype=np.int64)
        names = [] if dataset.camera_chain is not None else list(BASE_NAMES)
        self.arm_slot = len(names)
        names += [arm_names[i] for i in order]
        self.camera_index = np.zeros(0, dtype=np.int64)
        if dataset.camera_chain is not None:
            cam_names = dataset.camera_chain.parameter_names
            self.camera_index = np.array(
                [i for i, nm in enumerate(cam_names) if not nm.startswith("tool")], np.int64
            )
            self.camera_slot = len(names)
            names += [CAMERA_PREFIX + cam_names[i] for i in self.camera_index]
        self.candidates: tuple[str, ...] = tuple(names)
        nominal = np.zeros(len(names))
        nominal[self.arm_slot : self.arm_slot + len(order)] = dataset.robot.parameters[order]
        if dataset.camera_chain is not None:
            nominal[self.camera_slot :] = dataset.camera_chain.parameters[self.camera_index]
        self.nominal = nominal

    def offset_names(self) -> list[str]:
        """Joint-offset candidates of the arm and the camera chain (the 'daily' variant).

        A joint fixed by lower == upper (Robonaut's eye row) has no encoder whose zero could
        shift at a power cycle, so its theta_offset is not a daily parameter.
        """
        chains = [("", self.dataset.robot)]
        if self.dataset.camera_chain is not None:
            chains.append((CAMERA_PREFIX, self.dataset.camera_chain))
        return [
            prefix + model.parameter_names[index]
            for prefix, model in chains
            for joint, index in enumerate(model.offset_parameter_indices)
            if model.upper[joint] > model.lower[joint]
        ]

    def state(self, delta: NDArray[np.float64]) -> State:
        """Models and base pose for candidate deltas (C,)."""
        values = self.nominal + delta
        arm_params = self.dataset.robot.parameters.copy()
        arm_params[self.arm_index] = values[self.arm_slot : self.arm_slot + self.arm_index.size]
        robot = self.dataset.robot.with_parameters(arm_params)
        try:  # a trial step may open a linkage: NaN points, which the solvers reject
            with np.errstate(invalid="ignore"):
                p_b = robot.tool_points(self.dataset.joints)
        except InvalidInputError:
            p_b = np.full((self.dataset.n_samples, 3), np.nan)
        if self.dataset.camera_chain is not None:
            cam_params = self.dataset.camera_chain.parameters.copy()
            cam_params[self.camera_index] = values[self.camera_slot :]
            camera = self.dataset.camera_chain.with_parameters(cam_params)
            return State(robot, camera, np.eye(4), np.zeros(6), p_b)
        base_delta = delta[:6].copy()
        T = self.T0 @ from_R_t(so3.exp(base_delta[:3]), base_delta[3:])
        return State(robot, None, T, base_delta, p_b)

    def predict(self, state: State) -> NDArray[np.float64]:
        """Predicted points (N, 3) in the measurement frame."""
        p_b = state.p_b
        if state.camera_chain is None:
            T = state.T_m_b
            return p_b @ T[:3, :3].T + T[:3, 3]
        T_e_b = invert(state.camera_chain.link_transforms(self.camera_joints))
        return np.einsum("nij,nj->ni", T_e_b[:, :3, :3], p_b) + T_e_b[:, :3, 3]

    def jacobian(self, state: State) -> NDArray[np.float64]:
        """d predicted points / d candidate deltas, (N, 3, C), by the chain rule."""
        ds = self.dataset
        n = ds.n_samples
        J = np.zeros((n, 3, len(self.candidates)))
        J_arm = state.robot.tool_jacobian_parameters(ds.joints)[:, :, self.arm_index]
        arm = slice(self.arm_slot, self.arm_slot + self.arm_index.size)
        if state.camera_chain is None:
            T = state.T_m_b
            R = T[:3, :3]
            J[:, :, arm] = R @ J_arm
            J[:, :, 0:3] = -(R @ so3.skew(state.p_b)) @ so3.jr(state.base_delta[:3])
            J[:, :, 3:6] = self.T0[:3, :3]
            return J
        T_e_b = invert(state.camera_chain.link_transforms(self.camera_joints))
        J[:, :, arm] = np.einsum("nij,njk->nik", T_e_b[:, :3, :3], J_arm)
        J[:, :, self.camera_slot :] = self._camera_jacobian(state)
        return J

    def _camera_jacobian(self, state: State) -> NDArray[np.float64]:
        """d p_e / d camera-chain parameters (N, 3, K) for p_e = T_e_b p_b."""
        chain = state.camera_chain
        assert chain is not None
        if isinstance(chain, DHChain):
            return _dh_camera_jacobian(chain, self.camera_joints, state.p_b,
                                       self.camera_index)
        # Other models offer no Jacobian of the link pose: central differences of the camera
        # chain alone (a few parameters) are accurate to ~1e-10.
        ds = self.dataset
        base = chain.parameters
        out = np.zeros((ds.n_samples, 3, self.camera_index.size))
        for col, k in enumerate(self.camera_index):
            pts = []
            for sign in (1.0, -1.0):
                params = base.copy()
                params[k] += sign * _FD_STEP
                T = invert(chain.with_parameters(params).link_transforms(self.camera_joints))
                pts.append(np.einsum("nij,nj->ni", T[:, :3, :3], state.p_b) + T[:, :3, 3])
            out[:, :, col] = (pts[0] - pts[1]) / (2.0 * _FD_STEP)
        return out


def _dh_camera_jacobian(chain: DHChain, c: NDArray[np.float64], p_b: NDArray[np.float64],
                        index: NDArray[np.int64]) -> NDArray[np.float64]:
    """Analytic d p_e / d DH parameters of the camera chain, (N, 3, len(index)).

    A DH parameter moves the eye frame e rigidly in the base frame b: theta (alpha) turns it
    about the joint's z (x) axis through that frame's origin, d (a) slides it along z (x).
    A small motion (omega, v) of e moves a fixed point p_b, seen from e, by -R^T (omega x p +
    v), i.e. -R^T (u x (p - o)) for a turn about axis u through o and -R^T u for a slide (R:
    the rotation of T_b_e)."""
    frames = chain.frame_transforms(c)  # (n+1, N, 4, 4), frame 0 the base
    R, o = frames[:, :, :3, :3], frames[:, :, :3, 3]
    modified = chain.convention == "modified"
    cols = []
    for k in index:
        i, field = divmod(int(k), 4)  # joint i (0-based): theta_offset, d, a, alpha
        if field in (0, 1):
            f = i + 1 if modified else i  # the frame whose z is joint i's axis
            axis, origin = R[f, :, :, 2], o[f]
        else:
            f = i if modified else i + 1  # the frame whose x is joint i's common normal
            axis, origin = R[f, :, :, 0], o[f]
        turn = field in (0, 3)
        cols.append(np.cross(axis, p_b - origin) if turn else axis)
    J_b = np.stack(cols, axis=-1)  # (N, 3, K), the motion of p relative to e, in b
    return -np.einsum("nji,njk->nik", R[-1], J_b)


def synthetic_dataset(
    truth: ArmModel,
    nominal: ArmModel,
    joints: NDArray[np.float64],
    *,
    T_m_b: NDArray[np.float64] | None = None,
    sigma: float = 0.0,
    rng: np.random.Generator | None = None,
    camera_truth: ArmModel | None = None,
    camera_nominal: ArmModel | None = None,
    camera_joints: NDArray[np.float64] | None = None,
    prior: NDArray[np.float64] | None = None,
) -> KinematicDataset:
    """A data set of `nominal` whose points are the `truth`'s at joints (N, n) rad, seen in the
    measurement frame (T_m_b, or the true camera chain at camera_joints) with
    isotropic Gaussian noise sigma metres per axis; prior: the data set's base guess
    (default the true base). For tests, benchmarks and what-if studies of a set-up."""
    rng = np.random.default_rng(0) if rng is None else rng
    T = np.eye(4) if T_m_b is None else T_m_b
    closed = camera_truth is not None
    ds_true = KinematicDataset(
        robot=truth, joints=joints, points=np.zeros((len(joints), 3)),
        T_m_b=np.eye(4) if closed else T, camera_chain=camera_truth,
        camera_joints=camera_joints,
    )
    layout = Layout(ds_true, ds_true.T_m_b)
    points = layout.predict(layout.state(np.zeros(len(layout.candidates))))
    points = points + rng.normal(0.0, sigma, points.shape)
    return KinematicDataset(
        robot=nominal, joints=joints, points=points,
        T_m_b=np.eye(4) if closed else (T if prior is None else prior),
        camera_chain=camera_nominal if closed else None,
        camera_joints=camera_joints if closed else None,
    )


@dataclass(frozen=True)
class ParameterMask:
    """A custom variant: the names of the parameters to free (Layout.candidates naming)."""

    free: tuple[str, ...]
    name: str = "custom"


Group = list[tuple[int, float]]  # one free value: (candidate index, coefficient) pairs


def free_groups(
    layout: Layout, variant: str | ParameterMask, ties: Sequence[Sequence[str]] = ()
) -> tuple[str, list[Group]]:
    """The variant's label and its free groups, in candidate (priority) order.

    variant: "full" (every candidate), "offsets" / "daily" (the joint offsets of the arm and
    the camera chain) or a ParameterMask; ties: groups of names sharing one delta, a leading
    "-" for an opposite sign ("joints[0].a", "-joints[1].a"). Raises InvalidInputError for
    an unknown variant or name.
    """
    label, free = _free_names(layout, variant)
    index = {n: i for i, n in enumerate(layout.candidates)}
    tied: dict[str, Group] = {}
    for tie in ties:
        members = []
        for entry in tie:
            name, coef = (entry[1:], -1.0) if entry.startswith("-") else (entry, 1.0)
            if name not in index:
                raise InvalidInputError(f"tie names unknown parameter {name!r}")
            members.append((index[name], coef))
        if len(members) < 2:
            raise InvalidInputError(f"a tie needs two or more parameters, got {list(tie)}")
        for entry in tie:
            tied[entry.lstrip("-")] = members
    groups: list[Group] = []
    seen: set[int] = set()
    for name in sorted(free, key=index.__getitem__):
        members = tied.get(name, [(index[name], 1.0)])
        if members[0][0] not in seen:
            seen.add(members[0][0])
            groups.append(members)
    return label, groups


def _free_names(layout: Layout, variant: str | ParameterMask) -> tuple[str, list[str]]:
    if isinstance(variant, ParameterMask):
        unknown = [n for n in variant.free if n not in layout.candidates]
        if unknown:
            raise InvalidInputError(
                f"unknown parameter {unknown[0]!r}; parameters are: {', '.join(layout.candidates)}"
            )
        return variant.name, list(dict.fromkeys(variant.free))
    if variant == "full":
        return "full", list(layout.candidates)
    if variant in ("offsets", "daily"):
        return "offsets", layout.offset_names()
    raise InvalidInputError(f"unknown variant {variant!r}: use 'full', 'offsets' or a mask")


def group_matrix(groups: list[Group], n_candidates: int) -> NDArray[np.float64]:
    """G (C, F): candidate deltas = G @ x for free values x, one column per group."""
    G = np.zeros((n_candidates, len(groups)))
    for col, members in enumerate(groups):
        for idx, coef in members:
            G[idx, col] = coef
    return G
