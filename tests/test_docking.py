"""The moves between passes: the tool's retract from the docked ball and its approach to the next dock."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from graphcal.cell.description import Box, load_cell
from graphcal.program.collision import avoid_collisions, check_program
from graphcal.program.docking import DOCK_CLEARANCE, DOCK_STEP, with_dock_moves
from graphcal.program.options import ProgramOptions
from graphcal.program.program import load_program
from graphcal.program.scatter import reachable_poses, scatter_program
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import forward

FIXTURE, ROD = (0.45, 0.10, 0.15), 0.25


def _two_passes():
    model = load_robot("irb140")
    options = ProgramOptions(cell=load_cell(None))
    poses = reachable_poses(model, FIXTURE, ROD, 6000, options.tilt_limit, seed=3)
    poses = np.vstack([poses[poses[:, 4] > 0][:15], poses[poses[:, 4] < 0][:15]])
    program = scatter_program(model, "irb140", FIXTURE, ROD, poses, options)
    assert program.n_passes == 2 and not program.free.any()
    return model, program


def test_between_passes_the_tool_backs_off_the_docked_ball_and_approaches_the_next_dock(tmp_path):
    model, program = _two_passes()
    docked = with_dock_moves(program, model)
    k = int(np.flatnonzero(docked.pass_starts)[0])
    steps = round(DOCK_CLEARANCE / DOCK_STEP)
    kinds = docked.kinds[k - 1:k + 2 * steps + 1]
    assert kinds == ("dock", *["retract"] * steps, *["approach"] * steps, "dock")
    end, start = forward(model, docked.joints[k - 1]), forward(model, docked.joints[k + 2 * steps])
    away = DOCK_STEP * np.arange(1, steps + 1)
    retract = forward(model, docked.joints[k:k + steps])
    approach = forward(model, docked.joints[k + steps:k + 2 * steps])[::-1]
    for dock, moved in ((end, retract), (start, approach)):
        assert np.abs(moved[:, :3, :3] - dock[:3, :3]).max() < 1e-9  # the tool's orientation held
        # backed off along the tool's own axis, away from the fixture
        assert np.abs(moved[:, :3, 3] - (dock[:3, 3] - away[:, None] * dock[:3, 2])).max() < 1e-9
    assert np.allclose(docked.joints[k - 1], program.joints[k - 1]) and np.allclose(docked.joints[-1],
                                                                                    program.joints[-1])
    # the ball-bar is let go at the end dock: the retract belongs to the next pass, in the old wrist configuration
    assert docked.passes[k] == 1 and docked.wrist[k] == docked.wrist[k - 1] != docked.wrist[k + steps]
    # planned indices numbered on: every one either a target or a target left out, none twice
    numbers = [*docked.target.tolist(), *(u.target for u in docked.unreachable)]
    assert sorted(numbers) == list(range(docked.n_planned)) and docked.n_planned == program.n_planned + 2 * steps
    assert np.abs(docked.sphere_error()[~docked.free]).max() < 1e-9
    assert (np.abs(docked.sphere_error()[docked.free]) > DOCK_STEP - 1e-9).all()
    again = load_program(docked.write_csv(tmp_path / "p.csv"))
    assert again.kinds == docked.kinds and np.array_equal(again.free, docked.free)
    assert "2 retract and 2 approach" in docked.report()
    assert with_dock_moves(docked, model) is docked  # planned once


def test_the_retract_is_checked_like_the_rest():
    model, program = _two_passes()
    docked = with_dock_moves(program, model)
    k = int(np.flatnonzero(docked.pass_starts)[0])
    clear = check_program(docked, load_cell(None), model)
    assert clear.clean
    tip = forward(model, docked.joints[k + 1])[:3, 3]  # where the retract ends: a box 20 mm beyond it
    above = tip - 0.02 * forward(model, docked.joints[k + 1])[:3, 2]
    cell = replace(load_cell(None), boxes=(Box("lamp", tuple(above - 0.01), tuple(above + 0.01)),))
    hit = check_program(docked, cell, model)
    assert not hit.clean
    assert any("retract" in hit.labels[c.where] for c in hit.collisions)
    # not re-planned by turning targets about the ball (it is off the sphere): refused with its own check
    replanned, check = avoid_collisions(program, cell, model)
    assert not check.clean and any("retract" in check.labels[c.where] for c in check.collisions)


def test_a_dock_the_ik_finds_at_a_joint_limit_is_kept():
    """The Gen3 lite (vendored URDF) at its default set-up: its dock IK in the q5 > 0 wrist stops with joint 6
    at its limit less the margin (the ball is on the joint-6 axis, so nothing holds it back). The projection onto
    the sphere after it moved that joint out by rounding and the wrist had no dock; the IK keeps a hair inside,
    so that both wrists dock, inside the limits less the margin and the cardan limit."""
    from pathlib import Path

    from graphcal.program.configurations import wrist_of
    from graphcal.program.scatter import _dock
    from graphcal.program.tracking import tool_tilts
    from graphcal.robot.geometry import default_setup

    model = load_robot(Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "gen3lite.urdf", tip="ball_link")
    fixture, rod = default_setup(model)
    options = ProgramOptions()
    pool = reachable_poses(model, fixture, rod, 20_000, options.tilt_limit - 0.03)
    from graphcal.program.configurations import elbow_of
    for sign in (1.0, -1.0):  # straight up, only the elbow bent back docks (its wrist folded to joint 5's limit)
        group = pool[(wrist_of(model, pool) == sign) & (elbow_of(model, pool) < 0)]
        dock = _dock(model, np.asarray(fixture), rod, group, options)
        assert dock is not None, sign
        assert model.within_limits(dock[None], tol=-options.limit_margin)[0] and wrist_of(model, dock[None])[0] == sign
        assert tool_tilts(model, dock[None], fixture)[0] <= options.tilt_limit


def test_the_tool_turned_to_the_fixture_at_a_joint_limit_is_kept():
    """The same on the way round a move (graphcal.program.moves.upright, the tool turned to point at the
    fixture): of the Gen3 lite's reachable poses from 20,000 draws, the IK turns the tool at 214 of 260 inside
    the limits less the margin, a joint it stops at the bound kept inside after the projection."""
    from pathlib import Path

    from graphcal.program.moves import upright
    from graphcal.program.tracking import tool_tilts
    from graphcal.robot.geometry import default_setup

    model = load_robot(Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "gen3lite.urdf", tip="ball_link")
    fixture, rod = default_setup(model)
    options = ProgramOptions()
    pool = reachable_poses(model, fixture, rod, 20_000, options.tilt_limit - 0.03)
    turned = [upright(model, np.asarray(fixture), q, options) for q in pool]
    ok = [t for t in turned if t is not None]
    assert len(pool) == 260 and len(ok) >= 210, (len(pool), len(ok))
    rows = np.array(ok)
    assert model.within_limits(rows, tol=-options.limit_margin).all()
    assert np.all(tool_tilts(model, rows, fixture) <= 0.5 * options.tilt_limit)


def test_a_dock_in_collision_is_refused_and_the_dock_tilts_towards_the_base():
    """The Gen3 lite at its default set-up in the default cell: straight up, its only dock poses fold the wrist
    to joint 5's limit with links 3 and 5 (or 4 and 6) 5.8 mm into each other, and every pass failed there. A
    dock that is not clear is refused (no wrist docks straight up), and the dock direction tilts towards the
    robot's base until the pool's wrists dock (60 deg here): one direction for every pass, each dock clear."""
    from pathlib import Path

    from graphcal.cell.check import clear_poses, clearances
    from graphcal.program.configurations import wrist_of
    from graphcal.program.scatter import _dock, dock_direction, docked
    from graphcal.robot.geometry import default_setup

    model = load_robot(Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "gen3lite.urdf", tip="ball_link")
    fixture, rod = default_setup(model)
    cell = load_cell(None)
    options = replace(ProgramOptions(), cell=cell)
    pool = clear_poses(model, reachable_poses(model, fixture, rod, 20_000, options.tilt_limit - 0.03), fixture, cell,
                       0.005)
    assert len(pool) > 100
    assert docked(model, fixture, rod, pool, options).sum() == 0  # straight up: no clear dock
    direction = dock_direction(model, fixture, rod, pool, options)
    assert direction is not None and np.degrees(np.arccos(direction[2])) == pytest.approx(60.0)
    assert np.dot(direction[:2], fixture[:2]) < 0  # towards the base
    tilted = replace(options, dock=direction)
    # every pose of the elbow in front docks (the elbow bent back has no dock: tests/test_program_gen3.py)
    from graphcal.program.configurations import elbow_of
    assert np.array_equal(docked(model, fixture, rod, pool, tilted), elbow_of(model, pool) > 0)
    for sign in (1.0, -1.0):
        front = pool[(wrist_of(model, pool) == sign) & (elbow_of(model, pool) > 0)]
        dock = _dock(model, np.asarray(fixture), rod, front, tilted)
        assert clearances(model, dock[None], fixture, cell)[0][0] > cell.margin
    # the built-in robots dock straight up, as before
    irb = load_robot("irb140")
    q = reachable_poses(irb, (0.45, 0.10, 0.15), 0.25, 5_000, options.tilt_limit - 0.03)
    assert dock_direction(irb, (0.45, 0.10, 0.15), 0.25, q, options) is None
