"""Scattered programs: recorded poses spread over the whole sphere and the cardan's range of tool tilts.

A spiral program (:mod:`graphcal.program.spirals`) visits caps of the
sphere with a rosette of tool tilts: it leaves much of the (ball position,
tool tilt) space a ball-bar can take unvisited, and the wrist parameters
are seen worst there. A scattered program records given poses
instead, typically chosen from :func:`reachable_poses` (random joint
positions moved onto the sphere, kept where the ball-bar can take them).
Each wrist configuration runs as one pass: dock, the poses in a
nearest-neighbour tour, dock. Between two consecutive targets the joints
move along a straight line in joint space, pulled back onto the sphere at
via-points (:func:`graphcal.robot.ik.project_to_sphere`, transport targets)
so that no joint moves more than ``ProgramOptions.max_joint_step`` between
targets and the ball leaves the sphere by at most ``max_excursion`` at the
joint-space midpoints; every via-point stays inside the joint limits less
``limit_margin``, within the cardan limit and in the pass's wrist and arm
configuration. A pose that cannot be reached that way from the last one
kept is left out and listed in :attr:`Program.unreachable`. The moves are
:mod:`graphcal.program.moves`, the configurations :mod:`graphcal.program.configurations`. SI units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from graphcal.cell.check import clearances
from graphcal.program.configurations import (
    arm_of,
    elbow_of,
    flips,
    near_turns_all,
    turnable,
    wrist_of,
    wrist_passes,
    wrist_singularity,
)
from graphcal.program.moves import LIMIT_INSET, route, straight_joins
from graphcal.program.options import ProgramError, ProgramOptions
from graphcal.program.passes import flipped_wrist
from graphcal.program.program import Program
from graphcal.program.tracking import Unreachable, tilts_of, tool_tilts, track_ik
from graphcal.robot.ik import project_to_sphere
from graphcal.robot.kinematics import link_frames, tool_points_and_axes, tool_positions
from graphcal.robot.model import RobotModel

#: how many kept poses a pose is tried from (each time the nearest not yet tried) before it is left out
RETRIES = 3
#: the passes a wrist configuration may take: the poses its tour does not join (at least :data:`MIN_PASS_POSES`
#: of them) are planned as a further pass from a dock pose of their own
PASSES_PER_WRIST = 3
MIN_PASS_POSES = 10


def reachable_poses(model: RobotModel, fixture: Sequence[float], rod_length: float, n_draws: int,
                    cardan_limit: float, seed: int = 0, limit_margin: float = 0.02, floor: float = 0.05,
                    arm_sign: float = 1.0) -> np.ndarray:
    """Joint positions (M, n) rad on the sphere of ``rod_length`` m about ``fixture`` from ``n_draws``
    uniform random draws inside the joint limits: those that converge onto it within the limits less
    ``limit_margin`` rad, with the tool z axis within ``cardan_limit`` rad of the rod (ball -> fixture),
    the ball above ``floor`` m, the arm configuration ``arm_sign`` (:func:`graphcal.program.tracking._arm_sign`)
    and the robot facing the fixture (:func:`_facing`)."""
    rng = np.random.default_rng(seed)
    lower, upper = np.asarray(model.lower), np.asarray(model.upper)
    draws = lower + (upper - lower) * rng.random((n_draws, model.n_joints))
    kept = []
    within = (lower + limit_margin, upper - limit_margin)
    for start in range(0, n_draws, DRAW_CHUNK):
        q, on = project_to_sphere(model, draws[start:start + DRAW_CHUNK], np.asarray(fixture, dtype=float),
                                  rod_length, within=within)
        q = q[on & model.within_limits(q, tol=-limit_margin)]
        point, axis = tool_points_and_axes(model, q)  # the tests one after another, each on the rows left
        above = point[:, 2] > floor
        q = q[above][tilts_of(point[above], axis[above], fixture) <= cardan_limit]
        q = q[arm_of(model, q) == arm_sign]
        kept.append(q[_facing(model, q, fixture)])
    return np.vstack(kept) if kept else np.zeros((0, model.n_joints))


#: draws moved onto the sphere at a time by :func:`reachable_poses` (the same poses; arrays that stay in the
#: cache instead of being mapped and unmapped by the allocator at every step)
DRAW_CHUNK = 16384


def _facing(model: RobotModel, q: np.ndarray, fixture: Sequence[float]) -> np.ndarray:
    """(N,) bool: the robot faces the fixture (joint 1 within 90 deg of its azimuth, the wrist point on its side of
    the base): the branch a program's tour stays in. Reaching the sphere over the robot's own head, backwards,
    is another branch, which straight joint moves cannot join (and which would pass the ball-bar over the robot)."""
    azimuth = math.atan2(fixture[1], fixture[0])
    if math.hypot(fixture[0], fixture[1]) < 1e-9:
        return np.ones(q.shape[0], dtype=bool)
    wrist = link_frames(model, q)[:, min(4, model.n_joints - 1), :2, 3]
    return (np.cos(q[:, 0] - azimuth) > 0) & (wrist @ np.asarray(fixture[:2], dtype=float) > 0)


def _wrist_masks(model: RobotModel, q: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """The passes' rows of ``q``, each with its wrist index: :func:`wrist_of` >= 0 (0) and < 0 (1), or every
    row (0)."""
    if not wrist_passes(model):
        return [(0, np.ones(q.shape[0], dtype=bool))]
    sign = wrist_of(model, q)
    return [(0, sign >= 0), (1, sign < 0)]


def _pass_of(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """(M,) the wrist index of every row's pass (:func:`_wrist_masks`)."""
    out = np.zeros(q.shape[0], dtype=int)
    for wrist, mask in _wrist_masks(model, q):
        out[mask] = wrist
    return out


