"""The predicted held-out error: noise part, parameter part and the model-error factor, on simulated sockets."""

from __future__ import annotations

import numpy as np
import pytest

from graphcal import load_robot
from graphcal.data.dataset import Dataset
from graphcal.estimation.heldout import excess_factor, model_error_factors
from graphcal.estimation.options import SolveOptions
from graphcal.simulation.shadow import reach_socket
from graphcal.studies.crossval import CrossValidation, crossval

#: Board placements, each two sockets 50 mm apart along y (m, base frame of the Panda).
BOARDS = ((0.45, 0.15, 0.1), (0.3, -0.4, 0.2), (0.55, -0.05, 0.35), (0.35, 0.35, 0.3), (0.5, -0.3, 0.05))


def _boards(true, n_per: int, seed: int, seat: float = 5e-5, noise: float = 1e-5) -> Dataset:
    """The true robot's ball in every socket of :data:`BOARDS` (off its centre by N(0, seat) per axis), joints read
    with N(0, noise): a dataset of the nominal Panda, one fixture group per board."""
    nominal = load_robot("panda")
    rng = np.random.default_rng(seed)
    q, fid, fixtures, distances = [], [], [], []
    for b, corner in enumerate(BOARDS):
        for s in range(2):
            centre = np.add(corner, (0.0, 0.05 * s, 0.0))
            q_true, _ = reach_socket(nominal, true, centre, n_per, rng, margin=0.05, seat=seat)
            q.append(q_true + rng.normal(0.0, noise, q_true.shape))
            fid += [2 * b + s] * n_per
            fixtures.append({"id": 2 * b + s, "centre": (centre + rng.normal(0, 3e-3, 3)).tolist(), "kind": "socket",
                             "group": f"board{b}"})
        distances.append({"between": [2 * b, 2 * b + 1], "distance": 0.05, "sigma": 1e-6})
    experiment = {"robot": "panda", "joints": {"noise_sigma": noise}, "fixture": fixtures,
                  "fixture_distance": distances}
    return Dataset.from_arrays(experiment, np.concatenate(q), np.array(fid))


