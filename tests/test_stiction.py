"""Stiction at fine points (thesis eq. 3.6 is zero at rest): simulated in a program run, filtered by the loader."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.errors import DatasetError
from graphcal.program.passes import make_program
from graphcal.robot.files import load_robot
from graphcal.simulation.dynamics import DEFAULT_FRICTION
from graphcal.simulation.encoders import approach_signs
from graphcal.simulation.program_run import simulate_program
from tests.helpers import dh_z_scores, one_line_error, raw_and_filtered, set_cell

FIXTURE, ROD = (0.35, -0.3, 0.2), 0.25


def _from_below(program, step=0.02):
    """The program with every spiral target approached from below on every joint (a target ``step`` rad
    lower on each joint just before it): the unidirectional approach of fine points, in which stiction
    is a constant offset per joint."""
    keep = {f: [] for f in ("joints", "kinds", "spiral", "target", "wrist", "passes")}
    for k in range(program.n_targets):
        for joints, kind, spiral in ([(program.joints[k] - step, "transport", -1)] if program.recorded[k] else []) + [
                (program.joints[k], program.kinds[k], program.spiral[k])]:
            keep["joints"].append(joints)
            keep["kinds"].append(kind)
            keep["spiral"].append(spiral)
            keep["target"].append(program.target[k])
            keep["wrist"].append(program.wrist[k])
            keep["passes"].append(program.passes[k])
    return dataclasses.replace(program, **{f: tuple(v) if f == "kinds" else np.array(v) for f, v in keep.items()})


@pytest.fixture(scope="module")
def stiction_sets(tmp_path_factory):
    """A shadow IRB 140 runs a fine-point program, approaching every target from below: gravity deflects its
    joints, its torques hold stiction. The same data with the [friction] block (filtered) and without it."""
    root = tmp_path_factory.mktemp("stiction")
    program = _from_below(make_program("irb140", FIXTURE, ROD))
    sim = simulate_program(program, noise=2e-5, seed=3, gravity=True, friction=True)
    filtered = sim.write(root / "filtered")
    return raw_and_filtered(filtered)



def test_the_loader_subtracts_the_static_friction_with_the_sign_of_the_last_motion(stiction_sets):
    filtered, raw = stiction_sets
    ds = load_dataset(filtered)
    robot = load_robot("irb140")
    table = np.genfromtxt(filtered / "poses.csv", delimiter=",", names=True)
    q_meas, tau, dq, approach = (np.column_stack([table[f"{p}{j}"] for j in range(1, 7)])
                                 for p in ("q", "tau", "dq", "approach"))
    assert np.all(dq == 0) and np.all(approach == 1)  # at rest, every joint arrived moving up
    g, k = np.asarray(robot.gear_ratio), np.asarray(robot.spring_constant)
    static = np.array([p.fc + p.fs for p in DEFAULT_FRICTION])
    np.testing.assert_allclose(ds.q, q_meas - (tau - static * approach) * k / g, atol=1e-15)
    np.testing.assert_allclose(ds.load_torques, tau - static * approach)
    np.testing.assert_allclose(load_dataset(raw).q, q_meas - tau * k / g, atol=1e-15)
    assert ds.subset(np.arange(ds.n_poses) < 5).approach.shape == (5, 6)


def test_without_filtering_stiction_biases_the_calibration_and_with_it_the_truth_is_recovered(stiction_sets):
    filtered, raw = stiction_sets
    z_filtered, z_raw = dh_z_scores(filtered), dh_z_scores(raw)
    worst_raw, worst_filtered = max(abs(v) for v in z_raw.values()), max(abs(v) for v in z_filtered.values())
    assert worst_raw > 6.0, z_raw  # a clear bias (8.4 here: a5)
    assert worst_filtered < 3.0, z_filtered  # within noise (1.7 here: d4)


def test_the_sign_of_the_last_motion_is_kept_while_a_joint_rests():
    path = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, -0.2], [0.05, -0.2], [0.05, -0.2]])
    np.testing.assert_array_equal(approach_signs(path), [[0, 0], [1, 0], [1, -1], [-1, -1], [-1, -1]])
    np.testing.assert_array_equal(approach_signs(path[:1], start=np.array([0.1, -0.1])), [[-1, 1]])


def test_simulate_program_friction_writes_stiction_and_is_no_longer_ignored(tmp_path, capsys):
    csv = make_program("irb140", FIXTURE, ROD).write_csv(tmp_path / "p.csv")
    out = tmp_path / "run"
    assert main(["simulate", str(out), "--program", str(csv), "--gravity", "--friction", "--noise", "1e-4"]) == 0
    assert "the torques holding stiction" in capsys.readouterr().out
    ds = load_dataset(out)
    assert ds.dynamics.friction is not None and np.all(ds.velocities == 0)
    assert ds.approach is not None and set(np.unique(ds.approach)) <= {-1.0, 0.0, 1.0}
    assert np.any(ds.approach == 1) and np.any(ds.approach == -1)
    one_line_error(capsys, ["simulate", tmp_path / "bad", "--program", csv, "--friction"], "friction", "gravity")
    assert not (tmp_path / "bad").exists()
    set_cell(out / "poses.csv", 3, "approach2", "2")
    with pytest.raises(DatasetError, match=r"row 3 .*'approach2': 2 is not the sign of the joint's last motion"):
        load_dataset(out)


def test_without_approach_columns_the_sign_comes_from_the_dq_history(stiction_sets, tmp_path):
    """A recording with moving rows and rows at rest: at rest, the sign of the last non-zero dq before."""
    filtered, _ = stiction_sets
    ds = load_dataset(filtered)
    n = 12
    dq = np.zeros((n, 6))
    dq[0] = [0.1, -0.1, 0.1, -0.1, 0.1, -0.1]  # moving, then at rest
    dq[5] = [-0.2, 0.0, 0.2, 0.0, -0.2, 0.0]  # moving again (joints 2, 4, 6 stay at rest)
    exp = {k: v for k, v in ds.experiment.items()}
    history = type(ds).from_arrays(exp, ds.q_measured[:n], torques=ds.torques[:n], velocities=dq,
                                   robot=ds.robot)
    expected = np.zeros((n, 6))
    expected[:5] = np.sign(dq[0])
    expected[5:] = np.where(dq[5] != 0, np.sign(dq[5]), np.sign(dq[0]))
    np.testing.assert_array_equal(history.approach, expected)
    robot = load_robot("irb140")
    g, k = np.asarray(robot.gear_ratio), np.asarray(robot.spring_constant)
    static = np.array([p.fc + p.fs for p in DEFAULT_FRICTION])
    fric = np.column_stack([p.torque(dq[:, j] * g[j]) for j, p in enumerate(DEFAULT_FRICTION)])
    stiction = np.where(dq == 0, static * expected, 0.0)
    np.testing.assert_allclose(history.q, ds.q_measured[:n] - (ds.torques[:n] - fric - stiction) * k / g, atol=1e-15)
    moving = type(ds).from_arrays(exp, ds.q_measured[:n], torques=ds.torques[:n], velocities=dq + 0.3,
                                  robot=ds.robot)
    assert moving.approach is None  # never at rest: eq. 3.6 alone
