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

    def at(self, theta: np.ndarray) -> Positioner:
        """The positioner with the free parameters of ``theta``."""
        if not self.names:
            return self.positioner
        values = theta[self.offset : self.offset + len(self.names)]
        return self.positioner.with_parameters(dict(zip(self.names, values.tolist())))

    def __call__(self, theta: np.ndarray, local: np.ndarray, part: slice
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = local.shape[0]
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
