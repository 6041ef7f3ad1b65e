"""The arm's parameter covariance as JSON (io/uncertainty_format.py): a round trip through
json gives the same point covariances, and mappings that do not fit the arm are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calbench.errors import InvalidInputError
from calbench.io.uncertainty_format import arm_uncertainty_from_dict, arm_uncertainty_to_dict
from calbench.robot.presets import robonaut_arm_nominal, robonaut_arm_truth
from calbench.solve.design import uniform_configurations
from calbench.solve.kinematic import calibrate
from calbench.solve.kinematic_model import synthetic_dataset
from calbench.solve.uncertainty import arm_uncertainty


@pytest.fixture(scope="module")
def unc():
    rng = np.random.default_rng(4)
    nominal = robonaut_arm_nominal()
    q = uniform_configurations(nominal, 40, rng)
    ds = synthetic_dataset(robonaut_arm_truth(), nominal, q, T_m_b=np.eye(4),
                           sigma=1e-3, rng=rng, prior=np.eye(4))
    return arm_uncertainty(calibrate(ds, "full"), ds)


def test_a_round_trip_gives_the_same_point_covariance(unc) -> None:
    doc = json.loads(json.dumps(arm_uncertainty_to_dict(unc)))
    back = arm_uncertainty_from_dict(doc, unc.robot)
    assert back.parameter_names == unc.parameter_names
    q = uniform_configurations(unc.robot, 5, np.random.default_rng(5))
    np.testing.assert_array_equal(back.point_covariance(q), unc.point_covariance(q))


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("cov"), "no 'cov'"),
    (lambda d: d.update(parameters=d["parameters"][:-1]), "shape"),
    (lambda d: d.update(cov=(-np.asarray(d["cov"])).tolist()), "positive semi-definite"),
    (lambda d: d.update(cov=(np.asarray(d["cov"]) + np.triu(np.ones_like(d["cov"]), 1)).tolist()),
     "symmetric"),
    (lambda d: d.update(G=d["G"][:-1]), "candidate parameters"),
    (lambda d: d.update(parameters="q1"), "list of names"),
])  # fmt: skip
def test_a_mapping_that_does_not_fit_is_refused(unc, change, message: str) -> None:
    doc = arm_uncertainty_to_dict(unc)
    change(doc)
    with pytest.raises(InvalidInputError, match=message):
        arm_uncertainty_from_dict(doc, unc.robot)
