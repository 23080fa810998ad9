"""The shadow-robot simulator: exact sphere constraint, reproducibility, files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graphcal import load_robot, tool_positions
from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.simulation.shadow import THESIS_TABLE_4_1, SimulationSpec, simulate


@pytest.mark.parametrize("robot", ["irb140", "irb6640", "irb120"])
def test_true_robot_on_sphere_before_noise(robot):
    sim = simulate(SimulationSpec(robot=robot, n_poses=200, seed=11))
    p = tool_positions(sim.true, sim.q_true)
    centre = np.asarray(sim.fixtures[0])
    residual = np.linalg.norm(p - centre, axis=1) - sim.rod_length
    assert np.max(np.abs(residual)) < 1e-9
    # the nominal robot is not on the sphere: the errors are visible
    p_nom = tool_positions(sim.nominal, sim.q_true)
    assert np.max(np.abs(np.linalg.norm(p_nom - centre, axis=1) - sim.rod_length)) > 1e-5
    assert sim.nominal.within_limits(sim.q_true).all()


def test_seeded_and_reproducible():
    a = simulate(SimulationSpec(n_poses=50, seed=3))
    b = simulate(SimulationSpec(n_poses=50, seed=3))
    c = simulate(SimulationSpec(n_poses=50, seed=4))
    assert np.array_equal(a.q_measured, b.q_measured) and a.errors == b.errors
    assert not np.array_equal(a.q_measured, c.q_measured)


def test_noise_statistics_and_orientation_variety():
    sim = simulate(SimulationSpec(n_poses=2000, seed=5, noise=2e-4))
    noise = sim.q_measured - sim.q_true
    assert np.allclose(noise.std(axis=0), 2e-4, rtol=0.1)
    assert np.abs(noise.mean(axis=0)).max() < 3 * 2e-4 / np.sqrt(2000) * 2
    # the tool re-orients: wrist joints spread widely
    assert np.ptp(sim.q_true[:, 3:], axis=0).min() > 1.0


def test_chosen_errors_and_several_fixtures():
    sim = simulate(
        SimulationSpec(
            n_poses=90, seed=2, errors=THESIS_TABLE_4_1, fixtures=((0.45, 0.1, 0.15), (0.45, -0.25, 0.15))
        )
    )
    assert sim.true.value("d4") == pytest.approx(0.380 + 631e-6, abs=1e-15)
    assert sorted(np.unique(sim.fixture_id, return_counts=True)[1]) == [45, 45]
    for fid, centre in sim.fixtures.items():
        sel = sim.fixture_id == fid
        r = np.linalg.norm(tool_positions(sim.true, sim.q_true[sel]) - centre, axis=1) - sim.rod_length
        assert np.max(np.abs(r)) < 1e-9


def test_cli_simulate_writes_dataset_and_truth(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--robot", "irb140", "--poses", "120", "--noise", "1e-4", "--seed", "1", str(out)])
    assert code == 0
    assert "120 poses" in capsys.readouterr().out
    truth = json.loads((out / "truth.json").read_text())
    assert {"dh", "rod_length", "fixtures"} <= set(truth)
    ds = load_dataset(out)
    assert ds.n_poses == 120
    true_model = load_robot("irb140").with_parameters(
        {n: v for n, v in zip(ds.robot.dh_names, np.array(truth["dh"]).T.ravel(), strict=True)}
    )
    q_true = np.loadtxt(out / "truth_poses.csv", delimiter=",", skiprows=1)[:, :6]
    centre = np.array(truth["fixtures"]["0"])
    r = np.linalg.norm(tool_positions(true_model, q_true) - centre, axis=1) - truth["rod_length"]
    assert np.max(np.abs(r)) < 1e-9
    # the readings are the true joints plus noise
    assert 3e-5 < np.std(ds.q - q_true) < 3e-4


def test_cli_simulate_refuses_non_empty_outdir(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code = main(["simulate", "--poses", "10", str(out)])
    assert code == 2
    assert "not empty" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_unreachable_sphere_is_an_error(capsys, tmp_path):
    code = main(["simulate", "--poses", "10", "--fixture", "5,5,5", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "reachable" in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_a_simulated_dataset_carries_its_robot_file(tmp_path, monkeypatch, capsys):
    """simulate --robot arm.toml (a relative path) copies the TOML into the dataset, which then loads anywhere."""
    from importlib import resources

    from graphcal.cli import main
    from graphcal.data.dataset import load_dataset

    work = tmp_path / "work"
    work.mkdir()
    (work / "arm.toml").write_text(resources.files("graphcal.robot.builtin").joinpath("irb140.toml").read_text())
    monkeypatch.chdir(work)
    assert main(["simulate", "sim", "--robot", "arm.toml", "--poses", "40"]) == 0
    capsys.readouterr()
    assert (work / "sim" / "arm.toml").read_bytes() == (work / "arm.toml").read_bytes()
    monkeypatch.chdir(tmp_path)
    (work / "arm.toml").unlink()
    assert load_dataset(work / "sim").n_poses == 40
