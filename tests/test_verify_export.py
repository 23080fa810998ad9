"""Verification against external measurements (graphcal.verification) and model export (graphcal.data.export).

The acceptance (issue 8): on simulated data (an IRB140 shadow robot with
the errors of thesis Table 5.2, identified from a simulated ball-bar run),
``verify`` reports the calibrated model's errors at the level of the
simulated noise and the nominal model's at the level of the simulated
errors.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graphcal.cli import build_parser
from graphcal.data.dataset import load_dataset
from graphcal.data.export import (
    changes_table,
    exported_model,
    fixed_parameters,
    joint_origins,
    parameter_stddev,
    robot_toml,
    urdf,
)
from graphcal.errors import DatasetError, GraphcalError
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import solve
from graphcal.report.result_figures import verification_figure
from graphcal.robot.files import load_robot
from graphcal.robot.geometry import position_rms
from graphcal.robot.ik import pose_ik
from graphcal.robot.kinematics import forward, parameter_jacobian, tool_positions
from graphcal.robot.urdf import matrix_rpy
from graphcal.simulation.shadow import THESIS_TABLE_5_2, SimulationSpec, random_errors, simulate
from graphcal.simulation.verification import SQUARE_ORIENTATION, VerificationSpec, load_truth, simulate_verification
from graphcal.verification.accuracy import position_accuracy
from graphcal.verification.data import load_models, load_verification
from graphcal.verification.verify import verify
from tests.helpers import random_joints

#: Simulated measurement noise (m per axis) and the mean 3-D length of such noise, sqrt(8/pi) sigma.
NOISE_POSITION = 20e-6
NOISE_MEAN_3D = math.sqrt(8.0 / math.pi) * NOISE_POSITION


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """A solved Table 5.2 IRB140 run: (dataset dir, result JSON path, CalibrationResult)."""
    root = tmp_path_factory.mktemp("verify")
    sim = simulate(SimulationSpec(robot="irb140", n_poses=500, noise=3e-5, errors=THESIS_TABLE_5_2, seed=3))
    ds_dir = sim.write(root / "ds")
    result = solve(load_dataset(ds_dir))
    assert result.converged
    json_path = root / "result.json"
    result.write_json(json_path)
    return ds_dir, json_path, result


def _cli(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


def _identification_rms(result, q: np.ndarray) -> float:
    """Tool-position std (m) from the result's covariance, propagated to the joints q (rms over poses)."""
    free = [n for n in result.names if n in result.nominal.parameter_names]
    idx = [result.names.index(n) for n in free]
    jac = parameter_jacobian(result.identified, q, free)
    cov = result.covariance[np.ix_(idx, idx)]
    return float(np.sqrt(np.mean(np.einsum("nip,pq,niq->n", jac, cov, jac))))


