"""The shadow robot runs a measurement program (``graphcal simulate --program``).

At each spiral target of the program the shadow robot (nominal plus errors)
makes the least joint motion that puts its own ball on the true sphere,
then the encoders read with noise; the result is a :class:`Simulation`,
written as a dataset with its truth beside it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from graphcal.program.options import ProgramError
from graphcal.program.program import Program, load_program
from graphcal.robot.ik import project_to_sphere
from graphcal.robot.kinematics import tool_positions
from graphcal.simulation.encoders import approach_signs
from graphcal.simulation.shadow import (
    Simulation,
    SimulationSpec,
    check_simulation_values,
    random_errors,
    record,
)

#: A program, or the path of a program CSV.
ProgramLike = Program | str | Path


def _as_programs(programs: ProgramLike | Sequence[ProgramLike]) -> list[Program]:
    items = [programs] if isinstance(programs, (Program, str, Path)) else list(programs)
    if not items:
        raise ProgramError("simulate_program needs at least one program")
    return [p if isinstance(p, Program) else load_program(p) for p in items]


def simulate_program(
    programs: ProgramLike | Sequence[ProgramLike],
    errors: Mapping[str, float] | None = None,
    noise: float | Sequence[float] = 1e-4,
    seed: int = 1,
    *,
    rod_length: float | None = None,
    fixtures: Sequence[Sequence[float]] | None = None,
    rod_length_known: bool = True,
    rod_length_sigma: float | None = None,
    fixture_guess_error: float = 3e-3,
    distance_sigma: float | None = None,
    fixed: Sequence[str] | None = None,
    gravity: bool = False,
    torque_noise: float = 0.0,
    own_tool: bool = False,
    friction: bool = False,
    quantum: float = 0.0,
) -> Simulation:
    """A shadow robot runs one program per fixture; its spiral poses become a dataset.

    At every target the shadow robot (nominal model plus ``errors``) makes
    the least joint motion from the programmed joints that puts its own
    tool ball on the true sphere (:func:`graphcal.robot.ik.project_to_sphere`);
    the readings are its joints plus Gaussian encoder noise (and, with
    ``gravity``, the gravity deflection of :mod:`graphcal.robot.gravity`, as in
    :func:`graphcal.simulation.shadow.simulate`). Only spiral targets are recorded;
    transport and dock targets are not (they are the motion between the
    measurements).

    Parameters
    ----------
    programs : a Program, a program CSV path, or a sequence of them (one per
        fixture, fixture ids 0, 1, ... in this order); all for one robot.
    errors : shadow robot errors {name: value} (m, rad); None draws
        :func:`graphcal.simulation.shadow.random_errors` from ``seed``.
    noise : encoder noise std, rad, one value or one per joint.
    seed : random seed (errors, noise, fixture guesses, distances).
    rod_length : the true rod length, m (default: the programs' rod).
    fixtures : the true fixture centres, m, one per program (default: the
        programs' fixtures); the robot is pulled onto the true sphere.
    rod_length_known, rod_length_sigma, fixture_guess_error, distance_sigma,
    fixed, gravity, torque_noise : as in :class:`graphcal.simulation.shadow.SimulationSpec`.
    friction : with ``gravity``: the torques hold stiction. The robot stops at every target (a fine
        point, ``dq = 0``, where eq. 3.6 is zero); each joint holds its static friction ``Fc + Fs``
        (:data:`graphcal.simulation.dynamics.DEFAULT_FRICTION`) with the sign of its last motion in the
        program's order (transport and dock targets included), written as ``approach1..approachn``
        beside ``dq1..dqn = 0`` and the true ``[friction]`` block, so the loader filters it out.
    quantum : the encoders' resolution, rad (0: exact): readings rounded to multiples of it, written as
        ``[joints] quantum`` (the loader's noise model adds ``quantum**2 / 12``).
    own_tool : simulate programs planned for a tool of their own (:attr:`Program.tool`, the same for all)
        with that tool. The simulation is then for memory only (:meth:`Simulation.dataset`): the dataset
        it would write names the robot file, whose tool is not the program's.

    Returns
    -------
    graphcal.simulation.shadow.Simulation, ``.write(outdir)`` writes the dataset and
    ``truth.json``; ``truth.json`` also records the program (targets,
    recorded poses, largest shadow correction).
    """
    progs = _as_programs(programs)
    robots = {p.robot for p in progs}
    if len(robots) > 1:
        raise ProgramError(f"the programs are for different robots ({', '.join(sorted(robots))}); "
                           "a dataset holds one robot")
    tooled = [k for k, p in enumerate(progs) if p.tool is not None]
    if own_tool and len({p.tool for p in progs}) > 1:
        raise ProgramError("the programs were planned for different tools; a dataset holds one robot and tool")
    if tooled and not own_tool:  # the dataset names the robot file, whose tool is not the program's
        raise ProgramError(f"program {tooled[0]} is planned for tool {list(progs[tooled[0]].tool)} m (its '# tool' "
                           "line); a simulated dataset carries the robot file's tool: give the robot a TOML file with "
                           "that tool instead")
    nominal = progs[0].model()
    rods = {p.rod_length for p in progs}
    if rod_length is None and len(rods) > 1:
        raise ProgramError("the programs were made for different rod lengths; give the true rod length")
    rod = float(progs[0].rod_length if rod_length is None else rod_length)
    if not rod > 0:
        raise ProgramError(f"rod length must be positive, got {rod} m")
    if fixtures is not None and len(fixtures) != len(progs):
        raise ProgramError(f"{len(fixtures)} fixture centre(s) given for {len(progs)} program(s); give one per program")
    centres = [tuple(float(v) for v in (p.fixture if fixtures is None else fixtures[i])) for i, p in enumerate(progs)]
    noise_arr = check_simulation_values(SimulationSpec(robot=progs[0].robot, tip=progs[0].tip, base=progs[0].base,
                                                       noise=noise, seed=seed,
                                                       torque_noise=torque_noise, distance_sigma=distance_sigma,
                                                       rod_length=rod, fixtures=tuple(centres), gravity=gravity,
                                                       friction=friction, quantum=quantum),
                                        nominal.n_joints)
    if gravity and (nominal.mass is None or nominal.spring_constant is None or nominal.gear_ratio is None):
        raise ProgramError(f"robot '{nominal.name}' has no masses, spring constants or gear ratios for gravity")
    rng = np.random.default_rng(seed)
    errs = dict(random_errors(nominal, rng) if errors is None else errors)
    true = nominal.with_errors(errs)

    q_parts, res_parts, ids, motions, approach = [], [], [], [], []
    for fid, (prog, centre) in enumerate(zip(progs, centres, strict=True)):
        q_cmd = prog.joints[prog.recorded]
        if q_cmd.shape[0] == 0:
            raise ProgramError(f"program {fid} has no spiral targets to record")
        q_true, ok = project_to_sphere(true, q_cmd, np.asarray(centre), rod)
        if not ok.all():
            bad = int(np.flatnonzero(~ok)[0])
            raise ProgramError(f"program {fid}: the shadow robot cannot reach the sphere at spiral target "
                               f"{int(prog.target[prog.recorded][bad])}; its errors are too large for the program")
        residual = np.linalg.norm(tool_positions(true, q_true) - np.asarray(centre), axis=1) - rod
        q_parts.append(q_true)
        res_parts.append(residual)
        ids.append(np.full(q_true.shape[0], fid, dtype=int))
        motions.append(float(np.max(np.abs(q_true - q_cmd))))
        path = np.array(prog.joints, dtype=float)  # where the robot stops, target after target
        path[prog.recorded] = q_true
        approach.append(approach_signs(path)[prog.recorded])
    q_true = np.concatenate(q_parts)
    spec = SimulationSpec(
        robot=progs[0].robot, tip=progs[0].tip, base=progs[0].base, n_poses=int(q_true.shape[0]),
        noise=tuple(noise_arr.tolist()), seed=seed,
        errors=errs, fixtures=tuple(centres), rod_length=rod, rod_length_known=rod_length_known,
        rod_length_sigma=rod_length_sigma, fixture_guess_error=fixture_guess_error,
        fixed=tuple(fixed) if fixed is not None else None, distance_sigma=distance_sigma,
        gravity=gravity, torque_noise=torque_noise, friction=friction, quantum=quantum,
    )
    program_truth = {
        "program": [
            {"targets": p.n_targets, "planned": p.n_planned, "recorded": int(p.recorded.sum()),
             "unreachable": len(p.unreachable), "fixture_programmed": list(p.fixture),
             "rod_length_programmed": p.rod_length, "max_shadow_correction_rad": m}
            for p, m in zip(progs, motions, strict=True)
        ],
        "recorded": "spiral targets only; transport and dock targets are not recorded",
    }
    return record(spec, nominal, true, errs, centres, rod, noise_arr, q_true, np.concatenate(ids),
                  np.concatenate(res_parts), rng, extra_truth=program_truth,
                  approach=np.concatenate(approach) if friction else None)
