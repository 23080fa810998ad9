"""Solve the identification: GTSAM Levenberg-Marquardt, then GTSAM marginals.

:func:`solve` is a pipeline of named stages, each returning a small record:

1. :func:`_start`: the set-up (:class:`~graphcal.estimation.setup.Setup`), decided once by
   :func:`graphcal.estimation.graph.decide_setup`, then
2. :func:`_begin`: the graph built (:func:`graphcal.estimation.problem.build`) and the rank of the
   column-scaled, whitened Jacobian at the start; a start tied at the nominal geometry is looked at away
   from nominal (:class:`Start`), or its default-only free parameters are held (:class:`Hold`, and the
   stage runs again), or the problem is refused as rank-deficient;
3. :func:`_scout`: the Gauss-Newton start and the first LM iterations (:class:`Fit`);
4. :func:`_rescale_noise` and :func:`_fit_seating`: the noise scale and the socket seating error
   estimated from the residuals, each a rebuilt graph with LM carried on;
5. :func:`_finish`: LM run (and restarted) to convergence;
6. :func:`_conclude`: the rank at the solution, the covariance from ``gtsam.Marginals`` and the status
   (:class:`~graphcal.estimation.diagnostics.Status`).

What the stages found (ties, held parameters, the Gauss-Newton start, the seating, the covariance
basis) the result carries as :class:`~graphcal.estimation.diagnostics.Diagnostics`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from math import erf, exp, pi, sqrt
from pathlib import Path
from typing import Any, NamedTuple

import gtsam
import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalWarning, SolveError, first_line
from graphcal.estimation.diagnostics import (
    AWAY_CONDITION_LIMIT,
    AwayAttempt,
    CovarianceBasis,
    Diagnostics,
    Held,
    Seating,
    Status,
    Tied,
)
from graphcal.estimation.graph import STATE_KEY, Problem, Setup, all_priors, decide_setup
from graphcal.estimation.heldout import predict_solve
from graphcal.estimation.lm import STEP_TOLERANCE, LMRun, gauss_newton_start, optimize, remaining_step
from graphcal.estimation.options import OUTLIER_THRESHOLD, SolveOptions
from graphcal.estimation.priors import uses_weak_priors, weak_priors
from graphcal.estimation.problem import build
from graphcal.estimation.rank import RankAnalysis, analyse_rank
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.seating import estimate_seating
from graphcal.progress import progress
from graphcal.robot.model import RobotModel

__all__ = ["AWAY_CONDITION_LIMIT", "MAX_RESTARTS", "MAX_SCALE_PASSES", "NOISE_SCALE_TRIGGER", "SCOUT_ITERATIONS",
           "inlier_reduced_chi2", "refit_without_outliers", "robust_scale", "solve"]

#: Estimate a noise scale when the robust scale of the whitened residuals exceeds this.
NOISE_SCALE_TRIGGER = 1.5
MAX_SCALE_PASSES = 3
#: Iterations before the noise scale is first estimated (when it is estimated); the Gauss-Newton start
#: (:func:`graphcal.estimation.lm.gauss_newton_start`) counts as one.
SCOUT_ITERATIONS = 3
MAX_RESTARTS = 3


def robust_scale(rows: np.ndarray) -> float:
    """Robust std of whitened residual rows (1.4826 x median |z|; 1 for a correct noise model)."""
    return float(1.4826 * np.median(np.abs(rows))) if rows.size else 1.0


def _covariance(problem: Problem, values: gtsam.Values) -> np.ndarray:
    """Marginal covariance of the state (all estimated quantities, layout order) from gtsam.Marginals.

    Marginals runs on the graph linearised at ``values``, built from the rows
    the factors return there (:meth:`Problem.whitened_jacobian` with the
    M-estimator's weights, which is what GTSAM's linearisation gives: a test
    checks it against ``gtsam.Marginals(problem.graph, values)``), as one
    ``JacobianFactor`` on the state: that saves a pass over every factor.
    """
    jac, res = problem.whitened_jacobian(values, robust=True)
    linear = gtsam.GaussianFactorGraph()
    linear.add(gtsam.JacobianFactor(STATE_KEY, np.asarray(jac), -np.asarray(res),
                                    gtsam.noiseModel.Unit.Create(res.size)))
    return np.array(gtsam.Marginals(linear, values).marginalCovariance(STATE_KEY))


def _result(
    problem: Problem,
    values: gtsam.Values,
    *,
    status: Status,
    message: str,
    iterations: int,
    initial_error: float,
    covariance: np.ndarray,
    scale: float,
    final_step: float,
    rank: RankAnalysis | None,
    final_error: float | None = None,
    diagnostics: Diagnostics = Diagnostics(),
) -> CalibrationResult:
    """The result at ``values``; ``final_error`` is GTSAM's graph error there (computed when None)."""
    ds = problem.dataset
    _, res = problem.whitened_jacobian(values, weak=False)  # the data's rows: chi-square and dof
    residuals, z = problem.pose_residuals(values)
    if final_error is None:
        final_error = float(problem.graph.error(values))  # GTSAM's (robust) cost
    seat = diagnostics.seating
    seating_std = seat.std if seat is not None and seat.estimated else None
    result = CalibrationResult(
        dataset_name=ds.name,
        dataset_path=str(Path(ds.path).resolve()),  # absolute: the result is read from anywhere
        dataset_fingerprint=ds.fingerprint,
        robot_spec=ds.robot_spec,
        nominal=problem.model,
        identified=problem.model_at(values),
        layout=problem.layout,
        # the options that reproduce the result: an estimated seating error is estimated again
        options=_resolved_positioner(replace(problem.options, socket_sigma=None) if seating_std is not None
                                     else problem.options, problem),
        estimates=problem.vector_at(values),
        initial=problem.vector_at(problem.initial),
        covariance=covariance,
        covariance_scale=scale,
        fixture_guess={f.id: f.centre for f in ds.fixtures},
        rod_length=problem.rod_at(values),
        rod_length_nominal=ds.rod_length,
        residuals=residuals,
        pose_z=z,
        pose_dims=np.where(np.isin(np.arange(problem.n_poses), problem.socket_index), 3, 1),
        sigmas=problem.sigmas_at(values),
        rows=np.asarray(ds.rows),
        fixture_id=np.asarray(ds.fixture_id),
        status=status,
        message=message,
        iterations=iterations,
        initial_error=initial_error,
        final_error=final_error,
        chi2=float(np.sum(res**2)),
        dof=problem.n_data_rows - len(problem.layout.estimated_names),
        final_step=final_step,
        rank=rank,
        descriptions=problem.descriptions,
        excluded_rows=problem.excluded_rows,
        spring_nominal={n: ds.dynamics.spring_constant[int(n[6:]) - 1] for n in problem.layout.compliance},
        prior_sigma={n: sd for n, sd in problem.prior_sigma.items() if n in problem.model.parameter_names},
        weak_prior_names=tuple(row.name for row in problem.extra_rows if row.kind == "weak"),
        seating=None if problem.socket_joint_cov is None or problem.options.noise == "isotropic" else (
            float(problem.options.socket_sigma) * (problem.options.noise_scale or 1.0), seating_std),
        spring_prior_sigma={
            n: ds.dynamics.spring_constant_sigma[int(n[6:]) - 1]
            for n in problem.layout.compliance if ds.dynamics.spring_constant_sigma[int(n[6:]) - 1] > 0
        },
        reduced_chi2_inliers=inlier_reduced_chi2(res[: problem.n_pose_rows], len(problem.layout.estimated_names)),
        diagnostics=diagnostics,
        positioner=ds.positioner,
        positioner_fixtures=ds.positioner_fixtures,
    )
    return replace(result, held_out=predict_solve(result, ds)) if status.ok else result


