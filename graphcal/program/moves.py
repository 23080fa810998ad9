"""The moves of a scattered program: via-points on the sphere from one pose to the next, checked.

:func:`route` joins two poses of one configuration: a straight joint-space move pulled back onto the sphere
at via-points (:func:`graphcal.robot.ik.project_to_sphere`), split at midpoints with the tool turned
towards the fixture where it leaves the cardan range or the limits, or by way of the tool pointing at the
fixture; every move within the joint step, the ball within ``max_excursion`` of the sphere, clear of the
cell. :func:`solve_moves` answers many moves at once, the same answers; :func:`straight_joins` tries many
moves' straight joins at once and leaves :func:`route` of the others to the caller. SI units: m, rad.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from graphcal.cell.check import clearances, sample_motion
from graphcal.cell.description import Cell
from graphcal.program.configurations import arm_of, flips, near_turns_all, wrist_of
from graphcal.program.options import ProgramOptions
from graphcal.program.passes import flipped_wrist
from graphcal.program.tracking import excursion, tool_tilts, track_ik
from graphcal.robot.ik import project_to_sphere, spherical_wrist, tool_pose_ik
from graphcal.robot.kinematics import tool_positions
from graphcal.robot.model import RobotModel

#: rad inside the limits less the margin that the IK of :func:`upright` and of a scattered program's dock keeps
#: its joints: more than the projection onto the sphere after it moves them (the IK stops at 1e-9 m of the sphere)
LIMIT_INSET = 1e-6

#: the finest via-point spacing tried (rad of the largest joint move) before a move is given up
FINEST_STEP = 0.01


def solve_moves(model: RobotModel, centre: np.ndarray, rod_length: float, moves: list[tuple[np.ndarray, np.ndarray]],
            options: ProgramOptions) -> list[tuple[np.ndarray | None, str]]:
    """:func:`route` of every move ``(a, b)``, the same answers: the straight joins first, all together
    (:func:`_joins`), then :func:`route` of each move they do not join, from where its first try left it."""
    first = _joins(model, centre, rod_length, moves, options)
    return [(found[0], "") if found[0] is not None else route(model, centre, rod_length, a, b, options, found[1])
            for (a, b), found in zip(moves, first, strict=True)]


def straight_joins(model: RobotModel, centre: np.ndarray, rod_length: float, moves: list[tuple[np.ndarray, np.ndarray]],
                   options: ProgramOptions) -> list[tuple[np.ndarray | None, str | None]]:
    """The first try of every move ``(a, b)``, all together: ``(vias, "")`` where the straight move joins,
    else ``(None, first)`` with ``first`` what :func:`route` goes on from (``route(..., first)`` is then the
    move's answer, the one :func:`solve_moves` gives)."""
    return _joins(model, centre, rod_length, moves, options)


#: arc (rad, seen from the fixture) between the ball's waypoints on a move by way of the tool pointing at the fixture
ARC_STEP = 0.1


def route(model: RobotModel, centre: np.ndarray, rod_length: float, a: np.ndarray, b: np.ndarray,
           options: ProgramOptions, first: str | None = None) -> tuple[np.ndarray | None, str]:
    """Via-points from ``a`` to ``b`` (:func:`_join`); where the straight move leaves the cardan range or the
    limits, by way of the tool pointing at the fixture: upright at ``a``'s ball, along the great circle to
    ``b``'s ball (a waypoint every :data:`ARC_STEP` rad), then ``b``. ``first``: the outcome of the straight
    move's first try when it is known and did not join (:func:`_join`). The legs of the way round are tried
    together first (:func:`_joins`), then each that did not join on its own, in their order."""
    vias, why = _bisected(model, centre, rod_length, a, b, options, BISECTIONS, first)
    if vias is not None:
        return vias, why
    ways = upright_arc(model, centre, rod_length, a, b, options)
    if ways is None:
        return None, why + "; no way with the tool pointing at the fixture"
    out: list[np.ndarray] = []
    points = [a, *ways, b]
    legs = list(zip(points[:-1], points[1:], strict=True))
    for k, ((start, end), (leg, tried)) in enumerate(zip(legs, _joins(model, centre, rod_length, legs, options),
                                                         strict=True)):
        if leg is None:
            leg, leg_why = _join(model, centre, rod_length, start, end, options, tried)
            if leg is None:
                return None, f"{why}; by way of the tool pointing at the fixture: {leg_why}"
        out += list(leg) + ([end] if k + 1 < len(legs) else [])
    return np.array(out), ""


#: how many times a move that leaves the cardan range or the limits is split at a midpoint with the tool turned
#: towards the fixture, before it goes by way of the tool pointing at the fixture
BISECTIONS = 2


def _bisected(model: RobotModel, centre: np.ndarray, rod_length: float, a: np.ndarray, b: np.ndarray,
              options: ProgramOptions, depth: int, first: str | None = None) -> tuple[np.ndarray | None, str]:
    """:func:`_join` (``first`` as there), or, ``depth`` times over, the move split at its joint-space midpoint
    moved onto the sphere with the tool turned towards the fixture (:func:`upright`)."""
    vias, why = _join(model, centre, rod_length, a, b, options, first)
    if vias is not None or depth == 0:
        return vias, why
    mid, on = project_to_sphere(model, 0.5 * (a + b)[None], centre, rod_length)
    mid = upright(model, centre, mid[0], options) if on[0] else None
    if mid is None:
        return None, why
    ends = np.vstack([a, mid])
    arm, wrist = arm_of(model, ends), wrist_of(model, ends)
    if arm[0] != arm[1] or wrist[0] != wrist[1]:
        return None, why
    first, _ = _bisected(model, centre, rod_length, a, mid, options, depth - 1)
    second, _ = _bisected(model, centre, rod_length, mid, b, options, depth - 1) if first is not None else (None, "")
    if first is None or second is None:
        return None, why
    return np.vstack([first.reshape(-1, a.size), mid[None], second.reshape(-1, a.size)]), ""


def upright_arc(model: RobotModel, centre: np.ndarray, rod_length: float, a: np.ndarray, b: np.ndarray,
                 options: ProgramOptions) -> list[np.ndarray] | None:
    """Joints with the tool pointing at the fixture at ``a``'s ball, along the great circle, and at ``b``'s
    ball, in ``a``'s wrist and arm configuration (each IK from the one before), or None."""
    u, v = (tool_positions(model, np.array([a, b])) - centre) / rod_length
    angle = float(np.arccos(np.clip(u @ v, -1.0, 1.0)))
    n = max(1, int(math.ceil(angle / ARC_STEP)))
    if angle > 1e-9:
        w = (v - np.cos(angle) * u) / np.sin(angle)
        arc = [np.cos(t) * u + np.sin(t) * w for t in np.linspace(0.0, angle, n + 1)]
    else:
        arc = [u, v]
    ways = _closed_form_arc(model, centre, rod_length, arc, a, options)
    seed = ways[-1] if ways else a
    for direction in arc[len(ways):]:
        q = upright(model, centre, seed, options, centre + rod_length * direction)
        if q is None:
            return None
        ways.append(q)
        seed = q
    return ways


def upright(model: RobotModel, centre: np.ndarray, q: np.ndarray, options: ProgramOptions,
             ball: np.ndarray | None = None) -> np.ndarray | None:
    """Joints with the ball at ``ball`` (default: where ``q`` has it) and the tool pointing at the fixture (tilt 0,
    or at most half the cardan limit), in ``q``'s wrist and arm configuration, from ``q``; None when the IK does
    not get there inside the limits less the margin. Kept (:func:`_upright`): every way round from one pose
    starts with the same one."""
    ball = tool_positions(model, q[None]) if ball is None else np.asarray(ball, dtype=float)[None]
    found = _upright(model, np.asarray(centre, dtype=float).tobytes(), np.asarray(q, dtype=float).tobytes(),
                     ball.tobytes(), options)
    return None if found is None else found.copy()


@lru_cache(maxsize=4096)
def _upright(model: RobotModel, centre_bytes: bytes, q_bytes: bytes, ball_bytes: bytes,
             options: ProgramOptions) -> np.ndarray | None:
    """:func:`upright` of the arrays given as bytes (float64: the centre (3,), ``q`` (n,), the ball (1, 3))."""
    centre, q, ball = np.frombuffer(centre_bytes), np.frombuffer(q_bytes), np.frombuffer(ball_bytes).reshape(1, 3)
    rod = (centre - ball) / np.linalg.norm(centre - ball)
    # the IK's bounds a hair inside the margin: a joint it stops at the bound stays inside after the projection
    lower = np.asarray(model.lower) + options.limit_margin + LIMIT_INSET
    upper = np.asarray(model.upper) - options.limit_margin - LIMIT_INSET
    out = _upright_closed_form(model, ball[0], rod[0], q, options.limit_margin)
    if out is None:
        out, _, _ = track_ik(model, ball, rod, q[None], lower, upper)
    else:
        out = out[None]
    # onto the sphere to rounding (the tracker stops at 1e-9 m; and where the tilt task held the position back)
    out, on = project_to_sphere(model, out, centre, float(np.linalg.norm(centre - ball)))
    if not on[0] or not model.within_limits(out, tol=-options.limit_margin)[0]:
        return None
    if arm_of(model, out)[0] != arm_of(model, q[None])[0]:
        return None
    # the IK went over to the other wrist: the same flange pose there, where the wrist flips (else none)
    if wrist_of(model, out)[0] != wrist_of(model, q[None])[0]:
        out = flipped_wrist(model, out, options.limit_margin)[0] if flips(model) else None
        if out is None:
            return None
    return out[0] if tool_tilts(model, out, centre)[0] <= 0.5 * options.tilt_limit else None


#: the outcome of a straight move's first try (:func:`_joins`) that calls for finer via-points: a joint step or
#: the ball's excursion too large
FINER = "finer via-points"


def _upright_closed_form(model: RobotModel, ball: np.ndarray, axis: np.ndarray, q: np.ndarray,
                         margin: float) -> np.ndarray | None:
    """The joints :func:`upright`'s tracking IK converges to, in closed form where the robot allows it: the
    ball at ``ball`` with the tool z axis along ``axis``, in ``q``'s arm and wrist configuration, the branch
    (:func:`graphcal.robot.ik.tool_pose_ik`) nearest ``q``, its last joint at ``q``'s (turning it about the
    tool axis moves neither) and joints 4 and 6 turned by whole turns towards ``q``. None (the tracker then)
    where the robot has no closed form, the ball is off the last joint's axis, or the branch is not inside the
    limits less ``margin``."""
    if not _closed_form_upright(model):
        return None
    solutions, reached = tool_pose_ik(model, ball[None], _upright_frame(axis)[None])
    return _nearest_branch(model, solutions[0], _same_configuration(model, solutions[0], reached[0], q), q, margin)


def _upright_frame(axis: np.ndarray) -> np.ndarray:
    """A flange orientation (3, 3) with its z axis along ``axis`` (its turn about it is the last joint's)."""
    x = np.cross(axis, (1.0, 0.0, 0.0) if abs(axis[0]) < 0.9 else (0.0, 1.0, 0.0))
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(axis, x), axis])


