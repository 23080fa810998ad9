"""Acceptance: graphcal against a simulator and ML fit that share no code with it.

``tests/independent_sim.py`` simulates a true IRB140 on a ball-bar with its
own forward kinematics, writes the dataset per the contract, and identifies
the robot with scipy's least_squares. graphcal, through its public API only,
must identify a model whose tool positions near the measured region are as
good as that maximum-likelihood reference (within 1.5x), and far better than
the nominal model.
"""

from __future__ import annotations

import numpy as np
import pytest

from graphcal.data.dataset import load_dataset
from graphcal.estimation.solve import solve

from .independent_sim import NOMINAL_DH, ml_fit, position_error, simulate


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_graphcal_matches_independent_ml_fit(tmp_path, seed):
    sim = simulate(seed, n_poses=300, noise_sigma=1e-4)
    path = sim.write(tmp_path / f"independent_{seed}")

    dataset = load_dataset(path)
    np.testing.assert_array_equal(dataset.q_measured, sim.q_measured)  # the file round-trips exactly

    result = solve(dataset)
    assert result.status == "converged", result.message
    dh_graphcal = np.asarray(result.identified.dh, dtype=float)
    assert dh_graphcal.shape == (6, 4)

    fit = ml_fit(sim.q_measured, sim.noise_sigma, sim.rod_true, sim.centre_guess)
    assert fit.success

    q_test = sim.test_poses(spread=0.05)
    err_graphcal = position_error(dh_graphcal, sim.dh_true, q_test)
    err_ml = position_error(fit.dh, sim.dh_true, q_test)
    err_nominal = position_error(NOMINAL_DH, sim.dh_true, q_test)
    print(
        f"\nseed {seed}: rms tool-position error on {len(q_test)} held-out poses: "
        f"graphcal {err_graphcal * 1e6:.1f} um, ML fit {err_ml * 1e6:.1f} um, "
        f"nominal {err_nominal * 1e6:.1f} um (graphcal/ML {err_graphcal / err_ml:.3f})"
    )

    assert err_graphcal <= 1.5 * err_ml
    assert err_graphcal < 0.3 * err_nominal
    assert err_ml < 0.3 * err_nominal
