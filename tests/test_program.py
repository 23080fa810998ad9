"""Programs (thesis 4.2, Figs 4.4-4.6) and the simulation study of Table 4.2 (thesis 4.3).

Acceptance (issue 7): every exported joint target puts the nominal tool ball
on the sphere to 1 um and lies inside the joint limits of thesis Tables B.1
and B.2; the RAPID text parses back to the same joints; unreachable targets
are reported, not dropped; a program run by a shadow robot and solved
returns the shadow robot's errors within their reported uncertainty; the
qualitative claims of Table 4.2 hold.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shlex
import time
from pathlib import Path

import numpy as np
import pytest

from graphcal import cli
from graphcal.data.dataset import load_dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.solve import solve
from graphcal.figures import figure_png
from graphcal.program import chains
from graphcal.program.options import ProgramError, ProgramOptions, SpiralOptions
from graphcal.program.passes import make_program
from graphcal.program.program import Program, load_program
from graphcal.program.rapid import parse_rapid
from graphcal.program.spirals import plan_targets, spacing_for_poses
from graphcal.program.tracking import Unreachable, excursion
from graphcal.report.robot_plots import program_figure, robot_figure, stick_points
from graphcal.robot.files import load_robot
from graphcal.robot.geometry import default_setup
from graphcal.robot.kinematics import tool_positions
from graphcal.simulation.program_run import simulate_program
from graphcal.simulation.shadow import THESIS_TABLE_4_1, random_errors
from graphcal.studies.table42 import SCALE_CHAIN, TABLE_4_2_ROWS, THESIS_TOOL, Table42Options, table_4_2

#: Thesis Tables B.1 (IRB6640) and B.2 (IRB140): joint limits in degrees (identical tables).
THESIS_LIMITS_DEG = {
    "irb6640": [(-170, 170), (-65, 85), (-180, 70), (-300, 300), (-120, 120), (-360, 360)],
    "irb140": [(-170, 170), (-65, 85), (-180, 70), (-300, 300), (-120, 120), (-360, 360)],
}
#: RAPID prints 6 decimals of a degree: half of 1e-6 deg, in rad, plus rounding slack.
RAPID_TOLERANCE = 2e-8


@pytest.fixture(scope="module")
def programs():
    """The default program for each robot at its default fixture (the IRB6640 with three spirals)."""
    out = {}
    for robot, directions in (("irb140", None), ("irb6640", ((0.0, 0.0, 1.0), (0.819, 0.0, 0.574),
                                                             (0.0, -0.819, 0.574)))):
        centre, rod = default_setup(load_robot(robot))
        options = ProgramOptions() if directions is None else ProgramOptions(directions=directions)
        out[robot] = make_program(robot, centre, rod, options)
    return out


def _inside_thesis_limits(robot: str, q: np.ndarray) -> bool:
    lim = np.radians(np.array(THESIS_LIMITS_DEG[robot], dtype=float))
    return bool(np.all((q >= lim[:, 0]) & (q <= lim[:, 1])))


@pytest.mark.parametrize("robot", ["irb140", "irb6640"])
def test_exported_targets_on_sphere_and_inside_limits(programs, robot, tmp_path):
    program = programs[robot]
    model = load_robot(robot)
    assert program.n_targets > 100 and program.kinds.count("spiral") > 80
    # The model's limits are the thesis's tables.
    np.testing.assert_allclose(model.limits, np.radians(THESIS_LIMITS_DEG[robot]), atol=1e-12)
    rapid = parse_rapid(program.rapid())
    program.write_csv(tmp_path / "p.csv")
    from_csv = load_program(tmp_path / "p.csv")
    for q in (program.joints, rapid.joints, from_csv.joints):
        radial = np.linalg.norm(tool_positions(model, q) - np.asarray(program.fixture), axis=1) - program.rod_length
        assert np.max(np.abs(radial)) < 1e-6  # 1 um, exported and read back
        assert _inside_thesis_limits(robot, q)
    # Tight in memory, and the tool stays inside the cardan limit.
    assert np.max(np.abs(program.sphere_error())) < 1e-9
    assert np.max(program.tool_tilt()) <= ProgramOptions().tilt_limit + 1e-9
    # Smooth: one arm configuration per pass, small joint steps, short excursions between targets (between
    # passes the ball-bar is left in its dock and the arm changes configuration freely).
    within = ~program.pass_starts[1:]
    assert np.max(np.abs(np.diff(program.joints, axis=0))[within]) <= ProgramOptions().max_joint_step
    off = excursion(model, program.joints, np.asarray(program.fixture), program.rod_length)
    assert off[within].max() <= ProgramOptions().max_excursion


def test_rapid_text_parses_back_to_the_same_joints(programs):
    program = programs["irb140"]
    text = program.rapid(module="BallbarIRB140")
    assert text.startswith("MODULE BallbarIRB140\n") and text.rstrip().endswith("ENDMODULE")
    assert text.count("CONST jointtarget") == program.n_targets
    assert text.count("MoveAbsJ") == program.n_targets
    assert "PROC main()" in text and "ENDPROC" in text
    first = next(line for line in text.splitlines() if "CONST jointtarget" in line)
    assert re.fullmatch(r"\s*CONST jointtarget jt0001:=\[\[(-?\d+\.\d{6},){5}-?\d+\.\d{6}\],\[(9E9,){5}9E9\]\];", first)
    parsed = parse_rapid(text)
    assert parsed.module == "BallbarIRB140"
    assert parsed.joints.shape == program.joints.shape
    err = np.max(np.abs(parsed.joints - program.joints))
    assert err < RAPID_TOLERANCE
    assert np.all(parsed.external == 9e9)
    assert list(parsed.names) == [f"jt{k + 1:04d}" for k in range(program.n_targets)]
    # Recorded targets stop (fine); transport moves fly by.
    moves = [line.strip() for line in text.splitlines() if line.strip().startswith("MoveAbsJ")]
    assert all(("fine" in m) == (k != "transport") for m, k in zip(moves, program.kinds, strict=True))


def test_csv_round_trip_is_exact(programs, tmp_path):
    program = programs["irb140"]
    path = program.write_csv(tmp_path / "prog.csv")
    back = load_program(path)
    np.testing.assert_array_equal(back.joints, program.joints)
    assert back.kinds == program.kinds and back.robot == "irb140"
    np.testing.assert_array_equal(back.spiral, program.spiral)
    np.testing.assert_array_equal(back.target, program.target)
    assert back.fixture == program.fixture and back.rod_length == program.rod_length
    header = path.read_text().splitlines()
    assert any(line.startswith("q1,q2,q3,q4,q5,q6,kind") for line in header)


def test_program_speaks_the_result_protocol(programs):
    program = programs["irb140"]
    table = program.table()
    assert len(table) == program.n_targets and table.index.name == "index"
    assert list(table.columns) == (["kind", "spiral", "target", "recorded", "wrist", "pass"]
                                   + [f"q{i}" for i in range(1, 7)]
                                   + ["sphere_error", "tool_tilt"])
    np.testing.assert_array_equal(table[[f"q{i}" for i in range(1, 7)]].to_numpy(), program.joints)
    assert tuple(table["kind"]) == program.kinds and table["recorded"].sum() == program.kinds.count("spiral")
    np.testing.assert_array_equal(table["target"], program.target)
    assert program.report().startswith("program for irb140")
    html = program._repr_html_()
    assert html.startswith("<pre>program for irb140") and "<table" in html


def test_malformed_files_give_one_line_errors(tmp_path):
    with pytest.raises(ProgramError, match="not a RAPID module"):
        parse_rapid("PROC main()\nENDPROC\n")
    bad = "MODULE M\n  CONST jointtarget a:=[[1,2,3],[9E9,9E9,9E9,9E9,9E9,9E9]];\nENDMODULE\n"
    with pytest.raises(ProgramError, match="line 2: jointtarget a: expected 6 numbers"):
        parse_rapid(bad)
    path = tmp_path / "p.csv"
    path.write_text("# robot = irb140\n# fixture = 0.4, 0, 0.1\n# rod_length = 0.25\nq1,q2,q3,q4,q5,q6,kind\n"
                    "0,0,0,0,x,0,spiral\n")
    with pytest.raises(ProgramError, match=r"p.csv: line 5, column 'q5': not a number"):
        load_program(path)
    assert issubclass(ProgramError, GraphcalError)


def test_unreachable_targets_are_reported_not_dropped(tmp_path, capsys):
    # The bottom of the sphere is out of the IRB140's reach; the top is not.
    options = ProgramOptions(directions=((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)))
    program = make_program("irb140", (0.454, 0.0, 0.147), 0.245, options)
    assert program.unreachable, "the bottom spiral must be unreachable"
    exported = set(program.target.tolist())
    missing = {u.target for u in program.unreachable}
    assert exported.isdisjoint(missing)
    assert exported | missing == set(range(program.n_planned))  # every planned target accounted for
    assert all(u.reason for u in program.unreachable)
    assert {u.spiral for u in program.unreachable if u.kind == "spiral"} == {1}
    assert "position not reached" in program.unreachable[0].reason or "tilt" in program.unreachable[0].reason
    # Listed in the report, the CSV (and read back), and the RAPID header.
    assert f"{len(program.unreachable)} unreachable target(s) left out" in program.report()
    path = program.write_csv(tmp_path / "p.csv")
    back = load_program(path)
    assert [(u.target, u.spiral, u.reason) for u in back.unreachable] == [
        (u.target, u.spiral, u.reason) for u in program.unreachable]
    assert f"{len(program.unreachable)} planned target(s) unreachable" in program.rapid()
    # Nothing reachable at all is an error, not an empty program.
    with pytest.raises(ProgramError, match="no target of the program is reachable"):
        make_program("irb140", (3.0, 0.0, 0.0), 0.2, ProgramOptions(directions=((1.0, 0.0, 0.0),)))


def _parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """graphcal's parser and its sub-commands."""
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, sub


