"""Robot plus positioner in one graph: exact recovery, the factor's Jacobian, what the sphere cannot see."""

from __future__ import annotations

import numpy as np
import pytest

from graphcal.estimation.graph import build_problem, values_from_vector
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.robot.model import is_angle
from graphcal.simulation.shadow import SimulationSpec, simulate
from graphcal.studies.identifiability import dataset_identifiability


@pytest.fixture(scope="module")
def noise_free():
    sim = simulate(SimulationSpec(robot="irb6640", n_poses=240, noise=0.0, seed=2, positioner="positioner2"))
    return sim, sim.dataset(exact=True)


def test_noise_free_robot_and_positioner_are_recovered_exactly(noise_free):
    sim, ds = noise_free
    result = solve(ds)
    assert result.status.ok and result.converged
    est = dict(zip(result.layout.estimated_names, result.estimates, strict=True))
    assert result.layout.positioner == ("pos_a1", "pos_alpha1", "pos_x", "pos_y", "pos_z", "pos_rx", "pos_ry",
                                        "pos_rz")
    truth = {**{n: sim.true.value(n) for n in result.layout.free},
             **{n: sim.stations.true.value(n) for n in result.layout.positioner},
             **dict(zip(("fixture0_x", "fixture0_y", "fixture0_z"), sim.fixtures[0], strict=True))}
    errors = {n: abs(est[n] - v) for n, v in truth.items()}
    lengths = max(e for n, e in errors.items() if not is_angle(n))
    angles = max(e for n, e in errors.items() if is_angle(n))
    assert lengths < 1e-6 and angles < 1e-6, (lengths, angles)
    # the errors were there to find: the positioner started millimetres and milliradians off
    start = {n: abs(sim.stations.nominal.value(n) - sim.stations.true.value(n)) for n in result.layout.positioner}
    assert max(start.values()) > 1e-3
    assert np.max(np.abs(result.residuals)) < 1e-9


@pytest.mark.parametrize("positioner_noise", [0.0, 2e-4])
def test_positioner_rows_match_finite_differences(positioner_noise):
    """The whitened Jacobian (the factors' rows, chain rule through the carried centre and the whitening's
    own derivative, with the positioner's encoder noise in it or not) against central differences of the
    whitened residuals, off the solution."""
    ds = simulate(SimulationSpec(robot="irb6640", n_poses=36, noise=1e-4, seed=3, positioner="positioner2",
                                 positioner_noise=positioner_noise)).dataset()
    assert ds.positioner_noise == (positioner_noise,) * 2 if positioner_noise else ds.positioner_noise == (0.0, 0.0)
    problem = build_problem(ds, SolveOptions(weak_priors=False, robust="none"))
    x0 = problem.vector_at(problem.initial) + np.random.default_rng(0).normal(0, 1e-3, problem.layout.n_state)
    jac, _ = problem.whitened_jacobian(values_from_vector(problem, x0))
    names = problem.layout.estimated_names
    h = 1e-7
    for c in [names.index(n) for n in ("pos_a1", "pos_alpha1", "pos_x", "pos_rx", "pos_rz", "fixture0_x",
                                       "fixture0_z", "a2", "theta3")]:
        up, down = x0.copy(), x0.copy()
        up[c] += h
        down[c] -= h
        r_up = problem.whitened_jacobian(values_from_vector(problem, up))[1]
        r_down = problem.whitened_jacobian(values_from_vector(problem, down))[1]
        fd = (r_up - r_down) / (2 * h)
        np.testing.assert_allclose(jac[:, c], fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)), err_msg=names[c])


def test_positioner_encoder_noise_is_in_the_noise_model():
    """Readings e with 300 urad noise: with [positioner] noise_sigma the reduced chi-square is 1, without it
    the residuals are larger than the model says."""
    from graphcal.data.dataset import Dataset

    sim = simulate(SimulationSpec(robot="irb6640", n_poses=240, noise=1e-4, seed=11, positioner="positioner2",
                                  positioner_noise=3e-4))
    modelled = solve(sim.dataset())
    exp = {**sim.experiment(), "positioner": {"model": "positioner2"}}
    unmodelled = solve(Dataset.from_arrays(exp, sim.q_measured, sim.fixture_id, e=sim.e_measured, robot=sim.nominal))
    assert abs(modelled.reduced_chi2 - 1.0) < 0.05, modelled.reduced_chi2
    assert unmodelled.reduced_chi2 > 1.08, unmodelled.reduced_chi2
    assert np.median(modelled.sigmas) > 1.05 * np.median(unmodelled.sigmas)


def test_identifiability_names_what_the_sphere_cannot_see_of_the_positioner(noise_free):
    _, ds = noise_free
    ident = dataset_identifiability(ds)
    pos = [n for n in ident.names if n.startswith("pos_")]
    assert len(pos) == 14  # every positioner parameter is analysed
    unseen = {n for n in ident.non_identifiable if n.startswith("pos_")}
    assert unseen == {"pos_d1", "pos_theta1", "pos_a2", "pos_alpha2", "pos_d2", "pos_theta2"}
    assert set(ds.positioner.default_fixed()) == unseen
    # each is tied to what carries it: the placement along and about the first axis, the gimbal point
    assert "pos_y" in ident.reasons["pos_d1"] and "fixture0_z" in ident.reasons["pos_d2"]
    # the robot's own non-identifiable set is the thesis's, as without a positioner
    robot = {n for n in ident.non_identifiable if not n.startswith("pos_")}
    assert robot == {"alpha6", "d1", "d3", "d5", "theta1", "theta5", "theta6", "rod_length"}
    assert "d1 ~ pos_z" in ident.reasons["d1"]
    text = ident.report()
    assert "[[Positioner]]" in text and "      e2    n        n    n        n" in text
    # with the default fixed set the problem is full rank
    result = solve(ds)
    assert result.rank.rank == len(result.layout.estimated_names)