def pass_docks(program: Program) -> dict[tuple[int, int], np.ndarray]:
    """The dock joints of every pass of a scattered program (its first target), by ``(wrist index, the pass's
    number among that wrist's)``."""
    out: dict[tuple[int, int], np.ndarray] = {}
    seen: dict[int, int] = {}
    for p in np.unique(program.passes):
        first = int(np.flatnonzero(program.passes == p)[0])
        wrist = int(program.wrist[first])
        sub = seen.get(wrist, 0)
        seen[wrist] = sub + 1
        if program.kinds[first] == "dock":
            out[(wrist, sub)] = program.joints[first]
    return out


def tour_order(model: RobotModel, program: Program, poses: np.ndarray) -> np.ndarray:
    """(K,) the order in which a tour replaying ``program`` visits ``poses`` (K, n) rad: a pose the program
    records (to whole turns of the :func:`graphcal.program.configurations.turnable` joints) where the program
    records it, another one inserted into its wrist configuration's pass where it lengthens the tour least (the
    tour's distance: the largest move of every joint but the last, turnable joints to whole turns)."""
    recorded = program.joints[program.recorded]
    turn = list(turnable(model))
    n = model.n_joints

    def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # row by row (broadcast)
        diff = a - b
        diff[..., turn] = np.remainder(diff[..., turn] + math.pi, 2 * math.pi) - math.pi
        return np.abs(diff[..., :n - 1]).max(axis=-1)

    order = np.full(len(poses), np.inf)
    if not recorded.size:
        return np.arange(len(poses), dtype=float)
    diff = poses[:, None, :] - recorded[None]
    diff[..., turn] = np.remainder(diff[..., turn] + math.pi, 2 * math.pi) - math.pi
    gap = np.abs(diff).max(axis=2)
    same = gap.min(axis=1) < 1e-12
    order[same] = np.argmin(gap[same], axis=1).astype(float)
    passes, own = _pass_of(model, recorded), _pass_of(model, poses)
    for k in np.flatnonzero(~same):
        rows = np.flatnonzero(passes == own[k])
        if not rows.size:
            order[k] = len(recorded) + k
            continue
        to = distance(poses[k][None], recorded[rows])
        between = distance(recorded[rows[:-1]], recorded[rows[1:]]) if rows.size > 1 else np.zeros(0)
        cost = np.concatenate([[to[0]], to[:-1] + to[1:] - between, [to[-1]]])  # before the first .. after the last
        best = int(np.argmin(cost))
        before = rows[best - 1] if best > 0 else rows[0] - 1.0
        after = rows[best] if best < rows.size else rows[-1] + 1.0
        order[k] = 0.5 * (before + after) + 1e-6 * k  # several in one gap: in their own order
    return order


