"""The sphere factor's analytic Jacobians against GTSAM's numerical derivatives."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.utils.numerical_derivative import (numericalDerivative21, numericalDerivative22, numericalDerivative31,
                                              numericalDerivative32, numericalDerivative33)

from factors.sphere import SphereBatch, sphere_residual
from graphcal import jacobians, load_robot
from graphcal.data.dataset import load_dataset
from graphcal.estimation.graph import ROD_KEY, THETA_KEY, build_problem, fixture_key
from graphcal.estimation.options import SolveOptions

from .helpers import random_joints


def _batch(model, q, names, fixture_of_pose, rod_free=True):
    def point_model(theta):
        jac = jacobians(model.with_parameters(dict(zip(names, theta.tolist()))), q, names)
        return jac.position, jac.parameters

    return SphereBatch(
        point_model,
        THETA_KEY,
        model.parameter_vector(names),
        {f: fixture_key(f) for f in set(fixture_of_pose.tolist())},
        fixture_of_pose,
        ROD_KEY if rod_free else None,
        0.25,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_factor_jacobians_match_numerical_derivative(seed):
    model = load_robot("irb140")
    names = model.parameter_names
    q = random_joints(model, 6, seed=seed)
    fixture_of_pose = np.array([0, 0, 1, 1, 0, 1])
    batch = _batch(model, q, names, fixture_of_pose)
    rng = np.random.default_rng(seed)
    theta = model.parameter_vector(names) + rng.normal(0, 1e-3, len(names))
    centres = {0: np.array([0.45, 0.1, 0.15]), 1: np.array([0.4, -0.2, 0.3])}
    rod = np.array([0.27])
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 1e-4)
    for k in range(len(q)):
        factor = batch.factor(k, noise)
        f = int(fixture_of_pose[k])

        def err(th, c, l, factor=factor, f=f):
            v = gtsam.Values()
            v.insert(THETA_KEY, th)
            for fid, cc in centres.items():
                v.insert(fixture_key(fid), c if fid == f else cc)
            v.insert(ROD_KEY, l)
            return factor.unwhitenedError(v)

        values = gtsam.Values()
        values.insert(THETA_KEY, theta)
        for fid, c in centres.items():
            values.insert(fixture_key(fid), c)
        values.insert(ROD_KEY, rod)
        lin = factor.linearize(values)
        a, b = lin.jacobian()
        # JacobianFactor stores whitened blocks: undo the 1/sigma
        a = a * 1e-4
        h_theta = numericalDerivative31(err, theta, centres[f], rod, delta=1e-6)
        h_c = numericalDerivative32(err, theta, centres[f], rod, delta=1e-6)
        h_l = numericalDerivative33(err, theta, centres[f], rod, delta=1e-6)
        numeric = np.hstack([h_theta, h_c, h_l])
        assert a.shape == numeric.shape
        np.testing.assert_allclose(a, numeric, atol=1e-8)
        assert factor.keys() == [THETA_KEY, fixture_key(f), ROD_KEY]


def test_batch_caches_one_evaluation_per_point():
    ds = load_dataset("irb140_table52")
    problem = build_problem(ds, SolveOptions())
    before = problem.batch.evaluations
    problem.graph.error(problem.initial)
    problem.graph.linearize(problem.initial)
    assert problem.batch.evaluations == before + 1  # all 400 factors served by one vectorised pass
    shifted = gtsam.Values(problem.initial)
    shifted.update(fixture_key(0), np.array(problem.initial.atPoint3(fixture_key(0))) + 1e-4)
    problem.graph.error(shifted)
    assert problem.batch.evaluations == before + 2


def test_sphere_residual_vectorised():
    p = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    jac = np.zeros((2, 3, 1))
    jac[:, 0, 0] = 1.0
    rows = sphere_residual(p, jac, np.zeros((2, 3)), 1.0)
    np.testing.assert_allclose(rows.residual, [0.0, 1.0])
    np.testing.assert_allclose(rows.d_theta[:, 0], [1.0, 0.0])
    np.testing.assert_allclose(rows.d_centre, [[-1, 0, 0], [0, -1, 0]])


@pytest.mark.parametrize("kind", ["sphere", "socket"])
def test_whitened_factor_jacobians_match_numerical_derivative(kind):
    """The batch whitens rows and Jacobians alike (as build_problem makes them: whiten + one unit noise model)."""
    from factors.point import PointBatch

    model = load_robot("irb140")
    names = model.parameter_names
    q = random_joints(model, 5, seed=3)
    fixture_of_pose = np.zeros(5, dtype=int)
    rng = np.random.default_rng(3)

    def point_model(theta):
        jac = jacobians(model.with_parameters(dict(zip(names, theta.tolist()))), q, names)
        return jac.position, jac.parameters

    theta0 = model.parameter_vector(names)
    if kind == "sphere":
        whiten = 1.0 / rng.uniform(5e-5, 2e-4, 5)
        batch = SphereBatch(point_model, THETA_KEY, theta0, {0: fixture_key(0)}, fixture_of_pose, None, 0.25,
                            whiten=whiten)
    else:
        a = rng.normal(0, 1e-4, (5, 3, 3))
        covs = a @ a.transpose(0, 2, 1) + 1e-9 * np.eye(3)
        whiten = np.linalg.inv(np.linalg.cholesky(covs))
        batch = PointBatch(point_model, THETA_KEY, theta0, {0: fixture_key(0)}, fixture_of_pose, whiten=whiten)
    theta = theta0 + rng.normal(0, 1e-3, len(names))
    centre = np.array([0.45, 0.1, 0.15])
    unit = gtsam.noiseModel.Unit.Create(batch.dim)
    for k in range(5):
        factor = batch.factor(k, unit)

        def err(th, c, factor=factor):
            v = gtsam.Values()
            v.insert(THETA_KEY, th)
            v.insert(fixture_key(0), c)
            return factor.unwhitenedError(v)

        values = gtsam.Values()
        values.insert(THETA_KEY, theta)
        values.insert(fixture_key(0), centre)
        a, b = factor.linearize(values).jacobian()
        numeric = np.hstack([numericalDerivative21(err, theta, centre, delta=1e-7),
                             numericalDerivative22(err, theta, centre, delta=1e-7)])
        scale = np.max(np.abs(numeric))
        np.testing.assert_allclose(a, numeric, atol=1e-5 * scale)
        np.testing.assert_allclose(-b, err(theta, centre), rtol=1e-12)
