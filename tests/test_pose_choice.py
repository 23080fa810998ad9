"""Programs in several dock-to-dock passes, and recorded targets chosen for what they tell (issue 19)."""

from __future__ import annotations

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.solve import solve
from graphcal.program.options import ProgramOptions, SpiralOptions
from graphcal.program.passes import make_program
from graphcal.program.program import load_program
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import tool_positions
from graphcal.simulation.program_run import simulate_program
from graphcal.studies.planning import predict, relative_differences
from graphcal.studies.pose_choice import choose_recorded, greedy_choice, pose_rows

#: the issue's fixture: one pass of the six default spirals winds joint 4 to its limit and cannot return
ISSUE_FIXTURE, ROD = (0.45, 0.10, 0.15), 0.25


def _passes(program):
    return [np.flatnonzero(program.passes == p) for p in range(program.n_passes)]


def test_spirals_that_cannot_run_in_one_pass_run_in_several_each_from_the_dock_to_the_dock():
    options = ProgramOptions(spiral=SpiralOptions(spacing=0.03))
    one = make_program("irb140", ISSUE_FIXTURE, ROD, ProgramOptions(spiral=SpiralOptions(spacing=0.03), split=False))
    assert one.incomplete and one.n_passes == 1
    program = make_program("irb140", ISSUE_FIXTURE, ROD, options)
    assert program.incomplete == "" and program.n_passes == 3
    assert "they run in 3 passes, spirals 0-2, 3, 4-5" in program.pass_note
    assert sorted(set(program.spiral[program.spiral >= 0].tolist())) == list(range(6))  # every spiral is run
    model = load_robot("irb140")
    dock = np.asarray(ISSUE_FIXTURE) + ROD * np.array([0.0, 0.0, 1.0])
    for rows in _passes(program):
        assert program.kinds[rows[0]] == program.kinds[rows[-1]] == "dock"
        assert np.abs(tool_positions(model, program.joints[rows[[0, -1]]]) - dock).max() < 1e-9
        assert np.abs(np.diff(program.joints[rows], axis=0)).max() < options.max_joint_step
    assert program.tool_tilt()[program.recorded].max() <= options.tilt_limit + 1e-9
    # the first pass's spirals are the one-pass program's up to where that failed: the same IK, target by target
    first = _passes(program)[0]
    assert np.allclose(program.joints[first[:50]], one.joints[:50])


def test_passes_and_notes_survive_the_csv_and_become_stops_in_rapid(tmp_path):
    program = make_program("irb140", ISSUE_FIXTURE, ROD,
                           ProgramOptions(wrist="both", spiral=SpiralOptions(spacing=0.03)))
    assert program.n_passes == 6 and program.wrist.any()  # three passes, each again with the wrist flipped
    back = load_program(program.write_csv(tmp_path / "p.csv"))
    assert np.array_equal(back.passes, program.passes) and np.array_equal(back.wrist, program.wrist)
    assert back.pass_note == program.pass_note and back.report() == program.report()
    text = program.rapid()
    assert text.count("Stop;") == 2 * (program.n_passes - 1)
    assert text.count("the arm changes configuration next") == 4 and text.count("the wrist flips next") == 1
    assert "6 passes from the dock back to the dock" in program.report()


def test_the_greedy_choice_matches_a_brute_force_one_with_explicit_inverses():
    rng = np.random.default_rng(4)
    rows = rng.normal(size=(60, 5)) * np.array([1.0, 0.2, 1.0, 0.1, 1.0])
    seed = np.arange(0, 60, 12)
    scale = np.array([1.0, 2.0, 1.0, 0.5, 1.0])
    chosen = greedy_choice(rows, 20, [1, 3], scale, seed)
    expected = list(seed)
    while len(expected) < 20:  # each step: the row whose addition gives the smallest max of scale * var over 1, 3
        scores = {i: max((np.diag(np.linalg.inv(rows[expected + [i]].T @ rows[expected + [i]])) * scale)[[1, 3]])
                  for i in range(60) if i not in expected}
        expected.append(min(scores, key=scores.get))
    assert chosen.tolist() == sorted(expected)


def test_the_greedy_choice_over_many_columns_matches_the_brute_force_one():
    """More favoured columns than the choice's bound takes (it scores every row over the columns of the largest
    variance first, and fully only where that bound can win): the same rows as the brute-force choice."""
    from graphcal.studies.pose_choice import LEADING

    rng = np.random.default_rng(5)
    rows = rng.normal(size=(90, 12)) * rng.uniform(0.1, 3.0, 12)
    seed = np.arange(0, 90, 7)
    scale = rng.uniform(0.5, 2.0, 12)
    favour = [0, 1, 2, 4, 5, 6, 8, 9, 10, 11]
    assert len(favour) > LEADING
    chosen = greedy_choice(rows, 40, favour, scale, seed)
    expected = list(seed)
    while len(expected) < 40:
        scores = {i: max((np.diag(np.linalg.inv(rows[expected + [i]].T @ rows[expected + [i]])) * scale)[favour])
                  for i in range(90) if i not in expected}
        expected.append(min(scores, key=scores.get))
    assert chosen.tolist() == sorted(expected)


