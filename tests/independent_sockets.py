"""An independent socket calibration, to compare graphcal's estimator against.

Plain (unweighted, non-robust) least squares of Craig-modified-DH parameters,
the tool point and the socket centres, with scipy's ``least_squares`` and its
finite-difference Jacobian, on a forward kinematics written out here
(``A_i = Rot_x(alpha_i) Trans_x(a_i) Rot_z(q_i + theta_i) Trans_z(d_i)``):
the "independent least-squares fit of the modified-DH parameters" the issue
compares graphcal with. It shares with graphcal only the nominal values and
the list of parameters to estimate.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

# weight of a socket-distance residual relative to a 1 m point residual: 1 um
# of distance error costs as much as 1 mm of point error
DISTANCE_WEIGHT = 1e3


def mdh_points(a, alpha, d, theta, tool, q):
    """Tool points (N, 3), m, of an all-MDH arm; ``a, alpha, d, theta`` (n,), ``q`` (N, n)."""
    n = len(q)
    t = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for i in range(q.shape[1]):
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        ct, st = np.cos(q[:, i] + theta[i]), np.sin(q[:, i] + theta[i])
        link = np.zeros((n, 4, 4))
        # Rot_x(alpha) Trans_x(a) Rot_z(qt) Trans_z(d), multiplied out
        link[:, 0, 0], link[:, 0, 1], link[:, 0, 3] = ct, -st, a[i]
        link[:, 1, 0], link[:, 1, 1], link[:, 1, 2], link[:, 1, 3] = ca * st, ca * ct, -sa, -sa * d[i]
        link[:, 2, 0], link[:, 2, 1], link[:, 2, 2], link[:, 2, 3] = sa * st, sa * ct, ca, ca * d[i]
        link[:, 3, 3] = 1.0
        t = t @ link
    return t[:, :3, :3] @ np.asarray(tool) + t[:, :3, 3]


def named_points(values: dict[str, float], n_joints: int, q: np.ndarray) -> np.ndarray:
    """Tool points (N, 3), m, of the parameters ``values`` named as graphcal names them (``a1``, ``tool_x``)."""
    a, alpha, d, theta = (np.array([values[f"{k}{i + 1}"] for i in range(n_joints)]) for k in ("a", "alpha", "d",
                                                                                               "theta"))
    return mdh_points(a, alpha, d, theta, [values["tool_x"], values["tool_y"], values["tool_z"]], q)


def fit_sockets(nominal: dict[str, float], free: list[str], n_joints: int, q: np.ndarray,
                socket: np.ndarray, pairs: list[tuple[int, int, float]]) -> dict[str, float]:
    """Least-squares parameters (name -> value, m/rad) from socket poses.

    ``socket`` (N,) numbers the sockets 0..S-1; ``pairs`` are (socket, socket,
    distance m). Residuals: ``p(q) - c_socket`` (m) and the weighted distance
    errors. Starts at ``nominal`` with the centres at the nominal means.
    """
    def unpack(x):
        values = dict(nominal)
        values.update(zip(free, x[: len(free)], strict=True))
        return values, x[len(free):].reshape(-1, 3)

    def residual(x):
        values, c = unpack(x)
        dist = [(np.linalg.norm(c[i] - c[j]) - dd) * DISTANCE_WEIGHT for i, j, dd in pairs]
        return np.concatenate([(named_points(values, n_joints, q) - c[socket]).ravel(), dist])

    p0 = named_points(nominal, n_joints, q)
    c0 = np.array([p0[socket == s].mean(axis=0) for s in range(socket.max() + 1)])
    x0 = np.concatenate([[nominal[n] for n in free], c0.ravel()])
    fit = least_squares(residual, x0, method="lm", x_scale="jac")
    return unpack(fit.x)[0]


def consistency(values: dict[str, float], n_joints: int, q: np.ndarray, socket: np.ndarray) -> float:
    """Rms distance (m) of the predicted ball centres from their socket's mean."""
    p = named_points(values, n_joints, q)
    sq = [np.sum((p[socket == s] - p[socket == s].mean(axis=0)) ** 2, axis=1) for s in np.unique(socket)]
    return float(np.sqrt(np.mean(np.concatenate(sq))))
