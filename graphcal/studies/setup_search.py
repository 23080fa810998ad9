"""Choosing the set-up before measuring: where the fixture stands, for the best predicted uncertainty.

Given a robot, the box of floor space where a fixture can stand and a pose
budget, :func:`search_setup` plans a program at every fixture position of a
grid over the box, with the spiral pattern turned about the base z axis by
each of :data:`graphcal.studies.setup_goals.DIRECTION_TURNS` (both wrist configurations where the robot allows,
:attr:`graphcal.program.options.ProgramOptions.wrist`), predicts what each
would identify (:func:`graphcal.studies.planning.predict`) and keeps the
best. With ``n_fixtures=2`` the best single positions are paired, each
program taking half the budget.

The criterion is **D-optimality** over the free robot parameters: the mean
of their log predicted stds, i.e. the log of their geometric mean. A change
of units (m or mm, rad or mrad) shifts every candidate's value by the same
constant, so the ranking does not depend on units; a candidate that lowers
one std at a large cost to others does not win. The report also gives the
largest std of the wrist parameters (joints 4-6), which the default one-pass
programs see worst.

The programs the search ends with are checked for collisions in the cell
(:func:`graphcal.program.collision.avoid_collisions`: re-planned about what
collides where that clears them), the scattered ones planned clear of it from
the start; a program that checks clean is preferred to any that does not, and
the checks are part of the result (``SetupSearch.checks``). SI units: m, rad.
"""

from __future__ import annotations

import html
import itertools
import math
import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from graphcal.cell.check import CollisionCheck, Contact, check_setup
from graphcal.cell.description import Cell, CellError, load_cell
from graphcal.errors import GraphcalError, param
from graphcal.lazy import pandas as pd
from graphcal.program.chains import reused_prefixes
from graphcal.program.collision import check_program
from graphcal.program.options import DEFAULT_DIRECTIONS, DENSE_DIRECTIONS, FAVOURED, ProgramOptions
from graphcal.program.program import Program, load_program
from graphcal.program.spirals import options_for_poses
from graphcal.progress import progress
from graphcal.protocol import Reportable
from graphcal.robot.files import load_robot
from graphcal.robot.geometry import default_setup
from graphcal.robot.model import RobotModel, is_angle
from graphcal.studies.planning import Prediction, predict
from graphcal.studies.setup_candidates import (
    checked,
    given,
    plan_candidate,
    plan_chosen,
    plan_scattered,
    predicted,
    program_at,
    solve_guides,
)
from graphcal.studies.setup_goals import (
    DIRECTION_TURNS,
    WRIST_GOAL,
    d_criterion,
    goal_ratio,
    goal_ratios,
    goal_stds,
    is_wrist,
    turned,
    wrist_worst,
)
from graphcal.units import JOINT_NOISE, POSITION, ROD


def thesis_example(robot: str | RobotModel, rod_length: float, poses: int, noise: float = 1e-4,
                   options: ProgramOptions = ProgramOptions()) -> tuple[Program, Prediction]:
    """The thesis's example set-up for ``robot`` at a budget of ``poses``, and its prediction.

    One fixture where :func:`graphcal.robot.geometry.default_setup` puts it (the robot's size scaled: the
    IRB 140 gets (0.454, 0, 0.147) m), the default spiral pattern (cf. thesis Fig. 4.6) in the IK's one wrist
    configuration (thesis 4.2; ``ProgramOptions.wrist`` ``"one"``), every spiral target recorded, the
    spacing chosen for ``poses``; ``rod_length`` is the search's.
    """
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    spec = robot if isinstance(robot, str) else model.name
    fixture, _ = default_setup(model)
    program = program_at(spec, model, fixture, rod_length, poses, replace(options, wrist="one", split=True))
    if program is None or program.incomplete:
        raise GraphcalError(f"the thesis example set-up of {spec} (fixture {list(fixture)} m, rod {rod_length} m) "
                            f"cannot be completed: nothing to compare with ({param('against_thesis=False')} searches "
                            "without it)")
    return program, predict(program, noise=noise)