def test_program_and_simulate_commands(tmp_path, capsys):
    parser, _ = _parser()
    args = parser.parse_args([
        "program", "--robot", "irb140", "--fixture", "0.454,0,0.147", "--rod-length", "0.245",
        "--spiral", "0,0,1", "--spiral", "0,0,-1", "--record-all", "--rapid", str(tmp_path / "p.mod"),
        "--csv", str(tmp_path / "p.csv"), "--plot", str(tmp_path / "p.png"),
    ])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    program = load_program(tmp_path / "p.csv")
    assert f"{len(program.unreachable)} of {program.n_planned} planned targets unreachable" in out
    assert parse_rapid((tmp_path / "p.mod").read_text()).joints.shape == program.joints.shape
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    strict = parser.parse_args(["program", "--spiral", "0,0,-1", "--spiral", "0,0,1", "--strict"])
    with pytest.raises(ProgramError, match="unreachable"):
        strict.func(strict)

    args = parser.parse_args([
        "simulate", str(tmp_path / "ds"), "--program", str(tmp_path / "p.csv"), "--errors", "thesis-4.1",
        "--noise", "1e-4", "--seed", "3",
    ])
    assert args.func(args) == 0
    assert "recorded spiral poses" in capsys.readouterr().out
    ds = load_dataset(tmp_path / "ds")
    assert ds.n_poses == program.kinds.count("spiral")
    truth = json.loads((tmp_path / "ds" / "truth.json").read_text())
    assert truth["errors"] == THESIS_TABLE_4_1 and truth["sphere_residual_max"] < 1e-9
    assert truth["program"][0]["recorded"] == ds.n_poses


