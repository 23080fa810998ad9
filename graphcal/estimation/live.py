"""The estimate while the robot is still recording: each update costs the new poses, not all of them.

:class:`LiveEstimator` takes the poses as they are recorded (:meth:`LiveEstimator.add`, arrays; it
reads no file). At each update it checks the poses added since the last one (only those) and builds
their factors exactly as the batch solve builds them
(:func:`graphcal.estimation.graph.build_problem`: the same per-pose noise models, the same robust
loss, the same priors, taken once with the first poses, which are solved by Levenberg-Marquardt from
nominal).

Every pose factor is on the one state variable, so an incremental smoother (``gtsam.ISAM2``) would
re-eliminate and relinearise every pose at every update. Here the poses already folded in are kept
as their linearisation instead: one ``gtsam.JacobianFactor`` on the state with the square-root
information ``R`` and ``d`` of their whitened rows (robust weights included; each chunk of poses at
the estimate it was evaluated at), wrapped in a ``gtsam.LinearContainerFactor`` at the estimate it
was last linearised at, so that their cost near the estimate is ``||R dx - d||^2`` plus a constant.
An update evaluates the new poses only: their rows at the estimate (the rows GTSAM's linearisation of
their factors gives, from one vectorised evaluation rather than a call per factor) are folded into
``R`` by GTSAM's QR elimination; then one ``gtsam.GaussNewtonOptimizer`` iteration on the small graph
of that factor and the priors' factors (the batch graph's own) moves the estimate. Gauss-Newton, not
the batch solve's Levenberg-Marquardt: an update takes one step from an estimate already near the
minimum, and the full step is the one the folded rows define. Every pose is relinearised at the
current estimate, as one merged chunk (one vectorised evaluation), when the estimate has moved by more
than ``relinearize_threshold`` of its std since the last such pass, or the poses have grown by
:data:`REFRESH_GROWTH` since then; between passes no old pose is evaluated, so the work of a whole
recording grows linearly with its poses. The marginal stds are those of the ``R`` of GTSAM's QR
elimination of the small graph at the estimate, inverted with numpy: ``gtsam.Marginals`` factors the
information by Cholesky, which GTSAM 4.3 refuses once the condition number of the (equilibrated)
information exceeds ``1 / sqrt(eps)``, as it does while the first few hundred poses leave a parameter
poorly determined. The residual rms and the poses beyond the robust threshold are each chunk's at its
last evaluation.

The live estimate is for watching and stopping early; the result a recording writes when it ends
is the batch solve of the same poses. SI units.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import gtsam
import numpy as np

from graphcal.data.compliance import approach_from_velocities
from graphcal.data.dataset import Dataset, Experiment
from graphcal.errors import DatasetError, GraphcalError, first_line
from graphcal.estimation.graph import STATE_KEY, Problem, build_problem, values_from_vector
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.outliers import equivalent_threshold
from graphcal.estimation.rank import analyse_rank
from graphcal.robot.model import is_angle

#: every pose is relinearised when the poses have grown by this fraction since the last such pass
REFRESH_GROWTH = 0.25
#: rows folded into ``R`` by one QR elimination: GTSAM's QR of a tall block costs more per row than
#: of blocks of this many rows
FOLD_ROWS = 256
#: the smallest diagonal of the column-scaled ``R`` against its largest below which the poses so far
#: do not determine every estimated quantity
RANK_TOLERANCE = 1e-10


class _Undetermined(Exception):
    """The rows so far do not determine every estimated quantity."""


def _joined(parts: list[tuple]) -> tuple:
    """:meth:`LiveEstimator.add`'s arrays of several calls as one (q, fixture ids, torques, velocities,
    positioner readings)."""
    if len(parts) == 1:
        return parts[0]
    columns = [[p[i] for p in parts] for i in range(5)]
    for name, column in zip(("torques", "velocities", "e"), columns[2:], strict=True):
        if any(a is None for a in column) and any(a is not None for a in column):
            raise GraphcalError(f"{name}: given for some of the poses added, not all")
    return tuple(None if c[0] is None else np.concatenate(c) for c in columns)


@dataclass(frozen=True)
class LiveEstimate:
    """One live update: ``names``, ``estimates`` and ``stddev`` (m or rad) of the estimated quantities."""

    n_poses: int
    names: tuple[str, ...]
    estimates: np.ndarray
    stddev: np.ndarray
    residual_rms: float
    outliers: int
    seconds: float
    #: poses per fixture id so far
    per_fixture: dict[int, int] = field(default_factory=dict)

    def worst(self, length: float, angle: float) -> tuple[str, float]:
        """The free parameter of the robot or of a positioner furthest above its target (std / target largest),
        and that ratio."""
        ratios = {n: s / (angle if is_angle(n) else length) for n, s in zip(self.names, self.stddev, strict=True)
                  if not n.startswith("fixture") and n != "rod_length"}
        return max(ratios.items(), key=lambda kv: kv[1]) if ratios else ("", 0.0)

    def identified(self, length: float, angle: float) -> bool:
        """Every free robot (and positioner) parameter's std below its target (``length`` m, ``angle`` rad)."""
        return self.worst(length, angle)[1] < 1.0

    def line(self, length: float | None = None, angle: float | None = None) -> str:
        """A plain progress line (um, mrad)."""
        name, ratio = self.worst(length or 1.0, angle or 1.0)
        k = self.names.index(name) if name else -1
        worst = (f"; worst {name} {self.stddev[k] * (1e3 if is_angle(name) else 1e6):.3g} "
                 f"{'mrad' if is_angle(name) else 'um'}" if name else "")
        target = f" ({ratio:.2f} of its target)" if length is not None and name else ""
        return (f"live: {self.n_poses} poses, residual rms {self.residual_rms * 1e6:.2f} um, {self.outliers} beyond "
                f"the robust threshold{worst}{target}; update {self.seconds * 1e3:.0f} ms")


