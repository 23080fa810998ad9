"""Every reader decodes through one helper and refuses bad shapes and values in one line (exit 2, never 3)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from graphcal.errors import GraphcalError, ModelError
from graphcal.program.options import ProgramError
from graphcal.robot.files import load_robot

from .helpers import one_line_error

ROOT = Path(__file__).resolve().parent
BUILTIN = ROOT.parent / "graphcal" / "robot" / "builtin"
URDF = ROOT / "data" / "mukca" / "urdf"
SOCKETS = ROOT / "data" / "mukca" / "panda_2"


@pytest.fixture(scope="module")
def program_files(tmp_path_factory):
    """A small IRB 140 program as CSV and as RAPID."""
    from graphcal.program.options import ProgramOptions, SpiralOptions
    from graphcal.program.passes import make_program

    root = tmp_path_factory.mktemp("program")
    program = make_program("irb140", (0.35, -0.3, 0.2), 0.25, ProgramOptions(spiral=SpiralOptions(spacing=0.08)))
    program.write_csv(root / "p.csv")
    (root / "p.mod").write_text(program.rapid())
    return root


def _latin1(path: Path, anchor: bytes, into: Path) -> tuple[Path, int]:
    """A copy of ``path`` with a Latin-1 'é' comment after the first ``anchor``; returns it and the é's byte offset."""
    data = path.read_bytes()
    at = data.index(anchor) + len(anchor)
    into.write_bytes(data[:at] + b" \xe9" + data[at:])
    return into, at + 1


def test_decode_names_the_file_line_column_and_byte_offset():
    from graphcal.io import decode_utf8

    with pytest.raises(ModelError, match=r"^x\.toml: not a UTF-8 text file: byte 0xe9 at line 2, column 3 "
                                         r"\(byte offset 6\)$"):
        decode_utf8(b"a=1\n# \xe9\n", "x.toml", ModelError)
    # a byte-order mark is dropped, and counted in the offset
    assert decode_utf8(b"\xef\xbb\xbfa=1\n", "x") == "a=1\n"
    with pytest.raises(GraphcalError, match=r"byte 0xff at line 1, column 1 \(byte offset 3\)"):
        decode_utf8(b"\xef\xbb\xbf\xff", "x")


@pytest.mark.parametrize("reader", ["robot TOML", "URDF", "program CSV", "tracker CSV", "socket CSV"])
def test_a_latin1_byte_in_any_reader_is_one_line_with_its_byte_offset(tmp_path, capsys, program_files, reader):
    """A Latin-1 'é' in a comment or a cell is exit 2, naming the file and the byte, never an internal error."""
    if reader == "robot TOML":
        bad, offset = _latin1(BUILTIN / "irb140.toml", b"\n#", tmp_path / "arm.toml")
        argv = ["verify", bad, tmp_path / "m.csv"]
    elif reader == "URDF":
        bad, offset = _latin1(URDF / "panda.urdf", b"<!--", tmp_path / "arm.urdf")
        argv = ["verify", bad, tmp_path / "m.csv"]
    elif reader == "program CSV":
        bad, offset = _latin1(program_files / "p.csv", b"# graphcal", tmp_path / "p.csv")
        argv = ["plan", bad]
    elif reader == "tracker CSV":
        bad, offset = tmp_path / "t.csv", len(b"px,py,pz\n0.1,")
        bad.write_bytes(b"px,py,pz\n0.1,\xe9,0.3\n")
        argv = ["rod-check", bad]
    else:
        recordings = Path(shutil.copytree(SOCKETS, tmp_path / "rec"))
        bad = recordings / "high" / "hole_0.csv"
        bad.write_bytes(b"\xe9" + bad.read_bytes())
        offset = 0
        argv = ["import-sockets", recordings, tmp_path / "out"]
    one_line_error(capsys, argv, bad.name, "not a UTF-8 text file", "byte 0xe9", f"byte offset {offset}")
    assert not (tmp_path / "out").exists()


def test_a_latin1_byte_in_a_rapid_comment_is_one_line(tmp_path, capsys, program_files, result_json):
    bad, offset = _latin1(program_files / "p.mod", b"! Double", tmp_path / "p.mod")
    one_line_error(capsys, ["compensate", bad, result_json, tmp_path / "out.mod"], "p.mod", "byte 0xe9",
                   f"byte offset {offset}")
    assert not (tmp_path / "out.mod").exists()


@pytest.fixture(scope="module")
def result_json(tmp_path_factory):
    """A solve result of a small simulated IRB 140 dataset."""
    from graphcal.cli import main

    root = tmp_path_factory.mktemp("result")
    assert main(["simulate", str(root / "ds"), "--poses", "120", "--seed", "3"]) == 0
    assert main(["solve", str(root / "ds"), "--json", str(root / "r.json")]) == 0
    return root / "r.json"


# ------------------------------------------------------------------ robot TOML shapes and values
def _irb140(edit) -> str:
    return edit((BUILTIN / "irb140.toml").read_text())


def _first_joint(text: str, old: str, new: str) -> str:
    start = text.index("[[joint]]")
    return text[:start] + text[start:].replace(old, new, 1)