# ================================================================ acceptance
def test_acceptance_random_poses(calibrated, tmp_path):
    """Calibrated at the noise level, nominal at the level of the Table 5.2 errors, > 80 % better.

    "Noise level" is the measurement noise combined with the identification
    noise: the calibrated model's own rms tool-position error against the
    true robot at the verification joints after best-fit alignment (what
    no verification can remove), cross-checked with the result's covariance
    propagated to those joints (larger: the base fit absorbs part of it).
    """
    ds_dir, json_path, result = calibrated
    truth = load_truth(ds_dir)
    sim = simulate_verification(truth, VerificationSpec(path="random", n_poses=50, seed=2,
                                                        noise_position=NOISE_POSITION, noise_orientation=1e-4))
    csv_path, truth_path = sim.write(tmp_path / "random.csv")
    assert truth_path.is_file()
    out = verify(load_models(CalibrationResult.read(json_path)), load_verification(csv_path))
    nominal, cal = out.result("nominal").as_dict(), out.result("calibrated").as_dict()

    ident = position_rms(tool_positions(result.identified, sim.q_true), tool_positions(truth.true, sim.q_true))
    ident_cov = _identification_rms(result, sim.q_true)
    combined = math.hypot(NOISE_MEAN_3D, ident)
    assert ident < 2 * ident_cov
    assert NOISE_POSITION < cal["dp_mean"] < 3 * combined
    assert cal["dp_mean"] < 3 * math.hypot(NOISE_MEAN_3D, ident_cov)
    assert 300e-6 < nominal["dp_mean"] < 5e-3
    assert out.improvement_position > 80.0
    assert out.improvement_orientation > 50.0
    # the fitted base frame is the simulated one (a few cm and degrees away from the robot base)
    fit = out.result("calibrated").fit
    angle = np.linalg.norm(Rotation.from_matrix(fit.rotation @ sim.base_rotation.T).as_rotvec())
    assert np.linalg.norm(sim.base_translation) > 0.01
    assert angle < 1e-3 and np.linalg.norm(fit.translation - sim.base_translation) < 1e-3
    tool_angle = np.linalg.norm(Rotation.from_matrix(fit.tool_rotation @ sim.tool_rotation.T).as_rotvec())
    assert tool_angle < 1e-3
    # the numbers of thesis Tables 5.5-5.7, one row per model, SI; the report prints them in mm, mrad
    table = out.table()
    assert list(table.index) == ["nominal", "calibrated"]
    assert list(table.columns) == ["dpx", "dpy", "dpz", "dp_mean", "dp_rms", "dp_max",
                                   "dgx", "dgy", "dgz", "dg_mean", "dg_rms", "dg_max"]
    assert table.loc["calibrated", "dp_mean"] == pytest.approx(cal["dp_mean"])
    text = out.report()
    assert "Improvement of calibrated over nominal: position" in text
    for row in ("|dpx| mean [mm]", "|dpy| mean [mm]", "|dpz| mean [mm]", "|dgx| mean [mrad]",
                "|dgy| mean [mrad]", "|dgz| mean [mrad]", "|dp| rms [mm]"):
        assert row in text
    assert f"|dp| mean [mm]      {table.loc['nominal', 'dp_mean'] * 1e3:.4f}" in text
    assert "<pre>" in out._repr_html_()
    json_out = out.to_json()
    assert json_out["improvement_percent"]["position"] == pytest.approx(out.improvement_position)
    # the thesis's metric, from the table's per-axis means, labelled as such in the report and the JSON
    per_axis = [np.linalg.norm(table.loc[m, ["dpx", "dpy", "dpz"]]) for m in ("nominal", "calibrated")]
    assert out.thesis_improvement_position == pytest.approx(100 * (1 - per_axis[1] / per_axis[0]))
    assert f"Improvement as the thesis computes it (5.5: 1 - |(mean|dx|, mean|dy|, mean|dz|)| / the same of " \
           f"nominal): position {out.thesis_improvement_position:.2f} %, orientation" in text
    assert json_out["improvement_percent"]["thesis_orientation"] == pytest.approx(out.thesis_improvement_orientation)


