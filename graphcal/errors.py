"""The graphcal error family.

Every error a user can cause (a malformed file, an unknown robot, a
rank-deficient problem the user asked to solve) is a :class:`GraphcalError`
with a one-line message that says what is wrong, where (file, row, column)
and, where it helps, how to fix it. The command line prints that line and
exits non-zero; it never shows a traceback for these.
"""

from __future__ import annotations

from pathlib import Path


class GraphcalError(Exception):
    """Base of every error graphcal raises on purpose."""

    exit_code: int = 2


class ModelError(GraphcalError):
    """A robot model file is missing, malformed or inconsistent."""


class DatasetError(GraphcalError):
    """A dataset directory, its experiment.toml or its poses.csv is malformed."""


class SolveError(GraphcalError):
    """The identification problem cannot be set up or solved as asked."""


def where(path: Path | str, row: int | None = None, column: str | None = None) -> str:
    """Format a location prefix ``file[: row R][, column 'C']`` for messages.

    ``row`` counts data rows from 1 (the header of a CSV is not a row); the
    file line is given as ``row + 1``, true for a file with no blank lines.
    A reader that knows each row's line uses
    :func:`graphcal.data.tables.located`, which names the true line.
    """
    text = str(path)
    parts = []
    if row is not None:
        parts.append(f"row {row} (line {row + 1})")
    if column is not None:
        parts.append(f"column '{column}'")
    if parts:
        text += ": " + ", ".join(parts)
    return text
