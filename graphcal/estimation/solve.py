"""Solve the identification: GTSAM Levenberg-Marquardt, then GTSAM marginals.

:func:`solve` builds the graph (:mod:`graphcal.estimation.graph`), checks that the
problem is observable at the starting point (rank of the column-scaled,
whitened Jacobian), runs ``gtsam.LevenbergMarquardtOptimizer``, and takes
the covariance of every estimated quantity from ``gtsam.Marginals``.
A rank-deficient problem or a solver that did not converge is reported as
the result's ``status`` with a reason naming what caused it.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from math import erf, exp, pi, sqrt
from pathlib import Path
from typing import Any, NamedTuple

import gtsam
import numpy as np

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalWarning, SolveError
from graphcal.estimation.graph import STATE_KEY, Problem, all_priors, build_problem, chooses_from_data, data_fixed
from graphcal.estimation.lm import (STEP_TOLERANCE, LMRun, gauss_newton_start,
                                    gauss_newton_step, optimize, step_in_std)
from graphcal.estimation.priors import uses_weak_priors, weak_priors
from graphcal.estimation.seating import estimate_seating
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.rank import RankAnalysis, analyse_rank
from graphcal.robot.model import RobotModel
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.options import OUTLIER_THRESHOLD
from graphcal.progress import progress


#: Estimate a noise scale when the robust scale of the whitened residuals exceeds this.
NOISE_SCALE_TRIGGER = 1.5
MAX_SCALE_PASSES = 3
#: A tie at nominal counts as broken by the data only when the scaled condition number at the weak-prior
#: solution is below this: a Panda ball 7 mm off the joint-7 axis gives about 460, a ball on the axis
#: (tied only through the calibration errors themselves) 5.6e5.
AWAY_CONDITION_LIMIT = 1e4
#: Iterations before the noise scale is first estimated (when it is estimated); the Gauss-Newton start
#: (:func:`graphcal.estimation.lm.gauss_newton_start`) counts as one.
SCOUT_ITERATIONS = 3


def robust_scale(rows: np.ndarray) -> float:
    """Robust std of whitened residual rows (1.4826 x median |z|; 1 for a correct noise model)."""
    return float(1.4826 * np.median(np.abs(rows))) if rows.size else 1.0


MAX_RESTARTS = 3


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
    linear.add(gtsam.JacobianFactor(STATE_KEY, np.asarray(jac), -np.asarray(res), gtsam.noiseModel.Unit.Create(res.size)))
    return np.array(gtsam.Marginals(linear, values).marginalCovariance(STATE_KEY))


def _result(
    problem: Problem,
    values: gtsam.Values,
    *,
    status: str,
    message: str,
    iterations: int,
    initial_error: float,
    covariance: np.ndarray,
    scale: float,
    final_step: float,
    rank: RankAnalysis | None,
    final_error: float | None = None,
) -> CalibrationResult:
    """The result at ``values``; ``final_error`` is GTSAM's graph error there (computed when None)."""
    ds = problem.dataset
    _, res = problem.whitened_jacobian(values, weak=False)  # the data's rows: chi-square and dof
    residuals, z = problem.pose_residuals(values)
    if final_error is None:
        final_error = float(problem.graph.error(values))  # GTSAM's (robust) cost
    return CalibrationResult(
        dataset_name=ds.name,
        dataset_path=str(Path(ds.path).resolve()),  # absolute: the result is read from anywhere
        dataset_fingerprint=ds.fingerprint,
        robot_spec=ds.robot_spec,
        nominal=problem.model,
        identified=problem.model_at(values),
        layout=problem.layout,
        # the options that reproduce the result: an estimated seating error is estimated again
        options=replace(problem.options, socket_sigma=None) if problem.seating_std is not None else problem.options,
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
            float(problem.options.socket_sigma) * (problem.options.noise_scale or 1.0), problem.seating_std),
        spring_prior_sigma={
            n: ds.dynamics.spring_constant_sigma[int(n[6:]) - 1]
            for n in problem.layout.compliance if ds.dynamics.spring_constant_sigma[int(n[6:]) - 1] > 0
        },
        reduced_chi2_inliers=inlier_reduced_chi2(res[: problem.n_pose_rows], len(problem.layout.estimated_names)),
    )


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