#: the dock directions :func:`dock_direction` tries, as (tilt from straight up towards the robot's base, rad)
DOCK_TILTS = (0.0, math.radians(30), math.radians(60))
#: the share of a pool's poses a dock direction must dock to be taken (a few poses that dock only tilted, as the
#: Panda's with its wrist bent back, leave the dock straight up)
DOCK_SHARE = 0.5


def dock_direction(model: RobotModel, fixture: Sequence[float], rod_length: float, q: np.ndarray,
                   options: ProgramOptions = ProgramOptions()) -> tuple[float, float, float] | None:
    """The dock's direction from the fixture for a scattered program through ``q`` (M, n) rad: ``options.dock``
    when given, else the first of :data:`DOCK_TILTS` (straight up, None, then tilted towards the robot's base,
    where a small robot still points its tool at the fixture) that docks at least :data:`DOCK_SHARE` of the rows
    of ``q`` (:func:`docked`), else the one that docks the most. One direction for every pass: the ball-bar is
    left in one dock and taken from it."""
    if options.dock is not None or not q.shape[0]:
        return options.dock
    centre = np.asarray(fixture, dtype=float)
    inwards = -centre[:2] / max(float(np.linalg.norm(centre[:2])), 1e-12)
    best, most = None, -1
    for tilt in DOCK_TILTS:
        direction = None if tilt == 0.0 else (float(math.sin(tilt) * inwards[0]), float(math.sin(tilt) * inwards[1]),
                                             float(math.cos(tilt)))
        n = int(docked(model, fixture, rod_length, q, replace(options, dock=direction)).sum())
        if n >= DOCK_SHARE * q.shape[0]:
            return direction
        if n > most:
            best, most = direction, n
    return best


def docked(model: RobotModel, fixture: Sequence[float], rod_length: float, q: np.ndarray,
           options: ProgramOptions = ProgramOptions()) -> np.ndarray:
    """(M,) bool: the rows of ``q`` (M, n) rad in a wrist configuration (:func:`_wrist_groups`) and elbow branch
    (:func:`graphcal.program.configurations.elbow_of`) that has a dock (:func:`_dock`, from its first poses, as
    :func:`scatter_program` plans a pass): a pass can be run through them. (The Panda's wrist bent back,
    q6 > pi, cannot point the tool down at the default dock; the Gen3 lite leaning back with its elbow bent
    the other way cannot point it at the tilted dock.)"""
    keep = np.zeros(q.shape[0], dtype=bool)
    if not wrist_passes(model):
        masks = [keep | True]
    else:
        sign = wrist_of(model, q)
        masks = [sign >= 0, sign < 0]
    elbow = elbow_of(model, q)  # an elbow branch without a dock of its own: no pass reaches its poses
    masks = [mask & (elbow == e) for mask in masks for e in (1.0, -1.0)]
    docks: list[np.ndarray] = []
    for mask in masks:
        if mask.any():
            dock = _dock(model, np.asarray(fixture, dtype=float), rod_length, q[mask], options, docks)
            if dock is not None:
                keep |= mask
                docks.append(dock)
    return keep


