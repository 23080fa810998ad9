"""Vectorised inverse kinematics for the tool point: numerical for any chain, closed form for a spherical wrist.

Solvers over many poses at once:

- :func:`position_ik`: joints that put the tool point on given targets
  (damped least squares, position only).
- :func:`project_to_sphere`: the least joint motion that puts the tool
  point on a sphere, the way a soft-servoed robot is pulled there by the
  ball-bar (minimum-norm Newton steps on the scalar constraint);
- :func:`pose_ik`: joints for full tool poses (position and orientation,
  damped least squares on the 6-D error), any chain (URDF too);
- :func:`spherical_wrist_ik` (and :func:`tool_pose_ik` for the tool point):
  all eight solutions of flange poses in closed form, for the six-axis arms
  whose wrist axes meet (:func:`spherical_wrist` says which), exact to
  rounding (1e-14 against the forward kinematics).
"""

from __future__ import annotations

import math

import numpy as np

from graphcal.robot.kinematics import geometric_jacobian, jacobians, row_norms
from graphcal.robot.model import RobotModel


def position_ik(
    model: RobotModel,
    targets: np.ndarray,
    q0: np.ndarray,
    tol: float = 1e-11,
    max_iter: int = 200,
    max_step: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """Joints that put the tool point of ``model`` on ``targets``.

    Parameters
    ----------
    targets : (M, 3) array, m, base frame
    q0 : (M, n) array, rad, starting joints (one per target)
    tol : m, position tolerance for convergence
    max_step : rad, largest joint step norm per iteration

    Returns
    -------
    q : (M, n) array, rad
    converged : (M,) bool array, position error below ``tol``
    """
    q = np.array(q0, dtype=float)
    targets = np.asarray(targets, dtype=float)
    eye = np.eye(3)
    active = np.arange(q.shape[0])
    for _ in range(max_iter):
        jac = jacobians(model, q[active], ())
        err = targets[active] - jac.position
        norm = np.linalg.norm(err, axis=1)
        keep = norm >= tol
        active, err, norm, jq = active[keep], err[keep], norm[keep], jac.joints[keep]
        if active.size == 0:
            break
        lam2 = (0.05 * np.minimum(norm, 0.2)) ** 2
        jjt = jq @ jq.transpose(0, 2, 1) + lam2[:, None, None] * eye
        dq = (jq.transpose(0, 2, 1) @ np.linalg.solve(jjt, err[:, :, None]))[:, :, 0]
        step = np.linalg.norm(dq, axis=1)
        scale = np.minimum(1.0, max_step / np.maximum(step, 1e-300))
        q[active] += dq * scale[:, None]
    err = np.linalg.norm(targets - jacobians(model, q, ()).position, axis=1)
    return q, err < tol


def project_to_sphere(
    model: RobotModel,
    q0: np.ndarray,
    centre: np.ndarray,
    radius: float | np.ndarray,
    tol: float = 1e-13,
    max_iter: int = 50,
    within: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The least joint motion from ``q0`` that puts the tool point on a sphere.

    Minimum-norm Newton steps on ``r(q) = ||p(q) - c|| - l``:
    ``dq = -J_r^T r / (J_r J_r^T)`` with ``J_r = u^T J_q``.

    Parameters
    ----------
    q0 : (N, n) array, rad
    centre : (3,) or (N, 3) array, m
    radius : m, scalar or (N,)
    tol : m, residual tolerance
    within : joint bounds (lower, upper), (n,) rad each, for a caller that keeps only the rows that end inside
        them: a row outside them by more than :data:`GIVE_UP` times its step (and more than
        :data:`GIVE_UP_MIN` rad) is given up, not converged (the steps shrink as a row converges: it would not
        come back inside)

    Returns
    -------
    q : (N, n) array, rad
    converged : (N,) bool array, ``|r| < tol``
    """
    q = np.array(q0, dtype=float)
    one_centre = np.ndim(centre) == 1  # one sphere for every row (the usual case): no per-row copies of it
    centre = np.asarray(centre, dtype=float) if one_centre else np.broadcast_to(centre, (q.shape[0], 3))
    one_radius = np.ndim(radius) == 0
    radius = float(radius) if one_radius else np.broadcast_to(np.asarray(radius, dtype=float), (q.shape[0],))
    r = np.full(q.shape[0], np.inf)
    active = np.arange(q.shape[0])  # the rows not yet on the sphere: a converged row takes no further step
    for it in range(max_iter):
        jac = jacobians(model, q[active], ())
        diff = jac.position - (centre if one_centre else centre[active])
        dist = row_norms(diff)
        r[active] = ra = dist - (radius if one_radius else radius[active])
        keep = np.abs(ra) >= tol
        if not keep.any():
            break
        # the rows' gradients first, then the rows left of them (the same values as the other way round)
        jr = np.einsum("ni,nij->nj", diff / dist[:, None], jac.joints)[keep]
        active, ra = active[keep], ra[keep]
        step = jr * (ra / np.einsum("nj,nj->n", jr, jr))[:, None]
        if within is not None and it in GIVE_UP_AT:
            here = q[active]
            outside = np.maximum(np.maximum(within[0] - here, here - within[1]), 0.0).max(axis=1)
            going = (outside > GIVE_UP * np.abs(step).max(axis=1)) & (outside > GIVE_UP_MIN)
            if going.any():
                r[active[going]] = np.inf
                active, step = active[~going], step[~going]
        q[active] -= step
    return q, np.abs(r) < tol


#: how many times its step a row of :func:`project_to_sphere` may be outside its ``within`` bounds and go on (a
#: row that ends inside them comes back from a few times its step)
GIVE_UP = 8.0
#: the iterations (from 0) at which :func:`project_to_sphere` looks for the rows to give up (the check costs a
#: good part of a step)
GIVE_UP_AT = frozenset((2, 4))
#: rad: a row closer than this to its ``within`` bounds goes on whatever its step
GIVE_UP_MIN = 1e-3


def pose_ik(
    model: RobotModel,
    position: np.ndarray,
    rotation: np.ndarray,
    q0: np.ndarray,
    length_scale: float = 0.5,
    tol: float = 1e-12,
    max_iter: int = 300,
    max_step: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """Joints that put the tool frame of ``model`` at given poses (damped least squares).

    Parameters
    ----------
    position : (M, 3) array, m, base frame
    rotation : (M, 3, 3) array, tool frame orientations in the base frame
    q0 : (M, n) array, rad, start
    length_scale : m, weight of the orientation error against the position error
    tol : m (and tol / length_scale rad), convergence tolerance
    max_step : rad, largest joint step norm per iteration

    Returns
    -------
    q : (M, n) array, rad
    converged : (M,) bool array
    """
    q = np.array(q0, dtype=float)
    position = np.asarray(position, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    eye = np.eye(6)
    active = np.arange(q.shape[0])
    for _ in range(max_iter):
        err, jac = _pose_error(model, q[active], position[active], rotation[active], length_scale)
        norm = np.linalg.norm(err, axis=1)
        keep = norm >= tol
        active, err, norm, jac = active[keep], err[keep], norm[keep], jac[keep]
        if active.size == 0:
            break
        lam2 = (0.05 * np.minimum(norm, 0.2)) ** 2
        jjt = jac @ jac.transpose(0, 2, 1) + lam2[:, None, None] * eye
        dq = (jac.transpose(0, 2, 1) @ np.linalg.solve(jjt, err[:, :, None]))[:, :, 0]
        step = np.linalg.norm(dq, axis=1)
        q[active] += dq * np.minimum(1.0, max_step / np.maximum(step, 1e-300))[:, None]
    err, _ = _pose_error(model, q, position, rotation, length_scale)
    return q, np.linalg.norm(err, axis=1) < tol


def _pose_error(model: RobotModel, q: np.ndarray, position: np.ndarray, rotation: np.ndarray,
                scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Stacked ``[dp; scale * dw]`` (M, 6) and its joint Jacobian (M, 6, n)."""
    frames, jac = geometric_jacobian(model, q)
    rot, p = frames[:, :3, :3], frames[:, :3, 3]
    dw = rotation_vectors(rotation @ rot.transpose(0, 2, 1))
    jac[:, 3:] *= scale
    return np.hstack([position - p, scale * dw]), jac


def rotation_vectors(rotation: np.ndarray) -> np.ndarray:
    """The rotation vectors (M, 3) (axis times angle in [0, pi], rad) of rotation matrices (M, 3, 3).

    By way of the unit quaternion (Shepperd's choice of its largest component, which keeps every case
    well conditioned), ``2 atan2(|v|, w) v / |v|`` with ``w >= 0``: scipy's ``as_rotvec`` without its import."""
    m = np.asarray(rotation, dtype=float)
    trace = np.einsum("nii->n", m)
    diag = np.einsum("nii->ni", m)
    choice = np.argmax(np.column_stack([diag, trace]), axis=1)
    quat = np.empty((m.shape[0], 4))  # x, y, z, w
    for i in range(3):  # the rows whose largest component is the i-th of the vector part
        rows = choice == i
        if not rows.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        r = m[rows]
        quat[rows, i] = 1.0 - trace[rows] + 2.0 * r[:, i, i]
        quat[rows, j] = r[:, j, i] + r[:, i, j]
        quat[rows, k] = r[:, k, i] + r[:, i, k]
        quat[rows, 3] = r[:, k, j] - r[:, j, k]
    rows = choice == 3
    r = m[rows]
    quat[rows, 0] = r[:, 2, 1] - r[:, 1, 2]
    quat[rows, 1] = r[:, 0, 2] - r[:, 2, 0]
    quat[rows, 2] = r[:, 1, 0] - r[:, 0, 1]
    quat[rows, 3] = 1.0 + trace[rows]
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    quat[quat[:, 3] < 0] *= -1.0
    vec = np.linalg.norm(quat[:, :3], axis=1)
    angle = 2.0 * np.arctan2(vec, quat[:, 3])
    small = angle < 1e-3  # angle / sin(angle / 2) by its series: 2 + angle^2 / 12 + 7 angle^4 / 2880
    scale = np.where(small, 2.0 + angle ** 2 / 12.0 + 7.0 * angle ** 4 / 2880.0,
                     angle / np.where(small, 1.0, np.sin(0.5 * angle)))
    return scale[:, None] * quat[:, :3]


#: Branches of :func:`spherical_wrist_ik`, in its order: (shoulder, elbow, wrist), each 0 or 1.
BRANCHES = tuple((s, e, w) for s in (0, 1) for e in (0, 1) for w in (0, 1))
#: How far (relative) beyond +/-1 the argument of an arc sine or arc cosine may be and still count as reached.
_EDGE = 1e-12


def spherical_wrist(model: RobotModel) -> str:
    """Why :func:`spherical_wrist_ik` cannot solve ``model`` ("" when it can).

    It needs six revolute joints in standard DH without (non-zero) Hayati rotations,
    joint 1 at right angles to joint 2 (``alpha1 = +/-90 deg``), joints 2
    and 3 parallel (``alpha2 = 0``) and a spherical wrist: ``a4 = a5 = d5 = 0``
    with joints 4-5 and 5-6 not parallel, so that joints 4, 5 and 6 meet in
    one point (the IRB 120, 140 and 6640 files; not the UR arms, whose wrist
    axes are offset, nor URDF chains).
    """
    if model.n_joints != 6 or any(c != "dh" for c in model.convention):  # a URDF chain's are all "urdf"
        return f"robot '{model.name}' is not a six-joint standard-DH chain"
    if any(model.beta):  # a declared beta of zero is the DH chain itself
        return f"robot '{model.name}' has Hayati rotations (beta), which the closed-form IK does not take"
    alpha = np.asarray(model.alpha)
    checks = (
        (abs(math.cos(alpha[0])) < 1e-12, "alpha1 is not +/-90 deg"),
        (abs(math.sin(alpha[1])) < 1e-12 and math.cos(alpha[1]) > 0, "alpha2 is not 0 (joints 2 and 3 not parallel)"),
        (model.a[3] == 0.0 and model.a[4] == 0.0 and model.d[4] == 0.0, "a4, a5 or d5 is not 0"),
        (abs(math.sin(alpha[3])) > 1e-6 and abs(math.sin(alpha[4])) > 1e-6, "alpha4 or alpha5 is 0 or 180 deg"),
        (model.a[1] > 0.0 and math.hypot(model.a[2], model.d[3] * math.sin(alpha[2])) > 0.0,
         "the upper arm or the forearm has no length"),
    )
    for ok, why in checks:
        if not ok:
            return f"robot '{model.name}' has no spherical wrist for the closed-form IK: {why}"
    return ""


def _rx(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(angle: np.ndarray) -> np.ndarray:
    """Rotations about z, (..., 3, 3), for angles (...) rad."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def _edge(x: np.ndarray) -> np.ndarray:
    """``x`` clipped to [-1, 1] where it is within :data:`_EDGE` beyond; NaN further out."""
    return np.where(np.abs(x) <= 1.0 + _EDGE, np.clip(x, -1.0, 1.0), np.nan)


def _wrap(q: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (q + math.pi) % (2 * math.pi) - math.pi


def spherical_wrist_ik(model: RobotModel, rotation: np.ndarray, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every joint solution of flange poses, in closed form, for a robot with a spherical wrist.

    The flange is the last link's frame (frame 6, before the tool offset).
    The wrist point (where joints 4-6 meet) follows from the flange pose;
    joint 1 puts it in the arm's plane (two branches: facing it, or
    reaching over the robot's head), joints 2 and 3 reach it as a planar
    two-link arm (elbow up or down), and joints 4-6 turn the flange as an
    Euler-angle decomposition (two branches: ``q5`` and ``-q5`` with ``q4``,
    ``q6`` turned by half a turn). Vectorised over M poses; no iteration.

    Parameters
    ----------
    model : RobotModel with a spherical wrist (:func:`spherical_wrist`)
    rotation : (M, 3, 3) flange orientations, base frame
    position : (M, 3) flange origins, m, base frame

    Returns
    -------
    q : (M, 8, 6) array, rad, each joint in [-pi, pi) (``q + 2 pi k`` is the
        same pose; the joint limits are not applied); branches in the order
        of :data:`BRANCHES`; NaN where a branch does not reach the pose
    reached : (M, 8) bool array
    """
    why = spherical_wrist(model)
    if why:
        raise ValueError(why)
    rotation = np.asarray(rotation, dtype=float).reshape(-1, 3, 3)
    position = np.asarray(position, dtype=float).reshape(-1, 3)
    a, alpha, d, theta = (np.asarray(v, dtype=float) for v in (model.a, model.alpha, model.d, model.theta))
    m = position.shape[0]
    # the wrist point: frame 5's origin, d6 along z5 and a6 along x6 back from the flange
    z5 = rotation @ np.array([0.0, math.sin(alpha[5]), math.cos(alpha[5])])
    wrist = position - d[5] * z5 - a[5] * rotation[:, :, 0]
    # joint 1: the wrist point lies at s along z1 from frame 1's origin (the offsets along the parallel axes 2, 3)
    s = d[1] + d[2] + d[3] * math.cos(alpha[2])
    k = -s / math.sin(alpha[0])
    r = np.hypot(wrist[:, 0], wrist[:, 1])
    psi = np.arctan2(wrist[:, 1], wrist[:, 0])
    lean = np.arcsin(_edge(k / np.where(r > 0, r, np.nan)))
    phi = np.stack([psi - lean, psi - (math.pi - lean)], axis=1)  # (M, 2): q1 + theta1
    # joints 2, 3 in frame 1: a planar arm of the upper arm a2 and the forearm (a3, -d4 sin(alpha3))
    r1 = _rz(phi) @ _rx(alpha[0])  # (M, 2, 3, 3)
    o1 = np.stack([a[0] * np.cos(phi), a[0] * np.sin(phi), np.full(phi.shape, d[0])], axis=-1)
    w1 = np.einsum("mbji,mbj->mbi", r1, wrist[:, None, :] - o1)
    forearm = math.hypot(a[2], d[3] * math.sin(alpha[2]))
    delta = math.atan2(-d[3] * math.sin(alpha[2]), a[2])
    cos_e = _edge((w1[..., 0] ** 2 + w1[..., 1] ** 2 - a[1] ** 2 - forearm**2) / (2 * a[1] * forearm))
    e = np.stack([np.arccos(cos_e), -np.arccos(cos_e)], axis=2)  # (M, 2, 2)
    beta = (np.arctan2(w1[..., 1], w1[..., 0])[..., None]
            - np.arctan2(forearm * np.sin(e), a[1] + forearm * np.cos(e)))
    gamma = e - delta
    # joints 4-6: M = R3^T R6 Rx(-alpha6) = Rz(q4') Rx(alpha4) Rz(q5') Rx(alpha5) Rz(q6')
    r3 = r1[:, :, None] @ _rz(beta + gamma) @ _rx(alpha[2])  # (M, 2, 2, 3, 3)
    wrist_rot = r3.swapaxes(-1, -2) @ (rotation @ _rx(-alpha[5]))[:, None, None]
    mz = wrist_rot[..., :, 2]
    s4, c4, s5, c5 = math.sin(alpha[3]), math.cos(alpha[3]), math.sin(alpha[4]), math.cos(alpha[4])
    cos_b = np.clip((c4 * c5 - mz[..., 2]) / (s4 * s5), -1.0, 1.0)
    # |sin q5'| from the wrist axis's tilt (|m_xy|^2 = (s5 sin q5')^2 + uy^2): exact near the wrist singularity,
    # where the arc cosine of cos_b would lose half the digits
    sin_b = np.sqrt(np.maximum(mz[..., 0] ** 2 + mz[..., 1] ** 2 - (c4 * s5 * cos_b + s4 * c5) ** 2, 0.0)) / abs(s5)
    b = np.stack([np.arctan2(sin_b, cos_b), -np.arctan2(sin_b, cos_b)], axis=-1)  # (M, 2, 2, 2)
    ux, uy = s5 * np.sin(b), -c4 * s5 * np.cos(b) - s4 * c5
    q4 = np.arctan2(mz[..., 1], mz[..., 0])[..., None] - np.arctan2(uy, ux)
    partial = _rz(q4) @ _rx(alpha[3]) @ _rz(b) @ _rx(alpha[4])
    rest = partial.swapaxes(-1, -2) @ wrist_rot[..., None, :, :]
    q6 = np.arctan2(rest[..., 1, 0], rest[..., 0, 0])
    shape = (m, 2, 2, 2)
    q = np.stack([np.broadcast_to(phi[:, :, None, None], shape), np.broadcast_to(beta[..., None], shape),
                  np.broadcast_to(gamma[..., None], shape), q4, b, q6], axis=-1) - theta
    q = _wrap(q).reshape(m, 8, 6)
    reached = np.all(np.isfinite(q), axis=2)
    return np.where(reached[..., None], q, np.nan), reached


def tool_pose_ik(model: RobotModel, tool_point: np.ndarray, rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`spherical_wrist_ik` for the tool point (M, 3) m and the flange orientation (M, 3, 3) (the tool
    offset is fixed in the flange frame, so the flange is ``tool_point - R tool``)."""
    rotation = np.asarray(rotation, dtype=float).reshape(-1, 3, 3)
    flange = np.asarray(tool_point, dtype=float).reshape(-1, 3) - rotation @ np.asarray(model.tool, dtype=float)
    return spherical_wrist_ik(model, rotation, flange)
