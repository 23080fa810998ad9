"""The generalisation check of every solve: a verdict ok / doubtful / poor with its reasons, in the report and the
result JSON (``checks.generalisation``)."""

from __future__ import annotations

import json

import numpy as np

from graphcal import SimulationSpec, SolveOptions, load_dataset, simulate, solve
from graphcal.estimation.result import CalibrationResult
from graphcal.robot.kinematics import tool_positions


def _true_error(model, true, seed=1):
    q = np.random.default_rng(seed).uniform(true.lower, true.upper, (500, true.n_joints))
    return float(np.sqrt(np.mean(np.sum((tool_positions(model, q) - tool_positions(true, q)) ** 2, axis=1))))


def test_a_calibration_that_generalises_is_ok_and_the_json_says_so(tmp_path):
    sim = simulate(SimulationSpec(n_poses=500, seed=4))
    result = solve(load_dataset(sim.write(tmp_path / "ds")))
    assert _true_error(result.identified, sim.true) < 0.2 * _true_error(sim.nominal, sim.true)
    check = result.generalisation
    assert check.verdict == "ok" and check.reasons == () and check.ratio > 3
    data = json.loads(result.json_text())
    assert data["checks"]["generalisation"]["verdict"] == "ok" and data["checks"]["generalisation"]["reasons"] == []
    assert "generalisation     = ok" in result.report()
    again = CalibrationResult.from_json(data)  # read back: the same verdict from the recorded covariance
    assert again.generalisation.verdict == "ok" and abs(again.generalisation.ratio - check.ratio) < 1e-6 * check.ratio


def test_a_calibration_worse_than_nominal_at_random_configurations_is_poor(tmp_path):
    """The nominal model is nearly right (20 um) and 60 noisy poses cannot pin the parameters down: the calibrated
    model is a millimetre off at random in-limit configurations, and its own covariance predicts as much."""
    sim = simulate(SimulationSpec(n_poses=60, seed=3, errors={"a2": 2e-5}, noise=3e-4))
    result = solve(load_dataset(sim.write(tmp_path / "ds")))
    assert result.converged
    assert _true_error(result.identified, sim.true) > 10 * _true_error(sim.nominal, sim.true)
    check = result.generalisation
    assert check.verdict == "poor" and check.ratio < 2, check
    assert check.reasons[0].startswith("prediction:") and "no better than nominal" in check.reasons[0]
    data = json.loads(result.json_text())["checks"]["generalisation"]
    assert data["verdict"] == "poor" and data["signals"]["prediction"] == "poor"
    assert "generalisation     = poor: prediction:" in result.report()


def test_residuals_far_above_the_declared_noise_are_model_inadequacy(tmp_path):
    """The joints scatter 1e-4 rad and the dataset declares 1e-5, the noise scale held at 1: the inlier reduced
    chi-square is far beyond its 99.9 % quantile, and the verdict says why."""
    sim = simulate(SimulationSpec(n_poses=300, seed=5))
    path = sim.write(tmp_path / "ds")
    toml = path / "experiment.toml"
    toml.write_text(toml.read_text().replace("noise_sigma = 0.0001", "noise_sigma = 1e-05"))
    result = solve(load_dataset(path), SolveOptions(noise_scale=1.0))
    check = result.generalisation
    assert check.verdict == "poor" and check.signals["residuals"] == "poor", check
    assert any(r.startswith("model inadequacy:") and "reduced chi-square" in r for r in check.reasons)
    assert np.isfinite(check.chi2_limit) and 1.0 < check.chi2_limit < 1.5


def test_the_chi_square_quantile_without_scipy_is_within_a_percent():
    from graphcal.estimation.generalisation import chi2_quantile

    # scipy.stats.chi2.ppf(0.999, dof)
    exact = {10: 29.588298445074, 30: 59.703064304430, 100: 149.449252779039, 1000: 1143.917092619679}
    for dof, value in exact.items():
        assert abs(chi2_quantile(0.999, dof) / value - 1) < 0.006, dof


def test_a_solve_that_did_not_converge_is_at_best_doubtful():
    result = solve(load_dataset("irb140_table52"), SolveOptions(max_iterations=2))
    assert result.status == "max-iterations"
    check = result.generalisation
    assert check.verdict in ("doubtful", "poor") and check.signals["status"] == "doubtful"
    assert any(r.startswith("the solve did not converge (max-iterations)") for r in check.reasons)


def test_a_robot_with_a_continuous_joint_is_judged_over_one_turn_of_it(tmp_path):
    """A continuous joint has no limits (+/- inf): the random configurations turn it once round."""
    from pathlib import Path

    urdf = (Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "iiwa14.urdf").read_text()  # vendored, MIT
    (tmp_path / "c.urdf").write_text(urdf.replace('type="revolute"', 'type="continuous"', 1))
    sim = simulate(SimulationSpec(robot=str(tmp_path / "c.urdf"), tip="ball_link", n_poses=150, seed=4))
    result = solve(load_dataset(sim.write(tmp_path / "ds")))
    assert result.nominal.lower[0] == -np.inf
    check = result.generalisation
    assert check.verdict == "ok" and np.isfinite(check.ratio) and check.predicted_error > 0
