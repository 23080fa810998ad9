"""Vectorised forward kinematics and analytic tool-point Jacobians.

Every function takes joint positions ``q`` of shape (N, n_joints) in rad and
works on all N poses at once; the only Python loop is over the few
elementary motions of the chain, never over poses.

A joint transform is a product of elementary motions (rotations about, and
translations along, a local axis), which the model's chain declares
(:attr:`graphcal.robot.chain.Chain.motions`, the same list for DH, MDH,
Hayati and URDF chains). Walking the chain once gives, for every
motion, its axis ``w`` and its origin ``o`` in the base frame; the tool
point ``p`` then moves by

- ``w x (p - o)`` per radian of a rotation (theta_i, q_i, alpha_i, beta_i),
- ``w`` per metre of a translation (a_i, d_i, tool components),

which is the table of ``design.md``: ``dp/dtheta_i = z_{i-1} x (p - o_{i-1})``,
``dp/dd_i = z_{i-1}``, ``dp/da_i = x_i``, ``dp/dalpha_i = x_i x (p - o_i)``.

A URDF joint's origin is three translations along the parent frame's axes
(``<joint>_x, _y, _z``) and three rotations about the current z, y and x axes
(``_yaw, _pitch, _roll``: ``Rot_z Rot_y Rot_x``), then the joint's motion
about (revolute) or along (prismatic) its unit axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np

from graphcal.errors import ModelError
from graphcal.robot.model import TOOL_NAMES, RobotModel


@dataclass(frozen=True)
class PoseJacobians:
    """Tool points and their analytic Jacobians for N poses.

    Attributes
    ----------
    position : (N, 3) array, m
        Tool point (ball centre) in the base frame.
    parameters : (N, 3, P) array
        dp/dparameter, m/m for lengths and m/rad for angles, columns in the
        order of ``names``.
    joints : (N, 3, n_joints) array, m/rad
        dp/dq (None when not asked for).
    names : tuple of str
        Parameter names of the columns of ``parameters``.
    """

    position: np.ndarray
    parameters: np.ndarray
    joints: np.ndarray | None
    names: tuple[str, ...]


def _as_poses(model: RobotModel, q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != model.n_joints:
        raise ModelError(
            f"joint array has shape {q.shape}; robot '{model.name}' needs (N, {model.n_joints}) in rad"
        )
    return q


@lru_cache(maxsize=1024)
def _cos_sin(angle: float) -> tuple[np.float64, np.float64]:
    """``np.cos(angle), np.sin(angle)`` of a chain's constant angle, rad."""
    return np.cos(angle), np.sin(angle)


#: rows up to which :func:`_rotate` broadcasts a joint's cosine and sine over the three columns instead of repeating
#: them (the same products: for a few rows the calls cost more than the products)
BROADCAST_ROWS = 64