def _resolved_positioner(options: SolveOptions, problem: Problem) -> SolveOptions:
    """``options`` with the positioner's fixed set as the solve held it (re-solving reproduces it)."""
    if problem.dataset.positioner is None:
        return options
    return replace(options, positioner_fixed=tuple(f.name for f in problem.setup.positioner_fixed))


def inlier_reduced_chi2(z: np.ndarray, n_params: int, threshold: float = OUTLIER_THRESHOLD) -> float:
    """Reduced chi-square of the poses within ``threshold`` sigma (outliers would inflate it).

    Corrected for the truncation: a unit normal cut at 3 has variance 0.9733.
    """
    inl = z[np.abs(z) <= threshold]
    dof = inl.size - n_params
    if dof <= 0:
        return float("nan")
    c = threshold
    truncated_var = 1.0 - 2.0 * c * exp(-c * c / 2.0) / sqrt(2.0 * pi) / erf(c / sqrt(2.0))
    return float(np.sum(inl**2) / dof / truncated_var)


def solve(
    dataset: Dataset,
    options: SolveOptions = SolveOptions(),
    model: RobotModel | None = None,
    *,
    refit_outliers: bool = False,
) -> CalibrationResult:
    """Identify the robot's parameters, fixture centres and rod length from ``dataset``.

    Parameters
    ----------
    dataset : the recorded poses and set-up
    options : fixed/free sets, noise model, tolerances
    model : starting model (default: the dataset's nominal robot)
    refit_outliers : solve, then solve again without the poses beyond
        :data:`OUTLIER_THRESHOLD` sigma (``graphcal solve --exclude-outliers``);
        see :func:`refit_without_outliers`.

    Returns
    -------
    CalibrationResult with a :class:`~graphcal.estimation.diagnostics.Status` (``"converged"``,
    ``"max-iterations"``, ``"stalled"`` or ``"rank-deficient"``) and a ``message`` saying why.
    """
    result = _solve_once(dataset, options, model)
    result = refit_without_outliers(dataset, options, result, model) if refit_outliers else result
    for text in result.far_from_nominal:
        warnings.warn(f"{dataset.path}: {text}", GraphcalWarning, stacklevel=2)
    return result


