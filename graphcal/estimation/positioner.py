"""The positioner in the factor graph: fixture centres that move with the positioner's joints.

A fixture the positioner carries (``[positioner] fixtures``) has its centre
columns ``fixture<id>_x/_y/_z`` in the positioner's last frame; each pose's
centre in the robot's base frame is the positioner's fixture point at that
pose's readings ``e`` (:meth:`graphcal.robot.positioner.Positioner.fixture_points`).
The free positioner parameters are the last columns of theta (after the
robot's free parameters and the spring constants); :class:`CarriedFixtures`
is the batch's :data:`factors.batch.FixtureModel`, and :func:`robot_part`
narrows the robot chain's point and noise models to the robot's columns.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from graphcal.estimation.noise import MIN_SIGMA, socket_whitening
from graphcal.robot.positioner import Positioner


class CarriedFixtures:
    """The batch's fixture model: per pose, its centre at the current positioner parameters.

    ``names`` are the free positioner parameters, at theta columns ``offset..offset+len(names)``;
    ``e`` (n, m) and ``carried`` (n,) bool are the batch's poses' readings and whether their
    fixture is on the positioner (the others keep their centre columns as the centre).
    """

    def __init__(self, positioner: Positioner, names: tuple[str, ...], offset: int, n_theta: int,
                 e: np.ndarray, carried: np.ndarray) -> None:
        self.positioner, self.names, self.offset, self.n_theta = positioner, names, offset, n_theta
        self.e, self.carried = np.asarray(e, dtype=float), np.asarray(carried, dtype=bool)
        #: the gimbal points (n, 3) of the last call, per (theta, part): what the noise model reads
        self._local: tuple | None = None

    def at(self, theta: np.ndarray) -> Positioner:
        """The positioner with the free parameters of ``theta``."""
        if not self.names:
            return self.positioner
        values = theta[self.offset : self.offset + len(self.names)]
        return self.positioner.with_parameters(dict(zip(self.names, values.tolist(), strict=True)))

    def __call__(self, theta: np.ndarray, local: np.ndarray, part: slice
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = local.shape[0]
        self._local = ((theta.tobytes(), part.start, part.stop), np.array(local, dtype=float))
        centres = np.array(local, dtype=float)
        dc_theta = np.zeros((n, 3, self.n_theta))
        dc_local = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        sel = self.carried[part]
        if sel.any():
            fp = self.at(theta).fixture_points(self.e[part][sel], local[sel], self.names)
            centres[sel] = fp.centre
            dc_theta[sel, :, self.offset : self.offset + len(self.names)] = fp.d_parameters
            dc_local[sel] = fp.d_local
        return centres, dc_theta, dc_local

    def joint_motion(self, theta: np.ndarray, part: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pose of ``part``, the centre's motion per positioner joint ``D`` (n, 3, m) m/rad at the gimbal
        points of the last call, and its derivatives on theta (n, 3, m, P) and the gimbal point (n, 3, m, 3):
        central differences of the analytic ``D``. Zero for the poses on fixtures it does not carry."""
        key = (theta.tobytes(), part.start, part.stop)
        if self._local is None or self._local[0] != key:
            raise RuntimeError("the positioner's noise term is evaluated after its fixture model, at one state")
        local = self._local[1]
        n, m = local.shape[0], self.positioner.n_joints
        d = np.zeros((n, 3, m))
        d_theta = np.zeros((n, 3, m, self.n_theta))
        d_local = np.zeros((n, 3, m, 3))
        sel = self.carried[part]
        if not sel.any():
            return d, d_theta, d_local
        e, pts = self.e[part][sel], local[sel]
        pos = self.at(theta)
        d[sel] = pos.fixture_points(e, pts).d_joints
        h = FD_STEP
        for c, name in enumerate(self.names):
            v = pos.value(name)
            up = pos.with_parameters({name: v + h}).fixture_points(e, pts).d_joints
            down = pos.with_parameters({name: v - h}).fixture_points(e, pts).d_joints
            d_theta[sel, :, :, self.offset + c] = (up - down) / (2 * h)
        for k in range(3):
            step = np.zeros(3)
            step[k] = h
            up = pos.fixture_points(e, pts + step).d_joints
            down = pos.fixture_points(e, pts - step).d_joints
            d_local[sel, :, :, k] = (up - down) / (2 * h)
        return d, d_theta, d_local


def robot_part(fn: Callable, n_robot: int, n_theta: int, derivative: int) -> Callable:
    """``fn`` (a point or noise model on the robot's theta columns) on the whole theta: it sees
    ``theta[:n_robot]`` and its output ``derivative`` (the one on theta) is padded with zero columns."""
    def wrapped(theta: np.ndarray, *args):
        out = list(fn(theta[:n_robot], *args))
        d = out[derivative]
        if d is not None:
            pad = np.zeros((*d.shape[:-1], n_theta - d.shape[-1]))
            out[derivative] = np.concatenate([d, pad], axis=-1)
        return tuple(out)

    return wrapped


#: the step (m or rad) of the central differences of the positioner's joint Jacobian in its noise term
FD_STEP = 1e-6


