"""The solve's numbers do not move when it is made faster.

``tests/data/solve_reference.json`` holds the estimates and stds of the
solve (default options but the weak priors, with the noise model at the
current parameters) on the bundled dataset and on 12,000 simulated poses
(seed 12000, Table 5.2 errors). Every estimate must stay within 1e-3 of its
std and every std within 0.1 %; a change of the estimator itself writes the
file again, with its shifts stated in the commit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graphcal.data.dataset import load_dataset
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.simulation.shadow import THESIS_TABLE_5_2, SimulationSpec, simulate

REFERENCE = json.loads((Path(__file__).parent / "data" / "solve_reference.json").read_text())


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_estimates_and_stds_as_before_the_speed_work(name, tmp_path):
    if name == "sim12000":
        spec = SimulationSpec(n_poses=12000, seed=12000, errors=THESIS_TABLE_5_2)
        dataset = load_dataset(simulate(spec).write(tmp_path / "s"))
    else:
        dataset = load_dataset(name)
    ref = REFERENCE[name]
    result = solve(dataset, SolveOptions(weak_priors=False))
    assert result.status == ref["status"] == "converged"
    assert list(result.names) == ref["names"]
    std = np.asarray(ref["stddev"])
    shift = np.abs(result.estimates - np.asarray(ref["estimates"])) / std
    assert shift.max() < 1e-3, dict(zip(result.names, shift.round(6), strict=True))
    ratio = result.stddev / std - 1
    assert np.abs(ratio).max() < 1e-3, dict(zip(result.names, ratio.round(6), strict=True))
