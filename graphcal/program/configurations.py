"""Arm and wrist configurations of a joint row, and the joints a pose can take turned by whole turns.

A scattered program's tour stays in one configuration per pass: :func:`arm_of` (the shoulder or elbow
branch) and :func:`wrist_of` (the sign of the wrist joint, away from where the joints either side of it
line up, :func:`singular_angle`); :func:`wrist_passes` says whether a robot's poses split into one pass per
wrist configuration, :func:`flips` whether the other one is the same flange pose (a spherical wrist).
:func:`near_turns` turns a pose's :func:`turnable` joints by whole turns towards another row. SI units: rad.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from graphcal.program.tracking import _arm_sign, _chain_frames, _joint_frame_index
from graphcal.robot.kinematics import joint_axes
from graphcal.robot.model import RobotModel


@lru_cache(maxsize=32)
def singular_angle(model: RobotModel, joint: int) -> float | None:
    """The angle (rad) of ``joint`` (0-based) at which the joints either side of it line up (and again half a
    turn on), in [0, pi), where the three are singular and their configuration changes sign; None when they
    never do. Their axes' dot product is ``cos(q - phi)`` when both are at right angles to the joint's axis,
    whatever the other joints (it depends on q alone)."""
    n = model.n_joints
    if not 0 < joint < n - 1:
        return None
    q = np.zeros((3, n))
    q[:, joint] = (0.0, 0.5 * math.pi, math.pi)
    axes, _ = joint_axes(model, q)
    c = np.einsum("ki,ki->k", axes[:, joint - 1], axes[:, joint + 1])
    mean, cos_part, sin_part = 0.5 * (c[0] + c[2]), 0.5 * (c[0] - c[2]), c[1] - 0.5 * (c[0] + c[2])
    if abs(mean) > 1e-9 or abs(math.hypot(cos_part, sin_part) - 1.0) > 1e-9:
        return None
    phi = math.atan2(sin_part, cos_part) % math.pi  # the first of the two in [0, pi)
    return 0.0 if min(phi, math.pi - phi) < 1e-12 else phi


def wrist_singularity(model: RobotModel) -> float | None:
    """:func:`singular_angle` of the wrist joint, the one before the last (joints 5 and 7 of the Panda line up
    at q6 = 0 and pi)."""
    return singular_angle(model, model.n_joints - 2)


def wrist_passes(model: RobotModel) -> bool:
    """Whether a scattered program runs one pass per wrist configuration: on a six-joint arm (the sign of q5,
    its wrist singular at q5 = 0 with joints 4 and 6 in line) and on any chain whose wrist joint has such a
    singularity (:func:`wrist_singularity`: the Panda's q6 at 0 and pi), since no move joins the two signs.
    Other chains run all their poses in one pass."""
    return model.n_joints == 6 or wrist_singularity(model) is not None


def flips(model: RobotModel) -> bool:
    """Whether the other wrist configuration of a pose is ``q4 +/- pi, -q5, q6 +/- pi``
    (:func:`graphcal.program.passes.flipped_wrist`), the same flange pose on a six-axis arm's spherical wrist.
    A seven-joint arm has no such flip: each of its passes finds its own dock."""
    return model.n_joints == 6


def wrist_of(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Wrist configuration (M,) of joint rows ``q`` (M, n): the sign of q5 on a six-joint arm, of
    ``sin(q_w - phi)`` on another chain with a wrist singularity (:func:`wrist_singularity`), else 1."""
    if model.n_joints == 6:
        return np.sign(q[:, 4])
    phi = wrist_singularity(model)
    return np.ones(q.shape[0]) if phi is None else np.sign(np.sin(q[:, model.n_joints - 2] - phi))


def arm_of(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Arm configuration (M,) the tour stays in: :func:`graphcal.program.tracking._arm_sign` on a six-joint arm
    (a shoulder or elbow flip passes a singular pose). On a seven-joint arm the elbow's: the sign of
    ``sin(q4 - phi)`` (:func:`singular_angle`: joints 3 and 5 line up, the arm stretched), +1 on the side of
    the middle of joint 4's range (every pose of the Panda, whose q4 keeps one sign; the iiwa's q4 > 0); the
    self-motion turns the arm's plane but keeps the elbow's sign, and joints 1-3 alone do not say which
    branch the wrist point is on. 1 for every row of other chains."""
    if model.n_joints == 6:
        return _arm_sign(model, q)
    phi = singular_angle(model, 3) if model.n_joints == 7 else None
    if phi is None:
        return np.ones(q.shape[0])
    middle = math.sin(0.5 * (model.lower[3] + model.upper[3]) - phi)
    return np.sign(np.sin(q[:, 3] - phi)) * (-1.0 if middle < 0 else 1.0)


def elbow_of(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Elbow configuration (M,) +/-1 of a six-joint arm whose joints 2 and 3 are parallel: the side of the line
    from joint 2's axis to joint 3's on which the wrist point (frame 4's origin) lies, about joint 3's axis (0
    with the arm stretched, where the elbow changes sign). :func:`arm_of` is the product of the shoulder's and
    the elbow's signs: the arm leaning back with its elbow bent the other way has the same sign as the arm in
    front, and no move inside the limits joins the two. 1 for every row of other chains."""
    if model.n_joints != 6 or not q.shape[0]:
        return np.ones(q.shape[0])
    frames = _chain_frames(model, q, upto=4)
    k2, k3 = _joint_frame_index(model)[1:3]
    z2, z3 = frames[:, k2, :3, 2], frames[:, k3, :3, 2]
    if np.abs(np.abs(np.einsum("ij,ij->i", z2, z3)) - 1.0).max() > 1e-9:
        return np.ones(q.shape[0])
    o2, o3, wrist = frames[:, k2, :3, 3], frames[:, k3, :3, 3], frames[:, 4, :3, 3]
    return np.sign(np.einsum("ij,ij->i", z3, np.cross(o3 - o2, wrist - o3)))


def turnable(model: RobotModel) -> tuple[int, ...]:
    """Joints (0-based) whose range exceeds a whole turn: a pose can take them turned by 2 pi k (the same
    flange pose), which the tour uses to keep its moves short (joints 4 and 6 of the ABB arms; none of the
    Panda's)."""
    return tuple(j for j in range(model.n_joints) if model.upper[j] - model.lower[j] > 2 * math.pi)


def near_turns(model: RobotModel, pose: np.ndarray, here: np.ndarray, margin: float) -> np.ndarray:
    """``pose`` with its :func:`turnable` joints turned by whole turns (the same flange pose) towards ``here``,
    inside the limits less ``margin`` rad. (Joint 6 is not otherwise free, even with the ball on its axis: it turns the
    directions in which a6 and the other last-link parameters move the ball.)"""
    out = np.array(pose, dtype=float)
    for j in turnable(model):
        best = out[j]
        for k in (-2, -1, 1, 2):
            turned = pose[j] + 2 * math.pi * k
            if model.lower[j] + margin <= turned <= model.upper[j] - margin and \
                    abs(turned - here[j]) < abs(best - here[j]):
                best = turned
        out[j] = best
    return out


def near_turns_all(model: RobotModel, poses: np.ndarray, here: np.ndarray, margin: float) -> np.ndarray:
    """:func:`near_turns` of every row of ``poses`` (K, n) at once (the same values: the turns tried in its order,
    the first of the nearest kept)."""
    out = np.array(poses, dtype=float)
    for j in turnable(model):
        turned = poses[:, j, None] + _TURNS
        inside = (model.lower[j] + margin <= turned) & (turned <= model.upper[j] - margin)
        inside[:, 0] = True  # the pose itself, as it is
        gap = np.where(inside, np.abs(turned - here[j]), np.inf)
        out[:, j] = turned[np.arange(len(turned)), np.argmin(gap, axis=1)]
    return out


#: the whole turns :func:`near_turns` tries, in its order (none first)
_TURNS = 2 * math.pi * np.array([0.0, -2.0, -1.0, 1.0, 2.0])
