"""Will a calibration generalise beyond its poses? A verdict, ``ok``, ``doubtful`` or ``poor``, with its reasons.

Two kinds of signal, each judged against what data that follow the noise model would show:

- **model inadequacy**: the residuals are larger than the noise model explains
  (the reduced chi-square of the poses within 3 sigma, the covariance
  scale's statistic, beyond its upper :data:`CHI2_QUANTILE` quantile at the
  solve's degrees of freedom: the declared noise is too small; when too few
  poses lie within 3 sigma for that statistic, the plain reduced chi-square of
  every data row instead; ``poor`` when the plain one is above
  :data:`CHI2_POOR`, a residual rms more than twice the noise's; outliers
  alone, with the inliers as the noise model says, are the next signal's),
  a large share of the poses are outliers (beyond the outlier list's
  threshold: :data:`OUTLIER_SHARE_DOUBTFUL`, :data:`OUTLIER_SHARE_POOR`), or
  the socket seating estimate sits at a bound of its search (0 with
  residuals beyond the noise model, or
  :data:`graphcal.estimation.seating.SEATING_MAX`);
- **prediction**: at random configurations inside the joint limits, the
  position change from the nominal model to the calibrated one, ``dp``,
  against the calibrated model's own covariance-predicted position error
  there (``J Sigma J^T``, the parameters' part, with the parameters that
  only a weak prior toward nominal determines held known: nominal knows them
  no better and the calibration does not move them). Were the calibrated model
  unbiased, its expected squared error is ``tr(J Sigma J^T)`` and the nominal
  model's ``|dp|^2 - tr(J Sigma J^T)``; the ratio ``R = mean |dp|^2 / mean
  tr(J Sigma J^T)`` below 2 means the calibration is expected to do no
  better than nominal there (``poor``), below :data:`RATIO_DOUBTFUL` that it
  keeps more than 1 / sqrt(2) of the nominal model's rms error (``doubtful``).

A solve that did not converge is ``doubtful`` at best (``poor`` without a covariance). The verdict is the
worst signal's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from graphcal.estimation.seating import SEATING_MAX
from graphcal.robot.kinematics import jacobians, tool_positions

if TYPE_CHECKING:
    from graphcal.estimation.result import CalibrationResult

VERDICTS = ("ok", "doubtful", "poor")
#: The upper quantile of the reduced chi-square under the noise model beyond which residuals are "too large".
CHI2_QUANTILE = 0.999
#: A reduced chi-square above this (residual rms twice the noise) makes the residual signal ``poor``.
CHI2_POOR = 4.0
#: Shares of poses beyond the outlier threshold (data following the noise model flag 0.05 poses in all, so
#: any share is beyond chance): a Huber M-estimator keeps its estimate within a small bias up to about a tenth
#: of the poses contaminated; beyond a quarter the outliers are a part of the data the model does not have.
OUTLIER_SHARE_DOUBTFUL = 0.10
OUTLIER_SHARE_POOR = 0.25
#: ``R = mean |dp|^2 / mean tr(J Sigma J^T)``: below 2 the calibrated model is expected no better than nominal;
#: below this its expected rms error is more than 1 / sqrt(2) of the nominal model's (``1 / sqrt(R - 1)``).
RATIO_POOR = 2.0
RATIO_DOUBTFUL = 3.0
#: Random in-limit configurations the prediction is judged at (a fixed seed: one result, one verdict).
N_CONFIGURATIONS = 500
SEED = 0


def chi2_quantile(p: float, dof: int) -> float:
    """The ``p`` quantile of the chi-square distribution with ``dof`` degrees of freedom (Wilson-Hilferty: the
    cube root of chi-square / dof is nearly normal; within 0.6 % of the exact quantile from 10 degrees of
    freedom on, which a calibration always has)."""
    lo, hi = -10.0, 10.0
    for _ in range(100):  # the standard normal's p quantile, by bisection on erfc
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 0.5 * math.erfc(mid / math.sqrt(2.0)) > 1.0 - p else (lo, mid)
    z, c = 0.5 * (lo + hi), 2.0 / (9.0 * dof)
    return dof * (1.0 - c + z * math.sqrt(c)) ** 3


def worst(verdicts: list[str]) -> str:
    """The worst of ``verdicts`` (``ok`` when empty)."""
    return max(verdicts, key=VERDICTS.index, default="ok")


@dataclass(frozen=True)
class Generalisation:
    """The verdict, its reasons (one sentence each, worst first) and the numbers they rest on.

    ``reduced_chi2``: plain reduced chi-square of the data rows; ``chi2_limit``: its
    :data:`CHI2_QUANTILE` quantile at ``dof``; ``outlier_share``: poses beyond the outlier threshold over
    all poses; ``seating_at_bound``; ``predicted_error`` (m): rms over random in-limit configurations of the
    calibrated model's covariance-predicted position error (parameters' part); ``nominal_change`` (m): rms
    of the position change from nominal there; ``ratio``: ``nominal_change^2 / predicted_error^2``.
    """

    verdict: str
    reasons: tuple[str, ...] = ()
    reduced_chi2: float = float("nan")
    chi2_limit: float = float("nan")
    outlier_share: float = float("nan")
    seating_at_bound: bool = False
    predicted_error: float = float("nan")
    nominal_change: float = float("nan")
    ratio: float = float("nan")
    signals: Mapping[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.verdict == "ok"

    def line(self) -> str:
        """One line: ``generalisation: doubtful (reason; reason)``."""
        return f"generalisation: {self.verdict}" + (f" ({'; '.join(self.reasons)})" if self.reasons else "")

    def to_json(self) -> dict[str, Any]:
        def number(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {"verdict": self.verdict, "reasons": list(self.reasons), "signals": dict(self.signals),
                "reduced_chi2": number(self.reduced_chi2), "chi2_limit": number(self.chi2_limit),
                "outlier_share": number(self.outlier_share), "seating_at_bound": self.seating_at_bound,
                "predicted_error": number(self.predicted_error), "nominal_change": number(self.nominal_change),
                "ratio": number(self.ratio)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Generalisation:
        def number(v: Any) -> float:
            return float("nan") if v is None else float(v)

        return cls(verdict=str(data["verdict"]), reasons=tuple(str(r) for r in data.get("reasons", [])),
                   reduced_chi2=number(data.get("reduced_chi2")), chi2_limit=number(data.get("chi2_limit")),
                   outlier_share=number(data.get("outlier_share")),
                   seating_at_bound=bool(data.get("seating_at_bound", False)),
                   predicted_error=number(data.get("predicted_error")),
                   nominal_change=number(data.get("nominal_change")), ratio=number(data.get("ratio")),
                   signals={str(k): str(v) for k, v in dict(data.get("signals", {})).items()})


def prediction(result: CalibrationResult, n: int = N_CONFIGURATIONS, seed: int = SEED) -> tuple[float, float]:
    """(predicted error, nominal change), m: rms over ``n`` random in-limit configurations of the calibrated
    model's parameter-part position error ``sqrt(tr(J Sigma J^T))`` and of its change from nominal."""
    robot = [name for name in result.names if name in result.nominal.parameter_names]
    model = result.identified
    # a continuous joint (no limits) turns once round
    lower = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    upper = np.where(np.isfinite(model.upper), model.upper, np.pi)
    q = np.random.default_rng(seed).uniform(lower, upper, (n, model.n_joints))
    dp = tool_positions(model, q) - tool_positions(result.nominal, q)
    change = float(np.sqrt(np.mean(np.sum(dp**2, axis=1))))
    if not robot:
        return 0.0, change
    # parameters the weak priors toward nominal determine are as unknown to the nominal model as to the
    # calibrated one, and the calibration leaves them there: judged with them known (the conditional covariance)
    shares = result.prior_shares()
    by_prior = [n for n in robot if n in result.weak_prior_names and shares.get(n, {}).get("determined_by") == "prior"]
    robot = [n for n in robot if n not in by_prior]
    if not robot:
        return 0.0, change
    cols = [result.names.index(name) for name in robot]
    cov = result.covariance[np.ix_(cols, cols)]
    if by_prior:
        other = [result.names.index(name) for name in by_prior]
        cross = result.covariance[np.ix_(cols, other)]
        cov = cov - cross @ np.linalg.pinv(result.covariance[np.ix_(other, other)]) @ cross.T
    jac = jacobians(model, q, tuple(robot)).parameters  # (n, 3, k)
    var = np.einsum("nik,kl,nil->n", jac, cov, jac)
    return float(np.sqrt(max(float(np.mean(var)), 0.0))), change