def test_simulated_program_solves_to_the_shadow_errors(programs, tmp_path):
    """Thesis Table 4.1 errors plus random ones on every identifiable parameter, 100 urad noise.

    Two fixtures (one program each) with their distance measured, the rod
    known: the set-up of the Table 4.2 study.
    """
    model = load_robot("irb140")
    second = make_program("irb140", (0.35, -0.25, 0.25), 0.245)
    assert not second.unreachable
    errors = random_errors(model, np.random.default_rng(11), length_sigma=1e-4, angle_sigma=3e-4)
    errors.update(THESIS_TABLE_4_1)
    sim = simulate_program([programs["irb140"], second], errors=errors, noise=1e-4, seed=5, distance_sigma=1e-6)
    assert np.max(np.abs(sim.sphere_residual)) < 1e-9
    assert sim.q_true.shape[0] == programs["irb140"].kinds.count("spiral") + second.kinds.count("spiral")
    assert model.within_limits(sim.q_true).all()
    result = solve(load_dataset(sim.write(tmp_path / "ds")))
    assert result.converged, result.message
    table = result.table()
    free = [n for n in model.dh_names if not table.loc[n, "fixed"]]
    assert len(free) == 17
    std = table.loc[free, "stddev"].to_numpy()
    assert np.all(std < 1e-3)  # the program observes every free parameter (< 1 mm, 1 mrad)
    z = np.array([(table.loc[n, "deviation"] - errors.get(n, 0.0)) / table.loc[n, "stddev"] for n in free])
    assert np.all(np.abs(z) < 3.0), dict(zip(free, np.round(z, 2), strict=True))
    for fid in (0, 1):
        fixture_z = (result.fixture_centre(fid) - np.asarray(sim.fixtures[fid])) / result.fixture_stddev(fid)
        assert np.all(np.abs(fixture_z) < 3.0)


