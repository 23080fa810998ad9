"""The factor graph of a decided set-up (:class:`~graphcal.estimation.setup.Setup`): :func:`build`.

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
sigma is given. :func:`build` decides nothing: the set-up says all of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import gtsam
import numpy as np

from factors.distance import component_prior_factor, distance_factor, distance_residual
from factors.point import PointBatch
from factors.sphere import SphereBatch
from graphcal.data.dataset import Dataset
from graphcal.estimation.chain import Chain
from graphcal.estimation.layout import Layout, fixture_names
from graphcal.estimation.newton import gauss_newton
from graphcal.estimation.noise import (
    joint_variances,
    robust_loss,
    robust_weights,
    socket_covariances,
    sphere_sigmas,
    unit_noise,
)
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.outliers import equivalent_threshold
from graphcal.estimation.positioner import (
    CarriedFixtures,
    robot_part,
    socket_noise_with_positioner,
    sphere_noise_with_positioner,
)
from graphcal.estimation.setup import Setup
from graphcal.robot.model import RobotModel
from graphcal.robot.positioner import Positioner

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



@dataclass(eq=False)
class Problem:
    """A built identification problem: the graph, its initial values, and what they mean (its :attr:`setup`)."""

    setup: Setup
    graph: gtsam.NonlinearFactorGraph
    initial: gtsam.Values
    batch: SphereBatch | None
    #: per pose, the residual std (m) at the start (:meth:`sigmas_at` for another point)
    sigmas: np.ndarray
    extra_rows: tuple[ExtraRow, ...] = ()
    point_batch: PointBatch | None = None
    sphere_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    socket_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    rod_value: float = 0.0
    #: the socket poses' ball covariance without the seating term, (n_socket, 3, 3) m^2 (None: no socket poses)
    socket_joint_cov: np.ndarray | None = None
    #: ((robust, state bytes), (jacobian, residual)) of the last :meth:`whitened_jacobian` call (54 MB at
    #: 200,000 poses), or None
    _whitened: tuple | None = field(default=None, repr=False)
    #: the Gauss-Newton answer (:meth:`newton`) for the rows of :attr:`_whitened`, or None
    _newton: tuple | None = field(default=None, repr=False)

    @property
    def dataset(self) -> Dataset:
        """The poses fitted (the excluded rows left out)."""
        return self.setup.dataset

    @property
    def model(self) -> RobotModel:
        return self.setup.model

    @property
    def options(self) -> SolveOptions:
        return self.setup.options

    @property
    def layout(self) -> Layout:
        return self.setup.layout

    @property
    def excluded_rows(self) -> tuple[int, ...]:
        return self.setup.excluded_rows

    @property
    def descriptions(self) -> dict[str, str]:
        """The set-up in words (:meth:`Setup.descriptions`)."""
        return self.setup.descriptions()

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
        return self.model.with_parameters(dict(zip(self.layout.free, theta.tolist(), strict=True)))

    def positioner_at(self, values: gtsam.Values) -> Positioner | None:
        """The positioner with its free parameters taken from ``values`` (None: the dataset has none)."""
        pos = self.dataset.positioner
        if pos is None or not self.layout.positioner:
            return pos
        start = self.layout.n_robot_theta
        theta = values.atVector(STATE_KEY)[start : start + len(self.layout.positioner)]
        return pos.with_parameters(dict(zip(self.layout.positioner, theta.tolist(), strict=True)))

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
            self._whitened = self._newton = None  # the old arrays go before the new ones are made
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
        k = np.full(self.n_poses, o.robust_threshold)
        k[self.socket_index] = equivalent_threshold(o.robust_threshold, 3)
        loss = robust_loss(self.pose_residuals(values)[1], o.robust, k)
        return float(np.sum(loss) + 0.5 * np.sum(self._extra_rows(values)[1] ** 2))

    def forget_whitened(self) -> None:
        """Drop :meth:`whitened_jacobian`'s memo (LM's linear system is about to need the memory)."""
        self._whitened = self._newton = None

    def newton(self, values: gtsam.Values, robust: bool = True) -> tuple[np.ndarray, np.ndarray] | None:
        """:func:`~graphcal.estimation.newton.gauss_newton` of :meth:`whitened_jacobian` at ``values`` (every row),
        computed once per point: the solve asks for the step at its final values three times (LM's step check,
        the restart check, the final step). None when the rows are singular."""
        jac, res = self.whitened_jacobian(values, robust)
        if self._newton is None or self._newton[0] is not self._whitened:
            self._newton = (self._whitened, gauss_newton(jac, res))
        return self._newton[1]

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
                wt = np.sqrt(robust_weights(np.linalg.norm(r3, axis=1), o.robust,
                                            equivalent_threshold(o.robust_threshold, 3)))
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


def _initial_values(layout: Layout, theta0: np.ndarray, start: Mapping[int, np.ndarray], rod0: float) -> gtsam.Values:
    """The starting state: theta, every fixture centre (m), the rod length (m) when it is a variable."""
    x0 = np.concatenate([np.asarray(theta0, dtype=float),
                         *(np.asarray(start[fid], dtype=float) for fid in layout.fixture_ids),
                         [rod0] if layout.rod_free else []])
    initial = gtsam.Values()
    initial.insert(STATE_KEY, x0)
    return initial


def _add_measurement_priors(graph: gtsam.NonlinearFactorGraph, setup: Setup) -> list[ExtraRow]:
    """Rod prior, fixture distances, parameter and spring priors, then the weak priors toward nominal
    (the set-up's :attr:`~Setup.priors`, in order); returns their rows."""
    dataset, layout = setup.dataset, setup.layout
    extra: list[ExtraRow] = []
    n = layout.n_state
    rod_sigma = setup.rod.sigma
    if rod_sigma is not None:
        graph.add(component_prior_factor(STATE_KEY, layout.column("rod_length"), n, dataset.rod_length,
                                         gtsam.noiseModel.Isotropic.Sigma(1, rod_sigma)))
        extra.append(ExtraRow("rod", dataset.rod_length, rod_sigma))
    for fd in dataset.fixture_distances:
        a, b = fd.between
        graph.add(distance_factor(STATE_KEY, layout.centre_column(a), layout.centre_column(b), n, fd.distance,
                                  gtsam.noiseModel.Isotropic.Sigma(1, fd.sigma)))
        extra.append(ExtraRow("distance", fd.distance, fd.sigma, a=a, b=b))
    for prior in setup.priors:
        graph.add(component_prior_factor(STATE_KEY, layout.column(prior.name), n, prior.value,
                                         gtsam.noiseModel.Isotropic.Sigma(1, prior.sigma)))
        extra.append(ExtraRow("weak" if prior.kind == "weak" else "parameter", prior.value, prior.sigma,
                              name=prior.name))
    return extra


def build(setup: Setup, centres: Mapping[int, Sequence[float]] | None = None) -> Problem:
    """Build the factor graph of ``setup``: one factor per pose of its dataset, plus its priors.

    Poses on ``sphere`` fixtures get a sphere factor (1 row), poses on
    ``socket`` fixtures a point factor (3 rows). The set-up's model is the
    starting model; its fixed parameters are the constants of the factors.
    ``centres`` (fixture id -> m) override the starting fixture guesses;
    priors stay on the dataset's measured values.
    """
    dataset, model, options, layout = setup.dataset, setup.model, setup.options, setup.layout
    kinds = {f.id: f.kind for f in dataset.fixtures}
    sphere_index, socket_index = np.flatnonzero(~setup.on_socket), np.flatnonzero(setup.on_socket)
    free, springs = layout.free, list(setup.springs)
    rod0 = setup.rod.value

    pos = dataset.positioner
    theta0 = np.concatenate([model.parameter_vector(free),
                             np.asarray(dataset.dynamics.spring_constant)[springs] if springs else [],
                             pos.parameter_vector(layout.positioner) if pos is not None else []])
    n_theta, n_robot = len(layout.theta_names), layout.n_robot_theta
    theta_cols = slice(0, len(layout.theta_names)) if layout.theta_names else None
    centre_cols = {fid: layout.centre_column(fid) for fid in dataset.fixture_ids}
    rod_col = layout.column("rod_length") if layout.rod_free else None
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
    if sphere_index.size:
        sigmas[sphere_index] = sphere_sigmas(dataset, model, start, options, var_q, sphere_index)
        chain = Chain(model, dataset, free, springs, sphere_index, second_order=propagated)
        point_model = chain.point_model
        noise_model = chain.sphere_noise(var_q[sphere_index]) if propagated else None
        carried = None
        if pos is not None:
            point_model, noise_model, carried = _carried(point_model, noise_model, pos, layout, n_robot, n_theta,
                                                         dataset, sphere_index)
            var_e = np.square(dataset.positioner_noise) * (options.noise_scale or 1.0) ** 2
            if propagated and np.any(var_e > 0):  # the positioner's encoders' noise in every carried pose's sigma
                noise_model = sphere_noise_with_positioner(chain, carried, var_q[sphere_index],
                                                           np.broadcast_to(var_e, (sphere_index.size, pos.n_joints)),
                                                           n_robot, n_theta)
        batch = SphereBatch(
            point_model=point_model,
            key=STATE_KEY, n_state=layout.n_state, theta_cols=theta_cols, theta_value=theta0,
            centre_cols={f: c for f, c in centre_cols.items() if kinds[f] == "sphere"},
            fixture_of_pose=dataset.fixture_id[sphere_index],
            radius_col=rod_col, radius_value=rod0,
            whiten=1.0 / sigmas[sphere_index],
            noise_model=noise_model,
            fixture_model=carried,
        )
        if carried is not None and propagated:  # the starting stds about the carried centres
            batch.residuals(initial)
            sigmas[sphere_index] = 1.0 / batch.whiten
        for factor in batch.factors(unit_noise(1, options.robust, k)):
            graph.add(factor)
    if socket_index.size:
        covs = socket_covariances(dataset, model, options, var_q, socket_index)
        seat = options.socket_sigma * (options.noise_scale or 1.0) if options.noise != "isotropic" else 0.0
        socket_joint_cov = covs - np.eye(3) * seat**2
        sigmas[socket_index] = np.sqrt(np.trace(covs, axis1=1, axis2=2) / 3.0)
        chain = Chain(model, dataset, free, springs, socket_index, second_order=propagated)
        point_model = chain.point_model
        noise_model = chain.socket_noise(var_q[socket_index], seat**2) if propagated else None
        carried = None
        if pos is not None:
            point_model, noise_model, carried = _carried(point_model, noise_model, pos, layout, n_robot, n_theta,
                                                         dataset, socket_index)
            var_e = np.square(dataset.positioner_noise) * (options.noise_scale or 1.0) ** 2
            if propagated and np.any(var_e > 0):  # the positioner's encoders' noise in every carried socket's
                noise_model = socket_noise_with_positioner(chain, carried, var_q[socket_index],
                                                           np.broadcast_to(var_e, (socket_index.size, pos.n_joints)),
                                                           seat**2, n_robot, n_theta)
        point_batch = PointBatch(
            point_model=point_model,
            key=STATE_KEY, n_state=layout.n_state, theta_cols=theta_cols, theta_value=theta0,
            centre_cols={f: c for f, c in centre_cols.items() if kinds[f] == "socket"},
            fixture_of_pose=dataset.fixture_id[socket_index],
            whiten=np.linalg.inv(np.linalg.cholesky(covs)),  # W^T W = Sigma^-1
            noise_model=noise_model,
            fixture_model=carried,
        )
        # the threshold on a 3-row pose's Mahalanobis norm: the chi quantile of the 1-D threshold's tail
        for factor in point_batch.factors(unit_noise(3, options.robust, equivalent_threshold(k, 3))):
            graph.add(factor)
    return Problem(
        setup=setup,
        graph=graph,
        initial=initial,
        batch=batch,
        sigmas=sigmas,
        extra_rows=tuple(_add_measurement_priors(graph, setup)),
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


def _carried(point_model, noise_model, pos, layout, n_robot: int, n_theta: int, dataset, index: np.ndarray) -> tuple:
    """The robot's point and noise models restricted to its own columns, and the fixture centres the
    positioner carries at the poses ``index``: (point model, noise model or None, CarriedFixtures)."""
    point_model = robot_part(point_model, n_robot, n_theta, 1)
    noise_model = None if noise_model is None else robot_part(noise_model, n_robot, n_theta, 1)
    return point_model, noise_model, CarriedFixtures(pos, layout.positioner, n_robot, n_theta, dataset.e[index],
                                                     dataset.on_positioner[index])
