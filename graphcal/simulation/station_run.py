"""The shadow robot runs one program per positioner station (``graphcal simulate --program ... --positioner``).

Each program was planned about the gimbal's nominal centre at its station
(``graphcal program --positioner P --station E --gimbal X,Y,Z``); the true
positioner (nominal plus errors) puts the gimbal elsewhere, and the shadow
robot pulls itself onto that true sphere
(:func:`graphcal.simulation.program_run.simulate_program` with the true
centres). The dataset then has one fixture, the gimbal point in the
positioner's last frame, and every pose the readings ``e`` of its program's
station (plus the positioner's encoder noise).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping, Sequence

import numpy as np

from graphcal.errors import GraphcalError, param
from graphcal.robot.positioner import load_positioner
from graphcal.simulation.positioner import station_plan
from graphcal.simulation.program_run import ProgramLike, _as_programs, simulate_program
from graphcal.simulation.shadow import Simulation


def simulate_station_programs(programs: ProgramLike | Sequence[ProgramLike], positioner: str,
                              stations: Sequence[Sequence[float]], gimbal: Sequence[float], *,
                              errors: Mapping[str, float] | None = None,
                              positioner_errors: Mapping[str, float] | None = None,
                              noise: float | Sequence[float] = 1e-4,
                              positioner_noise: float = 0.0, seed: int = 1, rod_length: float | None = None,
                              fixture_guess_error: float = 3e-3, rod_length_known: bool = True,
                              fixed: Sequence[str] | None = None, quantum: float = 0.0) -> Simulation:
    """The programs (one per station, in order) run by the shadow robot on the true positioner; lengths in m,
    angles in rad; ``errors`` / ``positioner_errors`` None draw random ones from ``seed``; ``rod_length_known``,
    ``fixed`` and ``quantum`` (the robot's encoders) as :func:`~graphcal.simulation.program_run.simulate_program`
    takes them."""
    progs = _as_programs(programs)
    pos = load_positioner(positioner)
    if len(stations) != len(progs):
        raise GraphcalError(f"{param('stations')}: give one station per program; got {len(stations)} for "
                            f"{len(progs)} program(s)")
    rng = np.random.default_rng(seed + 7919)  # the positioner's draws apart from the robot's
    plan = station_plan(pos, stations, gimbal, positioner_errors, len(progs), rng)
    nominal = plan.nominal.fixture_points(plan.stations, plan.gimbal).centre
    for k, (prog, centre) in enumerate(zip(progs, nominal, strict=True)):
        off = float(np.linalg.norm(np.asarray(prog.fixture, dtype=float) - centre))
        if off > 1e-6:
            raise GraphcalError(f"program {k + 1}: its fixture is {off * 1e3:.3f} mm from the gimbal at station "
                                f"{k + 1} {plan.stations[k].tolist()} rad; plan it for its station "
                                f"({param('positioner')}, {param('stations')}, {param('gimbal')})")
    sim = simulate_program(progs, errors=errors, noise=noise, seed=seed, rod_length=rod_length,
                           fixtures=[tuple(c) for c in plan.centres], fixture_guess_error=fixture_guess_error,
                           rod_length_known=rod_length_known, fixed=fixed, quantum=quantum)
    e_true = plan.stations[sim.fixture_id]
    e_measured = e_true + rng.normal(0.0, 1.0, e_true.shape) * positioner_noise
    offset = rng.normal(0.0, fixture_guess_error, 3)
    counts = tuple(int(np.sum(sim.fixture_id == k)) for k in range(len(progs)))
    spec = replace(sim.spec, positioner=positioner, stations=tuple(map(tuple, plan.stations.tolist())),
                   gimbal=tuple(float(v) for v in plan.gimbal), positioner_errors=plan.errors,
                   positioner_noise=positioner_noise, fixtures=None)
    return replace(sim, spec=spec, stations=replace(plan, counts=counts),
                   fixture_id=np.zeros_like(sim.fixture_id), fixtures={0: tuple(float(v) for v in plan.gimbal)},
                   fixture_guess={0: tuple(float(v) for v in plan.gimbal - offset)}, e_true=e_true,
                   e_measured=e_measured)
