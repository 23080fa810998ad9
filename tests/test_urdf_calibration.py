"""Calibrating URDF robots (issue 18): the URDF convention's kinematics, the data-chosen fixed set,
recovery on simulated iiwa14 / gen3lite / prismatic chains, the calibrated URDF written back, refusals."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graphcal import load_robot
from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.data.export import urdf as urdf_text
from graphcal.data.sockets import import_sockets
from graphcal.estimation.graph import data_fixed
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import solve
from graphcal.robot.files import robot_from_dict
from graphcal.robot.kinematics import forward, jacobians, joint_axes, link_frames, tool_positions
from graphcal.robot.model import TOOL_NAMES, is_angle
from graphcal.robot.urdf import calibrated_urdf, load_urdf
from graphcal.simulation.shadow import SimulationSpec, simulate
from graphcal.studies.crossval import crossval
from tests.helpers import one_line_error
from tests.urdf_reference import naive_forward

URDF = Path(__file__).resolve().parent / "data" / "mukca" / "urdf"  # vendored, MIT (data/mukca/LICENSE)

#: a small arm with a prismatic joint and a tilted (non-principal) revolute axis, written for these tests
PRISMATIC = """<?xml version="1.0"?>
<robot name="slider">
  <!-- a comment that the calibrated URDF keeps -->
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/><link name="ball"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2.8" upper="2.8" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0.1" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="0.0" upper="0.25" effort="1" velocity="1"/>
  </joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/><axis xyz="0 0.6 0.8"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/>
  </joint>
  <joint name="ball_joint" type="fixed"><parent link="l4"/><child link="ball"/>
    <origin xyz="0.08 0.02 0.03" rpy="0 0 0"/>
  </joint>