def refit_without_outliers(
    dataset: Dataset, options: SolveOptions, result: CalibrationResult, model: RobotModel | None = None
) -> CalibrationResult:
    """Solve again without the poses ``result`` flags beyond 3 sigma, on top of ``options.exclude_rows``.

    Returns ``result`` itself when it has no outliers or is rank-deficient;
    otherwise the new result, with ``refit`` True and every left-out row in
    ``excluded_rows`` (they are reported, not dropped silently).
    """
    outliers = result.outlier_list
    if not result.status.ok or not outliers:
        return result
    rows = tuple(sorted(set(options.exclude_rows) | {r.row for r in outliers}))
    return replace(_solve_once(dataset, replace(options, exclude_rows=rows), model), refit=True)


def _solve_once(dataset: Dataset, options: SolveOptions, model: RobotModel | None) -> CalibrationResult:
    """One identification, its LM iterations counted on a progress bar (:func:`graphcal.progress.progress`)."""
    with progress(f"solve {dataset.name} ({dataset.n_poses} poses)", unit="iteration") as bar:
        begun, held = _start(dataset, options, model, bar)
        if isinstance(begun, CalibrationResult):
            return begun
        fit = _scout(begun, bar)
        if begun.rescale:
            fit = _rescale_noise(fit, begun, bar)
        seating = None
        if begun.problem.setup.noise.seating_estimated:
            fit, seating = _fit_seating(fit, begun.budget, bar)
        fit = _finish(fit, begun.budget, bar)
        return _conclude(fit, begun, Diagnostics(tied=begun.tied, held=held, gauss_newton_start=fit.stepped,
                                                 seating=seating))


