"""The default program on the seven-joint Panda: the built-in modified-DH model and the bundled panda.urdf.

The scattered program's six-axis notions are generalised there: the wrist configuration is the sign of
sin(q6) (joints 5 and 7 line up at q6 = 0 and pi), the arm keeps one configuration (its self-motion joins the
signs of the joints 1-3 determinant), no joint turns by whole turns, and the pool keeps the wrist
configurations a pass can dock in. Fewer draws and poses than the default keep the tests fast."""

from dataclasses import replace
from pathlib import Path

import numpy as np

from graphcal.cell.description import load_cell
from graphcal.cli import main
from graphcal.estimation.options import SolveOptions
from graphcal.program.collision import check_program
from graphcal.program.configurations import arm_of as _arm
from graphcal.program.configurations import singular_angle, turnable, wrist_passes, wrist_singularity
from graphcal.program.configurations import wrist_of as _wrist
from graphcal.program.program import load_program
from graphcal.program.tracking import track_ik
from graphcal.robot.files import load_robot
from graphcal.robot.geometry import default_setup
from graphcal.robot.kinematics import link_frames, tool_positions
from graphcal.studies.planning import predict
from graphcal.studies.program_plan import plan_program, reachable_reference

URDF = Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "panda.urdf"  # vendored, MIT
DRAWS, POSES = 100_000, 200


def _against_the_bound(program, model, spec, fixture, rod, tool=None, **solve):
    """The program's prediction (every std / the reachable-pose bound at the same draws and poses) and the
    bound's reference; ``solve`` goes to the prediction's SolveOptions."""
    model = model if tool is None else replace(model, tool=tool)
    ref = reachable_reference(model, spec, fixture, rod, POSES, n_draws=DRAWS, tool=tool, cell=load_cell(None))
    prediction = predict(program, noise=1e-4, options=SolveOptions(**solve))
    ratios = {n: prediction.std[n] / ref.bound.std[n] for n in ref.bound.std if n in prediction.std}
    return prediction, ratios, ref


def _checks_clean(capsys, csv, *flags) -> str:
    assert main(["check-program", str(csv), *flags]) == 0
    out = capsys.readouterr().out
    assert "collisions: none" in out, out
    return out


def test_the_panda_wrist_is_its_q6_and_nothing_turns_by_whole_turns():
    """The helpers that replace the six-axis constants: the IRB 140 keeps q5's sign and joints 4 and 6; the
    Panda (built-in and URDF) splits at sin(q6) = 0, where joints 5 and 7 line up, has one elbow configuration
    over its whole joint 4 range, and turns no joint; the iiwa's elbow is the sign of q4."""
    irb, panda, urdf = load_robot("irb140"), load_robot("panda"), load_robot(str(URDF), tip="ball_link")
    assert turnable(irb) == (3, 5) and turnable(panda) == () == turnable(urdf)
    q = np.array([[0.1, 0.2, 0.3, -1.0, -0.4, 0.5, 0.0]])
    assert _wrist(irb, q[:, :6])[0] == -1.0  # q5 < 0
    for model in (panda, urdf):
        assert wrist_passes(model) and wrist_singularity(model) == 0.0
        bent_back = q.copy()
        bent_back[0, 5] = 3.5  # past pi: the wrist folded back over the forearm
        assert _wrist(model, q)[0] == 1.0 and _wrist(model, bent_back)[0] == -1.0
        assert np.all(_arm(model, np.linspace(model.lower, model.upper, 9)) == 1.0)  # q4 < 0: one elbow
    iiwa = load_robot("iiwa14")  # an elbow either way: joints 3 and 5 line up at q4 = 0
    elbows = np.zeros((2, 7))
    elbows[:, 3] = (0.5, -0.5)
    assert singular_angle(iiwa, 3) == 0.0 and _arm(iiwa, elbows).tolist() == [1.0, -1.0]


def test_the_default_program_plans_the_built_in_panda_within_the_bound(tmp_path, capsys):
    """At the Panda's default set-up: every pose recorded in one pass (its wrist bent back has no dock), the
    scaled condition number under 200, every std within 1.5 x of the reachable-pose bound, as the report says;
    the CSV checks clean in the default cell."""
    model = load_robot("panda")
    fixture, rod = default_setup(model)
    program = plan_program("panda", fixture, rod, poses=POSES, n_draws=DRAWS)
    assert not program.incomplete and program.n_recorded == POSES and program.n_passes == 1
    assert program.joints.shape[1] == 7 and np.all(np.sin(program.joints[:, 5]) > 0)
    prediction, ratios, _ = _against_the_bound(program, model, "panda", fixture, rod)
    assert prediction.condition_number < 200, prediction.condition_number
    assert max(ratios.values()) < 1.5, ratios
    assert f"scaled condition number {prediction.condition_number:.0f}," in program.prediction_note[0]
    _checks_clean(capsys, program.write_csv(tmp_path / "panda.csv"))


