"""The move between two positioner stations and its collision checks: the robot backs off the end dock,
the positioner moves alone with the robot holding, the robot approaches the next station's dock."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from graphcal.cell.check import DEFAULT_STEP, CollisionCheck, Contact, carried_clearances, check_motion
from graphcal.program.program import Program
from graphcal.robot.kinematics import tool_positions
from graphcal.robot.positioner import Positioner

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.cell.description import Cell
    from graphcal.robot.model import RobotModel


@dataclass(frozen=True, eq=False)
class StationMove:
    """The move from one station to the next: ``retract`` (r, n) rad from the end dock of the station it
    leaves, ``approach`` (a, n) rad to the start dock of the next (in the order run), and their checks in the
    cell (``leave``: the retract with the gimbal at the station left; ``sweep``: the positioner's motion
    between the two stations with the robot holding; ``arrive``: the joint move and the approach with the
    gimbal at the next station); None when not checked."""

    retract: np.ndarray
    approach: np.ndarray
    leave: CollisionCheck | None = None
    arrive: CollisionCheck | None = None
    #: the positioner's own motion between the stations with the robot holding (:func:`checked_sweep`)
    sweep: CollisionCheck | None = None

    @property
    def clean(self) -> bool:
        return all(c is None or c.clean for c in (self.leave, self.sweep, self.arrive))

    def checks(self) -> tuple[tuple[str, CollisionCheck], ...]:
        """The checks made, in the order run: ``leaving``, ``sweeping`` (the positioner), ``arriving``."""
        return tuple((what, c) for what, c in (("leaving", self.leave), ("sweeping", self.sweep),
                                               ("arriving", self.arrive)) if c is not None)



def checked_move(programs: Sequence[Program], centres: np.ndarray, k: int, retract: np.ndarray, approach: np.ndarray,
                 model: RobotModel, cell: Cell, step: float = DEFAULT_STEP,
                 sweep: tuple[Positioner, np.ndarray, Sequence[float]] | None = None) -> StationMove:
    """The move from station ``k - 1`` to station ``k`` (``retract`` and ``approach`` (r, n) rad, in the order
    run) checked in ``cell``: leaving with the gimbal at ``centres[k - 1]``, arriving (the joint move and the
    approach, the rod in the next dock) at ``centres[k]``; ``step`` the moves' sampling, rad. With ``sweep``
    (the positioner, the stations (K, m) rad, the gimbal point m in its last frame) the positioner's motion
    between the two stations too (:func:`checked_sweep`)."""
    end, start = programs[k - 1].joints[-1], programs[k].joints[0]
    label = [f"station {k - 1} end dock"] + [f"station {k - 1} retract {j}" for j in range(len(retract))]
    leave = check_motion(model, np.vstack([end[None], retract]), centres[k - 1], programs[k - 1].rod_length,
                         cell, labels=label, free=np.arange(len(retract) + 1) > 0, step=step)
    # run backwards from the next dock: the rod is in that dock while the robot moves to it
    back = np.vstack([start[None], approach[::-1], retract[-1:]])
    label = ([f"station {k} start dock"] + [f"station {k} approach {j}" for j in range(len(approach))][::-1]
             + [f"station {k - 1} last retract (the positioner at station {k})"])
    arrive = check_motion(model, back, centres[k], programs[k].rod_length, cell, labels=label,
                          free=np.arange(len(back)) > 0, step=step)
    swept = None
    if sweep is not None:
        pos, stations, gimbal = sweep
        swept = checked_sweep(pos, np.asarray(stations, dtype=float), gimbal, k, retract[-1], end, model, cell, step)
    return StationMove(retract=retract, approach=approach, leave=leave, arrive=arrive, sweep=swept)


def checked_sweep(pos: Positioner, stations: np.ndarray, gimbal: Sequence[float], k: int, hold: np.ndarray,
                  dock: np.ndarray, model: RobotModel, cell: Cell, step: float = DEFAULT_STEP) -> CollisionCheck:
    """The positioner's motion from station ``k - 1`` to station ``k`` (straight in its joints, sampled every
    ``step`` rad of its largest joint's travel or finer) with the robot holding at ``hold`` (n,) rad: the rod
    left in its dock (where the ball was at the end dock ``dock`` (n,) rad, carried with the gimbal) and the
    stand under the gimbal against every robot body (:func:`graphcal.cell.check.carried_clearances`). Each
    run of colliding samples is named by its deepest one, with the positioner's readings there."""
    start, end = stations[k - 1], stations[k]
    count = max(1, math.ceil(float(np.abs(end - start).max()) / step - 1e-9))
    e = start + np.linspace(0.0, 1.0, count + 1)[:, None] * (end - start)
    origin = pos.fixture_points(start[None], np.zeros(3))
    local = origin.d_local[0].T @ (tool_positions(model, np.asarray(dock, dtype=float)[None])[0] - origin.centre[0])
    best, pairs = carried_clearances(model, hold, pos.fixture_points(e, gimbal).centre,
                                     pos.fixture_points(e, local).centre, cell)
    labels = tuple(f"positioner sweep station {k - 1} -> {k} at "
                   + ", ".join(f"e{j + 1} {math.degrees(v):.1f} deg" for j, v in enumerate(row)) for row in e)

    def contact(s: int) -> Contact:
        return Contact(where=s, fraction=0.0, first=pairs[s][0], second=pairs[s][1], distance=float(best[s]))

    hit = best < cell.margin
    runs = np.split(np.flatnonzero(hit), np.flatnonzero(np.diff(np.flatnonzero(hit)) > 1) + 1) if hit.any() else []
    collisions = tuple(contact(int(run[np.argmin(best[run])])) for run in runs)
    return CollisionCheck(collisions=collisions, closest=(contact(int(np.argmin(best))),), labels=labels,
                          n_samples=len(e), step=step, margin=cell.margin,
                          radii_note=f"the robot holding at station {k - 1}'s last retract")
