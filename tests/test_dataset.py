"""The dataset contract: round trip from the simulator, and every malformed input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset

from .helpers import one_line_error, set_cell


def test_round_trip_from_simulator(small_sim, dataset_dir):
    ds = load_dataset(dataset_dir)
    assert ds.n_poses == 60
    assert np.array_equal(ds.q_measured, small_sim.q_measured)
    assert np.array_equal(ds.q, small_sim.q_measured)  # no [dynamics]: no correction
    assert ds.rod_length == small_sim.rod_length and ds.rod_length_known
    assert ds.fixtures[0].centre == small_sim.fixture_guess[0]
    assert np.allclose(ds.joint_noise, 1e-4)
    assert ds.robot.name == "irb140"
    assert ds.rows[0] == 1 and ds.rows[-1] == 60
    assert not ds.q.flags.writeable


def test_bundled_dataset_by_name():
    ds = load_dataset("irb140_table52")
    assert ds.n_poses == 400 and ds.robot.name == "irb140"


def test_dynamics_correction_applied(dataset_dir):
    text = (dataset_dir / "poses.csv").read_text().splitlines()
    rng = np.random.default_rng(0)
    tau = rng.normal(0, 20, (len(text) - 1, 6))
    lines = [text[0] + ",tau1,tau2,tau3,tau4,tau5,tau6,comment"]
    for row, t in zip(text[1:], tau, strict=True):
        lines.append(row + "," + ",".join(repr(float(v)) for v in t) + ",hello")
    (dataset_dir / "poses.csv").write_text("\n".join(lines) + "\n")
    with (dataset_dir / "experiment.toml").open("a") as fh:
        fh.write("\n[dynamics]\nspring_constant = [0.056, 0.077, 0.095, 0.089, 0.373, 2.647]\n"
                 "gear_ratio = [118, 118, 100, 60, 60, 40]\n")
    ds = load_dataset(dataset_dir)
    k = np.array([0.056, 0.077, 0.095, 0.089, 0.373, 2.647])
    g = np.array([118, 118, 100, 60, 60, 40.0])
    assert np.allclose(ds.q, ds.q_measured - tau * k / g, rtol=0, atol=1e-15)
    assert list(ds.extra.columns) == ["comment"] and ds.extra["comment"][0] == "hello"


# ---------------------------------------------------------------- bad input
def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))




def _run_info(capsys, path) -> tuple[int, str]:
    code = main(["info", str(path)])
    err = capsys.readouterr().err
    return code, err


def _breakers():
    """(id, breaker(dataset_dir) -> path to pass, expected message fragments)."""

    def missing_toml(d):
        (d / "experiment.toml").unlink()
        return d, ["experiment.toml", "file not found"]

    def missing_csv(d):
        (d / "poses.csv").unlink()
        return d, ["poses.csv", "file not found"]

    def missing_dir(d):
        return d / "nope", ["nope", "no such dataset directory"]

    def toml_syntax(d):
        _edit(d / "experiment.toml", "[ballbar]", "[ballbar")
        return d, ["experiment.toml", "TOML syntax error", "line"]

    def unknown_robot(d):
        _edit(d / "experiment.toml", 'robot = "irb140"', 'robot = "irb9000"')
        return d, ["experiment.toml", "unknown robot 'irb9000'", "irb140"]

    def robot_file_missing(d):
        _edit(d / "experiment.toml", 'robot = "irb140"', 'robot = "models/mine.toml"')
        return d, ["experiment.toml", "mine.toml", "robot model file not found"]

    def missing_q(d):
        _edit(d / "poses.csv", "q1,q2,q3", "q1,qq,q3")
        return d, ["poses.csv", "missing joint column(s) q2"]

    def duplicate_q(d):
        _edit(d / "poses.csv", "q1,q2,q3", "q1,q1,q3")
        return d, ["poses.csv", "duplicate column 'q1'"]

    def non_numeric(d):
        set_cell(d / "poses.csv", 5, "q3", "abc")
        return d, ["poses.csv", "row 5 (line 6)", "column 'q3'", "'abc' is not a finite number"]

    def nan_value(d):
        set_cell(d / "poses.csv", 7, "q2", "nan")
        return d, ["poses.csv", "row 7", "column 'q2'", "'nan'"]

    def inf_value(d):
        set_cell(d / "poses.csv", 9, "q6", "-inf")
        return d, ["poses.csv", "row 9", "column 'q6'", "'-inf'"]

    def empty_table(d):
        (d / "poses.csv").write_text("q1,q2,q3,q4,q5,q6\n")
        return d, ["poses.csv", "header but no data rows"]

    def empty_file(d):
        (d / "poses.csv").write_text("")
        return d, ["poses.csv", "empty file"]

    def ragged_row(d):
        set_cell(d / "poses.csv", 3, "q6", "0.1,0.2")
        return d, ["poses.csv", "row 3", "7 fields, the header has 6"]

    def unknown_fixture(d):
        lines = (d / "poses.csv").read_text().splitlines()
        lines = [lines[0] + ",fixture"] + [r + ",0" for r in lines[1:]]
        lines[4] = lines[4][: lines[4].rindex(",")] + ",3"
        (d / "poses.csv").write_text("\n".join(lines) + "\n")
        return d, ["poses.csv", "row 4", "column 'fixture'", "fixture id 3 has no [[fixture]]"]

    def needs_fixture_column(d):
        with (d / "experiment.toml").open("a") as fh:
            fh.write("\n[[fixture]]\nid = 1\ncentre = [0.5, 0.2, 0.1]\n")
        return d, ["poses.csv", "no 'fixture' column", "2 fixtures"]

    def degrees(d):
        lines = (d / "poses.csv").read_text().splitlines()
        out = [lines[0]] + [",".join(repr(float(v) * 57.29577951308232) for v in r.split(",")) for r in lines[1:]]
        (d / "poses.csv").write_text("\n".join(out) + "\n")
        return d, ["poses.csv", "row", "outside joint", "limits", "looks like degrees; poses.csv must be in rad"]

    def zero_rod(d):
        _edit(d / "experiment.toml", "rod_length = 0.245", "rod_length = 0.0")
        return d, ["experiment.toml", "rod_length must be positive"]

    def negative_rod(d):
        _edit(d / "experiment.toml", "rod_length = 0.245", "rod_length = -0.2")
        return d, ["experiment.toml", "rod_length must be positive", "-0.2"]

    def dynamics_without_torques(d):
        with (d / "experiment.toml").open("a") as fh:
            fh.write("\n[dynamics]\nspring_constant = [0.05, 0.07, 0.09, 0.08, 0.3, 2.6]\n")
        return d, ["poses.csv", "[dynamics]", "torque column(s) tau1"]

    def noise_count(d):
        _edit(d / "experiment.toml", "noise_sigma = 0.0001", "noise_sigma = [1e-4, 1e-4]")
        return d, ["experiment.toml", "noise_sigma has 2 entries", "6 joints"]

    def bad_fixed_name(d):
        with (d / "experiment.toml").open("a") as fh:
            fh.write('\n[identification]\nfixed = ["d1", "dd3"]\n')
        return d, ["experiment.toml", "[identification] fixed", "'dd3'"]

    def distance_not_table(d):
        text = (d / "experiment.toml").read_text()
        (d / "experiment.toml").write_text("fixture_distance = 3\n" + text)
        return d, ["experiment.toml", "'fixture_distance' must be an array of tables"]

    def prior_not_table(d):
        text = (d / "experiment.toml").read_text()
        (d / "experiment.toml").write_text("parameter_prior = [1]\n" + text)
        return d, ["experiment.toml", "'parameter_prior' must be an array of tables"]

    def fixture_without_poses(d):
        lines = (d / "poses.csv").read_text().splitlines()
        (d / "poses.csv").write_text("\n".join([lines[0] + ",fixture"] + [r + ",0" for r in lines[1:]]) + "\n")
        with (d / "experiment.toml").open("a") as fh:
            fh.write("\n[[fixture]]\nid = 4\ncentre = [0.5, 0.2, 0.1]\n")
        return d, ["poses.csv", "no pose uses fixture id(s) 4"]

    def zero_noise(d):
        _edit(d / "experiment.toml", "noise_sigma = 0.0001", "noise_sigma = 0.0")
        return d, ["experiment.toml", "noise_sigma must be positive"]

    return [f for f in locals().values() if callable(f)]


@pytest.mark.parametrize("breaker", _breakers(), ids=lambda f: f.__name__)
def test_malformed_input_gives_one_line_error(capsys, dataset_dir, breaker):
    path, fragments = breaker(dataset_dir)
    code, err = _run_info(capsys, path)
    assert code == 2
    assert err.startswith("graphcal: error: ")
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def test_dynamics_scalar_spring_constant_applies_to_every_joint(dataset_dir):
    lines = (dataset_dir / "poses.csv").read_text().splitlines()
    lines = [lines[0] + ",tau1,tau2,tau3,tau4,tau5,tau6"] + [r + ",1,1,1,1,1,1" for r in lines[1:]]
    (dataset_dir / "poses.csv").write_text("\n".join(lines) + "\n")
    with (dataset_dir / "experiment.toml").open("a") as fh:
        fh.write("\n[dynamics]\nspring_constant = 0.05\ngear_ratio = 100\n")
    ds = load_dataset(dataset_dir)
    assert np.allclose(ds.q_measured - ds.q, 0.05 / 100)


def test_bad_arguments_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["solve", "irb140_table52", "--prior", "a2=oops"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("graphcal: error: graphcal solve: argument --prior")


def test_console_script_error_has_no_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "graphcal", "info", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "no such dataset directory" in proc.stderr


# ------------------------------------- separators, BOM, row numbers (issue 15, item 11)
def test_semicolon_separated_poses_csv_gets_a_hint(capsys, dataset_dir):
    csv = dataset_dir / "poses.csv"
    csv.write_text(csv.read_text().replace(",", ";"))
    one_line_error(capsys, ["info", dataset_dir], "poses.csv", "line 1",
                   "looks semicolon-separated: graphcal reads comma-separated CSV")


def test_tab_separated_poses_csv_gets_a_hint(capsys, dataset_dir):
    csv = dataset_dir / "poses.csv"
    csv.write_text(csv.read_text().replace(",", "\t"))
    one_line_error(capsys, ["info", dataset_dir], "poses.csv",
                   "looks tab-separated: graphcal reads comma-separated CSV")


def test_a_bom_in_poses_csv_is_tolerated(dataset_dir):
    """Excel's "CSV UTF-8" starts the file with a byte-order mark (and ends lines with CRLF)."""
    csv = dataset_dir / "poses.csv"
    before = load_dataset(dataset_dir)
    csv.write_bytes(b"\xef\xbb\xbf" + csv.read_bytes().replace(b"\n", b"\r\n"))
    after = load_dataset(dataset_dir)
    assert np.array_equal(after.q_measured, before.q_measured) and np.array_equal(after.rows, before.rows)


