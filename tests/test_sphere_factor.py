"""The sphere factor's analytic Jacobians against GTSAM's numerical derivatives."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.utils.numerical_derivative import numericalDerivative11

from factors.sphere import SphereBatch, sphere_residual
from graphcal import jacobians, load_robot
from graphcal.data.dataset import load_dataset
from graphcal.estimation.graph import STATE_KEY, build_problem
from graphcal.estimation.options import SolveOptions
from graphcal.robot.kinematics import tool_positions

from .helpers import random_joints


def _point_model(model, q, names):
    def point_model(theta, part=slice(None)):
        jac = jacobians(model.with_parameters(dict(zip(names, theta.tolist(), strict=True))), q[part], names)
        return jac.position, jac.parameters

    return point_model


def _values(x):
    v = gtsam.Values()
    v.insert(STATE_KEY, np.asarray(x, dtype=float))
    return v


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_factor_jacobians_match_numerical_derivative(seed):
    """State: theta (P), fixture 0's centre, fixture 1's centre, the rod; one key per factor."""
    model = load_robot("irb140")
    names = model.parameter_names
    p = len(names)
    q = random_joints(model, 6, seed=seed)
    fixture_of_pose = np.array([0, 0, 1, 1, 0, 1])
    batch = SphereBatch(_point_model(model, q, names), STATE_KEY, p + 7, slice(0, p), model.parameter_vector(names),
                        {0: p, 1: p + 3}, fixture_of_pose, p + 6, 0.25)
    rng = np.random.default_rng(seed)
    theta = model.parameter_vector(names) + rng.normal(0, 1e-3, p)
    centres = {0: np.array([0.45, 0.1, 0.15]), 1: np.array([0.4, -0.2, 0.3])}
    x = np.concatenate([theta, centres[0], centres[1], [0.27]])
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 1e-4)
    ball = tool_positions(model.with_parameters(dict(zip(names, theta.tolist(), strict=True))), q)
    for k in range(len(q)):
        factor = batch.factor(k, noise)
        assert factor.keys() == [STATE_KEY]

        def err(z, factor=factor):
            return factor.unwhitenedError(_values(z))

        # the residual itself, from the robot's forward kinematics
        f = int(fixture_of_pose[k])
        assert err(x)[0] == pytest.approx(np.linalg.norm(ball[k] - centres[f]) - 0.27, abs=1e-12)
        a, _ = factor.linearize(_values(x)).jacobian()
        a = a * 1e-4  # JacobianFactor stores whitened blocks: undo the 1/sigma
        numeric = numericalDerivative11(err, x, delta=1e-6)
        assert a.shape == numeric.shape == (1, p + 7)
        np.testing.assert_allclose(a, numeric, atol=1e-8)
        other = p + 3 * (1 - f)  # the other fixture's centre does not enter
        assert np.all(a[0, other : other + 3] == 0.0)


def test_batch_caches_one_evaluation_per_point():
    ds = load_dataset("irb140_table52")
    problem = build_problem(ds, SolveOptions())
    before = problem.batch.evaluations
    problem.graph.error(problem.initial)
    problem.graph.linearize(problem.initial)
    problem.whitened_jacobian(problem.initial, robust=True)  # the numpy side reads the same evaluation
    problem.pose_residuals(problem.initial)
    assert problem.batch.evaluations == before + 1  # all 400 factors served by one vectorised pass
    x = problem.vector_at(problem.initial)
    x[problem.layout.column("fixture0_x")] += 1e-4
    problem.graph.error(_values(x))
    assert problem.batch.evaluations == before + 2
    problem.graph.linearize(_values(x))  # LM linearises at the point it accepted: no new evaluation
    problem.whitened_jacobian(_values(x))
    assert problem.batch.evaluations == before + 2
    # the factors' check is exact: one ulp in one entry, or a NaN, is a new point, and each factor's row is
    # the one a fresh evaluation there gives
    fresh = build_problem(ds, SolveOptions())
    for name, value in (("a2", np.nextafter(x[problem.layout.column("a2")], np.inf)), ("fixture0_y", np.nan),
                        ("fixture0_y", np.inf), ("fixture0_y", -np.inf), ("fixture0_y", -np.inf)):
        y = x.copy()
        y[problem.layout.column(name)] = value
        with np.errstate(invalid="ignore"):  # an infinite centre: inf / inf in the unit vector, as expected
            error = problem.graph.at(7).unwhitenedError(_values(y))
            np.testing.assert_array_equal(error, fresh.graph.at(7).unwhitenedError(_values(y)))
    # each change a new point (+inf after NaN, -inf after +inf), the repeated -inf the same one
    assert problem.batch.evaluations == before + 2 + 4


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
    theta0 = model.parameter_vector(names)
    p = len(names)
    if kind == "sphere":
        whiten = 1.0 / rng.uniform(5e-5, 2e-4, 5)
        batch = SphereBatch(_point_model(model, q, names), STATE_KEY, p + 3, slice(0, p), theta0, {0: p},
                            fixture_of_pose, None, 0.25, whiten=whiten)
    else:
        a = rng.normal(0, 1e-4, (5, 3, 3))
        covs = a @ a.transpose(0, 2, 1) + 1e-9 * np.eye(3)
        whiten = np.linalg.inv(np.linalg.cholesky(covs))
        batch = PointBatch(_point_model(model, q, names), STATE_KEY, p + 3, slice(0, p), theta0, {0: p},
                           fixture_of_pose, whiten=whiten)
    x = np.concatenate([theta0 + rng.normal(0, 1e-3, p), [0.45, 0.1, 0.15]])
    unit = gtsam.noiseModel.Unit.Create(batch.dim)
    for k in range(5):
        factor = batch.factor(k, unit)

        def err(z, factor=factor):
            return factor.unwhitenedError(_values(z))

        a, b = factor.linearize(_values(x)).jacobian()
        numeric = numericalDerivative11(err, x, delta=1e-7)
        scale = np.max(np.abs(numeric))
        np.testing.assert_allclose(a, numeric, atol=1e-5 * scale)
        np.testing.assert_allclose(-b, err(x), rtol=1e-12)


@pytest.mark.parametrize("kind", ["sphere", "socket"])
def test_chunked_evaluation_matches_one_pass(kind, monkeypatch):
    """The batch evaluates CHUNK poses at a time; the rows do not depend on where the chunks fall."""
    import factors.batch as batch_module
    from factors.point import PointBatch

    model = load_robot("irb140")
    names = model.parameter_names
    p = len(names)
    q = random_joints(model, 11, seed=5)
    fixture_of_pose = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1, 0])
    rng = np.random.default_rng(5)
    theta0 = model.parameter_vector(names)
    if kind == "sphere":
        make = lambda: SphereBatch(_point_model(model, q, names), STATE_KEY, p + 7, slice(0, p), theta0,  # noqa: E731
                                   {0: p, 1: p + 3}, fixture_of_pose, p + 6, 0.25,
                                   whiten=1.0 / rng.uniform(5e-5, 2e-4, 11))
    else:
        w = np.linalg.inv(np.linalg.cholesky(np.eye(3) * 1e-8 + np.einsum("nij,nkj->nik",
                                                                          *(2 * [rng.normal(0, 1e-4, (11, 3, 3))]))))
        make = lambda: PointBatch(_point_model(model, q, names), STATE_KEY, p + 6, slice(0, p), theta0,  # noqa: E731
                                  {0: p, 1: p + 3}, fixture_of_pose, whiten=w)
    one = make()
    x = np.concatenate([theta0 + rng.normal(0, 1e-3, p), [0.45, 0.1, 0.15, 0.4, -0.2, 0.3],
                        [0.27] if kind == "sphere" else []])
    want = one.state_rows(_values(x)), one.residuals(_values(x))
    monkeypatch.setattr(batch_module, "CHUNK", 4)
    chunked = one.__class__.__new__(one.__class__)
    chunked.__dict__.update({**one.__dict__, "_memo": None})
    got = chunked.state_rows(_values(x)), chunked.residuals(_values(x))
    np.testing.assert_array_equal(got[0][0], want[0][0])
    np.testing.assert_array_equal(got[0][1], want[0][1])
    np.testing.assert_array_equal(got[1], want[1])
    assert want[0][1].shape == (11, one.dim, x.size)
