"""Numerical, vectorised inverse kinematics for the tool point.

Two solvers, both over many poses at once:

- :func:`position_ik`: joints that put the tool point on given targets
  (damped least squares, position only).
- :func:`project_to_sphere`: the least joint motion that puts the tool
  point on a sphere, the way a soft-servoed robot is pulled there by the
  ball-bar (minimum-norm Newton steps on the scalar constraint);
- :func:`pose_ik`: joints for full tool poses (position and orientation,
  damped least squares on the 6-D error).
"""

from __future__ import annotations

import numpy as np

from graphcal.lazy import scipy_transform
from graphcal.robot.kinematics import geometric_jacobian, jacobians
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

    Returns
    -------
    q : (N, n) array, rad
    converged : (N,) bool array, ``|r| < tol``
    """
    q = np.array(q0, dtype=float)
    centre = np.broadcast_to(np.asarray(centre, dtype=float), (q.shape[0], 3))
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (q.shape[0],))
    r = np.full(q.shape[0], np.inf)
    for _ in range(max_iter):
        jac = jacobians(model, q, ())
        diff = jac.position - centre
        dist = np.linalg.norm(diff, axis=1)
        r = dist - radius
        if np.all(np.abs(r) < tol):
            break
        u = diff / dist[:, None]
        jr = np.einsum("ni,nij->nj", u, jac.joints)
        q -= jr * (r / np.einsum("nj,nj->n", jr, jr))[:, None]
    return q, np.abs(r) < tol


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
    dw = scipy_transform.Rotation.from_matrix(rotation @ rot.transpose(0, 2, 1)).as_rotvec()
    jac[:, 3:] *= scale
    return np.hstack([position - p, scale * dw]), jac
