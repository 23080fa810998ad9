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
    one_line_error(capsys, [*base, "--station", "0,0", "--gimbal", "0.15,0,0.1", "--predict"], "--predict",
                   "graphcal plan")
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
    # three stations cannot place two axes and a point: the prediction says so
    with pytest.raises(GraphcalError, match="rank-deficient"):
        predict(programs[:3], positioner="positioner2", stations=stations[:3], gimbal=gimbal)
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


def test_record_refuses_a_positioner_experiment_in_one_line(tmp_path, capsys):
    from graphcal.data.dataset import resolve_dataset

    experiment = resolve_dataset("irb6640_positioner") / "experiment.toml"
    one_line_error(capsys, ["record", tmp_path / "rec", "--listen", "127.0.0.1:0", "--experiment", experiment],
                   "[positioner]", "does not record a positioner's readings yet")
    assert not (tmp_path / "rec").exists()
