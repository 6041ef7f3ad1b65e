"""Shared by the solve tests: the finite-difference check of a kinematic layout's Jacobian."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def assert_jacobian_matches_finite_differences():
    """check(layout, x): layout.jacobian at x against central differences of layout.predict
    (step 1e-6, to 1e-7 m), one parameter at a time, named by layout.candidates."""

    def check(layout, x: np.ndarray) -> None:
        J = layout.jacobian(layout.state(x))
        h = 1e-6
        for k in range(len(layout.candidates)):
            e = np.zeros_like(x)
            e[k] = h
            fd = (layout.predict(layout.state(x + e)) - layout.predict(layout.state(x - e))) / (
                2 * h
            )
            np.testing.assert_allclose(J[:, :, k], fd, atol=1e-7, err_msg=layout.candidates[k])

    return check
