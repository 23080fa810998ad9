"""A ball-bar program for one positioner station: the station in the RAPID jointtargets' external axes."""

from __future__ import annotations

import numpy as np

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
