"""Typos and simple bad values (issue 15, items 6 and 7): one line naming what is wrong, exit 2, never exit 3 or 0."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from graphcal.cli import main
from graphcal.data.dataset import resolve_dataset

from .helpers import one_line_error


@pytest.fixture()
def ds(tmp_path: Path) -> Path:
    return Path(shutil.copytree(resolve_dataset("irb140_table52"), tmp_path / "ds"))


@pytest.mark.parametrize(("edit", "needles"), [
    (lambda t: t.replace("rod_length_known = true", "rod_length_known = true\nrod_lenght_sigma = 1e-5"),
     ("unknown key 'rod_lenght_sigma' in [ballbar]", "did you mean 'rod_length_sigma'?")),
    (lambda t: t + '\n[identificaton]\nfixed = ["d1"]\n',
     ("unknown table 'identificaton'", "did you mean 'identification'?")),
    (lambda t: t.replace("noise_sigma", "noise_sigmaa"),
     ("unknown key 'noise_sigmaa' in [joints]", "did you mean 'noise_sigma'?")),
    (lambda t: t.replace("centre =", "center ="), ("unknown key 'center' in [fixture]", "'centre'")),
])
def test_a_misspelt_key_in_experiment_toml_names_the_right_one(ds, capsys, edit, needles):
    toml = ds / "experiment.toml"
    toml.write_text(edit(toml.read_text()))
    one_line_error(capsys, ["info", ds], "experiment.toml", *needles)


def test_an_added_field_that_is_no_near_miss_is_kept(ds, capsys):
    """The contract lets other tools add fields freely."""
    toml = ds / "experiment.toml"
    toml.write_text(toml.read_text() + '\n[operator]\nname = "ann"\nshift = 2\n')
    assert main(["info", str(ds)]) == 0


@pytest.mark.parametrize(("argv", "needles"), [
    (["simulate", "{tmp}/x", "--noise", "1e-4,1e-4"], ("--noise needs one value or 6", "got 2")),
    (["simulate", "{tmp}/x", "--seed", "-1"], ("--seed",)),
    (["simulate-clamping", "{tmp}/c.csv", "--seed", "-1"], ("--seed",)),
    (["simulate-friction", "{tmp}/f.csv", "--seed", "-1"], ("--seed",)),
    (["simulate-verification", "{tmp}/m.csv", "--truth", "{tmp}", "--seed", "-1"], ("--seed",)),
    (["simulate", "{tmp}/x", "--torque-noise", "-1", "--gravity"], ("--torque-noise",)),
    (["simulate", "{tmp}/x", "--distance-sigma", "-1"], ("--distance-sigma",)),
    (["crossval", "irb140_table52", "--select-blocks", "0"], ("--select-blocks",)),
    (["crossval", "irb140_table52", "--train-size", "a,b"], ("--train-size", "whole numbers", "'a,b'")),
    (["solve", "irb140_table52", "--prior", "a2=nan:1e-5"], ("--prior", "finite")),
    (["solve", "irb140_table52", "--prior", "a2=0.36:inf"], ("--prior", "finite")),
    (["solve", "irb140_table52", "--fix", "a2", "--free", "a2"], ("--fix and --free both name a2",)),
    (["solve", "irb140_table52", "--fix", "a2", "--prior", "a2=0.36:1e-5"], ("a2", "--fix", "prior")),
    (["identifiability", "irb140_table52", "--free", "fixture9_x"], ("fixture9_x", "no such fixture")),
    (["identifiability", "irb140_table52", "--tolerance", "-1"], ("--tolerance",)),
])
def test_simple_bad_values_are_one_line_and_exit_2(tmp_path, capsys, argv, needles):
    line = one_line_error(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], *needles)
    assert "<lambda>" not in line and "np.float64" not in line, line  # no internals in a message (item 7)
    assert not (tmp_path / "x").exists() and not (tmp_path / "c.csv").exists()


# ------------------------------------------------------------------ units (item 2)
def test_a_rod_length_in_mm_is_named(ds, capsys):
    toml = ds / "experiment.toml"
    toml.write_text(toml.read_text().replace("rod_length = 0.245", "rod_length = 245"))
    one_line_error(capsys, ["solve", ds], "rod_length 245 m", "in mm it would be 0.245 m")


def test_a_fixture_centre_in_mm_is_named(ds, capsys):
    toml = ds / "experiment.toml"
    text = toml.read_text()
    start = text.index("centre = [")
    end = text.index("]", start) + 1
    toml.write_text(text[:start] + "centre = [451.6, -1.7, 155.0]" + text[end:])
    one_line_error(capsys, ["info", ds], "[[fixture]] id 0", "in mm")


def test_a_socket_distance_in_mm_is_named(tmp_path, capsys):
    recordings = Path(__file__).resolve().parent / "data" / "mukca" / "panda_2"
    one_line_error(capsys, ["import-sockets", recordings, tmp_path / "out", "--distance", "50"],
                    "--distance 50 m", "in mm it would be 0.05 m")
    assert not (tmp_path / "out").exists()


def test_tracker_positions_in_mm_are_named(tmp_path, capsys):
    import pandas as pd

    assert main(["simulate", str(tmp_path / "ds"), "--poses", "120", "--seed", "3"]) == 0
    assert main(["solve", str(tmp_path / "ds"), "--json", str(tmp_path / "r.json")]) == 0
    assert main(["simulate-verification", str(tmp_path / "m.csv"), "--truth", str(tmp_path / "ds")]) == 0
    capsys.readouterr()
    table = pd.read_csv(tmp_path / "m.csv")
    table[["px", "py", "pz"]] *= 1000.0
    table.to_csv(tmp_path / "mm.csv", index=False)
    one_line_error(capsys, ["verify", tmp_path / "r.json", tmp_path / "mm.csv"], "look like mm",
                   "divide px, py, pz by 1000")
    assert main(["verify", str(tmp_path / "r.json"), str(tmp_path / "m.csv")]) == 0


def test_export_with_another_robot_as_nominal_is_refused(tmp_path, capsys):
    """Issue 15, item 6: --nominal must be the robot the result was solved from (same nominal values)."""
    ds = Path(shutil.copytree(resolve_dataset("irb140_table52"), tmp_path / "ds"))
    assert main(["solve", str(ds), "--json", str(tmp_path / "r.json")]) == 0
    capsys.readouterr()
    one_line_error(capsys, ["export", tmp_path / "r.json", "--nominal", "irb120", "--toml", tmp_path / "x.toml"],
                    "--nominal irb120", "not the robot it was solved for")
    assert not (tmp_path / "x.toml").exists()
    one_line_error(capsys, ["export", tmp_path / "r.json", "--nominal", "panda"], "--nominal panda", "not the robot")
    assert main(["export", str(tmp_path / "r.json"), "--nominal", "irb140", "--toml", str(tmp_path / "x.toml")]) == 0


@pytest.mark.parametrize(("flags", "needles"), [
    (["--fixed", "dd1"], ("--fixed", "unknown parameter name 'dd1'")),
    (["--noise", "5"], ("noise 5 rad", "not a plausible joint noise")),
])
def test_simulate_never_writes_a_dataset_its_loader_rejects(tmp_path, capsys, flags, needles):
    """Issue 15, item 11."""
    line = one_line_error(capsys, ["simulate", tmp_path / "s", *flags], *needles)
    assert ".tmp" not in line
    assert list(tmp_path.iterdir()) == []


def test_a_warning_is_one_line_and_a_failure_shows_only_its_error(capsys, monkeypatch):
    """numpy's RuntimeWarning is one 'graphcal: warning:' line, never Python's two-line form (item 7)."""
    import warnings

    import numpy as np

    from graphcal.cli import dataset as dataset_cli
    from graphcal.errors import GraphcalError

    def warns(args):
        np.sqrt(np.array([-1.0]))
        return 0

    def warns_then_fails(args):
        warnings.warn("a side effect", RuntimeWarning)
        raise GraphcalError("the real problem")

    monkeypatch.setattr(dataset_cli, "cmd_info", warns)
    assert main(["info", "irb140_table52"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["graphcal: warning: RuntimeWarning: invalid value encountered in sqrt"]
    monkeypatch.setattr(dataset_cli, "cmd_info", warns_then_fails)
    assert main(["info", "irb140_table52"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == ["graphcal: error: the real problem"]


@pytest.mark.parametrize(("extra", "needles"), [
    (["--listen", "0.0.0.0:5005"], ("--listen 0.0.0.0:5005", "not a loopback address", "--allow-remote")),
    (["--listen", "5005"], ("--listen 5005", "HOST:PORT")),
    (["--until-std", "20um"], ("--until-std 20um", "both a length and an angle")),
    (["--until-std", "20parsecs,1mrad"], ("--until-std", "with units")),
])
def test_record_refuses_bad_flags_before_it_creates_anything(ds, tmp_path, capsys, extra, needles):
    out = tmp_path / "rec"
    one_line_error(capsys, ["record", out, "--experiment", ds / "experiment.toml", *extra], *needles)
    assert not out.exists()


def test_new_commands_refuse_bad_input_in_one_line(tmp_path, capsys):
    one_line_error(capsys, ["record", tmp_path / "rec", "--experiment", tmp_path / "missing.toml"], "missing.toml")
    assert not (tmp_path / "rec").exists()
    one_line_error(capsys, ["simulate", tmp_path / "x", "--friction"], "--friction", "needs --gravity")
    assert not (tmp_path / "x").exists()
    one_line_error(capsys, ["program", "--favour", "d5", "--poses", "60"], "cannot favour d5", "not a free parameter")
    one_line_error(capsys, ["rod-check", tmp_path / "missing.csv"], "missing.csv")
    one_line_error(capsys, ["simulate", tmp_path / "x", "--stream", "127.0.0.1:5005"], "--stream", "--program")
    assert not (tmp_path / "x").exists()
    frames = tmp_path / "frames.toml"
    frames.write_text("base_frame = [0, 0, 0, 0, 0, 0]\n")
    one_line_error(capsys, ["verify", "irb140", tmp_path / "v.csv", "--base-frame", frames, "--json", frames],
                   "--json", "frames.toml")
    assert frames.read_text() == "base_frame = [0, 0, 0, 0, 0, 0]\n"  # an input is never overwritten
