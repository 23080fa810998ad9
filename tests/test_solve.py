"""The factor-graph identification: exact recovery, honest covariance, reports, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.simulation.shadow import THESIS_TABLE_4_1, SimulationSpec, simulate


def _solve_sim(tmp_path, spec: SimulationSpec, options: SolveOptions = SolveOptions(), name="ds"):
    sim = simulate(spec)
    result = solve(load_dataset(sim.write(tmp_path / name)), options)
    return sim, result


def test_thesis_table_4_1_noise_free_exact_recovery(tmp_path):
    """Table 4.1: a1 162, a2 324, a3 68, d4 631, d6 268 um come back to better than 1 um."""
    sim, result = _solve_sim(tmp_path, SimulationSpec(n_poses=500, noise=0.0, seed=41, errors=THESIS_TABLE_4_1))
    assert result.status == "converged"
    dev = result.table()["deviation"]
    for name, error in THESIS_TABLE_4_1.items():
        assert abs(dev[name] - error) < 1e-6, (name, dev[name], error)
    others = [n for n in result.layout.free if n not in THESIS_TABLE_4_1]
    assert len(others) == 12
    assert np.max(np.abs(dev[others])) < 1e-6
    for fid, centre in sim.fixtures.items():
        assert np.max(np.abs(result.fixture_centre(fid) - centre)) < 1e-6
    assert result.residual_rms < 1e-9


def test_covariance_is_honest_over_seeds(tmp_path):
    z = []
    for seed in range(8):
        sim, result = _solve_sim(tmp_path, SimulationSpec(n_poses=300, seed=200 + seed), name=f"s{seed}")
        assert result.converged
        truth = sim.true.parameters()
        for name, est, std in zip(result.names, result.estimates, result.stddev, strict=True):
            if name in truth:
                z.append((est - truth[name]) / std)
    z = np.asarray(z)
    assert len(z) == 8 * 17
    assert np.mean(np.abs(z) < 3) >= 0.95
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.2


def test_marginals_equal_inverse_information(tmp_path):
    from graphcal.estimation.graph import build_problem
    from graphcal.estimation.solve import _covariance

    ds = load_dataset("irb140_table52")
    result = solve(ds, SolveOptions(covariance_scale="never"))
    problem = build_problem(ds, SolveOptions())
    from graphcal.estimation.graph import values_from_vector

    values = values_from_vector(problem, result.estimates)
    jac, _ = problem.whitened_jacobian(values, robust=True)  # the Huber weights GTSAM linearises with
    expected = np.linalg.inv(jac.T @ jac)
    np.testing.assert_allclose(result.covariance, expected, rtol=1e-6, atol=0)
    np.testing.assert_allclose(_covariance(problem, values), expected, rtol=1e-6)


def test_rod_prior_and_scaling_statement(tmp_path):
    sim, result = _solve_sim(tmp_path, SimulationSpec(n_poses=300, seed=9, rod_length_sigma=9e-5))
    assert result.layout.rod_free
    assert 0 < result.rod_length_std <= 9e-5
    assert abs(result.rod_length - sim.rod_length) < 3 * 9e-5
    text = result.report()
    assert "prior 0.245000 m +/- 90.0 um" in text
    assert "reduced chi-square" in text


def test_isotropic_noise_only_on_request(tmp_path):
    ds = load_dataset("irb140_table52")
    default = solve(ds)
    assert np.ptp(default.sigmas) > 1e-6  # propagated: differs per pose
    iso = solve(ds, SolveOptions(noise="isotropic", isotropic_sigma=4e-5))
    assert np.all(iso.sigmas == 4e-5)
    assert "isotropic" in iso.report()


def test_fix_and_free_and_identification_block(tmp_path):
    ds = load_dataset("irb140_table52")
    result = solve(ds, SolveOptions(fix=("a6",), free=("tool_z",), ))
    assert "a6" in result.layout.fixed and "tool_z" not in result.layout.fixed
    sim = simulate(SimulationSpec(n_poses=200, seed=3,
                                  fixed=("alpha6", "d1", "d3", "d5", "theta1", "theta5", "theta6", "a5")))
    r2 = solve(load_dataset(sim.write(tmp_path / "fx")))
    assert r2.layout.fixed == ("a5", "alpha6", "d1", "d3", "d5", "theta1", "theta5", "theta6")


def test_rank_deficiency_is_a_status_naming_parameters():
    result = solve(load_dataset("irb140_table52"), SolveOptions(free=("d1", "theta1")))
    assert result.status == "rank-deficient"
    assert "d1 ~ fixture0_z" in result.message
    assert "theta1" in result.message
    assert {"d1", "theta1"} <= set(result.rank.non_identifiable)


def test_report_pins_lmfit_layout():
    result = solve(load_dataset("irb140_table52"))
    text = result.report()
    lines = text.splitlines()
    assert lines[0] == "[[Calibration]]"
    assert lines[1].startswith("    status             = converged: converged in ")
    assert "[[Parameters]] (deviation = estimate - nominal; lengths in um, angles in mrad)" in lines
    assert any(line.strip().startswith("d1:") and line.endswith("(fixed)") for line in lines)
    a2 = next(line for line in lines if line.strip().startswith("a2:"))
    assert " um +/- " in a2 and "(init = 0.36 m)" in a2
    alpha2 = next(line for line in lines if line.strip().startswith("alpha2:"))
    assert " mrad +/- " in alpha2
    assert "    Link  a_i [um]  alpha_i [mrad]  d_i [um]  theta_i [mrad]  lr [um]   x [um]   y [um]    z [um]" in lines
    start = lines.index("[[Correlations]] (unreported correlations are < 0.500)") + 1
    end = next(i for i in range(start, len(lines)) if lines[i].startswith("[["))
    values = [abs(float(c.rsplit("=", 1)[1])) for c in lines[start:end]]
    assert values == sorted(values, reverse=True) and values[0] >= 0.5
    assert "fixed parameters   = constants of the factors (not graph variables)" in text
    assert "<table>" in result._repr_html_()


def test_cli_solve_bundled_prints_report_and_writes_contract_json(tmp_path, capsys):
    out = tmp_path / "result.json"
    md = tmp_path / "report.md"
    code = main(["solve", "irb140_table52", "--json", str(out), "--report", str(md)])
    assert code == 0
    printed = capsys.readouterr().out
    assert printed.startswith("[[Calibration]]")
    data = json.loads(out.read_text())
    for key in ("robot", "dh", "dh_nominal", "parameters", "rod_length", "fixtures", "residual_rms",
                "iterations", "converged", "identifiability"):
        assert key in data
    assert data["robot"] == "irb140"
    assert np.asarray(data["dh"]).shape == (6, 4)
    assert set(data["parameters"]["a1"]) >= {"nominal", "estimate", "stddev", "fixed"}
    assert data["parameters"]["d1"]["fixed"] is True and data["parameters"]["d1"]["stddev"] == 0.0
    assert data["parameters"]["a2"]["stddev"] > 0
    assert data["rod_length"] == {"estimate": 0.245, "stddev": 0.0, "fixed": True}
    assert len(data["fixtures"]["0"]["centre"]) == 3 and len(data["fixtures"]["0"]["stddev"]) == 3
    assert data["converged"] is True and data["iterations"] >= 1
    assert data["identifiability"]["rank"] == 20
    assert 1e-6 < data["residual_rms"] < 1e-4
    # dh is the identified table with fixed entries at nominal
    assert data["dh"][0][2] == 0.352 and data["dh"][1][0] == data["parameters"]["a2"]["estimate"]
    assert md.read_text().startswith("# graphcal calibration report: irb140\\_table52")  # graphcal report's


def test_cli_solve_rank_deficient_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "result.json"
    code = main(["solve", "irb140_table52", "--free", "d1", "--json", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "d1 ~ fixture0_z" in err
    assert not out.exists()


@pytest.mark.parametrize(
    "argv,fragment",
    [
        (["solve", "irb140_table52", "--fix", "a9"], "--fix: parameter 'a9' names joint 9"),
        (["solve", "irb140_table52", "--free", "zeta2"], "--free: unknown parameter name 'zeta2'"),
        (["solve", "no_such_dataset"], "no such dataset directory"),
        (["solve", "irb140_table52", "--json", "/nonexistent/dir/r.json"], "directory /nonexistent/dir does not exist"),
    ],
)
def test_cli_solve_bad_input(capsys, argv, fragment):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and fragment in err


def test_options_round_trip_through_json_reproduces_result():
    from graphcal.estimation.options import options_from_json

    ds = load_dataset("irb140_table52")
    first = solve(ds, SolveOptions(fix=("a6",), covariance_scale="never"))
    data = first.to_json()
    again = solve(load_dataset(data["dataset_path"]), options_from_json(data["options"]))
    np.testing.assert_array_equal(again.estimates, first.estimates)
    assert again.layout.fixed == first.layout.fixed


def test_report_from_result_json_notices_a_changed_dataset(tmp_path, capsys):
    sim = simulate(SimulationSpec(n_poses=120, seed=12))
    path = sim.write(tmp_path / "ds")
    out = tmp_path / "r.json"
    assert main(["solve", str(path), "--json", str(out)]) == 0
    assert len(json.loads(out.read_text())["dataset_sha256"]) == 64
    assert main(["report", str(out), "--html", str(tmp_path / "ok.html")]) == 0
    lines = (path / "poses.csv").read_text().splitlines()
    (path / "poses.csv").write_text("\n".join(lines[:-1]) + "\n")  # one pose fewer
    capsys.readouterr()
    assert main(["report", str(out), "--html", str(tmp_path / "bad.html")]) == 2
    err = capsys.readouterr().err
    assert "dataset changed" in err and "sha256" in err and err.count("\n") == 1
    assert not (tmp_path / "bad.html").exists()


def test_too_few_poses_for_the_unknowns_is_refused(tmp_path, capsys):
    path = simulate(SimulationSpec(n_poses=15, seed=3)).write(tmp_path / "few")
    assert main(["solve", str(path), "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "15 residual rows for 20 unknowns" in err and not (tmp_path / "r.json").exists()


def test_max_iterations_is_a_budget_over_all_lm_runs():
    result = solve(load_dataset("irb140_table52"), SolveOptions(max_iterations=2))
    assert result.status == "max-iterations" and result.iterations <= 2
    assert "limit of 2 LM iterations" in result.message


def test_whitened_jacobian_is_computed_once_per_point_and_lm_errors_are_gtsams():
    """The solve reuses LM's own graph errors and one whitened Jacobian per point; both equal a fresh computation."""
    from graphcal.estimation.graph import build_problem, values_from_vector

    dataset = load_dataset("irb140_table52")
    result = solve(dataset)
    problem = build_problem(dataset, result.options)
    values = values_from_vector(problem, result.estimates)
    jac, res = problem.whitened_jacobian(values)
    again = problem.whitened_jacobian(values)
    assert again[0] is jac and again[1] is res
    assert not jac.flags.writeable and not res.flags.writeable
    fresh_jac, fresh_res = problem._whitened_jacobian(values)
    np.testing.assert_array_equal(jac, fresh_jac)
    np.testing.assert_array_equal(res, fresh_res)
    robust_jac, _ = problem.whitened_jacobian(values, robust=True)
    assert robust_jac is not jac
    start_jac, _ = problem.whitened_jacobian(problem.initial)
    assert not np.array_equal(start_jac, jac)
    assert result.final_error == float(problem.graph.error(values))
    # the start error from the numpy side (Problem.error: no pass over the factors), GTSAM's to rounding
    assert result.initial_error == pytest.approx(float(problem.graph.error(problem.initial)), rel=1e-12, abs=0)


