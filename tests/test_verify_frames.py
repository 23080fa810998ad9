"""verify with a measured TCP rotation, the TCP frame from three markers, and the dataset's dynamics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.estimation.solve import solve
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import forward
from graphcal.simulation.shadow import SimulationSpec, simulate
from graphcal.simulation.verification import VerificationSpec, load_truth, simulate_verification
from graphcal.verification.data import load_dynamics, load_models, load_verification
from graphcal.verification.verify import corrected_joints, verify
from tests.helpers import one_line_error

MODEL = load_robot("irb140")
BASE = np.array([0.8, -0.3, 0.1, 0.02, -0.01, 0.5])  # tracker <- robot base: m, rotation vector rad
TCP = np.array([0.01, -0.02, 0.03])  # the measured TCP rotation (marker frame in the tool frame), rad
MISPLACED = np.array([4e-3, -3e-3, 2e-3])  # the markers' true placement differs by this, rad


def _measurement(tmp_path, markers=False, n=30, seed=1):
    """A verification CSV of the nominal IRB 140 seen from BASE, its marker frame off the measured TCP by
    MISPLACED: q, p, and the orientation as gx, gy, gz or as three markers."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-0.6, 0.6, (n, 6))
    frames = forward(MODEL, q)
    rb, tb = Rotation.from_rotvec(BASE[3:]).as_matrix(), BASE[:3]
    rt_true = Rotation.from_rotvec(TCP).as_matrix() @ Rotation.from_rotvec(MISPLACED).as_matrix()
    noise = Rotation.from_rotvec(rng.normal(0.0, 1e-4, (n, 3))).as_matrix()
    rotation = noise @ rb @ frames[:, :3, :3] @ rt_true
    position = frames[:, :3, 3] @ rb.T + tb + rng.normal(0.0, 2e-5, (n, 3))
    if markers:
        header = "q1,q2,q3,q4,q5,q6,px,py,pz,xpx,xpy,xpz,ypx,ypy,ypz"
        extra = np.hstack([position + 0.1 * rotation[:, :, 0], position + 0.07 * rotation[:, :, 1]])
    else:
        header = "q1,q2,q3,q4,q5,q6,px,py,pz,gx,gy,gz"
        extra = Rotation.from_matrix(rotation).as_rotvec()
    rows = np.hstack([q, position, extra])
    path = tmp_path / ("markers.csv" if markers else "v.csv")
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n")
    return path, q, rotation


def test_a_measured_tcp_rotation_reproduces_an_independent_computation(tmp_path):
    path, q, rotation = _measurement(tmp_path)
    models, data = load_models("irb140"), load_verification(path)
    frames = forward(MODEL, q)
    rt = Rotation.from_rotvec(TCP).as_matrix()
    for base in (BASE, None):  # the base measured, and fitted to each model
        got = verify(models, data, base_frame=base, tool_rotation=TCP).result("model")
        rb = got.fit.rotation
        if base is not None:
            np.testing.assert_allclose(rb, Rotation.from_rotvec(BASE[3:]).as_matrix(), atol=1e-15)
        expected = Rotation.from_matrix(rotation @ (rb @ frames[:, :3, :3] @ rt).transpose(0, 2, 1)).as_rotvec() @ rb
        assert got.fit.tool_rotation_measured and np.allclose(got.fit.tool_rotation, rt, atol=1e-15)
        assert np.abs(got.orientation_error - expected).max() < 1e-6
    # the misplaced markers show in the errors (about |MISPLACED| = 5.4 mrad); a fitted R_t absorbs them
    measured = verify(models, data, base_frame=BASE, tool_rotation=TCP).result("model").as_dict()["dg_mean"]
    fitted = verify(models, data, base_frame=BASE).result("model").as_dict()["dg_mean"]
    assert 4.5e-3 < measured < 6.5e-3 and fitted < 3e-4


def test_three_markers_give_the_orientation(tmp_path, capsys):
    by_rotvec, _, rotation = _measurement(tmp_path)
    by_markers, _, _ = _measurement(tmp_path, markers=True)
    a, b = load_verification(by_rotvec), load_verification(by_markers)
    np.testing.assert_allclose(b.rotation, rotation, atol=1e-12)
    np.testing.assert_allclose(b.rotation, a.rotation, atol=1e-12)
    lines = by_markers.read_text().splitlines()
    cells = lines[3].split(",")
    cells[9:12] = cells[6:9]  # the x marker on the origin one
    (tmp_path / "bad.csv").write_text("\n".join([*lines[:3], ",".join(cells), *lines[4:]]) + "\n")
    one_line_error(capsys, ["verify", "irb140", tmp_path / "bad.csv"], "row 3", "xpx", "lie on one line")