def test_table_4_2_qualitative_claims():
    table = table_4_2(Table42Options())
    assert set(table.statuses) == {"converged"}
    # the thesis's tool (its ball 266 mm along z6 from joint 5): every target of both programs reachable
    assert table.options.tool == THESIS_TOOL and table.unreachable == (0, 0)
    runs = table.runs[~table.runs["fixed"]]
    # 1. N1: the identified errors are close to the truth (within a few reported std, every run).
    n1 = runs[runs["noise"] == "N1"]
    z1 = (n1["estimate"] - n1["truth"]) / n1["stddev"]
    assert np.all(np.abs(z1) < 4.0)
    # ... and the Table 4.1 errors are found: a1, a2, d4, d6 clearly non-zero in the mean.
    s = table.summary
    for name in ("a2", "d4", "d6"):
        assert abs(s.loc[name, "N1 known mean"] - s.loc[name, "truth"]) < 0.5 * s.loc[name, "truth"]
    # 2. N2 is clearly worse.
    for rod in ("known", "unknown"):
        assert table.rms_error("N2", rod) > 3.0 * table.rms_error("N1", rod)
    # 3. An unknown rod hurts the scale chain, not the rest: in the reported std, and in how far
    #    the estimates move when the rod is freed (the same readings solved both ways).
    others = tuple(n for n in TABLE_4_2_ROWS if n not in SCALE_CHAIN)
    for noise in ("N1", "N2"):
        ratio = table.std_ratio(noise)
        assert ratio[list(SCALE_CHAIN)].mean() > 1.2 and ratio.drop(list(SCALE_CHAIN)).mean() < 1.1
        assert ratio.drop(list(SCALE_CHAIN)).max() < ratio[list(SCALE_CHAIN)].max()
        assert table.rod_shift(noise, SCALE_CHAIN) > 3.0 * table.rod_shift(noise, others)
    # The printed table has the thesis's layout: 24 rows a1..a6, d1..d6, alpha1..6, theta1..6.
    text = table.report()
    rows = [line.split()[0] for line in text.splitlines()[4:]]
    assert rows == list(TABLE_4_2_ROWS)
    assert "Known rod" in text and "Unknown rod" in text and "um" in text and "urad" in text
    assert sum(line.count("(fixed)") for line in text.splitlines()[4:]) == 4 * 7
    # Beside the thesis's Table 4.2: graphcal's RMS error (over 3 seeds) within a factor 3 of the thesis's
    # (one run), every case, lengths and angles apart.
    for noise in ("N1", "N2"):
        for rod in ("known", "unknown"):
            for kind in ("length", "angle"):
                assert 1 / 3 < table.thesis_ratio(noise, rod, kind) < 3.0, (noise, rod, kind)
    side = table.thesis_report()
    assert "tool [0, 0, 200.5] mm" in side and "137.02" in side and "-795.57" in side
    assert side.splitlines()[4].split()[:3] == ["a1", "162.00", "|"]


