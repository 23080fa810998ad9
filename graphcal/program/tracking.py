"""Inverse kinematics along a program's targets (thesis 4.2): task-priority tracking of the nominal robot.

:func:`graphcal.program.chains.track_chain` solves the IK of the *nominal* model for every planned
target of a :class:`~graphcal.program.spirals.TargetPath`, in order, with
:func:`track_ik`, a task-priority Gauss-Newton: the ball position (3 DOF) is
the hard primary task; in its null space a secondary task pulls the tool z
axis towards its schedule (2 DOF) while penalising joint motion from the
previous target (weight ``orientation_damping``). The roll about the tool
axis is not constrained by the ball-bar (the cardan joint has 2 DOF, the
gimbal 3, so the rod may spin); it follows a roll schedule of the last joint
(``roll_limit``, ``roll_rate``) so that the parameters it moves are
observed. Along a path the tool axis is tracked by one damped step per
target (resolved rate): near the wrist singularity (tool axis along the
forearm) the tool lags behind its schedule instead of spinning joint 4, and
the wrist may pass through the singularity smoothly. Joint limits (thesis
Tables B.1, B.2, less ``limit_margin``) are an active set (a joint that
reaches its limit is held there) and, within 0.5 rad of a limit, the joint
regulariser pulls inwards.

The solver is vectorised over a batch of targets (every array operation
works on (M, ...) stacks; the start is found from 64 seeds in one batch).
The chain that keeps the arm in one configuration (:func:`~graphcal.program.chains.track_chain`)
runs target by target, each warm-started from the previous solution (with
a linear predictor from the two before), but only along a program's
*guide*, a few hundred targets whatever the spacing;
:func:`graphcal.program.follow.track_path` solves the program itself from
the guide in one vectorised pass.

A target is **unreachable** (:class:`Unreachable`) when the ball cannot be
put there inside the limits, the tool tilt would exceed the cardan limit,
the arm configuration would change (sign of the determinant of the
wrist-point Jacobian over joints 1-3: a shoulder or elbow flip), a joint
would jump more than ``max_joint_step`` from the previous target, or the
joint-space move from the previous target would take the ball more than
``max_excursion`` off the sphere. Unreachable targets are left out of the
program and listed in ``Program.unreachable``, in the CSV and RAPID headers
and on the command line, never dropped silently.

Between two targets the controller interpolates in joint space, so the
nominal ball leaves the sphere by roughly ``spacing**2 / (8 l)`` (0.2 mm
for 20 mm on a 0.25 m rod), which the soft-servoed robot and the rod take
up. SI units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from graphcal.program.spirals import _unit
from graphcal.robot.kinematics import cross, link_frames, tool_points_and_axes, tool_positions
from graphcal.robot.model import RobotModel

#: Within this distance (rad) of a joint limit the IK's joint regulariser
#: pulls the joint back towards the inside of its range.
LIMIT_ZONE = 0.5


@dataclass(frozen=True)
class Unreachable:
    """A planned target left out of the program, and why.

    ``target`` is its index in the planned :class:`TargetPath`; ``spiral``
    is -1 for transport and dock targets.
    """

    target: int
    kind: str
    spiral: int
    reason: str

    def __str__(self) -> str:
        where = f"spiral {self.spiral}" if self.spiral >= 0 else self.kind
        return f"target {self.target} ({where}): {self.reason}"

    @property
    def cause(self) -> str:
        """The kind of reason, without its numbers (for counting targets left out by cause)."""
        for start, cause in _CAUSES:
            if start in self.reason:
                if start == "position not reached" and "joint limit" in self.reason:
                    return "position out of reach inside the joint limits"
                return cause
        return self.reason


#: Phrases of the reasons the tracker gives, and the cause each one names.
_CAUSES = (
    ("position not reached", "position out of reach"),
    ("no IK solution", "no IK solution inside the joint limits"),
    ("beyond the cardan limit", "tool tilt beyond the cardan limit"),
    ("arm configuration would change", "the arm configuration would change"),
    ("would jump", "a joint would jump more than max_joint_step"),
    ("off the sphere", "the joint move would take the ball off the sphere (the rod)"),
    ("collides", "a collision (graphcal.program.collision)"),
)


def _joint_frame_index(model: RobotModel) -> list[int]:
    """Index in the chain (frame 0 = base) of the frame whose z axis is joint i's axis and whose origin is on it.

    Standard DH: frame i-1 (the joint rotates about z_{i-1}); modified DH
    (and Hayati's beta after alpha, a): frame i.
    """
    return [i if model.convention[i] == "dh" else i + 1 for i in range(model.n_joints)]


class _Links(NamedTuple):
    """A standard-DH chain's constants for :func:`_chain_frames` (None for other chains)."""

    theta: np.ndarray
    cos_alpha: np.ndarray
    sin_alpha: np.ndarray
    a: np.ndarray
    d: np.ndarray


#: :func:`_links` of the models seen lately, by id (each with the model, so that a reused id is not mistaken)
_LINKS: dict[int, tuple[RobotModel, _Links | None, list[int], np.ndarray]] = {}
#: :func:`_local_axes` of the models seen lately, by id (each with the model)
_AXES: dict[int, tuple[RobotModel, np.ndarray | None]] = {}


def _constants(model: RobotModel) -> tuple[_Links | None, list[int], np.ndarray]:
    """The DH constants (None when not a standard-DH chain without Hayati rotations), the joint frame index
    (:func:`_joint_frame_index`) and the tool offset (3,) m of ``model``, computed once per model."""
    entry = _LINKS.get(id(model))
    if entry is None or entry[0] is not model:
        links = None
        if not (any(model.beta) or any(c != "dh" for c in model.convention)):  # a URDF chain: "urdf"
            alpha = np.asarray(model.alpha)
            links = _Links(np.asarray(model.theta), np.cos(alpha), np.sin(alpha), np.asarray(model.a),
                           np.asarray(model.d))
        if len(_LINKS) > 32:
            _LINKS.clear()
        entry = _LINKS[id(model)] = (model, links, _joint_frame_index(model), np.asarray(model.tool, dtype=float))
    return entry[1], entry[2], entry[3]


def _chain_frames(model: RobotModel, q: np.ndarray, upto: int | None = None) -> np.ndarray:
    """Frames 0 (the base) to n of the chain, (M, n + 1, 4, 4), for joints q (M, n) rad (no tool offset); with
    ``upto`` on a standard-DH chain, frames 0 to ``upto`` only (the same values).

    For a standard-DH chain without Hayati rotations, the product of the
    links' ``A_i`` matrices, all links at once (few array operations: the
    tracker calls this for one target at a time); otherwise
    :func:`~graphcal.robot.kinematics.link_frames`. Both agree to rounding.
    """
    m, n = q.shape
    links = _constants(model)[0]
    if links is None:
        base = np.broadcast_to(np.eye(4), (m, 1, 4, 4))
        return np.concatenate([base, link_frames(model, q)], axis=1)
    n = n if upto is None else upto
    angle = q[:, :n] + links.theta[:n]
    ct, st = np.cos(angle), np.sin(angle)
    ca, sa, a = links.cos_alpha[:n], links.sin_alpha[:n], links.a[:n]
    link = np.zeros((m, n, 4, 4))
    link[..., 0, 0], link[..., 0, 1], link[..., 0, 2], link[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    link[..., 1, 0], link[..., 1, 1], link[..., 1, 2], link[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    link[..., 2, 1], link[..., 2, 2], link[..., 2, 3] = sa, ca, links.d[:n]
    link[..., 3, 3] = 1.0
    out = np.empty((m, n + 1, 4, 4))
    out[:, 0] = np.eye(4)
    out[:, 1] = link[:, 0]
    for i in range(1, n):
        np.matmul(out[:, i], link[:, i], out=out[:, i + 1])
    return out


def _tool_point(model: RobotModel, chain: np.ndarray) -> np.ndarray:
    """Tool points (M, 3) m from :func:`_chain_frames`."""
    last = chain[:, -1]
    return last[:, :3, 3] + last[:, :3, :3] @ _constants(model)[2]


def _local_axes(model: RobotModel) -> np.ndarray | None:
    """The joint axes (n, 3), unit, each in its joint's frame (a URDF chain's own); None where every joint
    turns about its frame's z axis (every DH and MDH chain), which :func:`_tool_kinematics` then reads off
    the frames. Computed once per model."""
    entry = _AXES.get(id(model))
    if entry is None or entry[0] is not model:
        axes = np.asarray(model.chain.local_axes, dtype=float)
        if np.all(axes[:, :2] == 0.0) and np.all(axes[:, 2] > 0.0):
            axes = None
        else:
            axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        if len(_AXES) > 32:
            _AXES.clear()
        entry = _AXES[id(model)] = (model, axes)
    return entry[1]


def _tool_kinematics(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Tool point (M, 3), its joint Jacobian (M, 3, n), tool z axis (M, 3) and its Jacobian (M, 3, n).

    One walk of the chain for q (M, n) rad: a revolute joint with axis w
    through o moves the tool point by ``w x (p - o)`` and turns the tool
    axis by ``w x z`` per radian.
    """
    frames = _chain_frames(model, q)
    chain = frames[:, _constants(model)[1]]
    p = _tool_point(model, frames)
    z = frames[:, -1, :3, 2]
    axes, origins = chain[:, :, :3, 2], chain[:, :, :3, 3]
    local = _local_axes(model)
    if local is not None:  # a URDF joint turns about its own axis, given in its frame (the iiwa's y axes)
        axes = np.einsum("mnij,nj->mni", chain[:, :, :3, :3], local)
    if q.shape[0] == 1:  # one row (a tracking IK step): the same products in floats, the same layout
        jp, jz = _one_row_crosses(axes[0].tolist(), origins[0].tolist(), p[0].tolist(), z[0].tolist())
        return p, jp, z, jz
    jp = cross(axes, p[:, None, :] - origins).transpose(0, 2, 1)
    jz = cross(axes, z[:, None, :]).transpose(0, 2, 1)
    return p, jp, z, jz


def _one_row_crosses(axes: list, origins: list, p: list, z: list) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_tool_kinematics`'s ``cross(axes, p - origins)`` and ``cross(axes, z)`` of one row, each (1, 3, n) as
    the transposed (1, n, 3) arrays it makes, from Python floats: the operations of
    :func:`~graphcal.robot.kinematics.cross`, in its order."""
    jp, jz = [], []
    for (a0, a1, a2), (o0, o1, o2) in zip(axes, origins, strict=True):
        d0, d1, d2 = p[0] - o0, p[1] - o1, p[2] - o2
        jp.append((a1 * d2 - a2 * d1, a2 * d0 - a0 * d2, a0 * d1 - a1 * d0))
        jz.append((a1 * z[2] - a2 * z[1], a2 * z[0] - a0 * z[2], a0 * z[1] - a1 * z[0]))
    return np.array([jp]).transpose(0, 2, 1), np.array([jz]).transpose(0, 2, 1)


def _damped_pinv(jac: np.ndarray, damping: float | np.ndarray) -> np.ndarray:
    """Damped pseudo-inverses J^T (J J^T + mu^2 I)^-1 of a stack (M, r, n) -> (M, n, r)."""
    r = jac.shape[1]
    mu2 = np.broadcast_to(np.asarray(damping, float) ** 2, (jac.shape[0],))
    jjt = jac @ jac.transpose(0, 2, 1) + mu2[:, None, None] * np.eye(r)
    return np.linalg.solve(jjt, jac).transpose(0, 2, 1)


def _arm_sign(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Arm configuration (M,) +/-1: sign of det d(wrist point)/d(q1, q2, q3).

    The wrist point is the origin of frame 4; the sign flips only when the
    shoulder or the elbow passes a singular pose.
    """
    chain = _chain_frames(model, q, upto=4)  # frames 0..4 (0..n for a chain not in standard DH)
    wrist = chain[:, 4, :3, 3]
    cols = []
    for k in _joint_frame_index(model)[:3]:
        z, o = chain[:, k, :3, 2], chain[:, k, :3, 3]
        cols.append(cross(z, wrist - o))
    return np.sign(np.linalg.det(np.stack(cols, axis=2)))


def track_ik(
    model: RobotModel,
    positions: np.ndarray,
    tool_axis: np.ndarray,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    q_ref: np.ndarray | None = None,
    tol: float = 1e-10,
    max_iter: int = 80,
    orientation_damping: float = 0.05,
    max_step: float = 0.2,
    orientation_iterations: int | None = None,
    centring: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints that put the tool point on ``positions`` and the tool z axis near ``tool_axis``.

    Task-priority Gauss-Newton, vectorised over M targets: the position is
    the primary task (solved exactly when reachable); in its null space the
    secondary task minimises

        ||z(q) - tool_axis||^2 + mu^2 ||q - q_ref||^2 + nu^2 sum_j ((q_j - m_j) / h_j)^2,

    (``mu = orientation_damping``, ``nu = centring``, ``m_j`` and ``h_j`` the
    middle and half-width of joint j's range),

    so the tool axis follows its schedule where that costs little joint
    motion and yields (lags behind the schedule) near a wrist singularity
    instead of spinning joint 4. Without ``q_ref`` the secondary task is
    plain damped least squares on the tool axis, iterated to convergence.
    Joints are clipped to ``[lower, upper]``; a joint that hits a limit is
    held there for the remaining iterations (an active set).

    Parameters
    ----------
    model : RobotModel
    positions : (M, 3) array, m
    tool_axis : (M, 3) array of unit vectors
    q0 : (M, n) array, rad, starting joints
    lower, upper : (n,) arrays, rad, joint limits to respect
    q_ref : (M, n) array, rad, or None: joints to stay near (the previous
        target; :func:`~graphcal.program.chains.track_chain` puts the roll schedule in its last joint)
    tol : m, position tolerance
    max_iter : iterations
    orientation_damping : mu above (tool-axis error, unitless, per rad of joint motion)
    max_step : rad, largest joint step norm per iteration
    centring : nu above: a weak pull of every joint towards the middle of
        its range (with ``q_ref``), so that a wrist that keeps turning one way
        unwinds instead of running into its limit
    orientation_iterations : number of iterations with the tool-axis task
        (None: all). Along a path 1 gives resolved-rate tracking: one damped
        step towards the scheduled axis per target, then minimum-norm
        position corrections.

    Returns
    -------
    q : (M, n) array, rad
    position_error : (M,) array, m
    at_limit : (M, n) bool array, joints at a limit
    """
    q = np.clip(np.array(q0, dtype=float), lower, upper)
    m, n = q.shape
    locked = np.zeros((m, n), dtype=bool)
    eye = np.eye(n)
    mu2 = orientation_damping**2
    nu2 = centring**2
    mid = 0.5 * (lower + upper)
    weight = 1.0 / (0.5 * (upper - lower)) ** 2
    active = np.ones(m, dtype=bool)
    best = np.full(m, np.inf)
    stalled = np.zeros(m, dtype=int)
    for it in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        p, jp, z, jz = _tool_kinematics(model, q[idx])
        ep = positions[idx] - p
        eo = tool_axis[idx] - z
        err = np.linalg.norm(ep, axis=1)
        free = (~locked[idx]).astype(float)
        jp = jp * free[:, None, :]
        jz = jz * free[:, None, :]
        pinv_p = _damped_pinv(jp, 1e-4 * np.minimum(err, 1.0) + 1e-6)
        dq1 = (pinv_p @ ep[:, :, None])[:, :, 0]
        null = (eye - pinv_p @ jp) * free[:, None, :] * free[:, :, None]
        a = jz @ null
        rhs = eo - (jz @ dq1[:, :, None])[:, :, 0]
        if orientation_iterations is not None and it >= orientation_iterations:
            x = 0.0
        elif q_ref is None:
            x = (_damped_pinv(a, orientation_damping) @ rhs[:, :, None])[:, :, 0]
        else:
            b = (q[idx] + dq1 - q_ref[idx]) * free
            c = (q[idx] + dq1 - mid) * free * weight
            lhs = a.transpose(0, 2, 1) @ a + mu2 * null + nu2 * (null * weight[None, None, :]) @ null + 1e-12 * eye
            g = (a.transpose(0, 2, 1) @ rhs[:, :, None] - mu2 * (null @ b[:, :, None])
                 - nu2 * (null @ c[:, :, None]))
            x = (null @ np.linalg.solve(lhs, g))[:, :, 0]
        dq = dq1 + x
        norm = np.linalg.norm(dq, axis=1)
        dq *= np.minimum(1.0, max_step / np.maximum(norm, 1e-300))[:, None]
        new = q[idx] + dq
        locked[idx] |= (new < lower) | (new > upper)
        q[idx] = np.clip(new, lower, upper)
        done = (err < tol) & (norm < 1e-10)
        # Give up on a target whose position error has stopped falling (out of reach).
        better = err < 0.99 * best[idx]
        best[idx] = np.minimum(best[idx], err)
        stalled[idx] = np.where(better | (err < tol), 0, stalled[idx] + 1)
        active[idx[done | (stalled[idx] >= 10)]] = False
    err = np.linalg.norm(positions - _tool_point(model, _chain_frames(model, q)), axis=1)
    at_limit = (q <= lower + 1e-12) | (q >= upper - 1e-12)
    return q, err, at_limit


def _start_joints(model: RobotModel, position: np.ndarray, axis: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray, tol: float, seeds: int = 64, roll: float = 0.0) -> np.ndarray | None:
    """A start for the path: the IK solution nearest the zero position over a batch of seeds.

    ``roll`` (rad) is the scheduled last joint; the seeds start there.
    """
    rng = np.random.default_rng(0)
    mid = np.clip(np.zeros(model.n_joints), lower, upper)
    mid[-1] = np.clip(roll, lower[-1], upper[-1])
    q0 = np.vstack([mid, rng.uniform(lower, upper, (seeds - 1, model.n_joints))])
    q0[:, 0] = np.clip(math.atan2(position[1], position[0]) - model.theta[0], lower[0], upper[0])
    q0[1:, 0] += rng.normal(0.0, 0.05, seeds - 1)
    q0[:, -1] = mid[-1]
    m = q0.shape[0]
    q, err, _ = track_ik(model, np.repeat(position[None], m, 0), np.repeat(axis[None], m, 0),
                         np.clip(q0, lower, upper), lower, upper, tol=tol, max_iter=120)
    z = _tool_z(model, q)
    tilt_err = np.arccos(np.clip(np.sum(z * axis, axis=1), -1.0, 1.0))
    ok = err < tol
    if not ok.any():
        return None
    cost = np.linalg.norm(q - mid, axis=1) + 10.0 * tilt_err
    cost[~ok] = np.inf
    return q[int(np.argmin(cost))]


def tool_tilts(model: RobotModel, q: np.ndarray, fixture) -> np.ndarray:
    """Angle (N,) rad between the tool z axis and the rod (ball -> fixture) at joint rows ``q`` (N, n)."""
    return tilts_of(*tool_points_and_axes(model, q), fixture)


def tilts_of(point: np.ndarray, axis: np.ndarray, fixture) -> np.ndarray:
    """:func:`tool_tilts` from the tool points (N, 3) m and z axes (N, 3) (:func:`tool_points_and_axes`)."""
    rod = _unit(np.asarray(fixture, dtype=float) - point)
    return np.arccos(np.clip(np.sum(axis * rod, axis=1), -1.0, 1.0))


def _tool_z(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Tool z axes (M, 3) for joints q (M, n) rad (the last frame's z column)."""
    return _chain_frames(model, q)[:, -1, :3, 2]


def excursion(model: RobotModel, q: np.ndarray, centre: np.ndarray, rod_length: float) -> np.ndarray:
    """Distance (N-1,) m of the tool ball from the sphere halfway between consecutive joint rows.

    The controller interpolates ``MoveAbsJ`` in joint space; the midpoint
    ``(q[k] + q[k+1]) / 2`` is where the nominal ball is furthest from the
    sphere for a short move (about ``spacing**2 / (8 l)`` on a smooth path).

    Parameters
    ----------
    model : RobotModel
    q : (N, n) array, rad, consecutive targets
    centre : (3,) array, m
    rod_length : float, m
    """
    q = np.asarray(q, dtype=float)
    mid = 0.5 * (q[1:] + q[:-1])
    return np.abs(np.linalg.norm(tool_positions(model, mid) - np.asarray(centre), axis=1) - rod_length)
