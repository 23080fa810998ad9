"""The set-up search's candidates, each planned on its own (in a worker process when the search has several):
a program at one fixture position, its prediction, its collision check and re-planning.

Used by :mod:`graphcal.studies.setup_search`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from graphcal.cell.check import CollisionCheck
from graphcal.cell.description import Cell
from graphcal.errors import GraphcalError
from graphcal.program.chains import solve_chains_together
from graphcal.program.collision import avoid_collisions
from graphcal.program.options import POOL_FACTOR, ProgramOptions
from graphcal.program.passes import program_or_one_wrist
from graphcal.program.program import Program
from graphcal.program.spirals import options_for_poses, plan_targets
from graphcal.robot.model import RobotModel
from graphcal.studies.planning import Prediction, predict
from graphcal.studies.pose_bound import scattered_choice
from graphcal.studies.pose_choice import choose_recorded
from graphcal.studies.program_plan import POOL_CLEARANCE


def given(program: Program) -> Program:
    return program


def checked(model: RobotModel, cell: Cell, options: ProgramOptions, plan: Callable[..., Program | None],
             *args: Any) -> tuple[Program | None, CollisionCheck | None]:
    """The program ``plan(*args)`` gives, re-planned about its collisions in ``cell``
    (:func:`~graphcal.program.collision.avoid_collisions`), and its check; ``(program, None)`` for a program
    that is None or cannot be completed."""
    program = plan(*args)
    if program is None or program.incomplete:
        return program, None
    return avoid_collisions(program, cell, model, options)


def solve_guides(model: RobotModel, planned: Sequence[tuple[tuple[float, float, float], ProgramOptions]],
                  rod_length: float, options: ProgramOptions) -> None:
    """Solve the IK along the guides of the candidates' programs (fixture, options) all at once
    (:func:`~graphcal.program.chains.solve_chains_together`), so that planning each candidate finds its
    guide solved (inside :func:`~graphcal.program.chains.reused_prefixes`); the programs are the same."""
    if model.n_joints != 6 or not model.chain.plans_programs:
        return  # no program is planned for them
    lower = np.asarray(model.lower) + options.limit_margin
    upper = np.asarray(model.upper) - options.limit_margin
    if np.any(lower >= upper):
        return
    guides = []
    for fixture, candidate in planned:
        try:
            path = plan_targets(fixture, rod_length, candidate)
        except GraphcalError:
            continue
        guides.append(path.guide() or path)
    solve_chains_together(model, guides, options, lower, upper)


def plan_candidate(spec: str, model: RobotModel, fixture: tuple[float, float, float], rod_length: float, poses: int,
               options: ProgramOptions, noise: float) -> tuple[Program | None, Prediction | None]:
    """One grid candidate: its program (:func:`program_at`) and, when it can be completed, its prediction."""
    program = program_at(spec, model, fixture, rod_length, poses, options)
    complete = program is not None and not program.incomplete
    return program, (predict(program, noise=noise) if complete else None)


def plan_scattered(model: RobotModel, spec: str, fixture: tuple[float, float, float], rod_length: float, poses: int,
               goals: Mapping[str, float], noise: float, options: ProgramOptions, draws: int) -> Program | None:
    """The scattered program chosen for ``goals`` at ``fixture`` (None when it cannot be planned); with
    ``options.cell`` its poses drawn :data:`~graphcal.studies.program_plan.POOL_CLEARANCE` clear of the cell."""
    try:
        return scattered_choice(model, spec, fixture, rod_length, poses, goals, noise, options, n_draws=draws,
                                clearance=POOL_CLEARANCE)
    except GraphcalError:
        return None


def predicted(programs: Sequence[Program], noise: float) -> Prediction | None:
    """The prediction of ``programs``, or None when they cannot identify the free parameters."""
    try:
        return predict(list(programs), noise=noise)
    except GraphcalError:
        return None


def program_at(spec: str, model: RobotModel, fixture: tuple[float, float, float], rod_length: float, poses: int,
             options: ProgramOptions) -> Program | None:
    """The program at ``fixture`` for about ``poses`` recorded poses (both wrists when it can; else one)."""
    def for_budget(wrist: str) -> ProgramOptions:
        return options_for_poses(replace(options, wrist=wrist), poses, rod_length)

    try:
        program, _, _ = program_or_one_wrist(model, [fixture], rod_length, for_budget(options.wrist),
                                             for_budget("one"), robot=spec)
    except GraphcalError:
        return None
    return program


def plan_chosen(spec: str, model: RobotModel, fixture: tuple[float, float, float], options: ProgramOptions,
            rod_length: float, poses: int, noise: float, goals: Mapping[str, float] | None = None) -> Program | None:
    """The program at ``fixture`` planned POOL_FACTOR times denser, recording the ``poses`` targets chosen for
    the wrist (or, with ``goals``, for the smallest largest std / goal); None when it cannot be completed."""
    pool = program_at(spec, model, fixture, rod_length, poses * POOL_FACTOR, replace(options, split=True))
    if pool is None or pool.incomplete:
        return None
    return choose_recorded(pool, poses, noise=noise, motion_spacing=options.motion_spacing, targets=goals)