def test_pictures(programs):
    program = programs["irb140"]
    model = load_robot("irb140")
    pts = stick_points(model, program.joints[0])
    np.testing.assert_allclose(pts[-1], tool_positions(model, program.joints[:1])[0], atol=1e-12)
    np.testing.assert_allclose(pts[0], 0.0)
    fig = robot_figure(model, program.joints[0], program.fixture, program.rod_length)
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x [m]", "y [m]", "z [m]")
    fig = program_figure(program)
    assert len(fig.axes) == 4
    assert "[rad]" in fig.axes[2].get_ylabel() and "[rad]" in fig.axes[3].get_ylabel()
    assert figure_png(fig)[:4] == b"\x89PNG"


def test_plan_targets_geometry():
    centre = np.array([0.454, 0.0, 0.147])
    path = plan_targets(centre, 0.245)
    on_sphere = np.linalg.norm(path.positions - centre, axis=1) - 0.245
    assert np.max(np.abs(on_sphere)) < 1e-12
    spacing = np.linalg.norm(np.diff(path.positions, axis=0), axis=1)
    inner = [k for k in range(len(spacing)) if path.kinds[k] == path.kinds[k + 1] == "spiral"
             and path.spiral[k] == path.spiral[k + 1]]
    # 20 mm of arc along the spiral: the chords are shorter where the spiral bends (near its centre).
    chord = 2 * 0.245 * np.sin(0.02 / 0.245 / 2)
    assert np.all(spacing[inner] <= chord + 1e-9)
    assert np.median(spacing[inner]) > 0.95 * chord  # spacing shortened so the spiral ends on a target
    assert np.max(path.tilt) <= ProgramOptions().spiral.orientation_limit + 1e-12
    for s in range(path.spiral.max() + 1):
        sel = np.flatnonzero(path.spiral == s)
        assert path.tilt[sel[0]] == 0.0 and path.tilt[sel[-1]] < 1e-9  # whole petals
        angle = np.degrees(np.arccos(np.clip((path.positions[sel] - centre) @ (path.positions[sel[0]] - centre)
                                             / 0.245**2, -1, 1)))
        assert math.isclose(angle.max(), np.degrees(0.3), rel_tol=0.02)  # radius 0.3 rad
    assert path.kinds[0] == path.kinds[-1] == "dock"
    assert np.all(np.abs(path.roll) <= ProgramOptions().roll_limit + 1e-12)


# ------------------------------------------------------------------ issue 15, item 11
def _run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """``graphcal ARGV`` in this process: exit status, stdout, stderr."""
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_recorded_poses_grow_with_poses_and_losses_are_counted(capsys):
    """--poses N: the recorded poses grow with N, and the command says how many it planned, kept and why not.

    Before the fix, the issue's fixture recorded 21 poses for --poses 100 and 204 for 200 (the tool lagged
    its schedule at the coarse spacing and every later target was lost), and nothing said what was planned.
    """
    recorded = []
    for n in (100, 200, 400):
        _, out, _ = _run_cli(["program", "--robot", "irb140", "--fixture", "0.45,0.1,0.15", "--rod-length", "0.25",
                              "--poses", str(n), "--record-all", "--one-pass"], capsys)
        m = re.search(r"recorded poses: (\d+) of (\d+) planned spiral targets kept", out)
        assert m, out
        kept, planned = int(m.group(1)), int(m.group(2))
        assert f"--poses {n}: {planned} spiral targets planned" in out and f"{kept} kept as recorded poses" in out
        assert n <= planned <= n + 6  # one spiral target more at most per spiral (each ends on a target)
        assert kept >= 0.95 * planned, out
        # Every target left out is counted under a cause, and the counts add up.
        total = re.search(r"(\d+) unreachable target\(s\) left out, by cause:", out)
        if kept < planned:
            assert total and f"{planned - kept} left out (causes below)" in out
            causes = re.findall(r"^    (\d+) [a-z].*\((.*)\): targets [\d, -]+$", out, flags=re.M)
            assert sum(int(c) for c, _ in causes) == int(total.group(1))
        recorded.append(kept)
    assert recorded[0] < recorded[1] < recorded[2], recorded


