"""A ball-bar program for one positioner station: the station in the RAPID jointtargets' external axes."""

from __future__ import annotations

import numpy as np
import pytest

from graphcal.errors import GraphcalError
from graphcal.program.options import ProgramOptions
from graphcal.program.passes import make_program
from graphcal.program.rapid import parse_rapid, rapid_module
from graphcal.robot.positioner import load_positioner
from tests.helpers import one_line_error


def test_rapid_jointtargets_carry_the_station():
    pos = load_positioner("positioner2")
    station = (0.3, -1.0)
    centre = pos.fixture_points(np.array([station]), (0.15, 0.0, 0.10)).centre[0]
    program = make_program("irb6640", tuple(centre), 0.794, ProgramOptions(directions=((0.0, 0.0, 1.0),)))
    text = rapid_module(program, external=station, external_note="external axes: positioner positioner2")
    parsed = parse_rapid(text)
    assert parsed.joints.shape[0] == program.n_targets
    np.testing.assert_allclose(parsed.external[:, :2], np.degrees([station] * program.n_targets), atol=1e-6)
    assert np.all(parsed.external[:, 2:] == 9e9)
    assert "! external axes: positioner positioner2" in text
    # without a station the external axes stay 9E9, as before
    assert np.all(parse_rapid(program.rapid()).external == 9e9)


def test_program_positioner_flags_are_one_line_errors(tmp_path, capsys):
    out = ["--rapid", tmp_path / "p.mod"]
    base = ["program", "--robot", "irb6640", "--positioner", "positioner2", *out]
    one_line_error(capsys, ["program", "--station", "0,0", *out], "--station", "--positioner")
    one_line_error(capsys, [*base, "--station", "0,0"], "--gimbal")
    one_line_error(capsys, [*base, "--station", "3,0", "--gimbal", "0.15,0,0.1"], "--station 3.0,0.0", "limits")
    one_line_error(capsys, [*base, "--station", "0,0", "--station", "0,9", "--gimbal", "0.15,0,0.1"],
                   "--station 0.0,9.0", "limits")
    one_line_error(capsys, [*base, "--station", "0,0", "--gimbal", "0.15,0,0.1", "--fixture", "1,0,0.5"],
                   "not --fixture")
    assert not (tmp_path / "p.mod").exists()
    one_line_error(capsys, ["plan", tmp_path / "p.csv", "--station", "0,0"], "--station",
                   "for programs on --positioner")
    one_line_error(capsys, ["plan", tmp_path / "p.csv", "--positioner", "positioner2"], "--station", "--gimbal")


GIMBAL = (0.15, 0.0, 0.10)
STATIONS = [(-0.4, -1.5), (0.4, -0.5), (0.0, 0.5), (0.3, 1.5)]


@pytest.fixture(scope="module")
def station_programs():
    """One coarse spiral program per station, each about the gimbal's nominal centre there."""
    from graphcal.program.options import SpiralOptions

    pos = load_positioner("positioner2")
    return [make_program("irb6640", tuple(pos.fixture_points(np.array([s]), GIMBAL).centre[0]), 0.794,
                         ProgramOptions(directions=((0.0, 0.0, 1.0),), spiral=SpiralOptions(spacing=0.15)))
            for s in STATIONS]


def test_prediction_of_station_programs_covers_robot_and_positioner(station_programs):
    from graphcal.studies.planning import predict

    programs, stations, gimbal = station_programs, STATIONS, GIMBAL
    both = predict(programs, positioner="positioner2", stations=stations, gimbal=gimbal)
    assert both.rank == both.n_params and {"pos_a1", "pos_rz", "fixture0_x"} <= set(both.std)
    assert all(np.isfinite(v) and v > 0 for v in both.std.values())
    noisy = predict(programs, positioner="positioner2", stations=stations, gimbal=gimbal, positioner_noise=3e-4)
    assert all(noisy.std[n] > 1.01 * both.std[n] for n in ("pos_a1", "pos_rz"))  # its noise costs
    assert both.positioner_note[0].startswith("positioner: 4 station(s) identify pos_a1, pos_alpha1, pos_x")
    assert len(both.positioner_note) == 1  # nothing held
    # three stations cannot place two axes and a point (9 coordinates for 11 unknowns): the two turns of the
    # placement the stations cannot see are held, named with their ties, and the rest predicted
    three = predict(programs[:3], positioner="positioner2", stations=stations[:3], gimbal=gimbal)
    assert three.rank == three.n_params and "pos_rx" in three.std
    assert not {"pos_ry", "pos_rz"} & set(three.std)
    held = three.positioner_note[1]
    assert held.startswith("positioner: held at nominal, not identifiable from these stations: pos_ry ~ ")
    assert "; pos_rz ~ " in held and held in three.report()
    assert type(three).from_json(three.to_json()).positioner_note == three.positioner_note
    with pytest.raises(GraphcalError, match="program 1: its fixture .* mm from the gimbal at station 1"):
        predict(programs, positioner="positioner2", stations=stations[::-1], gimbal=gimbal)


