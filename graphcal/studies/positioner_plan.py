"""Predicting what station programs identify of a robot and its positioner (:func:`graphcal.studies.planning.predict`).

One program per positioner station, each planned about the gimbal's nominal
centre there (``graphcal program --positioner P --station E --gimbal X,Y,Z``):
the shadow robot's exact poses of all of them become one positioner dataset,
each pose tagged with its program's station, with the one fixture at the
gimbal point in the positioner's last frame.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalError, param
from graphcal.robot.positioner import load_positioner
from graphcal.simulation.shadow import Simulation

#: how far (m) a program's fixture may be from the gimbal's nominal centre at its station
CENTRE_TOLERANCE = 1e-6


def positioner_dataset(sim: Simulation, programs: Sequence, positioner: str, stations: Sequence[Sequence[float]],
                       gimbal: Sequence[float], noise: Sequence[float] | float = 0.0) -> Dataset:
    """The exact poses of ``sim`` (one program per station, in order) as a dataset on ``positioner`` (a
    built-in name or a positioner TOML path) with the gimbal at ``gimbal`` (m, its last frame); ``noise`` is
    the positioner's encoder noise (rad) the recording will have."""
    pos = load_positioner(positioner)
    stations = np.asarray(stations, dtype=float)
    if stations.shape != (len(programs), pos.n_joints):
        raise GraphcalError(f"{param('stations')}: give one station ({pos.n_joints} reading(s), rad) per program; "
                            f"got {stations.shape[0] if stations.ndim == 2 else 0} for {len(programs)} program(s)")
    centres = pos.fixture_points(stations, gimbal).centre
    for k, (program, centre) in enumerate(zip(programs, centres, strict=True)):
        off = float(np.linalg.norm(np.asarray(program.fixture, dtype=float) - centre))
        if off > CENTRE_TOLERANCE:
            raise GraphcalError(f"program {k + 1}: its fixture {[round(float(v), 6) for v in program.fixture]} m is "
                                f"{off * 1e3:.3f} mm from the gimbal at station {k + 1} "
                                f"{stations[k].tolist()} rad; plan it for its station ({param('positioner')}, "
                                f"{param('stations')}, {param('gimbal')})")
    experiment = dict(sim.experiment())
    experiment["fixture"] = [{"id": 0, "centre": [float(v) for v in gimbal]}]
    experiment.pop("fixture_distance", None)
    experiment["positioner"] = {"model": positioner, **({"noise_sigma": noise} if np.any(noise) else {})}
    return Dataset.from_arrays(experiment, sim.q_true, None, e=stations[sim.fixture_id], robot=sim.nominal,
                               path="predicted")