@dataclass(frozen=True)
class SetupSearch(Reportable):
    """Every candidate set-up tried (``candidates``: one row each) and the best: its program(s) and prediction."""

    robot: str
    rod_length: float
    poses: int
    candidates: pd.DataFrame
    programs: tuple[Program, ...]
    prediction: Prediction
    #: the thesis example at the same budget (:func:`thesis_example`), or None when not compared
    reference: Prediction | None = None
    reference_fixture: tuple[float, float, float] | None = None
    #: which candidate program was kept, and why
    kept: str = ""
    #: per program its collision check in the cell the search was given (re-planned where that cleared it)
    checks: tuple[CollisionCheck, ...] = ()

    @property
    def clean(self) -> bool:
        """Whether every program checks clean (no target or move closer to anything than the cell's margin)."""
        return len(self.checks) == len(self.programs) and all(check.clean for check in self.checks)

    @property
    def ratios(self) -> dict[str, float]:
        """Each std over the thesis example's (fixture coordinates against its fixture's); empty without one."""
        if self.reference is None:
            return {}
        return goal_ratios(self.prediction, goal_stds(self.reference, 1.0))

    @property
    def beats_reference(self) -> bool | None:
        """Whether every wrist std is :data:`WRIST_GOAL` x smaller than the thesis example's and none larger."""
        if self.reference is None:
            return None
        return goal_ratio(self.prediction, goal_stds(self.reference))[1] <= 1.0

    @property
    def fixtures(self) -> tuple[tuple[float, float, float], ...]:
        return tuple(p.fixture for p in self.programs)

    def table(self) -> pd.DataFrame:
        return self.candidates

    def report(self) -> str:
        name, std = wrist_worst(self.prediction)
        unit, k = ("mrad", 1e3) if is_angle(name) else ("um", 1e6)
        tried = len(self.candidates)
        usable = int(self.candidates["complete"].sum())
        where = "; ".join(f"({', '.join(f'{v:.3f}' for v in f)})" for f in self.fixtures)
        lines = [f"[[Set-up search]] {self.robot}, rod {self.rod_length:.4f} m, budget {self.poses} poses: "
                 f"{tried} candidate(s), {usable} with a complete program",
                 f"    criterion         = D-optimality: mean log std of the free robot parameters "
                 f"(lower is better) {d_criterion(self.prediction):.4f}",
                 f"    best fixture(s)   = {where} m",
                 f"    recorded poses    = {self.prediction.n_poses}",
                 f"    kept              = {self.kept}",
                 f"    worst wrist std   = {name} {std * k:.4g} {unit}"]
        lines += [f"    recorded targets  = {p.choice_note}" for p in self.programs if p.choice_note]
        checks = "".join(check.report() for check in self.checks)
        return "\n".join(lines + self._reference_lines()) + "\n" + self.prediction.report() + checks

    def _reference_lines(self) -> list[str]:
        if self.reference is None:
            return []
        ratios = self.ratios
        wrist = {n: r for n, r in ratios.items() if is_wrist(n)}
        other = {n: r for n, r in ratios.items() if not is_wrist(n)}
        name, worst = goal_ratio(self.prediction, goal_stds(self.reference))
        largest = max(ratios.items(), key=lambda kv: kv[1], default=("", math.nan))
        where = ", ".join(f"{v:.3f}" for v in self.reference_fixture or ())
        def listed(d: dict[str, float]) -> str:
            return ", ".join(f"{n} {r:.2f}" for n, r in sorted(d.items(), key=lambda kv: -kv[1]))
        verdict = "met" if worst <= 1.0 else f"not met (worst: {name})"
        return [f"[[Against the thesis example]] one fixture at ({where}) m, the default spirals in one wrist "
                f"configuration, {self.reference.n_poses} poses: std ratios (chosen / example)",
                f"    wrist (joints 4-6) = {listed(wrist)}",
                f"    others             = {listed(other)}",
                f"    worst std ratio    = {largest[0]} {largest[1]:.3f}",
                f"    goal               = every wrist ratio <= {1 / WRIST_GOAL:.3f}, every other <= 1: {verdict}; "
                f"worst ratio to goal {worst:.3f}"]

    def _repr_html_(self) -> str:
        checks = "".join(f"\n{check.table().to_html()}" for check in self.checks)
        return f"<pre>{html.escape(self.report())}</pre>\n{self.candidates.to_html()}{checks}"

    def to_json(self) -> dict:
        against = None if self.reference is None else {
            "fixture": list(self.reference_fixture or ()), "prediction": self.reference.to_json(),
            "ratios": self.ratios, "wrist_goal": WRIST_GOAL, "beats": self.beats_reference}
        return {"robot": self.robot, "rod_length": self.rod_length, "poses": self.poses,
                "fixtures": [list(f) for f in self.fixtures], "prediction": self.prediction.to_json(),
                "thesis_example": against,
                "collision_checks": [_check_json(check) for check in self.checks],
                "candidates": self.candidates.astype(object).where(self.candidates.notna(), None).to_dict("records"),
                "kept": self.kept,
                # what reads it back: each program as its CSV, each collision check in full
                "programs": [p.csv() for p in self.programs],
                "checks": [_check_full(check) for check in self.checks]}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> SetupSearch:
        """The search :meth:`to_json` wrote: its programs, predictions and checks, reporting as it did."""
        try:
            against = data["thesis_example"]
            return cls(robot=str(data["robot"]), rod_length=float(data["rod_length"]), poses=int(data["poses"]),
                       candidates=pd.DataFrame.from_records(data["candidates"]),
                       programs=tuple(load_program(f"{data['robot']} set-up search: program {k + 1}", text=text)
                                      for k, text in enumerate(data["programs"])),
                       prediction=Prediction.from_json(data["prediction"]),
                       reference=None if against is None else Prediction.from_json(against["prediction"]),
                       reference_fixture=None if against is None else tuple(float(v) for v in against["fixture"]),
                       kept=str(data["kept"]), checks=tuple(_check_from(c) for c in data["checks"]))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise GraphcalError(f"not the JSON of a set-up search ({type(exc).__name__}: {exc})") from None


