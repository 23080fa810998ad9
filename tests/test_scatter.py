"""Scattered programs (graphcal.program.scatter) and the set-up search's choice of them (issue 19)."""

from __future__ import annotations

import numpy as np

from graphcal.program.options import ProgramOptions
from graphcal.program.program import load_program
from graphcal.program.scatter import reachable_poses, scatter_program
from graphcal.program.tracking import _arm_sign, excursion, tool_tilts
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import tool_positions
from graphcal.studies.planning import predict
from graphcal.studies.pose_bound import scattered_choice
from graphcal.studies.setup_goals import goal_ratio, goal_stds, is_wrist
from graphcal.studies.setup_search import thesis_example

FIXTURE, ROD = (0.25, -0.35, 0.10), 0.25


def test_a_scattered_program_records_the_poses_it_can_join_and_every_move_is_one_a_ball_bar_can_make(tmp_path):
    """Every target on the sphere, inside the limits less the margin and the cardan limit; every move within the
    joint step and the excursion; one pass per wrist configuration from the dock back to the dock; every pose
    either recorded (the same ball, q5 and arm) or listed as unreachable with its reason; the CSV reads back."""
    model = load_robot("irb140")
    options = ProgramOptions()
    poses = reachable_poses(model, FIXTURE, ROD, 4000, options.tilt_limit, seed=2)[:40]
    program = scatter_program(model, "irb140", FIXTURE, ROD, poses, options, note="forty")
    q = program.joints
    assert not program.incomplete
    assert np.abs(np.linalg.norm(tool_positions(model, q) - np.asarray(FIXTURE), axis=1) - ROD).max() < 1e-12
    assert model.within_limits(q, tol=-options.limit_margin + 1e-12).all()
    assert tool_tilts(model, q, FIXTURE).max() <= options.tilt_limit + 1e-12
    assert np.all(_arm_sign(model, q) == 1.0)
    for p in range(program.n_passes):
        rows = np.flatnonzero(program.passes == p)
        kinds = [program.kinds[i] for i in rows]
        assert kinds[0] == kinds[-1] == "dock" and "dock" not in kinds[1:-1]
        assert len(set(np.sign(q[rows, 4][1:-1]))) == 1  # one wrist configuration per pass
        assert np.abs(np.diff(q[rows], axis=0)).max() <= options.max_joint_step + 1e-12
        assert excursion(model, q[rows], np.asarray(FIXTURE), ROD).max() <= options.max_excursion + 1e-12
    recorded = q[program.recorded]
    balls = tool_positions(model, recorded)
    given = tool_positions(model, poses)
    found = [np.min(np.linalg.norm(balls - b, axis=1) + np.abs(recorded[:, 4] - p[4])) < 1e-9
             for b, p in zip(given, poses, strict=True)]
    assert sum(found) == program.n_recorded
    lost = [u for u in program.unreachable if u.kind == "spiral"]
    assert program.n_recorded + len(lost) == len(poses) and all(u.reason for u in lost)
    assert program.choice_note == "forty"
    back = load_program(program.write_csv(tmp_path / "scattered.csv"))
    np.testing.assert_allclose(back.joints, q, atol=1e-9)
    assert back.kinds == program.kinds


def test_scattered_poses_meet_the_wrist_goal_against_the_thesis_example():
    """Issue 19's goal on the IRB 140 at the search's best position: the scattered program's predicted stds,
    at most the example's 300 poses, every wrist std 3 x smaller than the example's and none larger. The
    spiral programs there reach 2 x (the README's table)."""
    model = load_robot("irb140")
    _, reference = thesis_example("irb140", ROD, 300)
    goals = goal_stds(reference)
    program = scattered_choice(model, "irb140", FIXTURE, ROD, 300, goals, n_draws=100_000)
    assert not program.incomplete and program.n_recorded <= 300
    prediction = predict(program, noise=1e-4)
    assert goal_ratio(prediction, goals)[1] <= 1.0, goal_ratio(prediction, goals)
    wrist = [prediction.std[n] / reference.std[n] for n in reference.std if is_wrist(n)]
    assert max(wrist) <= 1 / 3


