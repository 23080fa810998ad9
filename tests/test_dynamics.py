"""Gravity deflection, the stiffness correction (eq. 5.1) and joint compliance in the graph."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graphcal import load_robot, tool_positions
from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.estimation.graph import build_problem
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.robot.geometry import best_fit_transform, position_rms
from graphcal.robot.gravity import GRAVITY, deflection, gravity_torques, motor_torques
from graphcal.robot.kinematics import link_frames
from graphcal.simulation.shadow import THESIS_TABLE_5_2, SimulationSpec, simulate
from graphcal.studies.dynamics_comparison import dynamics_comparison

from .helpers import random_joints


def _potential(model, q):
    """Gravitational potential energy (J) of the lumped masses, an independent reference."""
    frames = link_frames(model, q)
    v = np.zeros(q.shape[0])
    for i in range(model.n_joints):
        c = frames[:, i, :3, :3] @ np.asarray(model.com[i]) + frames[:, i, :3, 3]
        v += model.mass[i] * GRAVITY * c[:, 2]
    return v + model.payload * GRAVITY * tool_positions(model, q)[:, 2]


def test_gravity_torques_are_the_gradient_of_potential_energy():
    model = load_robot("irb140")
    q = random_joints(model, 20, seed=5)
    tau = gravity_torques(model, q)
    h = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        numeric = (_potential(model, q + dq) - _potential(model, q - dq)) / (2 * h)
        np.testing.assert_allclose(tau[:, i], numeric, atol=1e-6)
    assert np.allclose(tau[:, 0], 0.0, atol=1e-9)  # joint 1 is vertical


def test_best_fit_transform_recovers_a_rigid_motion():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3))
    angle = 0.3
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    moved = pts @ rot.T + [0.1, -0.2, 0.3]
    r, t = best_fit_transform(pts, moved)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    assert position_rms(pts, moved) < 1e-12 and position_rms(pts, moved, align=False) > 0.1


def test_simulated_gravity_dataset_corrects_back_to_true_joints(tmp_path):
    sim = simulate(SimulationSpec(n_poses=200, seed=3, gravity=True, noise=1e-5, torque_noise=0.0))
    ds = load_dataset(sim.write(tmp_path / "g"))
    assert ds.dynamics is not None and ds.torques is not None
    defl = ds.q_measured - sim.q_true
    assert np.abs(defl).max() > 1e-4  # gravity deflection is larger than the noise
    # eq. 5.1 applied by the loader removes it, to the encoder noise
    assert np.std(ds.q - sim.q_true) < 2e-5
    np.testing.assert_allclose(ds.torques, motor_torques(sim.true, sim.q_true), rtol=1e-12)


def test_correction_uncertainty_enters_the_noise_model(tmp_path):
    sim = simulate(SimulationSpec(n_poses=100, seed=4, gravity=True, torque_noise=0.01,
                                  spring_constant_sigma=(0.006, 0.008, 0.01, 0.009, 0.04, 0.3)))
    ds = load_dataset(sim.write(tmp_path / "g"))
    with_sigma = build_problem(ds).sigmas
    without = build_problem(dataclasses.replace(ds, dynamics=dataclasses.replace(
        ds.dynamics, spring_constant_sigma=(0.0,) * 6, torque_sigma=(0.0,) * 6))).sigmas
    assert np.all(with_sigma >= without) and np.max(with_sigma / without) > 1.01


def _prediction_errors(sim, corrected, uncorrected, seed=0):
    """Aligned rms tool-position error near the measured region, with and without the correction."""
    q = sim.q_true + np.random.default_rng(seed).normal(0, 0.05, sim.q_true.shape)
    tau = motor_torques(sim.true, q)
    readings = q + deflection(sim.true, tau)
    truth = tool_positions(sim.true, q)
    e_with = position_rms(tool_positions(corrected.identified, readings - deflection(sim.nominal, tau)), truth)
    e_without = position_rms(tool_positions(uncorrected.identified, readings), truth)
    return e_with, e_without


@pytest.mark.parametrize("seed", [600, 603])
def test_stiffness_correction_predicts_four_times_better(tmp_path, seed):
    """Issue 6 acceptance: IRB140, Table 5.1 spring constants, gravity, 100 urad, Table 5.4's size."""
    sim = simulate(SimulationSpec(n_poses=12000, seed=seed, gravity=True, errors=THESIS_TABLE_5_2,
                                  torque_noise=0.002, noise=1e-4))
    ds = load_dataset(sim.write(tmp_path / "g"))
    comp = dynamics_comparison(ds)
    e_with, e_without = _prediction_errors(sim, comp.with_correction, comp.without)
    print(f"\nseed {seed}: aligned tool-position rms with correction {e_with * 1e6:.2f} um, "
          f"without {e_without * 1e6:.2f} um, ratio {e_without / e_with:.2f}")
    assert e_without >= 4 * e_with
    # the correction recovers d4, which the uncorrected fit bends to absorb gravity (Table 5.2 vs 5.3)
    dev = comp.with_correction.table()["deviation"]
    std = comp.with_correction.table()["stddev"]
    assert abs(dev["d4"] - THESIS_TABLE_5_2["d4"]) < 4 * std["d4"]