class LiveEstimator:
    """Incremental estimation of a growing recording (see the module docstring).

    ``experiment`` is the recording's checked experiment.toml
    (:meth:`graphcal.data.experiment.Experiment.from_mapping`); the poses come through :meth:`add`;
    ``path`` is the directory the datasets of the updates name. ``relinearize_threshold`` is the move
    of the estimate, in stds of each estimated quantity, that has every chunk relinearised.
    """

    def __init__(self, experiment: Experiment, options: SolveOptions = SolveOptions(), start_after: int = 30,
                 relinearize_threshold: float = 0.5, path: Path | str | None = None) -> None:
        self.experiment = experiment
        self.path = None if path is None else Path(path)
        self.options = replace(options, noise_scale=options.noise_scale or 1.0)  # the batch's model, no rescaling
        self.start_after = start_after
        self.relinearize_threshold = relinearize_threshold
        self.last_error = ""
        #: the last update's estimate (None before the first)
        self.latest: LiveEstimate | None = None
        #: per :meth:`add` call: q, fixture ids, torques or None, velocities or None, readings e or None
        self._added: list[tuple[np.ndarray, ...]] = []
        self._given = {"torques": 0, "velocities": 0, "e": 0}
        self.n_added = 0
        #: full relinearisations so far (every chunk evaluated at the estimate)
        self.refreshes = 0
        self._ordering = gtsam.Ordering()
        self._ordering.push_back(STATE_KEY)
        #: one Gauss-Newton iteration per step, its linear system solved by QR
        self._params = gtsam.GaussNewtonParams()
        self._params.setLinearSolverType("MULTIFRONTAL_QR")
        self.reset()

    def add(self, q: np.ndarray, fixture_id: np.ndarray | int | None = None, torques: np.ndarray | None = None,
            velocities: np.ndarray | None = None, e: np.ndarray | None = None) -> None:
        """Take recorded poses: ``q`` (k, n) rad (or one pose, (n,)), each one's ``fixture_id`` (None: the
        experiment's one fixture), ``torques`` (k, n) N m and ``velocities`` (k, n) rad/s when recorded, ``e``
        (k, m) rad a positioner's readings (with ``[positioner]``). They are checked (as the dataset loader
        checks them) at the next :meth:`update`."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if fixture_id is None:
            if len(self.experiment.fixtures) > 1:
                raise GraphcalError(f"fixture_id: needed, the experiment has {len(self.experiment.fixtures)} fixtures")
            fixture_id = self.experiment.fixtures[0].id
        fid = np.broadcast_to(np.asarray(fixture_id, dtype=float), (q.shape[0],))
        extra = [None if value is None else np.atleast_2d(np.asarray(value, dtype=float))
                 for value in (torques, velocities, e)]
        for name, value in zip(("torques", "velocities", "e"), extra, strict=True):
            if value is not None:
                self._given[name] += value.shape[0]
        self._added.append((q, fid, *extra))
        self.n_added += q.shape[0]

    def reset(self) -> None:
        """Forget the estimate: the next update starts again from every pose."""
        self.parts: list[Problem] = []
        #: per part: sum of squared pose residuals (m^2) and poses beyond the robust threshold, at its last
        #: evaluation
        self._stats: list[tuple[float, int]] = []
        self.n_done = 0
        self._adds_done = 0  # the add() calls folded in
        self.names: tuple[str, ...] = ()
        self.x: np.ndarray | None = None
        self._priors: Problem | None = None  # the chunk whose priors are the estimate's (the first)
        #: the folded poses' rows as one linear factor on the state (``R`` and ``d`` of their QR), at the
        #: estimate it was last linearised at
        self._folded: gtsam.LinearContainerFactor | None = None
        self._prior_factors: list[gtsam.NonlinearFactor] = []  # the first chunk's prior factors
        self._refreshed = (0, None)  # poses and estimate at the last full relinearisation
        self._context: dict[int, tuple] = {}  # fixture id -> one checked pose on it (q, fid, torques, velocities, e,
        # motion signs)
        self._sign: np.ndarray | None = None  # each joint's last motion sign after the poses folded in
        self.per_fixture = {f.id: 0 for f in self.experiment.fixtures}

    # ------------------------------------------------------------------ rows
    def _pending(self) -> tuple[np.ndarray, ...]:
        """The poses added since the last update, as arrays (q, fixture ids, torques or None, velocities
        or None, positioner readings or None)."""
        for name, given in self._given.items():
            if given and given != self.n_added:
                raise GraphcalError(f"{name}: given for {given} of the {self.n_added} poses added")
        joined = _joined(self._added[self._adds_done:])
        self._added[self._adds_done:] = [joined]
        return joined

    def _new_rows(self) -> tuple[Dataset, np.ndarray | None]:
        """The poses added since the last update, checked (:meth:`Dataset.from_experiment`), and with
        ``[friction]`` the sign of each joint's last motion at each (N, n), following the velocity history
        of every pose (None without).

        A fixture without a new pose is given the first pose taken on it (checked before), left out again
        after the checks.
        """
        q, fid, torques, velocities, e = self._pending()
        missing = [c for f, c in self._context.items() if not np.any(fid == f)]
        rows = [np.concatenate([c[i] for c in missing] + [a]) if a is not None else None
                for i, a in enumerate((q, fid, torques, velocities, e))]
        extra = signs = None
        dyn = self.experiment.dynamics
        if dyn is not None and dyn.friction is not None and velocities is not None:
            signs = approach_from_velocities(velocities, self._sign)
            every = np.concatenate([c[5] for c in missing] + [signs])
            extra = {f"approach{j + 1}": [repr(float(s)) for s in every[:, j]] for j in range(every.shape[1])}
        dataset = Dataset.from_experiment(self.experiment, *rows[:4], extra, path=self.path, e=rows[4])
        if not missing:
            return dataset, signs
        new = np.ones(dataset.n_poses, dtype=bool)
        new[: len(missing)] = False
        return dataset.subset(new), signs

    def _commit_rows(self, signs: np.ndarray | None) -> None:
        """The pending poses, whose motion signs are ``signs`` (:meth:`_new_rows`), are folded in: remember
        one pose per fixture, the last signs, the counts."""
        q, fid, torques, velocities, e = self._pending()
        if signs is not None:
            self._sign = signs[-1]
        for f in self.per_fixture:
            on = np.flatnonzero(fid == f)
            self.per_fixture[f] += int(on.size)
            if on.size and f not in self._context:
                k = on[:1]
                self._context[f] = (q[k], fid[k],
                                    *(None if a is None else a[k] for a in (torques, velocities, e, signs)))
        self._adds_done = len(self._added)
        self.n_done = self.n_added

    # ---------------------------------------------------------------- update
    def update(self) -> LiveEstimate | None:
        """Fold the poses added since the last update in; None while there are too few to estimate."""
        start = time.perf_counter()
        if self.n_added < self.start_after or self.n_added == self.n_done:
            return None
        try:
            dataset, signs = self._new_rows()
        except DatasetError:  # a fixture without poses yet
            return None
        chunk = self._chunk(dataset, first=not self.parts)
        if not self.parts and dataset.positioner is not None:
            # a positioner is placed only once enough stations are in: until then its directions are free
            jac, _ = chunk.whitened_jacobian(chunk.initial, weak=False)
            rank = analyse_rank(jac, chunk.layout.estimated_names, self.options.rank_tolerance)
            if not rank.full_rank:
                self.last_error = f"rank {rank.rank} of {rank.n_params} with the stations so far: {rank.describe()}"
                return None
        try:
            if not self.parts:
                self._first(chunk)
            else:
                if chunk.layout.estimated_names != self.names:
                    raise GraphcalError("the estimated quantities changed while recording; restart the live estimate")
                self._fold_new(chunk)
            self._commit_rows(signs)
            cov = self._covariance()
            if self._refresh_due(cov):
                self._refresh()
                cov = self._covariance()
        except RuntimeError as exc:  # GTSAM's IndeterminantLinearSystemException: start again with every pose
            self.reset()
            self.last_error = first_line(str(exc))
            return None
        except _Undetermined as exc:
            self.reset()
            self.last_error = str(exc)
            return None
        ssq, outliers = (sum(s) for s in zip(*self._stats, strict=True))
        self.latest = LiveEstimate(n_poses=self.n_done, names=self.names, estimates=self.x.copy(),
                                   stddev=np.sqrt(np.clip(np.diag(cov), 0.0, None)),
                                   residual_rms=float(np.sqrt(ssq / self.n_done)), outliers=int(outliers),
                                   seconds=time.perf_counter() - start, per_fixture=dict(self.per_fixture))
        return self.latest

    def _first(self, chunk: Problem) -> None:
        """The first poses: Levenberg-Marquardt from nominal, then their rows at its solution."""
        solved = gtsam.LevenbergMarquardtOptimizer(chunk.graph, chunk.initial).optimize()
        self.names = chunk.layout.estimated_names
        self.x = np.array(solved.atVector(STATE_KEY), dtype=float)
        self._priors = chunk
        self._prior_factors = [chunk.graph.at(i) for i in range(chunk.graph.size() - len(chunk.extra_rows),
                                                                 chunk.graph.size())]
        self.parts.append(chunk)
        self._stats.append((0.0, 0))
        self._folded = None
        self._fold(0, self.x)
        self._refreshed = (chunk.n_poses, self.x.copy())

    def _fold_new(self, chunk: Problem) -> None:
        """The new chunk's rows at the estimate into ``R``, then a Gauss-Newton step."""
        self.parts.append(chunk)
        self._stats.append((0.0, 0))
        self._fold(len(self.parts) - 1, self.x)
        self.x = self._step(self.x)

    def _refresh_due(self, cov: np.ndarray) -> bool:
        """Whether every pose is relinearised now: the poses have grown by REFRESH_GROWTH, or the estimate
        has moved by ``relinearize_threshold`` of its std (``cov``, the covariance of the estimate), since the
        last full relinearisation."""
        n, x = self._refreshed
        if self.n_done >= (1.0 + REFRESH_GROWTH) * n:
            return True
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        return bool(np.any(np.abs(self.x - x) > self.relinearize_threshold * std))

    def _refresh(self) -> None:
        """Every pose relinearised at the estimate, as one chunk (one vectorised evaluation), then a
        Gauss-Newton step."""
        merged = self._merged()
        if merged is not None:
            self.parts, self._stats = [merged], [(0.0, 0)]
        self._folded = None
        for k in range(len(self.parts)):
            self._fold(k, self.x)
        self.x = self._step(self.x)
        self._refreshed = (self.n_done, self.x.copy())
        self.refreshes += 1

    def _merged(self) -> Problem | None:
        """The factors of every pose folded in as one chunk (None: they do not make one the same way)."""
        joined = _joined(self._added[: self._adds_done])
        self._added[: self._adds_done] = [joined]
        self._adds_done = 1
        try:
            chunk = self._chunk(Dataset.from_experiment(self.experiment, *joined[:4], path=self.path, e=joined[4]),
                                first=False)
        except DatasetError:
            return None
        return chunk if chunk.layout.estimated_names == self.names else None

    def _fold(self, k: int, x: np.ndarray) -> None:
        """Part ``k``'s pose rows at ``x`` into the folded factor, which is then linearised at ``x``."""
        jac, res = self._pose_rows(k, x)
        values = values_from_vector(self._priors, x)
        old = None if self._folded is None else self._folded.linearize(values)  # the old rows, in steps from x
        for start in range(0, len(res), FOLD_ROWS):
            rows = slice(start, start + FOLD_ROWS)
            old = self._eliminated(old, gtsam.JacobianFactor(STATE_KEY, jac[rows], -res[rows],
                                                             gtsam.noiseModel.Unit.Create(len(res[rows]))))
        if old is not None:
            self._folded = gtsam.LinearContainerFactor(old, values)

    def _eliminated(self, old: gtsam.JacobianFactor | None, new: gtsam.JacobianFactor) -> gtsam.JacobianFactor:
        """One factor with the information of ``old`` (None: no rows yet) and ``new``: the ``R`` and ``d`` of
        GTSAM's QR elimination of their rows (``R`` square), or those rows while they are no more than the
        estimated quantities."""
        linear = gtsam.GaussianFactorGraph()
        if old is not None:
            linear.add(old)
        linear.add(new)
        if new.rows() + (0 if old is None else old.rows()) <= len(self.names):
            return gtsam.JacobianFactor(linear)
        bayes = linear.eliminateSequential(self._ordering, gtsam.EliminateQR)
        conditional = bayes.at(0)
        r, d = np.array(conditional.R()), np.array(conditional.d())  # copies: R() is a view into the net
        return gtsam.JacobianFactor(STATE_KEY, r, d, gtsam.noiseModel.Unit.Create(d.size))

    # ------------------------------------------------------------- algebra
    def _pose_rows(self, k: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Part ``k``'s whitened pose rows at ``x`` (the robust weights of GTSAM's linearisation), and its
        residual statistics there (one evaluation of its poses)."""
        part = self.parts[k]
        values = values_from_vector(part, x)
        jac, res = part.whitened_jacobian(values, robust=True)
        n = part.n_pose_rows
        jac, res = np.array(jac[:n]), np.array(res[:n])
        part.forget_whitened()
        r, z = part.pose_residuals(values)  # the same evaluation
        c = self.options.robust_threshold if self.options.robust != "none" else math.inf
        t = np.full(part.n_poses, c)
        t[part.socket_index] = equivalent_threshold(c, 3)  # a socket pose's 3-D norm: the same tail
        self._stats[k] = (float(np.sum(r**2)), int(np.sum(np.abs(z) > t)))
        return jac, res

    def _graph(self) -> gtsam.NonlinearFactorGraph:
        """The small graph of an update: the folded poses' factor and the priors' factors."""
        graph = gtsam.NonlinearFactorGraph()
        graph.add(self._folded)
        for factor in self._prior_factors:
            graph.add(factor)
        return graph

    def _root(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ``R`` of GTSAM's QR elimination of :meth:`_graph` linearised at ``x`` (``R^T R`` is the
        information), its columns scaled to unit norm, and the scale; :class:`_Undetermined` unless it has
        no (numerically) zero pivot, i.e. the graph determines every estimated quantity."""
        undetermined = _Undetermined("the poses so far do not determine every estimated quantity")
        linear = self._graph().linearize(values_from_vector(self._priors, x))
        try:
            bayes = linear.eliminateSequential(self._ordering, gtsam.EliminateQR)
        except RuntimeError:  # fewer rows than estimated quantities
            raise undetermined from None
        r = np.array(bayes.at(0).R())
        scale = np.linalg.norm(r, axis=0)  # the column norms of the rows eliminated
        if not np.all(scale > 0):
            raise undetermined
        r = r / scale
        diag = np.abs(np.diag(r))
        if diag.min() <= RANK_TOLERANCE * diag.max():
            raise undetermined
        return r, scale

    def _step(self, x: np.ndarray) -> np.ndarray:
        """The estimate after one ``gtsam.GaussNewtonOptimizer`` iteration from ``x`` on :meth:`_graph`."""
        self._root(x)
        optimizer = gtsam.GaussNewtonOptimizer(self._graph(), values_from_vector(self._priors, x), self._params)
        optimizer.iterate()
        return np.array(optimizer.values().atVector(STATE_KEY), dtype=float)

    def _covariance(self) -> np.ndarray:
        """The covariance of the estimate, ``(R^T R)^-1`` of :meth:`_root` there."""
        r, scale = self._root(self.x)
        rinv = np.linalg.inv(r) / scale[:, None]
        return rinv @ rinv.T

    def _chunk(self, dataset: Dataset, first: bool) -> Problem:
        """The factors of ``dataset``'s poses. Later chunks keep the first chunk's fixed set and rod setting,
        so that what is estimated does not depend on which poses a chunk holds (only socket poses, say). A
        positioner holds its default fixed set (its file's or the experiment's), not one chosen from the
        poses so far: the stations still to come place it, and the estimate waits for them."""
        if first:
            options = self.options
            if dataset.positioner is not None and options.positioner_fixed is None:
                options = replace(options, positioner_fixed=dataset.positioner.default_fixed())
            return build_problem(dataset, options)
        layout = self._priors.layout
        held = (None if dataset.positioner is None else
                tuple(n for n in dataset.positioner.parameter_names if n not in layout.positioner))
        pinned = replace(self.options, fixed=tuple(layout.fixed), fix=(), free=(),
                         rod="free" if layout.rod_free else "fixed", positioner_fixed=held)
        return build_problem(dataset, pinned, check_scale=False)