def test_the_set_up_search_keeps_a_scattered_program_that_meets_the_goal(tmp_path):
    """With a scattered program at the best position (the default), the search keeps it when it meets the goal
    and the spirals do not; its candidate row says so, and the program it keeps re-predicts identically."""
    from graphcal.studies.setup_search import search_setup

    found = search_setup("irb140", (FIXTURE, FIXTURE), ROD, 300, steps=1, turns=(0.0,), refine=0,
                         scatter_draws=50_000)
    patterns = list(found.candidates["pattern"])
    assert patterns == ["6 spirals", "6 spirals, chosen", "scattered poses, chosen"]
    assert found.beats_reference is True
    assert found.kept.startswith("scattered poses (graphcal.program.scatter)")
    program = found.programs[0]
    assert program.n_recorded <= 300 and not program.incomplete
    again = predict(load_program(program.write_csv(tmp_path / "best.csv")), noise=1e-4)
    for name, std in found.prediction.std.items():
        assert abs(again.std[name] / std - 1) < 1e-6


def test_a_dock_outside_the_cardan_limit_is_not_taken_and_small_budgets_are_refused():
    """The dock's IK is started from several poses and its tilt checked (a review found a first seed giving a
    dock 0.98 rad from the rod, beyond the 0.65 rad cardan, and every pose of that pass lost); every target of
    the program is inside the cardan limit and the planned targets add up. A budget below the unknowns is
    refused with a message; a difficult set-up ends in a program or a GraphcalError, never a crash."""
    import pytest

    from graphcal.errors import GraphcalError
    from graphcal.studies.pose_bound import reachable_bound

    model = load_robot("irb140")
    options = ProgramOptions()
    fixture = (0.4, 0.0, 0.3)
    poses = reachable_poses(model, fixture, ROD, 4000, options.tilt_limit, seed=4)[:30]
    program = scatter_program(model, "irb140", fixture, ROD, poses, options)
    assert tool_tilts(model, program.joints, fixture).max() <= options.tilt_limit + 1e-12
    assert program.n_recorded > 15 and not program.incomplete
    assert np.all(np.diff(program.target) > 0) and program.n_targets + len(program.unreachable) == program.n_planned
    _, reference = thesis_example("irb140", ROD, 300)
    goals = dict(list(goal_stds(reference).items())[:12])
    with pytest.raises(GraphcalError, match="8 poses cannot identify 15 unknowns"):
        reachable_bound(model, FIXTURE, ROD, 8, goals, n_draws=20_000)
    chosen = scattered_choice(model, "irb140", fixture, ROD, 40, goals, n_draws=20_000)
    assert not chosen.incomplete and chosen.n_recorded <= 40


def test_moves_solved_together_are_the_moves_solved_one_by_one():
    """The tour solves its moves in batches (:func:`graphcal.program.moves.solve_moves`): the same via-points, and the
    same refusals with the same reasons, as :func:`graphcal.program.moves.route` of each move alone, with and without a
    cell (some moves collide, some need the bisection or the way by the tool pointing at the fixture, some fail)."""
    from graphcal.cell.description import load_cell
    from graphcal.program.moves import route as _route
    from graphcal.program.moves import solve_moves as _routes

    model = load_robot("irb140")
    centre = np.asarray((0.45, 0.10, 0.15))
    rng = np.random.default_rng(4)
    for options in (ProgramOptions(), ProgramOptions(cell=load_cell(None))):
        poses = reachable_poses(model, centre, ROD, 6000, options.tilt_limit, seed=5)
        starts = rng.choice(len(poses), 40, replace=False)
        near = np.argsort(np.abs(poses[starts, None] - poses[None]).max(axis=2), axis=1)  # the tour's short moves
        moves = [(poses[i], poses[near[k, 1 + k % 8]]) for k, i in enumerate(starts)]
        together = _routes(model, centre, ROD, moves, options)
        alone = [_route(model, centre, ROD, a, b, options) for a, b in moves]
        assert sum(v is None for v, _ in alone) >= 3 and sum(v is not None for v, _ in alone) >= 10
        for (v1, why1), (v2, why2) in zip(together, alone, strict=True):
            assert why1 == why2
            assert (v1 is None and v2 is None) or np.array_equal(v1, v2)