def test_simulate_runs_station_programs_on_the_true_positioner(station_programs, tmp_path, capsys):
    import json

    from graphcal.cli import main
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.solve import solve

    paths = [p.write_csv(tmp_path / f"p{k}.csv") for k, p in enumerate(station_programs)]
    out = tmp_path / "sim"
    argv = ["simulate", str(out), *[a for p in paths for a in ("--program", str(p))], "--positioner", "positioner2",
            *[f"--station={s[0]},{s[1]}" for s in STATIONS], "--gimbal", "0.15,0,0.1", "--positioner-noise", "1e-4",
            "--seed", "2"]
    assert main(argv) == 0
    assert "from 4 station program(s) on positioner2" in capsys.readouterr().out
    ds = load_dataset(out)
    assert ds.positioner_noise == (1e-4, 1e-4) and len(ds.fixtures) == 1
    result = solve(ds)
    truth = json.loads((out / "truth.json").read_text())["positioner"]["parameters"]
    rows = result.parameter_rows()
    worst = max(abs(rows[n]["estimate"] - truth[n]) / rows[n]["stddev"] for n in result.layout.positioner)
    # 84 poses, 56 degrees of freedom: the reduced chi-square's std is 0.19
    assert result.converged and worst < 4 and abs(result.reduced_chi2 - 1) < 0.4
    one_line_error(capsys, argv[:4] + ["--positioner", "positioner2", "--station", "0.3,1.5", "--gimbal", "0.15,0,0.1",
                                       "--overwrite"], "program 1: its fixture is", "mm from the gimbal")


THREE = ["--station=-0.4,-1.5", "--station", "0.4,-0.5", "--station", "0,0.5"]
COARSE = ["--pattern", "spirals", "--spiral", "0,0,1", "--spacing", "0.15", "--wrist", "one"]
#: the shadow robot's and the positioner's errors (m, rad): none on pos_ry, pos_rz, which three stations cannot see
ERRORS = ("a1=2e-4,a2=3e-4,d4=-2e-4,alpha3=5e-4,theta2=3e-4,theta4=-4e-4,"
          "pos_a1=1e-3,pos_alpha1=1e-3,pos_x=2e-3,pos_y=-1e-3,pos_z=1e-3,pos_rx=2e-3")


@pytest.fixture(scope="module")
def three_stations(tmp_path_factory):
    """``graphcal program`` over three stations of the built-in positioner: its CSV, RAPID and printed report."""
    import contextlib
    import io

    from graphcal.cli import main

    out = tmp_path_factory.mktemp("stations")
    argv = ["program", "--robot", "irb6640", "--positioner", "positioner2", *THREE, "--gimbal", "0.15,0,0.1",
            *COARSE, "--csv", str(out / "s.csv"), "--rapid", str(out / "s.mod"), "--predict"]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(argv) == 0
    return out / "s.csv", out / "s.mod", printed.getvalue()


