"""crossval ends with a verdict line, exits 1 when the calibrated model is worse than nominal on held-out
placements, carries each training fit's own generalisation verdict, and compares geometry against geometry
plus compliance."""

from __future__ import annotations

import json
import re

from graphcal import SimulationSpec, load_dataset, simulate
from graphcal.cli import main
from graphcal.studies.crossval import ComplianceComparison, crossval

#: three boards of two sockets 50 mm apart, in different parts of the IRB 140's workspace
BOARDS = ((0.45, 0.1, 0.15), (0.45, 0.15, 0.15), (0.3, -0.3, 0.3), (0.3, -0.25, 0.3), (0.55, 0.0, 0.45),
          (0.55, 0.05, 0.45))


def _boards(path):
    """The simulated sockets grouped two by two into boards (``[[fixture]] group``), as import-sockets does."""
    toml = path / "experiment.toml"
    toml.write_text(re.sub(r"^id = (\d+)$", lambda m: f'id = {m[1]}\ngroup = "board{int(m[1]) // 2}"',
                           toml.read_text(), flags=re.M))
    return path


def test_crossval_worse_than_nominal_says_poor_and_exits_1(tmp_path, capsys):
    """The nominal model is 20 um off and 30 noisy poses per board cannot pin the parameters: every fold is
    worse than nominal on its held-out boards, and each training fit's own check said so beforehand."""
    sim = simulate(SimulationSpec(n_poses=90, seed=3, errors={"a2": 2e-5}, noise=3e-4, fixture_kind="socket",
                                  fixtures=BOARDS, distance_sigma=1e-6))
    path = _boards(sim.write(tmp_path / "ds"))
    cv = crossval(load_dataset(path))
    worse = cv.folds["consistency"] > cv.folds["nominal_consistency"]
    assert worse.all() and cv.folds["consistency"].mean() > cv.folds["nominal_consistency"].mean()
    assert (cv.folds["verdict"] == "poor").all()
    assert cv.verdict()[0] == "poor"
    out = tmp_path / "cv.json"
    assert main(["crossval", str(path), "--json", str(out)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert (lines[-1].startswith("verdict: poor: trained on 1: calibrated ")
            and "6 of 6 folds worse than nominal" in lines[-1])
    assert "(6 of the 6 worse folds flagged by their check)" in lines[-1]
    assert json.loads(out.read_text())["checks"]["generalisation"]["verdict"] == "poor"


def test_crossval_compares_geometry_with_geometry_plus_compliance(tmp_path, capsys):
    """The dataset declares joints 2 and 3 rigid (spring constant 0) while gravity bends them: estimating their
    spring constants lowers the held-out consistency on every board, and crossval says compliance generalises."""
    sim = simulate(SimulationSpec(n_poses=240, seed=2, gravity=True, torque_noise=0.002, fixture_kind="socket",
                                  fixtures=BOARDS, noise=2e-5, distance_sigma=1e-6,
                                  spring_constant_sigma=(0.006, 0.008, 0.01, 0.009, 0.04, 0.3)))
    path = _boards(sim.write(tmp_path / "ds"))
    toml = path / "experiment.toml"
    assert "    0.077,\n    0.095," in toml.read_text()
    toml.write_text(toml.read_text().replace("    0.077,\n    0.095,", "    0.0,\n    0.0,"))
    out = tmp_path / "cmp.json"
    assert main(["crossval", str(path), "--compliance", "spring2,spring3", "--compare-compliance",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "geometry + compliance (spring2, spring3) generalises better" in text
    assert "compliance lower on 3 of 3 held-out placements" in text
    assert text.splitlines()[-1].startswith("verdict: ")
    data = json.loads(out.read_text())
    assert data["better"] == "compliance" and data["springs"] == ["spring2", "spring3"]
    back = ComplianceComparison.from_json(data)  # the file reads back to the same comparison
    assert back.winner() == (data["better"], data["why"]) and back.report().strip() in text
    held = {}
    for model in ("geometry", "compliance"):
        for row in data[model]["table"]:
            held.setdefault((model, row["test"]), []).append(row["consistency"])
    for board in ("board0", "board1", "board2"):
        geometry, compliance = (sum(held[m, board]) / len(held[m, board]) for m in ("geometry", "compliance"))
        assert compliance < 0.95 * geometry, (board, geometry, compliance)


def test_compare_compliance_needs_the_spring_constants_named(capsys):
    from .helpers import one_line_error

    one_line_error(capsys, ["crossval", "irb140_table52", "--compare-compliance"], "--compliance", "spring constants")
    one_line_error(capsys, ["crossval", "irb140_table52", "--compare-compliance", "--compliance", "spring2",
                            "--select", "block-cv"], "--compare-compliance and --select")


def test_crossval_applies_a_gravity_compliance_to_the_held_out_joints(tmp_path):
    """Poses without torque columns: the solve loads the compliance with the robot's gravity torques, and the
    held-out joints are judged with the same load and the estimated compliance (not as measured)."""
    from dataclasses import replace

    import numpy as np

    from graphcal.estimation.options import SolveOptions
    from graphcal.estimation.solve import solve
    from graphcal.robot.gravity import gravity_torques
    from graphcal.studies.crossval import calibrated_joints

    sim = simulate(SimulationSpec(n_poses=240, seed=2, gravity=True, torque_noise=0.0, fixture_kind="socket",
                                  fixtures=BOARDS, noise=2e-5, distance_sigma=1e-6))
    ds = load_dataset(_boards(sim.write(tmp_path / "ds")))
    bare = replace(ds, torques=None, dynamics=None, q=ds.q_measured)  # the readings alone
    result = solve(bare, SolveOptions(compliance=("spring2", "spring3")))
    assert result.layout.compliance == ("spring2", "spring3")
    q = calibrated_joints(result, bare)
    robot = bare.robot  # the IRB 140's file: motor-side spring constants; the motor torque tau / G loads them
    k = np.asarray(robot.spring_constant, dtype=float).copy()
    for name in ("spring2", "spring3"):
        k[int(name[6:]) - 1] = result.estimates[result.names.index(name)]
    tau = gravity_torques(robot, bare.q_measured)
    gear = np.asarray(robot.gear_ratio)
    np.testing.assert_allclose(q, bare.q_measured - (tau / gear) * k / gear, rtol=0, atol=1e-15)  # eq. 5.1
    assert np.max(np.abs(q - bare.q)) > 1e-5  # the deflection is applied, tenths of a mrad
