"""The estimate while the robot is still recording: new poses into ``gtsam.ISAM2`` as they arrive.

:class:`LiveEstimator` takes the poses as they are recorded (:meth:`LiveEstimator.add`,
arrays; it reads no file), builds the factors
of the poses added since its last update exactly as the batch solve builds
them (:func:`graphcal.estimation.graph.build_problem`: the same per-pose noise
models, the same robust loss, the same priors, added once with the first
poses) and gives them to ``gtsam.ISAM2``, which folds them into its Bayes tree
without starting over. Each update yields a :class:`LiveEstimate`: the
estimate, the marginal stds (``ISAM2.marginalCovariance`` of the state), the
residual rms and the poses beyond the robust threshold so far.

The live estimate is for watching and stopping early; the result a recording
writes when it ends is the batch solve of the same poses. SI units.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import gtsam
import numpy as np

from graphcal.data.dataset import Dataset, Experiment
from graphcal.errors import DatasetError, GraphcalError
from graphcal.estimation.graph import STATE_KEY, Problem, build_problem
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.outliers import equivalent_threshold
from graphcal.estimation.rank import analyse_rank
from graphcal.robot.model import is_angle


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
        """The free robot parameter furthest above its target (std / target largest), and that ratio."""
        ratios = {n: s / (angle if is_angle(n) else length) for n, s in zip(self.names, self.stddev, strict=True)
                  if not n.startswith("fixture") and n != "rod_length"}
        return max(ratios.items(), key=lambda kv: kv[1]) if ratios else ("", 0.0)

    def identified(self, length: float, angle: float) -> bool:
        """Every free robot parameter's std below its target (``length`` m, ``angle`` rad)."""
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
    ``path`` is the directory the datasets of the updates name.
    """

    def __init__(self, experiment: Experiment, options: SolveOptions = SolveOptions(), start_after: int = 30,
                 relinearize_threshold: float = 1e-4, path: Path | str | None = None) -> None:
        self.experiment = experiment
        self.path = None if path is None else Path(path)
        self.options = replace(options, noise_scale=options.noise_scale or 1.0)  # the batch's model, no rescaling
        self.start_after = start_after
        self.relinearize_threshold = relinearize_threshold
        self.last_error = ""
        #: the last update's estimate (None before the first)
        self.latest: LiveEstimate | None = None
        self._rows: dict[str, list[np.ndarray]] = {"q": [], "fixture_id": [], "torques": [], "velocities": [],
                                                   "e": []}
        self.n_added = 0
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
        self._rows["q"].append(q)
        self._rows["fixture_id"].append(np.broadcast_to(np.asarray(fixture_id, dtype=float), (q.shape[0],)))
        for name, value in (("torques", torques), ("velocities", velocities), ("e", e)):
            if value is not None:
                self._rows[name].append(np.atleast_2d(np.asarray(value, dtype=float)))
        self.n_added += q.shape[0]

    def _dataset(self) -> Dataset:
        """Every pose added so far, checked (:meth:`Dataset.from_experiment`)."""
        rows = {name: np.concatenate(parts) if parts else None for name, parts in self._rows.items()}
        self._rows = {name: [] if value is None else [value] for name, value in rows.items()}  # joined once
        for name in ("torques", "velocities", "e"):
            if rows[name] is not None and len(rows[name]) != self.n_added:
                raise GraphcalError(f"{name}: given for {len(rows[name])} of the {self.n_added} poses added")
        return Dataset.from_experiment(self.experiment, rows["q"], rows["fixture_id"], rows["torques"],
                                       rows["velocities"], path=self.path, e=rows["e"])

    def reset(self) -> None:
        """Forget the estimate: the next update starts again from every pose."""
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.relinearize_threshold)
        params.relinearizeSkip = 1
        params.setFactorization("QR")  # Cholesky fails on the early, ill-conditioned systems (cond > 1e12)
        self.isam = gtsam.ISAM2(params)
        self.parts: list[Problem] = []
        self.n_done = 0
        self.names: tuple[str, ...] = ()

    def update(self) -> LiveEstimate | None:
        """Fold the poses added since the last update in; None while there are too few to estimate."""
        start = time.perf_counter()
        if self.n_added < self.start_after or self.n_added == self.n_done:
            return None
        try:
            dataset = self._dataset()
        except DatasetError:  # a fixture without poses yet
            return None
        new = np.zeros(dataset.n_poses, dtype=bool)
        new[self.n_done:] = True
        chunk = self._chunk(dataset.subset(new), first=not self.parts)
        if not self.parts and dataset.positioner is not None:
            # a positioner is placed only once enough stations are in: until then its directions are free
            jac, _ = chunk.whitened_jacobian(chunk.initial, weak=False)
            rank = analyse_rank(jac, chunk.layout.estimated_names, self.options.rank_tolerance)
            if not rank.full_rank:
                self.last_error = f"rank {rank.rank} of {rank.n_params} with the stations so far: {rank.describe()}"
                return None
        try:
            if not self.parts:  # the first poses: Levenberg-Marquardt from nominal, then ISAM2 from its solution
                solved = gtsam.LevenbergMarquardtOptimizer(chunk.graph, chunk.initial).optimize()
                self.isam.update(chunk.graph, solved)
                self.names = chunk.layout.estimated_names
            else:
                if chunk.layout.estimated_names != self.names:
                    raise GraphcalError("the estimated quantities changed while recording; restart the live estimate")
                graph = gtsam.NonlinearFactorGraph()
                for i in range(chunk.n_poses):  # the pose factors come first, then the priors
                    graph.add(chunk.graph.at(i))
                self.isam.update(graph, gtsam.Values())
            self.isam.update()  # one more relinearisation pass at the new estimate
            values = self.isam.calculateEstimate()
            cov = self.isam.marginalCovariance(STATE_KEY)
        except RuntimeError as exc:  # GTSAM's IndeterminantLinearSystemException: start again with every pose
            self.reset()
            self.last_error = str(exc).splitlines()[0]
            return None
        self.parts.append(chunk)
        self.n_done = dataset.n_poses
        residuals, z = zip(*(p.pose_residuals(values) for p in self.parts), strict=True)
        r, zz = np.concatenate(residuals), np.concatenate(z)
        k = self.options.robust_threshold if self.options.robust != "none" else math.inf
        thresholds = []
        for p in self.parts:  # a socket pose's 3-D norm against the chi quantile of the same tail
            t = np.full(p.n_poses, k)
            t[p.socket_index] = equivalent_threshold(k, 3)
            thresholds.append(t)
        threshold = np.concatenate(thresholds)
        self.latest = LiveEstimate(n_poses=self.n_done, names=self.names,
                                   estimates=np.array(values.atVector(STATE_KEY)),
                                   stddev=np.sqrt(np.clip(np.diag(cov), 0.0, None)),
                                   residual_rms=float(np.sqrt(np.mean(r**2))),
                                   outliers=int(np.sum(np.abs(zz) > threshold)), seconds=time.perf_counter() - start,
                                   per_fixture=dataset.poses_per_fixture())
        return self.latest

    def _chunk(self, dataset: Dataset, first: bool) -> Problem:
        """The factors of ``dataset``'s poses. Later chunks keep the first chunk's fixed set and rod setting,
        so that what is estimated does not depend on which poses a chunk holds (only socket poses, say)."""
        if first:
            return build_problem(dataset, self.options)
        layout = self.parts[0].layout
        pinned = replace(self.options, fixed=tuple(layout.fixed), fix=(), free=(),
                         rod="free" if layout.rod_free else "fixed")
        return build_problem(dataset, pinned, check_scale=False)