def test_one_program_over_three_stations_moves_the_positioner_between_them(three_stations):
    from graphcal.program.stations import load_station_program

    csv, mod, printed = three_stations
    held = load_station_program(csv)
    assert held.n_stations == 3 and [p.n_recorded for p in held.programs] == [21, 21, 21]
    pos = load_positioner("positioner2")
    np.testing.assert_allclose([p.fixture for p in held.programs],
                               pos.fixture_points(held.stations, GIMBAL).centre, atol=1e-12)
    # every jointtarget carries the readings of its moment: each station's, and on the move between two
    # stations the robot's last retract pose twice, once per station (the positioner moves alone)
    parsed = parse_rapid(mod.read_text())
    import io

    import pandas as pd

    table = pd.read_csv(io.StringIO("\n".join(ln for ln in csv.read_text().splitlines() if not ln.startswith("#"))))
    assert parsed.joints.shape[0] == len(table) == 532
    np.testing.assert_allclose(parsed.external[:, :2], np.degrees(np.column_stack([table["e1"], table["e2"]])),
                               atol=1e-6)
    np.testing.assert_allclose(parsed.joints, np.column_stack([table[f"q{j}"] for j in range(1, 7)]), atol=1e-8)
    moves = np.flatnonzero(table["target"] == -1)
    assert len(moves) == 2 * 5 and set(table["kind"].iloc[moves]) == {"retract", "approach"}
    hold = [k for k in moves[1:] if np.allclose(parsed.joints[k], parsed.joints[k - 1], atol=1e-9)]
    assert len(hold) == 2 and all(np.any(parsed.external[k, :2] != parsed.external[k - 1, :2]) for k in hold)
    assert "! station 1: the positioner moves to e1 = 22.918312 deg, e2 = -28.647890 deg" in mod.read_text()
    # each move checked in the cell, leaving and arriving; the prediction names what three stations identify
    assert printed.count("move station") == 2 and printed.count("  arriving: smallest clearance") == 2
    assert "positioner: 3 station(s) identify pos_a1, pos_alpha1, pos_x, pos_y, pos_z, pos_rx" in printed
    assert "condition number" in printed


def test_a_station_program_speaks_the_protocol(three_stations):
    from graphcal.program.stations import load_station_program

    held = load_station_program(three_stations[0])
    table = held.table()
    assert len(table) == held.n_targets and list(table["station"].unique()) == [0, 1, 2]
    assert (table["target"] == -1).sum() == sum(len(m.retract) + 1 + len(m.approach) for m in held.moves)
    np.testing.assert_array_equal(table[["e1", "e2"]].to_numpy()[table["station"].to_numpy() == 2][-1],
                                  held.stations[2])
    assert held.report().startswith("program over 3 station(s)") and "<table" in held._repr_html_()


def test_three_station_program_simulated_and_solved_recovers_robot_and_positioner(three_stations, tmp_path,
                                                                                   capsys):
    import json

    from graphcal.cli import main
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.options import SolveOptions
    from graphcal.estimation.solve import solve

    csv, _, _ = three_stations
    out = tmp_path / "sim"
    assert main(["simulate", str(out), "--program", str(csv), "--errors", ERRORS, "--noise", "0"]) == 0
    assert "from 3 station program(s) on positioner2" in capsys.readouterr().out
    ds = load_dataset(out)
    assert ds.n_poses == 63 and ds.positioner is not None
    result = solve(ds, SolveOptions(fix=("pos_ry", "pos_rz")))
    truth = json.loads((out / "truth.json").read_text())
    rows = result.parameter_rows()
    assert result.converged
    positioner = max(abs(rows[n]["estimate"] - truth["positioner"]["parameters"][n]) for n in result.layout.positioner)
    robot = np.abs(result.identified.dh - np.array(truth["dh"])).max()
    assert positioner < 1e-6 and robot < 1e-6, (positioner, robot)
    # the calibrated robot's program: the RAPID module's joints compensated, the positioner's readings kept
    result = tmp_path / "result.json"
    assert main(["solve", str(out), "--fix", "pos_ry,pos_rz", "--json", str(result)]) == 0
    _, mod, _ = three_stations
    assert main(["compensate", str(mod), str(result), str(tmp_path / "c.mod")]) == 0
    before, after = parse_rapid(mod.read_text()), parse_rapid((tmp_path / "c.mod").read_text())
    assert np.array_equal(after.external, before.external)
    assert 1e-5 < np.abs(after.joints - before.joints).max() < 0.05
    capsys.readouterr()
    from graphcal.program.stations import StationProgram, load_station_program

    held = load_station_program(csv)  # one station alone: a plain program's rewrite would drop its e columns
    one = StationProgram(held.positioner, held.gimbal, held.stations[:1], held.programs[:1]).write_csv(
        tmp_path / "one.csv")
    one_line_error(capsys, ["compensate", one, result, tmp_path / "c.csv"], "a program over positioner stations",
                   "compensate its RAPID module")
    assert not (tmp_path / "c.csv").exists()
    # its own stations: --positioner, --station and --gimbal are refused beside it, and a plain program with it
    one_line_error(capsys, ["simulate", tmp_path / "x", "--program", csv, "--positioner", "positioner2"],
                   "names its positioner, stations and gimbal")
    from graphcal.program.stations import load_station_program

    plain = load_station_program(csv).programs[0].write_csv(tmp_path / "plain.csv")
    one_line_error(capsys, ["simulate", tmp_path / "x", "--program", csv, "--program", plain],
                   "plain.csv is a plain program", "give either kind alone")
    assert not (tmp_path / "x").exists()


