"""Encoder quantisation (thesis 4.3: the IRB 140 resolves 0.01 deg): the simulator rounds its readings, the
noise model holds the quantisation variance q^2/12 (``[joints] quantum``)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from graphcal.data.dataset import Dataset, load_dataset
from graphcal.errors import DatasetError
from graphcal.estimation.solve import solve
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
    assert sim.experiment()["joints"]["quantum"] == QUANTUM
    noisy = simulate(SimulationSpec(robot="irb140", n_poses=20, noise=1e-4, seed=2, quantum=QUANTUM))
    np.testing.assert_allclose(noisy.dataset().joint_noise, math.sqrt(1e-8 + QUANTUM**2 / 12), rtol=1e-12)


def test_the_noise_model_adds_the_quantisation_variance():
    sim = simulate(SimulationSpec(robot="irb140", n_poses=20, noise=1e-4, seed=2))
    exp = sim.experiment()
    per_joint = [0.0, QUANTUM, QUANTUM, 2 * QUANTUM, 2 * QUANTUM, 0.0]
    ds = Dataset.from_arrays({**exp, "joints": {"noise_sigma": 1e-4, "quantum": per_joint}}, sim.q_measured)
    np.testing.assert_allclose(ds.joint_noise, np.sqrt(1e-8 + np.square(per_joint) / 12), rtol=1e-12)
    plain = Dataset.from_arrays(exp, sim.q_measured)
    np.testing.assert_allclose(plain.joint_noise, 1e-4)
    for bad, message in ((-1e-4, "must not be negative"), (0.01, "deg")):
        with pytest.raises(DatasetError, match=message):
            Dataset.from_arrays({**exp, "joints": {"noise_sigma": 1e-4, "quantum": bad}}, sim.q_measured)


def test_a_quantised_dataset_solves_with_the_noise_it_declares(tmp_path, capsys):
    from graphcal.cli import main

    out = tmp_path / "quantised"
    assert main(["simulate", str(out), "--poses", "300", "--noise", "0", "--quantum", str(QUANTUM), "--seed", "4"]) == 0
    capsys.readouterr()
    config = tomllib.loads((out / "experiment.toml").read_text())
    assert config["joints"]["quantum"] == QUANTUM
    ds = load_dataset(out)
    np.testing.assert_allclose(ds.joint_noise, math.sqrt(1e-18 + QUANTUM**2 / 12), rtol=1e-12)
    result = solve(ds)
    assert result.converged and 0.8 < result.reduced_chi2 < 1.2, result.reduced_chi2
    one_line_error(capsys, ["simulate", tmp_path / "deg", "--quantum", "0.01"], "--quantum", "deg")
    assert not (tmp_path / "deg").exists()