def _rotate(cols: list[np.ndarray], axis: int, angle: np.ndarray | float) -> list[np.ndarray]:
    """Columns of ``R @ Rot_axis(angle)`` from the columns of R, each (N, 3)."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    if isinstance(angle, float):  # a constant of the chain: its cosine and sine once
        c, s = _cos_sin(angle)
    else:
        c = np.cos(angle)
        s = np.sin(angle)
    if np.ndim(angle):  # each repeated over the three columns: an (N, 3) by (N, 1) product runs three at a time
        if len(c) > BROADCAST_ROWS:
            c = np.repeat(c, 3).reshape(-1, 3)
            s = np.repeat(s, 3).reshape(-1, 3)
        else:  # a few rows (a tracking IK step): the same products, broadcast, without the copies' calls
            c = c[:, None]
            s = s[:, None]
    out = list(cols)
    out[i] = c * cols[i] + s * cols[j]
    out[j] = c * cols[j] - s * cols[i]
    return out


def cross(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``np.cross(a, b)`` over the last axis of (..., 3) arrays (broadcast), the same floating-point operations,
    written into ``out`` when given (a (..., 3) view); ``np.cross`` spends about 60 us a call on axis
    handling, which dominates for the few poses a tracking IK step or a chunk of the solve has."""
    a, b = np.asarray(a), np.asarray(b)
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def row_norms(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` of (..., 3) vectors, the same floating-point operations (the squares summed
    in order), without numpy's reduction over an axis of three elements, which costs more than the sums."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.sqrt(x * x + y * y + z * z)


def _rotate_about(cols: list[np.ndarray], axis: tuple[float, float, float], angle: np.ndarray) -> list[np.ndarray]:
    """Columns of ``R @ Rot(axis, angle)`` for a unit ``axis`` in the frame of R (Rodrigues), each (N, 3)."""
    for k in range(3):
        if abs(abs(axis[k]) - 1.0) < 1e-15:  # a principal axis, the usual case: the cheap rotation
            return _rotate(cols, k, angle if axis[k] > 0 else -angle)
    k = np.asarray(axis)
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    rot = np.eye(3) + s * skew + (1 - c) * (skew @ skew)  # (N, 3, 3)
    return [sum(cols[j] * rot[:, j, m, None] for j in range(3)) for m in range(3)]


@lru_cache(maxsize=64)
def _principal(axis: tuple[float, float, float]) -> tuple[int, float] | None:
    """(k, +/-1) where the unit ``axis`` is +/- the k-th axis of its frame (its other components 0), else None."""
    for k in range(3):
        if abs(axis[k]) == 1.0 and axis[(k + 1) % 3] == 0.0 and axis[(k + 2) % 3] == 0.0:
            return k, axis[k]
    return None


def _motion(cols: list[np.ndarray], origin: np.ndarray, kind: str, axis: int, value: float, name: str,
            record: set[str] | None, motions: dict, before: int) -> tuple[list[np.ndarray], np.ndarray]:
    """One constant elementary motion (a rotation by ``value`` rad about, or a translation by ``value`` m
    along, the current frame's ``axis``), recorded under ``name`` when asked for, with ``before`` the
    first joint it moves; the frame after it."""
    if record is not None and name in record:
        motions[name] = (kind, cols[axis], origin, before)
    if value == 0.0:
        return cols, origin
    if kind == "rot":
        return _rotate(cols, axis, value), origin
    return cols, origin + value * cols[axis]


def _walk(model: RobotModel, q: np.ndarray, record: set[str] | None, links: list | None = None):
    """Walk the chain's elementary motions (:attr:`graphcal.robot.chain.Chain.motions`) for all poses.

    Returns the final rotation columns, the tool point, for every parameter
    name in ``record`` the (kind, axis, origin, first joint it moves) of its
    elementary motion, and every joint's (axis, origin). When ``links`` is a list, the frame after
    each joint's transform is appended to it as (columns, origin).

    A joint's own motion turns about (or slides along) a local axis by ``q_i``
    plus the motion's constant (a DH joint's ``theta_i``), or about a unit
    axis of its frame (a URDF joint, no constant).
    """
    n_poses = q.shape[0]
    cols = [np.zeros((n_poses, 3)) for _ in range(3)]
    for k in range(3):
        cols[k][:, k] = 1.0
    origin = np.zeros((n_poses, 3))
    motions: dict[str, tuple[str, np.ndarray, np.ndarray, int]] = {}
    joints: list[tuple[np.ndarray, np.ndarray]] = []
    for i, steps in enumerate(model.chain.motions):
        for step in steps:
            if not step.joint:
                if record is None and step.value == 0.0:  # nothing to record, no motion
                    continue
                cols, origin = _motion(cols, origin, step.kind, step.axis, step.value, step.name, record, motions,
                                       len(joints))
                continue
            axis = step.axis
            if isinstance(axis, int):
                world = cols[axis]
            elif (principal := _principal(axis)) is not None:  # the usual URDF axis: a column, no sum of products
                world = cols[principal[0]] if principal[1] > 0 else -cols[principal[0]]
            else:
                world = axis[0] * cols[0] + axis[1] * cols[1] + axis[2] * cols[2]
            joints.append((world, origin))
            if record is not None and step.name in record:
                motions[step.name] = (step.kind, world, origin, len(joints))
            if step.kind == "trans":
                origin = origin + q[:, i, None] * world
            elif isinstance(axis, int):
                cols = _rotate(cols, axis, q[:, i] + step.value)
            else:
                cols = _rotate_about(cols, axis, q[:, i])
        if links is not None:
            links.append((cols, origin))
    for axis, name in enumerate(TOOL_NAMES):
        if record is not None and name in record:
            motions[name] = ("trans", cols[axis], origin, model.n_joints)
        value = model.tool[axis]
        if value != 0.0:
            origin = origin + value * cols[axis]
    return cols, origin, motions, joints


#: :func:`_one_row_steps` of the models seen lately, by id (each with the model, so that a reused id is not mistaken)
_ONE_ROW: dict[int, tuple[RobotModel, tuple | None]] = {}


def _one_row_steps(model: RobotModel) -> tuple | None:
    """The chain's walk for :func:`_walk_one`: (constant steps, joint rotations), computed once per model; None
    for a chain with a prismatic joint or a joint axis off its frame's axes (:func:`_walk` then).

    A constant step is ``("rot", axis, cos, sin)`` or ``("trans", axis, value)``, a joint's ``("joint", axis, i)``
    (its angle the ``i``-th of the joint rotations ``(joint, sign, constant)``: ``q_j + constant`` for a DH-family
    joint, ``sign * q_j`` for a URDF joint, whose constant is NaN)."""
    entry = _ONE_ROW.get(id(model))
    if entry is not None and entry[0] is model:
        return entry[1]
    steps: list[tuple] = []
    angles: list[tuple[int, float, float]] = []
    out: tuple | None = None
    for i, motions in enumerate(model.chain.motions):
        for step in motions:
            if not step.joint:
                if step.value != 0.0:
                    steps.append(("rot", step.axis, *(float(v) for v in _cos_sin(step.value))) if step.kind == "rot"
                                 else ("trans", step.axis, float(step.value)))
                continue
            if step.kind == "trans":
                break
            if isinstance(step.axis, int):
                steps.append(("joint", step.axis, len(angles)))
                angles.append((i, 1.0, float(step.value)))
            elif (principal := _principal(step.axis)) is not None:  # _rotate_about's rotation, -q about -axis
                steps.append(("joint", principal[0], len(angles)))
                angles.append((i, principal[1], math.nan))  # no constant: _walk adds none
            else:
                break
        else:
            steps.append(("link",))
            continue
        break
    else:
        constant = np.array([a[2] for a in angles])
        mode = "urdf" if np.isnan(constant).all() else "dh" if not np.isnan(constant).any() else "mixed"
        out = (tuple(steps), np.array([a[0] for a in angles]), np.array([a[1] for a in angles]), constant,
               tuple(float(v) for v in model.tool), mode)
    if len(_ONE_ROW) > 32:
        _ONE_ROW.clear()
    _ONE_ROW[id(model)] = (model, out)
    return out


def _walk_one(model: RobotModel, q: np.ndarray, joints: list | None = None
              ) -> tuple[list[tuple[list[list[float]], list[float]]], list[float]] | None:
    """:func:`_walk` of one row ``q`` (1, n) in Python floats: every link's frame (columns, origin) and the tool
    point, the same floating-point operations (the joints' cosines and sines from numpy, the products and sums
    of IEEE doubles in the same order), without numpy's cost per call on (1, 3) arrays; every joint's (axis,
    origin) appended to ``joints`` when given; None where :func:`_one_row_steps` does not apply."""
    walk = _one_row_steps(model)
    if walk is None:
        return None
    steps, joint, sign, constant, tool, mode = walk
    angle = q[0, joint]
    if mode == "urdf":  # sign * q: an exact negation where the axis is negative, as _rotate_about's -angle
        angle = angle * sign
    elif mode == "dh":
        angle = angle + constant
    else:
        urdf = np.isnan(constant)
        angle = np.where(urdf, angle * sign, angle + np.where(urdf, 0.0, constant))
    cos, sin = np.cos(angle).tolist(), np.sin(angle).tolist()
    cols = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    origin = [0.0, 0.0, 0.0]
    links = []
    for step in steps:
        kind = step[0]
        if kind == "link":
            links.append((cols, origin))
            continue
        axis = step[1]
        if kind == "trans":
            value, col = step[2], cols[axis]
            origin = [origin[0] + value * col[0], origin[1] + value * col[1], origin[2] + value * col[2]]
            continue
        if kind == "rot":
            c, s = step[2], step[3]
        else:
            c, s = cos[step[2]], sin[step[2]]
            if joints is not None:
                col = cols[axis]
                joints.append((col if sign[step[2]] > 0 else [-col[0], -col[1], -col[2]], origin))
        i, j = (axis + 1) % 3, (axis + 2) % 3
        a, b = cols[i], cols[j]
        cols = list(cols)
        cols[i] = [c * a[0] + s * b[0], c * a[1] + s * b[1], c * a[2] + s * b[2]]
        cols[j] = [c * b[0] - s * a[0], c * b[1] - s * a[1], c * b[2] - s * a[2]]
    point = origin
    for axis in range(3):
        if tool[axis] != 0.0:
            value, col = tool[axis], cols[axis]
            point = [point[0] + value * col[0], point[1] + value * col[1], point[2] + value * col[2]]
    return links, point


def forward(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Tool frames for joint positions ``q``.

    Parameters
    ----------
    model : RobotModel
    q : (N, n_joints) or (n_joints,) array, rad

    Returns
    -------
    (N, 4, 4) array (or (4, 4) for a single pose): homogeneous transforms of
    the tool frame (frame n rotated, origin at the tool point; for a URDF
    chain the tip link's frame) in the base frame, translation in m.
    """
    single = np.ndim(q) == 1
    q = _as_poses(model, q)
    cols, origin, _, _ = _walk(model, q, None)
    roll, pitch, yaw = model.chain.tip_rpy  # the tip link's fixed rotation (it does not move the ball)
    for axis, angle in ((2, yaw), (1, pitch), (0, roll)):
        cols = _rotate(cols, axis, angle) if angle else cols
    frames = np.zeros((q.shape[0], 4, 4))
    frames[:, :3, 0] = cols[0]
    frames[:, :3, 1] = cols[1]
    frames[:, :3, 2] = cols[2]
    frames[:, :3, 3] = origin
    frames[:, 3, 3] = 1.0
    return frames[0] if single else frames


def link_frames(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Frames of every link (after each joint's transform A_i), shape (N, n_joints, 4, 4), m.

    Link i's frame is frame i of the chain; the tool offset is not applied.
    """
    q = _as_poses(model, q)
    if q.shape[0] == 1 and (one := _walk_one(model, q)) is not None:  # one row: the walk in floats
        return np.array([[[[c[0][r], c[1][r], c[2][r], o[r]] for r in range(3)] + [[0.0, 0.0, 0.0, 1.0]]
                          for c, o in one[0]]])
    links: list[tuple[list[np.ndarray], np.ndarray]] = []
    _walk(model, q, None, links)
    out = np.zeros((q.shape[0], model.n_joints, 4, 4))
    for i, (cols, origin) in enumerate(links):
        for k in range(3):
            out[:, i, :3, k] = cols[k]
        out[:, i, :3, 3] = origin
        out[:, i, 3, 3] = 1.0
    return out


def joint_axes(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis ``z_{i-1}`` (unit) and a point ``o_{i-1}`` (m) of every joint, base frame, each (N, n_joints, 3)."""
    q = _as_poses(model, q)
    _, _, _, joints = _walk(model, q, None)
    return np.stack([a for a, _ in joints], axis=1), np.stack([o for _, o in joints], axis=1)


def geometric_jacobian(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool frames (N, 4, 4) and the geometric Jacobian (N, 6, n_joints): rows 0-2 the tool
    point's velocity (m/rad), rows 3-5 the tool frame's angular velocity (rad/rad), base frame."""
    q = _as_poses(model, q)
    frames = forward(model, q)
    axes, origins = joint_axes(model, q)
    p = frames[:, None, :3, 3]
    prismatic = np.asarray(model.prismatic)[None, :, None]
    linear = np.where(prismatic, axes, cross(axes, p - origins))
    jac = np.concatenate([linear, np.where(prismatic, 0.0, axes)], axis=2).transpose(0, 2, 1)
    return frames, jac


def tool_points_and_axes(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool points (N, 3) m and the last link's z axes (N, 3) for q (N, n_joints) rad, one walk of the chain:
    the values of :func:`tool_positions` and of ``link_frames(model, q)[:, -1, :3, 2]``."""
    q = _as_poses(model, q)
    if q.shape[0] == 1 and (one := _walk_one(model, q)) is not None:  # one row: the walk in floats
        return np.array([one[1]]), np.array([one[0][-1][0][2]])
    links: list[tuple[list[np.ndarray], np.ndarray]] = []
    _, point, _, _ = _walk(model, q, None, links)
    return point, links[-1][0][2]


def tool_positions(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Tool points (ball centres) in the base frame, (N, 3) in m, for q (N, n_joints) rad."""
    q = _as_poses(model, q)
    if q.shape[0] == 1 and (one := _walk_one(model, q)) is not None:  # one row: the walk in floats
        return np.array([one[1]])
    return _walk(model, q, None)[1]


def jacobians(model: RobotModel, q: np.ndarray, names: Sequence[str] | None = None, *,
              joints: bool = True) -> PoseJacobians:
    """Tool points with their parameter and joint Jacobians, one vectorised pass.

    Parameters
    ----------
    model : RobotModel
    q : (N, n_joints) array, rad
    names : parameter names for the columns; default ``model.joint_parameter_names``
        (the 24 DH parameters of a six-axis robot, grouped a, alpha, d, theta; a URDF chain's
        6 origin parameters per joint).
    joints : False leaves ``PoseJacobians.joints`` None (the solve's point model needs
        only the parameter columns; about 15 % of the time).
    """
    q = _as_poses(model, q)
    names = tuple(model.joint_parameter_names if names is None else model.check_names(names))
    if not names and joints and q.shape[0] == 1:  # one row's joint Jacobian: the walk in floats
        walked: list[tuple[list[float], list[float]]] = []
        if (one := _walk_one(model, q, walked)) is not None:
            p = one[1]
            columns = []
            for (a0, a1, a2), origin in walked:  # cross(axis, p - origin), as cross() computes it
                d0, d1, d2 = p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]
                columns.append((a1 * d2 - a2 * d1, a2 * d0 - a0 * d2, a0 * d1 - a1 * d0))
            return PoseJacobians(position=np.array([p]), parameters=np.empty((1, 3, 0)),
                                 joints=np.array([[[c[r] for c in columns] for r in range(3)]]), names=names)
    _, p, motions, joint_motions = _walk(model, q, set(names))
    jp = np.empty((q.shape[0], 3, len(names)))
    for c, name in enumerate(names):
        kind, axis, origin, _ = motions[name]
        if kind == "rot":
            cross(axis, p - origin, jp[:, :, c])
        else:
            jp[:, :, c] = axis
    jq = None
    if joints:
        jq = np.empty((q.shape[0], 3, model.n_joints))
        for i, (axis, origin) in enumerate(joint_motions):
            if model.prismatic[i]:
                jq[:, :, i] = axis
            else:
                cross(axis, p - origin, jq[:, :, i])
    return PoseJacobians(position=p, parameters=jp, joints=jq, names=names)


@dataclass(frozen=True)
class SecondOrderJacobians:
    """:class:`PoseJacobians` with the derivatives of the joint Jacobian ``J_q = dp/dq``.

    Attributes
    ----------
    first : PoseJacobians
        Tool points, ``dp/dparameter`` (N, 3, P) and ``dp/dq`` (N, 3, n).
    joints_by_parameter : (N, 3, n, P) array
        ``d J_q / d parameter``: m/rad per m for lengths, per rad for angles.
    joints_by_joint : (N, 3, n, n) array
        ``d J_q / d q`` (last axis the joint moved), m/rad^2.
    """

    first: PoseJacobians
    joints_by_parameter: np.ndarray
    joints_by_joint: np.ndarray


def second_order_jacobians(model: RobotModel, q: np.ndarray, names: Sequence[str]) -> SecondOrderJacobians:
    """Tool points, their first Jacobians and the derivatives of the joint Jacobian, one walk.

    Joint i's column is ``w_i x (p - o_i)`` (``w_i`` for a prismatic joint).
    A motion k (a parameter or a joint: a rotation about ``a`` through
    ``o_k``, or a translation along ``a``) moves the tool point by ``dp_k``
    and, when it comes before joint i in the chain, turns that joint's axis
    by ``a x w_i`` and moves its origin by ``a x (o_i - o_k)`` (by ``a`` for a
    translation), so

        d(w_i x (p - o_i)) = dw_i x (p - o_i) + w_i x (dp_k - do_i).

    Used to propagate the joint noise at the current parameters
    (:mod:`graphcal.estimation.noise`).
    """
    q = _as_poses(model, q)
    names = tuple(model.check_names(names))
    _, p, motions, joint_motions = _walk(model, q, set(names))
    n_poses, n = q.shape[0], model.n_joints
    jp = np.empty((n_poses, 3, len(names)))
    jq = np.empty((n_poses, 3, n))
    for i, (w, o) in enumerate(joint_motions):
        jq[:, :, i] = w if model.prismatic[i] else cross(w, p - o)
    moves = []
    for c, name in enumerate(names):
        kind, axis, origin, before = motions[name]
        jp[:, :, c] = cross(axis, p - origin) if kind == "rot" else axis
        moves.append((kind, axis, origin, before, jp[:, :, c]))
    for i, (w, o) in enumerate(joint_motions):
        moves.append(("trans" if model.prismatic[i] else "rot", w, o, i + 1, jq[:, :, i]))
    second = np.zeros((n_poses, 3, n, len(moves)))
    for m, (kind, axis, origin, before, dp) in enumerate(moves):
        for i, (w, o) in enumerate(joint_motions):
            moved = i >= before
            if model.prismatic[i]:
                if moved and kind == "rot":
                    second[:, :, i, m] = cross(axis, w)
                continue
            shift = dp
            if moved:
                shift = dp - (cross(axis, o - origin) if kind == "rot" else axis)
                if kind == "rot":
                    second[:, :, i, m] = cross(cross(axis, w), p - o)
            second[:, :, i, m] += cross(w, shift)
    first = PoseJacobians(position=p, parameters=jp, joints=jq, names=names)
    return SecondOrderJacobians(first, second[..., : len(names)], second[..., len(names):])


def parameter_jacobian(model: RobotModel, q: np.ndarray, names: Sequence[str] | None = None) -> np.ndarray:
    """dp/dparameter, shape (N, 3, P); default parameters ``model.joint_parameter_names`` (P = 4n for DH)."""
    return jacobians(model, q, names).parameters


def joint_jacobian(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """dp/dq of the tool point, shape (N, 3, n_joints), m/rad (m/m for a prismatic joint)."""
    return jacobians(model, q, ()).joints