def test_result_json_and_report_carry_the_positioner(tmp_path, capsys):
    from graphcal.cli import main
    from graphcal.estimation.result import CalibrationResult

    sim = simulate(SimulationSpec(robot="irb6640", n_poses=96, noise=1e-5, seed=4, positioner="positioner2"))
    ds_dir = sim.write(tmp_path / "ds")
    out = tmp_path / "r.json"
    assert main(["solve", str(ds_dir), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "8 positioner parameters" in text and "pos_rz:" in text and "held at nominal: pos_d1, pos_theta1" in text
    back = CalibrationResult.read(out)
    assert back.layout.positioner[0] == "pos_a1" and back.positioner.name == "positioner2"
    fresh = solve(load(ds_dir))
    ident = back.positioner_identified
    for name in fresh.layout.positioner:
        assert ident.value(name) == fresh.positioner_identified.value(name)
    import json

    from graphcal.robot.positioner import positioner_from_dict

    written = positioner_from_dict(json.loads(out.read_text())["positioner"]["identified_model"], "r.json")
    assert written.parameters == fresh.positioner_identified.parameters
    rows = back.parameter_rows()
    assert rows["pos_d2"]["fixed"] and not rows["pos_x"]["fixed"] and rows["pos_rx"]["unit"] == "rad"
    from graphcal.estimation.report_sections import summary_markdown

    md = summary_markdown(back)
    assert "| pos_alpha1 |" in md and "mrad" in md.split("| pos_alpha1 |")[1].splitlines()[0]


def load(path):
    from graphcal.data.dataset import load_dataset

    return load_dataset(path)


def test_fix_and_free_take_positioner_names(noise_free, tmp_path, capsys):
    from graphcal.errors import SolveError
    from graphcal.estimation.result import CalibrationResult

    _, ds = noise_free
    held = solve(ds, SolveOptions(fix=("pos_rz",)))
    assert "pos_rz" not in held.layout.positioner and held.parameter_rows()["pos_rz"]["fixed"]
    assert held.options.positioner_fixed == ("pos_d1", "pos_theta1", "pos_a2", "pos_alpha2", "pos_d2",
                                             "pos_theta2", "pos_rz")
    back = CalibrationResult.read(held.write_json(tmp_path / "r.json"))
    assert back.options.positioner_fixed == held.options.positioner_fixed
    assert back.layout.positioner == held.layout.positioner
    tied = solve(ds, SolveOptions(free=("pos_d2",)))
    assert not tied.status.ok and "fixture0_z ~ pos_d2" in tied.message
    with pytest.raises(SolveError, match="no parameter 'pos_q'"):
        solve(ds, SolveOptions(fix=("pos_q",)))


def test_report_measures_each_pose_from_its_station_centre():
    from graphcal.data.dataset import load_dataset
    from graphcal.report.document import report_identifiability
    from graphcal.report.plots import sphere_deviations

    ds = load_dataset("irb6640_positioner")
    result = solve(ds)
    dev = sphere_deviations(result, ds)
    np.testing.assert_allclose(dev["identified"], result.residuals, atol=1e-12)
    assert np.sqrt(np.mean(dev["nominal"] ** 2)) > 5 * np.sqrt(np.mean(dev["identified"] ** 2))
    ident = report_identifiability(result, ds)
    assert {n for n in ident.non_identifiable if n.startswith("pos_")} == set(ds.positioner.default_fixed())
    from graphcal.report.document import _identifiability
    from graphcal.sections import render_markdown

    md = render_markdown("t", "s", (_identifiability(ident, 6, result.layout.fixed),), {})
    assert "| e2 | n | n | n | n |" in md and "| - | - | - | - | - | - |" in md


TURNTABLE = """name = "turntable"
placement = [1.35, 0.25, 0.20]
fixed = ["pos_a1", "pos_alpha1", "pos_d1", "pos_theta1", "pos_z", "pos_rz"]
[[joint]]
limits_deg = [-180, 180]
"""


def test_one_axis_turntable_is_recovered_and_its_unseen_parameters_named(tmp_path):
    """A vertical turntable: the sphere sees its axis (pos_x, pos_y, pos_rx, pos_ry) and the gimbal point;
    the turn's zero and height belong to the point (the file's fixed set says so, the analysis agrees)."""
    path = tmp_path / "turntable.toml"
    path.write_text(TURNTABLE)
    sim = simulate(SimulationSpec(robot="irb6640", n_poses=180, noise=0.0, seed=7, positioner=str(path),
                                  gimbal=(0.15, 0.0, 0.25)))
    ds = sim.dataset(exact=True)
    assert ds.positioner.n_joints == 1 and ds.e.shape == (180, 1)
    result = solve(ds)
    assert result.layout.positioner == ("pos_x", "pos_y", "pos_rx", "pos_ry")
    assert result.rank.rank == len(result.names)
    worst = max(abs(result.positioner_identified.value(n) - sim.stations.true.value(n))
                for n in result.layout.positioner)
    assert worst < 1e-6 and max(abs(v) for v in sim.stations.errors.values()) > 5e-4
    unseen = {n for n in dataset_identifiability(ds).non_identifiable if n.startswith("pos_")}
    assert unseen == set(ds.positioner.default_fixed())
