"""Encoder quantisation (thesis 4.3: the IRB 140 resolves 0.01 deg): the simulator rounds its readings, the
noise model holds the quantisation variance q^2/12."""

from __future__ import annotations

import math
import tomllib

import numpy as np

from graphcal.data.dataset import load_dataset
from graphcal.estimation.solve import solve
from graphcal.simulation.encoders import quantised_sigma
from graphcal.simulation.shadow import SimulationSpec, simulate
from tests.helpers import one_line_error

QUANTUM = math.radians(0.01)  # 1.745e-4 rad


def test_readings_are_multiples_of_the_quantum_and_err_by_its_uniform_variance():
    sim = simulate(SimulationSpec(robot="irb140", n_poses=300, noise=0.0, seed=2, quantum=QUANTUM))
    steps = sim.q_measured / QUANTUM
    assert np.abs(steps - np.round(steps)).max() < 1e-6
    error = sim.q_measured - sim.q_true
    assert np.abs(error).max() <= QUANTUM / 2 * (1 + 1e-9)
    assert abs(error.std() / (QUANTUM / math.sqrt(12)) - 1) < 0.05  # 1800 readings: a few % either way
    assert sim.experiment()["joints"]["noise_sigma"] == QUANTUM / math.sqrt(12)
    with_noise = simulate(SimulationSpec(robot="irb140", n_poses=20, noise=1e-4, seed=2, quantum=QUANTUM))
    assert math.isclose(with_noise.experiment()["joints"]["noise_sigma"], math.sqrt(1e-8 + QUANTUM**2 / 12))
    assert math.isclose(float(quantised_sigma(1e-4, QUANTUM)), math.sqrt(1e-8 + QUANTUM**2 / 12))


def test_the_noise_model_with_the_quantisation_variance_fits_the_residuals(tmp_path, capsys):
    from graphcal.cli import main

    out = tmp_path / "quantised"
    assert main(["simulate", str(out), "--poses", "300", "--noise", "0", "--quantum", str(QUANTUM), "--seed", "4"]) == 0
    capsys.readouterr()
    config = tomllib.loads((out / "experiment.toml").read_text())
    assert math.isclose(config["joints"]["noise_sigma"], QUANTUM / math.sqrt(12))
    result = solve(load_dataset(out))
    assert result.converged and 0.8 < result.reduced_chi2 < 1.2, result.reduced_chi2
    one_line_error(capsys, ["simulate", tmp_path / "deg", "--quantum", "0.01"], "quantum", "deg")
    assert not (tmp_path / "deg").exists()
