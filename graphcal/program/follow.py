"""A whole program from its guide (thesis 4.2): :func:`track_path`, the IK for every target, vectorised.

The target-by-target tracker (:func:`graphcal.program.chains.track_chain`)
keeps the arm in one configuration by warm-starting every target from the
one before; it runs only along the program's *guide*
(:meth:`~graphcal.program.spirals.TargetPath.guide`: the same program at
``motion_spacing``, 20 mm, a few hundred targets whatever the spacing).
The program itself, at any spacing, is then one vectorised pass
(:func:`_follow_guide`): every target starts from the guide's joints
interpolated at its arc length (:func:`_guide_start`) and is put on its
position by minimum-norm steps (:func:`~graphcal.program.tracking.track_ik`
without the tool-axis task; a target that fails is tried once more, like
the tracker's last attempt, with the tool-axis task and a pull towards the
guide's joints), and the tracker's checks run on all targets at once (:func:`_target_reasons`, :func:`_move_reasons`),
with a Python loop only over the few targets left out for their move from the last one
kept (:func:`_continuity_reasons`). A program costs the guide plus one
vectorised pass (100,000 targets in seconds), and a finer program has the
guide's arm configuration and tool-axis lag, so it keeps the same fraction
of its targets: the recorded poses grow with the number asked for.

SI units: m, rad.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from graphcal.program.chains import TrackedPath, track_chain
from graphcal.program.options import ProgramError, ProgramOptions
from graphcal.program.spirals import TargetPath, _unit
from graphcal.program.tracking import LIMIT_ZONE, Unreachable, _arm_sign, _tool_z, track_ik
from graphcal.progress import progress
from graphcal.robot.kinematics import tool_positions
from graphcal.robot.model import RobotModel


def track_path(model: RobotModel, path: TargetPath, options: ProgramOptions = ProgramOptions()) -> TrackedPath:
    """IK of the nominal ``model`` for every planned target, in order, on one arm configuration.

    The IK follows the path's *guide* (:meth:`TargetPath.guide`, the same
    program at ``options.motion_spacing``) target by target
    (:func:`~graphcal.program.chains.track_chain`): each target
    warm-started from the previous solution (plus a linear predictor from
    the two before), the first reachable one from ``options.start`` or from
    the best of a batch of seeds. A path at another spacing is then solved in one vectorised
    pass (:func:`_follow_guide`): every target starts from the guide's
    joints interpolated at its arc length and is put on its position by
    minimum-norm steps, so it has the guide's arm configuration and
    tool-axis lag whatever the spacing. Targets that fail (see the module
    docstring) are left out and listed with the reason.

    Progress is shown on stderr (:func:`graphcal.progress.progress`, only
    when a person is watching).

    Parameters
    ----------
    model : RobotModel (the nominal robot, six joints)
    path : TargetPath
    options : ProgramOptions (limit margin, joint step, start, tolerance)

    Returns
    -------
    TrackedPath

    Raises
    ------
    ProgramError
        When the robot has not six joints, the limit margin leaves no joint
        range, or no target is reachable.
    """
    if model.n_joints != 6:
        raise ProgramError(f"robot '{model.name}' has {model.n_joints} joints; programs need six")
    if not model.chain.plans_programs:  # the wrist tracking and the RAPID targets are written for a DH/MDH arm
        raise ProgramError(f"robot '{model.name}' is a URDF chain; programs are planned for six-axis DH/MDH robots "
                           "(record a URDF robot with its own motion, or simulate random poses)")
    lower = np.asarray(model.lower) + options.limit_margin
    upper = np.asarray(model.upper) - options.limit_margin
    if np.any(lower >= upper):
        raise ProgramError(f"limit margin {options.limit_margin} rad leaves no joint range on {model.name}")
    guide = path.guide()
    if guide is not None and guide.n_targets == path.n_targets and np.array_equal(guide.positions, path.positions):
        guide = None  # the path is its own guide
    total = path.n_targets + (0 if guide is None else guide.n_targets)
    with progress("program", total=total, unit="target") as bar:
        chain = track_chain(model, path if guide is None else guide, options, lower, upper, bar)
        tracked = chain if guide is None else _follow_guide(model, path, guide, chain, options, lower, upper, bar)
    if tracked.target.size == 0:
        raise ProgramError(
            f"no target of the program is reachable by {model.name} (fixture "
            f"{np.round(path.centre, 4).tolist()} m, rod {path.rod_length} m): move the fixture or shorten the rod"
        )
    return tracked


#: Targets per vectorised IK batch in :func:`_follow_guide` (bounds the memory, paces the progress bar).
FOLLOW_BATCH = 4096


def _guide_start(path: TargetPath, guide: TargetPath, chain: TrackedPath) -> np.ndarray:
    """Start joints (M, n) rad for every target of ``path``: the guide's joints interpolated at its arc length.

    Between two guide targets that were both kept, linear interpolation in
    joint space; next to a guide target left out, the joints of the last
    guide target kept before it (or, before the first, the first one kept),
    as the guide's own tracker holds them.
    """
    n_guide = guide.n_targets
    kept = np.zeros(n_guide, dtype=bool)
    kept[chain.target] = True
    qg = np.zeros((n_guide, chain.joints.shape[1]))
    qg[chain.target] = chain.joints
    index = np.arange(n_guide)
    before = np.maximum.accumulate(np.where(kept, index, -1))
    after = np.minimum.accumulate(np.where(kept, index, n_guide)[::-1])[::-1]
    ga, x = guide.arc, path.arc
    i = np.clip(np.searchsorted(ga, x, side="right") - 1, 0, n_guide - 1)
    j = np.minimum(i + 1, n_guide - 1)
    gap = ga[j] - ga[i]
    w = np.clip(np.where(gap > 0, (x - ga[i]) / np.where(gap > 0, gap, 1.0), 0.0), 0.0, 1.0)
    held = np.where(before[i] >= 0, before[i], after[j])
    both = kept[i] & (kept[j] | (w == 0.0))
    return np.where(both[:, None], (1.0 - w)[:, None] * qg[i] + w[:, None] * qg[j], qg[held])


def _follow_guide(model: RobotModel, path: TargetPath, guide: TargetPath, chain: TrackedPath,
                  options: ProgramOptions, lower: np.ndarray, upper: np.ndarray, bar: Any) -> TrackedPath:
    """IK of every target of ``path`` at once, from the guide's joints (see :func:`track_path`)."""
    q0 = _guide_start(path, guide, chain)
    q = np.empty_like(q0)
    err = np.empty(path.n_targets)
    at_limit = np.empty(q0.shape, dtype=bool)
    for a in range(0, path.n_targets, FOLLOW_BATCH):
        b = min(a + FOLLOW_BATCH, path.n_targets)
        q[a:b], err[a:b], at_limit[a:b] = track_ik(model, path.positions[a:b], path.tool_axis[a:b], q0[a:b],
                                                   lower, upper, tol=options.tolerance, orientation_iterations=0)
        bar.update(b - a)
    reasons = _target_reasons(model, path.centre, path.positions, options, q, err, at_limit, chain.sign)
    if reasons:  # the tracker's last attempt: the tool-axis task too, staying near the guide's joints
        retry = np.array(sorted(reasons))
        zone = np.minimum(LIMIT_ZONE, 0.25 * (upper - lower))
        ref = np.clip(q0[retry], lower + zone, upper - zone)
        ref[:, -1] = np.clip(path.roll[retry], lower[-1] + zone[-1], upper[-1] - zone[-1])
        q1, err1, lim1 = track_ik(model, path.positions[retry], path.tool_axis[retry], q0[retry], lower, upper,
                                  q_ref=ref, tol=options.tolerance, orientation_damping=options.orientation_damping,
                                  centring=options.centring)
        better = np.ones(retry.size, dtype=bool)
        better[list(_target_reasons(model, path.centre, path.positions[retry], options, q1, err1, lim1,
                                    chain.sign))] = False
        fixed = retry[better]
        q[fixed] = q1[better]
        for k in fixed.tolist():
            del reasons[k]
    usable = np.ones(path.n_targets, dtype=bool)
    usable[list(reasons)] = False
    reasons.update(_continuity_reasons(model, path, options, q, np.flatnonzero(usable)))
    usable[list(reasons)] = False
    keep = np.flatnonzero(usable)
    unreachable = tuple(Unreachable(k, path.kinds[k], int(path.spiral[k]), reasons[k]) for k in sorted(reasons))
    return TrackedPath(target=keep, joints=q[keep], unreachable=unreachable, sign=chain.sign)