def _away_from_nominal(dataset: Dataset, options: SolveOptions, model: RobotModel | None, problem: Problem,
                       rank0: RankAnalysis, bar: Any) -> tuple[gtsam.Values, int, RankAnalysis] | None:
    """Solve with weak priors toward nominal (:mod:`graphcal.estimation.priors`) where the start is tied.

    With ``options.weak_priors`` (the default) ``problem`` carries them on
    every free robot parameter and is solved as it is; without, a copy with
    weak priors on the tied robot parameters is. Returns that solution
    (values of ``problem``'s variables), its LM iterations, and the rank of
    the data alone (no weak prior) there. None when no tied robot parameter
    can take a weak prior (nothing is tried).
    """
    robot = problem.model
    tied = sorted({n for group in rank0.groups for n in group if n in robot.parameter_names})
    if uses_weak_priors(robot, options.weak_priors):
        if not tied:
            return None
        weak_problem = problem
    else:
        weak = weak_priors(robot, tied, [name for name, _, _ in all_priors(dataset, options)])
        if not weak:
            return None
        weak_problem = build_problem(dataset, replace(options, priors=tuple(options.priors) + tuple(weak)), model)
    values, iterations, _, _ = optimize(weak_problem, weak_problem.initial, options.max_iterations, bar)
    jac, _ = problem.whitened_jacobian(values, weak=False)
    return values, iterations, analyse_rank(jac, problem.layout.estimated_names, options.rank_tolerance)


def _rank_message(rank: RankAnalysis, where: str, detail: str = "") -> str:
    return (
        f"the problem is rank-deficient {where} (rank {rank.rank} of {rank.n_params}): "
        f"{rank.describe()}{detail}; fix one parameter of each group (--fix NAME) or add a measurement "
        "that observes it"
    )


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
    CalibrationResult with ``status`` ``"converged"``, ``"max-iterations"``,
    ``"stalled"`` or ``"rank-deficient"`` and a ``message`` saying why.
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
    if result.status == "rank-deficient" or not outliers:
        return result
    rows = tuple(sorted(set(options.exclude_rows) | {r.row for r in outliers}))
    return replace(_solve_once(dataset, replace(options, exclude_rows=rows), model), refit=True)


def _solve_once(dataset: Dataset, options: SolveOptions, model: RobotModel | None) -> CalibrationResult:
    """One identification: graph, rank check, LM (with noise-scale passes and restarts), marginals."""
    with progress(f"solve {dataset.name} ({dataset.n_poses} poses)", unit="iteration") as bar:
        return _solve_steps(dataset, options, model, bar)


def _held_by_default(problem: Problem, dataset: Dataset, options: SolveOptions, rank: RankAnalysis) -> tuple[str, ...]:
    """The tied parameters that are free only by default, where the data identify them (the robot file's
    ``free_if_identified``; not when a fixed set or ``--free`` names them)."""
    if options.fixed is not None or dataset.fixed is not None:
        return ()
    tied = set(rank.zero_columns).union(*rank.groups)
    free_if_identified = set(problem.model.free_if_identified)
    if chooses_from_data(problem.dataset.robot, problem.dataset, options):  # a URDF chain's tied-at-nominal set
        free_if_identified.update(data_fixed(problem.dataset, options).tied_at_nominal)
    return tuple(n for n in problem.layout.free
                 if n in free_if_identified and n in tied and n not in options.free)


