"""The socket seating error, estimated from the residuals (reduced chi-square of the inliers = 1).

A socket pose's ball-position covariance is ``J_q Sigma_q J_q^T + s^2 I``:
the joint noise through the joint Jacobian plus the seating error ``s`` (m,
per axis) of a ball pressed into a socket by hand. The joint noise is
declared with the dataset; ``s`` depends on the socket, the ball and the
person, so unless the user gives it (``SolveOptions.socket_sigma``) it is
the value at which the whitened residuals of the inliers have reduced
chi-square 1 (:func:`graphcal.estimation.solve.inlier_reduced_chi2`, the
same statistic the covariance scale uses), found by bisection with the
residuals held at the current solution. Its std follows from the
statistic's own: a reduced chi-square of ``dof`` degrees of freedom has std
``sqrt(2 / dof)``, carried to ``s`` through the statistic's slope there.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

#: The seating error (m, per axis) a solve starts from when it is to be estimated: the level of the
#: MUKCa Panda data.
SEATING_START = 1.5e-4
#: The largest seating error (m) the bisection considers.
SEATING_MAX = 0.01


def whitened_socket_rows(residual: np.ndarray, joint_cov: np.ndarray, seat: float) -> np.ndarray:
    """Whitened socket rows (N * 3,) of residuals (N, 3) m under covariances ``joint_cov + seat^2 I`` (N, 3, 3)."""
    chol = np.linalg.cholesky(joint_cov + np.eye(3) * seat**2)
    return np.linalg.solve(chol, residual[:, :, None])[:, :, 0].reshape(-1)


def estimate_seating(residual: np.ndarray, joint_cov: np.ndarray, n_params: int,
                     statistic: Callable[[np.ndarray, int], float]) -> tuple[float, float]:
    """(seating error, its std), m: where ``statistic`` (an inlier reduced chi-square) of the whitened rows is 1.

    Parameters
    ----------
    residual : (N, 3) socket residuals, m
    joint_cov : (N, 3, 3) their covariance without the seating term, m^2
    n_params : estimated quantities (the statistic's degrees of freedom are rows minus these)
    statistic : ``statistic(rows, n_params)``, decreasing in the seating error
    """
    def red(seat: float) -> float:
        return statistic(whitened_socket_rows(residual, joint_cov, seat), n_params)

    if not red(0.0) > 1.0:  # the joint noise alone explains the scatter
        return 0.0, float("nan")
    lo, hi = 0.0, SEATING_MAX
    if red(hi) > 1.0:
        return hi, float("nan")
    for _ in range(60):  # bisection in s: 0.01 m / 2^60, far below any std
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if red(mid) > 1.0 else (lo, mid)
    seat = 0.5 * (lo + hi)
    h = 0.01 * seat
    slope = (red(seat + h) - red(seat - h)) / (2 * h)
    dof = residual.size - n_params
    return seat, float(np.sqrt(2.0 / dof) / abs(slope)) if slope and dof > 0 else float("nan")
