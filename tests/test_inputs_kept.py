"""``--overwrite`` replaces outputs only: no command deletes a file or directory it was given to read.

One test per command that takes ``--overwrite``; each compares every input byte for byte before and after.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import shutil
from pathlib import Path

import pytest

from graphcal.cli import main

from .helpers import one_line_error

BUILTIN = importlib.resources.files("graphcal.robot.builtin")
RECORDINGS = Path(__file__).resolve().parent / "data" / "mukca" / "panda_2"  # vendored, MIT (data/mukca/LICENSE)


def _digest(root: Path) -> dict[str, str]:
    """Every file under ``root`` (or ``root`` itself) with its SHA-256."""
    files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


@pytest.fixture
def recordings(tmp_path) -> Path:
    return Path(shutil.copytree(RECORDINGS, tmp_path / "sockets"))


@pytest.mark.parametrize("where", ["same", "placement", "inside"])
def test_import_sockets_never_replaces_its_recordings(recordings, where, capsys):
    placement = sorted(p for p in recordings.iterdir() if p.is_dir())[0]
    outdir = {"same": recordings, "placement": placement, "inside": recordings / "dataset"}[where]
    before = _digest(recordings)
    relation = {"same": "is the input", "placement": "lies inside the input", "inside": "lies inside the input"}
    one_line_error(capsys, ["import-sockets", recordings, outdir, "--robot", "panda", "--overwrite"],
                   relation[where], "would delete what the command reads")
    assert _digest(recordings) == before
    assert not (recordings / "dataset").exists()


def test_import_sockets_replaces_only_a_dataset(recordings, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("a user's file\n")
    one_line_error(capsys, ["import-sockets", recordings, mine, "--robot", "panda", "--overwrite"],
                   "holds no experiment.toml", "not an output of this command")
    assert (mine / "notes.txt").read_text() == "a user's file\n"
    assert main(["import-sockets", str(recordings), str(tmp_path / "ds"), "--robot", "panda"]) == 0
    assert main(["import-sockets", str(recordings), str(tmp_path / "ds"), "--robot", "panda", "--overwrite"]) == 0


def test_simulate_never_replaces_its_own_program(tmp_path, capsys):
    work = tmp_path / "work"
    work.mkdir()
    program = work / "p.csv"
    assert main(["program", "--robot", "irb140", "--fixture", "0.35,-0.3,0.2", "--rod-length", "0.25",
                 "--record-all", "--wrist", "one", "--csv", str(program)]) == 0
    (work / "experiment.toml").write_text("robot = 'irb140'\n")  # it even looks like a dataset
    before = _digest(work)
    capsys.readouterr()
    one_line_error(capsys, ["simulate", work, "--program", program, "--overwrite"],
                   "holds the input", "p.csv")
    assert _digest(work) == before
    assert main(["simulate", str(work / "sub"), "--program", str(program)]) == 0  # beside it: allowed
    assert _digest(program) == {str(program): before[str(program)]}


def test_simulate_never_replaces_its_robot_file(tmp_path, capsys):
    out = tmp_path / "ds"
    out.mkdir()
    robot = out / "robot.toml"
    robot.write_text(BUILTIN.joinpath("irb140.toml").read_text())
    (out / "experiment.toml").write_text("robot = 'robot.toml'\n")
    before = _digest(out)
    one_line_error(capsys, ["simulate", out, "--robot", robot, "--poses", "30", "--overwrite"],
                   "holds the input", "robot.toml")
    assert _digest(out) == before


def test_simulate_replaces_only_a_dataset(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.pdf").write_bytes(b"%PDF")
    one_line_error(capsys, ["simulate", mine, "--poses", "30", "--overwrite"], "holds no experiment.toml")
    assert (mine / "thesis.pdf").read_bytes() == b"%PDF"
    assert main(["simulate", str(tmp_path / "ds"), "--poses", "30"]) == 0
    assert main(["simulate", str(tmp_path / "ds"), "--poses", "40", "--overwrite"]) == 0


def test_simulate_verification_never_replaces_the_truth(tmp_path, capsys):
    ds = tmp_path / "ds"
    assert main(["simulate", str(ds), "--poses", "60", "--seed", "2"]) == 0
    before = _digest(ds)
    capsys.readouterr()
    one_line_error(capsys, ["simulate-verification", ds / "truth.json", "--truth", ds, "--overwrite"],
                   "names a file this command reads")
    one_line_error(capsys, ["simulate-verification", ds / "truth_poses.csv", "--truth", ds, "--overwrite"],
                   "names a file this command reads")
    assert _digest(ds) == before


def test_simulate_clamping_never_replaces_its_robot_file(tmp_path, capsys):
    robot = tmp_path / "irb140.toml"
    robot.write_text(BUILTIN.joinpath("irb140.toml").read_text())
    before = _digest(robot)
    one_line_error(capsys, ["simulate-clamping", robot, "--robot", robot, "--overwrite"],
                   "names a file this command reads")
    assert _digest(robot) == before


def test_simulate_friction_never_replaces_a_directory(tmp_path, capsys):
    folder = tmp_path / "runs"
    folder.mkdir()
    (folder / "a.csv").write_text("x\n")
    one_line_error(capsys, ["simulate-friction", folder, "--overwrite"], "is a directory")
    assert (folder / "a.csv").read_text() == "x\n"


def test_a_symlinked_output_directory_is_not_replaced(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "real"), "--poses", "30"]) == 0
    (tmp_path / "link").symlink_to(tmp_path / "real", target_is_directory=True)
    before = _digest(tmp_path / "real")
    capsys.readouterr()
    one_line_error(capsys, ["simulate", tmp_path / "link", "--poses", "30", "--overwrite"], "symbolic link")
    assert _digest(tmp_path / "real") == before


def test_the_library_refuses_too(recordings, tmp_path):
    from graphcal.data.sockets import import_sockets
    from graphcal.errors import GraphcalError

    before = _digest(recordings)
    with pytest.raises(GraphcalError, match="is the input"):
        import_sockets(recordings, recordings, overwrite=True)
    assert _digest(recordings) == before


@pytest.mark.parametrize("command", ["program", "setup"])
def test_program_and_setup_never_write_over_their_cell_file(tmp_path, capsys, command):
    cell = tmp_path / "cell.toml"
    cell.write_text("floor = 0.0\n")
    before = cell.read_bytes()
    argv = (["program", "--fixture", "0.35,-0.3,0.2"] if command == "program"
            else ["setup", "--box", "0.25,-0.35,0.1,0.5,0.35,0.3"])
    one_line_error(capsys, [*argv, "--robot", "irb140", "--rod-length", "0.25", "--cell", str(cell),
                            "--csv", str(cell)], str(cell))
    assert cell.read_bytes() == before
