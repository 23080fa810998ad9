"""Noise models of the poses: joint noise (with the eq. 5.1 correction's uncertainty) propagated to the residuals.

A sphere pose's residual std is ``|u^T J_q| sigma_q`` (``u`` the unit rod
direction, ``J_q`` the joint Jacobian of the tool point); a socket pose has
the 3x3 covariance ``J_q Sigma_q J_q^T + socket_sigma^2 I``. Each is wrapped
in GTSAM's Huber or Cauchy M-estimator when the solve is robust.

The noise is in the joints, so a pose's residual std depends on the
parameters: every length scales it. The solve therefore whitens at the
current parameters, with the whitening's own derivative in the Jacobian
(:func:`sphere_whitening`, :func:`socket_whitening`): the whitened residual
``r / sigma`` is then the pose's first-order distance from the constraint in
joint space, the errors-in-variables objective. A whitening held at the
start would let the solve lower its chi-square by shrinking every length
together (residuals and nothing else scale), biasing every length low by
about ``N sigma_rod^2 / rod^2`` where a rod prior sets the scale, and
reporting that scale as seen by the data.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping, Sequence

import gtsam
import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.estimation.options import SolveOptions
from graphcal.robot.kinematics import jacobians
from graphcal.robot.model import RobotModel

#: Smallest per-pose residual std (m) a noise model may have.
MIN_SIGMA = 1e-9


def robust_weights(z: np.ndarray, kind: str, k: float) -> np.ndarray:
    """IRLS weights of whitened residuals ``z`` for GTSAM's Huber and Cauchy M-estimators."""
    a = np.abs(z)
    if kind == "huber":
        return np.where(a <= k, 1.0, k / np.maximum(a, 1e-300))
    if kind == "cauchy":
        return 1.0 / (1.0 + (z / k) ** 2)
    return np.ones_like(z)


def robust_loss(z: np.ndarray, kind: str, k: float) -> np.ndarray:
    """GTSAM's error of whitened residual norms ``z`` under its Huber and Cauchy M-estimators (``kind``, threshold
    ``k``), or ``z^2 / 2`` for ``"none"``: what ``NoiseModelFactor.error`` adds per factor."""
    a = np.abs(z)
    if kind == "huber":
        return np.where(a <= k, 0.5 * a**2, k * a - 0.5 * k**2)
    if kind == "cauchy":
        return 0.5 * k**2 * np.log1p((a / k) ** 2)
    return 0.5 * a**2


def unit_noise(dim: int, kind: str, k: float) -> gtsam.noiseModel.Base:
    """The noise model of pre-whitened rows (``dim`` of them), optionally robust (threshold ``k``).

    The per-pose whitening is done by the factor batch
    (:class:`factors.batch.PoseBatch` ``whiten``), so one model serves all
    poses; the M-estimator sees the whitened residual, as it would through a
    per-pose ``Isotropic.Sigma(1, sigma)`` or ``Gaussian.Covariance(S)`` model
    (for a socket: the Mahalanobis norm of its 3-D residual).
    """
    base = gtsam.noiseModel.Unit.Create(dim)
    if kind == "huber":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)
    if kind == "cauchy":
        return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Cauchy.Create(k), base)
    return base


def joint_variances(dataset: Dataset, estimated_springs: Sequence[int] = ()) -> np.ndarray:
    """Per-pose joint variance (N, n) rad^2: encoder noise, plus the stiffness correction's own
    variance when the dataset has ``[dynamics]`` (without the spring-constant part for the
    joints in ``estimated_springs``, whose uncertainty is then a variable's)."""
    var_q = np.broadcast_to(dataset.joint_noise**2, dataset.q.shape)
    if dataset.dynamics is not None and dataset.torques is not None:
        dyn = dataset.dynamics
        if estimated_springs:
            sk = np.array(dyn.spring_constant_sigma)
            sk[list(estimated_springs)] = 0.0
            dyn = replace(dyn, spring_constant_sigma=tuple(sk))
        var_q = var_q + dyn.correction_variance(dataset.load_torques)
    return np.asarray(var_q)


def sphere_sigmas(
    dataset: Dataset,
    model: RobotModel,
    centres: Mapping[int, np.ndarray],
    options: SolveOptions,
    var_q: np.ndarray,
    index: np.ndarray,
) -> np.ndarray:
    """Residual std (m) of the sphere poses ``index``: joint noise through the joint Jacobian.

    ``sigma_k^2 = u_k^T J_q Sigma_q J_q^T u_k`` with ``Sigma_q`` diagonal
    (:func:`joint_variances`), evaluated at the initial model and fixture guess.
    """
    if options.noise == "isotropic":
        return np.full(index.size, float(options.isotropic_sigma) * (options.noise_scale or 1.0))
    jac = jacobians(model, dataset.q[index], ())
    c = np.array([centres[int(f)] for f in dataset.fixture_id[index]])
    diff = jac.position - c
    u = diff / np.linalg.norm(diff, axis=1)[:, None]
    ujq = np.einsum("ni,nij->nj", u, jac.joints)  # (N, n) dr/dq
    return np.maximum(np.sqrt(np.sum(ujq**2 * var_q[index], axis=1)), MIN_SIGMA)


