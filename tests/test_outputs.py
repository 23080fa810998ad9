"""The output policy (issue 15, items 1 and 3): outputs are checked before any work and written as one set.

No output may overwrite a file the command reads, two flags may not name one
file, generated files are not replaced without --overwrite, and an output that
cannot be written (a directory, an unwritable place) is one line and exit 2
before anything is computed or written.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest

from graphcal.cli import main
from graphcal.data.dataset import resolve_dataset

from .helpers import one_line_error

#: A place no one can create a file in, root included.
UNWRITABLE = Path("/proc/self")


def _digest(root: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.iterdir()) if p.is_file()}


@pytest.fixture()
def ds(tmp_path: Path) -> Path:
    return Path(shutil.copytree(resolve_dataset("irb140_table52"), tmp_path / "ds"))


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset dir, result JSON) of the bundled dataset."""
    root = tmp_path_factory.mktemp("solved")
    ds = Path(shutil.copytree(resolve_dataset("irb140_table52"), root / "ds"))
    assert main(["solve", str(ds), "--json", str(root / "r.json")]) == 0
    return ds, root / "r.json"


@pytest.mark.parametrize("target", ["poses.csv", "experiment.toml"])
@pytest.mark.parametrize("flag", ["--json", "--report"])
def test_solve_refuses_to_overwrite_its_dataset(ds, capsys, flag, target):
    before = _digest(ds)
    one_line_error(capsys, ["solve", ds, flag, ds / target], flag, "reads")
    assert _digest(ds) == before


def test_other_commands_refuse_to_overwrite_their_inputs(solved, tmp_path, capsys):
    ds, result = solved
    copy = tmp_path / "r.json"
    shutil.copy(result, copy)
    before = copy.read_bytes()
    one_line_error(capsys, ["export", copy, "--toml", copy], "--toml", "reads")
    one_line_error(capsys, ["report", copy, "--html", copy], "--html", "reads")
    assert copy.read_bytes() == before

    assert main(["simulate-clamping", str(tmp_path / "c.csv")]) == 0
    assert main(["simulate-friction", str(tmp_path / "f.csv")]) == 0
    capsys.readouterr()
    for argv, flag in ((["clamping", tmp_path / "c.csv", "--toml", tmp_path / "c.csv"], "--toml"),
                       (["friction", tmp_path / "f.csv", "--plot", tmp_path / "f.csv"], "--plot"),
                       (["friction", tmp_path / "f.csv", "--json", tmp_path / "f.csv"], "--json")):
        data = Path(argv[1]).read_bytes()
        one_line_error(capsys, argv, flag, "reads")
        assert Path(argv[1]).read_bytes() == data


def test_verify_refuses_to_overwrite_its_measurements(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "sim"), "--poses", "120", "--seed", "3"]) == 0
    assert main(["solve", str(tmp_path / "sim"), "--json", str(tmp_path / "r.json")]) == 0
    assert main(["simulate-verification", str(tmp_path / "m.csv"), "--truth", str(tmp_path / "sim")]) == 0
    capsys.readouterr()
    data = (tmp_path / "m.csv").read_bytes()
    one_line_error(capsys, ["verify", tmp_path / "r.json", tmp_path / "m.csv", "--json", tmp_path / "m.csv"], "--json",
                   "reads")
    assert (tmp_path / "m.csv").read_bytes() == data
    # a simulated file is not replaced without --overwrite; with it, it is
    one_line_error(capsys, ["simulate-verification", tmp_path / "m.csv", "--truth", tmp_path / "sim"], "exists",
                   "--overwrite")
    assert (tmp_path / "m.csv").read_bytes() == data
    assert main(["simulate-verification", str(tmp_path / "m.csv"), "--truth", str(tmp_path / "sim"),
                 "--seed", "9", "--overwrite"]) == 0
    assert (tmp_path / "m.csv").read_bytes() != data


@pytest.mark.parametrize("command", ["simulate-clamping", "simulate-friction"])
def test_simulated_dynamics_files_are_not_replaced_without_overwrite(tmp_path, capsys, command):
    out = tmp_path / "x.csv"
    out.write_text("mine\n")
    one_line_error(capsys, [command, out], "exists", "--overwrite")
    assert out.read_text() == "mine\n"
    assert main([command, str(out), "--overwrite"]) == 0
    assert out.read_text() != "mine\n"


