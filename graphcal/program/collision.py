"""A program's collision check: every target and the moves between them against the cell (:mod:`graphcal.cell`)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from graphcal.cell.check import DEFAULT_STEP, CollisionCheck, check_motion
from graphcal.cell.description import Cell, load_cell
from graphcal.program.options import ProgramOptions
from graphcal.program.program import Program
from graphcal.program.tracking import Unreachable, excursion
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


#: Rounds of leaving out colliding targets before :func:`avoid_collisions` gives up.
MAX_ROUNDS = 6


def _left_out(program: Program, drop: dict[int, str], model: RobotModel, options: ProgramOptions) -> Program | None:
    """``program`` without the targets in ``drop`` (index -> reason); None when that cannot be run: a dock
    dropped, or a move left that takes the ball further off the sphere than ``options.max_excursion``."""
    if any(program.kinds[k] == "dock" for k in drop):
        return None
    keep = np.ones(program.n_targets, dtype=bool)
    keep[list(drop)] = False
    q, passes = program.joints[keep], program.passes[keep]
    within = passes[1:] == passes[:-1]  # the change of configuration at the dock is no move on the sphere
    if within.any() and excursion(model, q, np.asarray(program.fixture), program.rod_length)[within].max() \
            > options.max_excursion:
        return None
    lost = tuple(Unreachable(int(program.target[k]), program.kinds[k], int(program.spiral[k]), why)
                 for k, why in sorted(drop.items()))
    return replace(program, joints=q, kinds=tuple(k for k, m in zip(program.kinds, keep) if m),
                   spiral=program.spiral[keep], target=program.target[keep], wrist=program.wrist[keep],
                   passes=passes, unreachable=tuple(sorted((*program.unreachable, *lost), key=lambda u: u.target)))


def avoid_collisions(program: Program, cell: Cell | Path | str | None = None, model: RobotModel | None = None,
                     options: ProgramOptions = ProgramOptions(), step: float = DEFAULT_STEP,
                     ) -> tuple[Program, CollisionCheck]:
    """Leave out the targets where ``program`` collides, while what is left can be run; returns the program
    and its check: the clean program, or ``program`` and its own check when the collisions cannot be left
    out (a dock collides, leaving targets out would take the ball off the sphere between the kept ones, or
    :data:`MAX_ROUNDS` rounds do not clear it).

    A target that collides is left out; of a move that collides, the target it goes to (the one it comes
    from when that is a dock). Each is listed in :attr:`Program.unreachable` with the bodies and the
    distance. The result is checked again, up to :data:`MAX_ROUNDS` times.
    """
    cell = cell if isinstance(cell, Cell) else load_cell(cell)
    model = program.model() if model is None else model
    first = check = check_program(program, cell, model, step)
    current = program
    for _ in range(MAX_ROUNDS):
        if check.clean:
            return current, check
        drop: dict[int, str] = {}
        for c in check.collisions:
            k = c.where + 1 if c.on_move and current.kinds[c.where + 1] != "dock" else c.where
            drop.setdefault(k, f"collides{' on the move to it' if k != c.where else ''}: "
                               + c.describe(check.labels[c.where]).split(": ", 1)[1])
        shorter = _left_out(current, drop, model, options)
        if shorter is None:
            break
        current = shorter
        check = check_program(current, cell, model, step)
    return program, first
