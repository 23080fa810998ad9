"""The joint compliance correction of thesis eq. 5.1, with the friction of eq. 3.6 filtered out of the torques.

``[dynamics]`` in experiment.toml gives the spring constants k (rad/(N m),
motor side) and gear ratios G; the readings are corrected
``q = q_measured - tau k / G``. The motor torque ``tau`` the controller
reports also holds the friction of the motor and gearbox, which the joint
spring never feels. With a ``[friction]`` block (eq. 3.6 per joint, motor
side, as ``graphcal friction --toml`` writes it) and the joint velocities
``dq1..dqn`` (rad/s) in poses.csv, the friction torque at the motor
velocity ``G dq`` is subtracted first (thesis 5.3, Tables 5.3 and 5.7:
"joint stiffness and friction filtering"):

    q = q_measured - (tau - tau_f(G dq)) k / G

Eq. 3.6 is zero at rest, but a joint that stops holds stiction: at a fine point (``dq = 0``) the
torque keeps the static friction ``Fc + Fs`` with the sign of the joint's last motion. The optional
columns ``approach1..approachn`` (+1, -1, or 0 when not known) give that sign per pose; without
them it is read from the ``dq`` history (:func:`approach_from_velocities`: the sign of the last
non-zero velocity in the rows before, in their recorded order). With ``[friction]`` the static
friction ``(Fc + Fs) approach`` is subtracted at every pose where ``dq = 0``
(:meth:`Dynamics.load_torque`).

Both blocks and the velocity columns are graphcal extensions of the
dataset contract; a dataset without them reads as the contract says.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from graphcal.errors import DatasetError
from graphcal.robot.gravity import friction_torque, stiffness_deflection

#: keys of the ``[friction]`` block, one value per joint each (thesis eq. 3.6, motor side)
FRICTION_KEYS = ("Fc", "Fs", "vs", "alpha", "Fv")
#: their units
FRICTION_UNITS = {"Fc": "N m", "Fs": "N m", "vs": "rad/s", "alpha": "1", "Fv": "N m s/rad"}


#: how a cell of ``approach1..approachn`` that is not a sign is refused (after the file, row and column)
NOT_A_SIGN = "is not the sign of the joint's last motion (+1, -1, or 0 when not known)"


def checked_signs(values: np.ndarray, columns: Sequence[str], where: Callable[[int, str], str],
                  text: Callable[[int, str], str]) -> np.ndarray:
    """``values``, the ``approach`` columns (N, n) named ``columns``, when every cell is +1, -1 or 0; else a
    DatasetError at the first other cell, placed by ``where(row, column)`` and shown by ``text(row, column)``."""
    bad = np.argwhere(~np.isin(values, (-1.0, 0.0, 1.0)))
    if len(bad):
        k, column = int(bad[0][0]), columns[int(bad[0][1])]
        raise DatasetError(f"{where(k, column)}: {text(k, column)} {NOT_A_SIGN}")
    return values


def approach_from_velocities(velocity: np.ndarray, last: np.ndarray | None = None) -> np.ndarray:
    """The sign of each joint's last motion (N, n) from the velocities (N, n) rad/s in recorded order: at a
    row with ``dq = 0`` the sign of the last non-zero ``dq`` before it, ``last`` (n,) before any (the signs
    the poses before these ended with; None: 0, not known)."""
    v = np.sign(np.asarray(velocity, dtype=float))
    out = np.zeros_like(v)
    last = np.zeros(v.shape[1]) if last is None else last
    for k, row in enumerate(v):
        last = np.where(row != 0, row, last)
        out[k] = last
    return out


@dataclass(frozen=True)
class Friction:
    """Eq. 3.6 per joint, motor side: ``tau_f(v) = (Fc + Fs exp(-|v/vs|^alpha)) sign(v) + Fv v``.

    ``parameters`` (n, 5): per joint ``[Fc (N m), Fs (N m), vs (rad/s), alpha, Fv (N m s/rad)]``.
    """

    parameters: tuple[tuple[float, float, float, float, float], ...]

    def torque(self, motor_velocity: np.ndarray) -> np.ndarray:
        """Friction torques (N, n) N m at motor velocities (N, n) rad/s."""
        v = np.asarray(motor_velocity, dtype=float)
        out = np.empty_like(v)
        for j, x in enumerate(self.parameters):
            out[:, j] = friction_torque(v[:, j], x)
        return out

    @property
    def static(self) -> np.ndarray:
        """The static friction ``Fc + Fs`` per joint (n,) N m: eq. 3.6's limit as the velocity goes to zero."""
        return np.array([x[0] + x[1] for x in self.parameters], dtype=float)

    def stiction(self, motor_velocity: np.ndarray, approach: np.ndarray) -> np.ndarray:
        """Stiction torques (N, n) N m: ``(Fc + Fs) approach`` where the velocity is zero, else zero;
        ``approach`` (N, n) the sign of each joint's last motion (+1, -1, 0)."""
        v = np.asarray(motor_velocity, dtype=float)
        return np.where(v == 0, self.static * np.asarray(approach, dtype=float), 0.0)