def _start(dataset: Dataset, options: SolveOptions, model: RobotModel | None, bar: Any
           ) -> tuple["Start | CalibrationResult", Held | None]:
    """The set-up decided (:func:`graphcal.estimation.graph.decide_setup`) and where LM begins on its graph
    (:func:`_begin`); when :func:`_begin` holds parameters at nominal, the set-up with them fixed, begun again.
    Returns the start (or the rank-deficient result) and the parameters held."""
    setup = decide_setup(dataset, options, model)
    held, spent = None, 0
    while True:
        begun = _begin(dataset, setup, spent, bar)
        if not isinstance(begun, Hold):
            return begun, held
        options = replace(options, fix=tuple(options.fix) + begun.held.names)
        setup = decide_setup(dataset, options, model, chosen=setup.chosen)
        held, spent = begun.held, begun.spent


@dataclass(frozen=True, eq=False)
class Start:
    """Where LM begins: the built problem, the start values, the LM iterations already spent (a solve away
    from nominal, a first attempt), the tie at nominal it resolved, and what the later stages estimate."""

    problem: Problem
    values: gtsam.Values
    iterations: int
    tied: Tied | None
    #: the noise scale is estimated from the residuals
    rescale: bool
    #: LM's iteration budget (``max_iterations``)
    budget: int
    #: GTSAM's graph error at the nominal start
    initial_error: float


@dataclass(frozen=True)
class Hold:
    """The start is tied even away from nominal and the tie is free only by default: hold ``held`` at nominal
    and begin again, ``spent`` LM iterations already used."""

    held: Held
    spent: int


class Fit(NamedTuple):
    """Where a solve stands: its problem, values, optimizer, LM iterations spent and GTSAM's error; ``stepped``:
    whether a Gauss-Newton step began the main run."""

    problem: Problem
    values: gtsam.Values
    lm: "LMRun | None"
    iterations: int
    final_error: float
    stepped: bool = False


def _begin(dataset: Dataset, setup: Setup, spent: int, bar: Any) -> Start | Hold | CalibrationResult:
    """The graph of ``setup`` and where LM begins on it (see the module docstring); ``spent``: LM iterations a
    first attempt used (they count against ``max_iterations``)."""
    problem = build(setup)
    names = problem.layout.estimated_names
    n_rows = problem.n_data_rows  # weak priors are not data
    if n_rows <= len(names):
        raise SolveError(f"{dataset.path}: {n_rows} residual rows for {len(names)} unknowns; record more poses "
                         "(or fix more parameters)")
    options = setup.options
    # identifiability: the data alone (the rows are not kept: 32 MB at 200,000 poses)
    rank0 = analyse_rank(problem.whitened_jacobian(problem.initial, weak=False)[0], names, options.rank_tolerance)
    start, iterations, tied = problem.initial, spent, None
    if not rank0.full_rank:
        away = _away_from_nominal(problem, rank0, bar)
        if away is not None and away[2].identified:
            start, iterations = away[0], away[1]
            tied = Tied(rank0.describe(), tuple((n,) for n in rank0.zero_columns) + tuple(rank0.groups),
                        tuple(rank0.non_identifiable))
        else:
            attempt = None if away is None else away[2]
            defaults = _held_by_default(problem, dataset, rank0)
            if defaults:
                return Hold(Held(defaults, rank0.describe(), attempt), 0 if away is None else away[1])
            initial_error = problem.error(problem.initial)  # GTSAM's (robust) cost at the start
            return _result(
                problem, problem.initial, status=Status.RANK_DEFICIENT,
                message=_rank_message(rank0, "at the start", "" if attempt is None else attempt.detail()),
                iterations=0, initial_error=initial_error, covariance=np.full((len(names), len(names)), np.nan),
                scale=1.0, final_step=float("nan"), rank=rank0, final_error=initial_error,
            )
    seating = setup.noise.seating_estimated
    # the noise scale from the sphere poses when the seating error takes up the socket poses' excess
    rescale = (options.noise_scale is None and options.robust != "none"
               and not (seating and problem.sphere_index.size == 0))
    return Start(problem, start, iterations, tied, rescale, options.max_iterations, problem.error(problem.initial))


