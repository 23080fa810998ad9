"""Tracking a program's targets as chains: one arm configuration target by target, solved prefixes kept.

:func:`track_chain` solves the IK (:func:`graphcal.program.tracking.track_ik`)
of the nominal model along a :class:`~graphcal.program.spirals.TargetPath`,
target by target, each warm-started from the previous solution, and resumes
from the longest prefix of a path already solved with the same options
(:func:`reused_prefixes`); :func:`solve_chains_together` moves many paths
forward together, one vectorised IK call per target. What makes a target
unreachable is :mod:`graphcal.program.tracking`'s. SI units: m, rad.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any, Iterator, NamedTuple

import numpy as np

from graphcal.program.options import ProgramError, ProgramOptions
from graphcal.program.spirals import TargetPath, _unit
from graphcal.program.tracking import LIMIT_ZONE, Unreachable, _arm_sign, _start_joints, _tool_z, excursion, track_ik
from graphcal.robot.kinematics import tool_positions
from graphcal.robot.model import RobotModel


class TrackedPath(NamedTuple):
    """The IK solution along a path (:func:`track_chain`, :func:`graphcal.program.follow.track_path`).

    Attributes
    ----------
    target : (N,) int array
        Index in the planned path of each target kept, in order.
    joints : (N, n) array, rad
        Joints of the nominal robot at the targets kept.
    unreachable : tuple of Unreachable
        The planned targets left out, with the reason.
    sign : float
        The arm configuration kept (:func:`_arm_sign` of the first target kept).
    """

    target: np.ndarray
    joints: np.ndarray
    unreachable: tuple[Unreachable, ...]
    sign: float = 0.0


@dataclass
class _Chain:
    """A solved chain, target by target: what :func:`track_chain` knew before each target.

    ``state[k]`` is (targets kept, targets left out, previous joints, the
    joints before them, arm sign) before target ``k`` was solved (``state``
    has one entry more than the targets solved); the lists
    ``keep``, ``joints`` and ``unreachable`` only grow, so a prefix of the
    chain is their first entries.
    """

    key: tuple
    path: TargetPath
    keep: list[int]
    joints: list[np.ndarray]
    unreachable: list[Unreachable]
    state: list[tuple[int, int, np.ndarray | None, np.ndarray | None, float]]


@dataclass
class ChainCounts:
    """Targets :func:`track_chain` solved and took from a solved prefix inside :func:`reused_prefixes`."""

    solved: int = 0
    reused: int = 0


class _Solved(NamedTuple):
    chains: list[_Chain]
    counts: ChainCounts


#: The chains solved inside :func:`reused_prefixes` (None outside it), the most recent first.
_SOLVED: ContextVar[_Solved | None] = ContextVar("graphcal_solved_chains", default=None)
#: Chains kept by :func:`reused_prefixes`.
MAX_CHAINS = 256


@contextmanager
def reused_prefixes() -> Iterator[ChainCounts]:
    """Inside this context :func:`track_chain` resumes a path from the longest prefix it has already solved.

    The tracker is sequential and deterministic, so a path whose first
    targets are the same (positions, tool axes, roll schedule, kinds and
    spirals, the same model, limits, sphere and options) as a path solved
    before has the same solution there: trial passes that differ only after
    a shared run of spirals cost only the targets after it. Nested contexts
    share the outer one's chains (and counts, which the context yields).
    """
    outer = _SOLVED.get()
    if outer is not None:
        yield outer.counts
        return
    token = _SOLVED.set(_Solved([], ChainCounts()))
    try:
        yield _SOLVED.get().counts
    finally:
        _SOLVED.reset(token)


def _chain_key(model: RobotModel, path: TargetPath, options: ProgramOptions, lower: np.ndarray,
               upper: np.ndarray) -> tuple:
    """Everything besides the targets that a chain's solution depends on (the robot by value: a model
    unpickled in a worker process is the same robot)."""
    start = None if options.start is None else tuple(float(v) for v in options.start)
    geometry = np.array([model.a, model.alpha, model.d, model.theta, model.beta], dtype=float).tobytes()
    robot = (model.name, geometry, tuple(model.convention), tuple(model.has_beta), tuple(model.tool))
    return (robot, lower.tobytes(), upper.tobytes(), np.asarray(path.centre, float).tobytes(),
            float(path.rod_length), options.tolerance, options.orientation_damping, options.centring,
            options.tilt_limit, options.max_joint_step, options.max_excursion, start)


def _shared_prefix(a: TargetPath, b: TargetPath) -> int:
    """Number of leading targets that ``a`` and ``b`` have exactly alike."""
    n = min(a.n_targets, b.n_targets)
    same = (np.all(a.positions[:n] == b.positions[:n], axis=1) & np.all(a.tool_axis[:n] == b.tool_axis[:n], axis=1)
            & (a.roll[:n] == b.roll[:n]) & (a.spiral[:n] == b.spiral[:n])
            & (np.asarray(a.kinds[:n]) == np.asarray(b.kinds[:n])))
    return n if same.all() else int(np.argmin(same))


def _resumed(key: tuple, path: TargetPath) -> _Chain:
    """A chain for ``path``: the longest prefix solved before (with the same key), or an empty one."""
    best, length = None, 0
    solved = _SOLVED.get()
    for chain in solved.chains if solved is not None else ():
        if chain.key == key:
            shared = min(_shared_prefix(chain.path, path), len(chain.state) - 1)
            if shared > length:
                best, length = chain, shared
    if best is None:
        return _Chain(key, path, [], [], [], [(0, 0, None, None, 0.0)])
    kept, lost = best.state[length][:2]
    return _Chain(key, path, best.keep[:kept], best.joints[:kept], best.unreachable[:lost], best.state[:length + 1])


def track_chain(model: RobotModel, path: TargetPath, options: ProgramOptions, lower: np.ndarray,
                 upper: np.ndarray, bar: Any) -> TrackedPath:
    """IK target by target along ``path``, on one arm configuration inside ``[lower, upper]`` (rad).

    Each target is warm-started from the previous solution (plus a linear
    predictor from the two before); the first reachable target starts from
    ``options.start`` or from the best of a batch of seeds. Targets that
    fail (see the module docstring) are left out and listed with the
    reason. ``bar`` counts the targets (:func:`graphcal.progress.progress`).
    :func:`graphcal.program.follow.track_path` runs it along a program's guide;
    inside :func:`reused_prefixes` a prefix solved before is not solved again.

    Raises :class:`ProgramError` when no target is reachable.
    """
    zone = np.minimum(LIMIT_ZONE, 0.25 * (upper - lower))
    chain = _resumed(_chain_key(model, path, options, lower, upper), path)
    keep, joints, unreachable, state = chain.keep, chain.joints, chain.unreachable, chain.state
    _, _, q_prev, q_prev2, sign_ref = state[-1]
    reused = len(state) - 1
    bar.update(reused)
    for k in range(reused, path.n_targets):
        bar.update(1)
        kind, sp = path.kinds[k], int(path.spiral[k])
        attempts = _attempts(model, path, options, k, lower, upper, zone, q_prev, q_prev2)
        if attempts is None:
            unreachable.append(Unreachable(k, kind, sp, "no IK solution inside the joint limits from 64 seeds"))
        else:
            q, reason, sign = _solve_target(model, path, options, k, attempts, lower, upper, q_prev, sign_ref)
            if reason:
                unreachable.append(Unreachable(k, kind, sp, reason))
                q_prev2 = None
            else:
                if q_prev is None:
                    sign_ref = sign
                keep.append(k)
                joints.append(q)
                q_prev2, q_prev = q_prev, q
        state.append((len(keep), len(unreachable), q_prev, q_prev2, sign_ref))
    solved = _SOLVED.get()
    if solved is not None:
        solved.chains.insert(0, chain)
        del solved.chains[MAX_CHAINS:]
        solved.counts.reused += reused
        solved.counts.solved += path.n_targets - reused
    if not keep:
        raise ProgramError(
            f"no target of the program is reachable by {model.name} (fixture "
            f"{np.round(path.centre, 4).tolist()} m, rod {path.rod_length} m): move the fixture or shorten the rod"
        )
    return TrackedPath(target=np.asarray(keep), joints=np.array(joints), unreachable=tuple(unreachable),
                       sign=sign_ref)


def solve_chains_together(model: RobotModel, paths: list[TargetPath], options: ProgramOptions, lower: np.ndarray,
                          upper: np.ndarray) -> None:
    """:func:`track_chain` along several paths at once, into the chains of :func:`reused_prefixes`.

    Every chain takes its targets one after the other as in
    :func:`track_chain` (the same attempts, in the same order, with the same
    checks), but the chains advance together: each round solves the next
    target of every chain in one vectorised :func:`track_ik` call per kind of
    attempt, so the IK's array overhead is paid once per round, not once
    per chain. The IK of each row depends on that row alone, so a chain
    solved here equals the chain solved on its own; a later
    :func:`track_chain` along one of the paths (inside the same
    :func:`reused_prefixes`) finds it solved. Nothing happens outside
    :func:`reused_prefixes`.
    """
    solved = _SOLVED.get()
    if solved is None or not paths:
        return
    zone = np.minimum(LIMIT_ZONE, 0.25 * (upper - lower))
    chains = [_resumed(_chain_key(model, path, options, lower, upper), path) for path in paths]
    first = [len(chain.state) - 1 for chain in chains]
    while True:
        live = [i for i, (chain, path) in enumerate(zip(chains, paths, strict=True))
                if len(chain.state) - 1 < path.n_targets]
        if not live:
            break
        tries: dict[int, list] = {}  # chain -> [attempts, next attempt, first reason]
        for i in live:
            chain, path = chains[i], paths[i]
            k = len(chain.state) - 1
            _, _, q_prev, q_prev2, _ = chain.state[-1]
            attempts = _attempts(model, path, options, k, lower, upper, zone, q_prev, q_prev2)
            if attempts is None:
                chain.unreachable.append(Unreachable(k, path.kinds[k], int(path.spiral[k]),
                                                     "no IK solution inside the joint limits from 64 seeds"))
                _advance(chain)
            else:
                tries[i] = [attempts, 0, ""]
        while tries:
            groups: dict[tuple[int | None, bool], list[int]] = {}
            for i, (attempts, r, _) in tries.items():
                _, ref, iterations = attempts[r]
                groups.setdefault((iterations, ref is None), []).append(i)
            for (iterations, no_ref), members in groups.items():
                ks = [len(chains[i].state) - 1 for i in members]
                rows = [tries[i][0][tries[i][1]] for i in members]
                q, err, at_limit = track_ik(
                    model, np.array([paths[i].positions[k] for i, k in zip(members, ks, strict=True)]),
                    np.array([paths[i].tool_axis[k] for i, k in zip(members, ks, strict=True)]),
                    np.array([guess for guess, _, _ in rows]), lower, upper,
                    q_ref=None if no_ref else np.array([ref for _, ref, _ in rows]), tol=options.tolerance,
                    orientation_damping=options.orientation_damping, orientation_iterations=iterations,
                    centring=options.centring,
                )
                known = _known(model, q, [chains[i].state[-1][2] for i in members], [paths[i] for i in members])
                for row, (i, k, (guess, _, _)) in enumerate(zip(members, ks, rows, strict=True)):
                    chain, path = chains[i], paths[i]
                    _, _, q_prev, _, sign_ref = chain.state[-1]
                    reason, sign = _rejection(model, path, options, k, q[row], float(err[row]), at_limit[row],
                                              q_prev, sign_ref, known[row])
                    entry = tries[i]
                    entry[2] = entry[2] or reason
                    if (reason and not (reason.startswith("position") and guess is q_prev)
                            and entry[1] + 1 < len(entry[0])):
                        entry[1] += 1
                        continue
                    del tries[i]
                    _advance(chain, q[row], entry[2] if reason else "", sign)
    for chain, reused in zip(chains, first, strict=True):
        solved.chains.insert(0, chain)
        solved.counts.reused += reused
        solved.counts.solved += chain.path.n_targets - reused
    del solved.chains[MAX_CHAINS:]


def _known(model: RobotModel, q: np.ndarray, q_prev: list[np.ndarray | None],
           paths: list[TargetPath]) -> list[tuple[np.ndarray, float, float]]:
    """For :func:`_rejection` of IK solutions q (M, n): each row's tool z axis, arm sign and excursion from its
    ``q_prev`` (m; NaN without one), computed for all rows at once, each as for that row alone."""
    z, sign = _tool_z(model, q), _arm_sign(model, q)
    off = np.full(q.shape[0], np.nan)
    rows = [r for r, prev in enumerate(q_prev) if prev is not None]
    if rows:
        mid = 0.5 * (q[rows] + np.array([q_prev[r] for r in rows]))
        ball = tool_positions(model, mid)
        for j, r in enumerate(rows):
            off[r] = abs(float(np.linalg.norm(ball[j:j + 1] - np.asarray(paths[r].centre), axis=1)[0])
                         - paths[r].rod_length)
    return [(z[r], float(sign[r]), float(off[r])) for r in range(q.shape[0])]


def _advance(chain: _Chain, q: np.ndarray | None = None, reason: str | None = None, sign: float = 0.0) -> None:
    """Record the outcome at the chain's next target: no IK start (``q`` None), left out for ``reason``, or
    kept at joints ``q``; as :func:`track_chain` does."""
    k = len(chain.state) - 1
    _, _, q_prev, q_prev2, sign_ref = chain.state[-1]
    path = chain.path
    if reason:
        chain.unreachable.append(Unreachable(k, path.kinds[k], int(path.spiral[k]), reason))
        q_prev2 = None
    elif q is not None:
        if q_prev is None:
            sign_ref = sign
        chain.keep.append(k)
        chain.joints.append(q)
        q_prev2, q_prev = q_prev, q
    chain.state.append((len(chain.keep), len(chain.unreachable), q_prev, q_prev2, sign_ref))


#: One IK attempt at a target: (start joints, joints to stay near or None, tool-axis iterations or None).
_Attempt = tuple[np.ndarray, np.ndarray | None, int | None]


def _attempts(model: RobotModel, path: TargetPath, options: ProgramOptions, k: int, lower: np.ndarray,
              upper: np.ndarray, zone: np.ndarray, q_prev: np.ndarray | None,
              q_prev2: np.ndarray | None) -> list[_Attempt] | None:
    """The IK attempts at target ``k``, in the order they are tried.

    Without a previous solution: one attempt from ``options.start`` or the
    best of a batch of seeds (None when no seed reaches the target). Then:
    from the previous joints (and first from the linear predictor of the two
    before) with one, three and all iterations of the tool-axis task.
    """
    if q_prev is None:
        guess = (np.asarray(options.start, dtype=float) if options.start is not None
                 else _start_joints(model, path.positions[k], path.tool_axis[k], lower, upper, options.tolerance,
                                    roll=float(path.roll[k])))
        return None if guess is None else [(guess, None, None)]
    # Stay near the previous joints, but away from the limits (so a
    # wrist that keeps turning one way unwinds), and follow the roll schedule.
    ref = np.clip(q_prev, lower + zone, upper - zone)
    ref[-1] = np.clip(path.roll[k], lower[-1] + zone[-1], upper[-1] - zone[-1])
    attempts: list[_Attempt] = [(q_prev, ref, 1), (q_prev, ref, 3), (q_prev, ref, None)]
    if q_prev2 is not None:
        attempts.insert(0, (2 * q_prev - q_prev2, ref, 1))
    return attempts


def _solve_target(model: RobotModel, path: TargetPath, options: ProgramOptions, k: int,
                  attempts: list[_Attempt], lower: np.ndarray, upper: np.ndarray, q_prev: np.ndarray | None,
                  sign_ref: float) -> tuple[np.ndarray, str, float]:
    """Try the ``attempts`` at target ``k`` in order until one is usable.

    Returns the joints (n,) rad of the last attempt, why the target is
    unreachable (the first attempt's reason; "" when an attempt is usable)
    and the arm sign of the joints.
    """
    pos, axis = path.positions[k : k + 1], path.tool_axis[k : k + 1]
    first_reason = ""
    for guess, ref, iterations in attempts:
        q, err, at_limit = track_ik(
            model, pos, axis, guess[None], lower, upper, q_ref=None if ref is None else ref[None],
            tol=options.tolerance, orientation_damping=options.orientation_damping,
            orientation_iterations=iterations, centring=options.centring,
        )
        reason, sign = _rejection(model, path, options, k, q[0], float(err[0]), at_limit[0], q_prev, sign_ref)
        first_reason = first_reason or reason
        if not reason or (reason.startswith("position") and guess is q_prev):
            break  # reached, or out of reach from the previous joints whatever the tool does
    return q[0], (first_reason if reason else ""), sign


def _rejection(model: RobotModel, path: TargetPath, options: ProgramOptions, k: int, q: np.ndarray, err: float,
               at_limit: np.ndarray, q_prev: np.ndarray | None, sign_ref: float,
               known: tuple[np.ndarray, float, float] | None = None) -> tuple[str, float]:
    """Why the IK solution q of target k is unusable ("" if usable), and its arm sign.

    ``known``: the tool z axis (3,), the arm sign and the excursion from
    ``q_prev`` (m) of ``q``, computed for many solutions at once
    (:func:`_known`); computed here when None.
    """
    if err >= options.tolerance:
        lim = [f"q{i + 1}" for i in np.flatnonzero(at_limit)]
        return f"position not reached (off by {err:.2e} m)" + (
            f" with {', '.join(lim)} at the joint limit" if lim else ""), 0.0
    limit = options.tilt_limit
    z = _tool_z(model, q[None])[0] if known is None else known[0]
    tilt = math.acos(float(np.clip(z @ _unit(path.centre - path.positions[k]), -1.0, 1.0)))
    sign = float(_arm_sign(model, q[None])[0]) if known is None else known[1]
    if tilt > limit:
        return f"tool tilt {tilt:.3f} rad beyond the cardan limit {limit:.3f} rad", sign
    if q_prev is not None and sign != sign_ref:
        return "the arm configuration would change (shoulder or elbow passes a singular pose)", sign
    if q_prev is not None and np.max(np.abs(q - q_prev)) > options.max_joint_step:
        j = int(np.argmax(np.abs(q - q_prev)))
        return (f"q{j + 1} would jump {abs(q[j] - q_prev[j]):.3f} rad from the previous target "
                f"(more than {options.max_joint_step} rad)"), sign
    if q_prev is not None:
        off = float(excursion(model, np.vstack([q_prev, q]), path.centre, path.rod_length)[0]) if known is None \
            else known[2]
        if off > options.max_excursion:
            return (f"the joint move from the previous target would take the ball {off:.2e} m off "
                    f"the sphere (more than {options.max_excursion} m)"), sign
    return "", sign
