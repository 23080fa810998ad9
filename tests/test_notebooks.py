"""Every notebook in notebooks/ runs top to bottom in a real kernel, each in under a minute of CPU time."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))

#: Seconds a cell may run before the test fails it: a guard against a hang only (cells not marked long take
#: about 1 s or less on an idle 2-core machine, so a loaded machine stays far inside it).
CELL_TIMEOUT = 120
#: The same for a cell marked long (metadata ``"graphcal": {"long": true}``, notebooks/build_notebooks.py's
#: ``Long``): those compute for seconds (planning's set-up search for about 15 s on an idle 2-core machine).
LONG_CELL_TIMEOUT = 600
#: CPU seconds of the kernel (its threads and the processes it waited for) a notebook may use. CPU time, not
#: wall time, so that the budget holds on a loaded machine.
CPU_BUDGET = 60.0
#: A last cell the test runs after the notebook's: the kernel's CPU seconds so far.
CPU_CELL = ("import resource as _r\n"
            "print(sum(getattr(_r.getrusage(w), f) for w in (_r.RUSAGE_SELF, _r.RUSAGE_CHILDREN)"
            " for f in ('ru_utime', 'ru_stime')))")


def cell_timeout(cell) -> int:
    """The timeout of one cell, s: :data:`LONG_CELL_TIMEOUT` for a cell marked long, else :data:`CELL_TIMEOUT`."""
    return LONG_CELL_TIMEOUT if cell.metadata.get("graphcal", {}).get("long") else CELL_TIMEOUT


def test_notebooks_exist():
    names = {p.stem for p in NOTEBOOKS}
    assert {"quickstart", "identifiability", "dynamics", "scale", "verification", "sockets"} <= names


def test_cell_timeouts_follow_the_marks():
    planning = nbformat.read(next(p for p in NOTEBOOKS if p.stem == "planning"), as_version=4)
    timeouts = {cell_timeout(c) for c in planning.cells if c.cell_type == "code"}
    assert timeouts == {CELL_TIMEOUT, LONG_CELL_TIMEOUT}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_clean(path, tmp_path):
    book = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in book.cells if c.cell_type == "code"), "store notebooks without outputs"
    book.cells.append(nbformat.v4.new_code_cell(CPU_CELL))
    NotebookClient(book, timeout_func=cell_timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in book.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    cpu = float(book.cells[-1].outputs[0]["text"])
    print(f"{path.stem}: {cpu:.1f} CPU s")
    assert cpu < CPU_BUDGET, f"{path.name} used {cpu:.1f} CPU s"