def scatter_program(model: RobotModel, robot: str, fixture: Sequence[float], rod_length: float, poses: np.ndarray,
                    options: ProgramOptions = ProgramOptions(), note: str = "", memo: dict | None = None,
                    order: np.ndarray | None = None, docks: dict[tuple[int, int], np.ndarray] | None = None
                    ) -> Program:
    """The program that records ``poses`` (K, n) rad (each on the sphere), one pass per wrist configuration
    (the sign of q5: ``wrist`` 0 where it is positive; one pass where :func:`wrist_passes` is False), each from
    the dock through a nearest-neighbour tour of its poses back to the dock; a wrist configuration's poses on
    two elbow branches (:func:`graphcal.program.configurations.elbow_of`) are planned branch by branch, each
    from a dock in its branch. The poses a pass's tour does not
    join (at least :data:`MIN_PASS_POSES`: on a seven-joint arm, another branch of its self-motion; on a six-joint
    arm without a spherical wrist, a shoulder or elbow branch :func:`arm_of` does not tell apart; which no
    straight joint move inside the limits reaches) run as a further pass of that wrist configuration from a dock
    pose of their own (at the same dock), up to :data:`PASSES_PER_WRIST` passes. ``note`` says how the poses were
    chosen (``Program.choice_note``); ``memo`` (a dict, filled) keeps the moves solved for the next call with the
    same fixture, rod and options. ``order`` (K,): the tour goes on to the first pose in this order (the
    smallest value) that its moves join instead of the nearest, and ``docks`` (:func:`pass_docks`) the passes'
    docks: a tour planned before, replayed (:func:`tour_order`, :func:`pass_docks`)."""
    centre = np.asarray(fixture, dtype=float)
    q = np.array(poses, dtype=float)
    if q.ndim != 2 or q.shape[1] != model.n_joints or q.shape[0] == 0:
        raise ProgramError(f"a scattered program needs (K, {model.n_joints}) poses, got shape {q.shape}")
    off = np.abs(np.linalg.norm(tool_positions(model, q) - centre, axis=1) - rod_length)
    if off.max() > options.tolerance * 1e3:
        raise ProgramError(f"pose {int(np.argmax(off))} is {off.max():.2e} m off the sphere")
    parts, dockless = [], []
    rank = np.arange(len(q), dtype=float) if order is None else np.asarray(order, dtype=float)
    memo = {} if memo is None else memo
    elbow = elbow_of(model, q)
    used: dict[int, int] = {}
    for wrist, mask in [(w, m & (elbow == e)) for w, m in _wrist_masks(model, q) for e in (1.0, -1.0)]:
        if not mask.any():
            continue
        group, ranks = q[mask], rank[mask]
        pending = np.arange(len(group))
        last: tuple = ()  # the pass before planned with every pose it was given
        first_sub = used.get(wrist, 0)
        for sub in range(first_sub, first_sub + PASSES_PER_WRIST):
            used[wrist] = sub + 1
            if not pending.size:
                break
            dock = (docks[(wrist, sub)] if docks is not None and (wrist, sub) in docks
                    else _dock(model, centre, rod_length, group[pending], options, [p[1][0] for p in parts]))
            if dock is None and sub == first_sub:  # the pass cannot be run: every pose of it is listed as left out
                dockless.append((wrist, len(group)))
                break
            tour = None if dock is None else _tour(model, centre, rod_length, dock, group[pending], options, wrist,
                                                   memo, None if order is None else ranks[pending])
            if sub > first_sub and (tour is None or any(u.kind == "dock" for u in tour[3])):
                parts[-1] = last  # no further pass returns to its dock: the poses left out as the pass before found
                break
            joined = _recorded_rows(model, group[pending], tour[0])
            if sub + 1 == first_sub + PASSES_PER_WRIST or (~joined).sum() < MIN_PASS_POSES or not joined.any():
                parts.append((wrist, *tour))
                break
            # another branch of the configuration (a seven-joint arm's self-motion): a pass of its own from a
            # dock pose of its own; this one planned again without those poses (the same moves, from the memo)
            last = (wrist, *tour)
            parts.append((wrist, *_tour(model, centre, rod_length, dock, group[pending[joined]], options, wrist,
                                        memo, None if order is None else ranks[pending[joined]])))
            pending = pending[~joined]
    if not parts:
        raise ProgramError("no pass of the scattered program can be planned: no dock pose in either wrist "
                           "configuration within the joint limits and the cardan limit")
    # planned order: the first pass's start dock, the poses of a pass without a dock, then the passes
    n_lost = sum(n for _, n in dockless)
    why = "no dock pose in this wrist configuration within the joint limits and the cardan limit"
    lost = [Unreachable(1 + k, "spiral", w, why) for w, n in dockless for k in range(n)]
    targets, offset = [], 0
    for _, _, _, local, dropped, n in parts:  # every target but the first dock (0) comes after the dockless poses
        targets.append(local + offset + n_lost)
        lost += [replace(u, target=u.target + offset + n_lost) for u in dropped]
        offset += n
    targets[0][0] = 0
    joints = np.vstack([p[1] for p in parts])
    wrist = np.concatenate([np.full(len(p[1]), p[0]) for p in parts])
    passes = np.concatenate([np.full(len(p[1]), i) for i, p in enumerate(parts)])
    kinds = tuple(k for p in parts for k in p[2])
    return Program(robot=robot, fixture=tuple(centre), rod_length=rod_length, joints=joints, kinds=kinds,
                   spiral=np.where(np.array(kinds) == "spiral", wrist, -1),
                   target=np.concatenate(targets), n_planned=offset + n_lost,
                   unreachable=tuple(sorted(lost, key=lambda u: u.target)), wrist=wrist, passes=passes,
                   wrist_note=_wrist_note(model), pass_note=_pass_note(model, [p[0] for p in parts]),
                   choice_note=note)


