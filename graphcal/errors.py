"""The graphcal error family.

Every error a user can cause (a malformed file, an unknown robot, a
rank-deficient problem the user asked to solve) is a :class:`GraphcalError`
with a one-line message that says what is wrong, where (file, row, column)
and, where it helps, how to fix it. The command line prints that line and
exits non-zero; it never shows a traceback for these.
"""

from __future__ import annotations


class GraphcalError(Exception):
    """Base of every error graphcal raises on purpose."""

    exit_code: int = 2


class ModelError(GraphcalError):
    """A robot model file is missing, malformed or inconsistent."""


class DatasetError(GraphcalError):
    """A dataset directory, its experiment.toml or its poses.csv is malformed."""


class SolveError(GraphcalError):
    """The identification problem cannot be set up or solved as asked."""


class GraphcalWarning(UserWarning):
    """Something possible but unlikely a user should look at (the command line prints one line each)."""