def _away_from_nominal(problem: Problem, rank0: RankAnalysis, bar: Any) -> tuple[gtsam.Values, int, AwayAttempt] | None:
    """Solve with weak priors toward nominal (:mod:`graphcal.estimation.priors`) where the start is tied.

    Tied at the nominal geometry (a ball on a joint axis, parallel axes) need not mean tied where the robot
    really is. With ``options.weak_priors`` (the default) ``problem`` carries them on every free robot
    parameter and is solved as it is; without, a copy with weak priors on the tied robot parameters is.
    Returns that solution (values of ``problem``'s variables), its LM iterations, and the rank of the data
    alone (no weak prior) there. None when no tied robot parameter can take a weak prior (nothing is tried).
    """
    setup, robot, options = problem.setup, problem.model, problem.options
    tied = sorted({n for group in rank0.groups for n in group if n in robot.parameter_names})
    if uses_weak_priors(robot, options.weak_priors):
        if not tied:
            return None
        weak_problem = problem
    else:
        weak = weak_priors(robot, tied, [name for name, _, _ in all_priors(setup.dataset, options)])
        if not weak:
            return None
        weak_options = replace(options, priors=tuple(options.priors) + tuple(weak), exclude_rows=())
        weak_problem = build(decide_setup(setup.dataset, weak_options, robot, chosen=setup.chosen))
    values, iterations, _, _ = optimize(weak_problem, weak_problem.initial, options.max_iterations, bar)
    jac, _ = problem.whitened_jacobian(values, weak=False)
    rank = analyse_rank(jac, problem.layout.estimated_names, options.rank_tolerance)
    return values, iterations, AwayAttempt(rank.full_rank, rank.condition_number)


def _rank_message(rank: RankAnalysis, where: str, detail: str = "") -> str:
    return (
        f"the problem is rank-deficient {where} (rank {rank.rank} of {rank.n_params}): "
        f"{rank.describe()}{detail}; fix one parameter of each group (--fix NAME) or add a measurement "
        "that observes it"
    )


def _held_by_default(problem: Problem, dataset: Dataset, rank: RankAnalysis) -> tuple[str, ...]:
    """The tied parameters that are free only by default, where the data identify them (the robot file's
    ``free_if_identified``; not when a fixed set or ``free`` names them)."""
    options = problem.options
    if options.fixed is not None or dataset.fixed is not None:
        return ()
    tied = set(rank.zero_columns).union(*rank.groups)
    free_if_identified = set(problem.model.free_if_identified)
    if problem.setup.chosen is not None:  # a URDF chain's tied-at-nominal set
        free_if_identified.update(problem.setup.chosen.tied_at_nominal)
    return tuple(n for n in problem.layout.free
                 if n in free_if_identified and n in tied and n not in options.free)


def _scout(start: Start, bar: Any) -> Fit:
    """The Gauss-Newton start (:func:`graphcal.estimation.lm.gauss_newton_start`) and LM's first iterations.

    When the noise scale or the seating error is to be estimated, LM only scouts (:data:`SCOUT_ITERATIONS`):
    its residuals are enough to estimate them, and converging fully at a wrong scale is wasted work;
    :func:`_finish` carries LM on to convergence."""
    problem, budget = start.problem, start.budget
    iterations = start.iterations
    remaining = budget - iterations  # a solve away from nominal has spent some of the budget
    if remaining <= 0:  # the budget went on a first attempt (away from nominal)
        return Fit(problem, start.values, None, iterations, problem.error(start.values))
    scouting = start.rescale or problem.setup.noise.seating_estimated
    begin, stepped = (gauss_newton_start(problem, start.values,
                                         start.initial_error if start.values is problem.initial else None)
                      if remaining > 1 else (start.values, 0))
    if stepped and bar is not None and not bar.disable:
        bar.update(1)
    lm = LMRun(problem, begin, bar)
    iterations += stepped + lm.run(min(remaining, SCOUT_ITERATIONS) - stepped if scouting else remaining - stepped)
    return Fit(problem, lm.values, lm, iterations, lm.error, bool(stepped))


