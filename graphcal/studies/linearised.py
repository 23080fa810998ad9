"""Identifiability of a dataset linearised at a given model: the part of
:func:`graphcal.studies.identifiability.dataset_identifiability` that needs no solve.

``graphcal report RESULT.json`` analyses the result it read at its solution with
:func:`linearised_identifiability`, so the report of a result file never loads the solver.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Mapping, Sequence

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalError, SolveError, param
from graphcal.estimation.consistent import exact_dataset
from graphcal.estimation.graph import build_problem
from graphcal.estimation.identifiability import (
    DEFAULT_THRESHOLD_ANGLE,
    DEFAULT_THRESHOLD_LENGTH,
    Identifiability,
    analyse,
)
from graphcal.estimation.options import SolveOptions
from graphcal.robot.model import TOOL_NAMES, RobotModel, default_fixed, origin_prefix
from graphcal.robot.positioner import Positioner, is_positioner_name


def _preferred_fixed(model: RobotModel) -> tuple[str, ...]:
    try:
        return default_fixed(model)
    except Exception:  # noqa: BLE001 - robots without a default fixed set
        return ()


def check_parameters(dataset: Dataset, parameters: Sequence[str]) -> None:
    """Refuse a name in ``parameters`` that is no robot parameter, fixture coordinate of ``dataset`` or
    ``rod_length``, naming it (and the fixture coordinates there are)."""
    try:
        dataset.robot.check_names([p for p in parameters if p != "rod_length" and not p.startswith("fixture")
                                   and not is_positioner_name(p)])
        if dataset.positioner is not None:
            dataset.positioner.check_names([p for p in parameters if is_positioner_name(p)])
    except GraphcalError as exc:
        raise SolveError(f"{param('parameters')}: {exc}") from None
    fixture_names = {f"fixture{f.id}_{axis}" for f in dataset.fixtures for axis in "xyz"}
    unknown = [p for p in parameters if p.startswith("fixture") and p not in fixture_names]
    if unknown:
        raise SolveError(f"{param('parameters')}: {', '.join(unknown)}: no such fixture coordinate (this dataset has "
                         f"{', '.join(sorted(fixture_names))})")


def linearised_identifiability(
    dataset: Dataset,
    parameters: Sequence[str] | None = None,
    at: str = "nominal",
    model: RobotModel | None = None,
    centres: Mapping[int, np.ndarray] | None = None,
    rod_length: float | None = None,
    tolerance: float = 1e-8,
    threshold_length: float = DEFAULT_THRESHOLD_LENGTH,
    threshold_angle: float = DEFAULT_THRESHOLD_ANGLE,
    options: SolveOptions = SolveOptions(),
    positioner: Positioner | None = None,
) -> Identifiability:
    """Identifiability of ``parameters`` (default: every robot parameter, all fixture coordinates and the rod
    length) with the dataset's poses and noise, linearised at ``model`` (default the nominal), fixture
    ``centres`` (default the guesses) and ``rod_length`` (default the measured one); ``at`` names the point in
    the analysis ("nominal" or "solution"). A dataset's positioner is linearised at ``positioner`` (default
    its nominal); its parameters are analysed as the robot's are (every one by default)."""
    if positioner is not None:
        dataset = replace(dataset, positioner=positioner)
    pos_names = dataset.positioner.parameter_names if dataset.positioner is not None else ()
    nominal = dataset.robot
    if parameters is None:
        robot_params = tuple(n for n in nominal.parameter_names if n not in TOOL_NAMES)
        if any(nominal.tool):
            robot_params = nominal.parameter_names
        rod = True
    else:
        check_parameters(dataset, parameters)
        robot_params = tuple(n for n in nominal.parameter_names if n in parameters)
        rod = "rod_length" in parameters
    model = nominal if model is None else model
    fixed = tuple(n for n in model.parameter_names if n not in robot_params)
    # the data alone, geometry only: the consistent poses below carry no torques to estimate spring constants from
    pos_fixed = () if parameters is None else tuple(n for n in pos_names if n not in parameters)
    opts = replace(options, fixed=fixed, fix=(), free=(), rod="free" if rod else "fixed", weak_priors=False,
                   compliance=(), positioner_fixed=pos_fixed if pos_names else None)
    # Structural identifiability: linearise where the poses are consistent with the
    # point (readings moved onto its sphere by the least joint motion), so that exact
    # symmetries such as the global scale show as exact null directions, not as
    # directions the residuals' noise happens to make weakly observable.
    point_centres = centres or {f.id: np.asarray(f.centre, dtype=float) for f in dataset.fixtures}
    point_rod = dataset.rod_length if rod_length is None else rod_length
    consistent = exact_dataset(dataset, model, point_centres, point_rod)
    # The moved poses differ from the readings by about the joint noise, so their
    # propagated noise model (sphere sigmas and socket covariances alike) is the dataset's.
    problem = build_problem(consistent, opts, model=model, centres=centres, rod_length=rod_length, check_scale=False)
    jac, _ = problem.whitened_jacobian(problem.initial)
    names = problem.layout.estimated_names
    if parameters is not None:
        keep = [i for i, n in enumerate(names) if n in parameters or n in robot_params or (rod and n == "rod_length")
                or n in pos_names
                or (n.startswith("fixture") and n in parameters)]
        if any(p.startswith("fixture") for p in parameters):
            jac, names = jac[:, keep], tuple(names[i] for i in keep)
    preferred = _preferred_fixed(dataset.robot) + ("rod_length",)
    if dataset.positioner is not None:
        preferred += dataset.positioner.default_fixed()
    return analyse(
        jac, names, at=at, tolerance=tolerance, threshold_length=threshold_length,
        threshold_angle=threshold_angle, preferred_fixed=preferred, n_joints=model.n_joints,
        joint_prefixes=tuple(origin_prefix(j) for j in model.joint_names),
    )
