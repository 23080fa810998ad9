"""Programs of several dock-to-dock passes: both wrist configurations, and spirals split where one pass fails.

The robot takes the ball-bar at its dock, runs spirals on the sphere and
leaves the ball-bar in the dock again. Between two such **passes** it may
change its configuration freely (the rod is not attached), so

- the second wrist configuration (thesis 6.1) is a second pass:
  :func:`with_both_wrists` runs every pass again with ``q4 +/- pi, -q5,
  q6 +/- pi`` (the same flange pose, so the same ball and tool axis);
- spirals that cannot be run one after the other (the IK winds a joint up
  to its limit and the tool can no longer return to the dock within the
  cardan limit) run in more passes, each starting from the dock afresh:
  :func:`solve_passes`, the fewest passes found by taking, from each
  start, the longest run of spirals whose pass can be completed. A spiral
  that cannot be completed even on its own is left out and named in
  :attr:`~graphcal.program.program.Program.pass_note`.

:func:`make_program` plans the targets, solves the passes and adds the
flipped wrist; :func:`program_or_one_wrist` falls back to one wrist
configuration (at its own spacing) when the flip leaves the limits.
SI units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

import numpy as np

from graphcal.program.chains import reused_prefixes, solve_chains_together
from graphcal.program.follow import track_path
from graphcal.program.options import ProgramError, ProgramOptions
from graphcal.program.program import Program
from graphcal.program.spirals import TargetPath, plan_targets
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import forward
from graphcal.robot.model import RobotModel


def solve_path(model: RobotModel, path: TargetPath, options: ProgramOptions = ProgramOptions(),
               robot: str | None = None) -> Program:
    """IK of the nominal ``model`` for every planned target, in order, on one arm configuration.

    Each target is warm-started from the previous solution (plus a linear
    predictor from the two before); the first reachable target starts from
    ``options.start`` or from the best of a batch of seeds. Targets that
    fail (see :mod:`graphcal.program.tracking`) are reported in
    :attr:`Program.unreachable` and left out.

    Parameters
    ----------
    model : RobotModel (the nominal robot)
    path : TargetPath
    options : ProgramOptions (limit margin, joint step, start, tolerance)
    robot : robot spec stored in the program (default ``model.name``)

    Returns
    -------
    Program
    """
    tracked = track_path(model, path, options)
    idx = tracked.target
    return Program(
        robot=robot or model.name, fixture=tuple(path.centre), rod_length=path.rod_length, joints=tracked.joints,
        kinds=tuple(path.kinds[i] for i in idx), spiral=path.spiral[idx], target=idx, n_planned=path.n_targets,
        unreachable=tracked.unreachable, path=path,
    )


def _pass(model: RobotModel, fixture: Sequence[float], rod_length: float, options: ProgramOptions,
          directions: Sequence[Sequence[float]], robot: str | None) -> Program:
    return solve_path(model, plan_targets(fixture, rod_length, replace(options, directions=tuple(directions))),
                      options, robot=robot)


#: :attr:`ProgramOptions.centring` of the second try at a spiral whose pass fails even on its own: a pull to
#: the middle of the joint ranges strong enough to unwind joint 4 where the spiral crosses the wrist singularity
RETRY_CENTRING = 1.0


def solve_passes(model: RobotModel, fixture: Sequence[float], rod_length: float,
                 options: ProgramOptions = ProgramOptions(), robot: str | None = None) -> Program:
    """All spirals of ``options.directions`` in one pass when it can be completed; else in the fewest passes
    (greedy: from each start the longest run of spirals that can be completed), when ``options.split``.

    Spirals keep their direction's index (0-based) in ``Program.spiral``.
    When no pass can be completed the one-pass program is returned, with
    its :attr:`~graphcal.program.program.Program.incomplete` reason.

    The trial passes from one start share their dock, transport and first
    spirals: the IK solves that prefix once (:func:`reused_prefixes`).
    """
    with reused_prefixes():
        return _solve_passes(model, fixture, rod_length, options, robot)


def _solve_passes(model: RobotModel, fixture: Sequence[float], rod_length: float, options: ProgramOptions,
                  robot: str | None) -> Program:
    directions = options.directions
    whole = _pass(model, fixture, rod_length, options, directions, robot)
    if not whole.incomplete or not options.split or len(directions) == 1 or int(whole.target[0]) != 0:
        return whole  # (an unreachable start dock is every pass's start dock)
    parts: list[tuple[int, Program]] = []
    left_out: list[str] = []
    retried: list[int] = []
    start = 0
    while start < len(directions):
        longest = len(directions) - 1 if start == 0 else len(directions)  # the whole pass is known to fail
        if start == 0:  # the trials from the first start, and the longest trial from every other start
            _solve_trials(model, fixture, rod_length, options, [directions[:stop] for stop in range(longest, 0, -1)]
                          + [directions[first:] for first in range(1, len(directions))])
        for stop in range(longest, start, -1):
            part = _pass(model, fixture, rod_length, options, directions[start:stop], robot)
            if not part.incomplete:
                parts.append((start, part))
                break
            if stop == longest and start > 0:
                _solve_trials(model, fixture, rod_length, options,
                              [directions[start:shorter] for shorter in range(stop - 1, start, -1)])
        else:  # the spiral alone: once more with a stronger pull to the middle of the joint ranges
            stop = start + 1
            retry = replace(options, centring=max(options.centring, RETRY_CENTRING))
            alone = _pass(model, fixture, rod_length, retry, directions[start:stop], robot)
            if alone.incomplete:
                left_out.append(f"spiral {start} ({short_reason(alone.incomplete)})")
            else:
                parts.append((start, alone))
                retried.append(start)
        start = stop
    if not parts:
        return whole
    runs = [f"{s}" if p.n_spirals <= 1 else f"{s}-{s + p.n_spirals - 1}" for s, p in parts]
    note = (f"the spirals in one pass cannot be completed ({short_reason(whole.incomplete)}); they run in "
            f"{len(parts)} passes, spirals {', '.join(runs)}")
    if retried:
        note += (f"; spiral(s) {', '.join(map(str, retried))} with the IK's centring {RETRY_CENTRING:g} "
                 f"(not {options.centring:g}): joint 4 winds up to its limit otherwise")
    if left_out:
        note += f"; left out, no pass with it can be completed: {'; '.join(left_out)}"
    return _joined(parts, note)


def _solve_trials(model: RobotModel, fixture: Sequence[float], rod_length: float, options: ProgramOptions,
                  trials: Sequence[Sequence[Sequence[float]]]) -> None:
    """Solve the guides' IK of the trial passes ``trials`` (their spiral directions) together, after the
    longest trial from the same start: each only on its way back to the dock after the spirals it shares
    (:func:`~graphcal.program.chains.solve_chains_together`); the passes are planned as before, finding
    their guides solved."""
    lower = np.asarray(model.lower) + options.limit_margin
    upper = np.asarray(model.upper) - options.limit_margin
    if model.n_joints != 6 or not model.chain.plans_programs or np.any(lower >= upper) or not trials:
        return
    guides = []
    for directions in trials:
        guide = replace(options, directions=tuple(directions),
                        spiral=replace(options.spiral, spacing=options.motion_spacing))
        try:  # the trial's guide (TargetPath.guide: the same targets at the motion spacing)
            guides.append(plan_targets(fixture, rod_length, guide))
        except ProgramError:
            continue  # (the trial's own planning says so, if it is reached)
    solve_chains_together(model, guides, options, lower, upper)


def short_reason(incomplete: str) -> str:
    """'the end dock (target 342) is unreachable (...)' out of :attr:`Program.incomplete`."""
    return incomplete.split(": ", 1)[-1].split(", so ", 1)[0]


def _joined(parts: Sequence[tuple[int, Program]], note: str) -> Program:
    """Passes (each with the index of its first spiral) one after the other: targets and spirals numbered on."""
    offsets = np.cumsum([0] + [p.n_planned for _, p in parts])
    unreachable = tuple(replace(u, target=u.target + int(off), spiral=u.spiral + first if u.spiral >= 0 else -1)
                        for (first, p), off in zip(parts, offsets[:-1], strict=True) for u in p.unreachable)
    head = parts[0][1]
    return replace(
        head, joints=np.vstack([p.joints for _, p in parts]), kinds=sum((p.kinds for _, p in parts), ()),
        spiral=np.concatenate([np.where(p.spiral >= 0, p.spiral + first, -1) for first, p in parts]),
        target=np.concatenate([p.target + int(off) for (_, p), off in zip(parts, offsets[:-1], strict=True)]),
        n_planned=int(offsets[-1]), unreachable=unreachable, path=None,
        wrist=np.zeros(sum(p.n_targets for _, p in parts), dtype=int),
        passes=np.concatenate([np.full(p.n_targets, i) for i, (_, p) in enumerate(parts)]), pass_note=note,
    )


def flipped_wrist(model: RobotModel, joints: np.ndarray, margin: float) -> tuple[np.ndarray | None, str]:
    """``joints`` (N, 6) rad in the other wrist configuration, ``q4 +/- pi, -q5, q6 +/- pi``, with the signs
    that keep every target inside the limits less ``margin``; (None, why) when no signs do.

    For a spherical wrist (joints 4-6 meeting in one point) the flange pose, so the ball and the tool
    axis, is the same in both configurations.
    """
    tried = []
    for s4 in (math.pi, -math.pi):
        for s6 in (math.pi, -math.pi):
            flipped = np.array(joints, dtype=float)
            flipped[:, 3] += s4
            flipped[:, 4] *= -1.0
            flipped[:, 5] += s6
            inside = model.within_limits(flipped, tol=-margin)
            if inside.all():
                return flipped, ""
            tried.append(int((~inside).sum()))
    return None, (f"the flipped wrist leaves the joint limits at {min(tried)} of {len(joints)} targets "
                  "whichever way joints 4 and 6 turn")


def with_both_wrists(program: Program, model: RobotModel, options: ProgramOptions) -> Program:
    """``program`` run again with the wrist flipped (``ProgramOptions.wrist == "both"``): every pass whose
    flip stays inside the joint limits once more after the last, with the same spirals, transport paths and
    docks; target indices, spirals and passes numbered on. The program itself when asked for one
    configuration, when it cannot be completed, or (with the reason in ``wrist_note``) when no pass flips
    inside the limits or the wrist is not spherical; the passes that do not flip are named there too."""
    if options.wrist != "both" or program.incomplete or model.n_joints != 6:
        return program
    flips, notes = [], []
    for p in range(program.n_passes):
        rows = np.flatnonzero(program.passes == p)
        flipped, why = flipped_wrist(model, program.joints[rows], options.limit_margin)
        if flipped is None:
            notes.append(why if program.n_passes == 1 else f"pass {p}: {why}")
        else:
            flips.append((rows, flipped))
    if not flips:
        return replace(program, wrist_note="; ".join(notes))
    rows = np.concatenate([r for r, _ in flips])
    flipped = np.vstack([f for _, f in flips])
    moved = float(np.max(np.abs(forward(model, flipped) - forward(model, program.joints[rows]))))
    if moved > 1e-9:  # the identity holds for a spherical wrist with joint 4-5 and 5-6 axes at right angles
        return replace(program, wrist_note=f"the flipped wrist moves the flange by up to {moved:.1e} (m or rad): "
                                           "the wrist is not spherical")
    n, k = program.n_planned, program.n_spirals
    bounds = [(int(program.target[r[0]]), int(program.target[r[-1]])) for r, _ in flips]
    shifted = tuple(replace(u, target=u.target + n, spiral=u.spiral + k if u.spiral >= 0 else -1)
                    for u in program.unreachable if any(a <= u.target <= b for a, b in bounds))
    again = np.cumsum(np.concatenate([[0], program.passes[rows][1:] != program.passes[rows][:-1]]))
    note = ("; ".join(notes) + " (the other passes run in both configurations)") if notes else ""
    return replace(
        program, joints=np.vstack([program.joints, flipped]),
        kinds=program.kinds + tuple(program.kinds[i] for i in rows),
        spiral=np.concatenate([program.spiral, np.where(program.spiral[rows] >= 0, program.spiral[rows] + k, -1)]),
        target=np.concatenate([program.target, program.target[rows] + n]), n_planned=2 * n,
        unreachable=program.unreachable + shifted, path=None,
        wrist=np.concatenate([np.zeros(program.n_targets, int), np.ones(rows.size, int)]),
        passes=np.concatenate([program.passes, again + program.n_passes]), wrist_note=note,
    )


def plan_program(model: RobotModel, fixture: Sequence[float], rod_length: float,
                 options: ProgramOptions = ProgramOptions(), robot: str | None = None) -> Program:
    """Targets, passes (:func:`solve_passes`) and the flipped wrist (:func:`with_both_wrists`) for one fixture."""
    return with_both_wrists(solve_passes(model, fixture, rod_length, options, robot=robot), model, options)


def make_program(robot: str | RobotModel, fixture: Sequence[float], rod_length: float,
                 options: ProgramOptions = ProgramOptions()) -> Program:
    """Plan the targets and solve the IK: the whole program for a robot, fixture and rod.

    Parameters
    ----------
    robot : built-in robot name, robot TOML path, or a RobotModel
    fixture : (3,) fixture centre, m, base frame
    rod_length : rod length (sphere radius), m
    options : ProgramOptions
    """
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    return plan_program(model, fixture, rod_length, options, robot=robot if isinstance(robot, str) else model.name)


def first_complete_program(model: RobotModel, centres: Sequence[Sequence[float]], rod_length: float,
                           options: ProgramOptions = ProgramOptions(), robot: str | None = None,
                           ) -> tuple[Program, list[tuple[tuple[float, ...], str]]]:
    """The program of the first fixture centre in ``centres`` (m) whose program can be completed.

    Returns that program and the centres tried before it with why each
    failed (``Program.incomplete``). When none completes, the first
    centre's program is returned (with its ``incomplete`` reason) and every
    centre is listed.
    """
    tried: list[tuple[tuple[float, ...], str]] = []
    first = None
    for centre in centres:
        program = plan_program(model, tuple(centre), rod_length, options, robot=robot)
        if not program.incomplete:
            return program, tried
        first = first or program
        tried.append((tuple(float(c) for c in centre), program.incomplete))
    if first is None:
        raise ProgramError("no fixture centre to plan a program for")
    return first, tried


def program_or_one_wrist(model: RobotModel, centres: Sequence[Sequence[float]], rod_length: float,
                         both: ProgramOptions, one: ProgramOptions, robot: str | None = None,
                         ) -> tuple[Program, list[tuple[tuple[float, ...], str]], ProgramOptions]:
    """:func:`first_complete_program` with ``both`` (asking for both wrist configurations); when its
    program runs one configuration only, the program with ``one`` instead (its spacing is for one pass, so
    the pose count holds), with the reason in ``wrist_note``. Returns the program, the centres tried before
    it, and the options used. Both share their guide's IK where their spirals agree (:func:`reused_prefixes`)."""
    with reused_prefixes():
        return _program_or_one_wrist(model, centres, rod_length, both, one, robot)


def _program_or_one_wrist(model: RobotModel, centres: Sequence[Sequence[float]], rod_length: float,
                          both: ProgramOptions, one: ProgramOptions, robot: str | None,
                          ) -> tuple[Program, list[tuple[tuple[float, ...], str]], ProgramOptions]:
    program, tried = first_complete_program(model, centres, rod_length, both, robot)
    if both.wrist != "both" or program.wrist.any():
        return program, tried, both
    note = program.wrist_note or "the program in the IK's configuration cannot be completed"
    program, tried = first_complete_program(model, centres, rod_length, one, robot)
    return replace(program, wrist_note=note), tried, one