def test_the_panda_urdf_is_planned_named_by_its_file_and_tip_and_checked_clean(tmp_path, capsys):
    """panda.urdf with its ball link (the MUKCa ball, 88 um off the joint-7 axis): the program names the URDF and
    its tip in the CSV, so that it loads, predicts and checks clean without --tip; every std within 1.5 x of the
    bound, the scaled condition number under 200. Of the five wrist parameters seen only through the ball's
    offset from the joint-7 axis, the free set holds those the poses see below the noise (as the built-in Panda
    holds d6 and theta6); freed, the condition number is in the thousands."""
    model = load_robot(str(URDF), tip="ball_link")
    fixture, rod = default_setup(model)
    program = plan_program(model, fixture, rod, poses=POSES, n_draws=DRAWS)
    assert not program.incomplete and program.n_recorded >= 0.98 * POSES
    assert (program.robot, program.tip) == (str(URDF), "ball_link")
    csv = program.write_csv(tmp_path / "urdf.csv")
    back = load_program(csv)
    assert (back.robot, back.tip, back.base) == (str(URDF), "ball_link", "panda_link0")
    assert np.abs(back.sphere_error()).max() < 1e-9  # the URDF's own ball, not the built-in Panda's
    prediction, ratios, ref = _against_the_bound(back, model, str(URDF), fixture, rod)
    assert max(ratios.values()) < 1.5, ratios
    assert prediction.condition_number < 200, prediction.condition_number
    assert f"scaled condition number {prediction.condition_number:.0f}," in program.prediction_note[0]
    weak = ("panda_joint6_y", "panda_joint6_pitch", "panda_joint7_x", "panda_joint7_y", "panda_joint7_roll")
    held = [n for n in weak if n in prediction.fixed]
    assert held
    freed = predict(back, noise=1e-4, options=SolveOptions(free=tuple(held)))
    assert freed.condition_number > 1000, freed.condition_number
    _checks_clean(capsys, csv)


def test_the_panda_urdf_with_the_ball_on_the_flange_axis_meets_the_targets(tmp_path, capsys):
    """The same chain to its flange (panda_link8) with the ball on the joint-7 axis, as the built-in Panda has
    it (the tool given to plan_program): scaled condition number under 200, every std within 1.5 x of the
    bound, and the command line's check of the CSV clean, with the ball and tool where the CSV's tool line
    puts them (the library's check of the program, not one with the URDF's flange as the ball)."""
    model = load_robot(str(URDF), tip="panda_link8")
    fixture, rod = default_setup(load_robot(str(URDF), tip="ball_link"))
    tool = (0.0, 0.0, 0.2405)
    program = plan_program(model, fixture, rod, poses=POSES, n_draws=DRAWS, tool=tool, compare_tool=False)
    assert not program.incomplete and program.n_recorded >= 0.98 * POSES and program.tool == tool
    prediction, ratios, _ = _against_the_bound(program, model, str(URDF), fixture, rod, tool=tool)
    assert prediction.condition_number < 200, prediction.condition_number
    assert max(ratios.values()) < 1.5, ratios
    csv = program.write_csv(tmp_path / "flange.csv")
    out = _checks_clean(capsys, csv, "--tip", "panda_link8")
    assert out == check_program(load_program(csv)).report()  # with the CSV's tool, not the URDF flange's


def test_the_tracker_turns_a_urdf_joint_about_its_own_axis():
    """track_ik (the dock's and the upright moves' IK) on the iiwa 14, whose URDF joints 2, 4 and 6 turn about
    their frames' y axes: every ball position and tool axis of 20 poses reached from starts 0.3 rad away. (With
    every joint taken about its frame's z axis none was, and no dock of a scattered program was found.)"""
    model = load_robot("iiwa14")
    rng = np.random.default_rng(1)
    lower, upper = np.asarray(model.lower), np.asarray(model.upper)
    goal = rng.uniform(0.8 * lower, 0.8 * upper, (20, 7))
    start = np.clip(goal + rng.normal(0.0, 0.3, goal.shape), lower, upper)
    axis = link_frames(model, goal)[:, -1, :3, 2]
    q, err, _ = track_ik(model, tool_positions(model, goal), axis, start, lower, upper)
    assert err.max() < 1e-10
    reached = np.einsum("ij,ij->i", link_frames(model, q)[:, -1, :3, 2], axis)
    assert np.arccos(np.clip(reached, -1.0, 1.0)).max() < 1e-6


def test_the_iiwa_runs_each_branch_of_its_self_motion_as_a_pass_of_its_own():
    """The iiwa's reachable poses at its default set-up lie on two branches of its self-motion in each wrist
    configuration (the upper arm turned one way, q3 > 0, or the other), which no straight joint move inside the
    limits joins: one tour per wrist recorded 27 of 49. The poses a tour does not join run as a further pass of
    the same wrist from a dock pose of its own: 40 of 49, every pass from a dock back to it."""
    from graphcal.program.options import ProgramOptions
    from graphcal.program.scatter import docked, reachable_poses, scatter_program

    model = load_robot("iiwa14")
    fixture, rod = default_setup(model)
    options = ProgramOptions()
    pool = reachable_poses(model, fixture, rod, 20_000, options.tilt_limit - 0.03)
    pool = pool[docked(model, fixture, rod, pool, options)]
    assert len(pool) == 49
    program = scatter_program(model, "iiwa14", fixture, rod, pool, options)
    assert not program.incomplete and program.n_recorded >= 38, program.n_recorded
    assert program.n_passes >= 3 and "more for poses the tour of their configuration does not join" in \
        program.pass_note
    for p in np.unique(program.passes):
        rows = np.flatnonzero(program.passes == p)
        assert program.kinds[rows[0]] == "dock" == program.kinds[rows[-1]]
    # a wrist's two passes: its upper arm turned one way in one, the other way in the other
    signs = {}
    for k in np.unique(program.passes):
        rows = (program.passes == k) & program.recorded
        signs.setdefault(int(program.wrist[rows][0]), []).append(set(np.sign(program.joints[rows, 2])))
    assert {1.0} in signs[1] and {-1.0} in signs[1], signs
