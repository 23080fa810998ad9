"""The kinematics of a batch's poses at its current parameters, shared by its point model and its noise model.

One walk of the chain per (theta, chunk of poses) gives the tool points and
their parameter Jacobian (the point model of :class:`factors.batch.PoseBatch`)
and, for the noise at the current parameters (:mod:`graphcal.estimation.noise`),
the joint Jacobian and its derivatives.
"""

from __future__ import annotations

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.estimation.noise import socket_whitening, sphere_whitening
from graphcal.robot.kinematics import jacobians, second_order_jacobians
from graphcal.robot.model import RobotModel


class Chain:
    """The kinematics of the poses ``index`` at the batch's theta, shared by its point model and its noise
    model: one walk of the chain per (theta, chunk of poses), the last one kept.

    theta is the free parameters (``free``), then the estimated spring
    constants (``springs``, 0-based joints): the joints are then eq. 5.1's
    ``q_measured - tau / G k`` with the current k.
    """

    def __init__(self, model: RobotModel, dataset: Dataset, free: tuple[str, ...], springs: list[int],
                 index: np.ndarray, second_order: bool) -> None:
        self.model, self.free, self.springs, self.second_order = model, free, springs, second_order
        self.q = np.asarray(dataset.q)[index]
        if springs:
            dyn = dataset.dynamics
            self.k0 = np.asarray(dyn.spring_constant, dtype=float)
            self.tau_over_g = np.asarray(dataset.load_torques)[index] / np.asarray(dyn.gear_ratio)  # friction filtered
            self.q_meas = np.asarray(dataset.q_measured)[index]
        self._last: tuple | None = None

    def at(self, theta: np.ndarray, part: slice) -> tuple:
        """(points (n, 3), dp/dtheta (n, 3, P), J_q (n, 3, J) or None, dJ_q/dtheta (n, 3, J, P) or None)."""
        key = (theta.tobytes(), part.start, part.stop)
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        self._last = None
        nf = len(self.free)
        m = (self.model.with_parameters(dict(zip(self.free, theta[:nf].tolist(), strict=True))) if self.free
             else self.model)
        if self.springs:
            k = self.k0.copy()
            k[self.springs] = theta[nf:]
            t = self.tau_over_g[part]
            q = self.q_meas[part] - t * k
        else:
            q = self.q[part]
        if self.second_order:
            so = second_order_jacobians(m, q, self.free)
            jac, d_jq = so.first, so.joints_by_parameter
        else:
            jac, d_jq = jacobians(m, q, self.free, joints=bool(self.springs)), None
        dp = jac.parameters
        if self.springs:  # dq/dk_j = -tau_j / G_j
            dp = np.concatenate([dp, jac.joints[:, :, self.springs] * -t[:, None, self.springs]], axis=2)
            if d_jq is not None:
                d_jq = np.concatenate([d_jq, so.joints_by_joint[..., self.springs] * -t[:, None, None, self.springs]],
                                      axis=3)
        out = (jac.position, dp, jac.joints, d_jq)
        self._last = (key, out)
        return out

    def point_model(self, theta: np.ndarray, part: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """The batch's point model: (points, dpoints/dtheta) of the poses ``part``."""
        points, dp, _, _ = self.at(theta, part)
        return points, dp

    def sphere_noise(self, var_q: np.ndarray):
        """The sphere batch's noise model (:func:`graphcal.estimation.noise.sphere_whitening`) with the joint
        variances ``var_q`` (n_index, J) rad^2."""
        def noise_model(theta: np.ndarray, part: slice, points: np.ndarray, centres: np.ndarray):
            _, dp, jq, d_jq = self.at(theta, part)
            return sphere_whitening(points, dp, jq, d_jq, centres, var_q[part])

        return noise_model

    def socket_noise(self, var_q: np.ndarray, seat_var: float):
        """The socket batch's noise model (:func:`graphcal.estimation.noise.socket_whitening`)."""
        def noise_model(theta: np.ndarray, part: slice, points: np.ndarray, centres: np.ndarray):
            _, _, jq, d_jq = self.at(theta, part)
            w, dw = socket_whitening(jq, d_jq, var_q[part], seat_var)
            return w, dw, None

        return noise_model
