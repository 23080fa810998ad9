"""Joint compliance driven by the robot's own weight: the torques from its inertials, when the poses have none.

A dataset without torque columns (``tau1..taun`` with ``[dynamics]``) whose
robot carries link masses and centres of mass (a robot file's ``mass`` and
``com``, a URDF's ``<inertial>``) gets, for a compliance estimate, the gravity
torque of every joint at every recorded pose (:func:`graphcal.robot.gravity.gravity_torques`,
arm side, at the nominal geometry) and a ``[dynamics]`` of gear ratio 1: its
spring constants are then the arm-side compliances ``c`` (rad/(N m)) and the
joints in the graph are ``q_measured - tau c``. The compliance's start and prior
are the robot file's ``compliance`` and ``compliance_sigma`` (0 and no prior when
it gives none). A robot file with motor-side ``spring_constant`` and
``gear_ratio`` instead (and no ``compliance``) keeps them: the load is then the
motor torque ``tau / G`` and the spring constants start at the file's, as a
``[dynamics]`` block would give them. ``options.inertials`` gives a URDF robot without inertials those
of another description, matched by link name.

``compliance = ("all",)`` asks for every joint the data can see: the springs are
admitted in joint order where each raises the rank of the whitened Jacobian of
the geometry, the fixtures and the springs admitted so far (a vertical first
axis feels no gravity torque and is left out), and kept where the data alone
predict a std the result would call seen (:func:`seen_springs`). Only the estimated joints'
compliance priors enter the noise model; the others stay at their start.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from graphcal.data.compliance import Dynamics
from graphcal.data.dataset import Dataset
from graphcal.data.tables import readonly
from graphcal.errors import GraphcalError, SolveError, param
from graphcal.estimation.layout import spring_name
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.rank import analyse_rank
from graphcal.robot.files import load_robot
from graphcal.robot.gravity import gravity_torques
from graphcal.robot.model import RobotModel

#: ``compliance`` naming every joint the data can see
ALL = "all"


def wants_all(options: SolveOptions) -> bool:
    """Whether the options ask for the compliance of every joint the data can see."""
    return tuple(options.compliance) == (ALL,)


def with_gravity_torques(dataset: Dataset, options: SolveOptions) -> Dataset:
    """``dataset`` with its robot's gravity torques as the compliance's load when the options estimate a
    compliance and the poses carry no torques; otherwise ``dataset`` itself."""
    if not options.compliance or dataset.torques is not None:
        return dataset
    robot = dataset.robot if options.inertials is None else with_inertials(dataset.robot, options.inertials)
    if robot.mass is None or robot.com is None:
        raise SolveError(
            f"{dataset.path}: {param('compliance')} needs the torques on the joints: torque columns "
            f"tau1..tau{robot.n_joints} with a [dynamics] block, or the link masses of robot '{robot.name}' "
            f"(mass and com per [[joint]] of its robot file, <inertial> in its URDF, or {param('inertials')})")
    n = robot.n_joints
    estimated = [j for j in range(n) if wants_all(options) or spring_name(j) in options.compliance]
    tau = gravity_torques(robot, dataset.q_measured)
    sigma = np.zeros(n)
    if robot.compliance is None and robot.spring_constant is not None and robot.gear_ratio is not None:
        # the robot file's motor-side spring constants: the load is the motor torque, tau / G
        start, gear = np.asarray(robot.spring_constant, dtype=float), np.asarray(robot.gear_ratio, dtype=float)
        tau = tau / gear
    else:
        start = np.zeros(n) if robot.compliance is None else np.asarray(robot.compliance, dtype=float)
        gear = np.ones(n)
        if robot.compliance_sigma is not None:  # the others' uncertainty is no noise of the readings here
            sigma[estimated] = np.asarray(robot.compliance_sigma, dtype=float)[estimated]
    dynamics = Dynamics(spring_constant=tuple(start.tolist()), gear_ratio=tuple(gear.tolist()),
                        spring_constant_sigma=tuple(sigma.tolist()), torque_sigma=(0.0,) * n)
    return replace(dataset, dynamics=dynamics, torques=readonly(tau),
                   q=readonly(np.asarray(dataset.q_measured) - dynamics.correction(tau)))


def with_inertials(robot: RobotModel, inertials: str) -> RobotModel:
    """``robot`` (a URDF chain) with the link masses of ``inertials`` by link name
    (:func:`graphcal.robot.files.load_robot`)."""
    source = robot.chain.urdf_source
    if source is None:
        raise SolveError(f"robot '{robot.name}': {param('inertials')} by link name are for a URDF robot; "
                         "give a robot file its own mass and com per [[joint]]")
    path, base, tip = source
    try:
        return load_robot(path, tip=tip, base=base or None, inertials=inertials)
    except GraphcalError as exc:
        raise SolveError(f"{param('inertials')}: {exc}") from None


def seen_springs(jacobian: np.ndarray, names: tuple[str, ...], options: SolveOptions,
                 start: dict[str, float], prior: dict[str, float]) -> tuple[str, ...]:
    """The spring constants of ``names`` (the columns of a whitened Jacobian of the data rows, every spring in
    it) that the data see: admitted in joint order where each raises the rank of the columns kept by one, then
    kept where the std predicted with its prior (``prior``, name -> sigma) is below 70 % of the prior's, or,
    without a prior, the data's alone below 20 % of its start (``start``): the test
    :meth:`graphcal.estimation.result.CalibrationResult.spring_constants` applies to the estimate."""
    springs = [n for n in names if n.startswith("spring") and n[6:].isdigit()]

    def columns(keep: list[str]) -> np.ndarray:
        return jacobian[:, [names.index(n) for n in keep]]

    kept = [n for n in names if n not in springs]
    admitted: list[str] = []
    now = analyse_rank(columns(kept), kept, options.rank_tolerance).rank
    for name in springs:
        more = analyse_rank(columns(kept + [name]), kept + [name], options.rank_tolerance).rank
        if more > now:
            kept.append(name)
            admitted.append(name)
            now = more
    if not admitted:
        return ()
    jac = columns(kept)
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    scaled = jac / norms
    cov = np.linalg.pinv(scaled.T @ scaled, hermitian=True) / np.outer(norms, norms)
    var = {n: max(float(cov[i, i]), 1e-300) for i, n in enumerate(kept)}

    def seen(name: str) -> bool:
        sigma = prior.get(name)
        if sigma:  # the std the estimate will have, the prior's rows with the data's
            return (1.0 / var[name] + 1.0 / sigma**2) ** -0.5 < 0.7 * sigma
        return math.sqrt(var[name]) < 0.2 * abs(start.get(name, 0.0))

    return tuple(n for n in admitted if seen(n))


def every_spring(n_joints: int) -> tuple[str, ...]:
    """The spring constants of every joint."""
    return tuple(spring_name(j) for j in range(n_joints))