def test_a_bom_in_experiment_toml_is_tolerated(dataset_dir):
    """Notepad writes a byte-order mark; tomllib refuses one, so the loader drops it."""
    toml = dataset_dir / "experiment.toml"
    toml.write_bytes(b"\xef\xbb\xbf" + toml.read_bytes())
    assert load_dataset(dataset_dir).rod_length == 0.245


def test_a_non_utf8_experiment_toml_names_the_line(capsys, dataset_dir):
    toml = dataset_dir / "experiment.toml"
    toml.write_bytes(toml.read_bytes().replace(b"[ballbar]", b"[ballbar] # \xe9t\xe9"))
    one_line_error(capsys, ["info", dataset_dir], "experiment.toml", "not a UTF-8 text file", "byte 0xe9 at line")


def test_a_blank_line_does_not_shift_row_numbers(capsys, dataset_dir):
    """Rows count data rows (blank lines are none); the message gives the file's true line beside the row."""
    csv = dataset_dir / "poses.csv"
    lines = csv.read_text().splitlines()
    lines.insert(3, "")  # a blank line before data row 3
    lines.insert(0, "")  # and one before the header: data row 5 is now on file line 8
    csv.write_text("\n".join(lines) + "\n")
    ds = load_dataset(dataset_dir)
    assert ds.rows.tolist() == list(range(1, 61))
    cells = lines[7].split(",")
    lines[7] = ",".join(["abc"] + cells[1:])
    csv.write_text("\n".join(lines) + "\n")
    one_line_error(capsys, ["info", dataset_dir], "poses.csv: row 5 (line 8), column 'q1'", "'abc'")
