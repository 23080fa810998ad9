"""Planning before measuring (issue 19): the predicted uncertainty of a program against simulated runs of it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.estimation.solve import solve
from graphcal.program.passes import make_program
from graphcal.program.program import load_program
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import forward
from graphcal.simulation.program_run import simulate_program
from graphcal.studies.planning import predict, relative_differences
from graphcal.studies.setup_search import search_setup, thesis_example

FIXTURE, ROD = (0.35, -0.3, 0.2), 0.25


@pytest.fixture(scope="module")
def program():
    return make_program("irb140", FIXTURE, ROD)


def test_the_prediction_is_what_a_simulated_run_of_the_program_gives(program, tmp_path):
    prediction = predict(program, noise=1e-4)
    assert prediction.n_poses == program.n_recorded and prediction.rank == prediction.n_params
    assert set(prediction.fixed) >= {"d1", "theta1", "alpha6"}
    worst = []
    for seed in (1, 2):
        sim = simulate_program(program, noise=1e-4, seed=seed)
        result = solve(load_dataset(sim.write(tmp_path / f"run{seed}")))
        assert result.converged
        rel = relative_differences(prediction, dict(zip(result.names, result.stddev, strict=True)))
        assert set(rel) == set(prediction.std)  # every free parameter and fixture coordinate
        worst.append(max(abs(v) for v in rel.values()))
    assert max(worst) < 0.20, worst  # each std within 20 %


def test_the_prediction_scales_with_the_noise_and_knows_the_rod_prior(program):
    a, b = predict(program, noise=1e-4), predict(program, noise=2e-4)
    ratios = np.array([b.std[n] / a.std[n] for n in a.std])
    # linear in the joint noise, but for the weak priors toward nominal (10 mm / 50 mrad), which do not scale
    assert np.allclose(ratios, 2.0, rtol=0.02) and np.all(ratios < 2.0)
    with_prior = predict(program, noise=1e-4, rod_length_sigma=1e-5)
    assert "rod_length" in with_prior.std and "rod_length" not in a.std
    assert with_prior.std["rod_length"] <= 1e-5


def test_plan_and_program_predict_print_the_same_stds(tmp_path, capsys):
    csv = tmp_path / "p.csv"
    args = ["--robot", "irb140", "--fixture", ",".join(map(str, FIXTURE)), "--rod-length", str(ROD), "--poses", "120"]
    assert main(["program", *args, "--csv", str(csv), "--predict"]) == 0
    printed = capsys.readouterr().out
    assert "[[Prediction]] irb140: " in printed and "nothing measured" in printed
    out = tmp_path / "plan.json"
    assert main(["plan", str(csv), "--json", str(out)]) == 0
    planned = capsys.readouterr().out
    assert planned.split("[[Prediction]]")[1].split("wrote")[0] == printed.split("[[Prediction]]")[1].split("wrote")[0]
    data = json.loads(out.read_text())
    assert data["rank"] == data["n_params"] and data["std"]["alpha5"] > 0
    assert main(["plan", str(tmp_path / "missing.csv")]) == 2


def test_program_runs_every_spiral_in_both_wrist_configurations(tmp_path, capsys):
    """The default program (--wrist both): a second pass with the wrist flipped after a stop at the dock;
    the same flange poses, continuous passes, and the wrist parameters far better seen (predicted and run)."""
    csv, mod = tmp_path / "p.csv", tmp_path / "p.mod"
    args = ["program", "--robot", "irb140", "--fixture", ",".join(map(str, FIXTURE)), "--rod-length", str(ROD),
            "--record-all"]
    assert main([*args, "--csv", str(csv), "--rapid", str(mod)]) == 0
    out = capsys.readouterr().out
    assert ("wrist as planned: spirals 0-5" in out
            and "wrist flipped: q4 +/- 180 deg, -q5, q6 +/- 180 deg: spirals 6-11" in out)
    both = load_program(csv)
    on = ~both.free  # the passes, without the tool's retract from the docked ball and approach to the next dock
    assert both.free.sum() == 4 and both.kinds[int(np.flatnonzero(both.free)[0]) - 1] == "dock"
    assert both.wrist.any() and not both.wrist[on][: on.sum() // 2].any()
    a, b = np.split(both.joints[on], 2)
    model = load_robot("irb140")
    assert np.abs(forward(model, a) - forward(model, b)).max() < 1e-12  # the same flange pose
    recorded = both.recorded[on]
    recorded_a, recorded_b = a[recorded[: len(a)]], b[recorded[len(a):]]
    assert np.all(recorded_a[:, 4] * recorded_b[:, 4] < 0)  # joint 5 mirrored at every recorded pose
    for part in (a, b):  # each pass is continuous; the flip happens at the dock, with the ball-bar left there
        assert np.abs(np.diff(part, axis=0)).max() < 0.6
    text = mod.read_text()
    assert text.count("Stop;") == 2 and "leave the ball-bar in its dock" in text
    assert 380 <= both.n_recorded <= 400  # 30 mm spacing: two passes of about 200
    one = make_program("irb140", FIXTURE, ROD)
    p_one, p_both = predict(one), predict(both)
    for name in ("alpha5", "theta4"):
        assert p_both.std[name] < p_one.std[name] / 5, (name, p_one.std[name], p_both.std[name])
    sim = simulate_program(both, noise=1e-4, seed=3)
    result = solve(load_dataset(sim.write(tmp_path / "run")))
    rel = relative_differences(p_both, dict(zip(result.names, result.stddev, strict=True)))
    assert max(abs(v) for v in rel.values()) < 0.20


def test_a_program_that_cannot_flip_says_why_and_keeps_its_poses(capsys):
    assert main(["program", "--robot", "irb140", "--fixture", "0.35,-0.3,0.2", "--rod-length", "0.25",
                 "--wrist", "one"]) == 0
    assert "wrist flipped" not in capsys.readouterr().out
    code = main(["program", "--robot", "irb140", "--fixture", "0.45,0.1,0.15", "--rod-length", "0.25", "--poses", "200",
                 "--record-all", "--one-pass"])
    out = capsys.readouterr().out
    assert "one wrist configuration only: the program in the IK's configuration cannot be completed" in out
    assert "--poses 200: 2" in out and code == 2  # its end dock is out of the cardan limit: refused, as before


def test_the_set_up_search_keeps_the_best_predicted_candidate_and_writes_its_program(tmp_path, capsys):
    box = "0.25,-0.35,0.2,0.3,-0.35,0.2"  # two positions (steps 2 along x)
    out, js = tmp_path / "best.csv", tmp_path / "search.json"
    assert main(["setup", "--robot", "irb140", "--box", box, "--rod-length", "0.25", "--poses", "120", "--steps", "2",
                 "--turns", "0,30", "--refine", "0", "--no-scatter", "--csv", str(out), "--json", str(js)]) == 0
    printed = capsys.readouterr().out
    assert "criterion         = D-optimality" in printed and "[[Prediction]]" in printed
    data = json.loads(js.read_text())
    # compared with the thesis example at the same budget, planned here on its own
    _, example = thesis_example("irb140", 0.25, 120)
    against = data["thesis_example"]
    assert against["fixture"] == [0.454, 0.0, 0.147] and against["prediction"]["n_poses"] == example.n_poses
    for name, ratio in against["ratios"].items():
        assert ratio == pytest.approx(data["prediction"]["std"][name] / example.std[name], rel=1e-6)
    wrist_ok = all(r <= 1 / 3 for n, r in against["ratios"].items() if n[-1] in "456" and n[0] in "adt")
    assert against["beats"] == (wrist_ok and max(against["ratios"].values()) <= 1.0)
    worst = max(against["ratios"], key=against["ratios"].get)
    assert f"worst std ratio    = {worst} {against['ratios'][worst]:.3f}" in printed
    kept = "the 6 spirals, the targets chosen for the smallest worst std ratio against the thesis example"
    assert f"kept              = {kept}" in printed
    assert "[[Against the thesis example]] one fixture at (0.454, 0.000, 0.147) m" in printed
    grid = [c for c in data["candidates"] if c["pattern"] == "6 spirals"]
    # the file reads back: the search it wrote, its programs the CSV's, its report the one printed
    from graphcal.studies.setup_search import SetupSearch

    back = SetupSearch.from_json(data)
    assert back.report() in printed and back.programs[0].csv() in out.read_text()
    usable = [c for c in grid if c["complete"]]
    assert len(grid) == 4 and usable  # 2 positions x 2 turns of the spirals
    best = min(usable, key=lambda c: c["d_criterion"])
    assert [list(best["fixture"])] == data["fixtures"]
    assert [c["pattern"] for c in data["candidates"][4:]] == ["6 spirals, chosen"]  # --refine 0: no 16 spirals
    program = load_program(out)
    assert list(program.fixture) == data["fixtures"][0] and program.wrist.any()
    assert program.choice_note.startswith("120 of ") and "recorded targets  = 120 of " in printed
    assert {c["turn_deg"] for c in grid} == {0.0, 30.0}
    again = predict(program)
    assert abs(again.n_poses - 120) <= 12
    for name, s in data["prediction"]["std"].items():
        assert abs(again.std[name] / s - 1) < 1e-6


def test_a_wrist_that_is_not_spherical_keeps_one_configuration_and_says_why():
    from graphcal.program.options import ProgramOptions

    program = make_program("ur5e", (0.45, 0.1, 0.15), 0.2, ProgramOptions(wrist="both"))
    assert not program.wrist.any()
    assert program.wrist_note.startswith("the flipped wrist moves the flange by up to")
    assert "one wrist configuration only: the flipped wrist moves the flange" in program.report()


def test_setup_refuses_clashing_outputs_before_searching(tmp_path, capsys):
    out = tmp_path / "best.csv"
    code = main(["setup", "--box", "0.25,-0.35,0.2,0.3,-0.3,0.2", "--rod-length", "0.25", "--fixtures", "2",
                 "--csv", str(out), "--json", str(tmp_path / "best_1.csv")])
    assert code == 2 and "best_1.csv" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written, and no search run
    box = ["setup", "--box", "0.25,-0.35,0.2,0.3,-0.3,0.2", "--rod-length", "0.25"]
    assert main(box + ["--refine", "2", "--no-reference"]) == 2
    assert "--refine re-plans against the thesis example" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main(box + ["--refine", "-1"])
    assert stop.value.code == 2 and "expected a whole number >= 0, got '-1'" in capsys.readouterr().err


def test_the_set_up_search_refines_the_best_position_with_a_denser_pattern_and_keeps_the_better():
    from dataclasses import replace
    from math import radians

    from graphcal.program.options import cap_directions
    from graphcal.studies.setup_goals import goal_ratio, goal_stds

    box = ((0.25, -0.35, 0.2), (0.25, -0.35, 0.2))  # one position
    found = search_setup("irb140", box, ROD, 60, steps=1, turns=(0.0,), refine=1,
                         refine_directions=cap_directions(6, radians(80.0)), scatter=False)
    table = found.candidates
    assert list(table["pattern"]) == ["6 spirals", "6 spirals, chosen", "6 cap spirals, chosen"]
    # the better of the two kept: one that checks clean in the default cell, then the smaller worst ratio
    chosen = table.iloc[1:].assign(clean=lambda t: t["clean"].astype(bool))
    kept_row = chosen.sort_values(["clean", "worst_ratio"], ascending=[False, True]).iloc[0]
    refined_kept = kept_row["pattern"] == "6 cap spirals, chosen"
    assert found.kept.startswith("the 6 spirals of cap_directions" if refined_kept else "the 6 spirals, the targets")
    goals = goal_stds(found.reference, 1.0)
    worst = goal_ratio(found.prediction, goals)[1]
    assert worst == pytest.approx(kept_row["worst_ratio"], rel=1e-9)
    assert found.clean is bool(kept_row["clean"])
    assert max(found.ratios.values()) == pytest.approx(worst, rel=1e-9)
    assert found.beats_reference is (goal_ratio(found.prediction, goal_stds(found.reference))[1] <= 1.0)
    assert "[[Against the thesis example]]" in found.report()
    assert "Against the thesis example" not in replace(found, reference=None).report()


def test_cap_directions_spread_over_the_cap():
    from math import acos, degrees, radians

    from graphcal.errors import GraphcalError
    from graphcal.program.options import cap_directions

    dirs = np.array(cap_directions(16, radians(100.0)))
    assert dirs.shape == (16, 3) and np.allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-3)
    assert max(degrees(acos(z)) for z in dirs[:, 2]) <= 100.0
    angles = np.degrees(np.arccos(np.clip(dirs @ dirs.T, -1, 1)))[~np.eye(16, dtype=bool)]
    assert angles.min() > 20.0  # evenly spread: no two spirals on top of each other
    with pytest.raises(GraphcalError, match="cap_directions"):
        cap_directions(0, 1.0)



def test_two_fixtures_pair_two_positions_and_are_held_to_the_example_fixture(monkeypatch, capsys):
    from graphcal.errors import GraphcalError

    box = ((0.25, -0.35, 0.2), (0.3, -0.35, 0.2))  # two positions
    monkeypatch.setenv("GRAPHCAL_PROGRESS", "1")  # a long search says how far it is
    found = search_setup("irb140", box, ROD, 80, n_fixtures=2, steps=2, turns=(0.0,), refine=0)
    shown = capsys.readouterr().err
    assert "graphcal setup irb140" in shown and "program" in shown and "6 spirals, chosen" in shown
    assert len(found.programs) == 2 and found.fixtures[0] != found.fixtures[1]
    assert sum(p.n_recorded for p in found.programs) == found.prediction.n_poses == 80
    ratios = found.ratios
    for axis in "xyz":  # both fixtures' coordinates against the example's one fixture
        for k in (0, 1):
            name = f"fixture{k}_{axis}"
            assert ratios[name] == pytest.approx(found.prediction.std[name] / found.reference.std[f"fixture0_{axis}"])
    with pytest.raises(GraphcalError, match="two fixtures need two positions"):
        search_setup("irb140", ((0.25, -0.35, 0.2), (0.25, -0.35, 0.2)), ROD, 120, n_fixtures=2, steps=1,
                     turns=(0.0, 30.0), refine=0, against_thesis=False)


def test_random_reachable_poses_bound_what_a_program_could_identify_and_meet_the_wrist_goal():
    """reachable_bound: poses a ball-bar can take (on the sphere, inside the limits less the margin, the tool
    within the cardan limit of the rod, the ball above the floor, the programs' arm configuration), the best
    300 of them for the smallest largest std / goal; their stds are the prediction's rows'. At the thesis
    example's own fixture they meet issue 19's goal against the example: every wrist std 3 x smaller, none
    larger (the spiral programs reach about 2 x)."""
    from graphcal.program.scatter import reachable_poses
    from graphcal.program.tracking import _arm_sign
    from graphcal.robot.kinematics import link_frames, tool_positions
    from graphcal.studies.pose_bound import reachable_bound
    from graphcal.studies.pose_choice import pose_rows
    from graphcal.studies.setup_goals import goal_stds, is_wrist

    model = load_robot("irb140")
    example, reference = thesis_example("irb140", 0.25, 300)
    # the rows are the prediction's: the example's stds from its own recorded poses
    names = [n for n in reference.std if not n.startswith("fixture")]
    rows = pose_rows(example, names)
    own = np.sqrt(np.diag(np.linalg.inv(rows.T @ rows)))
    np.testing.assert_allclose(own, [reference.std[n] for n in names + ["fixture0_x", "fixture0_y", "fixture0_z"]],
                               rtol=5e-3)

    fixture = example.fixture
    q = reachable_poses(model, fixture, 0.25, 20_000, 0.65, seed=3)
    ball = tool_positions(model, q)
    assert q.shape[0] > 500
    np.testing.assert_allclose(np.linalg.norm(ball - np.asarray(fixture), axis=1), 0.25, atol=1e-12)
    assert np.all(q >= np.asarray(model.lower) + 0.02) and np.all(q <= np.asarray(model.upper) - 0.02)
    rod = (np.asarray(fixture) - ball) / 0.25
    assert np.all(np.sum(link_frames(model, q)[:, -1, :3, 2] * rod, axis=1) >= np.cos(0.65) - 1e-12)
    assert np.all(ball[:, 2] > 0.05) and np.all(_arm_sign(model, q) == 1.0)

    goals = goal_stds(reference, 3.0)
    bound = reachable_bound(model, fixture, 0.25, 300, goals, n_draws=100_000)
    assert bound.joints.shape == (300, 6) and bound.pool > 3000
    assert bound.worst[1] <= 1.0, bound.worst
    for name, std in bound.std.items():
        if name in goals:
            assert std <= (reference.std[name] / 3.0 if is_wrist(name) else reference.std[name])


def test_the_set_up_search_returns_a_program_that_checks_clean_and_says_so(tmp_path):
    """At (0.25, -0.35, 0.2) m the scattered poses a search keeps drove links 4 and 5 into the base column when
    nothing checked them; the search now plans them clear of the (default) cell, checks every program it
    compares and keeps a clean one, and the check is part of its result: report, table, HTML and JSON."""
    from graphcal.program.collision import check_program

    box = ((0.25, -0.35, 0.2), (0.25, -0.35, 0.2))
    found = search_setup("irb140", box, ROD, 120, steps=1, turns=(0.0,), refine=0, scatter_draws=20_000)
    check = check_program(found.programs[0])  # checked again, from the program alone
    assert check.clean, check.report()
    assert found.clean and len(found.checks) == 1
    assert [c.distance for c in found.checks[0].closest] == pytest.approx([c.distance for c in check.closest],
                                                                          abs=1e-12)
    report = found.report()
    assert "collision check:" in report and "collisions: none" in report
    assert all(line in report for line in check.clearance_lines())
    table = found.table()
    assert {"clean", "clearance_m"} <= set(table.columns)
    kept = table[table["pattern"] == "scattered poses, chosen"]
    assert found.kept.startswith("scattered poses") and list(kept["clean"]) == [True]
    assert kept["clearance_m"].iloc[0] == pytest.approx(check.clearance, abs=1e-12)
    assert "smallest clearance" in found._repr_html_() and found._repr_html_().count("<table") == 2
    data = json.loads(found.write_json(tmp_path / "search.json").read_text())
    assert data["collision_checks"][0]["clean"] is True
    assert data["collision_checks"][0]["clearance"] == pytest.approx(check.clearance, abs=1e-12)


def test_the_set_up_search_stands_the_fixture_in_the_cell_it_is_given(capsys, tmp_path):
    """Grid positions inside an obstacle of the cell are left out, and the kept program checks clean in that
    cell; a box whose every position is inside one is one line, exit 2, nothing written."""
    from graphcal.cell.description import Box, Cell, CellError
    from graphcal.program.collision import check_program
    from tests.helpers import one_line_error

    cell = Cell(boxes=(Box("crate", (0.40, -0.35, 0.10), (0.50, -0.25, 0.30)),))
    found = search_setup("irb140", ((0.35, -0.3, 0.2), (0.45, -0.3, 0.2)), ROD, 60, steps=2, turns=(0.0,), refine=0,
                         scatter=False, cell=cell)
    assert {tuple(f) for f in found.candidates["fixture"]} == {(0.35, -0.3, 0.2)}
    assert found.clean and check_program(found.programs[0], cell).clean
    assert "1 box(es)" in found.report()
    with pytest.raises(CellError, match="inside box 'crate'"):
        search_setup("irb140", ((0.45, -0.3, 0.2), (0.45, -0.3, 0.2)), ROD, 60, steps=1, cell=cell)
    toml = tmp_path / "cell.toml"
    toml.write_text('[[box]]\nname = "crate"\nmin = [0.40, -0.35, 0.10]\nmax = [0.50, -0.25, 0.30]\n')
    out = tmp_path / "best.csv"
    one_line_error(capsys, ["setup", "--box", "0.45,-0.3,0.2,0.45,-0.3,0.2", "--rod-length", "0.25", "--poses", "60",
                            "--cell", str(toml), "--csv", str(out)], "no grid position", "inside box 'crate'")
    assert not out.exists()


def test_a_set_up_search_whose_programs_all_collide_is_refused(capsys, tmp_path):
    """Spiral programs only at (0.25, -0.35, 0.2) m: the forearm enters the base column and neither turning the
    targets nor leaving them out clears it; graphcal setup prints the collisions and writes nothing."""
    from tests.helpers import one_line_error

    out = tmp_path / "best.csv"
    one_line_error(capsys, ["setup", "--box", "0.25,-0.35,0.2,0.25,-0.35,0.2", "--rod-length", "0.25", "--poses",
                            "60", "--steps", "1", "--turns", "0", "--refine", "0", "--no-scatter", "--csv", str(out)],
                   "the best program(s) collide", "nothing written")
    assert not out.exists()