</robot>
"""


def _q(model, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(model.lower, -3.0), np.minimum(model.upper, 3.0), (n, model.n_joints))


@pytest.fixture
def slider(tmp_path) -> Path:
    path = tmp_path / "slider.urdf"
    path.write_text(PRISMATIC)
    return path


@pytest.mark.parametrize("name", ["panda", "iiwa14", "gen3lite"])
def test_the_urdf_convention_is_the_chain_and_its_jacobians_are_the_finite_differences(name):
    model = load_robot(URDF / f"{name}.urdf", tip="ball_link")
    chain = load_urdf(URDF / f"{name}.urdf", "ball_link")
    assert model.is_urdf and model.n_joints == chain.n_joints and len(model.parameter_names) == 6 * model.n_joints + 3
    q = _q(model, 40, seed=7)
    np.testing.assert_allclose(tool_positions(model, q),
                               naive_forward(URDF / f"{name}.urdf", chain.base, "ball_link", q)[:, :3, 3], atol=1e-12)
    # perturbed away from nominal so that no parameter sits at a special value
    model = model.with_errors({n: 1e-3 * ((k % 5) - 2) for k, n in enumerate(model.parameter_names)})
    jac = jacobians(model, q, model.parameter_names)
    h = 1e-6
    for k, pname in enumerate(model.parameter_names):
        fd = (tool_positions(model.with_errors({pname: h}), q)
              - tool_positions(model.with_errors({pname: -h}), q)) / (2 * h)
        np.testing.assert_allclose(jac.parameters[:, :, k], fd, atol=1e-8, err_msg=pname)
    for j in range(model.n_joints):
        step = h * np.eye(model.n_joints)[j]
        fd = (tool_positions(model, q + step) - tool_positions(model, q - step)) / (2 * h)
        np.testing.assert_allclose(jac.joints[:, :, j], fd, atol=1e-8)


def test_panda_urdf_model_equals_the_built_in_mdh_panda_with_the_same_tool():
    urdf = load_robot(URDF / "panda.urdf", tip="ball_link")
    mdh = replace(load_robot("panda"), tool=urdf.tool)
    q = _q(urdf, 500, seed=2)
    assert np.abs(tool_positions(urdf, q) - tool_positions(mdh, q)).max() < 1e-9


def test_a_prismatic_joint_and_a_tilted_axis_have_exact_jacobians(slider):
    model = load_robot(slider, tip="ball")
    assert model.prismatic == (False, False, True, False)
    assert model.axis[3] == pytest.approx((0.0, 0.6, 0.8))
    q = _q(model, 30, seed=4)
    np.testing.assert_allclose(tool_positions(model, q), naive_forward(slider, "base", "ball", q)[:, :3, 3], atol=1e-12)
    jac = jacobians(model, q, model.parameter_names)
    h = 1e-6
    for j in range(model.n_joints):
        step = h * np.eye(model.n_joints)[j]
        fd = (tool_positions(model, q + step) - tool_positions(model, q - step)) / (2 * h)
        np.testing.assert_allclose(jac.joints[:, :, j], fd, atol=1e-8)
    for k, pname in enumerate(model.parameter_names):
        fd = (tool_positions(model.with_errors({pname: h}), q)
              - tool_positions(model.with_errors({pname: -h}), q)) / (2 * h)
        np.testing.assert_allclose(jac.parameters[:, :, k], fd, atol=1e-8, err_msg=pname)


def test_a_urdf_chain_round_trips_through_its_robot_toml_form():
    model = load_robot(URDF / "iiwa14.urdf", tip="ball_link")
    changed = model.with_errors({"joint_a3_roll": 1e-3, "joint_a5_x": -2e-4, "tool_y": 1e-4})
    back = robot_from_dict(changed.to_dict(), "x.toml")
    assert back == changed
    assert is_angle("joint_a3_roll") and not is_angle("joint_a3_x")


def _simulated(tmp_path, robot, tip, fixtures, rod, seed, n, errors=None):
    spec = SimulationSpec(robot=str(robot), tip=tip, n_poses=n, seed=seed, fixtures=fixtures, rod_length=rod,
                          errors={} if errors is None else errors)
    sim = simulate(spec)
    out = sim.write(tmp_path / f"{Path(robot).stem}-{seed}-{len(errors or {})}")
    return sim, load_dataset(out)


def _recover(tmp_path, robot, tip, fixtures, rod, seed, n=500):
    """Errors on the data-chosen free set, solved: (result, z-scores of robot and fixture estimates, fixed)."""
    _, nominal_ds = _simulated(tmp_path, robot, tip, fixtures, rod, seed, n)
    chosen = data_fixed(nominal_ds, SolveOptions())
    fixed, reasons = chosen.fixed, chosen.reasons
    model = nominal_ds.robot
    rng = np.random.default_rng(100 + seed)
    errors = {p: float(rng.normal(0, 5e-4 if is_angle(p) else 3e-4))
              for p in model.parameter_names if p not in fixed and p not in chosen.tied_at_nominal}
    sim, ds = _simulated(tmp_path, robot, tip, fixtures, rod, seed, n, errors)
    result = solve(ds)
    assert result.converged
    # fixed: the generic dependencies, and the ones tied at nominal where the data do not see them away from it
    assert set(fixed) <= set(result.layout.fixed) <= set(fixed) | set(chosen.tied_at_nominal)
    truth = {p: sim.true.value(p) for p in model.parameter_names if p not in result.layout.fixed}
    for fid, centre in sim.fixtures.items():
        truth.update({f"fixture{fid}_{a}": float(c) for a, c in zip("xyz", centre, strict=True)})
    z = {p: (result.estimates[result.names.index(p)] - v) / result.stddev[result.names.index(p)]
         for p, v in truth.items()}
    return result, z, fixed, reasons


@pytest.mark.parametrize("name, fixtures, rod", [
    ("iiwa14", ((0.5, 0.0, 0.3), (0.0, 0.5, 0.3), (-0.3, -0.4, 0.4)), 0.25),
    ("gen3lite", ((0.35, 0.0, 0.2), (0.0, 0.35, 0.2), (0.25, -0.25, 0.35)), 0.2),
])
def test_simulated_urdf_robots_recover_the_identifiable_origin_errors(tmp_path, name, fixtures, rod):
    chi2, worst, centres = [], [], []
    for seed in (1, 2, 3):
        result, z, fixed, reasons = _recover(tmp_path, URDF / f"{name}.urdf", "ball_link", fixtures, rod, seed)
        worst.append(max(abs(v) for p, v in z.items() if not p.startswith("fixture")))
        centres.append(max(abs(v) for p, v in z.items() if p.startswith("fixture")))
        chi2.append(result.reduced_chi2)
        assert result.rank.full_rank
    assert max(worst) < 3.0, worst  # every identifiable origin error of every seed, within 3 sigma
    # the fixture heights move together (correlation ~0.85): gen3lite's seed 3 has them at -2.4 .. -3.1 sigma
    assert max(centres) < 3.5, centres
    assert 0.8 <= float(np.mean(chi2)) <= 1.25, chi2
    # the fixed set is named with its dependency: the base's translations are the fixtures'
    base_joint = result.nominal.joint_names[0].replace("-", "_")
    assert f"{base_joint}_x" in fixed and re.search(rf"{base_joint}_x ~ fixture0_x",
                                                    result.descriptions["chosen_fixed"])
    assert all(reasons[p] for p in fixed)
    assert "fixed from the data" in result.report()
    assert json.loads(json.dumps(result.to_json()))["identifiability"]["fixed_from_data"]


def test_a_urdf_with_a_prismatic_joint_simulates_and_solves(tmp_path, slider):
    result, z, fixed, _ = _recover(tmp_path, slider, "ball", ((0.35, 0.1, 0.35), (0.3, -0.2, 0.5)), 0.15, seed=5, n=400)
    assert max(abs(v) for v in z.values()) < 3.0, z
    assert 0.7 < result.reduced_chi2 < 1.3
    assert "j3_x" not in fixed or "j3_x" in result.descriptions["chosen_fixed"]


def test_the_calibrated_urdf_changes_only_joint_origins_and_reloads_to_the_result(tmp_path, slider):
    _, ds = _simulated(tmp_path, slider, "ball", ((0.35, 0.1, 0.35), (0.3, -0.2, 0.5)), 0.15, 6, 300,
                       errors={"j2_x": 4e-4, "j4_roll": 1e-3, "tool_y": -3e-4})
    out = tmp_path / "r.json"
    assert main(["solve", str(ds.path), "--json", str(out)]) == 0
    assert main(["export", str(out), "--urdf", str(tmp_path / "cal.urdf")]) == 0
    before = (ds.path / "slider.urdf").read_text().splitlines()
    after = (tmp_path / "cal.urdf").read_text().splitlines()
    assert len(before) == len(after)
    changed = [(a, b) for a, b in zip(before, after, strict=True) if a != b]
    assert changed and all("<origin " in b for _, b in changed)  # nothing but origins moved
    assert "<!-- a comment that the calibrated URDF keeps -->" in after[2]
    cal = CalibrationResult.read(out)
    reloaded = load_robot(tmp_path / "cal.urdf", tip="ball")
    q = _q(reloaded, 300, seed=9)
    assert np.abs(tool_positions(reloaded, q) - tool_positions(cal.calibrated, q)).max() < 1e-9
    assert np.abs(tool_positions(cal.calibrated, q) - tool_positions(cal.nominal, q)).max() > 1e-5


BAD = {
    "malformed": ("<robot name='x'><link name='a'/>", "not well-formed XML at line 1"),
    "short axis": (PRISMATIC.replace('<axis xyz="0 0.6 0.8"/>', '<axis xyz="0 0.6"/>'),
                   "joint 'j4': <axis xyz=\"0 0.6\"> must be 3 numbers"),
    "missing tip": (PRISMATIC, "tip link 'hand' is not a link of this URDF (links: base, l1"),
    "mimic": (PRISMATIC.replace('<axis xyz="0 0.6 0.8"/>', '<axis xyz="0 0.6 0.8"/><mimic joint="j1"/>'),
              "joint 'j4' mimics 'j1'"),
    "closed chain": (PRISMATIC.replace("</robot>", '<joint name="loop" type="fixed"><parent link="l4"/>'
                                                   '<child link="l1"/></joint></robot>'),
                     "link 'l1' is the child of joints j1, loop: a closed chain"),
    "no limits": (PRISMATIC.replace('<limit lower="0.0" upper="0.25" effort="1" velocity="1"/>', ""),
                  "joint 'j3' is prismatic but has no <limit"),
    "non-unit axis": (PRISMATIC.replace('<axis xyz="0 0.6 0.8"/>', '<axis xyz="0 1 1"/>'),
                      "joint 'j4': <axis xyz=\"0 1 1\"> is not a unit vector"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_urdfs_give_one_line_naming_the_file_and_element(tmp_path, capsys, case):
    text, message = BAD[case]
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    out = tmp_path / "ds"
    tip = "hand" if case == "missing tip" else "ball"
    code = main(["simulate", str(out), "--robot", str(path), "--tip", tip, "--poses", "20"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(path) in err and message in err, err
    assert not out.exists()


def test_a_urdf_robot_without_its_tip_is_refused_with_the_links(tmp_path, capsys, slider):
    assert main(["simulate", str(tmp_path / "ds"), "--robot", str(slider), "--poses", "20"]) == 2
    err = capsys.readouterr().err
    assert "needs its tip link" in err and "links: base, l1, l2, l3, l4, ball" in err
    assert TOOL_NAMES[0] == "tool_x"


def test_built_in_iiwa14_is_its_urdf():
    builtin, urdf = load_robot("iiwa14"), load_robot(URDF / "iiwa14.urdf", tip="ball_link")
    q = _q(urdf, 200, seed=3)
    assert np.abs(tool_positions(builtin, q) - tool_positions(urdf, q)).max() < 1e-12
    assert builtin.limits.tolist() == urdf.limits.tolist() and "MUKCa" in builtin.source


@pytest.mark.parametrize("name, a2, d1, fixtures, rod", [
    ("ur5e", -0.425, 0.1625, ((0.45, 0.1, 0.15), (-0.2, 0.45, 0.3)), 0.2),
    ("ur10e", -0.6127, 0.1807, ((0.6, 0.15, 0.2), (-0.3, 0.6, 0.4)), 0.3),
])
def test_built_in_universal_robots_follow_the_published_dh_and_calibrate(tmp_path, name, a2, d1, fixtures, rod):
    model = load_robot(name)
    assert model.value("a2") == a2 and model.value("d1") == d1 and "Universal Robots" in model.source
    assert model.has_beta == (False, True, True, False, False, False)  # the parallel axes 2-4
    spec = SimulationSpec(robot=name, n_poses=500, seed=4, fixtures=fixtures, rod_length=rod)
    sim = simulate(spec)
    result = solve(load_dataset(sim.write(tmp_path / name)))
    assert result.converged and result.rank.full_rank and 0.8 < result.reduced_chi2 < 1.25
    z = [(result.estimates[result.names.index(p)] - sim.true.value(p)) / result.stddev[result.names.index(p)]
         for p in result.layout.free if p in sim.errors]
    assert len(z) >= 10 and max(map(abs, z)) < 3.5


def test_panda_urdf_crossvalidates_as_the_mdh_panda_on_real_socket_data(tmp_path):
    """MUKCa panda_2 (vendored), trained on one placement and judged on the others: the URDF chain's
    held-out consistency within 5 % of the modified-DH Panda's, mean and median (train on 4: see the
    issue note, it takes minutes)."""
    real = Path(__file__).resolve().parent / "data" / "mukca" / "panda_2"
    mdh = load_dataset(import_sockets(real, tmp_path / "mdh"))
    urdf = load_dataset(import_sockets(real, tmp_path / "urdf", robot=str(URDF / "panda.urdf"), tip="ball_link"))
    assert urdf.robot.is_urdf and urdf.n_poses == mdh.n_poses
    a, b = (crossval(ds, (1,)).by_train_size().loc[1] for ds in (mdh, urdf))
    for stat in ("consistency_mean_um", "consistency_median_um"):
        assert abs(b[stat] / a[stat] - 1) < 0.05, (stat, a[stat], b[stat])
    result = solve(urdf)
    assert result.converged and result.rank.full_rank
    # the calibrated URDF's forward kinematics is the result's
    text = tmp_path / "cal.urdf"
    text.write_text(urdf_text(result.identified))
    reloaded = load_robot(text, tip="ball_link")
    assert np.abs(tool_positions(reloaded, urdf.q) - tool_positions(result.identified, urdf.q)).max() < 1e-9


def test_socket_simulation_of_a_urdf_robot_estimates_the_seating_and_the_program_refuses_it(tmp_path, capsys):
    out = tmp_path / "s"
    args = ["simulate", str(out), "--robot", str(URDF / "gen3lite.urdf"), "--tip", "ball_link", "--sockets",
            "--seat-sigma", "5e-5", "--poses", "240", "--distance-sigma", "1e-5", "--seed", "2"]
    for c in ("0.35,0,0.2", "0.4,0,0.2", "0,0.35,0.25", "0,0.4,0.25"):
        args += [f"--fixture={c}"]
    assert main(args) == 0
    assert "4 socket(s), seating error 5e-05 m per axis" in capsys.readouterr().out
    ds = load_dataset(out)
    assert {f.kind for f in ds.fixtures} == {"socket"} and len(ds.fixture_distances) == 3
    result = solve(ds)
    assert result.converged and result.rank.full_rank
    assert abs(result.seating[0] - 5e-5) < 3 * result.seating[1]
    # planned as a URDF chain, but with the dock straight up (given) no pass can start there: the tool cannot
    # point down at it from above (without --dock the dock tilts towards the base: tests/test_docking.py)
    one_line_error(capsys, ["program", "--robot", URDF / "gen3lite.urdf", "--tip", "ball_link", "--fixture",
                            "0.35,0,0.2", "--rod-length", "0.2", "--dock", "0,0,1"],
                   "only 0 of 200000 random poses are reachable", "in a wrist configuration with no dock pose")


def test_identifiability_report_and_export_of_a_urdf_result(tmp_path, capsys, slider):
    _, ds = _simulated(tmp_path, slider, "ball", ((0.35, 0.1, 0.35), (0.3, -0.2, 0.5)), 0.15, 8, 200,
                       errors={"j2_x": 4e-4})
    assert main(["identifiability", str(ds.path)]) == 0
    text = capsys.readouterr().out
    assert "Joint  x  y  z  roll  pitch  yaw" in text and re.search(r"j1 +n +n +n", text)
    out = tmp_path / "r.json"
    assert main(["solve", str(ds.path), "--json", str(out)]) == 0
    model = json.loads(out.read_text())["model"]
    assert model["convention"] == "urdf" and [j["name"] for j in model["joints"]] == ["j1", "j2", "j3", "j4"]
    assert model["tip"] == "ball" and model["urdf"].endswith("slider.urdf")
    assert main(["report", str(out), "--markdown", str(tmp_path / "r.md")]) == 0
    assert "fixed from the data" in (tmp_path / "r.md").read_text()
    capsys.readouterr()
    assert main(["export", str(out)]) == 0
    changes = capsys.readouterr().out
    assert "# urdf: A_i = Trans(x, y, z)" in changes and re.search(r"j2_x +mm", changes)


def test_batch_fleet_and_verify_with_urdf_robots(tmp_path, capsys):
    robot = str(URDF / "gen3lite.urdf")
    (tmp_path / "runs").mkdir()
    for seed in (1, 2, 3):
        assert main(["simulate", str(tmp_path / "runs" / f"g{seed}"), "--robot", robot, "--tip", "ball_link",
                     "--poses", "200", "--fixture=0.35,0,0.2", "--fixture=0,0.35,0.2", "--rod-length", "0.2",
                     "--seed", str(seed)]) == 0
    assert main(["batch", str(tmp_path / "runs" / "g*"), "--out", str(tmp_path / "res")]) == 0
    assert "3 of 3 dataset(s) converged" in capsys.readouterr().out
    assert main(["fleet", str(tmp_path / "res")]) == 0
    fleet = capsys.readouterr().out
    assert "[[Fleet]] gen3lite.urdf: 3 robot(s)" in fleet and re.search(r"joint_2_x +um +3 ", fleet)
    ver = tmp_path / "ver.csv"
    assert main(["simulate-verification", str(ver), "--truth", str(tmp_path / "runs" / "g1"), "--path", "random",
                 "--poses", "40"]) == 0
    assert main(["verify", str(tmp_path / "res" / "g1.json"), str(ver)]) == 0
    position = float(re.search(r"position ([-\d.]+) %", capsys.readouterr().out).group(1))
    assert position > 80  # mean |dp|, calibrated over nominal


def _continuous(slider: Path) -> Path:
    """The slider with its wrist joint continuous (no limits) and a joint named like a DH parameter."""
    text = slider.read_text().replace('<joint name="j4" type="revolute">', '<joint name="beta_j4" type="continuous">')
    text = text.replace('<limit lower="-2.5" upper="2.5" effort="1" velocity="1"/>', "")
    path = slider.with_name("continuous.urdf")
    path.write_text(text)
    return path


def test_continuous_joints_simulate_round_trip_and_export(tmp_path, slider, capsys):
    path = _continuous(slider)
    model = load_robot(path, tip="ball")
    assert model.lower[3] == -np.inf and model.upper[3] == np.inf
    assert robot_from_dict(model.to_dict(), "x.toml") == model  # inf limits survive the robot TOML
    for kind in ("sphere", "socket"):
        sim = simulate(SimulationSpec(robot=str(path), tip="ball", n_poses=60, seed=1, fixture_kind=kind,
                                      fixtures=((0.35, 0.1, 0.35), (0.3, -0.2, 0.5)), rod_length=0.15))
        assert np.all(np.isfinite(sim.q_true)) and sim.q_true.shape == (60, 4)
    _, ds = _simulated(tmp_path, path, "ball", ((0.35, 0.1, 0.35), (0.3, -0.2, 0.5)), 0.15, 3, 200,
                       errors={"j2_x": 3e-4})
    out = tmp_path / "r.json"
    assert main(["solve", str(ds.path), "--json", str(out)]) == 0
    capsys.readouterr()
    assert main(["export", str(out)]) == 0  # a joint named beta_j4 is not a Hayati beta
    assert re.search(r"beta_j4_roll +deg", capsys.readouterr().out)
    assert main(["export", str(out), "--toml", str(tmp_path / "cal.toml")]) == 0
    calibrated = load_robot(tmp_path / "cal.toml")
    assert calibrated.upper[3] == np.inf and calibrated == replace(CalibrationResult.read(out).calibrated,
                                                                   name=calibrated.name,
                                                                   description=calibrated.description,
                                                                   source=calibrated.source)
    ver = tmp_path / "ver.csv"
    assert main(["simulate-verification", str(ver), "--truth", str(ds.path), "--path", "random", "--poses", "30"]) == 0
    assert main(["verify", str(tmp_path / "cal.toml"), str(ver)]) == 0  # its nominal_robot is the URDF, with its tip
    assert "Improvement of calibrated over nominal" in capsys.readouterr().out


def test_write_back_ignores_commented_out_xml(tmp_path, slider):
    text = slider.read_text().replace('<joint name="j2" type="revolute">',
                                      '<!-- <joint name="j2" type="revolute"> an old one --><joint name="j2" '
                                      'type="revolute"><!-- <origin xyz="9 9 9"/> -->')
    path = tmp_path / "commented.urdf"
    path.write_text(text)
    model = load_robot(path, tip="ball").with_errors({"j2_x": 1e-3, "j2_roll": 2e-3})
    written = calibrated_urdf(model)
    assert '<!-- <origin xyz="9 9 9"/> -->' in written and "an old one" in written
    (tmp_path / "back.urdf").write_text(written)
    q = _q(model, 50, seed=2)
    back = load_robot(tmp_path / "back.urdf", tip="ball")
    assert np.abs(tool_positions(back, q) - tool_positions(model, q)).max() < 1e-9


def test_sensitivity_refuses_a_urdf_chain(tmp_path, slider, capsys):
    _, ds = _simulated(tmp_path, slider, "ball", ((0.35, 0.1, 0.35), (0.3, -0.2, 0.5)), 0.15, 3, 100)
    assert main(["sensitivity", str(ds.path)]) == 2
    assert "is a URDF chain" in capsys.readouterr().err


def test_export_refuses_to_write_over_the_urdf_it_reads(tmp_path, slider, capsys):
    _, ds = _simulated(tmp_path, slider, "ball", ((0.35, 0.1, 0.35), (0.3, -0.2, 0.5)), 0.15, 4, 100)
    out = tmp_path / "r.json"
    assert main(["solve", str(ds.path), "--json", str(out)]) == 0
    source = ds.path / "slider.urdf"
    before = source.read_text()
    assert main(["export", str(out), "--urdf", str(source)]) == 2
    assert "names a file this command reads" in capsys.readouterr().err and source.read_text() == before


def _turn_about_last_axis(model, nominal, q) -> np.ndarray:
    """Per pose, the angle (rad) by which ``model``'s last link turns its tip frame about the last joint's
    axis, from ``nominal``'s: the tip frame in the frame of the link before the last joint, compared."""
    import gtsam

    def local(m):
        before = link_frames(m, q)[:, -2, :3, :3]
        return np.einsum("nji,njk->nik", before, forward(m, q)[:, :3, :3])

    a, b = local(nominal), local(model)
    tip = forward(nominal, q)[:, :3, :3]
    axis = np.einsum("nji,nj->ni", tip, joint_axes(nominal, q)[0][:, -1])  # in the nominal tip frame
    turn = np.array([gtsam.Rot3.Logmap(gtsam.Rot3(r)) for r in np.einsum("nji,njk->nik", a, b)])
    return np.einsum("ni,ni->n", turn, axis)