def test_two_outputs_with_one_name_areone_line_error(ds, tmp_path, capsys):
    x = tmp_path / "x"
    one_line_error(capsys, ["solve", ds, "--json", x, "--report", x], "--json and --report name the same file")
    one_line_error(capsys, ["program", "--rapid", x, "--csv", x], "--rapid and --csv name the same file")
    one_line_error(capsys, ["crossval", ds, "--json", x, "--plot", x], "--json and --plot name the same file")
    assert not x.exists()


def test_an_output_that_is_a_directory_is_refused_before_any_work(ds, tmp_path, capsys):
    (tmp_path / "d").mkdir()
    one_line_error(capsys, ["solve", ds, "--json", tmp_path / "d"], "--json is a directory")
    one_line_error(capsys, ["export", tmp_path / "no.json", "--urdf", tmp_path / "d"], "--urdf is a directory")


def test_an_unwritable_output_is_one_line_and_nothing_is_written(ds, tmp_path, capsys):
    good = tmp_path / "good.json"
    line = one_line_error(capsys, ["solve", ds, "--json", good, "--report", UNWRITABLE / "r.md"], "--report",
                          "not writable")
    assert "internal error" not in line
    assert not good.exists()
    one_line_error(capsys, ["simulate-clamping", UNWRITABLE / "c.csv"], "not writable")
    one_line_error(capsys, ["program", "--csv", tmp_path / "p.csv", "--plot", UNWRITABLE / "p.png"], "--plot",
                   "not writable")
    assert not (tmp_path / "p.csv").exists()


def test_write_outputs_is_all_or_none(tmp_path):
    from graphcal.errors import GraphcalError
    from graphcal.io import write_outputs

    keep = tmp_path / "keep.txt"
    keep.write_text("old\n")
    with pytest.raises(GraphcalError, match="cannot write it"):
        write_outputs({tmp_path / "new.txt": "new\n", keep: "replaced\n", UNWRITABLE / "x.txt": "x"})
    assert not (tmp_path / "new.txt").exists()
    assert keep.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]  # no temporary file left behind
    assert write_outputs({tmp_path / "new.txt": "new\n", keep: b"replaced\n"}) == [tmp_path / "new.txt", keep]
    assert keep.read_text() == "replaced\n" and (tmp_path / "new.txt").read_text() == "new\n"


def test_a_failed_rename_puts_the_set_back(tmp_path):
    """The second rename fails (a directory stands where the file goes): the first file is restored."""
    from graphcal.errors import GraphcalError
    from graphcal.io import write_outputs

    keep, fresh, blocker = tmp_path / "keep.txt", tmp_path / "fresh.txt", tmp_path / "blocked"
    keep.write_text("old\n")
    (blocker / "inside").mkdir(parents=True)
    with pytest.raises(GraphcalError, match="blocked: cannot write it"):
        write_outputs({keep: "replaced\n", fresh: "new\n", blocker: "x"})
    assert keep.read_text() == "old\n"
    assert not fresh.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocked", "keep.txt"]  # no .tmp or .old left


def test_every_written_file_is_named_on_stdout(solved, tmp_path, capsys):
    """'wrote FILE' for each output of solve, report and crossval (issue 15: "wrote FILE" lines)."""
    ds, _ = solved
    runs = [
        (["solve", ds, "--json", tmp_path / "r.json", "--report", tmp_path / "r.md"], ["r.json", "r.md"], 0),
        (["identifiability", ds, "--json", tmp_path / "i.json"], ["i.json"], 0),
        (["report", ds, "--markdown", tmp_path / "rep.md"], ["rep.md", "rep_sphere.png"], 0),
    ]
    for argv, names, code in runs:
        assert main([str(a) for a in argv]) == code
        out = capsys.readouterr().out.splitlines()
        wrote = [line for line in out if line.startswith("wrote ")]
        for name in names:
            assert any(line.split(":")[0] == f"wrote {tmp_path / name}" for line in wrote), (name, wrote)
            assert (tmp_path / name).is_file()