def _start_away_from_nominal(dataset: Dataset, options: SolveOptions, model: RobotModel | None, problem: Problem,
                             rank0: RankAnalysis, bar: Any) -> CalibrationResult | tuple[gtsam.Values, int, tuple[str, tuple[str, ...]]]:
    """A start tied at the nominal geometry: (start values, LM iterations spent, the ties) away from nominal
    where the data alone have full rank there; else the solve with the default-only free parameters held
    (:func:`_held_by_default`), or the rank-deficient result naming the dependency."""
    names = problem.layout.estimated_names
    # Tied at the nominal geometry (a ball on a joint axis, parallel axes) need not mean tied where
    # the robot really is: solve once with weak priors toward nominal on the tied parameters, and
    # decide the rank from the data alone at that solution.
    away = _away_from_nominal(dataset, options, model, problem, rank0, bar)
    if away is not None and away[2].full_rank and away[2].condition_number <= AWAY_CONDITION_LIMIT:
        return away[0], away[1], (rank0.describe(), rank0.non_identifiable)
    if away is None:  # no robot parameter in the groups to put a weak prior on: nothing was tried
        detail = ""
    elif not away[2].full_rank:
        detail = "; tried away from nominal (weak priors toward nominal): the data alone are rank-deficient there too"
    else:
        detail = (f"; tried away from nominal (weak priors toward nominal): its scaled condition number there "
                  f"is {away[2].condition_number:.3g}, above {AWAY_CONDITION_LIMIT:.0e}")
    defaults = _held_by_default(problem, dataset, options, rank0)
    if defaults:  # free only where identified: hold them at nominal, say why, and solve again
        return _solve_steps(dataset, replace(options, fix=tuple(options.fix) + defaults), model, bar,
                            held=(defaults, rank0.describe() + detail), spent=0 if away is None else away[1])
    initial_error = problem.error(problem.initial)  # GTSAM's (robust) cost at the start
    return _result(
        problem, problem.initial, status="rank-deficient",
        message=_rank_message(rank0, "at the start", detail),
        iterations=0, initial_error=initial_error, covariance=np.full((len(names), len(names)), np.nan), scale=1.0,
        final_step=float("nan"), rank=rank0, final_error=initial_error,
    )


class _Fit(NamedTuple):
    """Where a solve stands: its problem, values, optimizer, LM iterations spent and GTSAM's error."""

    problem: Problem
    values: gtsam.Values
    lm: "LMRun | None"
    iterations: int
    final_error: float


def _refit(dataset: Dataset, options: SolveOptions, model: RobotModel | None, state: _Fit, budget: int, bar: Any) -> _Fit:
    """The problem rebuilt with ``options`` and LM carried on from ``state``'s values."""
    problem = build_problem(dataset, options, model)
    lm = LMRun(problem, state.values, bar)
    iterations = state.iterations + lm.run(budget - state.iterations)
    return _Fit(problem, lm.values, lm, iterations, lm.error)


def _rescale_noise(dataset: Dataset, options: SolveOptions, model: RobotModel | None, state: _Fit, budget: int,
                   bar: Any, seating: bool = False) -> _Fit:
    """The robust threshold is in per-pose sigmas: when the data scatter far more than the joint noise
    predicts (real data: unmodelled errors), the threshold would cut into the good poses. Estimate the
    scale robustly and solve again with it."""
    for _ in range(MAX_SCALE_PASSES):
        problem = state.problem
        rows = problem.sphere_index.size if seating else problem.n_pose_rows  # sockets: the seating's job
        scale_estimate = robust_scale(problem.whitened_jacobian(state.values)[1][:rows])
        if scale_estimate < NOISE_SCALE_TRIGGER or state.iterations >= budget:
            break
        factor = scale_estimate * problem.options.noise_scale if problem.options.noise_scale else scale_estimate
        state = _refit(dataset, replace(options, noise_scale=factor), model, state, budget, bar)
    return state


def _seating_at(problem: Problem, values: gtsam.Values) -> tuple[float, float]:
    """(seating error, std), m, at which the inlier reduced chi-square of the socket rows at ``values`` is 1.

    In the units of the covariance: the seating term of ``socket_sigma`` is scaled by the noise scale."""
    return estimate_seating(problem.point_batch.residuals(values), problem.socket_joint_cov_at(values),
                            len(problem.layout.estimated_names), inlier_reduced_chi2)