def test_square_path_cli_and_plot(calibrated, tmp_path, capsys):
    """The thesis square (Fig. 5.10) through the CLI pieces: CSV, verify with --plot/--json."""
    ds_dir, json_path, _ = calibrated
    csv_path = tmp_path / "square.csv"
    assert _cli(["simulate-verification", str(csv_path), "--truth", str(ds_dir), "--poses", "24",
                 "--repeats", "2", "--seed", "5"]) == 0
    data = load_verification(csv_path)
    assert data.n_poses == 48 and data.n_repeated_targets == 24
    # the nominal model's square: horizontal, tool pointing down, corners included
    nominal = load_robot("irb140")
    frames = forward(nominal, data.q[:24])
    assert np.ptp(frames[:, 2, 3]) < 1e-9
    assert np.allclose(frames[:, :3, :3], SQUARE_ORIENTATION, atol=1e-9)
    xy = frames[:, :2, 3]
    assert np.ptp(xy[:, 0]) == pytest.approx(np.ptp(xy[:, 1]), abs=1e-9)
    capsys.readouterr()
    plot, out_json = tmp_path / "square.png", tmp_path / "square.json"
    assert _cli(["verify", str(json_path), str(csv_path), "--plot", str(plot), "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    assert "ISO 9283 position accuracy AP_p" in text and "|dpz| mean [mm]" in text
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = verify(load_models(CalibrationResult.read(json_path)), data)
    assert out.result("calibrated").as_dict()["dp_mean"] < out.result("nominal").as_dict()["dp_mean"]
    assert len(verification_figure(out).axes) == 4


def test_repeated_visits_ap(calibrated):
    """AP_p of the calibrated model over repeated visits is at the noise level, the nominal's far above."""
    ds_dir, json_path, _ = calibrated
    sim = simulate_verification(load_truth(ds_dir), VerificationSpec(path="random", n_poses=12, repeats=4, seed=8,
                                                                     noise_position=NOISE_POSITION))
    data = load_verification_from(sim)
    out = verify(load_models(CalibrationResult.read(json_path)), data)
    nominal, cal = out.result("nominal").accuracy, out.result("calibrated").accuracy
    assert list(cal.visits) == [4] * 12
    assert cal.mean < 0.2 * nominal.mean
    # repeatability is the measurement noise alone (no joint noise): about 2-4 sigma
    assert np.all(cal.repeatability < 8 * NOISE_POSITION)


def load_verification_from(sim):
    """Write a SimulatedVerification to a temporary CSV and load it."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path, _ = sim.write(Path(d) / "v.csv")
        return load_verification(path)


def test_ap_hand_made():
    """ISO 9283 AP_p = |barycentre - command|, RP_l = mean(l) + 3 S_l, targets visited once left out."""
    attained = np.array([[1, 0, 0], [3, 0, 0], [0, 1, 0], [0, 1, 2], [0, 1, 4], [5, 5, 5]], dtype=float)
    commanded = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 2], [0, 0, 2], [0, 0, 2], [0, 0, 0]], dtype=float)
    acc = position_accuracy(attained, commanded, np.array([7, 7, 3, 3, 3, 9]))
    assert list(acc.target) == [3, 7] and list(acc.visits) == [3, 2]
    assert acc.accuracy == pytest.approx([1.0, 2.0])
    assert acc.repeatability == pytest.approx([4 / 3 + 3 * math.sqrt(4 / 3), 1.0])
    assert acc.max == pytest.approx(2.0) and acc.mean == pytest.approx(1.5)
    assert position_accuracy(attained, commanded, np.arange(6)) is None


def test_gravity_compliance(tmp_path):
    """With gravity the file carries tau1..tau6; the eq. 5.1 correction brings the calibrated model back."""
    sim = simulate(SimulationSpec(robot="irb140", n_poses=300, noise=3e-5, errors=THESIS_TABLE_5_2, seed=4,
                                  gravity=True))
    ds_dir = sim.write(tmp_path / "ds")
    result = solve(load_dataset(ds_dir))
    result.write_json(tmp_path / "r.json")
    vsim = simulate_verification(load_truth(ds_dir), VerificationSpec(path="random", n_poses=40, seed=3))
    assert vsim.torques is not None and np.max(np.abs(vsim.q_true - vsim.q_command)) > 1e-4
    data = load_verification_from(vsim)
    assert data.torques is not None
    models = load_models(CalibrationResult.read(tmp_path / "r.json"))
    with_c = verify(models, data).result("calibrated").as_dict()["dp_mean"]
    without = verify(models, data, compliance=False).result("calibrated").as_dict()["dp_mean"]
    assert with_c < 0.7 * without


def test_tool_offset_fit(calibrated):
    """A marker off the ball: fitted jointly with the base on random poses; flagged on the square."""
    ds_dir, json_path, _ = calibrated
    truth = load_truth(ds_dir)
    offset = (0.01, -0.005, 0.1)
    data = load_verification_from(simulate_verification(truth, VerificationSpec(path="random", seed=4,
                                                                                marker_offset=offset)))
    models = load_models(CalibrationResult.read(json_path))
    plain = verify(models, data).result("calibrated").as_dict()["dp_mean"]
    fitted = verify(models, data, fit_tool_offset=True)
    cal = fitted.result("calibrated")
    assert np.linalg.norm(cal.fit.tool_offset - offset) < 1e-4
    assert cal.as_dict()["dp_mean"] < 0.2 * plain
    assert not fitted.notes
    square = load_verification_from(simulate_verification(truth, VerificationSpec(n_poses=16, seed=4)))
    notes = verify(models, square, fit_tool_offset=True).notes
    assert notes and "poorly determined" in notes[0]


def test_pose_ik_converges():
    """The 6-D DLS IK reaches given tool frames (panda: redundant, mdh)."""
    model = load_robot("panda")
    q_true = random_joints(model, 20, seed=3) * 0.5 + np.asarray(model.limits.mean(axis=1)) * 0.5
    frames = forward(model, q_true)
    q0 = q_true + np.random.default_rng(1).normal(0, 0.1, q_true.shape)
    q, ok = pose_ik(model, frames[:, :3, 3], frames[:, :3, :3], q0)
    assert ok.all()
    assert np.allclose(forward(model, q), frames, atol=1e-10)


# ==================================================================== models
def test_load_models_variants(calibrated, tmp_path):
    """Result JSON (with --nominal override), robot TOML with nominal_robot, built-in name alone."""
    _, json_path, result = calibrated
    m = load_models(CalibrationResult.read(json_path))
    assert m.nominal.name == "irb140" and m.kind == "result"
    assert m.calibrated.parameters() == pytest.approx(result.identified.parameters(), abs=0)
    assert load_models(CalibrationResult.read(json_path, nominal="irb140")).nominal.name == "irb140"
    alone = load_models("irb140")
    assert alone.nominal is None and [label for label, _ in alone.labelled()] == ["model"]
    with pytest.raises(GraphcalError, match="unknown robot 'nope'"):
        load_models(CalibrationResult.read(json_path, nominal="nope"))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(GraphcalError, match=r"bad\.json: JSON syntax error at line 1"):
        CalibrationResult.read(bad)


# ==================================================================== export
def test_toml_round_trip_exact(calibrated, tmp_path, capsys):
    """The exported robot TOML loads back to exactly the calibrated model, and verifies like the JSON."""
    ds_dir, json_path, result = calibrated
    assert _cli(["export", str(json_path), "--toml", str(tmp_path / "cal.toml"),
                 "--urdf", str(tmp_path / "cal.urdf"), "--changes", str(tmp_path / "cal.txt")]) == 0
    cal = CalibrationResult.read(json_path)
    expected = exported_model(cal)
    loaded = load_robot(str(tmp_path / "cal.toml"))
    assert loaded == expected
    assert loaded.parameters() == result.identified.parameters()  # exact: every float round-trips
    assert loaded.limits.tolist() == result.nominal.limits.tolist()
    assert loaded.spring_constant == result.nominal.spring_constant
    assert robot_toml(cal) == (tmp_path / "cal.toml").read_text()
    assert "nominal_robot = \"irb140\"" in robot_toml(cal) and str(json_path.resolve()) in robot_toml(cal)
    # a robot = "path" dataset uses it
    ds = tmp_path / "ds2"
    ds.mkdir()
    for name in ("poses.csv",):
        (ds / name).write_text((ds_dir / name).read_text())
    text = (ds_dir / "experiment.toml").read_text().replace('robot = "irb140"', 'robot = "../cal.toml"')
    (ds / "experiment.toml").write_text(text)
    assert load_dataset(ds).robot.parameters() == loaded.parameters()
    # verify with the TOML finds its nominal and gives the JSON's numbers
    data = load_verification_from(simulate_verification(load_truth(ds_dir), VerificationSpec(path="random",
                                                                                             n_poses=20)))
    a = verify(load_models(CalibrationResult.read(json_path)), data).table()
    b = verify(load_models(tmp_path / "cal.toml"), data).table()
    assert np.allclose(a.to_numpy(), b.to_numpy(), rtol=1e-12, atol=0)


def test_changes_table(calibrated):
    _, json_path, result = calibrated
    cal = CalibrationResult.read(json_path)
    text = changes_table(cal.nominal, exported_model(cal), parameter_stddev(cal), fixed_parameters(cal), source="test")
    lines = {line.split()[0]: line for line in text.splitlines() if not line.startswith("#")}
    a2 = lines["a2"].split()
    assert a2[1] == "mm" and float(a2[2]) == pytest.approx(360.0)
    change_um = (result.identified.value("a2") - 0.36) * 1e6
    assert float(a2[4]) == pytest.approx(change_um, abs=1e-3) and a2[5] == "um"
    theta2 = lines["theta2"].split()
    assert theta2[1] == "deg" and theta2[5] == "mrad"
    assert float(theta2[4]) == pytest.approx((result.identified.value("theta2") + math.pi / 2) * 1e3, abs=1e-3)
    assert lines["d1"].endswith("(fixed)")
    assert len(lines) == 1 + 24 + 1 + 3  # header + 24 DH parameters + beta2 + tool
    assert lines["beta2"].endswith("(fixed)")


def _urdf_tool_frames(text: str, q: np.ndarray) -> np.ndarray:
    """Chain the URDF's joints from base_link to ball by hand: origin (xyz, rpy), then Rot_z(q)."""
    root = ET.fromstring(text)
    joints = {j.find("parent").get("link"): j for j in root.findall("joint")}
    out = np.zeros((q.shape[0], 4, 4))
    for k, qk in enumerate(q):
        t = np.eye(4)
        link, i = "base_link", 0
        while link in joints:
            j = joints[link]
            o = j.find("origin")
            xyz = np.array([float(v) for v in o.get("xyz").split()])
            roll, pitch, yaw = (float(v) for v in o.get("rpy").split())
            step = np.eye(4)
            step[:3, :3] = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
            step[:3, 3] = xyz
            t = t @ step
            if j.get("type") == "revolute":
                assert j.find("axis").get("xyz") == "0 0 1"
                rz = np.eye(4)
                rz[:3, :3] = Rotation.from_euler("z", qk[i]).as_matrix()
                t = t @ rz
                i += 1
            link = j.find("child").get("link")
        assert link == "ball" and i == q.shape[1]
        out[k] = t
    return out


@pytest.mark.parametrize("kind", ["irb140-calibrated", "panda", "irb140-beta"])
def test_urdf_matches_forward(kind, calibrated):
    """URDF joint origins chained with the joint rotations reproduce graphcal's forward kinematics."""
    if kind == "irb140-calibrated":
        model = exported_model(CalibrationResult.read(calibrated[1]))
    elif kind == "panda":
        nominal = load_robot("panda")
        model = nominal.with_errors(random_errors(nominal, np.random.default_rng(2), exclude=()))
        model = model.with_parameters(tool_x=0.01, tool_y=-0.02)
    else:
        nominal = load_robot("irb140")
        model = replace(nominal, has_beta=(False, False, True, False, False, False),
                        beta=(0.0, 0.0, 1.5e-3, 0.0, 0.0, 0.0)).with_errors(THESIS_TABLE_5_2)
    text = urdf(model)
    q = random_joints(model, 25, seed=11)
    frames = _urdf_tool_frames(text, q)
    expected = forward(model, q)
    assert np.max(np.abs(frames[:, :3, 3] - expected[:, :3, 3])) < 1e-9
    assert np.max(np.abs(frames[:, :3, :3] - expected[:, :3, :3])) < 1e-9
    origins, ball = joint_origins(model)
    assert len(origins) == model.n_joints
    root = ET.fromstring(text)
    lim = root.find("joint[@name='joint2']/limit")
    assert float(lim.get("lower")) == model.lower[1] and float(lim.get("upper")) == model.upper[1]


def test_rpy_gimbal_lock():
    """URDF rpy of rotations with pitch at and near +/- 90 deg still compose back exactly."""
    for pitch in (math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-10, -math.pi / 2 + 1e-7, math.pi / 2 - 1e-13):
        for yaw, roll in ((0.3, 0.0), (0.3, -1.1), (-2.0, 2.5)):
            rot = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
            r, p, y = matrix_rpy(rot)
            back = Rotation.from_euler("ZYX", [y, p, r]).as_matrix()
            assert np.allclose(back, rot, atol=1e-12)


# ================================================================ bad files
GOOD_HEADER = "q1,q2,q3,q4,q5,q6,px,py,pz"
GOOD_ROWS = [
    "0.0,0.1,0.2,0.3,0.4,0.5,0.5,0.0,0.3",
    "0.1,0.1,0.2,0.3,0.4,0.5,0.5,0.1,0.3",
    "0.2,0.1,0.2,0.3,0.4,0.5,0.4,0.1,0.3",
    "0.3,0.1,0.2,0.3,0.4,0.5,0.4,0.0,0.35",
]


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "empty file"),
        ("q2,q3,px,py,pz\n" + "1,2,3,4,5\n" * 4, "column 'q1': missing from the header"),
        ("q1,q2,q4,q5,q6,q3x,px,py,pz\n", "column 'q3': missing from the header"),
        ("q1,q2,q3,q4,q5,q6,px,py\n", "column 'pz': missing from the header"),
        (GOOD_HEADER + ",gx,gy\n" + "\n".join(r + ",0,0" for r in GOOD_ROWS) + "\n", "column 'gz'"),
        (GOOD_HEADER + ",px\n", "duplicate column 'px'"),
        (GOOD_HEADER + "\n", "header but no data rows"),
        (GOOD_HEADER + "\n" + GOOD_ROWS[0] + "\n" + GOOD_ROWS[1].replace("0.1,0.1", "0.1,abc", 1) + "\n",
         "row 2 (line 3), column 'q2': 'abc' is not a finite number"),
        (GOOD_HEADER + "\n" + GOOD_ROWS[0].replace("0.3", "inf", 1) + "\n", "row 1 (line 2), column 'q4'"),
        (GOOD_HEADER + "\n" + GOOD_ROWS[0] + ",7\n", "row 1 (line 2): has 10 fields, the header has 9"),
        (GOOD_HEADER + ",target\n" + "\n".join(r + ",1" for r in GOOD_ROWS[:3]) + "\n" + GOOD_ROWS[3] + ",1.5\n",
         "row 4 (line 5), column 'target': '1.5' is not an integer"),
        (GOOD_HEADER + "\n" + "\n".join(GOOD_ROWS[:3]) + "\n", "3 poses; at least 4"),
        (GOOD_HEADER + ",tau1,tau2\n", "2 torque columns"),
        (GOOD_HEADER + "\n" + "\n".join(f"0,0,0,0,0,0,{k * 0.1},0,0" for k in range(5)) + "\n", "lie on one line"),
    ],
)
def test_bad_verification_csv(tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DatasetError) as info:
        load_verification(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    assert fragment in message


@pytest.mark.parametrize(
    "header, row_edit, fragment",
    [
        (GOOD_HEADER, lambda r: r.replace("0.4,0.5", "95.0,0.5", 1) if r.startswith("0.2") else r,
         "row 3 (line 4), column 'q5': 95 rad is outside joint 5's limits"),
        # a blank line before the row: the row number counts data rows, the line is the file's own
        (GOOD_HEADER, lambda r: "\n" + r.replace("0.4,0.5", "95.0,0.5", 1) if r.startswith("0.2") else r,
         "row 3 (line 5), column 'q5': 95 rad is outside joint 5's limits"),
        ("q1,q2,q3,q4,q5,px,py,pz", lambda r: ",".join(r.split(",")[:5] + r.split(",")[6:]),
         "has joint columns q1..q5, robot 'irb140' has 6 joints"),
    ],
)
def test_verification_csv_against_model(tmp_path, header, row_edit, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(header + "\n" + "\n".join(row_edit(r) for r in GOOD_ROWS) + "\n")
    with pytest.raises(DatasetError) as info:
        verify(load_models("irb140"), load_verification(path))
    assert "\n" not in str(info.value) and fragment in str(info.value)


def test_cli_errors_are_one_line(tmp_path, calibrated):
    with pytest.raises(GraphcalError, match="verification file not found"):
        _cli(["verify", "irb140", str(tmp_path / "missing.csv")])
    with pytest.raises(GraphcalError, match="truth.json: not found"):
        _cli(["simulate-verification", str(tmp_path / "v.csv"), "--truth", str(tmp_path)])
    with pytest.raises(GraphcalError, match="result JSON not found"):
        _cli(["export", str(tmp_path / "none.json"), "--toml", str(tmp_path / "x.toml")])
    with pytest.raises(GraphcalError, match="--toml directory"):
        _cli(["export", str(calibrated[1]), "--toml", str(tmp_path / "no" / "x.toml")])
    with pytest.raises(GraphcalError, match="^repeats must be at least 1"):
        _cli(["simulate-verification", str(tmp_path / "v.csv"), "--truth", str(calibrated[0]), "--repeats", "0"])