def _refit(setup: Setup, state: Fit, budget: int, bar: Any) -> Fit:
    """The graph of ``setup`` and LM carried on from ``state``'s values."""
    problem = build(setup)
    lm = LMRun(problem, state.values, bar)
    iterations = state.iterations + lm.run(budget - state.iterations)
    return Fit(problem, lm.values, lm, iterations, lm.error, state.stepped)


def _rescale_noise(state: Fit, start: Start, bar: Any) -> Fit:
    """The robust threshold is in per-pose sigmas: when the data scatter far more than the joint noise
    predicts (real data: unmodelled errors), the threshold would cut into the good poses. Estimate the
    scale robustly and solve again with it."""
    seating = start.problem.setup.noise.seating_estimated
    for _ in range(MAX_SCALE_PASSES):
        problem = state.problem
        rows = problem.sphere_index.size if seating else problem.n_pose_rows  # sockets: the seating's job
        scale_estimate = robust_scale(problem.whitened_jacobian(state.values)[1][:rows])
        if scale_estimate < NOISE_SCALE_TRIGGER or state.iterations >= start.budget:
            break
        factor = scale_estimate * problem.options.noise_scale if problem.options.noise_scale else scale_estimate
        state = _refit(problem.setup.with_noise(scale=factor), state, start.budget, bar)
    return state


def _seating_at(problem: Problem, values: gtsam.Values) -> tuple[float, float]:
    """(seating error, std), m, at which the inlier reduced chi-square of the socket rows at ``values`` is 1.

    In the units of the covariance: the seating term of ``socket_sigma`` is scaled by the noise scale."""
    return estimate_seating(problem.point_batch.residuals(values), problem.socket_joint_cov_at(values),
                            len(problem.layout.estimated_names), inlier_reduced_chi2)


def _fit_seating(state: Fit, budget: int, bar: Any) -> tuple[Fit, Seating]:
    """Estimate the socket seating error (:mod:`graphcal.estimation.seating`) and solve again with it, until it
    moves by less than 1 %; or until the iteration budget runs out (the record says which)."""
    scale = state.problem.options.noise_scale or 1.0
    seat = state.problem.options.socket_sigma * scale  # as the covariance has it
    estimated, std, refits = False, float("nan"), 0
    for _ in range(MAX_SCALE_PASSES + 1):
        new, std = _seating_at(state.problem, state.values)
        if abs(new - seat) <= 0.01 * max(seat, 1e-6):
            estimated = True
            break
        if state.iterations >= budget:
            break
        state = _refit(state.problem.setup.with_noise(socket_sigma=new / scale), state, budget, bar)
        seat, refits = new, refits + 1
    else:
        estimated = True  # the passes ran out with the last estimate in use
    return state, Seating(seat, std if estimated else float("nan"), estimated, refits)


def _finish(state: Fit, budget: int, bar: Any) -> Fit:
    """The scout run carried on to convergence (the same optimizer). LM can also stop on its relative-decrease
    rule while a real step remains (flat, poorly conditioned valleys): restart it (fresh lambda) while the
    Gauss-Newton step is large."""
    problem, values, lm, iterations, final_error, stepped = state
    for _ in range(MAX_RESTARTS):
        if remaining_step(problem, values) <= STEP_TOLERANCE or iterations >= budget:
            break
        if lm is None or lm.converged:
            lm = LMRun(problem, values, bar)
        iterations += lm.run(budget - iterations)
        values, final_error = lm.values, lm.error
    return Fit(problem, values, lm, iterations, final_error, stepped)


#: LM "never left its start" when its error fell by less than this fraction of the error there.
STUCK_DECREASE = 1e-9