def _fit_seating(dataset: Dataset, options: SolveOptions, model: RobotModel | None, state: _Fit, budget: int,
                 bar: Any) -> _Fit:
    """Estimate the socket seating error (:mod:`graphcal.estimation.seating`) and solve again with it, until it
    moves by less than 1 %; the result says it with its std, or that the iteration budget ran out first."""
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
        state = _refit(dataset, replace(state.problem.options, socket_sigma=new / scale), model, state, budget, bar)
        seat, refits = new, refits + 1
    else:
        estimated = True  # the passes ran out with the last estimate in use
    if estimated:
        state.problem.descriptions["seating"] = (
            f"{seat * 1e6:.1f} um +/- {std * 1e6:.2g} um per axis, estimated (inlier reduced chi-square 1)"
            if np.isfinite(std) else f"{seat * 1e6:.1f} um per axis, estimated (inlier reduced chi-square 1; no std)")
        state.problem.seating_std = std
    else:
        state.problem.descriptions["seating"] = (
            f"{seat * 1e6:.1f} um per axis, " + ("an estimate not yet converged" if refits else "the starting value")
            + ": the iteration budget (--max-iterations) ran out before the seating error was estimated")
    return state


def _solve_steps(dataset: Dataset, options: SolveOptions, model: RobotModel | None, bar: Any,
                 held: tuple[tuple[str, ...], str] | None = None, spent: int = 0) -> CalibrationResult:
    """:func:`_solve_once`, its LM iterations counted on ``bar`` (:func:`graphcal.progress.progress`).

    ``held``: (parameters, why) held at nominal by a first attempt (see :func:`_held_by_default`) and
    ``spent`` the LM iterations that attempt used (they count against ``options.max_iterations``).
    """
    problem = build_problem(dataset, options, model)
    names = problem.layout.estimated_names
    nan_cov = np.full((len(names), len(names)), np.nan)

    n_rows = problem.n_data_rows  # weak priors are not data
    if n_rows <= len(names):
        raise SolveError(f"{dataset.path}: {n_rows} residual rows for {len(names)} unknowns; record more poses "
                         "(or fix more parameters)")
    # identifiability: the data alone (the rows are not kept: 32 MB at 200,000 poses)
    rank0 = analyse_rank(problem.whitened_jacobian(problem.initial, weak=False)[0], names, options.rank_tolerance)
    start, iterations, tied = problem.initial, spent, None
    if not rank0.full_rank:
        begun = _start_away_from_nominal(dataset, options, model, problem, rank0, bar)
        if isinstance(begun, CalibrationResult):
            return begun
        start, iterations, tied = begun

    budget = options.max_iterations
    seating = options.socket_sigma is None and problem.socket_joint_cov is not None and options.noise != "isotropic"
    # the noise scale from the sphere poses when the seating error takes up the socket poses' excess
    rescale = (options.noise_scale is None and options.robust != "none"
               and not (seating and problem.sphere_index.size == 0))
    # When the noise scale or the seating error is to be estimated, the first LM only scouts
    # (SCOUT_ITERATIONS): its residuals are enough to estimate them, and converging fully at a wrong
    # scale is wasted work. The restart loop below carries LM on to convergence when no rescale is needed.
    remaining = budget - iterations  # a solve away from nominal has spent some of the budget
    initial_error = problem.error(problem.initial)  # at the nominal start, as for any solve
    lm, stepped = None, 0
    if remaining > 0:
        begin, stepped = (gauss_newton_start(problem, start, initial_error if start is problem.initial else None)
                          if remaining > 1 else (start, 0))
        if stepped and bar is not None and not bar.disable:
            bar.update(1)
        lm = LMRun(problem, begin, bar)
        iterations += stepped + lm.run(min(remaining, SCOUT_ITERATIONS) - stepped if rescale or seating
                                       else remaining - stepped)
        values, final_error = lm.values, lm.error
    else:  # the budget went on a first attempt (away from nominal)
        values = start
        final_error = problem.error(start)
    state = _Fit(problem, values, lm, iterations, final_error)
    if rescale:
        state = _rescale_noise(dataset, options, model, state, budget, bar, seating)
    if seating:
        state = _fit_seating(dataset, options, model, state, budget, bar)
    problem, values, lm, iterations, final_error = state
    if tied:  # the problem may have been rebuilt with a new noise scale: say it on the one that stands
        problem.descriptions["tied_at_nominal"] = tied[0]
        problem.descriptions["identified_away"] = ", ".join(tied[1])
    if stepped:  # the report says which iteration was not GTSAM's
        problem.descriptions["gauss_newton_start"] = "one of them a Gauss-Newton step that began the main run"
    if held:
        problem.descriptions["held_at_nominal"] = ", ".join(held[0])
        problem.descriptions["held_because"] = held[1]

    # The scout run carries on to convergence (the same optimizer); LM can also stop on its
    # relative-decrease rule while a real step remains (flat, poorly conditioned valleys): restart it
    # (fresh lambda) while the Gauss-Newton step is large.
    for _ in range(MAX_RESTARTS):
        jac, res = problem.whitened_jacobian(values, robust=True)
        if step_in_std(jac, res) <= STEP_TOLERANCE or iterations >= budget:
            break
        if lm is None or lm.converged:
            lm = LMRun(problem, values, bar)
        iterations += lm.run(budget - iterations)
        values, final_error = lm.values, lm.error

    rank = analyse_rank(problem.whitened_jacobian(values, robust=True, weak=False)[0], names, options.rank_tolerance)
    jac, res = problem.whitened_jacobian(values, robust=True)
    if not rank.full_rank:
        return _result(
            problem, values, status="rank-deficient", message=_rank_message(rank, "at the solution"),
            iterations=iterations, initial_error=initial_error, covariance=nan_cov, scale=1.0,
            final_step=float("nan"), rank=rank, final_error=final_error,
        )
    try:
        covariance = _covariance(problem, values)
    except RuntimeError as exc:  # gtsam's IndeterminantLinearSystemException
        return _result(
            problem, values, status="rank-deficient",
            message=f"gtsam.Marginals failed ({str(exc).splitlines()[0]}): {rank.describe() or 'ill-conditioned'}",
            iterations=iterations, initial_error=initial_error, covariance=nan_cov, scale=1.0,
            final_step=float("nan"), rank=rank, final_error=final_error,
        )

    # Convergence check independent of LM's own stopping rule: the remaining
    # Gauss-Newton step, in units of each quantity's standard deviation.
    step = gauss_newton_step(jac, res)
    final_step = float(np.max(np.abs(step) / np.sqrt(np.diag(covariance)))) if step is not None else float("inf")

    plain = problem.whitened_jacobian(values, weak=False)[1]  # the data's residuals (and the user's priors)
    if options.robust == "none":
        red = float(np.sum(plain**2)) / max(plain.size - len(names), 1)
        basis = "reduced chi-square"
    else:  # outliers must not inflate the scale: use the inliers
        red = inlier_reduced_chi2(plain[: problem.n_pose_rows], len(names))
        basis = "inlier reduced chi-square"
    mode = options.covariance_scale
    scale = red if (mode == "always" or (mode == "auto" and red > 1.0)) and np.isfinite(red) else 1.0
    problem.descriptions["covariance_basis"] = f"{basis} {red:.4g}"

    if iterations >= budget:
        status, message = "max-iterations", f"stopped at the limit of {budget} LM iterations (--max-iterations)"
    elif final_step > STEP_TOLERANCE:
        status, message = "stalled", (
            f"LM stopped but a Gauss-Newton step of {final_step:.2g} std remains; "
            "the start may be too far from the solution"
        )
    else:
        status, message = "converged", f"converged in {iterations} iterations"
    return _result(
        problem, values, status=status, message=message, iterations=iterations,
        initial_error=initial_error, covariance=covariance * scale, scale=scale,
        final_step=final_step, rank=rank, final_error=final_error,
    )
