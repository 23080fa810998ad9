"""The outlier list does not grow with N on data that follow the noise model (issue 15, item 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import graphcal
from graphcal.estimation.outliers import FALSE_ALARM, expected_by_chance, pose_thresholds, tail, threshold
from graphcal.simulation.shadow import SimulationSpec, simulate


def test_tails_against_monte_carlo():
    rng = np.random.default_rng(1)
    z1 = np.abs(rng.standard_normal(2_000_000))
    z3 = np.linalg.norm(rng.standard_normal((2_000_000, 3)), axis=1)
    for t in (1.0, 2.0, 3.0):
        assert tail(t, 1) == pytest.approx(np.mean(z1 > t), rel=0.02)
        assert tail(t, 3) == pytest.approx(np.mean(z3 > t), rel=0.02)
    assert tail(3.0, 1) == pytest.approx(0.0027, rel=0.01)


@pytest.mark.parametrize("n", [10, 400, 12_000, 200_000])
def test_the_threshold_keeps_the_chance_count_at_the_false_alarm_rate(n):
    t = threshold(n, 1)
    assert t >= 3.0
    assert n * tail(t, 1) == pytest.approx(FALSE_ALARM, rel=1e-6) or t == 3.0
    assert expected_by_chance(np.ones(n, dtype=int)) <= FALSE_ALARM * (1 + 1e-6)
    assert threshold(n, 3) > t  # a 3-D norm is larger than a 1-D |z| at the same probability


def test_gaussian_residuals_of_200000_poses_give_no_outlier_list():
    """A fixed 3-sigma line flags 0.27 % here (about 540 poses); the N-aware threshold about none."""
    rng = np.random.default_rng(7)
    z = rng.standard_normal(200_000)
    fixed_3_sigma = int(np.sum(np.abs(z) > 3.0))
    flagged = int(np.sum(np.abs(z) > pose_thresholds(np.ones(z.size, dtype=int))))
    assert 450 < fixed_3_sigma < 650
    assert flagged <= 2


def test_a_clean_simulated_solve_lists_no_outliers_and_says_what_chance_predicts(tmp_path):
    sim = simulate(SimulationSpec(robot="irb140", n_poses=5000, seed=21))
    result = graphcal.solve(graphcal.load_dataset(sim.write(tmp_path / "ds")))
    assert len(result.outliers) <= 1
    data = result.to_json()
    stats = data.get("statistics", data)
    assert math.isclose(stats["outliers_expected_by_chance"], FALSE_ALARM, rel_tol=1e-6)
    assert stats["outlier_thresholds"]["sphere"] == pytest.approx(threshold(5000, 1))
    assert "expected by chance in 5000 poses" in result.report()


def test_the_robust_threshold_of_a_socket_pose_is_the_chi_quantile_of_the_same_tail(tmp_path):
    """A clean 3-row socket pose has a chi-3 Mahalanobis norm, beyond 3 for 2.9 % of clean poses: the Huber
    threshold on it is 3.76 (the tail of 3 sigma on one row), so clean poses between 3 and 3.76 keep their
    full weight in the graph GTSAM solves and in the rows the covariance is taken from."""
    from graphcal.estimation.graph import build_problem
    from graphcal.estimation.noise import robust_loss
    from graphcal.estimation.outliers import equivalent_threshold

    assert equivalent_threshold(3.0, 3) == pytest.approx(3.7625, abs=1e-4)
    assert tail(equivalent_threshold(3.0, 3), 3) == pytest.approx(tail(3.0, 1), rel=1e-9)
    sim = simulate(SimulationSpec(n_poses=400, seed=4, errors={}, fixture_kind="socket", fixture_guess_error=0.0,
                                  fixtures=((0.45, 0.1, 0.15), (0.4, -0.2, 0.25)), distance_sigma=1e-5))
    ds = graphcal.load_dataset(sim.write(tmp_path / "ds"))
    problem = build_problem(ds, graphcal.SolveOptions(socket_sigma=0.0))
    values = problem.initial
    z = problem.pose_residuals(values)[1][problem.socket_index]
    between = (z > 3.0) & (z <= 3.7)
    assert between.sum() >= 3  # clean poses the old 3-sigma threshold down-weighted
    assert problem.sphere_index.size == 0  # the graph's first factors are the socket poses', in order
    factor_error = np.array([problem.graph.at(i).error(values) for i in range(problem.socket_index.size)])
    np.testing.assert_allclose(factor_error[between], 0.5 * z[between] ** 2, rtol=1e-9)
    np.testing.assert_allclose(factor_error,
                               robust_loss(z, "huber", equivalent_threshold(3.0, 3)), rtol=1e-9)
    jac, res = problem.whitened_jacobian(values, robust=True)
    plain = problem.whitened_jacobian(values, robust=False)[1]
    rows = problem.sphere_index.size + 3 * np.flatnonzero(between)[:, None] + np.arange(3)
    np.testing.assert_allclose(res[rows], plain[rows], rtol=1e-12)