def _stuck(problem: Problem, start: Start, values: gtsam.Values, final_error: float, rank: RankAnalysis) -> str:
    """A clause for a solve that did not converge, when its main LM run never left the start: the budget went
    on the attempt away from nominal before it began, or no step lowered the error (GTSAM's LM gives up at its
    largest damping on a near-singular problem). Empty otherwise."""
    if start.iterations >= start.budget:
        return (f"; LM's main run never began: the {start.iterations} iterations of the solve away from nominal "
                "used the whole budget; raise --max-iterations")
    before = problem.error(start.values)
    if not final_error < before * (1.0 - STUCK_DECREASE):
        return (f"; LM never left its start: no step lowered the error ({before:.6g}), the problem is "
                f"near-singular there (scaled condition number {rank.condition_number:.3g}); hold the weakly seen "
                "parameters at nominal (--fix NAMES; graphcal identifiability lists them), record poses at "
                "other configurations, or give the seating error when its estimate sits at a bound")
    return ""


def _conclude(state: Fit, start: Start, diagnostics: Diagnostics) -> CalibrationResult:
    """The result at ``state``: the rank at the solution, the covariance (gtsam.Marginals), its scale, the status."""
    problem, values, _, iterations, final_error, _ = state
    options, budget = problem.options, start.budget
    names = problem.layout.estimated_names
    nan_cov = np.full((len(names), len(names)), np.nan)
    common = dict(iterations=iterations, initial_error=start.initial_error, final_error=final_error,
                  diagnostics=diagnostics)
    rank = analyse_rank(problem.whitened_jacobian(values, robust=True, weak=False)[0], names, options.rank_tolerance)
    if not rank.full_rank:
        return _result(problem, values, status=Status.RANK_DEFICIENT, message=_rank_message(rank, "at the solution"),
                       covariance=nan_cov, scale=1.0, final_step=float("nan"), rank=rank, **common)
    try:
        covariance = _covariance(problem, values)
    except RuntimeError as exc:  # gtsam's IndeterminantLinearSystemException
        return _result(
            problem, values, status=Status.RANK_DEFICIENT,
            message=f"gtsam.Marginals failed ({first_line(str(exc))}): {rank.describe() or 'ill-conditioned'}",
            covariance=nan_cov, scale=1.0, final_step=float("nan"), rank=rank, **common,
        )

    # Convergence check independent of LM's own stopping rule: the remaining
    # Gauss-Newton step, in units of each quantity's standard deviation.
    found = problem.newton(values)
    final_step = float(np.max(np.abs(found[0]) / np.sqrt(np.diag(covariance)))) if found is not None else float("inf")

    plain = problem.whitened_jacobian(values, weak=False)[1]  # the data's residuals (and the user's priors)
    if options.robust == "none":
        basis = CovarianceBasis("reduced chi-square", float(np.sum(plain**2)) / max(plain.size - len(names), 1))
    else:  # outliers must not inflate the scale: use the inliers
        basis = CovarianceBasis("inlier reduced chi-square",
                                inlier_reduced_chi2(plain[: problem.n_pose_rows], len(names)))
    red, mode = basis.value, options.covariance_scale
    scale = red if (mode == "always" or (mode == "auto" and red > 1.0)) and np.isfinite(red) else 1.0

    if iterations >= budget:
        status, message = Status.MAX_ITERATIONS, f"stopped at the limit of {budget} LM iterations (--max-iterations)"
    elif final_step > STEP_TOLERANCE:
        status, message = Status.STALLED, (
            f"LM stopped but a Gauss-Newton step of {final_step:.2g} std remains; "
            "the start may be too far from the solution"
        )
    else:
        status, message = Status.CONVERGED, f"converged in {iterations} iterations"
    if status is not Status.CONVERGED:
        message += _stuck(problem, start, values, final_error, rank)
    return _result(problem, values, status=status, message=message, covariance=covariance * scale, scale=scale,
                   final_step=final_step, rank=rank,
                   **{**common, "diagnostics": replace(diagnostics, covariance_basis=basis)})
