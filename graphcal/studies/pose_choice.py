"""Recording the targets that see the parameters worst seen: a dense program, its most informative poses.

A spiral program records a pose every ``spacing`` metres. Most of those
poses repeat what their neighbours tell; a few (a large tilt of the tool
across the forearm, joint 5 far from zero) carry most of what there is to
know about the wrist. :func:`choose_recorded` takes a program planned
:data:`graphcal.program.options.POOL_FACTOR` times denser than the pose budget and keeps as recorded
poses the ``poses`` targets that minimise the largest predicted std of the
``favour`` parameters (greedy, one target at a time, each the best addition
to the ones already chosen: rank-one updates of the covariance of the
linearised solve, the same covariance :func:`graphcal.studies.planning.predict`
gives). The other spiral targets become transport via-points where the
motion needs them (no two consecutive targets further apart than
``ProgramOptions.motion_spacing``) and are left out elsewhere, so the robot
runs the same path and stops only where it records.

The default ``favour`` is the pair the thesis's further work names (6.1: the
fifth link, joint 4's offset): ``alpha5`` and ``theta4``, which spiral
programs see worst. SI units: m, rad.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping, Sequence

import numpy as np

from graphcal.errors import GraphcalError
from graphcal.estimation.options import SolveOptions
from graphcal.program.options import FAVOURED
from graphcal.program.program import Program
from graphcal.robot.kinematics import jacobians, tool_positions
from graphcal.robot.model import RobotModel, is_angle
from graphcal.studies.planning import predict


def pose_rows(program: Program, names: Sequence[str], noise: float | Sequence[float] = 1e-4) -> np.ndarray:
    """Whitened rows (N_recorded, len(names) + 3) of the sphere residuals at the program's recorded targets
    (:func:`sphere_rows`)."""
    return sphere_rows(program.model(), program.joints[program.recorded], program.fixture, names, noise)


def sphere_rows(model: RobotModel, q: np.ndarray, fixture: Sequence[float], names: Sequence[str],
                noise: float | Sequence[float] = 1e-4) -> np.ndarray:
    """Whitened rows (N, len(names) + 3) of the sphere residuals of poses ``q`` (N, n) rad about ``fixture`` (m).

    Columns: ``names`` (robot parameters), then the fixture centre x, y, z. Each row is the gradient of
    ``||p(q) - c|| - l`` divided by its std, ``sqrt(sum_j (sigma_j n . dp/dq_j)^2)`` (the joint noise
    ``sigma`` rad carried to the sphere, as the solve does).
    """
    jac = jacobians(model, q, names)
    n = jac.position - np.asarray(fixture, dtype=float)
    n /= np.linalg.norm(n, axis=1)[:, None]
    rows = np.hstack([np.einsum("ni,nij->nj", n, jac.parameters), -n])
    sigma = np.broadcast_to(np.asarray(noise, dtype=float), (model.n_joints,))
    std = np.linalg.norm(np.einsum("ni,nij->nj", n, jac.joints) * sigma, axis=1)
    return rows / std[:, None]


#: :func:`greedy_choice` recomputes its products with the covariance from scratch every this many additions (the
#: rank-one updates in between drift by rounding)
REFRESH = 50


def greedy_choice(rows: np.ndarray, poses: int, favour: Sequence[int], scale: np.ndarray,
                  seed: np.ndarray) -> np.ndarray:
    """Indices (sorted) of ``poses`` rows: ``seed`` first, then one at a time the row that most lowers
    ``max_j scale_j var_j`` over the columns ``favour`` (Sherman-Morrison updates of the covariance, and of
    every row's product with it)."""
    info = rows[seed].T @ rows[seed]
    info += 1e-12 * np.trace(info) / info.shape[0] * np.eye(info.shape[0])
    cov = np.linalg.inv(info)
    chosen = np.zeros(rows.shape[0], dtype=bool)
    chosen[seed] = True
    fav = np.asarray(favour)
    for step in range(poses - int(chosen.sum())):
        if step % REFRESH == 0:
            cr = rows @ cov  # row i: cov r_i
            quad = np.einsum("ij,ij->i", cr, rows)  # r_i' cov r_i
            cr = np.ascontiguousarray(cr.T)  # one row per column: the scores' columns are contiguous rows
        denom = 1.0 + quad
        best = _best_addition(cr, denom, np.diag(cov), scale, fav, chosen)
        chosen[best] = True
        u, d = cr[:, best].copy(), denom[best]
        w = rows @ u  # r_i' cov r_best
        cr -= np.outer(u, w) / d
        quad -= w ** 2 / d
        cov -= np.outer(u, u) / d
    return np.flatnonzero(chosen)


#: the favoured columns with the largest scaled variance whose scores bound every row's from below
#: (:func:`_best_addition`)
LEADING = 6


def _best_addition(cr: np.ndarray, denom: np.ndarray, var: np.ndarray, scale: np.ndarray, fav: np.ndarray,
                   chosen: np.ndarray) -> int:
    """The row not ``chosen`` whose addition gives the smallest ``max_j (var_j - cr_ji^2 / denom_i) scale_j`` over
    the columns ``fav`` (the first of the smallest; ``cr`` (P, N): column j's products with every row). Its score
    over the :data:`LEADING` columns of the largest ``var_j scale_j`` is at most a row's score (the same terms,
    fewer of them): the full score is needed only where that bound is no more than the full score of the row
    with the smallest bound."""
    def scores(rows: np.ndarray | slice, cols: np.ndarray) -> np.ndarray:
        return ((var[cols][:, None] - cr[cols][:, rows] ** 2 / denom[rows][None, :]) * scale[cols][:, None]).max(axis=0)

    if fav.size <= LEADING:
        score = scores(slice(None), fav)
        score[chosen] = np.inf
        return int(np.argmin(score))
    lead = fav[np.argsort(-(var[fav] * scale[fav]), kind="stable")[:LEADING]]
    bound = scores(slice(None), lead)
    bound[chosen] = np.inf
    first = int(np.argmin(bound))
    rows = np.flatnonzero(bound <= scores(np.array([first]), fav)[0])
    return int(rows[np.argmin(scores(rows, fav))])


def choose_recorded(program: Program, poses: int, noise: float | Sequence[float] = 1e-4,
                    favour: Sequence[str] = FAVOURED, options: SolveOptions = SolveOptions(),
                    motion_spacing: float = 0.02, targets: Mapping[str, float] | None = None) -> Program:
    """``program`` recording only the ``poses`` spiral targets that give the smallest largest predicted std
    of ``favour`` (names of free parameters; lengths weighed as angles over the rod length).

    With ``targets`` (name -> std, m or rad; free robot parameters and ``fixture0_x/y/z``) the choice
    minimises the largest ``std / target`` over those names instead, and ``favour`` is not used (the set-up
    search's choice against a reference: :func:`graphcal.studies.setup_goals.goal_stds`).

    A tenth of the budget is spread evenly over the spiral targets first (every spiral is seen), the rest
    chosen greedily. Unchosen spiral targets become transport via-points where two kept targets would
    otherwise lie more than ``motion_spacing`` (m) apart, and are left out elsewhere. The program itself when
    it records ``poses`` or fewer targets.
    """
    if poses < 1:
        raise GraphcalError(f"a program needs at least one recorded pose, got {poses}")
    if program.n_recorded <= poses:
        return program
    pool = predict(program, noise=noise, options=options)
    names = [n for n in pool.std if not n.startswith("fixture") and n != "rod_length"]
    columns = names + [f"fixture0_{a}" for a in "xyz"]  # pose_rows' columns
    wanted = list(targets) if targets is not None else list(favour)
    missing = [n for n in wanted if n not in columns]
    if missing:
        raise GraphcalError(f"cannot favour {', '.join(missing)}: not a free parameter of this solve "
                            f"(free: {', '.join(names)})")
    rows = pose_rows(program, names, noise)
    if targets is not None:
        scale = np.array([targets[n] ** -2 if n in targets else 0.0 for n in columns])
    else:
        scale = np.array([1.0 if is_angle(n) else program.rod_length ** -2 for n in names]
                         + [program.rod_length ** -2] * 3)
    seed = np.unique(np.linspace(0, rows.shape[0] - 1, max(poses // 10, min(poses, rows.shape[1]))).round().astype(int))
    keep = greedy_choice(rows, poses, [columns.index(n) for n in wanted], scale, seed)
    recorded = np.flatnonzero(program.recorded)
    chosen = np.zeros(program.n_targets, dtype=bool)
    chosen[recorded[keep]] = True
    aim = (f"std of {', '.join(favour)}" if targets is None else
           f"ratio of std to goal over {len(targets)} parameters")
    note = (f"{poses} of {program.n_recorded} spiral targets recorded, chosen for the smallest largest predicted "
            f"{aim}; the others are via-points where the motion needs them")
    return _thinned(program, chosen, motion_spacing, note)


def _thinned(program: Program, chosen: np.ndarray, motion_spacing: float, note: str) -> Program:
    """Spiral targets not ``chosen`` turned into transport via-points where needed, else left out."""
    spiral_target = program.recorded
    balls = tool_positions(program.model(), program.joints)
    keep = ~spiral_target | chosen
    kinds = list(program.kinds)
    last = 0
    for i in range(1, program.n_targets):
        if keep[i]:
            last = i
            continue
        following = i + 1 if i + 1 < program.n_targets else i
        if program.passes[following] != program.passes[i] or \
                np.linalg.norm(balls[following] - balls[last]) > motion_spacing:
            keep[i] = True
            kinds[i] = "transport"
            last = i
    idx = np.flatnonzero(keep)
    return replace(program, joints=program.joints[idx], kinds=tuple(kinds[i] for i in idx),
                   spiral=np.where(chosen[idx] | ~spiral_target[idx], program.spiral[idx], -1),
                   target=program.target[idx], wrist=program.wrist[idx], passes=program.passes[idx],
                   path=None, choice_note=note)
