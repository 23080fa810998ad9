"""The predicted held-out error: what the consistency of a socket placement the solve did not see should be.

The held-out consistency of a placement (:func:`graphcal.studies.crossval.judge`) is the rms distance of
the predicted ball centres from their socket's mean. Under the solve's own model it has two independent
parts, added in squares:

- the **noise part**: each pose's ball scatter about its socket, the joint noise through the joint
  Jacobian plus the seating error per axis (``tr(J_q Sigma_q J_q^T) + 3 s^2``), times ``1 - 1/n`` for
  the socket mean taken from the same ``n`` poses;
- the **parameter part**: the robot parameters' covariance ``C`` carried to the held-out poses,
  ``mean_i tr((G_i - G_mean) C (G_i - G_mean)^T)`` with ``G_i`` the tool point's parameter Jacobian and
  ``G_mean`` its socket's mean (a common offset moves the socket mean, not the consistency).

The covariance says how far the parameters are from the truth *if the model is right*. An unmodelled
error (gravity compliance, a parameter held at a wrong value) is absorbed by the fit where the data are
and grows away from them: in-sample the residuals do not show it (the cluster-robust covariance of runs of
consecutive poses is no larger than the model's on the MUKCa Panda data), held out it does. The
**model-error factor** ``k`` multiplies the parameter part (``predicted^2 = noise^2 + k^2 parameter^2``)
and is measured from held-out scores where there are two or more placements: in ``graphcal crossval`` each
score's factor comes from the other scores that neither train on nor judge its placement
(:func:`model_error_factors`, :func:`excess_factor`). A solve alone has no held-out placement: its
prediction (:func:`predict_solve`) carries factor 1 unless given one, and says so.

The parameter part is taken at held-out-like configurations: the held-out placements' own poses in
``crossval``; in a solve, random in-limit configurations reaching virtual sockets placed at random
in-limit tool points, each reached from starts spread like the data's own sockets
(:func:`virtual_sockets`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from graphcal.estimation.seating import SEATING_MAX
from graphcal.io import json_number
from graphcal.robot.ik import position_ik
from graphcal.robot.kinematics import jacobians, tool_positions
from graphcal.robot.model import RobotModel

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.data.dataset import Dataset
    from graphcal.estimation.result import CalibrationResult

#: Consecutive poses of one socket form one cluster of the sandwich covariance: this many per socket.
CLUSTERS_PER_SOCKET = 5


@dataclass(frozen=True)
class HeldOutPrediction:
    """The predicted held-out consistency (m) and its parts; ``factor`` the model-error factor applied."""

    noise: float  #: m, the noise part
    parameter: float  #: m, the parameter part at the model's covariance
    factor: float  #: the model-error factor on the parameter part (1: none)
    factor_source: str  #: "residual structure", "leave-one-placement-out" or "none"
    configurations: str  #: where the parameter part was taken

    @property
    def predicted(self) -> float:
        """``sqrt(noise^2 + (factor * parameter)^2)``, m."""
        return float(np.hypot(self.noise, self.factor * self.parameter))

    @property
    def uncalibrated(self) -> float:
        """The prediction without the model-error factor, m."""
        return float(np.hypot(self.noise, self.parameter))

    def calibrated(self, factor: float, source: str) -> HeldOutPrediction:
        """The same parts with the model-error factor ``factor`` measured by ``source``."""
        return replace(self, factor=float(factor), factor_source=source)

    def to_json(self) -> dict[str, Any]:
        return {"predicted": json_number(self.predicted), "noise": json_number(self.noise),
                "parameter": json_number(self.parameter), "uncalibrated": json_number(self.uncalibrated),
                "model_error_factor": json_number(self.factor), "factor_source": self.factor_source,
                "configurations": self.configurations}

    @classmethod
    def from_json(cls, data: Any) -> HeldOutPrediction | None:
        """What :meth:`to_json` wrote (None for None)."""
        if data is None:
            return None

        def number(key: str) -> float:
            return float("nan") if data.get(key) is None else float(data[key])

        return cls(number("noise"), number("parameter"), number("model_error_factor"), str(data["factor_source"]),
                   str(data["configurations"]))

    def text(self) -> str:
        """One line for the report, um."""
        factor = (f"model-error factor {self.factor:.2f} ({self.factor_source})" if self.factor_source != "none"
                  else "covariance alone, no model-error factor: graphcal crossval measures it where there are two "
                       "or more placements")
        return (f"{self.predicted * 1e6:.1f} um consistency at a placement not seen (noise {self.noise * 1e6:.1f} um, "
                f"parameters {self.parameter * 1e6:.1f} um at {self.configurations}; {factor})")


def _group_mean(values: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Per row, the mean of ``values`` (N, ...) over the rows of its group."""
    out = np.empty_like(values)
    for g in np.unique(group):
        sel = group == g
        out[sel] = values[sel].mean(axis=0)
    return out


