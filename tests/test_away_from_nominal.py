"""Identifiability decided where the robot is, not at its nominal geometry (issue 17).

At the Panda's nominal geometry the ball lies on the joint-7 axis, so d6 and
theta6 are tied to alpha7, a7 and d7 there. A real ball sits millimetres off
the axis, and then the data see them. The solve judges the rank of the data
alone at a solution with weak priors toward nominal and, when it is full
there, estimates them; the built-in Panda frees them by default
(``free_if_identified``) and holds them at nominal, saying why, where the
data do not see them.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from graphcal.data.dataset import load_dataset
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.resolve import resolve_result_json
from graphcal.estimation.solve import solve
from graphcal.simulation.shadow import SimulationSpec, simulate

OFF_AXIS = {"tool_x": -5.7e-3, "tool_y": -4.3e-3}  # about 7 mm, as fits of real Panda recordings put it
ERRORS = {**OFF_AXIS, "d6": 1e-3, "theta6": 2e-3}
FREE = SolveOptions(free=("d6", "theta6"))


def _dataset(tmp_path, seed: int, errors: dict[str, float]):
    spec = SimulationSpec(robot="panda", n_poses=400, noise=1e-4, seed=seed, errors=errors)
    return load_dataset(simulate(spec).write(tmp_path / f"s{seed}"))


def test_a_ball_off_the_joint_axis_makes_d6_and_theta6_identifiable(tmp_path):
    """10 seeds: the default solve frees d6 and theta6 (tied at nominal) and recovers them within 3 sigma;
    the report says they are identified only away from nominal."""
    z = []
    for seed in range(10):
        result = solve(_dataset(tmp_path, seed, ERRORS))
        assert {"d6", "theta6"} <= set(result.layout.free)
        assert result.converged and result.rank.full_rank, result.message
        for name in ("d6", "theta6"):
            i = result.names.index(name)
            z.append((result.estimates[i] - result.nominal.value(name) - ERRORS[name]) / result.stddev[i])
    assert np.max(np.abs(z)) < 3, np.round(z, 2)
    text = result.report()
    assert "identifiable only away from nominal: " in text and "; tied at the nominal geometry through" in text
    assert "d6" in result.to_json()["identifiability"]["tied_at_nominal"]
    assert {"d6", "theta6"} <= set(result.to_json()["identifiability"]["identified_away_from_nominal"])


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
    assert result.diagnostics.tied is None and result.diagnostics.held is None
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


def test_the_default_holds_d6_and_theta6_at_nominal_where_the_data_do_not_see_them(tmp_path):
    """A ball on the joint-7 axis: the default solve converges with d6 and theta6 held, and says why."""
    ds = _dataset(tmp_path, 1, {"a4": 2e-4})
    result = solve(ds)
    assert result.converged, result.message
    assert {"d6", "theta6"} <= set(result.layout.fixed)
    assert result.to_json()["identifiability"]["held_at_nominal"] == ["d6", "theta6"]
    text = result.report()
    assert "held at nominal" in text and "free by default only where the data identify them" in text
    held = result.diagnostics.held
    assert held.names == ("d6", "theta6") and "theta6" in held.tie and not held.recorded
    assert held.away is not None and not held.away.identified
    assert result.to_json()["diagnostics"]["held_at_nominal"]["names"] == ["d6", "theta6"]
    for limit in (1, 3):  # the first attempt's iterations count against the budget
        capped = solve(ds, SolveOptions(max_iterations=limit))
        assert capped.iterations <= limit and capped.status == "max-iterations", (limit, capped.message)
    i = result.names.index("a4")
    assert abs(result.estimates[i] - result.nominal.value("a4") - 2e-4) < 3 * result.stddev[i]


def test_the_report_separates_what_the_data_and_what_a_prior_determined(tmp_path):
    """The Data and prior section: the posterior/prior std ratio per parameter with a prior, and who won."""
    ds = _dataset(tmp_path, 2, ERRORS)
    a4 = ds.robot.value("a4")
    result = solve(ds, SolveOptions(priors=(("a4", a4, 1e-6),)))  # a prior far tighter than the data
    shares = result.prior_shares()
    assert shares["a4"]["determined_by"] == "prior" and not shares["a4"]["weak"] and shares["a4"]["ratio"] > 0.9
    for name in ("d6", "theta6"):  # weakly seen 7 mm off the axis: the data still carry more than the prior
        assert shares[name]["weak"] and shares[name]["determined_by"] == "data"
        assert shares[name]["ratio"] == pytest.approx(result.stddev[result.names.index(name)]
                                                      / shares[name]["prior_sigma"])
    assert shares["d6"]["prior_sigma"] == 0.01 and shares["theta6"]["prior_sigma"] == 0.05
    text = result.report()
    section = text[text.index("[[Data and prior]]"):text.index("[[Correlations]]")]
    assert "a4:" in section and "prior 1 um" in section and ": the prior" in section
    assert "d6:" in section and "weak prior 10 mm" in section
    assert "theta6:" in section and "weak prior 50 mrad" in section
    markdown = result.report(fmt="markdown")
    assert "## Data and prior" in markdown
    json_priors = result.to_json()["identifiability"]["priors"]
    assert json_priors["a4"]["determined_by"] == "prior" and json_priors["d6"]["weak"] is True


def test_weak_priors_leave_the_thesis_cases_unchanged():
    """The bundled IRB140 set: every estimate moves by less than 0.1 std (measured: below 1e-3), stds by < 1 %."""
    ds = load_dataset("irb140_table52")
    on, off = solve(ds), solve(ds, SolveOptions(weak_priors=False))
    assert on.names == off.names and on.converged and off.converged
    assert np.max(np.abs(on.estimates - off.estimates) / off.stddev) < 0.1
    assert np.max(np.abs(on.stddev / off.stddev - 1)) < 0.01
    assert off.prior_shares() == {} and "[[Data and prior]]" not in off.report()
    assert max(info["ratio"] for info in on.prior_shares().values()) < 0.05


def test_a_re_solved_result_keeps_the_reason_it_held_d6_and_theta6(tmp_path):
    """graphcal report RESULT.json re-solves with the recorded (resolved) fixed set; the held-at-nominal line
    comes back from the JSON."""
    ds = _dataset(tmp_path, 1, {"a4": 2e-4})
    out = tmp_path / "r.json"
    out.write_text(json.dumps(solve(ds).to_json()))
    again, _ = resolve_result_json(out)
    assert again.diagnostics.held.names == ("d6", "theta6") and again.diagnostics.held.recorded
    assert "held at nominal" in again.report() and "as recorded in the result JSON" in again.report()


def test_a_solve_whose_main_lm_run_never_began_says_so_and_the_command_says_why(tmp_path, capsys):
    """A budget of 2 iterations goes on the solve away from nominal: LM's main run never leaves the start. The
    status says so with the remedy, and ``graphcal solve`` exits 1 with a warning line naming it, not silently."""
    from graphcal.cli import main

    spec = SimulationSpec(robot="panda", n_poses=200, noise=1e-4, seed=1, errors=ERRORS)
    path = simulate(spec).write(tmp_path / "ds")
    result = solve(load_dataset(path), SolveOptions(max_iterations=2))
    assert result.status == "max-iterations"
    assert "LM's main run never began" in result.message and "raise --max-iterations" in result.message
    assert main(["solve", str(path), "--max-iterations", "2"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert any(line.startswith("graphcal: warning: ") and "did not converge (max-iterations)" in line
               and "never began" in line for line in err), err
