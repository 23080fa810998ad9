"""Accuracy of one model against a verification measurement (thesis 5.5, ISO 9283).

:class:`ModelErrors` holds one model's errors, measured minus predicted,
expressed along the axes of the model's robot base frame (as thesis Tables
5.5-5.7): position ``dp = R_b^T (p_measured - p_predicted)``, orientation
``dg = R_b^T log(R_measured R_predicted^T)`` (rotation vector), with
``R_predicted = R_b R_k R_t`` (frames from :mod:`graphcal.verification.frames`).
:func:`position_accuracy` gives ISO 9283 pose accuracy AP_p and repeatability
RP_l over repeated visits, :func:`improvement` the reduction of an error in
percent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from graphcal.robot.model import RobotModel
from graphcal.verification.frames import FrameFit


@dataclass(frozen=True, eq=False)
class TargetAccuracy:
    """ISO 9283 position accuracy AP_p and repeatability RP_l per repeated target.

    For target j with n_j >= 2 visits, attained positions ``p_ji`` (measured)
    and commanded position ``c_j`` (the model's prediction, mapped into the
    measurement frame by the model's best-fit base; the mean over the visits
    when their joint readings differ):

    - ``AP_p = |mean_i p_ji - c_j|`` (distance of the barycentre from the command),
    - ``RP_l = mean(l) + 3 S_l`` with ``l_i = |p_ji - mean_i p_ji|`` and ``S_l``
      the sample std (n - 1) of the ``l_i``.

    Attributes
    ----------
    target, visits : (T,) int arrays
    accuracy, repeatability : (T,) arrays, m
    barycentre, commanded : (T, 3) arrays, m, measurement frame
    """

    target: np.ndarray
    visits: np.ndarray
    accuracy: np.ndarray
    repeatability: np.ndarray
    barycentre: np.ndarray
    commanded: np.ndarray

    @property
    def max(self) -> float:
        """Largest AP_p over the targets, m."""
        return float(np.max(self.accuracy))

    @property
    def mean(self) -> float:
        """Mean AP_p over the targets, m."""
        return float(np.mean(self.accuracy))

    def to_json(self) -> dict[str, Any]:
        return {
            "max": self.max,
            "mean": self.mean,
            "per_target": [
                {"target": int(t), "visits": int(n), "ap": float(a), "rp": float(r)}
                for t, n, a, r in zip(self.target, self.visits, self.accuracy, self.repeatability, strict=True)
            ],
        }


def position_accuracy(attained: np.ndarray, commanded: np.ndarray, target: np.ndarray) -> TargetAccuracy | None:
    """ISO 9283 AP_p and RP_l of every target visited at least twice (None when none is).

    Parameters
    ----------
    attained : (N, 3) array, m: measured positions, one per visit
    commanded : (N, 3) array, m: commanded position of each visit, same frame
    target : (N,) int array: target id of each visit
    """
    attained = np.asarray(attained, dtype=float)
    commanded = np.asarray(commanded, dtype=float)
    target = np.asarray(target)
    ids, counts = np.unique(target, return_counts=True)
    ids = ids[counts >= 2]
    if ids.size == 0:
        return None
    visits, ap, rp, bary, cmd = [], [], [], [], []
    for tid in ids:
        sel = target == tid
        p = attained[sel]
        b = p.mean(axis=0)
        c = commanded[sel].mean(axis=0)
        dist = np.linalg.norm(p - b, axis=1)
        visits.append(int(sel.sum()))
        ap.append(float(np.linalg.norm(b - c)))
        rp.append(float(dist.mean() + 3.0 * dist.std(ddof=1)))
        bary.append(b)
        cmd.append(c)
    return TargetAccuracy(target=ids.astype(int), visits=np.asarray(visits), accuracy=np.asarray(ap),
                          repeatability=np.asarray(rp), barycentre=np.asarray(bary), commanded=np.asarray(cmd))


@dataclass(frozen=True, eq=False)
class ModelErrors:
    """One model's verification errors. SI units.

    Attributes
    ----------
    label : str
        ``"nominal"``, ``"calibrated"`` or ``"model"``.
    model : RobotModel
    fit : FrameFit
    predicted : (N, 3) array, m
        The model's predicted measured points in the measurement frame.
    predicted_rotation : (N, 3, 3) array or None
        Predicted measured orientations (``R_b R_k R_t``), measurement frame.
    position_error : (N, 3) array, m
        ``dp`` along the model's base axes.
    orientation_error : (N, 3) array or None, rad
        ``dg`` along the model's base axes.
    accuracy : TargetAccuracy or None
        ISO 9283 AP_p over repeated visits.
    """

    label: str
    model: RobotModel
    fit: FrameFit
    predicted: np.ndarray
    predicted_rotation: np.ndarray | None
    position_error: np.ndarray
    orientation_error: np.ndarray | None
    accuracy: TargetAccuracy | None

    @property
    def position_norm(self) -> np.ndarray:
        """|dp| per pose, (N,) m."""
        return np.linalg.norm(self.position_error, axis=1)

    @property
    def orientation_norm(self) -> np.ndarray | None:
        """|dg| per pose, (N,) rad, or None."""
        return None if self.orientation_error is None else np.linalg.norm(self.orientation_error, axis=1)

    def as_dict(self) -> dict[str, float]:
        """The table entries, SI: ``dpx..dpz`` (mean |.|), ``dp_mean/rms/max``, ``dgx..``, ``dg_..``, AP."""
        dp = self.position_error
        n = self.position_norm
        out = {"dpx": float(np.mean(np.abs(dp[:, 0]))), "dpy": float(np.mean(np.abs(dp[:, 1]))),
               "dpz": float(np.mean(np.abs(dp[:, 2]))), "dp_mean": float(n.mean()),
               "dp_rms": float(np.sqrt(np.mean(n**2))), "dp_max": float(n.max())}
        if self.orientation_error is not None:
            dg = self.orientation_error
            g = np.linalg.norm(dg, axis=1)
            out.update({"dgx": float(np.mean(np.abs(dg[:, 0]))), "dgy": float(np.mean(np.abs(dg[:, 1]))),
                        "dgz": float(np.mean(np.abs(dg[:, 2]))), "dg_mean": float(g.mean()),
                        "dg_rms": float(np.sqrt(np.mean(g**2))), "dg_max": float(g.max())})
        if self.accuracy is not None:
            out.update({"ap_max": self.accuracy.max, "ap_mean": self.accuracy.mean})
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "robot": self.model.name,
            **self.as_dict(),
            "frames": self.fit.to_json(),
            "accuracy": None if self.accuracy is None else self.accuracy.to_json(),
        }



def improvement(before: float, after: float) -> float:
    """Reduction of an error from ``before`` to ``after``, percent (NaN when ``before`` is not positive)."""
    return 100.0 * (1.0 - after / before) if before > 0 else math.nan


def thesis_improvement(before: Sequence[float], after: Sequence[float]) -> float:
    """The thesis's improvement (section 5.5, the percentages under Tables 5.6 and 5.7), percent:
    ``1 - ||after|| / ||before||`` of the vectors of per-axis mean absolute errors
    ``(mean|dx|, mean|dy|, mean|dz|)`` (NaN when ``before`` is zero).

    It differs from :func:`improvement` of the mean 3-D error: the per-axis means are taken first, so
    errors that change sign along the path count less."""
    return improvement(float(np.linalg.norm(before)), float(np.linalg.norm(after)))