def parameter_spread(model: RobotModel, names: Sequence[str], covariance: np.ndarray, q: np.ndarray,
                     group: np.ndarray) -> float:
    """Mean squared distance (m^2) of the ball from its socket's mean that the parameters' error
    (covariance ``covariance`` of ``names``) gives at the poses ``q``, sockets ``group``."""
    if not len(names) or not q.size:
        return 0.0
    g = jacobians(model, q, names, joints=False).parameters  # (N, 3, k)
    d = (g - _group_mean(g, group)).reshape(-1, len(names))
    return float(np.einsum("ij,jk,ik->", d, covariance, d) / len(q))


def noise_spread(model: RobotModel, q: np.ndarray, group: np.ndarray, joint_var: np.ndarray,
                 seating: float) -> float:
    """Mean squared distance (m^2) of the ball from its socket's mean that the joint noise (variance
    ``joint_var`` (N, n) rad^2) and the seating error (m per axis) give at the poses ``q``."""
    if not q.size:
        return 0.0
    jq = jacobians(model, q, ()).joints  # (N, 3, n)
    per_pose = np.einsum("nij,nj->n", jq**2, joint_var) + 3.0 * seating**2
    counts = {g: int(np.sum(group == g)) for g in np.unique(group)}
    shrink = np.array([1.0 - 1.0 / counts[g] for g in group])
    return float(np.mean(per_pose * shrink))


def robot_covariance(result: CalibrationResult) -> tuple[tuple[str, ...], np.ndarray]:
    """The free robot parameters and their block of the result's covariance."""
    free = tuple(result.layout.free)
    index = [result.names.index(n) for n in free]
    return free, np.asarray(result.covariance)[np.ix_(index, index)]


def seating_of(result: CalibrationResult) -> float:
    """The seating error per axis (m) in the result's noise model; 0 without socket poses."""
    return float(result.seating[0]) if result.seating is not None else 0.0


def joint_variance(result: CalibrationResult, dataset: Dataset, index: np.ndarray) -> np.ndarray:
    """The joint noise variance (N, n) rad^2 of the poses ``index`` as the solve's noise model has it."""
    scale = result.options.noise_scale or 1.0
    return np.broadcast_to(np.asarray(dataset.joint_noise, float) ** 2 * scale**2,
                           (len(index), dataset.q.shape[1])).copy()


def model_scale(result: CalibrationResult) -> float:
    """The factor on the noise model's variance: the full reduced chi-square when the inlier statistic is
    undefined or an estimated seating error sits at a bound of its search (0, or
    :data:`~graphcal.estimation.seating.SEATING_MAX`): then the noise model does not describe the residuals
    and only the residuals themselves say how large they are; else 1."""
    seat = result.seating
    at_bound = (seat is not None and seat[1] is not None and not 0.0 < seat[0] < SEATING_MAX)
    red = result.reduced_chi2
    if (at_bound or not np.isfinite(result.reduced_chi2_inliers)) and np.isfinite(red) and red > 1.0:
        return float(red)
    return 1.0


def predict_at(result: CalibrationResult, dataset: Dataset, index: np.ndarray, factor: float = 1.0,
               factor_source: str = "none", configurations: str = "held-out poses") -> HeldOutPrediction:
    """The prediction for the poses ``index`` of ``dataset`` (their fixtures the sockets), the noise part
    from their own joints and the result's seating error."""
    q, group = dataset.q[index], dataset.fixture_id[index]
    names, cov = robot_covariance(result)
    model = result.identified
    scale = model_scale(result)
    noise = scale * noise_spread(model, q, group, joint_variance(result, dataset, index), seating_of(result))
    par = scale / max(result.covariance_scale, 1.0) * parameter_spread(model, names, cov, q, group) \
        if scale != 1.0 else parameter_spread(model, names, cov, q, group)
    return HeldOutPrediction(float(np.sqrt(noise)), float(np.sqrt(max(par, 0.0))), float(factor), factor_source,
                             configurations)