def test_a_station_program_csv_is_refused_where_one_fixture_is_read(three_stations, tmp_path, capsys):
    from graphcal.program.program import load_program
    from graphcal.program.stations import load_station_program

    csv, _, _ = three_stations
    with pytest.raises(GraphcalError, match="a program over 3 stations of positioner positioner2"):
        load_program(csv)
    one_line_error(capsys, ["check-program", csv, "--fixture", "1,0,0.5"], "--fixture",
                   "a program over positioner stations")
    lines = csv.read_text().splitlines()
    header = next(k for k, ln in enumerate(lines) if ln.startswith("q1,"))
    row = lines[header + 5].split(",")
    row[-1] = "0.7"  # e2 of a station 0 target off its station
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines[:header + 5] + [",".join(row)] + lines[header + 6:]) + "\n")
    with pytest.raises(GraphcalError, match=rf"line {header + 6}, column 'e2': the readings of a station's target"):
        load_station_program(bad)
    bad.write_text("\n".join(ln for ln in lines if not ln.startswith("# station 2 =")) + "\n")
    with pytest.raises(GraphcalError, match="needs one '# station K = E1, E2' line for each K from 0 to 2"):
        load_station_program(bad)


def test_a_station_csvs_bad_stations_are_refused_naming_the_file(three_stations, tmp_path, capsys):
    csv, _, _ = three_stations
    lines = csv.read_text().splitlines()
    outside = tmp_path / "outside.csv"
    outside.write_text("\n".join("# station 1 = 9.0, 0.0" if ln.startswith("# station 1 =") else ln
                                 for ln in lines) + "\n")
    for command in ("check-program", "plan"):
        one_line_error(capsys, [command, outside], f"{outside}: the '# station K = ...' lines: station 1 [9.0, 0.0]",
                       "outside the limits")
    three = tmp_path / "three.csv"  # every station with three readings for a positioner of two axes
    three.write_text("\n".join(ln + ", 0.0" if ln.startswith("# station ") and " = " in ln else ln
                               for ln in lines) + "\n")
    one_line_error(capsys, ["check-program", three], f"{three}: the '# station K = ...' lines",
                   "takes 2 reading(s) per station (rad); got 3")


def test_plan_predicts_a_station_program_from_its_own_stations(three_stations, capsys):
    from graphcal.cli import main

    csv, _, _ = three_stations
    assert main(["plan", str(csv), "--positioner-noise", "1e-4"]) == 0
    out = capsys.readouterr().out
    assert "positioner: 3 station(s) identify pos_a1, pos_alpha1, pos_x, pos_y, pos_z, pos_rx" in out
    assert "pos_rx" in out.split("[[Predicted std]]")[1]
    one_line_error(capsys, ["plan", csv, "--positioner", "positioner2"], "names its positioner, stations and gimbal")
    for bad in ("-1e-4", "nan"):  # the flag's own refusal, not the experiment's the prediction builds
        one_line_error(capsys, ["plan", csv, f"--positioner-noise={bad}"], "--positioner-noise", bad)


def test_the_ball_bar_is_left_at_a_dock_and_taken_again_at_the_next_dock(three_stations):
    """Between two stations (as between two passes) the operator leaves the ball-bar at the end dock, before
    the tool backs off it, and takes it again at the next dock, once the tool has approached it."""
    csv, mod, _ = three_stations
    kinds = [ln.split(",")[6] for ln in csv.read_text().splitlines() if ln and not ln.startswith(("#", "q1,"))]
    lines = [ln.strip() for ln in mod.read_text().splitlines()]
    main = lines[lines.index("PROC main()"):]
    moved = [k for k, ln in enumerate(main) if ln.startswith("MoveAbsJ ")]

    def kind_before(k: int) -> str:  # the kind of the target the robot stands at when line k runs
        last = max(j for j in moved if j < k)
        return kinds[int(main[last].split()[1].rstrip(",")[2:]) - 1]

    takes = [k for k, ln in enumerate(main) if "take the ball-bar again" in ln]
    leaves = [k for k, ln in enumerate(main) if "leave the ball-bar in its dock; station" in ln]
    assert len(takes) == len(leaves) == 2
    assert [kind_before(k) for k in takes + leaves] == ["dock"] * 4
    assert all(main[k + 1] == "Stop;" for k in takes + leaves)


