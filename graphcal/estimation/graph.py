"""Dataset + options -> the set-up, decided once (:func:`decide_setup`), and the factor graph built from it.

The set-up (:class:`~graphcal.estimation.setup.Setup`: the layout, the fixed set and why, the priors,
the noise model) is decided before any graph is built; :func:`graphcal.estimation.problem.build`
then only builds it. For a URDF chain without a fixed set the set-up stage first chooses one from
the data (:func:`data_fixed`): it builds the all-free problem at the two geometries of
:func:`graphcal.estimation.free_set.study_points` and hands their whitened Jacobians to
:func:`graphcal.estimation.free_set.choose_from_data`. A positioner's parameters the data cannot
identify (too few stations to place it) are held too: the exact dependencies of the whitened Jacobian
at the start, the readings at their stations (:func:`positioner_data_fixed`).

:func:`build_problem` is the one-call form for studies and tests: decide, then build.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from typing import Mapping, Sequence

import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalWarning
from graphcal.estimation.free_set import ChosenFixed, choose_from_data, study_options, study_points
from graphcal.estimation.gravity_load import every_spring, seen_springs, wants_all, with_gravity_torques
from graphcal.estimation.identifiability import analyse
from graphcal.estimation.layout import Layout, fixture_names
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.problem import STATE_KEY, ExtraRow, Problem, build, values_from_vector
from graphcal.estimation.setup import (
    Setup,
    all_priors,
    check_names,
    chooses_from_data,
    fixed_parameters,
    scale_fixed_by,
    settle,
    with_seating_start,
    without_excluded_rows,
)
from graphcal.robot.model import RobotModel

__all__ = [
    "STATE_KEY", "ExtraRow", "Layout", "Problem", "Setup", "all_priors", "build_problem", "chooses_from_data",
    "data_fixed", "decide_setup", "fixture_names", "positioner_data_fixed", "resolve_fixed", "scale_fixed_by",
    "values_from_vector",
]


def data_fixed(dataset: Dataset, options: SolveOptions) -> ChosenFixed:
    """The fixed set :mod:`graphcal.estimation.free_set` chooses from ``dataset`` (a URDF chain's default)."""
    opts = with_seating_start(study_options(options))
    jacobians = []
    for at, model in study_points(dataset):
        problem = build(settle(at, opts, model, check_scale=False))
        jac, _ = problem.whitened_jacobian(problem.initial)
        jacobians.append((jac, problem.layout.estimated_names))
    return choose_from_data(dataset, options, jacobians)


#: readings (rad) within this, or 6 of the encoders' stds, of a station's first reading are at that station
STATION_TOLERANCE = 1e-4


def at_stations(dataset: Dataset) -> Dataset:
    """``dataset`` with each pose's positioner readings replaced by its station's mean and no encoder noise:
    poses whose readings are all within :data:`STATION_TOLERANCE` (or 6 of ``[positioner] noise_sigma``) of
    a station's first reading are at that station, the others each a station of their own."""
    if dataset.e is None or not len(dataset.e):
        return dataset
    e = np.asarray(dataset.e, dtype=float)
    sigma = np.asarray(dataset.positioner_noise or (0.0,) * e.shape[1], dtype=float)
    sigma = np.broadcast_to(sigma, (e.shape[1],))
    tolerance = np.maximum(STATION_TOLERANCE, 6.0 * sigma)
    first: list[np.ndarray] = []
    station = np.empty(len(e), dtype=int)
    for i, row in enumerate(e):
        near = np.flatnonzero(np.all(np.abs(np.array(first) - row) <= tolerance, axis=1)) if first else []
        if len(near):
            station[i] = near[0]
        else:
            station[i] = len(first)
            first.append(row)
    means = np.array([e[station == k].mean(axis=0) for k in range(len(first))])
    return replace(dataset, e=means[station], positioner_noise=(0.0,) * e.shape[1])


def positioner_data_fixed(dataset: Dataset, options: SolveOptions, model: RobotModel,
                          chosen: ChosenFixed | None = None) -> dict[str, str]:
    """The positioner parameters ``dataset``'s poses cannot identify beside the robot's free set, each with
    its dependency (name -> reason): as :func:`graphcal.estimation.identifiability.analyse` finds them in the
    whitened Jacobian at the start (no weak prior), the fixture coordinates and the robot's free parameters
    admitted first, so the positioner's placement rotations are the first to be held. Only exact dependencies
    count (to the solve's rank tolerance): a direction the stations see weakly stays free, its std saying
    how weakly. The dependencies are judged with the readings at their stations (:func:`at_stations`) and
    without the encoders' noise in the noise model (whose derivative on the positioner's joint motion, times
    the residuals at the start, would blur an exact one). Empty without a positioner, when its fixed set is
    given (``options.positioner_fixed``), or when nothing of it is free; a parameter ``options.free`` names is
    never chosen."""
    if dataset.positioner is None or options.positioner_fixed is not None:
        return {}
    setup = settle(at_stations(dataset), options, model, chosen=chosen, check_scale=False)
    if not setup.layout.positioner:
        return {}
    problem = build(setup)
    jac, _ = problem.whitened_jacobian(problem.initial, weak=False)
    ident = analyse(jac, problem.layout.estimated_names, threshold_length=math.inf, threshold_angle=math.inf,
                    tolerance=options.rank_tolerance)
    return {n: "not identifiable from these poses: " + ident.reasons[n].rpartition(": ")[2]
            for n in setup.layout.positioner if n in ident.non_identifiable and n not in options.free}


def seen_compliance(dataset: Dataset, options: SolveOptions, model: RobotModel, chosen: ChosenFixed | None
                    ) -> SolveOptions:
    """``options`` with ``compliance`` the springs of every joint the data see
    (:func:`graphcal.estimation.gravity_load.seen_springs`, judged by the data rows at the start)."""
    every = replace(options, compliance=every_spring(model.n_joints))
    probe = build(settle(dataset, every, model, chosen=chosen, check_scale=False))
    jac, _ = probe.whitened_jacobian(probe.initial, weak=False)
    data = np.ones(jac.shape[0], dtype=bool)
    data[probe.n_pose_rows:] = [row.name not in every.compliance  # not a spring's prior
                                for row in probe.extra_rows if row.kind != "weak"]
    dyn = probe.dataset.dynamics
    start = {n: dyn.spring_constant[int(n[6:]) - 1] for n in every.compliance}
    prior = {n: dyn.spring_constant_sigma[int(n[6:]) - 1] for n in every.compliance}
    seen = seen_springs(jac[data], probe.layout.estimated_names, options, start, prior)
    if not seen:
        warnings.warn(f"{dataset.path}: the data see the compliance of no joint; solved for the geometry alone",
                      GraphcalWarning, stacklevel=3)
    return replace(options, compliance=seen)


def decide_setup(dataset: Dataset, options: SolveOptions = SolveOptions(), model: RobotModel | None = None, *,
                 check_scale: bool = True, rod_length: float | None = None,
                 chosen: ChosenFixed | None = None) -> Setup:
    """The set-up of ``dataset`` under ``options`` at the starting ``model`` (default the dataset's nominal robot).

    ``options.exclude_rows`` are left out of the set-up's dataset; a seating error to estimate starts at
    :data:`graphcal.estimation.seating.SEATING_START`; a URDF chain without a fixed set gets one chosen from
    the remaining poses (:func:`data_fixed`), or ``chosen`` when the caller has made that choice already; a
    positioner's parameters those poses cannot identify are held too (:func:`positioner_data_fixed`).
    ``check_scale`` False skips the refusal of scale-free problems (for identifiability studies, which want
    to see the scale direction); ``rod_length`` (m) overrides the starting rod length.
    """
    model = dataset.robot if model is None else model
    estimate_seating = options.socket_sigma is None
    options = with_seating_start(options)
    fitted, excluded = without_excluded_rows(dataset, options)
    fitted = with_gravity_torques(fitted, options)
    if chosen is None and chooses_from_data(model, fitted, options):
        check_names(model, options)
        chosen = data_fixed(fitted, options)
    if wants_all(options):
        options = seen_compliance(fitted, options, model, chosen)
        fitted = with_gravity_torques(without_excluded_rows(dataset, options)[0], options)
    held = positioner_data_fixed(fitted, options, model, chosen)
    return settle(fitted, options, model, excluded=excluded, chosen=chosen, check_scale=check_scale,
                  rod_length=rod_length, seating_estimated=estimate_seating, positioner_chosen=held)


def resolve_fixed(model: RobotModel, dataset: Dataset, options: SolveOptions) -> tuple[str, ...]:
    """The fixed set: override, else ``[identification]``, else chosen from the data, else default; then +fix -free."""
    check_names(model, options)
    chosen = data_fixed(dataset, options) if chooses_from_data(model, dataset, options) else None
    return tuple(f.name for f in fixed_parameters(model, dataset, options, chosen))


def build_problem(
    dataset: Dataset,
    options: SolveOptions | Setup = SolveOptions(),
    model: RobotModel | None = None,
    centres: Mapping[int, Sequence[float]] | None = None,
    rod_length: float | None = None,
    check_scale: bool = True,
) -> Problem:
    """The factor graph of ``dataset``: :func:`decide_setup` with these arguments, then
    :func:`~graphcal.estimation.problem.build` (``centres``, fixture id -> m, override the starting fixture
    guesses). Given a :class:`Setup` instead of options, only builds it (``model``, ``rod_length`` and
    ``check_scale`` are the set-up's then)."""
    if isinstance(options, Setup):
        return build(options, centres)
    return build(decide_setup(dataset, options, model, check_scale=check_scale, rod_length=rod_length), centres)