def _same_configuration(model: RobotModel, solutions: np.ndarray, reached: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(..., 8) bool: the closed-form branches ``solutions`` (..., 8, n) reached and in ``q``'s arm and wrist
    configuration (neither depends on the last joint)."""
    ok = reached.copy()
    rows = solutions[ok]
    ok[ok] = (arm_of(model, rows) == arm_of(model, q[None])[0]) & (wrist_of(model, rows) == wrist_of(model, q[None])[0])
    return ok


def _nearest_branch(model: RobotModel, solutions: np.ndarray, ok: np.ndarray, q: np.ndarray,
                    margin: float) -> np.ndarray | None:
    """Of the branches ``solutions[ok]`` (8, n), with ``q``'s last joint and joints 4 and 6 turned towards ``q``,
    the nearest ``q``; None when there is none or it is not inside the limits less ``margin``."""
    candidates = solutions[ok]
    if not candidates.size:
        return None
    candidates[:, -1] = q[-1]
    candidates = near_turns_all(model, candidates, q, margin)
    best = candidates[int(np.argmin(np.abs(candidates - q).max(axis=1)))]
    return best if model.within_limits(best[None], tol=-margin)[0] else None


def _closed_form_arc(model: RobotModel, centre: np.ndarray, rod_length: float, arc: list[np.ndarray], a: np.ndarray,
                     options: ProgramOptions) -> list[np.ndarray]:
    """The first poses of :func:`upright_arc`'s way, each :func:`upright` of the one before, as far as they come
    from the closed form and pass :func:`upright`'s checks: the same poses, the closed-form branches of every
    waypoint solved at once and the checks made together."""
    if not _closed_form_upright(model) or not arc:
        return []
    balls = [(centre + rod_length * direction)[None] for direction in arc]
    axes = [((centre - ball) / np.linalg.norm(centre - ball))[0] for ball in balls]
    solutions, reached = tool_pose_ik(model, np.vstack(balls), np.array([_upright_frame(axis) for axis in axes]))
    ok = _same_configuration(model, solutions, reached, a)  # every pose keeps a's configurations
    ways, seed = [], a
    for k in range(len(arc)):
        pose = _nearest_branch(model, solutions[k], ok[k], seed, options.limit_margin)
        if pose is None:
            break
        ways.append(pose)
        seed = pose
    if not ways:
        return []
    poses = np.array(ways)
    radius = np.array([np.linalg.norm(centre - ball) for ball in balls[:len(ways)]])
    out, on = project_to_sphere(model, poses, centre, radius)
    here = np.vstack([a[None], out[:-1]])
    good = (on & model.within_limits(out, tol=-options.limit_margin) & (arm_of(model, out) == arm_of(model, here))
            & (wrist_of(model, out) == wrist_of(model, here))
            & (tool_tilts(model, out, centre) <= 0.5 * options.tilt_limit))
    # each pose as upright() gives it: where the projection moved one, the next was solved from another seed
    moved = np.any(out != poses, axis=1)
    stop = min(int(np.argmin(good)) if not good.all() else len(ways),
               int(np.argmax(moved)) + 1 if moved.any() else len(ways))
    return list(out[:stop])


@lru_cache(maxsize=32)
def _closed_form_upright(model: RobotModel) -> bool:
    """Whether :func:`_upright_closed_form` applies: a spherical wrist (:func:`graphcal.robot.ik.spherical_wrist`)
    whose last joint turns about the flange's z axis (alpha6 = 0) with the ball on that axis."""
    return (not spherical_wrist(model) and model.alpha[-1] == 0.0 and model.a[-1] == 0.0
            and model.tool[0] == 0.0 and model.tool[1] == 0.0)


def _join(model: RobotModel, centre: np.ndarray, rod_length: float, a: np.ndarray, b: np.ndarray,
          options: ProgramOptions, first: str | None = None) -> tuple[np.ndarray | None, str]:
    """Via-points (k, n) on the sphere from ``a`` to ``b`` (neither included), or (None, why). ``first``, the
    outcome of the first try (via-points ``min(max_joint_step, 0.2)`` rad apart) when it is known and did not
    join: why it failed, or :data:`FINER` (the tries go on from the next finer spacing)."""
    if first is not None and first != FINER:
        return None, first
    span = float(np.max(np.abs(b - a)))
    step = min(options.max_joint_step, 0.2) / (2.0 if first == FINER else 1.0)
    sign5, arm = wrist_of(model, a[None])[0], arm_of(model, a[None])[0]
    while step >= FINEST_STEP:
        n = max(1, int(math.ceil(span / step)))
        s = np.linspace(0.0, 1.0, n + 1)[1:-1, None]
        vias, on = project_to_sphere(model, a + s * (b - a), centre, rod_length)
        if vias.size:
            if not on.all():
                return None, "a via-point does not reach the sphere"
            if not model.within_limits(vias, tol=-options.limit_margin).all():
                return None, "the move leaves the joint limits"
            if np.max(tool_tilts(model, vias, centre)) > options.tilt_limit:
                return None, f"the move tilts the tool beyond the cardan limit {options.tilt_limit:.3f} rad"
            if np.any(wrist_of(model, vias) != sign5) or np.any(arm_of(model, vias) != arm):
                return None, "the move would change the wrist or arm configuration"
        path = np.vstack([a[None], vias, b[None]])
        if np.max(np.abs(np.diff(path, axis=0))) <= options.max_joint_step and \
                np.max(excursion(model, path, centre, rod_length)) <= options.max_excursion:
            return (vias, "") if options.cell is None else _clear(model, centre, path, vias, options.cell)
        step /= 2
    return None, (f"no joint move from the previous target stays within {options.max_excursion} m of the sphere "
                  f"with via-points {FINEST_STEP} rad apart")


def _joins(model: RobotModel, centre: np.ndarray, rod_length: float, moves: list[tuple[np.ndarray, np.ndarray]],
           options: ProgramOptions) -> list[tuple[np.ndarray | None, str | None]]:
    """For every move ``(a, b)``, :func:`_join`'s first try (via-points at ``min(max_joint_step, 0.2)`` rad), all
    moves' via-points moved onto the sphere, checked and collision-checked together: ``(vias, "")`` where that
    try joins, else ``(None, why)`` with :func:`_join`'s reason, or :data:`FINER` where it would try finer
    via-points (None: not tried)."""
    out: list[tuple[np.ndarray | None, str | None]] = [(None, None)] * len(moves)
    step = min(options.max_joint_step, 0.2)
    if not moves or step < FINEST_STEP:
        return out
    n = model.n_joints
    counts = [max(1, int(math.ceil(float(np.max(np.abs(b - a))) / step))) - 1 for a, b in moves]
    starts = np.concatenate([[0], np.cumsum(counts)])
    rows = [a + np.linspace(0.0, 1.0, c + 2)[1:-1, None] * (b - a) for (a, b), c in zip(moves, counts, strict=True)]
    vias, on = project_to_sphere(model, np.vstack(rows) if starts[-1] else np.zeros((0, n)), centre, rod_length)
    ends = np.array([a for a, _ in moves])
    # the first check each via-point fails, in _join's order (0: none)
    failed = np.zeros(len(vias), dtype=int)
    if vias.size:
        owner = np.repeat(np.arange(len(moves)), counts)
        same = ((wrist_of(model, vias) == wrist_of(model, ends)[owner])
                & (arm_of(model, vias) == arm_of(model, ends)[owner]))
        checks = (on, model.within_limits(vias, tol=-options.limit_margin),
                  tool_tilts(model, vias, centre) <= options.tilt_limit, same)
        for code, ok in reversed(list(enumerate(checks, start=1))):
            failed[~ok] = code
    reasons = {1: "a via-point does not reach the sphere", 2: "the move leaves the joint limits",
               3: f"the move tilts the tool beyond the cardan limit {options.tilt_limit:.3f} rad",
               4: "the move would change the wrist or arm configuration"}
    paths = [np.vstack([a[None], vias[starts[k]:starts[k + 1]], b[None]]) for k, (a, b) in enumerate(moves)]
    mids = np.vstack([0.5 * (p[1:] + p[:-1]) for p in paths])
    off = np.abs(np.linalg.norm(tool_positions(model, mids) - centre, axis=1) - rod_length)
    mid_starts = np.concatenate([[0], np.cumsum([len(p) - 1 for p in paths])])
    joined = []
    for k, p in enumerate(paths):
        codes = failed[starts[k]:starts[k + 1]]
        if codes.any():
            out[k] = (None, reasons[int(codes[codes > 0].min())])
        elif np.max(np.abs(np.diff(p, axis=0))) <= options.max_joint_step and \
                np.max(off[mid_starts[k]:mid_starts[k + 1]]) <= options.max_excursion:
            joined.append(k)
        else:
            out[k] = (None, FINER)
    if options.cell is not None and joined:
        samples = [sample_motion(paths[k])[0] for k in joined]
        clear, which, names = clearances(model, np.vstack(samples), centre, options.cell, within=options.cell.margin)
        bounds = np.concatenate([[0], np.cumsum([len(x) for x in samples])])
        kept = []
        for i, k in enumerate(joined):
            s = bounds[i] + int(np.argmin(clear[bounds[i]:bounds[i + 1]]))
            if clear[s] > options.cell.margin:
                kept.append(k)
            else:
                out[k] = (None, _collides(names[which[s]], clear[s]))
        joined = kept
    for k in joined:
        out[k] = (vias[starts[k]:starts[k + 1]], "")
    return out


def _collides(pair: tuple[str, str], clearance: float) -> str:
    a, b = pair
    return f"the move collides: {a} vs {b}, {max(0.0, -clearance) * 1e3:.1f} mm into each other"


def _clear(model: RobotModel, centre: np.ndarray, path: np.ndarray, vias: np.ndarray, cell: Cell
           ) -> tuple[np.ndarray | None, str]:
    """``(vias, "")`` when the move ``path`` (its samples :data:`graphcal.cell.check.DEFAULT_STEP` apart)
    stays clear of ``cell``, the rod and the robot's own links by more than the cell's margin, else
    ``(None, why)``, naming the bodies."""
    why = _collision(model, centre.tobytes(), path.tobytes(), path.shape, cell)
    return (vias, "") if not why else (None, why)


@lru_cache(maxsize=8192)
def _collision(model: RobotModel, centre: bytes, path: bytes, shape: tuple[int, ...], cell: Cell) -> str:
    """Why the move ``path`` (bytes of a (k, n) array) collides, or ""; kept, since a scattered program's
    rounds of planning try the same moves again."""
    samples, _, _ = sample_motion(np.frombuffer(path).reshape(shape))
    clear, which, names = clearances(model, samples, np.frombuffer(centre), cell, within=cell.margin)
    k = int(np.argmin(clear))
    if clear[k] > cell.margin:
        return ""
    return _collides(names[which[k]], clear[k])
