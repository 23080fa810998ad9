"""Joint compliance driven by gravity torques: the robot's own inertials, no torque columns needed."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from graphcal.data.dataset import load_dataset
from graphcal.data.sockets import import_sockets
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from tests.helpers import one_line_error

DATA = Path(__file__).resolve().parent / "data" / "mukca"
PLACEMENTS = ("back_left",)


@pytest.fixture(scope="module")
def panda_urdf_sockets(tmp_path_factory) -> Path:
    """One placement of the MUKCa panda_2 recordings imported on the MUKCa Panda URDF (no inertials)."""
    root = tmp_path_factory.mktemp("sockets")
    for name in PLACEMENTS:
        shutil.copytree(DATA / "panda_2" / name, root / "raw" / name)
    return import_sockets(root / "raw", root / "ds", robot=str(DATA / "urdf" / "panda.urdf"), tip="ball_link")


def with_dynamics(dataset_dir: Path, out: Path) -> Path:
    """A copy of the dataset with a [dynamics] block and torque columns tau1..tau7 (seeded, N m)."""
    shutil.copytree(dataset_dir, out)
    poses = pd.read_csv(out / "poses.csv")
    rng = np.random.default_rng(7)
    for j in range(1, 8):
        poses[f"tau{j}"] = rng.normal(0.0, 5.0, len(poses))
    poses.to_csv(out / "poses.csv", index=False)
    text = (out / "experiment.toml").read_text()
    block = "[dynamics]\nspring_constant = [1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5]\ngear_ratio = 100.0\n\n"
    (out / "experiment.toml").write_text(text.replace("[joints]", block + "[joints]", 1))
    return out


def test_a_urdf_chain_estimates_springs_from_its_torque_columns(panda_urdf_sockets, tmp_path):
    # The fixed set of a URDF chain is chosen on a copy of the poses moved onto their constraints, a copy
    # without the torques: the chooser must not ask that copy for the spring constants.
    ds = load_dataset(with_dynamics(panda_urdf_sockets, tmp_path / "dyn"))
    result = solve(ds, SolveOptions(compliance=("spring2", "spring4")))
    assert result.layout.compliance == ("spring2", "spring4")
    assert result.status.ok, result.message


@pytest.fixture(scope="module")
def panda_sockets(tmp_path_factory) -> Path:
    """The same placement on the built-in Panda, which carries published link inertials."""
    root = tmp_path_factory.mktemp("builtin")
    shutil.copytree(DATA / "panda_2" / PLACEMENTS[0], root / "raw" / PLACEMENTS[0])
    return import_sockets(root / "raw", root / "ds", robot="panda")


def test_compliance_alone_estimates_every_joint_gravity_loads(panda_sockets):
    # No torque columns: the load is the gravity torque of the Panda's own links. Joint 1 is vertical
    # (no gravity torque) and joint 7 carries almost none with the ball on its axis: the data see neither.
    result = solve(load_dataset(panda_sockets), SolveOptions(compliance=("all",)))
    assert result.status.ok, result.message
    assert "spring2" in result.layout.compliance and "spring4" in result.layout.compliance  # shoulder, elbow
    assert not {"spring1", "spring7"} & set(result.layout.compliance)
    assert result.options.compliance == result.layout.compliance  # re-solving the result asks for the same
    springs = result.spring_constants()
    assert all(info["seen_by_data"] for info in springs.values()), springs  # the ones chosen are seen


def test_compliance_alone_where_the_data_see_none_says_so():
    # the bundled IRB 140 set has no deflection in its readings: no joint's compliance is seen
    with pytest.warns(UserWarning, match="the data see the compliance of no joint"):
        result = solve(load_dataset("irb140_table52"), SolveOptions(compliance=("all",)))
    assert result.status.ok and result.layout.compliance == () and result.options.compliance == ()


def test_the_calibrated_robot_carries_the_estimated_compliances(panda_sockets, tmp_path):
    from graphcal.estimation.result import CalibrationResult

    result = solve(load_dataset(panda_sockets), SolveOptions(compliance=("spring2", "spring4")))
    (tmp_path / "r.json").write_text(result.json_text())
    calibrated = CalibrationResult.read(tmp_path / "r.json").calibrated
    springs = result.spring_constants()
    assert calibrated.spring_constant is None  # the Panda's file has arm-side compliances, no motor side
    assert calibrated.compliance[1] == springs["spring2"]["estimate"] != 0.0
    assert calibrated.compliance[3] == springs["spring4"]["estimate"] and calibrated.compliance[2] == 0.0


def test_compliance_on_a_robot_without_masses_is_one_line(panda_urdf_sockets, capsys):
    one_line_error(capsys, ["solve", panda_urdf_sockets, "--compliance"], "tau1..tau7", "link masses", "--inertials")


def test_a_urdf_without_inertials_takes_a_builtin_robots_by_link_name(tmp_path, capsys):
    from graphcal.cli import main
    from graphcal.robot.files import load_robot
    from graphcal.robot.gravity import gravity_torques

    raw = tmp_path / "raw"
    shutil.copytree(DATA / "panda_2" / PLACEMENTS[0], raw / PLACEMENTS[0])
    urdf = DATA / "urdf" / "panda.urdf"
    assert main(["import-sockets", str(raw), str(tmp_path / "ds"), "--robot", str(urdf), "--tip", "ball_link",
                 "--inertials", "panda"]) == 0
    ds = load_dataset(tmp_path / "ds")
    assert load_robot(str(urdf), tip="ball_link").mass is None  # the file itself has none
    q = ds.q_measured[:20]
    np.testing.assert_allclose(gravity_torques(ds.robot, q), gravity_torques(load_robot("panda"), q), atol=1e-9)
    assert ds.robot.compliance_sigma == load_robot("panda").compliance_sigma  # the prior comes along
    # the iiwa 14 built in carries the MUKCa URDF's link names and drake's masses
    iiwa = load_robot(str(DATA / "urdf" / "iiwa14.urdf"), tip="ball_link", inertials="iiwa14")
    q = np.random.default_rng(2).uniform(-1.5, 1.5, (16, 7))
    np.testing.assert_allclose(gravity_torques(iiwa, q), gravity_torques(load_robot("iiwa14"), q), atol=1e-9)
    assert sum(iiwa.mass) == pytest.approx(25.61)


def test_inertials_that_miss_a_chain_link_are_refused_with_the_names(tmp_path, capsys):
    raw = tmp_path / "raw"
    shutil.copytree(DATA / "panda_2" / PLACEMENTS[0], raw / PLACEMENTS[0])
    one_line_error(capsys, ["import-sockets", raw, tmp_path / "ds", "--robot", DATA / "urdf" / "panda.urdf",
                            "--tip", "ball_link", "--inertials", DATA / "urdf" / "gen3lite.urdf"],
                   "no link named panda_link1, panda_link2", "panda_link7", "shoulder_link")
    assert not (tmp_path / "ds").exists()
    one_line_error(capsys, ["import-sockets", raw, tmp_path / "ds", "--robot", DATA / "urdf" / "panda.urdf",
                            "--tip", "ball_link", "--inertials", "irb140"], "irb140", "no link masses by link name")


def test_solve_inertials_gives_the_compliance_its_torques(panda_urdf_sockets, tmp_path):
    # the dataset names no inertials: the solve's own option does, and the result records it
    result = solve(load_dataset(panda_urdf_sockets), SolveOptions(compliance=("spring2", "spring4"), inertials="panda"))
    assert result.status.ok and result.layout.compliance == ("spring2", "spring4")
    assert result.options.inertials == "panda"
    assert result.spring_constants()["spring2"]["seen_by_data"]


def test_simulate_inertials_writes_them_to_the_dataset(tmp_path, capsys):
    from graphcal.cli import main

    urdf = DATA / "urdf" / "iiwa14.urdf"
    argv = ["simulate", str(tmp_path / "sim"), "--robot", str(urdf), "--tip", "ball_link", "--sockets",
            "--fixture=0.5,0,0.3", "--poses", "40"]
    assert main([*argv, "--inertials", "iiwa14"]) == 0
    ds = load_dataset(tmp_path / "sim")
    assert ds.experiment["inertials"] == "iiwa14" and ds.robot.mass == (5.76, 6.35, 3.5, 3.5, 3.5, 1.8, 1.2)
    capsys.readouterr()
    one_line_error(capsys, [*argv[:1], tmp_path / "other", *argv[2:], "--inertials", "panda"],
                   "no link named link_1", "link_7", "panda_link1")
    assert not (tmp_path / "other").exists()
