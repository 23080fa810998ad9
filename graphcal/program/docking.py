"""The moves between two passes: retract from the docked ball, change the configuration, approach the next dock.

A pass ends at its dock with the ball-bar's ball in the dock; the tool
lets it go there and the next pass takes it again at its own dock pose
(the same ball, the arm or the wrist in another configuration). Between
the two the robot moves free of the ball-bar, and the move is planned:

1. *retract*: from the end dock the tool backs off the ball along its own
   axis (away from the fixture) by :data:`DOCK_CLEARANCE`, through targets
   :data:`DOCK_STEP` apart, with the tool's orientation held;
2. the change of configuration, a joint move from the last retract target
   to the first approach target;
3. *approach*: the next pass's dock pose backed off the same way, run in
   the other direction, ending at the dock.

The retract and approach targets belong to the next pass (the ball-bar is
let go at the end dock, before the retract) and are not on the sphere:
:attr:`graphcal.program.program.Program.free` marks them, and the
collision check keeps the rod in its dock while the robot is there. SI
units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from graphcal.program.options import ProgramOptions
from graphcal.program.program import Program
from graphcal.program.tracking import Unreachable
from graphcal.robot.ik import pose_ik
from graphcal.robot.kinematics import forward
from graphcal.robot.model import RobotModel

#: how far (m) the tool backs off the docked ball along its axis before the configuration changes
DOCK_CLEARANCE = 0.05
#: the spacing (m) of the retract and approach targets along the tool axis
DOCK_STEP = 0.025


def backed_off(model: RobotModel, dock: np.ndarray, options: ProgramOptions = ProgramOptions()
               ) -> tuple[np.ndarray | None, str]:
    """Joints (k, n) rad of the tool backed off from the dock pose ``dock`` (n,) along its own axis, every
    :data:`DOCK_STEP` up to :data:`DOCK_CLEARANCE`, the orientation held (the nearest first); (None, why) when
    the IK does not get there inside the joint limits less ``options.limit_margin`` in small joint steps."""
    frame = forward(model, dock)
    steps = max(1, int(math.ceil(DOCK_CLEARANCE / DOCK_STEP - 1e-9)))
    away = np.linspace(DOCK_CLEARANCE / steps, DOCK_CLEARANCE, steps)
    position = frame[None, :3, 3] - away[:, None] * frame[None, :3, 2]
    rotation = np.broadcast_to(frame[:3, :3], (steps, 3, 3))
    out, prev = [], np.asarray(dock, dtype=float)
    for p, r in zip(position, rotation, strict=True):  # each from the one before: the same configuration throughout
        q, ok = pose_ik(model, p[None], r[None], prev[None])
        if not ok[0]:
            return None, f"no joints back the tool off the docked ball by {DOCK_CLEARANCE * 1e3:g} mm"
        if not model.within_limits(q, tol=-options.limit_margin)[0]:
            return None, f"backing the tool off the docked ball by {DOCK_CLEARANCE * 1e3:g} mm leaves the joint limits"
        if np.max(np.abs(q[0] - prev)) > options.max_joint_step:
            return None, "backing the tool off the docked ball changes the arm or wrist configuration"
        out.append(q[0])
        prev = q[0]
    return np.array(out), ""


def with_dock_moves(program: Program, model: RobotModel, options: ProgramOptions = ProgramOptions()) -> Program:
    """``program`` with a retract after every pass's end dock and an approach before the next pass's start dock
    (the module's steps). A dock that cannot be backed off from keeps the direct move and lists its retract or
    approach in :attr:`Program.unreachable` with the reason. The program itself when it has one pass, already
    has its dock moves, or ends a pass elsewhere than at a dock."""
    starts = np.flatnonzero(program.pass_starts)
    if not starts.size or program.free.any() or any(
            program.kinds[k - 1] != "dock" or program.kinds[k] != "dock" for k in starts):
        return program
    pieces: list[tuple[int, np.ndarray, str]] = []  # (insert before row, joints, kind)
    lost: list[tuple[int, str, str]] = []  # (insert before row, kind, why)
    for k in starts:
        retract, why_r = backed_off(model, program.joints[k - 1], options)
        approach, why_a = backed_off(model, program.joints[k], options)
        if retract is None or approach is None:
            lost += [(k, kind, why) for kind, why in (("retract", why_r), ("approach", why_a)) if why]
            continue
        pieces += [(k, retract, "retract"), (k, approach[::-1], "approach")]
    if not pieces and not lost:
        return program
    rows, kinds, spiral, wrist, passes, target = [], [], [], [], [], []
    shift = np.zeros(program.n_planned + 1, dtype=int)  # planned index -> how many planned targets come before it
    extra = {k: [p for p in pieces if p[0] == k] for k in starts}
    unreachable = []
    for k in starts:
        n_new = sum(len(q) for _, q, _ in extra[k]) + sum(1 for j, _, _ in lost if j == k)
        shift[int(program.target[k]):] += n_new
    for i in range(program.n_targets):
        if program.pass_starts[i]:
            planned = int(program.target[i]) + shift[int(program.target[i])] - sum(
                len(q) for _, q, _ in extra[i]) - sum(1 for j, _, _ in lost if j == i)
            for j, kind, why in (x for x in lost if x[0] == i):
                unreachable.append(Unreachable(planned, kind, -1, why))
                planned += 1
            for _, q, kind in extra[i]:
                for row in q:
                    rows.append(row)
                    kinds.append(kind)
                    spiral.append(-1)
                    wrist.append(program.wrist[i - 1] if kind == "retract" else program.wrist[i])
                    passes.append(program.passes[i])
                    target.append(planned)
                    planned += 1
        rows.append(program.joints[i])
        kinds.append(program.kinds[i])
        spiral.append(program.spiral[i])
        wrist.append(program.wrist[i])
        passes.append(program.passes[i])
        target.append(int(program.target[i]) + shift[int(program.target[i])])
    moved = tuple(replace(u, target=u.target + int(shift[u.target])) for u in program.unreachable)
    return replace(program, joints=np.array(rows), kinds=tuple(kinds), spiral=np.array(spiral, dtype=int),
                   wrist=np.array(wrist, dtype=int), passes=np.array(passes, dtype=int),
                   target=np.array(target, dtype=int), n_planned=program.n_planned + int(shift[-1]),
                   unreachable=tuple(sorted((*moved, *unreachable), key=lambda u: u.target)), path=None)
