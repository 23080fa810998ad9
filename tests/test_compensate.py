"""graphcal compensate (issue 20, part 4): a program rewritten for the real robot, the controller's model kept."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import solve
from graphcal.program.compensate import Compensation, compensate
from graphcal.program.options import ProgramOptions, SpiralOptions
from graphcal.program.passes import make_program
from graphcal.program.program import load_program
from graphcal.program.rapid import parse_rapid
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import forward, parameter_jacobian, tool_positions
from graphcal.simulation.shadow import THESIS_TABLE_5_2, SimulationSpec, simulate
from graphcal.simulation.verification import load_truth


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """A shadow IRB 140 with the thesis's Table 5.2 errors, calibrated on 500 poses at 30 urad."""
    root = tmp_path_factory.mktemp("compensate")
    ds = simulate(SimulationSpec(robot="irb140", n_poses=500, noise=3e-5, errors=THESIS_TABLE_5_2, seed=3)).write(
        root / "ds")
    result = solve(load_dataset(ds))
    result.write_json(root / "r.json")
    program = make_program("irb140", (0.35, -0.3, 0.2), 0.25, ProgramOptions(spiral=SpiralOptions(spacing=0.04)))
    return root, load_truth(ds).true, result, program.write_csv(root / "p.csv")


def _predicted_std(result, q):
    """Per target, the calibrated tool position's std (m) from the result's covariance."""
    free = [n for n in result.names if n in result.nominal.parameter_names]
    idx = [result.names.index(n) for n in free]
    jac = parameter_jacobian(result.identified, q, free)
    return np.sqrt(np.einsum("nip,pq,niq->n", jac, result.covariance[np.ix_(idx, idx)], jac))


def test_the_compensated_program_puts_the_real_tool_where_the_nominal_program_meant(calibrated, tmp_path, capsys):
    root, true, result, csv = calibrated
    out = tmp_path / "compensated.csv"
    assert main(["compensate", str(csv), str(root / "r.json"), str(out)]) == 0
    assert "0 left as they were" in capsys.readouterr().out
    nominal = load_robot("irb140")
    before, after = load_program(csv), load_program(out)
    assert after.kinds == before.kinds and np.array_equal(after.target, before.target)
    intended = tool_positions(nominal, before.joints)
    error_nominal = np.linalg.norm(tool_positions(true, before.joints) - intended, axis=1)
    error_compensated = np.linalg.norm(tool_positions(true, after.joints) - intended, axis=1)
    predicted = _predicted_std(result, after.joints)
    # the real tool lands where the calibration says it will, to its predicted accuracy; uncompensated it
    # misses by the Table 5.2 errors
    assert np.sqrt(np.mean(error_compensated**2)) < 3.0 * np.sqrt(np.mean(predicted**2)), (
        error_compensated.max(), predicted.max())
    assert np.mean(error_nominal) > 20 * np.mean(error_compensated) and np.mean(error_nominal) > 0.5e-3
    # the calibrated model itself reproduces the nominal poses at the compensated joints
    assert np.abs(forward(result.identified, after.joints) - forward(nominal, before.joints)).max() < 1e-8


def test_rapid_jointtargets_and_robtargets_are_rewritten_in_place(calibrated, tmp_path):
    root, true, result, csv = calibrated
    nominal = load_robot("irb140")
    program = load_program(csv)
    text = program.rapid()
    q = np.radians([[10.0, 20.0, 10.0, 30.0, 40.0, 50.0], [-20.0, 10.0, 20.0, -40.0, 60.0, 100.0]])
    declared = []
    for i, pose in enumerate(forward(nominal, q)):
        x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
        cf = np.floor(q[i, [0, 3, 5]] / (np.pi / 2)).astype(int)
        declared.append(f"    PERS robtarget rt{i}:=[[{pose[0, 3] * 1e3:.4f},{pose[1, 3] * 1e3:.4f},"
                        f"{pose[2, 3] * 1e3:.4f}],[{w:.9f},{x:.9f},{y:.9f},{z:.9f}],[{cf[0]},{cf[1]},{cf[2]},0],"
                        "[9E9,9E9,9E9,9E9,9E9,9E9]];  ! taught\n")
    module = tmp_path / "p.mod"
    module.write_text(text.replace("    PROC main()", "".join(declared) + "    PROC main()"))
    done = compensate(module, CalibrationResult.read(root / "r.json"))
    assert done.n_compensated == program.n_targets + 2 and done.kinds.count("robtarget") == 2
    out = done.text
    assert out.count("! taught") == 2 and "! compensated by graphcal" in out.splitlines()[1]
    parsed = parse_rapid(out)
    np.testing.assert_allclose(parsed.joints, done.compensated[:-2], atol=1e-7)  # deg to 1e-6 in the text
    # a robtarget: the controller's nominal IK of the rewritten pose lands the real tool on the taught one
    for i, line in enumerate(ln for ln in out.splitlines() if "robtarget rt" in ln):
        nums = [float(v) for v in line.split(":=")[1].replace("[", "").replace("]", "").split(";")[0].split(",")[:7]]
        pose = np.eye(4)
        pose[:3, 3] = np.array(nums[:3]) * 1e-3
        pose[:3, :3] = Rotation.from_quat([nums[4], nums[5], nums[6], nums[3]]).as_matrix()
        from graphcal.robot.ik import pose_ik

        q_ctrl, ok = pose_ik(nominal, pose[None, :3, 3], pose[None, :3, :3], q[i][None], tol=1e-10)
        assert ok[0]
        real = tool_positions(true, q_ctrl)[0]
        taught = tool_positions(nominal, q[i][None])[0]
        assert np.linalg.norm(real - taught) < 0.15e-3 < np.linalg.norm(tool_positions(true, q[i][None])[0] - taught)