def test_compliance_estimated_in_the_graph_with_clamping_priors(tmp_path):
    sigma = (0.006, 0.008, 0.01, 0.009, 0.04, 0.3)
    sim = simulate(SimulationSpec(n_poses=3000, seed=8, gravity=True, errors=THESIS_TABLE_5_2, torque_noise=0.002,
                                  noise=5e-5, spring_constant_sigma=sigma))
    ds = load_dataset(sim.write(tmp_path / "g"))
    result = solve(ds, SolveOptions(compliance=("spring2", "spring3", "spring5")))
    assert result.converged
    springs = result.spring_constants()
    truth = load_robot("irb140").spring_constant
    for name, info in springs.items():
        j = int(name[6:]) - 1
        assert abs(info["estimate"] - truth[j]) < 3 * info["stddev"]
        assert info["stddev"] <= info["prior_sigma"] * 1.0001
    assert springs["spring2"]["seen_by_data"]  # joint 2 carries the largest gravity torque
    text = result.report()
    assert "compliance spring2" in text and "rad/(N m)" in text


def test_compliance_needs_dynamics_or_link_masses(tmp_path, capsys):
    # the UR5e's file has no masses, and its poses no torques: nothing gives the compliance its load
    path = simulate(SimulationSpec(robot="ur5e", n_poses=60, seed=2)).write(tmp_path / "ur")
    assert main(["solve", str(path), "--compliance", "spring2"]) == 2
    err = capsys.readouterr().err
    assert "torque columns tau1..tau6 with a [dynamics] block, or the link masses" in err and len(err.splitlines()) == 1


def test_compliance_without_torque_columns_recovers_the_spring_constants_from_gravity(tmp_path):
    # The IRB 140's file carries masses, gear ratios and spring constants; a simulated robot deflects
    # under its own weight and the dataset keeps no torques: the gravity torques take their place.
    sim = simulate(SimulationSpec(n_poses=400, seed=5, noise=1e-5, gravity=True, write_dynamics=False))
    path = sim.write(tmp_path / "g")
    poses = (path / "poses.csv").read_text().splitlines()
    header = poses[0].split(",")
    keep = [i for i, name in enumerate(header) if not name.startswith("tau")]
    (path / "poses.csv").write_text("\n".join(",".join(line.split(",")[i] for i in keep) for line in poses) + "\n")
    ds = load_dataset(path)
    assert ds.torques is None and ds.dynamics is None
    true = ds.robot.spring_constant
    # started from a wrong value (twice the file's), the solve must find the deflection the data hold
    doubled = dataclasses.replace(ds, robot=dataclasses.replace(ds.robot, spring_constant=tuple(2 * k for k in true)))
    result = solve(doubled, SolveOptions(compliance=("spring2", "spring3")))
    springs = result.spring_constants()
    for j, name in ((1, "spring2"), (2, "spring3")):
        assert springs[name]["nominal"] == pytest.approx(2 * true[j])
        assert abs(springs[name]["estimate"] - true[j]) < 4 * springs[name]["stddev"], (name, springs[name], true[j])
        assert springs[name]["seen_by_data"] and springs[name]["stddev"] < 0.1 * true[j]


def test_cli_compare_dynamics(tmp_path, capsys):
    path = simulate(SimulationSpec(n_poses=300, seed=2, gravity=True)).write(tmp_path / "g")
    assert main(["solve", str(path), "--compare-dynamics"]) == 0
    out = capsys.readouterr().out
    assert ("[[Dynamics comparison]]" in out and "[Table 5.2 layout, without]" in out
            and "[Table 5.3 layout, with]" in out)
