"""The noise model at the current parameters: its derivatives, and an estimator whose lengths are unbiased.

The poses' noise is in the joints, so each residual's std scales with every
length. Whitened at the start and held, the solve shrinks every length to
lower its chi-square where only a prior sets the scale (the rod came out
0.242989 m against a true 0.245 m, -4.0 std, on 2,000 poses with a 0.5 mm rod
sigma). Whitened at the current parameters, with the whitening's derivative
in the Jacobian, the scale is the prior's and the z-scores are standard.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graphcal import SimulationSpec, SolveOptions, load_dataset, load_robot, simulate, solve
from graphcal.estimation.graph import build_problem, values_from_vector
from graphcal.estimation.noise import sphere_sigmas
from graphcal.robot.kinematics import jacobians, second_order_jacobians

from .helpers import random_joints

URDF = Path(__file__).resolve().parent / "data" / "mukca" / "urdf"  # vendored, MIT (data/mukca/LICENSE)


@pytest.mark.parametrize("robot", ["irb140", "panda", "urdf-iiwa14"])
def test_joint_jacobian_derivatives_are_the_finite_differences(robot):
    model = load_robot(URDF / "iiwa14.urdf", tip="ball_link") if robot.startswith("urdf") else load_robot(robot)
    q = random_joints(model, 7, seed=3)
    names = model.parameter_names
    so = second_order_jacobians(model, q, names)
    plain = jacobians(model, q, names)
    np.testing.assert_allclose(so.first.position, plain.position, atol=1e-15)
    np.testing.assert_allclose(so.first.parameters, plain.parameters, atol=1e-15)
    h = 1e-6
    for c, name in enumerate(names):
        up, down = (model.with_parameters({name: model.value(name) + s}) for s in (h, -h))
        fd = (jacobians(up, q, ()).joints - jacobians(down, q, ()).joints) / (2 * h)
        np.testing.assert_allclose(so.joints_by_parameter[..., c], fd, atol=1e-8, err_msg=name)
    for j in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[j] = h
        fd = (jacobians(model, q + dq, ()).joints - jacobians(model, q - dq, ()).joints) / (2 * h)
        np.testing.assert_allclose(so.joints_by_joint[..., j], fd, atol=1e-8, err_msg=f"q{j + 1}")


def _problem_fd(problem, x, h=1e-7):
    cols = []
    for k in range(x.size):
        step = np.zeros_like(x)
        step[k] = h
        up = problem.whitened_jacobian(values_from_vector(problem, x + step))[1]
        down = problem.whitened_jacobian(values_from_vector(problem, x - step))[1]
        cols.append((up - down) / (2 * h))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("case", ["sphere", "socket", "compliance"])
def test_the_whitened_jacobian_is_the_finite_difference_of_the_whitened_residuals(tmp_path, case):
    """Rows ``W(x) r(x)``: the Jacobian the factors give GTSAM holds the whitening's own change."""
    spec = {"sphere": SimulationSpec(n_poses=40, seed=2),
            "socket": SimulationSpec(n_poses=40, seed=2, fixture_kind="socket",
                                     fixtures=((0.45, 0.1, 0.15), (0.4, -0.2, 0.25)), distance_sigma=1e-5),
            "compliance": SimulationSpec(n_poses=40, seed=2, gravity=True, torque_noise=0.002,
                                         spring_constant_sigma=(0.006, 0.008, 0.01, 0.009, 0.04, 0.3))}[case]
    ds = load_dataset(simulate(spec).write(tmp_path / "ds"))
    options = SolveOptions(compliance=("spring2", "spring3")) if case == "compliance" else SolveOptions()
    problem = build_problem(ds, options)
    x = problem.vector_at(problem.initial) + np.random.default_rng(0).normal(0, 1e-4, problem.layout.n_state)
    jac, _ = problem.whitened_jacobian(values_from_vector(problem, x))
    jac = np.array(jac)
    fd = _problem_fd(problem, x)
    scale = np.max(np.abs(fd), axis=0)
    assert np.max(np.abs(jac - fd) / scale) < 1e-5


def test_the_stds_follow_the_parameters(tmp_path):
    """At the solution the per-pose stds are the joint noise through the identified model's Jacobian."""
    sim = simulate(SimulationSpec(n_poses=60, seed=5))
    ds = load_dataset(sim.write(tmp_path / "ds"))
    problem = build_problem(ds)
    x = problem.vector_at(problem.initial)
    x[: len(problem.layout.free)] *= 1.01  # every parameter 1 % larger: every length, every angle
    values = values_from_vector(problem, x)
    model = problem.model_at(values)
    centres = {fid: x[problem.layout.centre_column(fid): problem.layout.centre_column(fid) + 3]
               for fid in problem.layout.fixture_ids}
    var_q = np.broadcast_to(ds.joint_noise**2, ds.q.shape)
    expected = sphere_sigmas(ds, model, centres, SolveOptions(), var_q, np.arange(ds.n_poses))
    np.testing.assert_allclose(problem.sigmas_at(values), expected, rtol=1e-12)
    assert np.max(np.abs(problem.sigmas_at(values) / problem.sigmas - 1)) > 1e-3


LENGTHS = ("a1", "a2", "d4", "d6")


def test_lengths_are_unbiased_where_a_rod_prior_sets_the_scale(tmp_path):
    """Over 150 seeds (300 poses each, a rod measured to 2 mm, the measurement drawn around the truth), the
    z-scores of the rod and the scale chain's lengths have mean within +/- 0.3 and rms within 0.8-1.25.
    Held at the start, the noise model gave every length about -2.7 std here."""
    sigma_rod = 0.002
    z = []
    for seed in range(150):
        sim = simulate(SimulationSpec(n_poses=300, seed=100 + seed, rod_length_sigma=sigma_rod))
        ds = load_dataset(sim.write(tmp_path / f"s{seed}"))
        measured = sim.rod_length + np.random.default_rng(seed).normal(0.0, sigma_rod)
        result = solve(replace(ds, rod_length=measured))
        table = result.table()
        truth = {n: sim.true.value(n) for n in LENGTHS}
        row = [(result.rod_length - sim.rod_length) / result.rod_length_std]
        row += [(table.loc[n, "estimate"] - truth[n]) / table.loc[n, "stddev"] for n in LENGTHS]
        z.append(row)
    z = np.array(z)
    mean, rms = z.mean(axis=0), np.sqrt(np.mean(z**2, axis=0))
    print("mean", np.round(mean, 3), "rms", np.round(rms, 3))
    assert np.all(np.abs(mean) < 0.3), mean
    assert np.all((rms > 0.8) & (rms < 1.25)), rms
