"""Units and impossible values on every command: one line naming the unit, exit 2, nothing created."""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from graphcal.cli import main

from .helpers import one_line_error

BOX = "0.3,-0.3,0.1,0.5,0.3,0.3"
SOCKETS = str(Path(__file__).resolve().parent / "data" / "mukca" / "panda_2")


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """A simulated IRB 140 dataset, its solve result, a verification CSV, tracker CSVs and a program CSV."""
    import pandas as pd

    from graphcal.program.options import ProgramOptions, SpiralOptions
    from graphcal.program.passes import make_program

    root = tmp_path_factory.mktemp("cell")
    for argv in (["simulate", root / "ds", "--poses", "120", "--seed", "3"],
                 ["solve", root / "ds", "--json", root / "r.json"],
                 ["simulate-verification", root / "m.csv", "--truth", root / "ds"]):
        assert main([str(a) for a in argv]) == 0, argv
    points = pd.read_csv(root / "m.csv")[["px", "py", "pz"]]
    (points * 1000.0).to_csv(root / "tracker_mm.csv", index=False)
    program = make_program("irb140", (0.35, -0.3, 0.2), 0.25, ProgramOptions(spiral=SpiralOptions(spacing=0.08)))
    program.write_csv(root / "p.csv")
    (root / "frame.toml").write_text(f"base_frame = [1{'0' * 400}, 0, 0, 0, 0, 0]\n")  # beyond a float
    return root


def _in_degrees(csv: Path, out: Path, scale: float = 180.0 / math.pi) -> Path:
    """A copy of a program CSV with every joint cell multiplied by ``scale`` (rad -> deg)."""
    lines, header = [], None
    for line in csv.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            lines.append(line)
            continue
        cells = line.split(",")
        if header is None:
            header = cells
        else:
            cells = [repr(float(c) * scale) if re.fullmatch(r"q\d+", h) else c for h, c in zip(header, cells,
                                                                                               strict=True)]
        lines.append(",".join(cells))
    out.write_text("\n".join(lines) + "\n")
    return out


# ------------------------------------------------------------------ the table
def test_the_table_names_the_quantity_the_value_and_the_unit_it_looks_like():
    from graphcal.units import ANGLE, JOINT_NOISE, LINK, POSITION, ROD, TRACKER

    assert ROD.problem(250, "rod_length") == ("rod_length 250 m is not a plausible length (a ball-bar rod is 0.01 to "
                                              "5 m); in mm it would be 0.25 m")
    assert "in deg it would be 9.94838e-05 rad" in JOINT_NOISE.problem(0.0057, "noise_sigma")
    assert "nor in mm" in POSITION.problem(1e300, "x") and "not a finite number" in LINK.problem(math.nan, "a")
    assert "must be positive" in ROD.problem(0.0, "rod_length") and "must be positive" in JOINT_NOISE.problem(0, "n")
    assert ANGLE.problem(180, "rz").endswith("in deg it would be 3.14159 rad")
    assert "in mm it would be 1.5234 m" in TRACKER.problem(1523.4, "px")
    for value in (0.25, 1.0, 5.0, 0.01, -2.0):
        assert POSITION.problem(value, "x") is None
    # the vectorised test and the message agree on every value
    for table in (ROD, LINK, POSITION, TRACKER, ANGLE, JOINT_NOISE):
        values = np.array([0.0, -0.0, 1e-12, 1e-9, 1e-4, 0.0057, 0.02, 0.25, -3.0, 7.0, 11.0, 250.0, -1e300,
                           math.inf, math.nan])
        assert [table.problem(v, "v") is None for v in values] == table.plausible(values).tolist(), table