def _check_json(check: CollisionCheck) -> dict:
    """A program's collision check for the JSON: clean or not, the smallest clearance per pass (m), how it
    was re-planned, and the collisions left (where, the bodies, the distance in m)."""
    def contact(c) -> dict:
        return {"target": check.labels[c.where], "on_move": c.on_move, "first": c.first, "second": c.second,
                "distance": c.distance}
    return {"clean": check.clean, "clearance": check.clearance, "replanned": check.replanned,
            "closest_per_pass": [contact(c) for c in check.closest],
            "collisions": [contact(c) for c in check.collisions]}


def _check_full(check: CollisionCheck) -> dict:
    """A collision check in full, as :func:`_check_from` reads it back (distances m, step rad)."""
    def contact(c: Contact) -> list:
        return [c.where, c.fraction, c.first, c.second, c.distance]
    return {"collisions": [contact(c) for c in check.collisions], "closest": [contact(c) for c in check.closest],
            "labels": list(check.labels), "n_samples": check.n_samples, "step": check.step, "margin": check.margin,
            "radii_note": check.radii_note, "replanned": check.replanned}


def _check_from(data: Mapping[str, Any]) -> CollisionCheck:
    def contact(c: Sequence[Any]) -> Contact:
        return Contact(int(c[0]), float(c[1]), str(c[2]), str(c[3]), float(c[4]))
    return CollisionCheck(collisions=tuple(contact(c) for c in data["collisions"]),
                          closest=tuple(contact(c) for c in data["closest"]), labels=tuple(data["labels"]),
                          n_samples=int(data["n_samples"]), step=float(data["step"]), margin=float(data["margin"]),
                          radii_note=str(data["radii_note"]), replanned=str(data["replanned"]))


def _grid(box: Sequence[Sequence[float]], steps: int) -> list[tuple[float, float, float]]:
    lo, hi = np.asarray(box[0], dtype=float), np.asarray(box[1], dtype=float)
    if lo.shape != (3,) or hi.shape != (3,) or np.any(hi < lo):
        raise GraphcalError("the fixture box needs a lower and an upper corner X,Y,Z (m) with lower <= "
                            f"upper, got {box}")
    axes = [np.linspace(a, b, steps) if b > a else np.array([a]) for a, b in zip(lo, hi, strict=True)]
    return [tuple(round(float(v), 4) for v in p) for p in itertools.product(*axes)]