def excess_factor(observed: np.ndarray, noise: np.ndarray, parameter: np.ndarray) -> float:
    """The model-error factor ``k`` from held-out scores (m): ``k^2`` is the median over the scores of
    ``(observed^2 - noise^2) / parameter^2``, the share of each score's excess over its noise part that its
    parameter part has to carry (at least 0). The median, not a pooled sum: a placement whose seating differs
    from the training one's moves its own score's excess, not the factor. NaN without a parameter part."""
    observed, noise, parameter = (np.asarray(a, float) for a in (observed, noise, parameter))
    ok = parameter > 0.0
    if not ok.any():
        return float("nan")
    ratio = (observed[ok] ** 2 - noise[ok] ** 2) / parameter[ok] ** 2
    return float(np.sqrt(max(float(np.median(ratio)), 0.0)))


def model_error_factors(observed: np.ndarray, noise: np.ndarray, parameter: np.ndarray,
                        groups: Sequence[set[str]], held_out: Sequence[str]) -> np.ndarray:
    """Per held-out score, the model-error factor (:func:`excess_factor`) measured on the other scores that do not
    involve its held-out placement: row ``i`` uses the rows ``j`` with ``held_out[i]`` not in ``groups[j]`` (the
    placements row ``j`` trained on and judged). NaN where no such row is left."""
    observed, noise, parameter = (np.asarray(a, float) for a in (observed, noise, parameter))
    out = np.full(observed.size, np.nan)
    for i, test in enumerate(held_out):
        use = np.array([test not in g for g in groups], bool)
        if use.any():
            out[i] = excess_factor(observed[use], noise[use], parameter[use])
    return out


#: Virtual sockets a solve's prediction is taken at, and the poses tried at each.
VIRTUAL_SOCKETS = 16
POSES_PER_VIRTUAL_SOCKET = 24


def virtual_sockets(model: RobotModel, q: np.ndarray, fixture_id: np.ndarray, n_sockets: int = VIRTUAL_SOCKETS,
                    per_socket: int = POSES_PER_VIRTUAL_SOCKET, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Held-out-like socket poses: ``(q (M, n) rad, virtual socket of each (M,))``.

    Each virtual socket is the tool point of a random in-limit configuration; its poses start from that
    configuration plus the joint deviations of recorded poses from their own socket's mean (``q``,
    ``fixture_id``: the recorded socket poses), so they spread about the socket as the data do, and are
    pulled onto it by :func:`graphcal.robot.ik.position_ik`; poses that leave the joint limits are dropped.
    Deterministic (``seed``).
    """
    rng = np.random.default_rng(seed)
    deviation = q - _group_mean(q, fixture_id)
    mid, half = model.sampling_range()
    centre_q = mid + half * rng.uniform(-0.9, 0.9, (n_sockets, model.n_joints))
    seeds = np.repeat(centre_q, per_socket, axis=0) + deviation[rng.integers(0, len(q), n_sockets * per_socket)]
    group = np.repeat(np.arange(n_sockets), per_socket)
    targets = tool_positions(model, centre_q)[group]
    found, ok = position_ik(model, targets, seeds, tol=1e-9)
    ok &= model.within_limits(found)
    counts = np.bincount(group[ok], minlength=n_sockets)
    ok &= counts[group] >= 2
    return found[ok], group[ok]


def predict_solve(result: CalibrationResult, dataset: Dataset, factor: float = 1.0,
                  factor_source: str = "none") -> HeldOutPrediction | None:
    """The predicted held-out consistency of a solve's calibration at virtual sockets (:func:`virtual_sockets`)
    reached the way ``dataset``'s socket poses are; None without socket poses or a finite covariance."""
    if result.seating is None or not np.all(np.isfinite(result.covariance)):
        return None
    sockets = {f.id for f in dataset.fixtures if f.kind == "socket"}
    index = np.flatnonzero(np.isin(dataset.fixture_id, list(sockets)) & ~np.isin(dataset.rows, result.excluded_rows))
    if index.size < 2:
        return None
    model = result.identified
    q, group = virtual_sockets(model, dataset.q[index], dataset.fixture_id[index])
    if not q.size:
        return None
    names, cov = robot_covariance(result)
    scale = model_scale(result)
    joint_var = np.broadcast_to(np.asarray(dataset.joint_noise, float) ** 2 * (result.options.noise_scale or 1.0) ** 2,
                                q.shape)
    noise = scale * noise_spread(model, q, group, joint_var, seating_of(result))
    par = parameter_spread(model, names, cov, q, group) * (scale / max(result.covariance_scale, 1.0) if scale != 1.0
                                                           else 1.0)
    return HeldOutPrediction(float(np.sqrt(noise)), float(np.sqrt(max(par, 0.0))), float(factor), factor_source,
                             f"{len(np.unique(group))} virtual sockets, {len(q)} random in-limit poses")