def test_a_wrist_flip_between_passes_is_said_and_the_ball_bar_taken_at_the_dock(tmp_path):
    """A two-pass program with the moves between passes: the operator is told the wrist flips (the
    retract is still in the old configuration, the dock after the approach in the new one) and takes the
    ball-bar at that dock, not at the first retract target."""
    from graphcal.cli import main

    mod = tmp_path / "p.mod"
    assert main(["program", "--robot", "irb140", "--fixture", "0.35,-0.3,0.2", "--rod-length", "0.25",
                 "--pattern", "spirals", "--spiral", "0,0,1", "--spacing", "0.05", "--wrist", "both",
                 "--rapid", str(mod), "--csv", str(tmp_path / "p.csv")]) == 0
    lines = [ln.strip() for ln in mod.read_text().splitlines()]
    leave = next(k for k, ln in enumerate(lines) if "leave the ball-bar in its dock" in ln)
    take = next(k for k, ln in enumerate(lines) if "take the ball-bar again" in ln)
    assert "the wrist flips next" in lines[leave] and lines[leave + 1] == "Stop;"
    between = [ln for ln in lines[leave:take] if ln.startswith("MoveAbsJ")]
    assert len(between) >= 3 and between[-1].endswith("fine, tool0;")  # retract, approach, then the dock
    assert lines[take - 1] == between[-1] and lines[take + 1] == "Stop;"


def test_check_program_checks_every_station_and_every_move_between_them(three_stations, tmp_path, capsys):
    from graphcal.cli import main
    from graphcal.program.stations import load_station_program

    csv, _, _ = three_stations
    held = load_station_program(csv)  # the moves between stations as the CSV holds them
    assert [len(m.retract) for m in held.moves] == [len(m.approach) for m in held.moves] == [2, 2]
    assert held.n_targets == 532
    assert main(["check-program", str(csv)]) == 0
    out = capsys.readouterr().out
    assert out.count("collisions: none") == 3 and out.count("move station") == 6  # leaving, sweeping, arriving
    # a lamp hung where the ball reaches station 1's dock: its program and the moves to and from it collide
    lamp = tmp_path / "cell.toml"
    lamp.write_text('[[box]]\nname = "lamp"\nmin = [1.50, -0.11, 1.13]\nmax = [1.58, -0.03, 1.21]\n')
    assert main(["check-program", str(csv), "--cell", str(lamp)]) == 1
    out = capsys.readouterr().out
    assert "move station 0 -> 1, arriving: smallest clearance -" in out and "(ball vs box 'lamp')" in out
    assert "move station 0 -> 1, leaving: smallest clearance 37.5 mm" in out
    assert out.split("station 1:")[1].split("station 2:")[0].count("box 'lamp'") > 0


def test_the_positioner_noise_goes_into_the_prediction_and_the_recording_experiment(three_stations, tmp_path,
                                                                                     capsys):
    from graphcal.cli import main
    from graphcal.data.dataset import load_dataset

    def std(printed: str, name: str) -> float:
        return float(next(ln for ln in printed.split("[[Predicted std]]")[1].splitlines()
                          if ln.split()[:1] == [name]).split()[1])

    _, _, quiet = three_stations
    argv = ["program", "--robot", "irb6640", "--positioner", "positioner2", *THREE, "--gimbal", "0.15,0,0.1",
            *COARSE, "--rapid", str(tmp_path / "p.mod"), "--record", "127.0.0.1:5005", "--predict",
            "--positioner-noise", "3e-4"]
    assert main(argv) == 0
    noisy = capsys.readouterr().out
    assert all(std(noisy, n) > 1.01 * std(quiet, n) for n in ("pos_a1", "pos_x", "pos_rx"))
    assert "noise_sigma = 0.0003  # rad, its encoders" in (tmp_path / "experiment.toml").read_text()
    # the experiment as a dataset loads it (one pose at the first station's start dock)
    first = next(ln for ln in (tmp_path / "p.mod").read_text().splitlines() if "CONST jointtarget" in ln)
    q = np.radians([float(v) for v in first.split("[[")[1].split("]")[0].split(",")])
    row = ",".join(repr(float(v)) for v in q)
    (tmp_path / "poses.csv").write_text(f"q1,q2,q3,q4,q5,q6,e1,e2\n{row},-0.4,-1.5\n")
    assert load_dataset(tmp_path).positioner_noise == (3e-4, 3e-4)
    one_line_error(capsys, ["program", "--positioner-noise", "1e-4", "--csv", tmp_path / "x.csv"],
                   "--positioner-noise", "for a gimbal on --positioner")