def _errors(seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    nominal = load_robot("panda")
    return {n: rng.normal(0, 2e-4) for n in nominal.parameter_names
            if n not in nominal.fixed_default and not n.startswith(("tool", "a7", "d7", "alpha7", "d6", "theta6"))}


def test_excess_factor_is_the_median_share_of_the_excess_the_parameter_part_carries():
    noise = np.full(5, 3e-4)
    parameter = np.full(5, 1e-4)
    observed = np.hypot(noise, 2.0 * parameter)
    assert excess_factor(observed, noise, parameter) == pytest.approx(2.0)
    observed[0] = 5e-3  # one placement far off moves its own score, not the median
    assert excess_factor(observed, noise, parameter) == pytest.approx(2.0)
    assert excess_factor(noise * 0.9, noise, parameter) == 0.0  # below the noise: nothing for the parameters
    assert np.isnan(excess_factor(observed, noise, np.zeros(5)))
    # each row's factor leaves out every row that trains on or judges its held-out placement
    k = model_error_factors(np.array([1.0, 2.0, 3.0]), np.zeros(3), np.ones(3),
                            [{"a", "b"}, {"b", "c"}, {"a", "c"}], ["b", "c", "a"])
    np.testing.assert_allclose(k, [3.0, 1.0, 2.0])


#: The seating error is given (not estimated), a3 held at nominal: the two cases differ only in the true a3.
HELD = SolveOptions(fix=("a3",), socket_sigma=5e-5)


def test_data_that_follow_the_model_give_a_factor_near_1_and_an_honest_prediction():
    errors = _errors(11)
    errors["a3"] = 0.0  # held at its true value
    true = load_robot("panda").with_errors(errors)
    cv = crossval(_boards(true, 15, 11), (1,), HELD)
    t = cv.table()
    summary = cv.prediction_summary().loc[1]
    print("\n" + cv.report())
    assert 0.7 < summary["model_error_factor"] < 1.4
    assert 0.8 < summary["observed_over_predicted"] < 1.25
    assert 0.8 < summary["observed_over_uncalibrated"] < 1.25
    assert (t["predicted_parameter"] > 0).all() and (t["predicted_noise"] > 0).all()


def test_a_wrong_parameter_held_fixed_is_measured_as_model_error():
    """a3 is 0.2 mm off in the robot and held at nominal in the solve: the fit absorbs it on its placement, the
    covariance does not know it; the factor measured on the other placements does."""
    errors = _errors(11)
    errors["a3"] = 2e-4
    true = load_robot("panda").with_errors(errors)
    cv = crossval(_boards(true, 15, 11), (1,), HELD)
    summary = cv.prediction_summary().loc[1]
    print("\n" + cv.report())
    assert summary["observed_over_uncalibrated"] > 1.25
    assert summary["model_error_factor"] > 1.4
    assert 0.8 < summary["observed_over_predicted"] < 1.25
    # the fit to all placements carries the factor crossval measured; the JSON keeps it
    assert cv.predicted_all["model_error_factor"] == pytest.approx(summary["model_error_factor"])
    assert cv.predicted_all["factor_source"] == "crossval, trained on 1"
    assert cv.predicted_all["predicted"] > cv.predicted_all["uncalibrated"]
    back = CrossValidation.from_json(cv.to_json())
    assert back.report() == cv.report() and "one fit to all groups, predicted held-out" in back.report()


def test_a_socket_solve_reports_and_writes_its_predicted_held_out_error(tmp_path):
    """On data that follow the model the solve's prediction at virtual sockets matches what a placement it did not
    see shows; the report and the result JSON carry it, and it reads back."""
    from graphcal.estimation.result import CalibrationResult
    from graphcal.estimation.solve import solve
    from graphcal.studies.crossval import fixture_groups, judge, restrict

    errors = _errors(11)
    errors["a3"] = 0.0
    ds = _boards(load_robot("panda").with_errors(errors), 15, 11)
    groups = fixture_groups(ds)
    train = restrict(ds, groups["board0"] + groups["board1"])
    result = solve(train, HELD)
    p = result.held_out
    assert p is not None and p.factor == 1.0 and p.factor_source == "none" and "virtual sockets" in p.configurations
    assert p.noise > 0 and p.parameter > 0
    observed = np.median([judge(result.identified, ds, groups[g])[0] for g in ("board2", "board3", "board4")])
    print(f"\nobserved {observed * 1e6:.1f} um, predicted {p.predicted * 1e6:.1f} um")
    assert 0.7 < observed / p.predicted < 1.4, (observed, p)
    text = result.report()
    assert "predicted held-out = " in text and "graphcal crossval measures it" in text
    data = result.to_json()
    assert data["predicted_held_out"]["predicted"] == pytest.approx(p.predicted)
    back = CalibrationResult.from_json(data)
    assert back.held_out == p and back.report() == text


def test_a_seating_at_its_bound_scales_the_prediction_by_the_full_reduced_chi_square():
    from dataclasses import replace

    from graphcal.estimation.heldout import model_scale
    from graphcal.estimation.solve import solve
    from graphcal.studies.crossval import fixture_groups, restrict

    ds = _boards(load_robot("panda").with_errors(_errors(11)), 15, 11)
    result = solve(restrict(ds, fixture_groups(ds)["board0"]))
    assert result.seating[1] is not None and 0 < result.seating[0]  # estimated, inside its range
    assert model_scale(result) == 1.0
    at_zero = replace(result, seating=(0.0, float("nan")), chi2=4.0 * result.dof)
    assert model_scale(at_zero) == pytest.approx(4.0)
    undefined = replace(result, reduced_chi2_inliers=float("nan"), chi2=2.0 * result.dof)
    assert model_scale(undefined) == pytest.approx(2.0)
