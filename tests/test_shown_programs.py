"""Every program the README's commands and the notebooks write checks clean in the default cell.

The ``graphcal program`` and ``graphcal setup`` commands of the README and the docs' pages run as a user
copies them (the outputs moved into a temporary directory), then ``graphcal check-program`` reads what they
wrote. The README's
``setup`` search is the slow one here (its 400 poses over the whole box, about 45 s of CPU); it runs once.
The notebooks' programs are planned with the notebooks' own calls.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from graphcal.cli import main
from graphcal.program.collision import check_program

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: the sub-commands whose README commands write a program
PROGRAM_COMMANDS = ("program", "setup")
#: how a command prints a pass's smallest clearance
CLEARANCE_LINE = re.compile(r"pass \d+: smallest clearance -?\d+\.\d mm \(")


def shown_program_commands(page: Path) -> list[list[str]]:
    """The complete ``graphcal program`` / ``graphcal setup`` command lines in a page's shell blocks (not the
    synopses with ``[...]`` options or placeholders), each as argv without ``graphcal``."""
    text = page.read_text(encoding="utf-8")
    commands = []
    for block in re.findall(r"^[ \t]*```sh\n(.*?)^[ \t]*```", text, flags=re.S | re.M):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.strip()
            if not line.startswith(tuple(f"graphcal {c} " for c in PROGRAM_COMMANDS)):
                continue
            words = shlex.split(line.split("#", 1)[0])
            if not any("[" in w or w == "..." for w in words):
                commands.append(words[1:])
    return commands


#: the pages whose program commands are run: the README and the guide's pages
PAGES = [README, *sorted((ROOT / "docs").rglob("*.md"))]
SHOWN = [(page, argv) for page in PAGES for argv in shown_program_commands(page)]


def test_the_readme_shows_a_command_of_each_kind():
    assert sorted({argv[0] for argv in shown_program_commands(README)}) == sorted(PROGRAM_COMMANDS)


def _outputs_into(argv: list[str], folder: Path) -> tuple[list[str], list[Path]]:
    """``argv`` with every file it writes (the value of --csv, --rapid, --plot, --json) moved into ``folder``;
    and the CSVs."""
    out, csvs = list(argv), []
    for k, word in enumerate(out[:-1]):
        if word in ("--csv", "--rapid", "--plot", "--json"):
            out[k + 1] = str(folder / Path(out[k + 1]).name)
            if word == "--csv":
                csvs.append(Path(out[k + 1]))
    if not csvs and out[0] == "program":  # a command shown for its RAPID or URScript: the same program as a CSV
        csvs.append(folder / "program.csv")
        out += ["--csv", str(csvs[0])]
    return out, csvs


@pytest.mark.parametrize(("page", "argv"), SHOWN,
                         ids=[f"{page.relative_to(ROOT)}:{argv[0]}:{k}" for k, (page, argv) in enumerate(SHOWN)])
def test_a_shown_command_writes_a_program_that_checks_clean(page, argv, tmp_path, capsys):
    run, csvs = _outputs_into(argv, tmp_path)
    if argv[0] == "setup":
        run += ["--json", str(tmp_path / "search.json")]
    assert csvs, f"{page.name}: the command writes no program CSV"
    assert main(run) == 0
    printed = capsys.readouterr().out
    assert "collisions: none" in printed and CLEARANCE_LINE.search(printed)
    for csv in csvs:
        assert main(["check-program", str(csv)]) == 0  # the robot, fixture and rod from the CSV's '#' lines
        checked = capsys.readouterr().out
        assert "collisions: none" in checked
        shown = [line.strip() for line in checked.splitlines() if "smallest clearance" in line]
        assert shown and all(line in printed for line in shown)  # the command printed the same clearances
        assert all(float(line.split("clearance ")[1].split(" mm")[0]) >= 0.0 for line in shown)
    if argv[0] == "setup":
        checks = json.loads((tmp_path / "search.json").read_text())["collision_checks"]
        assert [c["clean"] for c in checks] == [True] * len(csvs)
        assert all(c["clearance"] >= 0.0 and not c["collisions"] for c in checks)


def test_the_readme_shows_the_clearance_line_next_to_the_example():
    text = README.read_text(encoding="utf-8")
    usage = text.index("graphcal setup --robot irb140 --box")
    block_end = text.index("```", usage)
    shown = text[block_end:block_end + 1500]
    assert CLEARANCE_LINE.search(shown), "the README shows no clearance line after the usage block"


#: the notebooks' calls that build a program, with how often each notebook makes them; a new one needs a
#: check below
NOTEBOOK_CALLS = {"planning": {"make_program(": 2, "search_setup(": 1},
                  "programs": {"first_complete_program(": 1, "make_program(": 1, "table_4_2(": 1}}


def _notebook_code(name: str) -> str:
    book = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text(encoding="utf-8"))
    return "\n".join("".join(c["source"]) for c in book["cells"] if c["cell_type"] == "code")


def test_the_notebooks_build_the_programs_checked_here():
    calls = ("make_program(", "first_complete_program(", "search_setup(", "table_4_2(", "plan_program(",
             "scattered_choice(", "scatter_program(")
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        code = _notebook_code(path.stem)
        found = {c: len(re.findall(rf"(?<![\w.]){re.escape(c)}", code)) for c in calls}
        assert {c: n for c, n in found.items() if n} == NOTEBOOK_CALLS.get(path.stem, {}), path.name


def test_the_notebooks_spiral_programs_check_clean():
    from dataclasses import replace

    from graphcal import ProgramOptions, load_robot, make_program
    from graphcal.program.passes import first_complete_program
    from graphcal.robot.geometry import default_fixture_candidates, default_setup
    from graphcal.studies.table42 import table42_programs

    model = load_robot("irb140")
    _, rod = default_setup(model)
    first, _ = first_complete_program(model, default_fixture_candidates(model), rod, robot="irb140")
    programs = {  # programs.ipynb
        "programs: the default centre": first,
        "programs: the other side": make_program("irb140", (0.30, 0.30, 0.30), rod),
        **{f"programs: table 4.2 fixture {k}": p for k, p in enumerate(table42_programs())},  # with its tool
    }
    fixture = (0.35, -0.3, 0.2)  # planning.ipynb
    programs["planning: one wrist"] = make_program("irb140", fixture, 0.25)
    programs["planning: both wrists"] = make_program("irb140", fixture, 0.25, replace(
        ProgramOptions(wrist="both"), spiral=replace(ProgramOptions().spiral, spacing=0.03)))
    for name, program in programs.items():
        check = check_program(program)
        assert check.clean and check.clearance >= 0.0, (name, check.report())


def test_the_planning_notebooks_search_checks_clean():
    """planning.ipynb's search, as the notebook calls it: its result's check and check_program's agree."""
    from graphcal import search_setup

    code = _notebook_code("planning")
    call = 'search_setup("irb140", ((0.25, -0.35, 0.2), (0.3, -0.3, 0.2)), rod, 300, steps=2, turns=(0.0,), refine=0,'
    assert call in code and "scatter_draws=50_000" in code
    found = search_setup("irb140", ((0.25, -0.35, 0.2), (0.3, -0.3, 0.2)), 0.25, 300, steps=2, turns=(0.0,),
                         refine=0, scatter_draws=50_000)
    check = check_program(found.programs[0])
    assert check.clean, check.report()
    assert found.clean and len(found.checks) == len(found.programs) == 1
    assert check.clearance == pytest.approx(found.checks[0].clearance, abs=1e-12)