def test_verify_takes_the_tool_rotation_on_the_command_line(tmp_path, capsys):
    path, _, _ = _measurement(tmp_path)
    toml = tmp_path / "tcp.toml"
    toml.write_text(f"tool_rotation = [{', '.join(map(repr, TCP.tolist()))}]\n")
    base = ",".join(map(repr, BASE.tolist()))
    for given in (",".join(map(repr, TCP.tolist())), str(toml)):
        assert main(["verify", "irb140", str(path), "--base-frame", base, "--tool-rotation", given]) == 0
        out = capsys.readouterr().out
        assert "tool rotation measured (given)" in out
        mean = float(next(line for line in out.splitlines() if line.startswith("|dg| mean")).split()[-1])
        assert 4.5 < mean < 6.5  # mrad: the markers' misplacement
    one_line_error(capsys, ["verify", "irb140", path, "--tool-rotation", "0.1,0.2"], "--tool-rotation",
                   "3 numbers needed")
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(",".join(line.split(",")[:9]) for line in path.read_text().splitlines()) + "\n")
    one_line_error(capsys, ["verify", "irb140", plain, "--tool-rotation", "0,0,0.1"], "needs measured orientations")


@pytest.fixture(scope="module")
def dynamic_cell(tmp_path_factory):
    """A dataset recorded while moving (gravity, friction: its [dynamics] and [friction] blocks), solved, and
    a verification of the same shadow robot at rest at every pose: its torques hold stiction."""
    root = tmp_path_factory.mktemp("dynamic")
    ds = simulate(SimulationSpec(robot="irb140", n_poses=300, noise=2e-5, errors={}, seed=5, gravity=True,
                                 friction=True)).write(root / "ds")
    solve(load_dataset(ds)).write_json(root / "r.json")
    sim = simulate_verification(load_truth(ds), VerificationSpec(path="random", n_poses=40, seed=2,
                                                                 noise_position=1e-5, orientation=False))
    out, _ = sim.write(root / "v.csv")
    return ds, root / "r.json", out


def test_verify_filters_friction_with_the_datasets_dynamics(dynamic_cell):
    ds, _, csv = dynamic_cell
    data = load_verification(csv)
    assert np.all(data.velocities == 0) and set(np.unique(data.approach[1:])) == {-1.0, 1.0}
    assert np.all(data.approach[0] == 0)  # the first pose: no motion before it on the path
    dynamics = load_dynamics(ds)
    k, g = np.asarray(dynamics.spring_constant), np.asarray(dynamics.gear_ratio)
    static = np.array([p[0] + p[1] for p in dynamics.friction.parameters])
    np.testing.assert_allclose(corrected_joints(MODEL, data, True, dynamics),
                               data.q - (data.torques - static * data.approach) * k / g, atol=1e-15)
    models = load_models("irb140")  # the shadow robot has no errors: it is the nominal one
    filtered = verify(models, data, dynamics=dynamics).result("model").as_dict()["dp_mean"]
    unfiltered = verify(models, data).result("model").as_dict()["dp_mean"]
    assert filtered < 2.5e-5 < 4 * filtered < unfiltered  # m: the marker noise, against stiction's sag
    # the block's spring constants, not the robot file's
    stiffer = dataclasses.replace(dynamics, spring_constant=tuple(1.1 * k))
    np.testing.assert_allclose(corrected_joints(MODEL, data, True, stiffer),
                               data.q - (data.torques - static * data.approach) * 1.1 * k / g, atol=1e-15)
    assert dynamics.spring_constant == load_dataset(ds).dynamics.spring_constant
    # a calibrated model with estimated spring constants keeps them (as the solve applied them)
    estimated = dataclasses.replace(MODEL, spring_constant=(MODEL.spring_constant[0], 1.2 * k[1],
                                                            *MODEL.spring_constant[2:]))
    pair = dataclasses.replace(models, calibrated=estimated, nominal=MODEL)
    used = verify(pair, data, dynamics=dynamics)
    k_used = np.array([k[0], 1.2 * k[1], *k[2:]])
    q = data.q - (data.torques - static * data.approach) * k_used / g
    frames = forward(estimated, q)
    np.testing.assert_allclose(used.result("calibrated").predicted,
                               frames[:, :3, 3] @ used.result("calibrated").fit.rotation.T
                               + used.result("calibrated").fit.translation, atol=1e-12)


def test_verify_of_a_result_uses_its_datasets_dynamics_by_default(dynamic_cell, capsys):
    ds, result, csv = dynamic_cell
    assert main(["verify", str(result), str(csv)]) == 0
    out = capsys.readouterr().out
    assert f"by the [dynamics] of {ds}, friction filtered" in out
    assert main(["verify", str(result), str(csv), "--dynamics", "model"]) == 0
    assert "friction filtered" not in capsys.readouterr().out
    lines = csv.read_text().splitlines()
    head = lines[0].split(",")
    keep = [i for i, h in enumerate(head) if not h.startswith("dq")]
    bare = csv.with_name("bare.csv")
    bare.write_text("\n".join(",".join(line.split(",")[i] for i in keep) for line in lines) + "\n")
    one_line_error(capsys, ["verify", result, bare], "bare.csv", "[friction] block", "dq1..dq6")