def test_program_size_costs_one_guide_and_a_vectorised_pass(monkeypatch):
    """Any spacing follows the same guide (a few hundred targets solved one by one); the rest is vectorised.

    Before the fix every target was solved one by one (3000 poses: 10 s here, 94 s in the issue).
    """
    calls = []
    solve_target = chains._solve_target
    monkeypatch.setattr(chains, "_solve_target", lambda *a, **k: calls.append(1) or solve_target(*a, **k))
    fixture, rod = (0.35, -0.3, 0.2), 0.25
    spiral = SpiralOptions(spacing=spacing_for_poses(20000, 6, SpiralOptions(), rod))
    options = ProgramOptions(spiral=spiral)
    start = time.perf_counter()
    program = make_program("irb140", fixture, rod, options)
    elapsed = time.perf_counter() - start
    guide = program.path.guide()
    assert guide.n_targets < 400 < 20000 <= program.n_planned_recorded
    assert len(calls) <= guide.n_targets  # one by one along the guide only
    assert elapsed < 20.0  # a few seconds (the old loop took about a minute for 20,000 poses)
    assert program.n_recorded >= 0.99 * program.n_planned_recorded and not program.incomplete
    # The vectorised pass keeps every promise of the target-by-target tracker.
    model = load_robot("irb140")
    assert np.max(np.abs(program.sphere_error())) < 1e-9
    assert model.within_limits(program.joints).all()
    assert np.max(program.tool_tilt()) <= options.tilt_limit + 1e-9
    assert np.max(np.abs(np.diff(program.joints, axis=0))) <= options.max_joint_step
    assert excursion(model, program.joints, np.asarray(fixture), rod).max() <= options.max_excursion
    assert set(program.target.tolist()) | {u.target for u in program.unreachable} == set(range(program.n_planned))


def test_coarse_programs_get_via_points():
    """Recorded targets further apart than motion_spacing get transport via-points: the rod is never stretched."""
    options = ProgramOptions(spiral=SpiralOptions(spacing=0.1))
    path = plan_targets((0.35, -0.3, 0.2), 0.25, options)
    assert np.all(np.diff(path.arc) <= options.motion_spacing + 1e-12)
    assert np.all(np.linalg.norm(np.diff(path.positions, axis=0), axis=1) <= options.motion_spacing + 1e-12)
    recorded = np.array([k == "spiral" for k in path.kinds])
    rec_arc = path.arc[recorded]
    steps = np.diff(rec_arc)[np.diff(path.spiral[recorded]) == 0]
    assert 0.09 < steps.min() <= steps.max() <= 0.1 + 1e-12  # the recorded targets keep the asked spacing
    guide = path.guide()
    assert guide.arc[-1] == pytest.approx(path.arc[-1], rel=1e-9)  # one arc-length coordinate for both


def test_program_progress_only_when_asked(monkeypatch, capsys):
    options = ProgramOptions(directions=((0.0, 0.0, 1.0),))
    monkeypatch.setenv("GRAPHCAL_PROGRESS", "0")
    make_program("irb140", (0.35, -0.3, 0.2), 0.25, options)
    assert capsys.readouterr().err == ""
    monkeypatch.setenv("GRAPHCAL_PROGRESS", "1")
    make_program("irb140", (0.35, -0.3, 0.2), 0.25, options)
    assert "graphcal program" in capsys.readouterr().err