def test_the_solve_holds_what_the_stations_cannot_identify_with_its_tie(three_stations, tmp_path, capsys):
    """No --fix: the solve finds pos_ry, pos_rz unidentifiable from three stations, holds them with their tie
    and recovers the robot and the positioner; one station holds more, each named."""
    import json

    from graphcal.cli import main
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.graph import decide_setup
    from graphcal.estimation.options import SolveOptions
    from graphcal.program.stations import StationProgram, load_station_program

    csv, _, _ = three_stations
    out = tmp_path / "sim"
    assert main(["simulate", str(out), "--program", str(csv), "--errors", ERRORS, "--noise", "0"]) == 0
    result = tmp_path / "result.json"
    assert main(["solve", str(out), "--json", str(result)]) == 0
    printed = capsys.readouterr().out
    data = json.loads(result.read_text())
    truth = json.loads((out / "truth.json").read_text())
    assert data["converged"]
    rows = data["positioner"]["parameters"]
    free = [n for n, r in rows.items() if not r["fixed"]]
    assert free == ["pos_a1", "pos_alpha1", "pos_x", "pos_y", "pos_z", "pos_rx"]
    err = max(abs(rows[n]["estimate"] - truth["positioner"]["parameters"][n]) for n in free)
    robot = np.abs(np.array(data["dh"]) - np.array(truth["dh"])).max()
    assert err < 1e-6 and robot < 1e-6, (err, robot)
    assert data["options"]["positioner_fixed"][-2:] == ["pos_ry", "pos_rz"]
    assert all(f"{n} (not identifiable from these poses: {n} ~ fixture0_x" in printed for n in ("pos_ry", "pos_rz"))
    setup = decide_setup(load_dataset(out))
    held = {f.name: f for f in setup.positioner_fixed}
    assert held["pos_ry"].source == held["pos_rz"].source == "data" and " ~ " in held["pos_ry"].reason
    # an explicit choice still wins: --free pos_rz is the user's (and refused as rank-deficient, named)
    assert "pos_rz" in decide_setup(load_dataset(out), SolveOptions(free=("pos_rz",))).layout.positioner
    one_line_error(capsys, ["solve", out, "--free", "pos_rz"], "pos_rz")
    # the positioner's encoders' noise blurs no exact dependency: the readings judged at their stations
    noisy = tmp_path / "noisy"
    assert main(["simulate", str(noisy), "--program", str(csv), "--errors", ERRORS, "--positioner-noise",
                 "3e-4"]) == 0
    assert main(["solve", str(noisy), "--json", str(tmp_path / "noisy.json")]) == 0
    rows = json.loads((tmp_path / "noisy.json").read_text())["positioner"]["parameters"]
    assert rows["pos_ry"]["fixed"] and rows["pos_rz"]["fixed"] and not rows["pos_rx"]["fixed"]
    # one station: nothing of the positioner moves the gimbal centre apart from its coordinates, all held, named
    held3 = load_station_program(csv)
    one = StationProgram(held3.positioner, held3.gimbal, held3.stations[:1], held3.programs[:1]).write_csv(
        tmp_path / "one.csv")
    assert main(["simulate", str(tmp_path / "one"), "--program", str(one), "--noise", "0"]) == 0
    capsys.readouterr()
    single = decide_setup(load_dataset(tmp_path / "one"))
    data_held = [f.name for f in single.positioner_fixed if f.source == "data"]
    assert set(data_held) > {"pos_ry", "pos_rz"} and all(" ~ " in f.reason for f in single.positioner_fixed
                                                          if f.source == "data")
    assert single.layout.positioner == () and len(data_held) == 8  # one gimbal centre: the positioner is still