def _target_reasons(model: RobotModel, centre: np.ndarray, positions: np.ndarray, options: ProgramOptions,
                    q: np.ndarray, err: np.ndarray, at_limit: np.ndarray, sign_ref: float) -> dict[int, str]:
    """Why IK solutions q (M, n) at ``positions`` (M, 3) m are unusable on their own, ``{index: reason}``.

    The tracker's position, cardan-limit and arm-configuration checks
    (:func:`~graphcal.program.chains._rejection`), with the same reasons;
    the moves between targets are :func:`_continuity_reasons`.
    """
    z = _tool_z(model, q)
    tilt = np.arccos(np.clip(np.sum(z * _unit(centre - positions), axis=1), -1.0, 1.0))
    sign = _arm_sign(model, q)
    limit = options.tilt_limit
    reasons: dict[int, str] = {}
    for k in np.flatnonzero((err >= options.tolerance) | (tilt > limit) | (sign != sign_ref)).tolist():
        if err[k] >= options.tolerance:
            lim = [f"q{i + 1}" for i in np.flatnonzero(at_limit[k])]
            reasons[k] = f"position not reached (off by {err[k]:.2e} m)" + (
                f" with {', '.join(lim)} at the joint limit" if lim else "")
        elif tilt[k] > limit:
            reasons[k] = f"tool tilt {tilt[k]:.3f} rad beyond the cardan limit {limit:.3f} rad"
        else:
            reasons[k] = "the arm configuration would change (shoulder or elbow passes a singular pose)"
    return reasons