def test_program_that_cannot_reach_its_dock_is_refused(tmp_path, capsys):
    """A program that cannot start at or return to its dock exits 2 with one line and writes nothing.

    Before the fix the README's example ended mid-transport (its dock unreachable) and exited 0.
    """
    outputs = [tmp_path / "p.mod", tmp_path / "p.csv", tmp_path / "p.png"]
    code, out, err = _run_cli([
        "program", "--robot", "irb140", "--fixture", "0.454,0,0.147", "--rod-length", "0.245", "--dock", "0,0,-1",
        "--pattern", "spirals", "--rapid", str(outputs[0]), "--csv", str(outputs[1]), "--plot", str(outputs[2]),
    ], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("graphcal: error: the program cannot be completed: ")
    assert "the start dock (target 0) is unreachable" in err and "the end dock (target" in err
    assert "nothing written" in err and "NOT COMPLETE" in out
    assert not any(p.exists() for p in outputs) and list(tmp_path.iterdir()) == []


def test_incomplete_names_the_dock_and_where_the_program_would_stop():
    complete = make_program("irb140", (0.35, -0.3, 0.2), 0.25)
    assert complete.incomplete == "" and "NOT COMPLETE" not in complete.report()
    # The same program with its last two targets (transport, dock) unreachable ends mid-transport.
    n = complete.n_targets
    lost = tuple(Unreachable(k, complete.kinds[k], -1, "tool tilt 0.722 rad beyond the cardan limit 0.650 rad")
                 for k in (n - 2, n - 1))
    cut = Program(robot="irb140", fixture=complete.fixture, rod_length=complete.rod_length,
                  joints=complete.joints[:-2], kinds=complete.kinds[:-2], spiral=complete.spiral[:-2],
                  target=complete.target[:-2], n_planned=n, unreachable=lost)
    assert cut.incomplete.startswith("the program cannot be completed: the end dock (target "
                                     f"{n - 1}) is unreachable (tool tilt 0.722 rad")
    assert f"the robot would stop at target {n - 3} (transport) with the rod attached" in cut.incomplete
    assert "NOT COMPLETE" in cut.report()


def _readme_program_command() -> list[str]:
    """The ``graphcal program`` example of README.md, as arguments (after ``graphcal``)."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    lines = [line for line in readme.splitlines()  # a line with '...' shows one option, not a command to run
             if line.startswith("graphcal program ") and "..." not in line]
    assert len(lines) == 1, lines
    return shlex.split(lines[0].split("#")[0])[1:]


def test_readme_program_example_completes(tmp_path, capsys, monkeypatch):
    """The README's program example, exactly as written there, makes a complete program (exit 0)."""
    argv = _readme_program_command()
    assert argv[0] == "program" and "--rapid" in argv and "--csv" in argv
    monkeypatch.chdir(tmp_path)  # its OUT.* files land here
    code, out, err = _run_cli(argv, capsys)
    assert code == 0, err
    assert err == "" and "NOT COMPLETE" not in out
    written = [argv[argv.index(flag) + 1] for flag in ("--rapid", "--csv", "--plot") if flag in argv]
    assert all((tmp_path / name).is_file() for name in written)
    program = load_program(tmp_path / argv[argv.index("--csv") + 1])
    assert program.incomplete == "" and program.kinds[0] == program.kinds[-1] == "dock"
    assert program.n_recorded > 250


def test_program_without_a_fixture_uses_the_first_default_centre_that_completes(tmp_path, capsys):
    """No --fixture: the IRB140's default centre cannot return to its dock, so the next candidate is used, and said."""
    from graphcal.cli import main

    assert main(["program", "--robot", "irb140", "--csv", str(tmp_path / "p.csv"), "--one-pass", "--record-all"]) == 0
    out = capsys.readouterr().out
    assert "default fixture: 1 centre(s) gave no complete program ((0.454, 0, 0.147) m: the end dock" in out
    assert "using (0.35, -0.301, 0.2) m" in out and "NOT COMPLETE" not in out
    assert (tmp_path / "p.csv").is_file()
    # in several passes (the default) the first default centre completes
    assert main(["program", "--robot", "irb140", "--record-all", "--wrist", "one"]) == 0
    out = capsys.readouterr().out
    assert "default fixture" not in out and "fixture [0.4540, 0.0000, 0.1470] m" in out and "3 passes" in out
