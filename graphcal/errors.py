"""The graphcal error family.

Every error a user can cause (a malformed file, an unknown robot, a
rank-deficient problem the user asked to solve) is a :class:`GraphcalError`
with a one-line message that says what is wrong, where (file, row, column)
and, where it helps, how to fix it. The command line prints that line and
exits non-zero; it never shows a traceback for these.
"""

from __future__ import annotations

from typing import Callable

#: the mark either side of a parameter's name in an error message (:func:`param`); never shown
_MARK = "\x1e"


def param(name: str) -> str:
    """``name`` marked, in an error message, as the library parameter it is: the message reads ``name``, and
    the command line shows the flag that sets it instead (:data:`graphcal.cli.flags.FLAGS`)."""
    return f"{_MARK}{name}{_MARK}"


def first_line(text: str) -> str:
    """The first line of ``text`` that is not blank, stripped ('' when there is none): the gist of a
    library's multi-line message (GTSAM's begin with a newline)."""
    return next((line.strip() for line in text.splitlines() if line.strip()), "")


class GraphcalError(Exception):
    """Base of every error graphcal raises on purpose.

    A message names the library's parameters (``refine``, ``train_size``), marked with :func:`param`; the
    command line writes each as its flag (:meth:`renamed`).
    """

    exit_code: int = 2

    def __str__(self) -> str:
        return super().__str__().replace(_MARK, "")

    def renamed(self, name: Callable[[str], str]) -> str:
        """The message with every marked parameter written as ``name(parameter)``."""
        parts = super().__str__().split(_MARK)
        return "".join(name(p) if i % 2 else p for i, p in enumerate(parts))


class ModelError(GraphcalError):
    """A robot model file is missing, malformed or inconsistent."""


class DatasetError(GraphcalError):
    """A dataset directory, its experiment.toml or its poses.csv is malformed."""


class SolveError(GraphcalError):
    """The identification problem cannot be set up or solved as asked."""


class GraphcalWarning(UserWarning):
    """Something possible but unlikely a user should look at (the command line prints one line each)."""
