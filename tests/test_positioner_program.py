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
    one_line_error(capsys, [*base, "--station", "0,0", "--gimbal", "0.15,0,0.1", "--predict"], "--predict")
    assert not (tmp_path / "p.mod").exists()
    one_line_error(capsys, ["plan", tmp_path / "p.csv", "--station", "0,0"], "--station", "for programs on --positioner")
    one_line_error(capsys, ["plan", tmp_path / "p.csv", "--positioner", "positioner2"], "--station", "--gimbal")


def test_prediction_of_station_programs_covers_robot_and_positioner():
    from graphcal.program.options import SpiralOptions
    from graphcal.studies.planning import predict

    pos = load_positioner("positioner2")
    gimbal = (0.15, 0.0, 0.10)
    stations = [(-0.4, -1.5), (0.4, -0.5), (0.0, 0.5), (0.3, 1.5)]
    programs = [make_program("irb6640", tuple(pos.fixture_points(np.array([s]), gimbal).centre[0]), 0.794,
                             ProgramOptions(directions=((0.0, 0.0, 1.0),), spiral=SpiralOptions(spacing=0.15)))
                for s in stations]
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
