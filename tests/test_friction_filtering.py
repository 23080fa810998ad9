"""Friction filtering before the stiffness correction (issue 20, thesis 5.3): eq. 3.6 out of the torques."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.errors import DatasetError
from graphcal.robot.files import load_robot
from graphcal.simulation.dynamics import DEFAULT_FRICTION
from graphcal.simulation.shadow import SimulationSpec, simulate
from tests.helpers import dh_z_scores, raw_and_filtered


@pytest.fixture(scope="module")
def friction_sets(tmp_path_factory):
    """A shadow IRB 140 recording while it moves: gravity deflects its joints, friction is in its torques.
    The same data twice: with the [friction] block (filtered) and without it (eq. 5.1 on the raw torques)."""
    root = tmp_path_factory.mktemp("friction")
    spec = SimulationSpec(robot="irb140", n_poses=600, seed=3, gravity=True, friction=True)  # random DH errors
    filtered = simulate(spec).write(root / "filtered")
    return raw_and_filtered(filtered)



def test_the_loader_subtracts_the_friction_torque_before_eq_5_1(friction_sets):
    filtered, raw = friction_sets
    ds = load_dataset(filtered)
    robot = load_robot("irb140")
    table = np.genfromtxt(filtered / "poses.csv", delimiter=",", names=True)
    q_meas = np.column_stack([table[f"q{j}"] for j in range(1, 7)])
    tau = np.column_stack([table[f"tau{j}"] for j in range(1, 7)])
    dq = np.column_stack([table[f"dq{j}"] for j in range(1, 7)])
    g, k = np.asarray(robot.gear_ratio), np.asarray(robot.spring_constant)
    fric = np.column_stack([p.torque(dq[:, j] * g[j]) for j, p in enumerate(DEFAULT_FRICTION)])
    np.testing.assert_allclose(ds.q, q_meas - (tau - fric) * k / g, atol=1e-15)
    np.testing.assert_allclose(ds.velocities, dq)
    unfiltered = load_dataset(raw)
    assert unfiltered.velocities is None and "dq1" in unfiltered.extra.columns  # other columns, kept
    np.testing.assert_allclose(unfiltered.q, q_meas - tau * k / g, atol=1e-15)
    assert np.abs(ds.q - unfiltered.q).max() > 2e-4  # friction deflects by a few 0.1 mrad here


def test_without_filtering_the_friction_biases_the_calibration_and_with_it_the_truth_is_recovered(friction_sets):
    filtered, raw = friction_sets
    z_filtered, z_raw = dh_z_scores(filtered), dh_z_scores(raw)
    assert max(abs(v) for v in z_filtered.values()) < 4.0, z_filtered  # within noise
    assert max(abs(v) for v in z_raw.values()) > 8.0, z_raw  # a clear bias
    worst = max(z_raw, key=lambda n: abs(z_raw[n]))
    assert abs(z_filtered[worst]) < 3.0


def test_graphcal_friction_writes_the_block_the_loader_reads(friction_sets, tmp_path, capsys):
    filtered, _ = friction_sets
    sweep, block = tmp_path / "sweep.csv", tmp_path / "friction.toml"
    assert main(["simulate-friction", str(sweep), "--seed", "4"]) == 0
    assert main(["friction", str(sweep), "--toml", str(block)]) == 0
    capsys.readouterr()
    fitted = tmp_path / "fitted"
    shutil.copytree(filtered, fitted)
    text = (fitted / "experiment.toml").read_text()
    (fitted / "experiment.toml").write_text(text[: text.index("[friction]")] + block.read_text())
    # the fitted friction is the simulated one to the sweep's noise: the corrected joints agree to a few urad
    assert np.abs(load_dataset(fitted).q - load_dataset(filtered).q).max() < 1e-5


def test_friction_blocks_are_checked(friction_sets, tmp_path):
    filtered, _ = friction_sets
    cases = {
        "no_dynamics": (lambda t: t[: t.index("[dynamics]")] + t[t.index("[friction]"):],
                        "[friction] filters the torques"),
        "missing_key": (lambda t: t.replace("Fs = ", "Fs_typo_not_read = "), "[friction]: missing Fs"),
    }
    for label, (edit, message) in cases.items():
        d = tmp_path / label
        shutil.copytree(filtered, d)
        (d / "experiment.toml").write_text(edit((d / "experiment.toml").read_text()))
        with pytest.raises(DatasetError, match=message.replace("[", r"\[").replace("]", r"\]")):
            load_dataset(d)
    d = tmp_path / "no_velocity"
    shutil.copytree(filtered, d)
    lines = (d / "poses.csv").read_text().splitlines()
    drop = lines[0].split(",").index("dq3")
    (d / "poses.csv").write_text("\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != drop)
                                           for line in lines) + "\n")
    with pytest.raises(DatasetError, match=r"lacks joint velocity column\(s\) dq3 \(rad/s\)"):
        load_dataset(d)


def test_estimated_spring_constants_see_the_filtered_torques(friction_sets):
    """With --compliance the solve applies eq. 5.1 itself: to the friction-filtered torques too."""
    from graphcal.estimation.options import SolveOptions

    filtered, _ = friction_sets
    ds = load_dataset(filtered)
    robot = load_robot("irb140")
    g = np.asarray(robot.gear_ratio)
    friction = np.column_stack([p.torque(ds.velocities[:, j] * g[j]) for j, p in enumerate(DEFAULT_FRICTION)])
    np.testing.assert_allclose(ds.load_torques, ds.torques - friction)
    # at the nominal spring constants the solve's own eq. 5.1 gives the loader's joints: the same residuals
    from graphcal.estimation.graph import build_problem

    own = build_problem(ds, SolveOptions(compliance=("spring2", "spring3")))
    loaded = build_problem(ds)
    np.testing.assert_allclose(own.pose_residuals(own.initial)[0], loaded.pose_residuals(loaded.initial)[0],
                               atol=1e-12)