def search_setup(robot: str | RobotModel, box: Sequence[Sequence[float]], rod_length: float, poses: int,
                 noise: float = 1e-4, n_fixtures: int = 1, steps: int = 3,
                 options: ProgramOptions = ProgramOptions(wrist="both", split=False), pair_from: int = 4,
                 turns: Sequence[float] = DIRECTION_TURNS, choose: bool = True, against_thesis: bool = True,
                 refine: int = 1, refine_directions: Sequence[Sequence[float]] = DENSE_DIRECTIONS,
                 scatter: bool = True, scatter_draws: int = 200_000, jobs: int = 1,
                 cell: Cell | Path | str | None = None) -> SetupSearch:
    """The fixture position(s) in ``box`` (two corners, m) and spiral directions whose program gives the
    best D-optimality.

    ``steps`` grid points per axis of the box; at each, ``options.directions``
    turned about the base z axis by each of ``turns`` (deg); ``poses`` recorded
    poses in all (the spacing is chosen for them: per configuration and per
    fixture); ``n_fixtures`` 1 or 2 (pairs of the ``pair_from`` best single
    set-ups). By default each candidate runs its spirals in one pass per wrist configuration
    (``options.split`` False): a position whose spirals need several passes counts as incomplete,
    which keeps the search to one IK run per candidate and configuration. With ``choose`` the best
    set-up's program(s) are planned again :data:`~graphcal.program.options.POOL_FACTOR` times denser
    (in several passes where needed) and record the targets
    :func:`~graphcal.studies.pose_choice.choose_recorded` picks for the wrist; the prediction is then theirs.

    With ``against_thesis`` the search also predicts the thesis example at the same budget
    (:func:`thesis_example`), and the recorded targets are chosen for the smallest *worst std ratio* against
    it: the largest, over every robot parameter and fixture coordinate, of the std over the example's. The
    ``refine`` best positions are then planned once more with ``refine_directions`` (default
    :data:`DENSE_DIRECTIONS`, 16 spirals: a pool that covers more of the sphere), chosen the same way, and the
    program with the smallest worst ratio is kept, whichever pattern it has. With ``scatter`` (one fixture) the
    ``refine`` best positions (at least one) also get a scattered program
    (:func:`graphcal.studies.pose_bound.scattered_choice`: poses drawn over the whole sphere and the cardan's
    range, chosen for the wrist goal itself, joined by moves on the sphere). A program that meets the goal is
    preferred to one that does not, then the smaller worst ratio (``scatter_draws`` random draws for its pool).
    The report says whether the
    issue's goal is met (``SetupSearch.beats_reference``: every wrist std :data:`WRIST_GOAL` x smaller,
    none larger).

    ``cell`` (a :class:`~graphcal.cell.description.Cell`, a cell file, or None: the default cell, the floor
    at z = 0 and the fixture's stand): grid positions inside an obstacle are left out; the scattered programs
    draw their poses at least :data:`~graphcal.studies.program_plan.POOL_CLEARANCE` clear of the cell, the rod
    and the robot's own links and plan their moves clear of them; every program compared after the grid
    (the grid's best, the chosen, refined and scattered ones) is checked and re-planned about its collisions
    (:func:`~graphcal.program.collision.avoid_collisions`), its prediction that of the re-planned program, and
    one that checks clean is preferred to one that does not, before the goal and the worst ratio. The kept
    programs' checks are ``SetupSearch.checks`` (``SetupSearch.clean``); the candidates table gives
    ``clean`` and ``clearance_m`` (the smallest clearance, m) of the programs checked, as re-planned.

    ``jobs`` worker processes plan the candidates (and then the chosen, refined and scattered programs) at
    the same time; each is planned as on its own, so the result does not depend on ``jobs``.
    """
    if jobs < 1:
        raise GraphcalError(f"jobs must be 1 or more worker processes, got {jobs}")
    if n_fixtures not in (1, 2):
        raise GraphcalError(f"the set-up search places 1 or 2 fixtures, got {n_fixtures}")
    if refine < 0:
        raise GraphcalError(f"{param('refine')} takes the number of best positions to re-plan (0 or more), "
                            f"got {refine}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise GraphcalError(f"steps (grid points per axis of the box) must be 1 or more, got {steps}")
    ROD.check(rod_length, "rod_length")
    for corner, name in zip(box, ("lower", "upper"), strict=True):
        for axis, value in zip("xyz", corner, strict=True):
            POSITION.check(value, f"box {name} corner {axis}")
    for j, value in enumerate(np.atleast_1d(np.asarray(noise, dtype=float))):
        JOINT_NOISE.check(value, f"noise[{j + 1}]" if np.ndim(noise) else "noise")
    cell = load_cell(cell)
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    spec = robot if isinstance(robot, str) else model.name
    grid = _in_cell(_grid(box, steps), cell, rod_length)
    total = len(grid) * len(turns) + int(against_thesis) + int(choose) + (min(refine,
                                                                              1 if n_fixtures == 2 else len(grid))
                                                                            if choose and against_thesis else 0)
    total += min(max(refine, 1), len(grid)) if scatter and choose and against_thesis and n_fixtures == 1 else 0
    # the chains solved before the workers fork are theirs too (the candidates' guides, solved together)
    with reused_prefixes(), progress(f"setup {spec}", total=total, unit="program") as bar, _workers(jobs) as submit:
        return _search(robot, model, spec, grid, rod_length, poses, noise, n_fixtures, options, pair_from, turns,
                       choose, against_thesis, refine, refine_directions, (scatter_draws if scatter else 0), cell,
                       bar, submit)


def _in_cell(grid: list[tuple[float, float, float]], cell: Cell, rod_length: float) -> list[tuple[float, float, float]]:
    """The grid positions where a fixture can stand in ``cell`` (above the floor, outside every obstacle)."""
    kept, why = [], ""
    for fixture in grid:
        try:
            check_setup(cell, fixture, rod_length)
        except CellError as exc:
            why = str(exc)
            continue
        kept.append(fixture)
    if not kept:
        raise CellError(f"no grid position of the fixture box can hold the fixture: {why}")
    return kept


class _Now:
    """A finished :class:`~concurrent.futures.Future`-like result, computed when asked for (one process)."""

    def __init__(self, fn: Callable[..., Any], args: tuple) -> None:
        self._call = (fn, args)

    def result(self) -> Any:
        fn, args = self._call
        return fn(*args)


@contextmanager
def _workers(jobs: int) -> Iterator[Callable[..., "Future | _Now"]]:
    """``submit(fn, *args)``: in ``jobs`` forked worker processes, or (``jobs`` 1) in this one when the result
    is asked for, so that the work happens in the same order as without workers."""
    if jobs == 1:
        yield lambda fn, *args: _Now(fn, args)
        return
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    pool = ProcessPoolExecutor(jobs, mp_context=context, initializer=_quiet_worker)
    try:
        yield pool.submit
    except BaseException:  # an error or Ctrl-C: the candidates not started yet are not planned
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _quiet_worker() -> None:
    """A worker draws no progress bars of its own (the search's bar counts its programs)."""
    os.environ["GRAPHCAL_PROGRESS"] = "0"


def _plan_grid(model: RobotModel, spec: str, grid: list, turns: Sequence[float], rod_length: float, poses: int,
               noise: float, n_fixtures: int, options: ProgramOptions, bar, submit: Callable[..., Any],
               row: Callable[..., dict]) -> tuple[list[dict], list[tuple]]:
    """Every grid position and turn of the spirals planned by ``submit``: the rows of the search's table
    (``row``) and the complete candidates (D-criterion, fixture, program, prediction, options, row index),
    best first."""
    rows: list[dict] = []
    found: list[tuple] = []
    candidates = [(fixture, turn, replace(options, directions=turned(options.directions, turn)))
                  for fixture, turn in itertools.product(grid, turns)]
    bar.set_postfix_str("the candidates' IK, together")
    solve_guides(model,
                 [(fixture, options_for_poses(o, poses // n_fixtures, rod_length)) for fixture, _, o in candidates],
                 rod_length, options)
    planned = [submit(plan_candidate, spec, model, fixture, rod_length, poses // n_fixtures, turned_options, noise)
               for fixture, _, turned_options in candidates]
    for (fixture, turn, turned_options), future in zip(candidates, planned, strict=True):
        program, prediction = future.result()
        rows.append(row(fixture, float(turn), [program] if program else [], prediction,
                        f"{len(options.directions)} spirals"))
        if prediction is not None:
            found.append((d_criterion(prediction), fixture, program, prediction, turned_options, len(rows) - 1))
    if not found:
        raise GraphcalError(f"no fixture position in the box {[grid[0], grid[-1]]} gives a program that can be "
                            "completed")
    found.sort(key=lambda item: item[0])
    return rows, found


def _search(robot, model: RobotModel, spec: str, grid: list, rod_length: float, poses: int, noise: float,
            n_fixtures: int, options: ProgramOptions, pair_from: int, turns: Sequence[float], choose: bool,
            against_thesis: bool, refine: int, refine_directions: Sequence[Sequence[float]], scatter: int,
            cell: Cell, bar, submit: Callable[..., Any]) -> SetupSearch:
    """:func:`search_setup`'s work, one program planned per step of ``bar``, by ``submit`` (:func:`_workers`)."""
    bar.set_postfix_str("the thesis example")
    reference = thesis_example(spec if isinstance(robot, str) else model, rod_length, poses, noise,
                               replace(options, directions=DEFAULT_DIRECTIONS)) if against_thesis else None
    bar.update(int(against_thesis))
    # chosen and ranked for the smallest worst std ratio over every parameter: it keeps the others from
    # paying for the wrist (a 3 x wrist goal in the choice let alpha1 reach 1.86 x the example's std)
    goals = None if reference is None else goal_stds(reference[1], 1.0)
    wrist_goals = None if reference is None else goal_stds(reference[1])  # the goal: wrist 3 x, none larger

    row = partial(_row, bar, goals)

    rows, found = _plan_grid(model, spec, grid, turns, rod_length, poses, noise, n_fixtures, options, bar, submit, row)
    grid_best, grid_row = ((found[0][2],), found[0][3]), found[0][5]
    if n_fixtures == 2:
        grid_best, grid_row = _best_pair(found, pair_from, noise, grid, rows, row)
    # the grid's best checked (and re-planned) about its collisions while the programs below are planned
    grid_checks = [submit(checked, model, cell, options, given, p) for p in grid_best[0]]
    pattern = f"{len(options.directions)} spirals"
    kept = f"the {pattern}, every target recorded (D-optimality)"

    def better(prediction: Prediction, checks: Sequence[CollisionCheck | None]) -> bool:  # than the best so far
        new, old = _rank(goals, wrist_goals, prediction, checks), _rank(goals, wrist_goals, best[1], best[2])
        # without a reference the targets are chosen for the wrist (FAVOURED), as graphcal program does: the
        # later program is kept unless it collides and the earlier does not
        return new > old if goals is not None else new >= old

    if choose:  # every program below is planned at once by the workers; they are compared in this order
        chosen_jobs, sets, refine_jobs, scatter_items, scatter_jobs = _submit_choices(
            submit, model, spec, cell, options, found, grid_best[0], rod_length, poses, noise, goals, wrist_goals,
            refine, refine_directions, scatter)
    best = _checked_best(grid_best, [job.result() for job in grid_checks], noise, model, cell)
    rows[grid_row].update(_check_columns(best[2]))
    if choose:
        chosen, chosen_checks = zip(*(job.result() for job in chosen_jobs), strict=True)
        if all(p is not None for p in chosen):
            prediction = predicted(chosen, noise)
            rows.append(row(_where(chosen), math.nan, chosen, prediction, f"{pattern}, chosen", chosen_checks))
            if prediction is not None and better(prediction, chosen_checks):
                best, kept = (tuple(chosen), prediction, chosen_checks), f"the {pattern}, {_aim(goals)}"
        if sets:
            for programs, jobs in zip(sets, refine_jobs, strict=True):
                refined, refined_checks = zip(*(job.result() for job in jobs), strict=True)
                prediction = predicted(refined, noise) if all(p is not None for p in refined) else None
                rows.append(row(_where([p or q for p, q in zip(refined, programs, strict=True)]), math.nan,
                                [p for p in refined if p is not None], prediction,
                                f"{len(refine_directions)} cap spirals, chosen", refined_checks))
                if prediction is not None and better(prediction, refined_checks):
                    best = tuple(refined), prediction, refined_checks
                    kept = f"the {len(refine_directions)} spirals of cap_directions, {_aim(goals)}"
        if scatter_items and len(best[0]) == 1:  # scattered poses at the best positions
            for item, job in zip(scatter_items, scatter_jobs, strict=True):
                bar.set_postfix_str("scattered poses")
                program, check = job.result()
                prediction = predicted([program], noise) if program is not None and not program.incomplete else None
                rows.append(row(item[1], math.nan, [program] if program else [], prediction, "scattered poses, chosen",
                                [check]))
                if prediction is not None and better(prediction, [check]):
                    best, kept = ((program,), prediction, (check,)), ("scattered poses (graphcal.program.scatter), "
                                                                      "chosen for the wrist goal against the thesis "
                                                                      "example")
    if any(check is not None and check.replanned for check in best[2]):
        kept += "; re-planned about its collisions (the prediction is the re-planned program's)"
    return SetupSearch(robot=spec, rod_length=rod_length, poses=poses, candidates=pd.DataFrame(rows),
                       programs=best[0], prediction=best[1],
                       reference=None if reference is None else reference[1],
                       reference_fixture=None if reference is None else reference[0].fixture, kept=kept,
                       checks=tuple(check for check in best[2] if check is not None))


def _row(bar, goals: Mapping[str, float] | None, fixture, turn: float, programs: Sequence[Program],
         prediction: Prediction | None, pattern: str, checks: Sequence[CollisionCheck | None] | None = None) -> dict:
    """One row of the search's candidates table (a step of ``bar``): the programs planned at ``fixture`` with
    the spirals turned by ``turn`` (deg), their prediction and collision checks."""
    bar.update(1)
    bar.set_postfix_str(pattern)
    return {"fixture": fixture, "turn_deg": turn, "pattern": pattern, "complete": prediction is not None,
            "poses": prediction.n_poses if prediction else 0,
            "wrist_configurations": max((int(p.wrist.max()) + 1 for p in programs), default=0),
            "d_criterion": d_criterion(prediction) if prediction else math.nan,
            "worst_wrist": wrist_worst(prediction)[0] if prediction else "",
            "worst_wrist_std": wrist_worst(prediction)[1] if prediction else math.nan,
            "worst_ratio": goal_ratio(prediction, goals)[1] if prediction and goals else math.nan,
            **_check_columns(checks)}


def _rank(goals: Mapping[str, float] | None, wrist_goals: Mapping[str, float] | None, prediction: Prediction,
          checks: Sequence[CollisionCheck | None]) -> tuple:
    """A kept program's rank: clean first; against the example then the goal met, then the smaller worst std
    ratio."""
    clean = bool(checks) and all(c is not None and c.clean for c in checks)
    if goals is None:
        return (clean,)
    return clean, goal_ratio(prediction, wrist_goals)[1] <= 1.0, -goal_ratio(prediction, goals)[1]


def _submit_choices(submit: Callable[..., Any], model: RobotModel, spec: str, cell: Cell, options: ProgramOptions,
                    found: list, best: tuple[Program, ...], rod_length: float, poses: int, noise: float,
                    goals: Mapping[str, float] | None, wrist_goals: Mapping[str, float] | None, refine: int,
                    refine_directions: Sequence[Sequence[float]], scatter: int) -> tuple:
    """The programs the search plans after the grid, submitted at once: the grid's best with its targets
    chosen, the refined cap spirals at the best positions (``sets``), the scattered programs. Returns
    (chosen jobs, sets, refine jobs per set, scatter items, scatter jobs)."""
    used = {id(item[2]): item[4] for item in found}  # each program's own options (its turn of the spirals)
    per = poses // len(best)
    chosen_jobs = [submit(checked, model, cell, options, plan_chosen, spec, model, p.fixture, used[id(p)],
                          rod_length, per, noise, goals) for p in best]
    dense = replace(options, directions=tuple(tuple(float(v) for v in d) for d in refine_directions))
    sets = ([] if goals is None or refine <= 0 else
            [best] if len(best) == 2 else [(item[2],) for item in _distinct(found)[:refine]])
    refine_jobs = [[submit(checked, model, cell, options, plan_chosen, spec, model, p.fixture, dense, rod_length,
                           per, noise, goals) for p in programs] for programs in sets]
    scatter_items = _distinct(found)[:max(refine, 1)] if wrist_goals is not None and scatter and len(best) == 1 else []
    scatter_jobs = [submit(checked, model, cell, options, plan_scattered, model, spec, item[1], rod_length, poses,
                           wrist_goals, noise, replace(options, cell=cell), scatter) for item in scatter_items]
    return chosen_jobs, sets, refine_jobs, scatter_items, scatter_jobs


def _best_pair(found: list, pair_from: int, noise: float, grid: list, rows: list, row: Callable[..., dict]):
    """The pair of the ``pair_from`` best distinct positions of ``found`` with the best D-optimality: its
    programs and prediction, and its row's index in ``rows`` (one row appended per pair)."""
    pairs = []
    for (_, _, a, *_), (_, _, b, *_) in itertools.combinations(_distinct(found)[:pair_from], 2):
        prediction = predict([a, b], noise=noise)
        rows.append(row((a.fixture, b.fixture), math.nan, (a, b), prediction, "pair"))
        pairs.append((d_criterion(prediction), (a, b), prediction, len(rows) - 1))
    if not pairs:
        raise GraphcalError(f"two fixtures need two positions with a complete program; in the box "
                            f"{[grid[0], grid[-1]]} only {found[0][1]} has one")
    pairs.sort(key=lambda item: item[0])
    return (pairs[0][1], pairs[0][2]), pairs[0][3]


def _check_columns(checks: Sequence[CollisionCheck | None] | None) -> dict:
    """The candidates table's ``clean`` (None: not checked) and ``clearance_m`` (the smallest, m) of programs'
    collision checks."""
    done = [c for c in checks or () if c is not None]
    if not done:
        return {"clean": None, "clearance_m": math.nan}
    return {"clean": len(done) == len(checks) and all(c.clean for c in done),
            "clearance_m": min(c.clearance for c in done)}


def _checked_best(best: tuple[tuple[Program, ...], Prediction], checked: Sequence[tuple], noise: float,
                  model: RobotModel, cell: Cell,
                  ) -> tuple[tuple[Program, ...], Prediction, tuple[CollisionCheck | None, ...]]:
    """The grid's best with its checked programs (:func:`checked`): predicted again when re-planning changed them;
    as it was, with the check of each program as planned, when the re-planned programs cannot be predicted."""
    programs = tuple(p for p, _ in checked)
    checks = tuple(c for _, c in checked)
    if all(new is old for new, old in zip(programs, best[0], strict=True)):
        return best[0], best[1], checks
    prediction = predicted(programs, noise)
    if prediction is None:
        return best[0], best[1], tuple(check_program(p, cell, model) for p in best[0])
    return programs, prediction, checks


def _aim(goals: Mapping[str, float] | None) -> str:
    return ("the targets chosen for the smallest worst std ratio against the thesis example" if goals is not None
            else f"the targets chosen for {', '.join(FAVOURED)}")


def _where(programs: Sequence[Program]):
    """The candidates table's ``fixture``: one position, or a tuple of them."""
    return programs[0].fixture if len(programs) == 1 else tuple(p.fixture for p in programs)


def _distinct(found: list) -> list:
    """``found`` (sorted best first) with one entry per fixture position, its best turn."""
    seen, out = set(), []
    for item in found:
        if item[1] not in seen:
            seen.add(item[1])
            out.append(item)
    return out