def test_targets_that_cannot_be_compensated_are_kept_and_listed(calibrated, tmp_path, capsys):
    root, _, _, csv = calibrated
    nominal = load_robot("irb140")
    program = load_program(csv)
    joints = program.joints.copy()
    joints[3, 1] = nominal.upper[1]  # joint 2 at its limits: the compensation pushes one of them out
    joints[4, 1] = nominal.lower[1]
    edge = tmp_path / "edge.csv"
    from dataclasses import replace

    replace(program, joints=joints).write_csv(edge)
    out = tmp_path / "edge_compensated.csv"
    assert main(["compensate", str(edge), str(root / "r.json"), str(out), "--json", str(tmp_path / "c.json")]) == 0
    printed = capsys.readouterr().out
    assert "the compensated joints leave the joint limits" in printed
    summary = json.loads((tmp_path / "c.json").read_text())
    assert summary["compensated"] == program.n_targets - len(summary["left"]) and summary["left"]
    kept = load_program(out)
    for item in summary["left"]:
        row = int(item["target"].split("row ")[1].rstrip(")")) - 1
        assert np.array_equal(kept.joints[row], joints[row])  # left as it was
    assert "# compensated = " in out.read_text().splitlines()[1]
    # the JSON reads back: the same report and table, the same JSON
    back = Compensation.from_json(summary)
    assert back.report() == printed.split("wrote ")[0] and back.n_compensated == summary["compensated"]
    done = compensate(edge, CalibrationResult.read(root / "r.json"))
    assert back.table().equals(done.table()) and back.json_text() == done.json_text()
    assert main(["compensate", str(tmp_path / "missing.csv"), str(root / "r.json"), str(tmp_path / "x.csv")]) == 2


def test_a_declaration_it_cannot_read_is_refused_not_skipped(calibrated, tmp_path, capsys):
    root, _, _, _ = calibrated
    module = tmp_path / "split.mod"
    module.write_text("MODULE M\n    CONST jointtarget j0:=[[0,10,20,0,30,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\n"
                      "    CONST robtarget r0:=[[500,0,400],\n        [1,0,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\n"
                      "ENDMODULE\n")
    out = tmp_path / "out.mod"
    assert main(["compensate", str(module), str(root / "r.json"), str(out)]) == 2
    err = capsys.readouterr().err
    assert "split.mod: line 3: a robtarget declaration" in err and err.count("\n") == 1 and not out.exists()


def test_targets_near_a_singularity_are_named_and_warned_about(calibrated, tmp_path, capsys):
    """A target with the wrist nearly straight (q5 0.05 deg) follows the calibration's millimetres by turning
    joints 4 and 6 a long way: the report names it, the JSON lists it and the command warns; a target away
    from the singularity moves its joints by millidegrees and is not named."""
    root, _, _, csv = calibrated
    program = load_program(csv)
    straight = program.joints.copy()
    straight[1, 4] = np.radians(0.05)  # a transport target, turned to a nearly straight wrist
    path = tmp_path / "straight.csv"
    from dataclasses import replace

    replace(program, joints=straight).write_csv(path)
    out = tmp_path / "compensated.csv"
    assert main(["compensate", str(path), str(root / "r.json"), str(out), "--json", str(tmp_path / "c.json")]) == 0
    printed = capsys.readouterr()
    assert "NEAR A SINGULARITY = 1 target(s)" in printed.out and "target 1 (row 2)" in printed.out
    assert "near a singularity" in printed.err and "graphcal: warning:" in printed.err
    listed = json.loads((tmp_path / "c.json").read_text())["large_joint_changes"]
    assert [item["target"] for item in listed] == ["target 1 (row 2)"] and listed[0]["change"] > np.radians(1)
    assert "orientation" in printed.out and "does not see" in printed.out