def test_the_first_tries_solved_together_give_each_move_its_own_reason():
    """The straight moves tried together (:func:`graphcal.program.moves._joins`) say for each move that fails why
    its first try failed, as :func:`graphcal.program.moves._join` of the move alone finds it: a move then goes on
    from there (finer via-points, or the way round) with the same answer as if it had been tried afresh."""
    from graphcal.cell.description import load_cell
    from graphcal.program.moves import FINER, _join, _joins

    model = load_robot("irb140")
    centre = np.asarray((0.45, 0.10, 0.15))
    rng = np.random.default_rng(6)
    seen = set()
    for options in (ProgramOptions(), ProgramOptions(cell=load_cell(None))):
        poses = reachable_poses(model, centre, ROD, 6000, options.tilt_limit, seed=7)
        starts = rng.choice(len(poses), 60, replace=False)
        near = np.argsort(np.abs(poses[starts, None] - poses[None]).max(axis=2), axis=1)
        moves = [(poses[i], poses[near[k, 1 + k % 12]]) for k, i in enumerate(starts)]
        for (a, b), (vias, first) in zip(moves, _joins(model, centre, ROD, moves, options), strict=True):
            alone = _join(model, centre, ROD, a, b, options)
            if vias is not None:
                assert first == "" and np.array_equal(vias, alone[0])
                continue
            seen.add(first if first == FINER else first.split(":")[0][:20])
            again = _join(model, centre, ROD, a, b, options, first)
            assert again[1] == alone[1] and ((again[0] is None and alone[0] is None) or np.array_equal(again[0],
                                                                                                       alone[0]))
            if first != FINER:
                assert alone[0] is None and alone[1] == first
    assert len(seen) >= 3, seen  # the cardan, the limits, finer via-points or a collision


def test_a_tour_replayed_is_the_same_program_and_solves_no_move_again():
    """The rounds of a scattered program's planning replay the tour before (:func:`graphcal.program.scatter.tour_order`,
    :func:`graphcal.program.scatter.pass_docks`): the poses it recorded, replayed, give the same targets with no
    move solved again; a new pose goes into its own wrist configuration's pass where it lengthens the tour least."""
    from graphcal.program.configurations import wrist_of
    from graphcal.program.scatter import pass_docks, tour_order
    from graphcal.studies.pose_bound import _kept

    model = load_robot("irb140")
    options = ProgramOptions()
    pool = reachable_poses(model, FIXTURE, ROD, 6000, options.tilt_limit - 0.03, seed=3)
    poses = pool[:50]
    memo: dict = {}
    first = scatter_program(model, "irb140", FIXTURE, ROD, poses, options, memo=memo)
    kept = poses[_kept(poses, first, model)]
    assert first.n_passes == 2 and len(kept) > 30
    solved = len(memo)
    order = tour_order(model, first, kept)
    assert sorted(order) == list(range(len(kept)))  # each where the program records it
    again = scatter_program(model, "irb140", FIXTURE, ROD, kept, options, memo=memo, order=order,
                            docks=pass_docks(first))
    assert len(memo) == solved
    assert again.kinds == first.kinds and np.array_equal(again.joints, first.joints)
    # a new pose: between the two recorded poses of its wrist configuration it is nearest to, in order
    new = pool[60]
    order = tour_order(model, first, np.vstack([kept, new[None]]))
    recorded = first.joints[first.recorded]
    rank = order[-1]
    assert rank != round(rank) and sorted(order[:-1]) == list(range(len(kept)))
    neighbours = [i for i in (int(np.floor(rank)), int(np.floor(rank)) + 1) if 0 <= i < len(recorded)]
    assert neighbours and set(wrist_of(model, recorded[neighbours])) == set(wrist_of(model, new[None]))


