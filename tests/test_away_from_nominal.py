"""Identifiability decided where the robot is, not at its nominal geometry (issue 17, first part).

At the Panda's nominal geometry the ball lies on the joint-7 axis, so d6 and
theta6 are tied to alpha7, a7 and d7 there. A real ball sits millimetres off
the axis, and then the data see them. The solve judges the rank at a
solution with weak priors toward nominal and, when the data alone have full
rank there, estimates them with no prior.
"""

from __future__ import annotations

import numpy as np
import pytest

from graphcal.data.dataset import load_dataset
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.simulation.shadow import SimulationSpec, simulate

OFF_AXIS = {"tool_x": -5.7e-3, "tool_y": -4.3e-3}  # about 7 mm, as fits of real Panda recordings put it
ERRORS = {**OFF_AXIS, "d6": 1e-3, "theta6": 2e-3}
FREE = SolveOptions(free=("d6", "theta6"))


def _dataset(tmp_path, seed: int, errors: dict[str, float]):
    spec = SimulationSpec(robot="panda", n_poses=400, noise=1e-4, seed=seed, errors=errors)
    return load_dataset(simulate(spec).write(tmp_path / f"s{seed}"))


def test_a_ball_off_the_joint_axis_makes_d6_and_theta6_identifiable(tmp_path):
    """10 seeds: d6 and theta6, tied at nominal, are freed and recovered within 3 sigma; the report says why."""
    z = []
    for seed in range(10):
        result = solve(_dataset(tmp_path, seed, ERRORS), FREE)
        assert result.converged and result.rank.full_rank, result.message
        for name in ("d6", "theta6"):
            i = result.names.index(name)
            z.append((result.estimates[i] - result.nominal.value(name) - ERRORS[name]) / result.stddev[i])
    assert np.max(np.abs(z)) < 3, np.round(z, 2)
    text = result.report()
    assert "identifiable only away from nominal: tied at the nominal geometry through" in text
    assert "d6" in result.to_json()["identifiability"]["tied_at_nominal"]


def test_a_ball_on_the_axis_is_still_refused_with_the_dependency_named(tmp_path):
    """Tied even at the solution (the ball on the axis): rank-deficient, the groups named, as before."""
    result = solve(_dataset(tmp_path, 1, {"d6": 1e-3, "theta6": 2e-3}), FREE)
    assert result.status == "rank-deficient"
    assert "tried away from nominal (weak priors toward nominal): its scaled condition number" in result.message
    assert "theta6" in result.message and "d6" in result.message


@pytest.mark.parametrize("name", ["irb140_table52"])
def test_a_full_rank_start_is_untouched(name):
    """No tie at nominal: no weak-prior pass, no 'away from nominal' line (the thesis cases)."""
    result = solve(load_dataset(name))
    assert "tied_at_nominal" not in result.descriptions
    assert "away from nominal" not in result.report()


def test_the_finding_survives_a_noise_rescale_and_the_iteration_budget_holds(tmp_path):
    """Noise declared 5x too small (the solve rescales it) keeps the report line; max_iterations is a limit."""
    path = simulate(SimulationSpec(robot="panda", n_poses=400, noise=1e-4, seed=0, errors=ERRORS)).write(tmp_path / "s")
    toml = path / "experiment.toml"
    toml.write_text(toml.read_text().replace("noise_sigma = 0.0001", "noise_sigma = 2e-05"))
    result = solve(load_dataset(path), FREE)
    assert result.converged and result.options.noise_scale > 1.5  # the problem was rebuilt with an estimated scale
    assert "scaled by" in result.descriptions["noise"]
    assert "identifiable only away from nominal" in result.report()
    for limit in (2, 3, 6):
        capped = solve(load_dataset(path), SolveOptions(free=("d6", "theta6"), max_iterations=limit))
        assert capped.iterations <= limit, (limit, capped.iterations, capped.message)