def test_the_first_iteration_is_a_gauss_newton_step_kept_when_it_lowers_gtsams_error():
    """LM's first iteration is done on the numpy side (gauss_newton_start): the least-squares step of the IRLS
    rows at the start, taken because it lowers GTSAM's own graph error; the solve then ends where a solve
    with GTSAM's LM alone from nominal ends."""
    from graphcal.estimation.graph import build_problem, values_from_vector
    from graphcal.estimation.lm import LMRun, gauss_newton_start

    dataset = load_dataset("irb140_table52")
    problem = build_problem(dataset, SolveOptions(noise_scale=1.0))
    moved, stepped = gauss_newton_start(problem, problem.initial)
    assert stepped == 1
    jac, res = problem._whitened_jacobian(problem.initial, robust=True)
    want = problem.vector_at(problem.initial) + np.linalg.lstsq(jac, -res, rcond=None)[0]
    std = np.sqrt(np.diag(np.linalg.inv(jac.T @ jac)))
    assert np.max(np.abs(problem.vector_at(moved) - want) / std) < 1e-6
    assert problem.graph.error(moved) < 0.1 * problem.graph.error(problem.initial)
    result = solve(dataset, SolveOptions(noise_scale=1.0))
    lm = LMRun(problem, problem.initial)  # GTSAM's LM alone, to its own convergence
    lm.run(50)
    alone = problem.vector_at(lm.values)
    assert result.iterations <= lm.iterations
    assert (f"iterations         = {result.iterations} (gtsam.LevenbergMarquardtOptimizer; one of them a "
            "Gauss-Newton step that began the main run)") in result.report()
    # a start that has converged takes no step: LM's one iteration decides, as without the Gauss-Newton start
    at_solution = values_from_vector(problem, alone)
    assert gauss_newton_start(problem, at_solution) == (at_solution, 0)
    assert np.max(np.abs(result.estimates - alone) / result.stddev) < 1e-3