def test_the_positioners_sweep_between_stations_is_checked_with_the_robot_holding(three_stations, tmp_path,
                                                                                  capsys):
    """The robot holds where the rod, left in its dock and carried by the positioner, passes midway between
    stations 0 and 1 (clear at both stations): check-program samples the sweep and refuses it, naming the
    move, the readings there and the bodies."""
    from scipy.optimize import least_squares

    from graphcal.cli import main
    from graphcal.program.stations import load_station_program
    from graphcal.robot.kinematics import tool_positions

    csv, _, printed = three_stations
    assert printed.count("  sweeping: smallest clearance") == 2  # planned: each sweep checked, clear
    held = load_station_program(csv)
    pos, model = load_positioner(held.positioner), held.programs[0].model()
    mid = held.stations[:2].mean(axis=0)[None]
    origin = pos.fixture_points(held.stations[:1], np.zeros(3))
    dock = tool_positions(model, held.programs[0].joints[-1:])[0]
    rod_top = pos.fixture_points(mid, origin.d_local[0].T @ (dock - origin.centre[0])).centre[0]
    centre = pos.fixture_points(mid, GIMBAL).centre[0]
    target = centre + 0.9 * (rod_top - centre)  # the robot's ball where the rod is at mid-sweep
    hold = held.moves[0].retract[-1]
    q = least_squares(lambda x: tool_positions(model, x[None])[0] - target, hold).x
    lines = csv.read_text().splitlines()
    rows = [k for k, ln in enumerate(lines) if ln and not ln.startswith(("#", "q1,"))]
    joints = [[float(v) for v in lines[k].split(",")[:6]] for k in rows]
    pair = next(i for i in range(1, len(rows)) if joints[i] == joints[i - 1] and ",-1," in lines[rows[i]]
                and lines[rows[i]].split(",")[6] in ("retract", "approach"))
    for i in (pair - 1, pair):
        cells = lines[rows[i]].split(",")
        lines[rows[i]] = ",".join([*(repr(float(v)) for v in q), *cells[6:]])
    edited = tmp_path / "held.csv"
    edited.write_text("\n".join(lines) + "\n")
    assert main(["check-program", str(edited)]) == 1
    out = capsys.readouterr().out
    sweep = next(ln for ln in out.splitlines() if ln.startswith("move station 0 -> 1, sweeping"))
    assert "smallest clearance -" in sweep and "vs rod)" in sweep, sweep
    assert "  positioner sweep station 0 -> 1 at e1 " in out and "mm into each other" in out
    assert "move station 1 -> 2, sweeping: smallest clearance" in out
    # the same hold pose with the gimbal at either station alone is clear: only the sweep finds it
    assert all(ln.split("clearance ")[1][0] != "-" for ln in out.splitlines()
               if ln.startswith(("move station 0 -> 1, leaving", "move station 0 -> 1, arriving")))


def test_plot_of_a_station_program_draws_every_station(three_stations, tmp_path, capsys):
    from graphcal.cli import main
    from graphcal.program.stations import load_station_program
    from graphcal.report.robot_plots import station_program_figure

    held = load_station_program(three_stations[0])
    fig = station_program_figure(held)
    paths, sweep, joints, readings = fig.axes
    assert [ln.get_label() for ln in paths.get_lines() if ln.get_label().startswith("station")] == [
        "station 0", "station 1", "station 2"]
    assert sum(ln.get_label() == "the positioner's sweep" for ln in sweep.get_lines()) == 1
    assert len(sweep.get_lines()) >= 2 + 1  # two sweeps and the centres
    np.testing.assert_allclose(readings.get_lines()[0].get_ydata()[-1], np.degrees(held.stations[-1, 0]))
    assert len(joints.get_lines()[0].get_ydata()) == held.n_targets == 532
    argv = ["program", "--robot", "irb6640", "--positioner", "positioner2", *THREE, "--gimbal", "0.15,0,0.1",
            *COARSE, "--plot", str(tmp_path / "p.png")]
    assert main(argv) == 0
    assert "p.png: the program over 3 station(s) of positioner positioner2" in capsys.readouterr().out
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