def test_chosen_targets_beat_evenly_spaced_ones_and_keep_the_motion_fine(tmp_path):
    pool = make_program("irb140", (0.35, -0.3, 0.2), ROD,
                        ProgramOptions(wrist="both", spiral=SpiralOptions(spacing=0.01)))
    chosen = choose_recorded(pool, 200)
    assert chosen.n_recorded == 200 and chosen.incomplete == ""
    assert chosen.choice_note.startswith(f"200 of {pool.n_recorded} spiral targets recorded")
    # every recorded target is one of the pool's, at the same joints; no consecutive targets further apart
    pool_rows = {row.tobytes() for row in pool.joints[pool.recorded]}
    assert all(row.tobytes() in pool_rows for row in chosen.joints[chosen.recorded])
    balls = tool_positions(load_robot("irb140"), chosen.joints)
    within = ~chosen.pass_starts[1:]
    assert np.linalg.norm(np.diff(balls, axis=0), axis=1)[within].max() <= 0.02 + 1e-9
    assert choose_recorded(pool, pool.n_recorded) is pool  # all of them: the program itself
    assert load_program(chosen.write_csv(tmp_path / "c.csv")).choice_note == chosen.choice_note
    p_chosen = predict(chosen)
    # the rows' information is the prediction's: the same covariance of the favoured parameters
    names = [n for n in p_chosen.std if not n.startswith("fixture")]
    rows = pose_rows(chosen, names)
    cov = np.linalg.inv(rows.T @ rows)
    for name in ("alpha5", "theta4"):
        assert np.sqrt(cov[names.index(name), names.index(name)]) == pytest.approx(p_chosen.std[name], rel=0.02)
    worst = max(p_chosen.std["alpha5"], p_chosen.std["theta4"])
    p_even = predict(make_program("irb140", (0.35, -0.3, 0.2), ROD,
                                  ProgramOptions(wrist="both", spiral=SpiralOptions(spacing=0.06))))
    assert abs(p_even.n_poses - 200) < 20
    assert worst < 0.8 * max(p_even.std["alpha5"], p_even.std["theta4"]), (p_chosen.std, p_even.std)
    with pytest.raises(GraphcalError, match="cannot favour d5"):
        choose_recorded(pool, 100, favour=("d5",))
    # chosen against goals (the set-up search's: each std against a reference's), the worst std / goal over
    # every parameter is lower than for the targets chosen for alpha5 and theta4, and than evenly spaced ones
    goals = dict(p_even.std)
    against = predict(choose_recorded(pool, 200, targets=goals))
    assert against.n_poses == 200

    def worst_ratio(p):
        return max(p.std[n] / g for n, g in goals.items())

    assert worst_ratio(against) < min(worst_ratio(p_chosen), worst_ratio(p_even)), (
        worst_ratio(against), worst_ratio(p_chosen), worst_ratio(p_even))
    with pytest.raises(GraphcalError, match="cannot favour d5"):
        choose_recorded(pool, 100, targets={"d5": 1e-4})


def test_the_spiral_program_at_the_issue_fixture_sees_the_wrist(tmp_path, capsys):
    """The spiral program (--pattern spirals, its own defaults) at 0.45,0.10,0.15 (rod 0.25 m) completes, records
    at most 400 poses, and they give alpha5 and theta4 stds of at most 0.15 mrad at 100 urad, as a run confirms."""
    csv, mod = tmp_path / "p.csv", tmp_path / "p.mod"
    assert main(["program", "--robot", "irb140", "--fixture", "0.45,0.10,0.15", "--rod-length", "0.25",
                 "--pattern", "spirals", "--csv", str(csv), "--rapid", str(mod)]) == 0
    out = capsys.readouterr().out
    assert "NOT COMPLETE" not in out and "wrist flipped" in out and "recorded targets: 400 of 2400" in out
    program = load_program(csv)
    assert program.n_recorded <= 400 and program.wrist.any() and program.incomplete == ""
    prediction = predict(program, noise=1e-4)
    assert prediction.std["alpha5"] <= 0.15e-3 and prediction.std["theta4"] <= 0.15e-3, prediction.std
    sim = simulate_program(program, noise=1e-4, seed=5)
    result = solve(load_dataset(sim.write(tmp_path / "run")))
    rel = relative_differences(prediction, dict(zip(result.names, result.stddev, strict=True)))
    assert max(abs(v) for v in rel.values()) < 0.20, rel
    assert mod.read_text().count("Stop;") == 2 * (program.n_passes - 1)