def _move_reasons(model: RobotModel, path: TargetPath, options: ProgramOptions, q_from: np.ndarray,
                  q_to: np.ndarray) -> dict[int, str]:
    """Why joint moves q_from -> q_to (K, n) rad are unusable, ``{move: reason}``: a joint jump or the rod stretched."""
    step = np.abs(q_to - q_from)
    off = np.abs(np.linalg.norm(tool_positions(model, 0.5 * (q_from + q_to)) - path.centre, axis=1) - path.rod_length)
    reasons: dict[int, str] = {}
    for i in np.flatnonzero((step.max(axis=1) > options.max_joint_step) | (off > options.max_excursion)).tolist():
        if step[i].max() > options.max_joint_step:
            j = int(np.argmax(step[i]))
            reasons[i] = (f"q{j + 1} would jump {step[i, j]:.3f} rad from the previous target "
                          f"(more than {options.max_joint_step} rad)")
        else:
            reasons[i] = (f"the joint move from the previous target would take the ball {off[i]:.2e} m off "
                          f"the sphere (more than {options.max_excursion} m)")
    return reasons


def _continuity_reasons(model: RobotModel, path: TargetPath, options: ProgramOptions, q: np.ndarray,
                        candidates: np.ndarray) -> dict[int, str]:
    """The ``candidates`` (targets usable on their own, in order) left out for their move from the last one kept.

    The same rule as the target-by-target tracker: a target is kept when
    the move to it from the last kept target is usable. The moves between
    consecutive candidates are checked in one vectorised pass; only after a
    target is left out is a move checked on its own (from the last kept
    target to the next candidate), so the loop runs over the few targets
    left out, not over the program.
    """
    dropped: dict[int, str] = {}
    n = candidates.size
    if n < 2:
        return dropped
    qc = q[candidates]
    consecutive = _move_reasons(model, path, options, qc[:-1], qc[1:])  # move i: candidate i -> i + 1
    failing = sorted(i + 1 for i in consecutive)  # candidates whose move from the one before fails
    last, t, f = 0, 1, 0  # last candidate kept, candidate to decide, next entry of failing
    while t < n:
        if last == t - 1:  # every move up to the next failing one is usable: skip there
            while f < len(failing) and failing[f] < t:
                f += 1
            if f == len(failing):
                break
            t = failing[f]
            last = t - 1
            reason = consecutive[t - 1]
        else:
            reason = _move_reasons(model, path, options, qc[last][None], qc[t][None]).get(0, "")
        if reason:
            dropped[int(candidates[t])] = reason
        else:
            last = t
        t += 1
    return dropped
