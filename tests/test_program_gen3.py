"""The default program on the Kinova Gen3 lite (the vendored gen3lite.urdf, its ball link): a six-joint arm whose
joints 2 and 3 are parallel and whose reachable poses at its default set-up lie on two elbow branches of one
arm sign (the arm in front, q3 > 0, or leaning back with the elbow bent the other way, q3 < 0)."""

from dataclasses import replace
from pathlib import Path

import numpy as np

from graphcal.cell.check import clear_poses
from graphcal.cell.description import load_cell
from graphcal.program.configurations import arm_of, elbow_of, wrist_of
from graphcal.program.options import ProgramOptions
from graphcal.program.scatter import dock_direction, docked, reachable_poses
from graphcal.robot.files import load_robot
from graphcal.robot.geometry import default_setup
from graphcal.studies.program_plan import plan_program

URDF = Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "gen3lite.urdf"  # vendored


def test_the_pool_keeps_only_the_elbow_branch_a_pass_can_dock_in():
    """Both elbow branches reach the sphere (the arm sign, shoulder times elbow, is the same on both), but only
    the arm in front has a dock pose at the tilted dock and no move joins the two: the pool keeps that branch
    alone, so that the bound and the choice do not count on poses no pass can record."""
    model = load_robot(str(URDF), tip="ball_link")
    fixture, rod = default_setup(model)
    cell = load_cell(None)
    options = replace(ProgramOptions(), cell=cell)
    pool = clear_poses(model, reachable_poses(model, fixture, rod, 20_000, options.tilt_limit - 0.03), fixture, cell,
                       0.005)
    elbow = elbow_of(model, pool)
    assert np.array_equal(elbow, np.sign(pool[:, 2]))  # the elbow is the sign of q3 on this arm
    assert (elbow > 0).sum() > 20 and (elbow < 0).sum() > 20
    assert len(set(arm_of(model, pool))) == 1  # the arm sign does not tell them apart
    tilted = replace(options, dock=dock_direction(model, fixture, rod, pool, options))
    kept = docked(model, fixture, rod, pool, tilted)
    assert np.array_equal(kept, elbow > 0), (kept.sum(), (elbow > 0).sum())


def test_the_elbow_is_one_sign_where_joints_2_and_3_are_not_parallel():
    """elbow_of is the side of the joint 2-3 line the wrist point is on, for parallel joints 2 and 3 (the
    IRB 140's elbow flips at the stretched arm); 1 on the seven-joint iiwa."""
    irb = load_robot("irb140")
    q = np.zeros((2, 6))
    q[0, 2], q[1, 2] = 0.3, -2.0  # either side of the stretched arm
    assert elbow_of(irb, q)[0] == -elbow_of(irb, q)[1] != 0
    assert elbow_of(irb, np.zeros((0, 6))).shape == (0,)  # no poses (a fixture out of reach): none
    iiwa = load_robot("iiwa14")
    assert np.all(elbow_of(iiwa, np.zeros((3, 7))) == 1)


def test_the_gen3_lite_default_program_is_within_the_bound():
    """`graphcal program --robot gen3lite.urdf --tip ball_link` at its default set-up (200,000 draws, 400 poses):
    every pose recorded and every std within 1.5 x of the bound (the pool's elbow bent back had no dock: the
    tour dropped it and the worst std was 19 x the bound, joint_3_roll). The scaled condition number stays above
    200: the bound's own poses give 736, the arm in front alone sees the joint origins this weakly."""
    model = load_robot(str(URDF), tip="ball_link")
    fixture, rod = default_setup(model)
    program = plan_program(model, fixture, rod)
    assert not program.incomplete and program.n_recorded == 400, program.n_recorded
    assert program.collision is not None and not program.collision.collisions
    line = next(line for line in program.prediction_note if "reachable-pose bound" in line)
    worst = float(line.split("worst ")[1].split(" ")[0])
    assert worst < 1.5, line
    assert np.all(elbow_of(model, program.joints[program.recorded]) > 0)


def test_each_elbow_branch_that_docks_runs_as_passes_of_its_own():
    """At (0.35, 0, 0.2) m, rod 0.2 m, both elbow branches dock (30 deg towards the base): each wrist's poses
    are planned per elbow, each branch's passes from a dock in that branch. A tour of a wrist's two branches
    together joined one branch, its other poses then ran as further passes: 5 passes (one of 3 poses) where
    one per wrist and elbow records as many (313 of 328 from 60,000 draws)."""
    from graphcal.program.scatter import scatter_program

    model = load_robot(str(URDF), tip="ball_link")
    fixture, rod = (0.35, 0.0, 0.2), 0.2
    cell = load_cell(None)
    options = replace(ProgramOptions(), cell=cell)
    pool = clear_poses(model, reachable_poses(model, fixture, rod, 60_000, options.tilt_limit - 0.03, seed=1),
                       fixture, cell, 0.005)
    options = replace(options, dock=dock_direction(model, fixture, rod, pool, options))
    pool = pool[docked(model, fixture, rod, pool, options)]
    elbow = elbow_of(model, pool)
    assert (elbow > 0).sum() >= 10 and (elbow < 0).sum() >= 10
    program = scatter_program(model, str(URDF), fixture, rod, pool, options)
    assert not program.incomplete
    for p in np.unique(program.passes):
        rows = (program.passes == p) & program.recorded
        assert len(set(elbow_of(model, program.joints[rows]))) <= 1, p
    assert program.n_recorded >= 0.9 * len(pool), (program.n_recorded, len(pool))
    groups = {(w, e) for w, e in zip(wrist_of(model, pool) >= 0, elbow, strict=True)}
    assert program.n_passes == len(groups) == 4, program.n_passes