def generalisation(result: CalibrationResult) -> Generalisation:
    """The verdict on ``result`` (see the module docstring); ``poor`` for a result without a covariance."""
    if not result.status.ok or not np.all(np.isfinite(result.covariance)):
        return Generalisation("poor", (f"no covariance: {result.message}",), signals={"status": "poor"})
    signals: dict[str, str] = {}
    reasons: list[tuple[str, str]] = []
    if not result.converged:
        signals["status"] = "doubtful"
        reasons.append(("doubtful",
                        f"the solve did not converge ({result.status}): its estimates are where LM stopped"))
    red, dof = result.reduced_chi2, result.dof
    limit = chi2_quantile(CHI2_QUANTILE, dof) / dof if dof > 0 else float("nan")
    basis = result.diagnostics.covariance_basis
    inlier = basis.value if basis is not None else result.reduced_chi2_inliers
    if math.isfinite(inlier):
        if math.isfinite(limit) and inlier > limit:
            # the statistic of rows cut at 3 sigma saturates near 3: the size is the plain one's
            size = max(inlier, red) if math.isfinite(red) else inlier
            signals["residuals"] = "poor" if size > CHI2_POOR else "doubtful"
            reasons.append((signals["residuals"],
                            f"model inadequacy: the poses within 3 sigma have reduced chi-square {inlier:.3g}, beyond "
                            f"its {CHI2_QUANTILE:.1%} quantile {limit:.3g} at {dof} degrees of freedom (every row: "
                            f"{red:.3g}, residual rms {math.sqrt(size):.2g}x the noise)"))
    elif math.isfinite(red) and math.isfinite(limit) and red > limit:  # no statistic of the inliers: too few
        signals["residuals"] = "poor" if red > CHI2_POOR else "doubtful"
        reasons.append((signals["residuals"],
                        f"model inadequacy: too few poses within 3 sigma for their statistic, and the reduced "
                        f"chi-square of every data row is {red:.4g} (residual rms {math.sqrt(red):.2g}x the noise "
                        "model's)"))
    share = float("nan")
    if result.has_poses and result.n_poses:
        share = len(result.outlier_list) / result.n_poses
        if share > OUTLIER_SHARE_DOUBTFUL:
            signals["outliers"] = "poor" if share > OUTLIER_SHARE_POOR else "doubtful"
            reasons.append((signals["outliers"],
                            f"model inadequacy: {share:.1%} of the poses are outliers (beyond "
                            f"{result.outlier_threshold_text()}; the noise model expects "
                            f"{result.outliers_expected:.2g} poses)"))
    seat = result.diagnostics.seating
    # 0 is a bound only when the residuals are beyond the noise model (the joint noise alone does not explain them)
    at_bound = seat is not None and seat.estimated and (
        seat.sigma >= SEATING_MAX * 0.999 or (seat.sigma <= 0.0 and math.isfinite(red) and red > limit))
    if at_bound and seat is not None:
        signals["seating"] = "poor"
        reasons.append(("poor", f"model inadequacy: the seating estimate sits at a bound of its search "
                                f"({seat.sigma * 1e6:.0f} um per axis)"))
    predicted, change = prediction(result)
    ratio = change**2 / predicted**2 if predicted > 0 else math.inf
    if ratio < RATIO_DOUBTFUL:
        signals["prediction"] = "poor" if ratio < RATIO_POOR else "doubtful"
        reasons.append((signals["prediction"],
                        f"prediction: at random in-limit configurations the calibrated model's predicted error "
                        f"{predicted * 1e6:.0f} um (rms, from its covariance) against a change from nominal of "
                        f"{change * 1e6:.0f} um: " + ("expected no better than nominal" if ratio < RATIO_POOR
                                                      else "expected to keep more than 70 % of nominal's rms error")))
    reasons.sort(key=lambda r: -VERDICTS.index(r[0]))
    return Generalisation(worst([v for v, _ in reasons]), tuple(text for _, text in reasons), reduced_chi2=red,
                          chi2_limit=limit, outlier_share=share, seating_at_bound=at_bound,
                          predicted_error=predicted, nominal_change=change, ratio=ratio, signals=signals)