def test_the_exported_panda_urdf_keeps_its_flange_where_the_ball_cannot_see_it(tmp_path):
    """The last joint's origin rotation about its own axis turns the tool offset about that axis: the ball
    cannot tell the two apart. It is held (as the built-in Panda holds theta7) and the tool offset takes the
    ball's place, so the exported URDF's flange is turned about joint 7 by no more than 3 std of what the data
    say (the chain had put 639 mrad, 36.6 deg, there against a 19 mrad std). The tip frame is compared in the
    frame of link 6, so that the offsets the data do see upstream (joint 4's, 22 mrad) do not enter."""
    real = Path(__file__).resolve().parent / "data" / "mukca" / "panda_2"
    ds = load_dataset(import_sockets(real, tmp_path / "urdf", robot=str(URDF / "panda.urdf"), tip="ball_link"))
    result = solve(ds)
    assert "panda_joint7_pitch" in result.layout.fixed
    text = tmp_path / "cal.urdf"
    text.write_text(urdf_text(result.identified))
    exported = load_robot(text, tip="ball_link")
    q = ds.q[::25]
    turn = _turn_about_last_axis(exported, ds.robot, q)
    names = [n for n in result.names if n in result.layout.free]
    columns = [list(result.names).index(n) for n in names]
    cov = np.asarray(result.covariance)[np.ix_(columns, columns)]
    h = 1e-7
    grad = np.stack([(_turn_about_last_axis(result.identified.with_parameters(
        {n: result.identified.value(n) + h}), ds.robot, q) - turn) / h for n in names], axis=1)
    std = np.sqrt(np.einsum("np,pk,nk->n", grad, cov, grad))
    assert np.all(np.abs(turn) <= 3 * std + 1e-9), (turn, std)


def test_a_chain_of_120_joints_is_refused_at_once(tmp_path, capsys):
    """A URDF of 120 links in a row (a conveyor, a whole tree taken as a chain) is refused with its length when
    it is read, before any kinematics (it took 30 to 100 s to fail)."""
    links = "".join(f'<link name="l{i}"/>' for i in range(121))
    joints = "".join(f'<joint name="j{i}" type="revolute"><origin xyz="0.01 0 0" rpy="0 0 0"/><parent link="l{i}"/>'
                     f'<child link="l{i + 1}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>'
                     "</joint>" for i in range(120))
    path = tmp_path / "long.urdf"
    path.write_text(f'<robot name="long">{links}{joints}</robot>')
    one_line_error(capsys, ["simulate", str(tmp_path / "out"), "--robot", str(path), "--tip", "l120"],
                   "120 movable joints", "at most 16")
    assert not (tmp_path / "out").exists()