def test_the_gauss_newton_step_is_kept_by_the_problem_for_its_rows_at_one_point():
    """The solve asks for the step at its final values three times; the problem keeps the answer for the rows
    of its current point (no module-level memo) and computes it again at another point or after forgetting."""
    from graphcal.estimation.graph import build_problem, values_from_vector
    from graphcal.estimation.newton import gauss_newton

    problem = build_problem(load_dataset("irb140_table52"), SolveOptions())
    first = problem.newton(problem.initial)
    assert problem.newton(problem.initial) is first and not first[0].flags.writeable
    jac, res = problem.whitened_jacobian(problem.initial, robust=True)
    np.testing.assert_allclose(first[0], np.linalg.lstsq(jac, -res, rcond=None)[0], rtol=1e-8)
    fresh = gauss_newton(jac, res)  # the plain function keeps nothing
    assert fresh is not first and gauss_newton(jac, res) is not fresh
    np.testing.assert_array_equal(fresh[0], first[0])
    moved = values_from_vector(problem, problem.vector_at(problem.initial) + 1e-6)
    assert problem.newton(moved) is not first
    problem.forget_whitened()
    again = problem.newton(problem.initial)
    assert again is not first
    np.testing.assert_array_equal(again[0], first[0])


@pytest.mark.parametrize("case", ["none", "huber", "cauchy", "sockets", "prior+distance"])
def test_covariance_is_gtsam_marginals_of_the_nonlinear_graph(tmp_path, case):
    """The solve's covariance (Marginals on one JacobianFactor of the rows the factors return) equals
    ``gtsam.Marginals(problem.graph, values)`` linearising every factor itself, M-estimators included."""
    import gtsam

    from graphcal.data.sockets import import_sockets
    from graphcal.estimation.graph import STATE_KEY, build_problem, values_from_vector

    if case == "sockets":
        from .test_conventions_sockets import REAL

        ds, options = load_dataset(import_sockets(REAL, tmp_path / "panda")), SolveOptions()
    elif case == "prior+distance":
        sim = simulate(SimulationSpec(robot="irb6640", n_poses=300, seed=8,
                                      fixtures=((1.6, 0.3, 0.4), (1.5, -0.4, 0.9)),
                                      rod_length_known=False, distance_sigma=1e-5))
        ds = load_dataset(sim.write(tmp_path / "two"))
        options = SolveOptions(priors=(("a2", ds.robot.value("a2"), 1e-4),))
    else:
        ds, options = load_dataset("irb140_table52"), SolveOptions(robust=case)
    result = solve(ds, options)
    assert result.status == "converged"
    problem = build_problem(ds, result.problem_options)
    values = values_from_vector(problem, result.estimates)
    want = np.array(gtsam.Marginals(problem.graph, values).marginalCovariance(STATE_KEY)) * result.covariance_scale
    std = np.sqrt(np.diag(want))
    # round-off of two eliminations of one system: 0 to 3e-13 here, 4e-10 to 1.2e-9 for the 79 unknowns of the
    # Panda socket case (the figure moves with the solution's last digits)
    assert np.max(np.abs(result.covariance - want) / np.outer(std, std)) < 1e-8
    # Problem.error (numpy, the M-estimators' losses) is GTSAM's graph error, at the solution and away from it
    away = values_from_vector(problem, result.estimates + 3 * std * np.where(np.arange(std.size) % 2, 1, -1))
    for at in (values, away, problem.initial):
        assert problem.error(at) == pytest.approx(float(problem.graph.error(at)), rel=1e-12, abs=0)


