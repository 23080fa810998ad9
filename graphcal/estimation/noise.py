"""Noise models of the poses: joint noise (with the eq. 5.1 correction's uncertainty) propagated to the residuals.

A sphere pose's residual std is ``|u^T J_q| sigma_q`` (``u`` the unit rod
direction, ``J_q`` the joint Jacobian of the tool point); a socket pose has
the 3x3 covariance ``J_q Sigma_q J_q^T + socket_sigma^2 I``. Each is wrapped
in GTSAM's Huber or Cauchy M-estimator when the solve is robust.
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

