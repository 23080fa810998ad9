"""The socket seating error, estimated from the residuals (reduced chi-square of the inliers = 1).

A socket pose's ball-position covariance is ``J_q Sigma_q J_q^T + s^2 I``:
the joint noise through the joint Jacobian plus the seating error ``s`` (m,
per axis) of a ball pressed into a socket by hand. The joint noise is
declared with the dataset; ``s`` depends on the socket, the ball and the
person, so unless the user gives it (``SolveOptions.socket_sigma``) it is
the value at which the whitened residuals of the inliers have reduced
chi-square 1 (:func:`graphcal.estimation.solve.inlier_reduced_chi2`, the
same statistic the covariance scale uses), with the residuals held at the
current solution. The statistic counts only the rows within the cut, so at
a seating error far too small most rows are beyond it and the few left
read as well explained: the estimate is the largest root (searched down
from :data:`SEATING_MAX`, then bisected), never the spurious one near 0. Its std follows from the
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
#: Decades below :data:`SEATING_MAX` the search for the largest root covers (down to 0.1 nm), 8 steps each.
GRID_DECADES = 8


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
        value = statistic(whitened_socket_rows(residual, joint_cov, seat), n_params)
        # too few rows within the cut to say anything (NaN): the seating is far too small to explain them
        return value if np.isfinite(value) else np.inf

    # The statistic is not monotonic at small seating errors: when most rows lie beyond the cut, the few
    # left are the smallest and their chi-square is small, which reads as "the joint noise alone explains
    # the scatter". The estimate is the largest root, found going down from SEATING_MAX on a log grid,
    # then bisected: the smallest seating error above which the statistic stays below 1.
    if red(SEATING_MAX) > 1.0:
        return SEATING_MAX, float("nan")
    grid = SEATING_MAX * np.logspace(0.0, -GRID_DECADES, GRID_DECADES * 8 + 1)
    lo, hi = 0.0, SEATING_MAX
    for s in grid[1:]:
        if red(float(s)) > 1.0:
            lo = float(s)
            break
        hi = float(s)
    else:
        if not red(0.0) > 1.0:  # the joint noise alone explains the scatter
            return 0.0, float("nan")
    for _ in range(60):  # bisection in s: far below any std
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if red(mid) > 1.0 else (lo, mid)
    seat = 0.5 * (lo + hi)
    h = 0.01 * seat
    slope = (red(seat + h) - red(seat - h)) / (2 * h)
    dof = residual.size - n_params
    ok = np.isfinite(slope) and slope and dof > 0
    return seat, float(np.sqrt(2.0 / dof) / abs(slope)) if ok else float("nan")
