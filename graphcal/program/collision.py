"""A program's collision check: every target and the moves between them against the cell (:mod:`graphcal.cell`)."""

from __future__ import annotations

from pathlib import Path

from graphcal.cell.check import DEFAULT_STEP, CollisionCheck, check_motion
from graphcal.cell.description import Cell, load_cell
from graphcal.program.program import Program
from graphcal.robot.model import RobotModel


def target_labels(program: Program) -> tuple[str, ...]:
    """Per target how the check names it: ``target 12 (spiral 3)``, ``target 0 (dock)``, the planned index."""
    return tuple(f"target {int(t)} ({f'spiral {int(s)}' if k == 'spiral' else k})"
                 for t, k, s in zip(program.target, program.kinds, program.spiral))


def check_program(program: Program, cell: Cell | Path | str | None = None, model: RobotModel | None = None,
                  step: float = DEFAULT_STEP) -> CollisionCheck:
    """Check ``program`` for collisions in ``cell`` (a :class:`Cell`, a cell file, or None: the default cell).

    ``model`` is the robot the program runs on (default: the program's
    nominal robot); between two passes the rod stays in its dock.
    """
    cell = cell if isinstance(cell, Cell) else load_cell(cell)
    model = program.model() if model is None else model
    return check_motion(model, program.joints, program.fixture, program.rod_length, cell, passes=program.passes,
                        labels=target_labels(program), step=step)