def socket_covariances(
    dataset: Dataset, model: RobotModel, options: SolveOptions, var_q: np.ndarray, index: np.ndarray
) -> np.ndarray:
    """Ball-position covariance (m^2) of the socket poses ``index``, (n, 3, 3).

    ``J_q Sigma_q J_q^T + socket_sigma^2 I`` (``var_q`` and the seating term
    both carry ``options.noise_scale``).
    """
    if options.noise == "isotropic":
        sigma = float(options.isotropic_sigma) * (options.noise_scale or 1.0)
        return np.broadcast_to(np.eye(3) * sigma**2, (index.size, 3, 3)).copy()
    jq = jacobians(model, dataset.q[index], ()).joints
    cov = np.einsum("nij,nj,nkj->nik", jq, var_q[index], jq)
    seat = options.socket_sigma * (options.noise_scale or 1.0)
    return cov + np.eye(3) * (seat**2 + MIN_SIGMA**2)



def sphere_whitening(
    point: np.ndarray, d_point: np.ndarray, jq: np.ndarray, d_jq: np.ndarray, centres: np.ndarray, var_q: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whitening ``1 / sigma`` of n sphere poses at the current parameters, and its derivatives.

    ``sigma^2 = sum_j (u . J_q,j)^2 var_j`` with ``u = (p - c) / |p - c|``.

    Parameters
    ----------
    point : (n, 3) m, the tool points; d_point : (n, 3, P), dp/dtheta
    jq : (n, 3, J) m/rad, the joint Jacobian; d_jq : (n, 3, J, P), dJ_q/dtheta
    centres : (n, 3) m, each pose's sphere centre
    var_q : (n, J) rad^2, the joint variances

    Returns
    -------
    w (n,) 1/m; dw/dtheta (n, P); dw/dcentre (n, 3). A std below
    :data:`MIN_SIGMA` is held there, with zero derivative.
    """
    diff = point - centres
    dist = np.linalg.norm(diff, axis=1)
    u = diff / dist[:, None]
    g = np.einsum("ni,nij->nj", u, jq)  # dr/dq, (n, J)
    sigma = np.sqrt(np.sum(g**2 * var_q, axis=1))
    proj = (np.eye(3) - u[:, :, None] * u[:, None, :]) / dist[:, None, None]  # du/dp, (n, 3, 3)
    du = np.einsum("nik,nkp->nip", proj, d_point)
    dg = np.einsum("nip,nij->njp", du, jq) + np.einsum("ni,nijp->njp", u, d_jq)
    dg_c = -np.einsum("nik,nij->njk", proj, jq)
    gv = g * var_q
    held = sigma < MIN_SIGMA
    sigma = np.maximum(sigma, MIN_SIGMA)
    scale = np.where(held, 0.0, -1.0 / sigma**3)[:, None]  # d(1/sigma) = -d(sigma^2) / (2 sigma^3)
    return 1.0 / sigma, np.einsum("nj,njp->np", gv, dg) * scale, np.einsum("nj,njk->nk", gv, dg_c) * scale


def socket_whitening(jq: np.ndarray, d_jq: np.ndarray, var_q: np.ndarray, seat_var: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Whitening ``W`` (``W^T W = Sigma^-1``, ``W = L^-1`` of the Cholesky factor) of n socket poses at the
    current parameters, and ``dW/dtheta``.

    ``Sigma = J_q diag(var_q) J_q^T + seat_var I``; with ``L L^T = Sigma``,
    ``dW = -Phi(W dSigma W^T) W`` (``Phi`` the lower triangle, diagonal halved).

    Parameters
    ----------
    jq : (n, 3, J) m/rad; d_jq : (n, 3, J, P); var_q : (n, J) rad^2; seat_var : m^2

    Returns
    -------
    W (n, 3, 3) 1/m and dW/dtheta (n, 3, 3, P).
    """
    cov = np.einsum("nij,nj,nkj->nik", jq, var_q, jq) + np.eye(3) * (seat_var + MIN_SIGMA**2)
    w = np.linalg.inv(np.linalg.cholesky(cov))
    half = np.einsum("nijp,nj,nkj->nikp", d_jq, var_q, jq)
    d_cov = half + half.transpose(0, 2, 1, 3)
    inner = np.einsum("nij,njkp,nlk->nilp", w, d_cov, w)
    lower = np.tril(np.ones((3, 3))) - 0.5 * np.eye(3)
    return w, -np.einsum("nijp,njk->nikp", inner * lower[None, :, :, None], w)