def test_the_thesis_interpolation_is_one_library_call_the_command_line_prints(tmp_path, capsys):
    """``solve --scale-method interpolate --exclude-outliers`` is ``interpolate_rod_length(...,
    refit_outliers=True)``: the same rod and estimates, the [[Scale]] line its ``line()``."""
    from graphcal.cli import main
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.options import SolveOptions
    from graphcal.estimation.scale import interpolate_rod_length
    from graphcal.simulation.shadow import THESIS_TABLE_5_2, SimulationSpec, simulate

    spec = SimulationSpec(robot="irb140", n_poses=300, noise=3e-5, errors=THESIS_TABLE_5_2, seed=4,
                          fixtures=((0.45, 0.1, 0.15), (0.45, -0.2, 0.15)), rod_length_known=False,
                          distance_sigma=1e-5)
    ds = simulate(spec).write(tmp_path / "ds")
    interp = interpolate_rod_length(load_dataset(ds), SolveOptions(), refit_outliers=True)
    assert main(["solve", str(ds), "--scale-method", "interpolate", "--exclude-outliers",
                 "--json", str(tmp_path / "r.json")]) in (0, 1)
    out = capsys.readouterr().out
    assert interp.line() in out and abs(interp.rod_length - 0.245) < 0.005
    import json

    written = json.loads((tmp_path / "r.json").read_text())
    assert written["rod_length"]["estimate"] == interp.result.rod_length
    assert written["parameters"]["a2"]["estimate"] == interp.result.table().loc["a2", "estimate"]
