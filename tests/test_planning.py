"""Planning before measuring (issue 19): the predicted uncertainty of a program against simulated runs of it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.estimation.solve import solve
from graphcal.program.program import make_program
from graphcal.simulation.program_run import simulate_program
from graphcal.studies.planning import predict, relative_differences

FIXTURE, ROD = (0.35, -0.3, 0.2), 0.25


@pytest.fixture(scope="module")
def program():
    return make_program("irb140", FIXTURE, ROD)


def test_the_prediction_is_what_a_simulated_run_of_the_program_gives(program, tmp_path):
    prediction = predict(program, noise=1e-4)
    assert prediction.n_poses == program.n_recorded and prediction.rank == prediction.n_params
    assert set(prediction.fixed) >= {"d1", "theta1", "alpha6"}
    worst = []
    for seed in (1, 2):
        sim = simulate_program(program, noise=1e-4, seed=seed)
        result = solve(load_dataset(sim.write(tmp_path / f"run{seed}")))
        assert result.converged
        rel = relative_differences(prediction, dict(zip(result.names, result.stddev)))
        assert set(rel) == set(prediction.std)  # every free parameter and fixture coordinate
        worst.append(max(abs(v) for v in rel.values()))
    assert max(worst) < 0.20, worst  # each std within 20 %


def test_the_prediction_scales_with_the_noise_and_knows_the_rod_prior(program):
    a, b = predict(program, noise=1e-4), predict(program, noise=2e-4)
    ratios = np.array([b.std[n] / a.std[n] for n in a.std])
    # linear in the joint noise, but for the weak priors toward nominal (10 mm / 50 mrad), which do not scale
    assert np.allclose(ratios, 2.0, rtol=0.02) and np.all(ratios < 2.0)
    with_prior = predict(program, noise=1e-4, rod_length_sigma=1e-5)
    assert "rod_length" in with_prior.std and "rod_length" not in a.std
    assert with_prior.std["rod_length"] <= 1e-5


def test_plan_and_program_predict_print_the_same_stds(tmp_path, capsys):
    csv = tmp_path / "p.csv"
    args = ["--robot", "irb140", "--fixture", ",".join(map(str, FIXTURE)), "--rod-length", str(ROD)]
    assert main(["program", *args, "--csv", str(csv), "--predict"]) == 0
    printed = capsys.readouterr().out
    assert "[[Prediction]] irb140: " in printed and "nothing measured" in printed
    out = tmp_path / "plan.json"
    assert main(["plan", str(csv), "--json", str(out)]) == 0
    planned = capsys.readouterr().out
    assert planned.split("[[Prediction]]")[1].split("wrote")[0] == printed.split("[[Prediction]]")[1].split("wrote")[0]
    data = json.loads(out.read_text())
    assert data["rank"] == data["n_params"] and data["std"]["alpha5"] > 0
    assert main(["plan", str(tmp_path / "missing.csv")]) == 2