@dataclass(frozen=True)
class Dynamics:
    """Joint stiffness correction of thesis eq. 5.1: ``q = q_meas - tau * k / G``.

    ``spring_constant`` k in rad/(N m) (motor side) and ``gear_ratio`` G
    (motor turns per joint turn), per joint. ``spring_constant_sigma``
    (rad/(N m)) and ``torque_sigma`` (N m) are the uncertainties of k and
    of the torque readings, per joint; zero when not given. ``friction``:
    the ``[friction]`` block, filtered out of the torques first.
    """

    spring_constant: tuple[float, ...]
    gear_ratio: tuple[float, ...]
    spring_constant_sigma: tuple[float, ...]
    torque_sigma: tuple[float, ...]
    friction: Friction | None = None

    def load_torque(self, tau: np.ndarray, velocity: np.ndarray | None = None,
                    approach: np.ndarray | None = None) -> np.ndarray:
        """The torque (N, n) N m the joint spring feels: ``tau`` less the friction at the motor velocity
        ``G dq`` (``velocity`` dq (N, n) joint side, rad/s) when there is a ``[friction]`` block, and less
        the stiction ``(Fc + Fs) approach`` at rest (``dq = 0``) when ``approach`` (N, n), the sign of each
        joint's last motion, is given."""
        if self.friction is None:
            return np.asarray(tau, dtype=float)
        if velocity is None:
            raise ValueError("friction filtering needs the joint velocities dq1..dqn")
        motor = np.asarray(velocity) * np.asarray(self.gear_ratio)
        out = np.asarray(tau, dtype=float) - self.friction.torque(motor)
        if approach is not None:
            out = out - self.friction.stiction(motor, approach)
        return out

    def correction(self, tau: np.ndarray, velocity: np.ndarray | None = None,
                   approach: np.ndarray | None = None) -> np.ndarray:
        """Joint deflection ``(tau - tau_f) * k / G`` (rad), shape of ``tau`` (N, n), tau in N m."""
        return stiffness_deflection(self.load_torque(tau, velocity, approach), self.spring_constant,
                                    self.gear_ratio)

    def correction_variance(self, tau: np.ndarray) -> np.ndarray:
        """Variance (rad^2) of the correction per pose and joint, (N, n).

        First-order propagation of the spring-constant and torque
        uncertainties: ``(tau sk / G)^2 + (k st / G)^2``.
        """
        k = np.asarray(self.spring_constant)
        g = np.asarray(self.gear_ratio)
        sk = np.asarray(self.spring_constant_sigma)
        st = np.asarray(self.torque_sigma)
        return (tau * sk / g) ** 2 + (k * st / g) ** 2
