"""A program's collision check: every target and the moves between them against the cell (:mod:`graphcal.cell`)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from graphcal.cell.check import DEFAULT_STEP, CollisionCheck, check_motion, clearances
from graphcal.cell.description import Cell, load_cell
from graphcal.program.docking import with_dock_moves
from graphcal.program.options import ProgramOptions
from graphcal.program.program import Program
from graphcal.program.tracking import Unreachable, excursion, tool_tilts
from graphcal.robot.ik import project_to_sphere
from graphcal.robot.kinematics import joint_jacobian
from graphcal.robot.model import RobotModel


def target_labels(program: Program) -> tuple[str, ...]:
    """Per target how the check names it: ``target 12 (spiral 3)``, ``target 0 (dock)``, the planned index."""
    return tuple(f"target {int(t)} ({f'spiral {int(s)}' if k == 'spiral' else k})"
                 for t, k, s in zip(program.target, program.kinds, program.spiral, strict=True))


def check_program(program: Program, cell: Cell | Path | str | None = None, model: RobotModel | None = None,
                  step: float = DEFAULT_STEP) -> CollisionCheck:
    """Check ``program`` for collisions in ``cell`` (a :class:`Cell`, a cell file, or None: the default cell).

    ``model`` is the robot the program runs on (default: the program's
    nominal robot); between two passes the rod stays in its dock.
    """
    cell = load_cell(cell)
    model = program.model() if model is None else model
    return check_motion(model, program.joints, program.fixture, program.rod_length, cell, passes=program.passes,
                        labels=target_labels(program), step=step, free=program.free)


#: Rounds of leaving out colliding targets before :func:`avoid_collisions` gives up.
MAX_ROUNDS = 6


def _left_out(program: Program, drop: dict[int, str], model: RobotModel, options: ProgramOptions) -> Program | None:
    """``program`` without the targets in ``drop`` (index -> reason); None when that cannot be run: a dock
    dropped, or a move left that takes the ball further off the sphere than ``options.max_excursion``."""
    if any(program.kinds[k] in FIXED_KINDS for k in drop):
        return None
    keep = np.ones(program.n_targets, dtype=bool)
    keep[list(drop)] = False
    q, passes = program.joints[keep], program.passes[keep]
    within = _on_sphere_moves(passes, program.free[keep])
    if within.any() and excursion(model, q, np.asarray(program.fixture), program.rod_length)[within].max() \
            > options.max_excursion:
        return None
    lost = tuple(Unreachable(int(program.target[k]), program.kinds[k], int(program.spiral[k]), why)
                 for k, why in sorted(drop.items()))
    return replace(program, joints=q, kinds=tuple(k for k, m in zip(program.kinds, keep, strict=True) if m),
                   spiral=program.spiral[keep], target=program.target[keep], wrist=program.wrist[keep],
                   passes=passes, unreachable=tuple(sorted((*program.unreachable, *lost), key=lambda u: u.target)))


#: A re-oriented target is turned until its clearance is this much above the cell's margin, m.
REORIENT_CLEARANCE = 2e-3
#: Targets either side of a re-oriented one that share its change, fading out.
REORIENT_BLEND = 8
#: Joint step of one re-orientation step, rad (the norm of the change).
REORIENT_STEP = 0.02
#: Re-orientation steps before a target is given up.
REORIENT_STEPS = 80
#: Within this of the cardan limit (rad) a re-orientation turns along the limit.
TILT_MARGIN = 0.03


def _reoriented(model: RobotModel, q: np.ndarray, fixture: np.ndarray, rod_length: float, cell: Cell,
                options: ProgramOptions) -> np.ndarray | None:
    """``q`` (n,) turned about its ball (the ball stays on the sphere: steps in the null space of the ball's
    Jacobian, up the clearance's gradient) until its clearance is :data:`REORIENT_CLEARANCE` above the
    margin; None when the joint limits or the cardan limit stop it first."""
    n = model.n_joints
    lo, hi = np.asarray(model.lower) + options.limit_margin, np.asarray(model.upper) - options.limit_margin
    goal, h, x = cell.margin + REORIENT_CLEARANCE, 1e-5, q.copy()
    for _ in range(REORIENT_STEPS):
        rows = np.vstack([x, x + h * np.eye(n), x - h * np.eye(n)])
        d = clearances(model, rows, fixture, cell)[0]
        if d[0] >= goal:
            return x
        jac = joint_jacobian(model, x[None])[0]
        null = np.eye(n) - np.linalg.pinv(jac) @ jac
        step = null @ ((d[1:n + 1] - d[n + 1:]) / (2 * h))
        tilt = tool_tilts(model, rows, fixture)
        if tilt[0] > options.tilt_limit - TILT_MARGIN:  # at the cardan limit: turn along it, not beyond
            up = null @ ((tilt[1:n + 1] - tilt[n + 1:]) / (2 * h))
            if step @ up > 0 and up @ up > 0:
                step = step - (step @ up) / (up @ up) * up
        if not np.linalg.norm(step) > 1e-9:
            return None
        x, ok = project_to_sphere(model, (x + REORIENT_STEP * step / np.linalg.norm(step))[None], fixture,
                                  rod_length)
        x = x[0]
        if not ok[0] or np.any(x < lo) or np.any(x > hi) or tool_tilts(model, x[None], fixture)[0] > options.tilt_limit:
            return None
    return None


#: the kinds of target the re-planning neither turns nor leaves out: the docks, and the tool's moves off the
#: sphere between passes
FIXED_KINDS = ("dock", "retract", "approach")


def _on_sphere_moves(passes: np.ndarray, free: np.ndarray) -> np.ndarray:
    """(N-1,) bool: the moves inside a pass between two targets on the sphere (not the moves between passes)."""
    return (passes[1:] == passes[:-1]) & ~free[1:] & ~free[:-1]


def _steps(program: Program, model: RobotModel) -> tuple[float, float]:
    """The largest excursion off the sphere (m) and joint step (rad) of the moves inside ``program``'s passes."""
    within = _on_sphere_moves(program.passes, program.free)
    if not within.any():
        return 0.0, 0.0
    off = excursion(model, program.joints, np.asarray(program.fixture), program.rod_length)[within]
    return float(off.max()), float(np.abs(np.diff(program.joints, axis=0))[within].max())


def _runnable(replanned: Program, original: Program, model: RobotModel, options: ProgramOptions) -> bool:
    """Whether ``replanned`` keeps the joint and cardan limits, and its moves the sphere and the joint step
    (``max_excursion``, ``max_joint_step``, or the ``original``'s own where it took more)."""
    q = replanned.joints
    lo, hi = np.asarray(model.lower), np.asarray(model.upper)
    if np.any(q < lo) or np.any(q > hi) or tool_tilts(model, q, replanned.fixture).max() > options.tilt_limit + 1e-9:
        return False
    off, step = _steps(replanned, model)
    off0, step0 = _steps(original, model)
    return off <= max(options.max_excursion, off0) and step <= max(options.max_joint_step, step0)


def reorient(program: Program, check: CollisionCheck, model: RobotModel, cell: Cell,
             options: ProgramOptions = ProgramOptions()) -> tuple[Program, int, int] | None:
    """``program`` re-planned about its collisions, every target on the sphere inside the joint and cardan
    limits: a target that collides is turned about its ball until clear (the targets
    :data:`REORIENT_BLEND` either side turned part of the way, so the motion stays smooth); a move that
    collides between two clear targets gets a via-point, the move's colliding pose put on the sphere and
    turned until clear. Targets a limit stops are left as they were. Returns the program, the number of
    targets turned and of via-points added; None when nothing could be turned, or a dock or a move
    between passes collides."""
    fixture = np.asarray(program.fixture)
    q = program.joints.copy()
    hit = {c.where for c in check.collisions if not c.on_move}
    vias: dict[int, np.ndarray] = {}
    free = program.free
    for c in check.collisions:
        if c.on_move and (program.passes[c.where] != program.passes[c.where + 1] or free[c.where]
                          or free[c.where + 1]):
            return None
        if (not c.on_move and program.kinds[c.where] in FIXED_KINDS) or c.where in vias:
            return None
        if c.on_move and not {c.where, c.where + 1} & hit:  # two clear ends: a via-point on the sphere
            start = q[c.where] + c.fraction * (q[c.where + 1] - q[c.where])
            on, ok = project_to_sphere(model, start[None], fixture, program.rod_length)
            via = _reoriented(model, on[0], fixture, program.rod_length, cell, options) if ok[0] else None
            if via is not None:
                vias[c.where] = via
        elif c.on_move:
            hit.update(k for k in (c.where, c.where + 1) if program.kinds[k] not in FIXED_KINDS)
    change: dict[int, np.ndarray] = {}
    for k in sorted(hit):  # first from its predecessor's change, so that a run of targets turns together
        turned = None
        for start in ([q[k] + change[k - 1]] if k - 1 in change else []) + [q[k]]:
            on, ok = project_to_sphere(model, start[None], fixture, program.rod_length)
            turned = _reoriented(model, on[0], fixture, program.rod_length, cell, options) if ok[0] else None
            if turned is not None:
                break
        if turned is not None:
            change[k] = turned - q[k]
    if not change and not vias:
        return None
    delta, weight = _blended(program, change)
    moved = np.flatnonzero(weight > 0)
    blended, ok = project_to_sphere(model, q[moved] + delta[moved], fixture, program.rod_length)
    keep = ok & (tool_tilts(model, blended, fixture) <= options.tilt_limit)  # a neighbour the blend tilts too far
    q[moved[keep]] = blended[keep]                                          # stays as it was
    if not all(keep[np.searchsorted(moved, k)] for k in change):
        return None
    replanned = _with_vias(replace(program, joints=q), vias)
    return (replanned, len(change), len(vias)) if _runnable(replanned, program, model, options) else None


def _blended(program: Program, change: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Each target's share of the turns ``change`` (target -> joint change, rad): the targets
    :data:`REORIENT_BLEND` either side of a turned one, in its pass and not fixed, take part of it, falling
    off linearly. Returns (joint changes (N, n) rad, weights (N,))."""
    q = program.joints
    delta, weight = np.zeros_like(q), np.zeros(len(q))
    for k, dk in change.items():
        for j in range(k - REORIENT_BLEND, k + REORIENT_BLEND + 1):
            w = 1.0 - abs(j - k) / (REORIENT_BLEND + 1)
            if 0 <= j < len(q) and program.passes[j] == program.passes[k] and program.kinds[j] not in FIXED_KINDS \
                    and w > weight[j]:
                delta[j], weight[j] = w * dk, w
    return delta, weight


def _with_vias(program: Program, vias: dict[int, np.ndarray]) -> Program:
    """``program`` with via-point ``vias[k]`` (joints, rad) inserted after target ``k`` (a transport target
    of the same planned index, pass and wrist configuration)."""
    if not vias:
        return program
    order = np.arange(program.n_targets)
    after = np.array(sorted(vias))
    rows = np.concatenate([order, after])
    position = np.concatenate([order, after + 0.5])
    idx = rows[np.argsort(position, kind="stable")]
    is_via = np.sort(position)
    is_via = is_via != np.floor(is_via)
    joints = program.joints[idx].copy()
    joints[is_via] = np.array([vias[k] for k in after])
    kinds = tuple("transport" if v else program.kinds[i] for i, v in zip(idx, is_via, strict=True))
    return replace(program, joints=joints, kinds=kinds, spiral=np.where(is_via, -1, program.spiral[idx]),
                   target=program.target[idx], wrist=program.wrist[idx], passes=program.passes[idx])


def avoid_collisions(program: Program, cell: Cell | Path | str | None = None, model: RobotModel | None = None,
                     options: ProgramOptions = ProgramOptions(), step: float = DEFAULT_STEP,
                     ) -> tuple[Program, CollisionCheck]:
    """``program`` re-planned about its collisions, and its check (whose ``replanned`` says how).

    The moves between passes are planned first (:func:`graphcal.program.docking.with_dock_moves`: the tool's
    retract from the docked ball, the change of configuration, the approach to the next dock), then checked
    with the rest.
    First every colliding target is turned about its ball and colliding moves get via-points
    (:func:`reorient`), up to :data:`MAX_ROUNDS` rounds; where that does not clear the program, the
    colliding targets are left out instead (of a colliding move, the target it goes to, or the one it
    comes from when that is a dock), each listed in :attr:`Program.unreachable` with the bodies and the
    distance, while the docks stay and the moves left keep the ball on the sphere. When neither clears
    it, ``program`` comes back as it was with its own check (not clean).
    """
    cell = load_cell(cell)
    model = program.model() if model is None else model
    program = with_dock_moves(program, model, options)
    first = check = check_program(program, cell, model, step)
    # a program planned with a wider cardan range (a scattered one) keeps it
    options = replace(options, cardan_limit=max(options.tilt_limit, float(program.tool_tilt(model).max())))
    current, turned, vias, lost = program, 0, 0, 0
    for _ in range(MAX_ROUNDS):  # first turn the colliding targets about their balls, keeping every target
        if check.clean:
            break
        step_taken = reorient(current, check, model, cell, options)
        if step_taken is None:
            break
        current, n_turned, n_vias = step_taken
        turned, vias = turned + n_turned, vias + n_vias
        check = check_program(current, cell, model, step)
    for _ in range(MAX_ROUNDS):  # then leave out the targets that still collide
        if check.clean:
            break
        drop: dict[int, str] = {}
        for c in check.collisions:
            k = c.where + 1 if c.on_move and current.kinds[c.where + 1] not in FIXED_KINDS else c.where
            drop.setdefault(k, f"collides{' on the move to it' if k != c.where else ''}: "
                               + c.describe(check.labels[c.where]).split(": ", 1)[1])
        shorter = _left_out(current, drop, model, options)
        if shorter is None:
            break
        current, lost = shorter, lost + len(drop)
        check = check_program(current, cell, model, step)
    if not check.clean:
        return program, first
    if current is program:
        return program, check
    done = [f"{turned} target(s) turned about the ball" if turned else "",
            f"{vias} via-point(s) added" if vias else "",
            f"{lost} target(s) left out (listed with the targets left out)" if lost else ""]
    return current, replace(check, replanned="; ".join([*filter(None, done), _before(first)]))


def _before(check: CollisionCheck) -> str:
    """The collisions a re-planning cleared, in a few words."""
    worst = min(check.collisions, key=lambda c: c.distance)
    return (f"before, {len(check.collisions)} target(s) and move(s) collided, at worst {worst.first} vs "
            f"{worst.second} {-worst.distance * 1e3:.1f} mm into each other")