def test_an_unlikely_joint_noise_is_a_warning_not_an_error(cell, tmp_path, capsys):
    ds = Path(shutil.copytree(cell / "ds", tmp_path / "ds"))
    toml = ds / "experiment.toml"
    toml.write_text(re.sub(r"noise_sigma = .*", "noise_sigma = 0.002", toml.read_text()))
    assert main(["info", str(ds)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("graphcal: warning:") and "unlikely joint noise" in err[0], err


# ------------------------------------------------------------------ each value of the issue, on the CLI
@pytest.mark.parametrize(("argv", "needles"), [
    (["program", "--rod-length", "250", "--csv", "{out}/p.csv"], ("rod_length 250 m", "in mm it would be 0.25 m")),
    (["program", "--fixture", "450,0,150", "--csv", "{out}/p.csv"], ("fixture x 450 m", "in mm it would be 0.45 m")),
    (["setup", "--rod-length", "250", "--box", BOX, "--csv", "{out}/p.csv"], ("rod_length 250 m", "in mm")),
    (["setup", "--rod-length", "0.25", "--box", "300,-300,100,500,300,300", "--csv", "{out}/p.csv"],
     ("box lower corner x 300 m", "in mm it would be 0.3 m")),
    (["setup", "--rod-length", "0.25", "--box", BOX, "--steps", "0", "--csv", "{out}/p.csv"], ("steps", "got 0")),
    (["verify", "{cell}/r.json", "{cell}/m.csv", "--base-frame", "6,-20,-42,0,0,0", "--json", "{out}/v.json"],
     ("base_frame y -20 m", "in mm it would be -0.02 m")),
    (["verify", "{cell}/r.json", "{cell}/m.csv", "--base-frame", "0,0,0,0,0,180", "--json", "{out}/v.json"],
     ("base_frame rz 180 rad", "in deg it would be 3.14159 rad")),
    (["verify", "{cell}/r.json", "{cell}/m.csv", "--tool-offset", "0,0,65", "--json", "{out}/v.json"],
     ("tool_offset z 65 m", "in mm it would be 0.065 m")),
    (["verify", "{cell}/r.json", "{cell}/m.csv", "--tool-offset", "0,0,1" + "0" * 400], ("tool offset", "X,Y,Z")),
    (["verify", "{cell}/r.json", "{cell}/m.csv", "--base-frame", "{cell}/frame.toml"], ("--base-frame", "6 finite")),
    (["rod-check", "{cell}/tracker_mm.csv", "--json", "{out}/c.json"],
     ("tracker_mm.csv: row 1 (line 2), column 'px'", "in mm it would be", "divide px, py, pz by 1000")),
    (["fixed-point-check", "{cell}/tracker_mm.csv", "--json", "{out}/c.json"], ("column 'px'", "look like mm")),
    (["simulate", "{out}/ds", "--noise", "0.0057"], ("noise 0.0057 rad", "in deg it would be 9.94838e-05 rad")),
    (["simulate", "{out}/ds", "--rod-length", "250"], ("rod_length 250 m", "in mm it would be 0.25 m")),
    (["simulate", "{out}/ds", "--poses", "1000000000"], ("n_poses 1000000000", "GB of memory")),
    (["plan", "{cell}/p.csv", "--noise", "0.0057", "--json", "{out}/plan.json"], ("--noise 0.0057 rad", "in deg")),
    (["program", "--noise", "1e-4,0.0057,1e-4,1e-4,1e-4,1e-4", "--csv", "{out}/p.csv"], ("--noise[2] 0.0057 rad",)),
    (["simulate", "{out}/ds", "--program", "{cell}/p.csv", "--noise", "0.0057"], ("noise 0.0057 rad",)),
    (["simulate-verification", "{out}/v.csv", "--truth", "{cell}/ds", "--joint-noise", "0.0057"],
     ("joint_noise 0.0057 rad", "in deg")),
    (["simulate-verification", "{out}/v.csv", "--truth", "{cell}/ds", "--marker-offset", "0,0,65"],
     ("marker_offset z 65 m", "in mm it would be 0.065 m")),
    (["simulate-verification", "{out}/v.csv", "--truth", "{cell}/ds", "--centre", "450,0,300"],
     ("centre x 450 m", "in mm")),
    (["simulate-verification", "{out}/v.csv", "--truth", "{cell}/ds", "--poses", "1000000000"], ("n_poses", "GB")),
    (["import-sockets", SOCKETS, "{out}/s", "--noise", "0.0057"], ("noise 0.0057 rad", "in deg")),
    (["solve", "{cell}/ds", "--prior", "a2=360:1e-3", "--json", "{out}/r.json"],
     ("prior on a2: value 360 m", "in mm it would be 0.36 m")),
    (["solve", "{cell}/ds", "--prior", "alpha2=90:1e-3", "--json", "{out}/r.json"], ("alpha2: value 90 rad", "in deg")),
    (["solve", "{cell}/ds", "--prior", "a2=0.36:1e-300", "--json", "{out}/r.json"], ("sigma 1e-300 m", "finer")),
])
def test_an_impossible_value_is_one_line_naming_the_unit_and_nothing_is_created(cell, tmp_path, capsys, argv,
                                                                                  needles):
    out = tmp_path / "out"
    out.mkdir()
    one_line_error(capsys, [a.replace("{cell}", str(cell)).replace("{out}", str(out)) for a in argv], *needles)
    assert list(out.iterdir()) == [] and list(tmp_path.iterdir()) == [out]


@pytest.mark.parametrize("edit", ["noise_sigma = 0.0057", "noise_sigma = 1e300", "noise_sigma = 1e-300"])
def test_a_joint_noise_no_encoder_has_is_refused_by_every_dataset_command(cell, tmp_path, capsys, edit):
    ds = Path(shutil.copytree(cell / "ds", tmp_path / "ds"))
    toml = ds / "experiment.toml"
    toml.write_text(re.sub(r"noise_sigma = .*", edit, toml.read_text()))
    for command in ("info", "solve", "identifiability"):
        one_line_error(capsys, [command, ds], "experiment.toml", "[joints] noise_sigma", "not a plausible joint noise")


@pytest.mark.parametrize("scale", [180.0 / math.pi, 1000.0])
def test_compensate_refuses_a_program_csv_in_degrees(cell, tmp_path, capsys, scale):
    """In degrees every joint leaves the robot's limits or every turn a joint makes; so does a program in mrad."""
    program = _in_degrees(cell / "p.csv", tmp_path / "p.csv", scale)
    out = tmp_path / "out.csv"
    one_line_error(capsys, ["compensate", program, cell / "r.json", out], "p.csv", "line ", "column 'q1'",
                   "a program CSV")
    assert not out.exists()


def test_compensate_refuses_a_small_program_in_degrees_by_the_joint_limits(cell, tmp_path, capsys):
    """Joints of a few degrees fit a turn, but one of them leaves its joint's limits: named, with the hint."""
    from dataclasses import replace

    from graphcal.program.program import load_program

    program = load_program(cell / "p.csv")
    small = replace(program, joints=np.clip(program.joints, -0.05, 0.05) + np.array([0, 0, 0, 0, 0.1, 0]))
    small.write_csv(tmp_path / "small.csv")
    _in_degrees(tmp_path / "small.csv", tmp_path / "deg.csv")
    one_line_error(capsys, ["compensate", tmp_path / "deg.csv", cell / "r.json", tmp_path / "out.csv"],
                   "deg.csv", "outside joint", "limits", "degrees", "a program CSV must be in rad")
    assert not (tmp_path / "out.csv").exists()


# ------------------------------------------------------------------ read-only outputs
@contextlib.contextmanager
def _read_only(directory: Path):
    """``directory`` made read-only for this process (root too: the immutable attribute), then restored."""
    os.chmod(directory, 0o555)
    immutable = os.geteuid() == 0
    try:
        if immutable and subprocess.run(["chattr", "+i", str(directory)], capture_output=True).returncode != 0:
            pytest.skip("cannot make a directory read-only for root here (no chattr +i)")
        try:
            (directory / "probe").mkdir()
        except OSError:
            pass
        else:
            pytest.skip("the directory is still writable")
        yield directory
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(directory)], capture_output=True)
        os.chmod(directory, 0o755)


@pytest.mark.parametrize("command", ["simulate", "simulate --overwrite", "batch", "batch into a read-only --out"])
def test_a_read_only_output_directory_is_one_line(cell, tmp_path, capsys, command):
    parent = tmp_path / "ro"
    parent.mkdir()
    if command == "simulate":
        argv, target = ["simulate", parent / "ds", "--poses", "20"], parent
    elif command == "simulate --overwrite":
        shutil.copytree(cell / "ds", parent / "ds")
        argv, target = ["simulate", parent / "ds", "--poses", "20", "--overwrite"], parent
    elif command == "batch":
        argv, target = ["batch", cell / "ds", "--out", parent / "b", "--jobs", "1"], parent
    else:
        (parent / "b").mkdir()
        argv, target = ["batch", cell / "ds", "--out", parent / "b", "--jobs", "1"], parent / "b"
    before = sorted(p.relative_to(parent) for p in parent.rglob("*"))
    with _read_only(target):
        line = one_line_error(capsys, argv, "not writable" if command != "batch" else "cannot make",
                              str(target))
    assert "Permission denied" in line or "Operation not permitted" in line, line
    assert sorted(p.relative_to(parent) for p in parent.rglob("*")) == before
