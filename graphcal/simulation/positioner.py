"""The shadow robot on a gimbal that an external positioner carries (:mod:`graphcal.robot.positioner`).

The positioner moves to a few stations (readings ``e``); at each the
gimbal centre is the true positioner's fixture point, and the shadow robot
records its share of the poses on that sphere as :func:`graphcal.simulation.reach.reach_sphere`
does. The dataset gets ``e1..em`` (the stations' readings plus the
positioner's own encoder noise, ``SimulationSpec.positioner_noise``) and a
``[positioner]`` table; the one fixture's centre is the gimbal point in the
positioner's last frame (``SimulationSpec.gimbal``), its guess off by the
usual guess error.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from graphcal.errors import GraphcalError, param
from graphcal.robot.positioner import Positioner, load_positioner, positioner_is_angle

#: the stations of a two-axis positioner when none are given: tilt x turn, rad
DEFAULT_TILTS = (-0.5, 0.0, 0.5)
DEFAULT_TURNS = (-2.0, -0.7, 0.7, 2.0)


def default_stations(positioner: Positioner) -> tuple[tuple[float, ...], ...]:
    """Stations inside the limits: a 3 x 4 grid of tilt and turn (two axes), six turns (one axis)."""
    if positioner.n_joints == 1:
        values = [(v,) for v in np.linspace(-2.5, 2.5, 6)]
    else:
        values = list(itertools.product(DEFAULT_TILTS, DEFAULT_TURNS))
    lo, hi = np.asarray(positioner.lower), np.asarray(positioner.upper)
    return tuple(tuple(float(x) for x in np.clip(v, lo, hi)) for v in values)


def random_positioner_errors(positioner: Positioner, rng: np.random.Generator, length_sigma: float = 1e-3,
                             angle_sigma: float = 2e-3) -> dict[str, float]:
    """Gaussian errors (m, rad) on every parameter the default fixed set leaves free."""
    held = positioner.default_fixed()
    return {n: float(rng.normal(0.0, angle_sigma if positioner_is_angle(n) else length_sigma))
            for n in positioner.parameter_names if n not in held}


@dataclass(frozen=True)
class StationPlan:
    """Where the gimbal is at each station: the nominal and true positioner, their parameter errors, the
    stations' readings (m, joints) rad, the true gimbal centres (m, 3) m in the robot's base frame and the
    poses recorded at each."""

    nominal: Positioner
    true: Positioner
    errors: dict
    stations: np.ndarray
    centres: np.ndarray
    counts: tuple[int, ...]
    gimbal: np.ndarray

    def readings(self, rng: np.random.Generator, noise: float) -> tuple[np.ndarray, np.ndarray]:
        """Every pose's true readings (N, joints) rad, station by station, and the recorded ones (plus
        Gaussian encoder noise of std ``noise`` rad)."""
        e_true = np.repeat(self.stations, self.counts, axis=0)
        return e_true, e_true + rng.normal(0.0, 1.0, e_true.shape) * noise

    def truth(self, noise: float) -> dict:
        """truth.json's ``positioner`` block."""
        return {"name": self.nominal.name, "errors": dict(self.errors), "parameters": self.true.parameters,
                "stations": self.stations.tolist(), "gimbal_local": self.gimbal.tolist(), "noise_sigma": noise}


def plan_stations(spec, n_poses: int, rng: np.random.Generator) -> StationPlan:
    """The stations of ``spec`` (``spec.positioner``, ``stations``, ``gimbal``, ``positioner_errors``; None
    errors are drawn from ``rng``) and ``n_poses`` shared among them."""
    if spec.fixture_kind != "sphere" or spec.fixtures is not None:
        raise GraphcalError(f"{param('positioner')}: the positioner carries one ball-bar gimbal at "
                            f"{param('gimbal')}; give no fixtures and no sockets with it")
    pos = load_positioner(spec.positioner)
    return station_plan(pos, spec.stations if spec.stations is not None else default_stations(pos), spec.gimbal,
                        spec.positioner_errors, n_poses, rng)


def station_plan(pos: Positioner, stations, gimbal, errors, n_poses: int, rng: np.random.Generator) -> StationPlan:
    """The stations (m, joints) rad of ``pos`` with the gimbal at ``gimbal`` (m, its last frame), the true
    positioner off by ``errors`` (None: random, from ``rng``) and ``n_poses`` shared among the stations."""
    stations = np.asarray(stations, dtype=float)
    if stations.ndim != 2 or stations.shape[1] != pos.n_joints or stations.shape[0] < 1:
        raise GraphcalError(f"{param('stations')}: each station gives the {pos.n_joints} reading(s) of positioner "
                            f"'{pos.name}' in rad")
    inside = pos.in_limits(stations)
    if not inside.all():
        k = int(np.argmin(inside))
        raise GraphcalError(f"{param('stations')}: station {k + 1} {stations[k].tolist()} rad is outside the "
                            f"limits of positioner '{pos.name}'")
    errors = dict(random_positioner_errors(pos, rng) if errors is None else errors)
    pos.check_names(errors)
    true = pos.with_parameters({n: pos.value(n) + v for n, v in errors.items()})
    gimbal = np.asarray(gimbal, dtype=float)
    m = stations.shape[0]
    counts = tuple(n_poses // m + (1 if k < n_poses % m else 0) for k in range(m))
    return StationPlan(nominal=pos, true=true, errors=errors, stations=stations,
                       centres=true.fixture_points(stations, gimbal).centre, counts=counts, gimbal=gimbal)