def test_the_upright_pose_in_closed_form_is_the_one_the_tracker_converges_to():
    """A detour's poses with the tool pointing at the fixture come in closed form on a spherical-wrist arm with the
    ball on the last axis (:func:`graphcal.program.moves._upright_closed_form`): the ball where asked, the tool
    axis along the rod, the seed's arm and wrist configuration and last joint, inside the limits; where the
    tracking IK reaches the same configuration with the tool upright it is the same pose (to 1e-9 rad). The
    Panda (no closed form) and a tool off the last axis are left to the tracker."""
    from dataclasses import replace

    from graphcal.program.configurations import arm_of, wrist_of
    from graphcal.program.moves import _upright_closed_form
    from graphcal.program.tracking import track_ik

    model = load_robot("irb140")
    centre, options = np.asarray((0.45, 0.10, 0.15)), ProgramOptions()
    pool = reachable_poses(model, centre, ROD, 20_000, options.tilt_limit, seed=9)[:150]
    lower, upper = np.asarray(model.lower) + 0.02, np.asarray(model.upper) - 0.02
    found = same = 0
    for q in pool:
        ball = tool_positions(model, q[None])
        rod = (centre - ball) / np.linalg.norm(centre - ball)
        up = _upright_closed_form(model, ball[0], rod[0], q, 0.02)
        if up is None:
            continue
        found += 1
        assert np.abs(tool_positions(model, up[None]) - ball).max() < 1e-12
        assert tool_tilts(model, up[None], centre)[0] < 1e-7
        assert arm_of(model, up[None])[0] == arm_of(model, q[None])[0] and up[4] * q[4] > 0 and up[5] == q[5]
        assert model.within_limits(up[None], tol=-0.02)[0]
        tracked, err, _ = track_ik(model, ball, rod, q[None], lower, upper)
        if (err[0] < 1e-9 and tool_tilts(model, tracked, centre)[0] < 1e-9
                and wrist_of(model, tracked)[0] == wrist_of(model, q[None])[0]):
            assert np.abs(tracked[0] - up).max() < 1e-9
            same += 1
    assert found > 100 and same > 80, (found, same)
    assert _upright_closed_form(load_robot("panda"), ball[0], rod[0], np.zeros(7), 0.02) is None
    assert _upright_closed_form(replace(model, tool=(0.01, 0.0, 0.1)), ball[0], rod[0], pool[0], 0.02) is None


def test_the_way_round_solved_at_once_is_the_way_solved_pose_by_pose():
    """The detour by way of the tool pointing at the fixture solves its closed-form poses all at once
    (:func:`graphcal.program.moves._closed_form_arc`): the same poses, bit for bit, as :func:`upright` of each
    from the one before, and the same refusals, with the default cell."""
    from graphcal.cell.description import load_cell
    from graphcal.program import moves

    model = load_robot("irb140")
    centre, options = np.asarray((0.45, 0.10, 0.15)), ProgramOptions(cell=load_cell(None))
    pool = reachable_poses(model, centre, ROD, 20_000, options.tilt_limit, seed=10)
    rng = np.random.default_rng(11)
    refused = 0
    for _ in range(40):
        a, b = pool[rng.integers(len(pool))], pool[rng.integers(len(pool))]
        together = moves.upright_arc(model, centre, ROD, a, b, options)
        ways, seed = [], a
        u, v = (tool_positions(model, np.array([a, b])) - centre) / ROD
        for direction in _arc(u, v):
            seed = moves.upright(model, centre, seed, options, centre + ROD * direction)
            if seed is None:
                ways = None
                break
            ways.append(seed)
        if ways is None:
            refused += 1
            assert together is None
        else:
            assert together is not None and len(together) == len(ways)
            assert all(np.array_equal(x, y) for x, y in zip(together, ways, strict=True))
    assert 0 < refused < 40