def test_result_json_carries_its_provenance_outside_the_deterministic_part(solved, tmp_path, capsys, monkeypatch):
    """Version, command line and time in the result JSON's last key; every other byte depends only on the input."""
    import json

    from graphcal import __version__

    ds, _ = solved
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1767225600")  # 2026-01-01T00:00:00Z
    argv = ["solve", str(ds), "--json", str(tmp_path / "a.json")]
    assert main(argv) == 0
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    assert main(["solve", str(ds), "--json", str(tmp_path / "b.json")]) == 0
    capsys.readouterr()
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert list(a)[-1] == "provenance"
    assert a["provenance"]["graphcal"] == __version__
    assert a["provenance"]["command"] == "graphcal " + " ".join(argv)
    assert a["provenance"]["created"] == "2026-01-01T00:00:00Z"
    assert b["provenance"]["created"] != a["provenance"]["created"]
    a.pop("provenance"), b.pop("provenance")
    assert json.dumps(a) == json.dumps(b)


def test_a_result_is_reported_from_another_directory(solved, tmp_path, capsys, monkeypatch):
    """The result records its dataset by absolute path: ``report RESULT.json`` works from anywhere (item 11)."""
    ds, _ = solved
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(ds.parent)
    assert main(["solve", ds.name, "--json", str(work / "r.json")]) == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["report", str(work / "r.json"), "--markdown", "rep.md"]) == 0
    assert (elsewhere / "rep.md").is_file()
    capsys.readouterr()


def test_markdown_image_links_survive_spaces_in_the_file_name(solved, tmp_path, capsys):
    """A report saved as 'my report.md' links its PNGs so that Markdown finds them (item 11)."""
    import re
    from urllib.parse import unquote

    _, result = solved
    out = tmp_path / "my report (v2).md"
    assert main(["report", str(result), "--markdown", str(out)]) == 0
    capsys.readouterr()
    links = re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", out.read_text())
    assert len(links) >= 4
    for link in links:
        assert (tmp_path / unquote(link)).is_file(), link


@pytest.mark.parametrize("epoch", ["99999999999999", "\u00b2", "soon"])
def test_a_bad_source_date_epoch_is_one_line_before_any_work(ds, tmp_path, capsys, monkeypatch, epoch):
    """SOURCE_DATE_EPOCH that is no Unix time: exit 2 with one line naming it, nothing written (no exit 3 at the
    end)."""
    monkeypatch.setenv("SOURCE_DATE_EPOCH", epoch)
    one_line_error(capsys, ["solve", ds, "--json", tmp_path / "r.json"], "SOURCE_DATE_EPOCH", "not a Unix time")
    assert not (tmp_path / "r.json").exists()


def test_program_and_fleet_refuse_to_overwrite_what_they_read(tmp_path, capsys):
    """program --robot FILE.toml and fleet DIR read files too: an output may not name one of them."""
    from importlib import resources

    robot = tmp_path / "arm.toml"
    text = resources.files("graphcal.robot.builtin").joinpath("irb140.toml").read_text()
    robot.write_text(text)
    one_line_error(capsys, ["program", "--robot", robot, "--fixture", "0.35,-0.3,0.2", "--csv", robot],
                   "--csv names a file this command reads")
    assert robot.read_text() == text
    out = tmp_path / "batch"
    assert main(["batch", "irb140_table52", "--out", str(out)]) == 0
    capsys.readouterr()
    for target in ("summary.csv", "irb140_table52.json"):
        before = (out / target).read_bytes()
        one_line_error(capsys, ["fleet", out, "--html", out / target], "--html names a file this command reads")
        assert (out / target).read_bytes() == before


def test_an_output_may_not_replace_the_robot_toml_a_dataset_names(tmp_path, capsys):
    """The robot TOML a dataset's experiment.toml names is an input of solve too (simulate copies it there)."""
    from importlib import resources

    robot = tmp_path / "arm.toml"
    robot.write_text(resources.files("graphcal.robot.builtin").joinpath("irb140.toml").read_text())
    assert main(["simulate", str(tmp_path / "ds"), "--robot", str(robot), "--poses", "60"]) == 0
    capsys.readouterr()
    copied = tmp_path / "ds" / "arm.toml"
    before = copied.read_bytes()
    one_line_error(capsys, ["solve", tmp_path / "ds", "--json", copied], "--json names a file this command reads")
    assert copied.read_bytes() == before