def sphere_noise_with_positioner(chain, carried: CarriedFixtures, var_q: np.ndarray, var_e: np.ndarray,
                                 n_robot: int, n_theta: int) -> Callable:
    """The sphere batch's noise model with the positioner's encoder noise: per pose

        sigma^2 = sum_j (u . J_q,j)^2 var_q,j + sum_k (u . D_k)^2 var_e,k

    with ``D_k = dc / de_k`` the carried centre's motion per positioner joint (zero for a fixture the
    positioner does not carry). Returns ``(1 / sigma, d/dtheta, d/dcentre, d/dlocal)``: the centre
    derivative through ``u``, the local one through ``D`` (:data:`factors.batch.NoiseModel`). ``D``'s
    derivatives on the positioner's parameters and the gimbal point are central differences of its
    analytic form (step :data:`FD_STEP`); ``var_q`` (n, J), ``var_e`` (n, m) rad^2 per pose.
    """

    def noise_model(theta: np.ndarray, part: slice, points: np.ndarray, centres: np.ndarray):
        _, dp, jq, d_jq = chain.at(theta[:n_robot], part)
        n = points.shape[0]
        pad = n_theta - dp.shape[-1]
        dp = np.concatenate([dp, np.zeros((n, 3, pad))], axis=2)
        d_jq = (np.zeros((*jq.shape, n_theta)) if d_jq is None
                else np.concatenate([d_jq, np.zeros((*d_jq.shape[:3], pad))], axis=3))
        diff = points - centres
        dist = np.linalg.norm(diff, axis=1)
        u = diff / dist[:, None]
        proj = (np.eye(3) - u[:, :, None] * u[:, None, :]) / dist[:, None, None]
        du = np.einsum("nik,nkp->nip", proj, dp)
        # the robot's joints
        g = np.einsum("ni,nij->nj", u, jq)
        dg = np.einsum("nip,nij->njp", du, jq) + np.einsum("ni,nijp->njp", u, d_jq)
        dg_c = -np.einsum("nik,nij->njk", proj, jq)
        s2 = np.sum(g**2 * var_q[part], axis=1)
        grad_t = np.einsum("nj,njp->np", g * var_q[part], dg)
        grad_c = np.einsum("nj,njk->nk", g * var_q[part], dg_c)
        grad_l = np.zeros((n, 3))
        # the positioner's joints
        d, d_theta, d_local = carried.joint_motion(theta, part)
        ge = np.einsum("ni,nik->nk", u, d)
        dge = np.einsum("nip,nik->nkp", du, d) + np.einsum("ni,nikp->nkp", u, d_theta)
        ve = ge * var_e[part]
        s2 = s2 + np.sum(ge * ve, axis=1)
        grad_t += np.einsum("nk,nkp->np", ve, dge)
        grad_c += np.einsum("nk,nkl->nl", ve, -np.einsum("nil,nik->nkl", proj, d))
        grad_l += np.einsum("nk,nkl->nl", ve, np.einsum("ni,nikl->nkl", u, d_local))
        sigma = np.sqrt(s2)
        held = sigma < MIN_SIGMA
        sigma = np.maximum(sigma, MIN_SIGMA)
        scale = np.where(held, 0.0, -1.0 / sigma**3)[:, None]
        return 1.0 / sigma, grad_t * scale, grad_c * scale, grad_l * scale

    return noise_model


def socket_noise_with_positioner(chain, carried: CarriedFixtures, var_q: np.ndarray, var_e: np.ndarray,
                                 seat_var: float, n_robot: int, n_theta: int) -> Callable:
    """The socket batch's noise model with the positioner's encoder noise: per pose the whitening of

        Sigma = J_q diag(var_q) J_q^T + D diag(var_e) D^T + seat_var I

    (:func:`graphcal.estimation.noise.socket_whitening` with the positioner's joints beside the robot's),
    ``D = dc / de`` the carried centre's motion per positioner joint (zero for a socket it does not carry).
    Returns ``(W, dW/dtheta, None, dW/dlocal)``: the whitening moves with theta and the gimbal point, not
    with the centre columns' own values. ``var_q`` (n, J), ``var_e`` (n, m) rad^2 per pose."""

    def noise_model(theta: np.ndarray, part: slice, points: np.ndarray, centres: np.ndarray):
        _, _, jq, d_jq = chain.at(theta[:n_robot], part)
        n, _, joints = jq.shape
        d_jq = (np.zeros((*jq.shape, n_theta)) if d_jq is None
                else np.concatenate([d_jq, np.zeros((*d_jq.shape[:3], n_theta - d_jq.shape[-1]))], axis=3))
        d, d_theta, d_local = carried.joint_motion(theta, part)
        m = d.shape[2]
        jac = np.concatenate([jq, d], axis=2)
        # derivatives on theta, then on the gimbal point (the robot's joints do not move with it)
        on_theta = np.concatenate([d_jq, d_theta], axis=2)
        on_local = np.concatenate([np.zeros((n, 3, joints, 3)), d_local], axis=2)
        w, dw = socket_whitening(jac, np.concatenate([on_theta, on_local], axis=3),
                                 np.concatenate([var_q[part], var_e[part][:, :m]], axis=1), seat_var)
        return w, dw[..., :n_theta], None, dw[..., n_theta:]

    return noise_model