@pytest.mark.parametrize(("edit", "needles"), [
    (lambda t: "joint = 3\n" + t.replace("[[joint]]", "[[other]]"), ("no [[joint]] tables",)),
    (lambda t: t.replace("[[joint]]", "joint = [1, 2]\n[[other]]"), ("joint 1 must be a [[joint]] table", "1")),
    (lambda t: _first_joint(t, "limits_deg = [-170, 170]", "limits_deg = 5"),
     ("joint 1 'limits_deg'", "[lower, upper]")),
    (lambda t: _first_joint(t, "limits_deg = [-170, 170]", "limits_deg = [1, 2, 3]"), ("[lower, upper]",)),
    (lambda t: _first_joint(t, "d = 0.352", "d = 1" + "0" * 400), ("joint 1 'd'", "integer of 401 digits")),
    (lambda t: _first_joint(t, "d = 0.352", "d = 1" + "0" * 5000), ("integer too long",)),
    (lambda t: _first_joint(t, "d = 0.352", "d = 1e300"), ("joint 1 'd' 1e+300 m", "not a plausible length")),
    (lambda t: _first_joint(t, "d = 0.352", "d = 352"), ("joint 1 'd' 352 m", "in mm it would be 0.352 m")),
    (lambda t: _first_joint(t, "d = 0.352", "d = {x = 1}"), ("joint 1 'd' must be a number", "{'x': 1}")),
    (lambda t: _first_joint(t, "limits_deg = [-170, 170]", "limits = [-180, 180]"),
     ("joint 1 lower limit -180 rad", "in deg it would be -3.14159 rad")),
    (lambda t: _first_joint(t, "alpha_deg = -90", "alpha = -90"), ("joint 1 'alpha' -90 rad", "in deg")),
    (lambda t: t.replace("tool = [", "tool = [[0.0], "), ("'tool'",)),
])
def test_a_robot_toml_of_a_wrong_shape_or_value_is_one_line(tmp_path, capsys, edit, needles):
    path = tmp_path / "arm.toml"
    text = _irb140(edit)
    assert text != (BUILTIN / "irb140.toml").read_text()
    path.write_text(text)
    with pytest.raises(ModelError, match="arm.toml") as caught:
        load_robot(str(path))
    for needle in needles:
        assert needle in str(caught.value), str(caught.value)
    one_line_error(capsys, ["verify", path, tmp_path / "m.csv"], "arm.toml", *needles)


def test_the_builtin_robots_are_plausible():
    from graphcal.robot.files import builtin_robots

    for name in builtin_robots():
        load_robot(name)
    load_robot(str(URDF / "panda.urdf"), tip="panda_link8")


# ------------------------------------------------------------------ program CSV values
@pytest.mark.parametrize(("old", "new", "needles"), [
    (",0\n", ",1" + "0" * 30 + "\n", ("must be integers",)),
    ("# rod_length = 0.25", "# rod_length = 250", ("rod_length 250 m", "in mm it would be 0.25 m")),
    ("# fixture = 0.35, -0.3, 0.2", "# fixture = 350, -300, 200", ("fixture x 350 m", "in mm it would be 0.35 m")),
])
def test_a_program_csv_of_a_wrong_value_is_one_line(tmp_path, capsys, program_files, old, new, needles):
    from graphcal.program.program import load_program

    text = (program_files / "p.csv").read_text()
    assert old in text
    path = tmp_path / "p.csv"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(ProgramError) as caught:
        load_program(path)
    for needle in needles:
        assert needle in str(caught.value), str(caught.value)
    one_line_error(capsys, ["plan", path], "p.csv", *needles)


def test_a_batch_summary_that_is_not_utf8_is_one_line(tmp_path, capsys):
    (tmp_path / "summary.csv").write_bytes(b"dataset,status\nr\xe9bot,ok\n")
    one_line_error(capsys, ["fleet", tmp_path], "summary.csv", "byte 0xe9 at line 2, column 2", "byte offset 16")


def test_a_truth_json_with_an_integer_beyond_a_float_is_one_line(tmp_path, capsys, result_json):
    import json

    ds = Path(shutil.copytree(result_json.parent / "ds", tmp_path / "ds"))
    truth = json.loads((ds / "truth.json").read_text())
    truth["model"]["joints"][1]["a"] = 10**400
    (ds / "truth.json").write_text(json.dumps(truth))
    one_line_error(capsys, ["simulate-verification", tmp_path / "m.csv", "--truth", ds], "truth.json",
                   "joint 2 'a' must be a finite number")
    assert not (tmp_path / "m.csv").exists()


def test_a_truth_json_dh_table_of_a_wrong_shape_is_one_line(tmp_path, capsys, result_json):
    import json

    ds = Path(shutil.copytree(result_json.parent / "ds", tmp_path / "ds"))
    truth = json.loads((ds / "truth.json").read_text())
    del truth["model"]
    truth["dh"] = [[0.07, 1.0], [0.36]]  # ragged: not a 6x4 table
    (ds / "truth.json").write_text(json.dumps(truth))
    one_line_error(capsys, ["simulate-verification", tmp_path / "m.csv", "--truth", ds], "truth.json",
                   "'dh' must be a 6x4 table")
    assert not (tmp_path / "m.csv").exists()