def _arc(u: np.ndarray, v: np.ndarray) -> list[np.ndarray]:
    """upright_arc's ball directions from u to v (a waypoint every ARC_STEP rad)."""
    import math

    from graphcal.program.moves import ARC_STEP

    angle = float(np.arccos(np.clip(u @ v, -1.0, 1.0)))
    n = max(1, int(math.ceil(angle / ARC_STEP)))
    if angle <= 1e-9:
        return [u, v]
    w = (v - np.cos(angle) * u) / np.sin(angle)
    return [np.cos(t) * u + np.sin(t) * w for t in np.linspace(0.0, angle, n + 1)]


def test_the_arm_sign_takes_the_first_frames_of_the_chain_bit_for_bit():
    """_arm_sign needs frames 0 to 4 only: the chain cut there is the whole chain's first frames, bit for bit."""
    from graphcal.program.tracking import _chain_frames

    for robot in ("irb140", "irb6640", "ur5e"):
        model = load_robot(robot)
        q = np.random.default_rng(3).uniform(model.lower, model.upper, (500, 6))
        assert np.array_equal(_chain_frames(model, q, upto=4), _chain_frames(model, q)[:, :5])


def test_the_tour_routes_only_the_moves_it_asks_for_and_plans_the_same_program():
    """The moves a tour asks for ahead of itself are tried straight together, and a move that does not join straight
    is routed (the bisection, the way by the tool pointing at the fixture) only when the pass itself asks for it: the
    memo keeps the others' first tries. With every one of those routed first the same program comes out."""
    from graphcal.program.moves import route
    from graphcal.program.scatter import _Later

    model = load_robot("irb140")
    options = ProgramOptions()
    poses = reachable_poses(model, FIXTURE, ROD, 6000, options.tilt_limit - 0.03, seed=3)[:120]
    memo: dict = {}
    lazy = scatter_program(model, "irb140", FIXTURE, ROD, poses, options, memo=memo)
    later = {k: v for k, v in memo.items() if isinstance(v, _Later)}
    assert len(later) >= 3, len(later)
    centre = np.asarray(FIXTURE, dtype=float)
    for (_, _, a, b), first in later.items():  # routed, as the tour routed every move it tried before
        memo[(centre.tobytes(), ROD, a, b)] = route(model, centre, ROD, np.frombuffer(a), np.frombuffer(b), options,
                                                    first.first)
    eager = scatter_program(model, "irb140", FIXTURE, ROD, poses, options, memo=memo)
    assert eager.kinds == lazy.kinds and np.array_equal(eager.joints, lazy.joints)
    assert eager.unreachable == lazy.unreachable


def test_upright_answers_a_pose_asked_again_from_its_store_and_hands_out_copies():
    """:func:`graphcal.program.moves.upright` keeps its answers (every way round from one pose starts with the same
    one): asked again it gives the same joints, and a caller changing the array it got changes nothing kept."""
    from graphcal.program.moves import _upright, upright

    model = load_robot("iiwa14")
    options = ProgramOptions()
    centre = np.asarray((0.498, 0.0, 0.162))
    q = reachable_poses(model, centre, 0.269, 4000, options.tilt_limit, seed=1)[0]
    hits = _upright.cache_info().hits
    first = upright(model, centre, q, options)
    assert first is not None and tool_tilts(model, first[None], centre)[0] < 1e-6
    kept = first.copy()
    first[:] = 0.0
    again = upright(model, centre, q, options)
    assert _upright.cache_info().hits == hits + 1 and np.array_equal(again, kept)
