from __future__ import annotations

import numpy as np
import pytest

from calbench.vision._schur_lm import (
    NormalEquations,
    damped_step,
    schur_complement,
    schur_levenberg_marquardt,
)

M, m, N = 4, 3, 10  # views, shared unknowns, residual rows per view


def _arrow_problem(seed: int = 0):
    """A linear least-squares problem with the bundle's structure: view j's rows touch the
    shared block a (m,) and its own pose block b_j (6,)."""
    rng = np.random.default_rng(seed)
    Ja = rng.normal(size=(M, N, m))
    Jb = rng.normal(size=(M, N, 6))
    y = rng.normal(size=(M, N))
    return Ja, Jb, y


def _linearise(problem, state):
    Ja, Jb, y = problem
    a, b = state
    R = Ja @ a + (Jb @ b[:, :, None])[:, :, 0] - y
    JaT, JbT = Ja.transpose(0, 2, 1), Jb.transpose(0, 2, 1)
    ne = NormalEquations(
        U=(JaT @ Ja).sum(axis=0),
        g_a=(JaT @ R[:, :, None]).sum(axis=0)[:, 0],
        V=JbT @ Jb,
        W=JaT @ Jb,
        g_b=(JbT @ R[:, :, None])[:, :, 0],
    )
    return list(R), ne


def _dense(problem):
    """The full Jacobian (M N, m + 6 M) with the unknowns ordered (a, b_1 .. b_M)."""
    Ja, Jb, y = problem
    J = np.zeros((M * N, m + 6 * M))
    for j in range(M):
        J[j * N : (j + 1) * N, :m] = Ja[j]
        J[j * N : (j + 1) * N, m + 6 * j : m + 6 * (j + 1)] = Jb[j]
    return J, y.ravel()


def _start():
    return np.zeros(m), np.zeros((M, 6))


def test_damped_step_matches_the_dense_marquardt_solve():
    problem = _arrow_problem()
    J, y = _dense(problem)
    _, ne = _linearise(problem, _start())
    lam = 0.3
    A = J.T @ J
    A[np.diag_indices_from(A)] *= 1.0 + lam
    d = np.linalg.solve(A, -(J.T @ -y))
    da, db = damped_step(ne, lam)
    np.testing.assert_allclose(np.concatenate([da, db.ravel()]), d, rtol=1e-10, atol=1e-12)


def test_undamped_schur_complement_inverse_is_the_shared_block_of_the_inverse():
    problem = _arrow_problem(1)
    J, _ = _dense(problem)
    _, ne = _linearise(problem, _start())
    S = schur_complement(ne, 0.0)[0]
    np.testing.assert_allclose(np.linalg.inv(S), np.linalg.inv(J.T @ J)[:m, :m], rtol=1e-9)


@pytest.mark.parametrize(("stop", "tol"), [("predicted", 1e-12), ("relative", 1e-10)])
def test_both_stopping_rules_reach_the_least_squares_solution(stop, tol):
    problem = _arrow_problem(2)
    J, y = _dense(problem)
    x_true = np.linalg.lstsq(J, y, rcond=None)[0]
    (a, b), res, _, iterations = schur_levenberg_marquardt(
        lambda s: _linearise(problem, s),
        lambda s, da, db: (s[0] + da, s[1] + db),
        _start(),
        lam0=1e-3,
        stop=stop,
        tol=tol,
    )
    np.testing.assert_allclose(np.concatenate([a, b.ravel()]), x_true, atol=1e-6)
    assert sum(float(r @ r) for r in res) == pytest.approx(float(np.sum((J @ x_true - y) ** 2)))
    assert 1 <= iterations < 100


def test_iterations_stop_at_max_iterations():
    problem = _arrow_problem(3)
    *_, iterations = schur_levenberg_marquardt(
        lambda s: _linearise(problem, s),
        lambda s, da, db: (s[0] + da, s[1] + db),
        _start(),
        lam0=1e3,  # heavily damped: many short steps, none negligible
        max_iterations=2,
    )
    assert iterations == 2
