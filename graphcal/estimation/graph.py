"""Dataset + model + options -> GTSAM factor graph and initial values.

This module owns the GTSAM key and the name <-> column mapping. The graph
has one Vector variable, the state ``x0``, in :attr:`Layout.estimated_names`
order:

- every *free* robot parameter, in the order of :attr:`Layout.free` (named
  ``a1``, ``theta3``, ...; m or rad), then the estimated spring constants;
- each fixture's centre (``fixture<id>_x/_y/_z``), m;
- the rod length (``rod_length``), m, when estimated.

One variable rather than a parameter vector, a Point3 per fixture and a
rod variable: a factor with one key costs GTSAM about half as much per call
as one with three (see :class:`factors.batch.PoseBatch`), and every pose
factor touches the parameters anyway, so the graph loses no sparsity.

Fixed parameters are not variables at all: they are constants of the
factors, held exactly at their nominal values (no prior, so nothing can
pull them, and they cannot bias the free ones). The measured rod length
enters as a prior with its ``rod_length_sigma``, or as a constant when no
sigma is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import gtsam
import numpy as np

from factors.distance import component_prior_factor, distance_factor, distance_residual
from factors.point import PointBatch
from factors.sphere import SphereBatch

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalError, SolveError
from graphcal.estimation.chain import Chain
from graphcal.estimation.noise import (joint_variances, robust_loss, robust_weights, socket_covariances, sphere_sigmas,
                                      unit_noise)
from graphcal.estimation.free_set import ChosenFixed, choose_from_data
from graphcal.estimation.layout import Layout, fixture_names, spring_name
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.priors import WEAK_PRIOR_SIGMA, check_prior, uses_weak_priors, weak_priors
from graphcal.estimation.seating import SEATING_START
from graphcal.robot.model import RobotModel, default_fixed, is_angle

#: the state variable: every estimated quantity, in :attr:`Layout.estimated_names` order
STATE_KEY = gtsam.symbol("x", 0)


@dataclass(frozen=True)
class ExtraRow:
    """A factor other than the sphere factors, mirrored for the numpy Jacobian.

    kind ``"rod"`` (prior on the rod), ``"distance"`` (between fixtures
    ``a`` and ``b``), ``"parameter"`` (prior on free parameter ``name``) or
    ``"weak"`` (a weak prior toward nominal on ``name``,
    :mod:`graphcal.estimation.priors`; these rows come last).
    """

    kind: str
    value: float
    sigma: float
    name: str = ""
    a: int = 0
    b: int = 0


def resolve_fixed(model: RobotModel, dataset: Dataset, options: SolveOptions) -> tuple[str, ...]:
    """The fixed set: override, else ``[identification]``, else default; then +fix -free."""
    for what, names in (("fix", options.fix), ("free", options.free), ("fixed", options.fixed or ())):
        try:
            model.check_names(names)
        except GraphcalError as exc:
            raise SolveError(f"--{what}: {exc}") from None
    if options.fixed is not None:
        base = options.fixed
    elif dataset.fixed is not None:
        base = dataset.fixed
    elif chooses_from_data(model, dataset, options):
        base = data_fixed(dataset, options).fixed
    else:
        base = default_fixed(model)
    prior_names = {p[0] for p in all_priors(dataset, options)}
    for name in prior_names:
        if name in options.fix or (options.fixed is not None and name in options.fixed):
            raise SolveError(f"parameter '{name}' has a prior but is held fixed; free it or drop the prior")
    fixed = [
        n for n in model.parameter_names
        if (n in base or n in options.fix) and n not in options.free and n not in prior_names
    ]
    return tuple(fixed)


def chooses_from_data(model: RobotModel, dataset: Dataset, options: SolveOptions) -> bool:
    """Whether the fixed set is chosen from the data (:mod:`graphcal.estimation.free_set`): a URDF chain
    without a fixed set in its robot file, the dataset or the options."""
    return model.is_urdf and model.fixed_default is None and dataset.fixed is None and options.fixed is None


def data_fixed(dataset: Dataset, options: SolveOptions) -> ChosenFixed:
    """The fixed set :mod:`graphcal.estimation.free_set` chooses from ``dataset`` (a URDF chain's default)."""
    def whitened(at: Dataset, model: RobotModel, opts: SolveOptions) -> tuple[np.ndarray, tuple[str, ...]]:
        problem = build_problem(at, opts, model=model, check_scale=False)
        jac, _ = problem.whitened_jacobian(problem.initial)
        problem.forget_whitened()
        return jac, problem.layout.estimated_names

    return choose_from_data(dataset, options, whitened)


def _compliance_joints(model: RobotModel, dataset: Dataset, options: SolveOptions) -> list[int]:
    """0-based joints whose spring constants are estimated (``options.compliance``)."""
    if not options.compliance:
        return []
    if dataset.dynamics is None or dataset.torques is None:
        raise SolveError(
            f"{dataset.path}: estimating spring constants needs a [dynamics] block and torque columns tau1..tau{model.n_joints}"
        )
    valid = [spring_name(j) for j in range(model.n_joints)]
    for name in options.compliance:
        if name not in valid:
            raise SolveError(f"--compliance: unknown spring constant '{name}' (use {', '.join(valid)})")
    return [j for j in range(model.n_joints) if spring_name(j) in options.compliance]


def all_priors(dataset: Dataset, options: SolveOptions) -> list[tuple[str, float, float]]:
    """``(name, value, sigma)`` of every parameter prior: the dataset's, then the options'; each checked."""
    priors = [(p.name, p.value, p.sigma) for p in dataset.priors] + list(options.priors)
    for prior in priors:
        check_prior(*prior)
    return priors


def scale_fixed_by(model: RobotModel, dataset: Dataset, layout: "Layout", priors, has_sphere: bool = True) -> list[str]:
    """What fixes the global scale (thesis 3.4); empty when nothing does.

    The sphere constraint is homogeneous in every length (links, fixture
    centres, rod), so some length must be known: the rod, a fixture
    distance, a prior on a non-zero length, or a fixed non-zero length
    other than ``d1`` (which the fixture's height absorbs).
    """
    reasons = []
    if has_sphere and (not layout.rod_free or (dataset.rod_length_known and dataset.rod_length_sigma is not None)):
        reasons.append("the rod length")
    if dataset.fixture_distances:
        reasons.append("fixture distance(s)")
    for name, value, _ in priors:
        if not is_angle(name) and abs(value) > 0:
            reasons.append(f"the prior on {name}")
    for name in layout.fixed:
        if name != "d1" and not is_angle(name) and abs(model.value(name)) > 1e-9:
            reasons.append(f"fixed {name}")
    return reasons


@dataclass(eq=False)
class Problem:
    """A built identification problem: the graph, its initial values, and what they mean."""

    dataset: Dataset
    model: RobotModel
    options: SolveOptions
    layout: Layout
    graph: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    batch: SphereBatch | None
    #: per pose, the residual std (m) at the start (:meth:`sigmas_at` for another point)
    sigmas: np.ndarray
    extra_rows: tuple[ExtraRow, ...] = ()
    excluded_rows: tuple[int, ...] = ()
    descriptions: dict[str, str] = field(default_factory=dict)
    point_batch: PointBatch | None = None
    sphere_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    socket_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    rod_value: float = 0.0
    #: the socket poses' ball covariance without the seating term, (n_socket, 3, 3) m^2 (None: no socket poses)
    socket_joint_cov: np.ndarray | None = None
    #: the std (m) of an estimated seating error (graphcal.estimation.solve); None when it was given
    seating_std: float | None = None
    #: ((robust, state bytes), (jacobian, residual)) of the last :meth:`whitened_jacobian` call (54 MB at
    #: 200,000 poses), or None
    _whitened: tuple | None = field(default=None, repr=False)

    @property
    def n_poses(self) -> int:
        return self.dataset.n_poses

    @property
    def n_weak_rows(self) -> int:
        """Rows of the weak priors toward nominal (the last rows of :meth:`whitened_jacobian`)."""
        return sum(row.kind == "weak" for row in self.extra_rows)

    @property
    def prior_sigma(self) -> dict[str, float]:
        """Std (m or rad) of every parameter prior, the user's and the weak ones, by name."""
        return {row.name: row.sigma for row in self.extra_rows if row.kind in ("parameter", "weak")}

    @property
    def n_pose_rows(self) -> int:
        """Rows of the pose factors: 1 per sphere pose, 3 per socket pose."""
        return int(self.sphere_index.size + 3 * self.socket_index.size)

    @property
    def n_data_rows(self) -> int:
        """Rows of the data and the user's priors: every row but the weak priors'."""
        return self.n_pose_rows + len(self.extra_rows) - self.n_weak_rows

    def pose_residuals(self, values: gtsam.Values) -> tuple[np.ndarray, np.ndarray]:
        """Per pose, in dataset order: residual (m) and whitened size z.

        Sphere poses: the signed radial residual and residual / sigma. Socket
        poses: the distance of the ball from the socket centre and its
        Mahalanobis norm under the 3x3 covariance.
        """
        residual = np.zeros(self.n_poses)
        z = np.zeros(self.n_poses)
        if self.batch is not None:
            residual[self.sphere_index] = self.batch.residuals(values)[:, 0]
            z[self.sphere_index] = self.batch.whitened_residuals(values)[:, 0]
        if self.point_batch is not None:
            residual[self.socket_index] = np.linalg.norm(self.point_batch.residuals(values), axis=1)
            z[self.socket_index] = np.linalg.norm(self.point_batch.whitened_residuals(values), axis=1)
        return residual, z

    def sigmas_at(self, values: gtsam.Values) -> np.ndarray:
        """Per pose, in dataset order, the residual std (m) at ``values`` (:attr:`sigmas` at the start):
        sphere poses' ``1 / w``, socket poses' rms per axis of the 3x3 covariance."""
        sigmas = np.array(self.sigmas)
        if self.batch is not None:
            self.batch.residuals(values)  # the whitening of this point
            sigmas[self.sphere_index] = 1.0 / self.batch.whiten
        if self.point_batch is not None:
            cov = self._socket_cov_at(values)
            sigmas[self.socket_index] = np.sqrt(np.trace(cov, axis1=1, axis2=2) / 3.0)
        return sigmas

    def _socket_cov_at(self, values: gtsam.Values) -> np.ndarray:
        """The socket poses' ball covariance (n_socket, 3, 3) m^2 at ``values``, seating term included:
        ``(W^T W)^-1`` of the whitening the batch used there."""
        self.point_batch.residuals(values)  # the whitening of this point
        w = self.point_batch.whiten
        return np.linalg.inv(np.einsum("nki,nkj->nij", w, w))

    def socket_joint_cov_at(self, values: gtsam.Values) -> np.ndarray:
        """:attr:`socket_joint_cov` at ``values``: the socket poses' ball covariance without the seating term,
        (n_socket, 3, 3) m^2, from the whitening there."""
        if self.point_batch.noise_model is None:
            return self.socket_joint_cov
        seat = self.options.socket_sigma * (self.options.noise_scale or 1.0)
        return self._socket_cov_at(values) - np.eye(3) * seat**2

    def model_at(self, values: gtsam.Values) -> RobotModel:
        """The robot model with the free parameters taken from ``values``."""
        if not self.layout.free:
            return self.model
        theta = values.atVector(STATE_KEY)[: len(self.layout.free)]
        return self.model.with_parameters(dict(zip(self.layout.free, theta.tolist())))

    def rod_at(self, values: gtsam.Values) -> float:
        """Rod length (m) at ``values``."""
        return float(values.atVector(STATE_KEY)[-1]) if self.layout.rod_free else self.rod_value

    def vector_at(self, values: gtsam.Values) -> np.ndarray:
        """All estimated quantities as one vector in :attr:`Layout.estimated_names` order (the state)."""
        return np.array(values.atVector(STATE_KEY), dtype=float)

    def whitened_jacobian(self, values: gtsam.Values, robust: bool = False, weak: bool = True
                          ) -> tuple[np.ndarray, np.ndarray]:
        """Whitened Jacobian and residual at ``values`` (see :meth:`_whitened_jacobian`), computed once per point.

        The solve asks for the same point several times (rank check, step
        check, covariance scale, result); the arrays are read-only. ``weak``
        False leaves out the weak priors' rows: the data (and the user's
        priors) alone, which is what decides identifiability.
        """
        if not weak and self.n_weak_rows:
            jac, res = self.whitened_jacobian(values, robust)
            return jac[: -self.n_weak_rows], res[: -self.n_weak_rows]
        robust = robust and self.options.robust != "none"  # without an M-estimator the rows are the same
        key = (robust, self.vector_at(values).tobytes())
        if self._whitened is None or self._whitened[0] != key:
            self._whitened = None  # the old arrays go before the new ones are made
            jac, res = self._whitened_jacobian(values, robust)
            jac.flags.writeable = False
            res.flags.writeable = False
            self._whitened = (key, (jac, res))
        return self._whitened[1]

    def error(self, values: gtsam.Values) -> float:
        """GTSAM's graph error at ``values`` (``graph.error``), from the batch evaluation the factors use:
        no pass over the factors. Each pose's whitened size (:meth:`pose_residuals`) under the M-estimator,
        the other factors' ``r^2 / 2``."""
        o = self.options
        loss = robust_loss(self.pose_residuals(values)[1], o.robust, o.robust_threshold)
        return float(np.sum(loss) + 0.5 * np.sum(self._extra_rows(values)[1] ** 2))

    def forget_whitened(self) -> None:
        """Drop :meth:`whitened_jacobian`'s memo (LM's linear system is about to need the memory)."""
        self._whitened = None

    def _whitened_jacobian(self, values: gtsam.Values, robust: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Whitened Jacobian and residual; rows: sphere poses, socket poses (3 each), then the
        other factors; columns: estimated names.

        Built with numpy from the same batch evaluations the factors use. With
        ``robust`` the pose rows carry the square root of the M-estimator's
        IRLS weight at ``values`` (on the Mahalanobis norm for socket poses),
        as GTSAM's linearisation does.
        """
        names = self.layout.estimated_names
        ns, npt = self.sphere_index.size, self.socket_index.size
        m = len(self.extra_rows)
        n_rows = ns + 3 * npt
        jac = np.zeros((n_rows + m, len(names)))
        res = np.zeros(n_rows + m)
        o = self.options
        if self.batch is not None:  # the factors' own whitened rows (factors.batch.PoseBatch.state_rows)
            r, rows = self.batch.state_rows(values)
            wt = np.sqrt(robust_weights(r[:, 0], o.robust, o.robust_threshold)) if robust else np.ones(ns)
            np.multiply(rows[:, 0, :], wt[:, None], out=jac[:ns])  # no N x P temporary
            np.multiply(r[:, 0], wt, out=res[:ns])
        if self.point_batch is not None:
            r3, rows3 = self.point_batch.state_rows(values)
            if robust:  # the IRLS weight of the Mahalanobis norm scales all three rows of a pose
                wt = np.sqrt(robust_weights(np.linalg.norm(r3, axis=1), o.robust, o.robust_threshold))
                r3, rows3 = r3 * wt[:, None], rows3 * wt[:, None, None]
            jac[ns:n_rows] = rows3.reshape(3 * npt, len(names))
            res[ns:n_rows] = r3.reshape(-1)
        jac[n_rows:], res[n_rows:] = self._extra_rows(values)
        return jac, res

    def _extra_rows(self, values: gtsam.Values) -> tuple[np.ndarray, np.ndarray]:
        """Whitened Jacobian (m, P) and residual (m,) of the factors other than the poses' (:attr:`extra_rows`)."""
        col = {n: i for i, n in enumerate(self.layout.estimated_names)}
        jac, res = np.zeros((len(self.extra_rows), len(col))), np.zeros(len(self.extra_rows))
        x = values.atVector(STATE_KEY)
        for i, row in enumerate(self.extra_rows):
            if row.kind == "rod":
                jac[i, col["rod_length"]] = 1.0 / row.sigma
                res[i] = (self.rod_at(values) - row.value) / row.sigma
            elif row.kind in ("parameter", "weak"):
                jac[i, col[row.name]] = 1.0 / row.sigma
                res[i] = (x[col[row.name]] - row.value) / row.sigma
            else:
                ca, cb = col[fixture_names(row.a)[0]], col[fixture_names(row.b)[0]]
                r, u = distance_residual(x[ca : ca + 3], x[cb : cb + 3], row.value)
                jac[i, ca : ca + 3] = u / row.sigma
                jac[i, cb : cb + 3] = -u / row.sigma
                res[i] = r / row.sigma
        return jac, res


def _without_excluded_rows(dataset: Dataset, options: SolveOptions) -> tuple[Dataset, tuple[int, ...]]:
    """The dataset without ``options.exclude_rows`` (poses.csv rows), and the rows left out."""
    if not options.exclude_rows:
        return dataset, ()
    unknown = sorted(set(options.exclude_rows) - set(dataset.rows.tolist()))
    if unknown:
        raise SolveError(f"{dataset.path}: cannot exclude row(s) {unknown}: poses.csv has no such row")
    keep = ~np.isin(dataset.rows, options.exclude_rows)
    return dataset.subset(keep), tuple(int(r) for r in dataset.rows[~keep])


def _rod_state(dataset: Dataset, options: SolveOptions, has_sphere: bool) -> tuple[bool, float | None]:
    """Whether the rod length is a variable, and the sigma (m) of its prior (None: no prior)."""
    rod_sigma = dataset.rod_length_sigma if dataset.rod_length_known and options.rod == "auto" and has_sphere else None
    if not has_sphere:
        return False, rod_sigma
    if options.rod == "auto":
        return (not dataset.rod_length_known) or rod_sigma is not None, rod_sigma
    return options.rod == "free", rod_sigma


def _refuse_scale_free(dataset: Dataset, has_sphere: bool) -> SolveError:
    return SolveError(
        f"{dataset.path}: nothing fixes the scale: "
        + ("the rod length is unknown and " if has_sphere else "")
        + "the constraints are unchanged when every length grows together (thesis 3.4); fix it one of "
        "three ways: (1) measure the rod (rod_length_known = true, with rod_length_sigma), "
        "(2) measure the distance between two fixture positions ([[fixture_distance]]), or "
        "(3) give a known link length ([[parameter_prior]] name = \"a2\", value, sigma; or --prior a2=VALUE:SIGMA)"
    )


def _initial_values(layout: Layout, theta0: np.ndarray, start: Mapping[int, np.ndarray], rod0: float) -> gtsam.Values:
    """The starting state: theta, every fixture centre (m), the rod length (m) when it is a variable."""
    x0 = np.concatenate([np.asarray(theta0, dtype=float), *(np.asarray(start[fid], dtype=float) for fid in layout.fixture_ids),
                         [rod0] if layout.rod_free else []])
    initial = gtsam.Values()
    initial.insert(STATE_KEY, x0)
    return initial


def _add_measurement_priors(
    graph: gtsam.NonlinearFactorGraph,
    dataset: Dataset,
    layout: Layout,
    options: SolveOptions,
    priors: list[tuple[str, float, float]],
    springs: list[int],
    rod_sigma: float | None,
) -> tuple[list[ExtraRow], list[tuple[str, float, float]]]:
    """Rod prior, fixture distances, parameter and spring priors, then the weak priors toward nominal
    (``options.weak_priors``); returns their rows and the parameter priors (not the weak ones)."""
    extra: list[ExtraRow] = []
    n = layout.n_state
    if rod_sigma is not None:
        graph.add(component_prior_factor(STATE_KEY, layout.column("rod_length"), n, dataset.rod_length,
                                         gtsam.noiseModel.Isotropic.Sigma(1, rod_sigma)))
        extra.append(ExtraRow("rod", dataset.rod_length, rod_sigma))
    for fd in dataset.fixture_distances:
        a, b = fd.between
        graph.add(distance_factor(STATE_KEY, layout.centre_column(a), layout.centre_column(b), n, fd.distance,
                                  gtsam.noiseModel.Isotropic.Sigma(1, fd.sigma)))
        extra.append(ExtraRow("distance", fd.distance, fd.sigma, a=a, b=b))
    if springs:
        sk = dataset.dynamics.spring_constant_sigma
        priors = priors + [(spring_name(j), dataset.dynamics.spring_constant[j], sk[j]) for j in springs if sk[j] > 0]
    weak = (weak_priors(dataset.robot, layout.free, [p[0] for p in priors])
            if uses_weak_priors(dataset.robot, options.weak_priors) else [])
    for kind, entries in (("parameter", priors), ("weak", weak)):
        for name, value, sigma in entries:
            graph.add(component_prior_factor(STATE_KEY, layout.column(name), n, value,
                                             gtsam.noiseModel.Isotropic.Sigma(1, sigma)))
            extra.append(ExtraRow(kind, value, sigma, name=name))
    return extra, priors


def _descriptions(
    dataset: Dataset, model: RobotModel, options: SolveOptions, layout: Layout, priors: list[tuple[str, float, float]],
    excluded: tuple[int, ...], has_sphere: bool, has_socket: bool, rod_sigma: float | None, rod0: float,
) -> dict[str, str]:
    """How each part of the problem was set up, in words, for the report."""
    k = options.robust_threshold
    return {
        "robust": (
            "none (plain least squares)" if options.robust == "none"
            else f"{options.robust.capitalize()} M-estimator, threshold {k:g} per-pose sigma"
        ),
        "scale": ", ".join(scale_fixed_by(model, dataset, layout, all_priors(dataset, options), has_sphere)) or "nothing",
        "priors": "; ".join(f"{n} = {v:.9g} +/- {s:.3g}" for n, v, s in priors) or "none",
        "weak_priors": (
            f"toward nominal on the free robot parameters without a prior: lengths +/- "
            f"{WEAK_PRIOR_SIGMA['length'] * 1e3:g} mm, angles +/- {WEAK_PRIOR_SIGMA['angle'] * 1e3:g} mrad; "
            "not used to judge identifiability"
            if uses_weak_priors(dataset.robot, options.weak_priors)
            else "none (a URDF chain: weak priors on its redundant origin parameters cost held-out accuracy)"
            if options.weak_priors
            else "none (weak_priors off)"
        ),
        "excluded": ", ".join(map(str, excluded)) or "none",
        "fixed": "constants of the factors (not graph variables), held exactly at nominal; no prior",
        "noise": (
            f"isotropic, {options.isotropic_sigma:.3g} m per pose (user's choice)"
            if options.noise == "isotropic"
            else "per pose, joint noise propagated through the joint Jacobian at the current parameters"
            + (" incl. stiffness-correction variance" if dataset.dynamics is not None else "")
            + (f"; socket poses: full 3x3 covariance plus {options.socket_sigma * (options.noise_scale or 1.0) * 1e6:.0f}"
               " um seating error per axis"
               if has_socket else "")
            + (f"; scaled by {options.noise_scale:.4g} from the data (robust scale of the whitened residuals)"
               if options.noise_scale not in (None, 1.0) else "")
        ),
        "rod": (
            "no sphere fixtures (socket poses only)"
            if not has_sphere
            else f"prior {dataset.rod_length:.6f} m +/- {rod_sigma * 1e6:.1f} um (measured)"
            if rod_sigma is not None
            else "estimated, no prior"
            + (" (rod_length_known = false)" if not dataset.rod_length_known else " (user's choice)")
            if layout.rod_free
            else f"held fixed at {rod0:.6f} m"
            + (" (known, no sigma given)" if options.rod == "auto" else " (user's choice)")
        ),
    }


def build_problem(
    dataset: Dataset,
    options: SolveOptions = SolveOptions(),
    model: RobotModel | None = None,
    centres: Mapping[int, Sequence[float]] | None = None,
    rod_length: float | None = None,
    check_scale: bool = True,
) -> Problem:
    """Build the factor graph of ``dataset``: one factor per pose, plus priors.

    Poses on ``sphere`` fixtures get a sphere factor (1 row), poses on
    ``socket`` fixtures a point factor (3 rows). ``model`` is the starting
    model (default the dataset's nominal robot); its fixed parameters are
    the constants of the factors. ``centres`` (fixture id -> m) and
    ``rod_length`` (m) override the starting fixture guesses and rod length;
    priors stay on the dataset's measured values. ``check_scale`` False skips
    the refusal of scale-free problems (for identifiability studies, which
    want to see the scale direction).
    """
    model = dataset.robot if model is None else model
    if options.socket_sigma is None:  # to be estimated (graphcal.estimation.solve): start from the usual level
        options = replace(options, socket_sigma=SEATING_START)
    dataset, excluded = _without_excluded_rows(dataset, options)
    kinds = {f.id: f.kind for f in dataset.fixtures}
    on_socket = np.array([kinds[int(f)] == "socket" for f in dataset.fixture_id], dtype=bool)
    sphere_index, socket_index = np.flatnonzero(~on_socket), np.flatnonzero(on_socket)
    fixed = resolve_fixed(model, dataset, options)
    free = tuple(n for n in model.parameter_names if n not in fixed)
    springs = _compliance_joints(model, dataset, options)
    has_sphere = sphere_index.size > 0
    rod_free, rod_sigma = _rod_state(dataset, options, has_sphere)
    rod0 = dataset.rod_length if rod_length is None else float(rod_length)
    layout = Layout(free=free, fixed=fixed, fixture_ids=dataset.fixture_ids, rod_free=rod_free,
                    compliance=tuple(spring_name(j) for j in springs))
    priors = all_priors(dataset, options)
    if check_scale and not scale_fixed_by(model, dataset, layout, priors, has_sphere):
        raise _refuse_scale_free(dataset, has_sphere)

    theta0 = np.concatenate([model.parameter_vector(free),
                             np.asarray(dataset.dynamics.spring_constant)[springs] if springs else []])
    theta_cols = slice(0, len(layout.theta_names)) if layout.theta_names else None
    centre_cols = {fid: layout.centre_column(fid) for fid in dataset.fixture_ids}
    rod_col = layout.column("rod_length") if rod_free else None
    start = {f.id: np.asarray(f.centre, dtype=float) for f in dataset.fixtures}
    if centres is not None:
        start.update({fid: np.asarray(c, dtype=float) for fid, c in centres.items()})
    initial = _initial_values(layout, theta0, start, rod0)

    # Each pose's noise (the joint noise through its Jacobian at the current parameters,
    # graphcal.estimation.noise) whitens its rows inside the batch; all factors of a batch share one
    # unit noise model (robust when asked for). ``sigmas`` are the stds at the start.
    var_q = joint_variances(dataset, springs) * (options.noise_scale or 1.0) ** 2
    propagated = options.noise != "isotropic"
    sigmas = np.zeros(dataset.n_poses)
    graph = gtsam.NonlinearFactorGraph()
    k = options.robust_threshold
    batch = point_batch = socket_joint_cov = None
    if has_sphere:
        sigmas[sphere_index] = sphere_sigmas(dataset, model, start, options, var_q, sphere_index)
        chain = Chain(model, dataset, free, springs, sphere_index, second_order=propagated)
        batch = SphereBatch(
            point_model=chain.point_model,
            key=STATE_KEY, n_state=layout.n_state, theta_cols=theta_cols, theta_value=theta0,
            centre_cols={f: c for f, c in centre_cols.items() if kinds[f] == "sphere"},
            fixture_of_pose=dataset.fixture_id[sphere_index],
            radius_col=rod_col, radius_value=rod0,
            whiten=1.0 / sigmas[sphere_index],
            noise_model=chain.sphere_noise(var_q[sphere_index]) if propagated else None,
        )
        for factor in batch.factors(unit_noise(1, options.robust, k)):
            graph.add(factor)
    if socket_index.size:
        covs = socket_covariances(dataset, model, options, var_q, socket_index)
        seat = options.socket_sigma * (options.noise_scale or 1.0) if options.noise != "isotropic" else 0.0
        socket_joint_cov = covs - np.eye(3) * seat**2
        sigmas[socket_index] = np.sqrt(np.trace(covs, axis1=1, axis2=2) / 3.0)
        chain = Chain(model, dataset, free, springs, socket_index, second_order=propagated)
        point_batch = PointBatch(
            point_model=chain.point_model,
            key=STATE_KEY, n_state=layout.n_state, theta_cols=theta_cols, theta_value=theta0,
            centre_cols={f: c for f, c in centre_cols.items() if kinds[f] == "socket"},
            fixture_of_pose=dataset.fixture_id[socket_index],
            whiten=np.linalg.inv(np.linalg.cholesky(covs)),  # W^T W = Sigma^-1
            noise_model=chain.socket_noise(var_q[socket_index], seat**2) if propagated else None,
        )
        for factor in point_batch.factors(unit_noise(3, options.robust, k)):
            graph.add(factor)
    extra, priors = _add_measurement_priors(graph, dataset, layout, options, priors, springs, rod_sigma)
    return Problem(
        dataset=dataset,
        model=model,
        options=options,
        layout=layout,
        graph=graph,
        initial=initial,
        batch=batch,
        sigmas=sigmas,
        extra_rows=tuple(extra),
        excluded_rows=excluded,
        descriptions=_descriptions(dataset, model, options, layout, priors, excluded, has_sphere,
                                   point_batch is not None, rod_sigma, rod0)
        | ({"chosen_fixed": data_fixed(dataset, options).describe()}
           if chooses_from_data(dataset.robot, dataset, options) else {}),
        point_batch=point_batch,
        sphere_index=sphere_index,
        socket_index=socket_index,
        rod_value=rod0,
        socket_joint_cov=socket_joint_cov,
    )


def values_from_vector(problem: Problem, x: Sequence[float]) -> gtsam.Values:
    """gtsam.Values from a vector in :attr:`Layout.estimated_names` order."""
    values = gtsam.Values()
    values.insert(STATE_KEY, np.array(x, dtype=float))
    return values
