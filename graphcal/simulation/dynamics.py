"""Simulated clamping and friction experiments (thesis 3.6, eq. 3.6): files the dynamics fits read.

:func:`simulate_clamping` and :func:`simulate_friction` write the files of
:mod:`graphcal.dynamics.data`; :data:`DEFAULT_FRICTION`, :data:`SIM_DEFLECTION`
and :data:`SIM_SPEEDS` are illustrative values, not measured data.
Everything is on the motor side.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from graphcal.data.tables import readonly
from graphcal.dynamics.data import ClampingData, FrictionData
from graphcal.dynamics.friction import FrictionParameters
from graphcal.errors import GraphcalError
from graphcal.simulation.defaults import FRICTION_VALUES

#: Default largest motor deflection of a simulated clamping sweep, rad (motor side).
SIM_DEFLECTION = 0.2


def simulate_clamping(
    spring_constants: Sequence[float],
    backlash: float | Sequence[float],
    rng: np.random.Generator,
    path: Path | str | None = None,
    *,
    max_torque: Sequence[float] | None = None,
    offset: float | Sequence[float] = 0.0,
    cycles: int = 2,
    samples_per_cycle: int = 400,
    dt: float = 0.01,
    band_torque: float = 0.03,
    torque_noise: float = 0.01,
    position_noise: float = 2e-5,
) -> ClampingData:
    """Simulate a clamping experiment of every joint and (optionally) write the file.

    Each joint ``j`` (1-based, in the order of ``spring_constants``) gets a
    triangular motor-position sweep starting at ``phi0``, ``cycles`` times
    up to ``phi0 + A``, down to ``phi0 - A`` and back, with
    ``A = b/2 + k * max_torque`` and ``samples_per_cycle`` samples per cycle
    ``dt`` s apart. The true torque is ``(phi - phi0 - b/2)/k`` above the
    backlash, ``(phi - phi0 + b/2)/k`` below it, and inside it a friction
    torque ``band_torque * max_torque`` in the direction of motion (Fig. 3.11).

    Noise, Gaussian and independent: on the torque ``torque_noise *
    max_torque`` (default 1 % of the joint's largest torque), on the
    position ``position_noise`` rad (default 2e-5 rad, motor side).

    Parameters
    ----------
    spring_constants : (n,) rad/(N m)
        True spring constants k (motor side), e.g. Table 5.1.
    backlash : float or (n,), rad
        True backlash widths b (motor side).
    rng : numpy.random.Generator
    path : path, optional
        Write the samples here as a clamping CSV file (atomically).
    max_torque : (n,) N m, optional
        Largest motor torque of each sweep; default ``SIM_DEFLECTION / k``
        (0.2 rad of motor deflection: illustrative, not measured data).
    offset : float or (n,), rad
        ``phi0``, the middle of the backlash.

    Returns
    -------
    ClampingData
        The samples as written (``path`` set when written).
    """
    k = np.asarray(spring_constants, dtype=float)
    n = k.size
    b = np.broadcast_to(np.asarray(backlash, dtype=float), (n,))
    phi0 = np.broadcast_to(np.asarray(offset, dtype=float), (n,))
    tmax = SIM_DEFLECTION / k if max_torque is None else np.broadcast_to(np.asarray(max_torque, dtype=float), (n,))
    if not (np.all(k > 0) and np.all(b >= 0) and np.all(tmax > 0)):
        raise GraphcalError("simulate_clamping: spring constants and max torques must be positive, backlash >= 0")
    m = cycles * samples_per_cycle
    u = np.arange(m) / samples_per_cycle
    frac = np.mod(u, 1.0)
    tri = 4.0 * np.abs(np.mod(u - 0.25, 1.0) - 0.5) - 1.0
    direction = np.where((frac < 0.25) | (frac >= 0.75), 1.0, -1.0)
    joints, times, positions, torques = [], [], [], []
    for i in range(n):
        amp = b[i] / 2 + k[i] * tmax[i]
        d = amp * tri
        tau = np.where(d > b[i] / 2, (d - b[i] / 2) / k[i],
                       np.where(d < -b[i] / 2, (d + b[i] / 2) / k[i], band_torque * tmax[i] * direction))
        joints.append(np.full(m, i + 1))
        times.append(np.arange(m) * dt)
        positions.append(phi0[i] + d + rng.normal(0.0, position_noise, m))
        torques.append(tau + rng.normal(0.0, torque_noise * tmax[i], m))
    data = ClampingData(
        path=None if path is None else Path(path),
        joint=readonly(np.concatenate(joints)),
        position=readonly(np.concatenate(positions)),
        torque=readonly(np.concatenate(torques)),
        time=readonly(np.concatenate(times)),
        rows=readonly(np.arange(1, n * m + 1)),
    )
    if path is not None:
        data.write(path)
    return data


#: Illustrative motor-side friction of a six-axis arm for simulations (not measured data):
#: Fc, Fs (N m), vs (rad/s), alpha, Fv (N m s/rad) per joint.
DEFAULT_FRICTION: tuple[FrictionParameters, ...] = tuple(FrictionParameters(*row) for row in FRICTION_VALUES)
#: Default constant motor speeds of a simulated friction sweep, rad/s.
SIM_SPEEDS = tuple(np.geomspace(0.5, 300.0, 16).tolist())


def simulate_friction(
    params: Sequence[FrictionParameters] | Mapping[int, FrictionParameters],
    rng: np.random.Generator,
    path: Path | str | None = None,
    *,
    speeds: Sequence[float] = SIM_SPEEDS,
    samples: int = 20,
    torque_noise: float = 0.02,
    velocity_noise: float = 0.005,
) -> FrictionData:
    """Simulate a forward/backward friction sweep of every joint and (optionally) write the file.

    For each joint and each speed in ``speeds`` (ascending), ``samples``
    samples moving forward at ``+v`` then ``samples`` moving backward at
    ``-v``. The torque is eq. 3.6 at the true velocity; noise is Gaussian:
    on the torque ``torque_noise * (Fc + Fs)`` N m (default 2 % of the
    static friction), on the recorded velocity ``velocity_noise * |v|``
    (default 0.5 % of the speed, as from differentiated encoder positions).

    Parameters
    ----------
    params : sequence (joint 1, 2, ...) or {joint: FrictionParameters}
        True friction parameters, motor side.
    rng : numpy.random.Generator
    path : path, optional
        Write the samples here as a friction CSV file (atomically).
    speeds : sequence of float, rad/s
        Positive motor speeds of the constant-speed segments.

    Returns
    -------
    FrictionData
    """
    items = sorted(params.items()) if isinstance(params, Mapping) else list(enumerate(params, start=1))
    sp = np.sort(np.asarray(speeds, dtype=float))
    if sp.size == 0 or not np.all(sp > 0):
        raise GraphcalError("simulate_friction: speeds must be positive (rad/s)")
    v_true = np.concatenate([np.concatenate([np.full(samples, s), np.full(samples, -s)]) for s in sp])
    joints, vel, tq = [], [], []
    for j, p in items:
        m = v_true.size
        joints.append(np.full(m, int(j)))
        tq.append(p.torque(v_true) + rng.normal(0.0, torque_noise * abs(p.fc + p.fs), m))
        vel.append(v_true * (1.0 + rng.normal(0.0, velocity_noise, m)))
    n = sum(a.size for a in joints)
    data = FrictionData(
        path=None if path is None else Path(path),
        joint=readonly(np.concatenate(joints)),
        velocity=readonly(np.concatenate(vel)),
        torque=readonly(np.concatenate(tq)),
        rows=readonly(np.arange(1, n + 1)),
    )
    if path is not None:
        data.write(path)
    return data