def _pass_note(model: RobotModel, wrists: list[int]) -> str:
    note = "one pass per wrist configuration" if wrist_passes(model) else "one pass"
    extra = len(wrists) - len(set(wrists))
    return note + (f", and {extra} more for poses the tour of their configuration does not join (another branch of "
                   "the arm's joint space: a seven-joint arm's self-motion, a shoulder or elbow the configuration "
                   "signs do not tell apart), each from a dock pose of its own (the same dock)" if extra else "")


def _recorded_rows(model: RobotModel, poses: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(K,) bool: the ``poses`` (K, n) that a pass's ``rows`` hold, the :func:`turnable` joints to whole turns."""
    diff = poses[:, None, :] - rows[None]
    turn = list(turnable(model))
    diff[..., turn] = np.remainder(diff[..., turn] + math.pi, 2 * math.pi) - math.pi
    return np.abs(diff).max(axis=2).min(axis=1) < 1e-12


def _wrist_note(model: RobotModel) -> str:
    if model.n_joints == 6:
        return "scattered poses: wrist 0 has q5 > 0, wrist 1 q5 < 0 (spiral 0 and 1)"
    phi = wrist_singularity(model)
    if phi is None:
        return "scattered poses: one wrist configuration"
    w = model.n_joints - 1
    angle = f"q{w}" if phi == 0.0 else f"q{w} - {phi:.4g}"
    return (f"scattered poses: wrist 0 has sin({angle}) > 0, wrist 1 < 0 (spiral 0 and 1; joints {w - 1} and {w + 1} "
            f"in line where it is 0)")


#: how many of a pass's poses the dock's IK is started from, one after the other, before the dock is given up
DOCK_SEEDS = 8


def _dock(model: RobotModel, centre: np.ndarray, rod_length: float, group: np.ndarray, options: ProgramOptions,
          others: Sequence[np.ndarray] = ()) -> np.ndarray | None:
    """Joints at the dock (the tool pointing at the fixture) in the wrist and arm configuration of ``group``'s
    poses, inside the limits less the margin and the cardan limit: the IK started from the first
    :data:`DOCK_SEEDS` poses, then the other passes' docks (``others``) flipped; None when none gets there."""
    direction = np.asarray(options.dock if options.dock is not None else (0.0, 0.0, 1.0), dtype=float)
    direction /= np.linalg.norm(direction)
    # the IK's bounds a hair inside the margin: a joint it stops at the bound stays inside after the projection
    lower = np.asarray(model.lower) + options.limit_margin + LIMIT_INSET
    upper = np.asarray(model.upper) - options.limit_margin - LIMIT_INSET
    sign5, arm, elbow = wrist_of(model, group[:1])[0], arm_of(model, group[:1])[0], elbow_of(model, group[:1])[0]

    def usable(q: np.ndarray | None) -> bool:
        return (q is not None and wrist_of(model, q)[0] == sign5 and arm_of(model, q)[0] == arm
                and elbow_of(model, q)[0] == elbow
                and model.within_limits(q, tol=-options.limit_margin)[0]
                and tool_tilts(model, q, centre)[0] <= options.tilt_limit
                and (options.cell is None  # clear of the cell, the rod and the robot's own links
                     or clearances(model, q, centre, options.cell)[0][0] > options.cell.margin))

    for seed in group[:DOCK_SEEDS]:
        q, err, _ = track_ik(model, (centre + rod_length * direction)[None], -direction[None], seed[None], lower, upper)
        if err[0] >= 1e-9:
            continue
        q, on = project_to_sphere(model, q, centre, rod_length)  # to rounding: the tracker stops at 1e-9 m
        if on[0] and wrist_of(model, q)[0] != sign5 and flips(model):
            q, _ = flipped_wrist(model, q, options.limit_margin)
        if on[0] and usable(q):
            return q[0]
    for other in others if flips(model) else ():  # the same flange pose in the other wrist configuration
        q, _ = flipped_wrist(model, other[None], options.limit_margin)
        if usable(q):
            return q[0]
    return None


#: moves of a pass solved together (:func:`_tour`): the tour's next moves as if each of them joined; a move that
#: does not join sends the tour elsewhere, and the moves solved beyond it wait in the memo for a later round
LOOKAHEAD = 16


@dataclass(frozen=True)
class _Later:
    """A move whose straight first try did not join (:func:`straight_joins`), not routed yet: ``first``, the try's
    outcome, is where :func:`route` goes on from."""

    first: str | None


class _Enough(Exception):
    """The speculative run of a tour has collected :data:`LOOKAHEAD` moves to solve."""


@dataclass
class _Pass:
    """Where the planning of one pass is (:func:`_advance`): the poses left, the moves kept and the ones lost."""

    left: list[int]
    tried: dict[int, int]
    here: np.ndarray
    planned: int = 1
    failed: set[int] = field(default_factory=set)  # the poses not joined from the current one
    reasons: dict[int, str] = field(default_factory=dict)
    segments: list[tuple[list, np.ndarray, list[int]]] = field(default_factory=list)  # via-points, pose, indices
    lost: list[Unreachable] = field(default_factory=list)
    end: tuple[np.ndarray | None, str] | None = None  # the move to the end dock, once planned

    def copy(self) -> "_Pass":
        return _Pass(list(self.left), dict(self.tried), self.here, self.planned, set(self.failed), dict(self.reasons),
                     list(self.segments), list(self.lost), self.end)


def _advance(state: _Pass, model: RobotModel, dock: np.ndarray, group: np.ndarray, margin: float, spiral: int,
             routes, rank: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Plan the pass ``state`` on while ``routes(a, b)`` knows the moves it asks for: returns the first move
    ``(a, b)`` it does not know (``state`` as it was before asking), or None with the pass planned. The next pose
    is the nearest not yet joined (or, with ``rank``, the first in its order); a pose not joined from the current
    one is tried again from later ones; one the end dock cannot be reached from is left out (the last ones
    first) until it can."""
    while state.left:
        ready = [i for i in state.left if i not in state.failed]
        if not ready:  # none joins from here: the ones tried most often go
            worst = max(state.left, key=lambda i: state.tried[i])
            state.left.remove(worst)
            state.lost.append(Unreachable(state.planned, "spiral", spiral, state.reasons[worst]))
            state.planned += 1
            state.failed.discard(worst)
            continue
        if rank is None:  # nearest by every joint but the last (it turns the flange about the ball's axis: cheap)
            turned = near_turns_all(model, group[ready], state.here, margin)
            k = int(np.argmin(np.max(np.abs(turned - state.here)[:, :model.n_joints - 1], axis=1)))
            near, pose = ready[k], turned[k]
        else:
            near = ready[int(np.argmin(rank[ready]))]
            pose = near_turns_all(model, group[near][None], state.here, margin)[0]
        known = routes(state.here, pose)
        if known is None:
            return state.here, pose
        vias, why = known
        if vias is None:
            state.tried[near] += 1
            state.reasons[near] = why
            state.failed.add(near)
            if state.tried[near] >= RETRIES:
                state.left.remove(near)
                state.lost.append(Unreachable(state.planned, "spiral", spiral, why))
                state.planned += 1
            continue
        state.left.remove(near)
        n = 1 + len(vias)
        state.segments.append((list(vias), pose, list(range(state.planned, state.planned + n))))
        state.here, state.failed = pose, set()
        state.planned += n
    while state.end is None:
        here = state.segments[-1][1] if state.segments else dock
        known = routes(here, dock)
        if known is None:
            return here, dock
        if known[0] is not None or not state.segments:
            state.end = known
            break
        dropped = state.segments.pop()
        state.lost.append(Unreachable(dropped[2][-1], "spiral", spiral,
                                      f"no move from it to the end dock ({known[1]})"))
        state.lost += [Unreachable(t, "transport", -1, "a via-point to a pose left out") for t in dropped[2][:-1]]
    return None


def _tour(model: RobotModel, centre: np.ndarray, rod_length: float, dock: np.ndarray, group: np.ndarray,
          options: ProgramOptions, spiral: int, memo: dict | None = None, rank: np.ndarray | None = None):
    """One pass: dock, ``group`` in a nearest-neighbour order joined by via-points, dock; its rows, kinds and
    planned-target indices (from 0, the dock), the targets left out, and the planned count (:func:`_advance`).

    The moves' straight joins are tried :data:`LOOKAHEAD` at a time (:func:`straight_joins`): the pass is run on
    ahead as if each unknown move joined, and the moves it asks for are tried together; the pass then goes on
    from where it stopped with what they gave. A move they do not join is routed (:func:`route`, from its first
    try: the answer :func:`graphcal.program.moves.solve_moves` gives) only when the pass asks for it: most of the
    moves asked for ahead are never asked for again, and a route that fails costs a way round with an IK per
    waypoint. ``memo`` keeps every move tried, (a, b) bytes -> (vias, why) or its first try (:class:`_Later`),
    for the next call (the rounds of a scattered program's planning tour mostly the same poses again)."""
    memo = {} if memo is None else memo
    key = (centre.tobytes(), float(rod_length))

    def known(a: np.ndarray, b: np.ndarray):
        found = memo.get(k := (*key, a.tobytes(), b.tobytes()))
        if isinstance(found, _Later):
            found = memo[k] = route(model, centre, rod_length, a, b, options, found.first)
        return found

    state = _Pass(left=list(range(len(group))), tried={i: 0 for i in range(len(group))}, here=dock)
    optimistic = (np.zeros((0, model.n_joints)), "")
    while (move := _advance(state, model, dock, group, options.limit_margin, spiral, known, rank)) is not None:
        pending = {(move[0].tobytes(), move[1].tobytes()): move}

        def ahead(a: np.ndarray, b: np.ndarray):
            found = memo.get((*key, a.tobytes(), b.tobytes()))
            if isinstance(found, _Later):  # tried, not routed: routed when the pass itself asks for it
                return optimistic
            if found is not None:
                return found
            pending.setdefault((a.tobytes(), b.tobytes()), (a, b))
            if len(pending) >= LOOKAHEAD:
                raise _Enough
            return optimistic

        try:
            _advance(state.copy(), model, dock, group, options.limit_margin, spiral, ahead, rank)
        except _Enough:
            pass
        for (a, b), found in zip(pending, straight_joins(model, centre, rod_length, list(pending.values()), options),
                                 strict=True):
            memo[(*key, a, b)] = found if found[0] is not None else _Later(found[1])
    vias, why = state.end
    segments, lost, planned = state.segments, state.lost, state.planned
    rows = [dock] + [r for vs, pose, _ in segments for r in (*vs, pose)]
    kinds = ["dock"] + [k for vs, _, _ in segments for k in (*["transport"] * len(vs), "spiral")]
    targets = [0] + [t for _, _, ts in segments for t in ts]
    if vias is None:  # not even from the start dock: the pass cannot be completed, and says so
        lost.append(Unreachable(planned, "dock", -1, why))
        return np.array(rows), kinds, np.array(targets), lost, planned + 1
    rows += list(vias) + [dock.copy()]
    kinds += ["transport"] * len(vias) + ["dock"]
    targets += list(range(planned, planned + len(vias) + 1))
    return np.array(rows), kinds, np.array(targets), lost, planned + len(vias) + 1


