"""Which poses the noise model does not explain, with a threshold that grows with the number of poses.

A fixed 3-sigma line flags 0.27 % of perfectly Gaussian poses: 547 of
200,000. Instead each pose is flagged when its whitened size ``z`` is
beyond the level that all ``N`` poses of data following the noise model
cross with probability :data:`FALSE_ALARM` together (so about 0.05 poses are
flagged by chance, whatever ``N``), and never below
:data:`~graphcal.estimation.options.OUTLIER_THRESHOLD` (3) sigma. Sphere
poses have a signed 1-D ``z`` (standard normal); socket poses the
Mahalanobis norm of a 3-D residual (chi with 3 degrees of freedom).
"""

from __future__ import annotations

import math

import numpy as np

from graphcal.estimation.options import OUTLIER_THRESHOLD

#: Probability that a solve of data following the noise model flags any pose at all.
FALSE_ALARM = 0.05


def tail(t: float, dims: int) -> float:
    """P(|z| > t) for the norm of a ``dims``-D standard normal (``dims`` 1 or 3)."""
    if dims == 1:
        return math.erfc(t / math.sqrt(2.0))
    if dims == 3:
        return math.erfc(t / math.sqrt(2.0)) + math.sqrt(2.0 / math.pi) * t * math.exp(-0.5 * t * t)
    raise ValueError(f"residual dimension must be 1 or 3, got {dims}")


def threshold(n_poses: int, dims: int) -> float:
    """The flagging level (sigmas) for one pose of ``n_poses``: ``tail(t) = FALSE_ALARM / n_poses``, at least 3."""
    target = FALSE_ALARM / max(n_poses, 1)
    if tail(OUTLIER_THRESHOLD, dims) <= target:
        return OUTLIER_THRESHOLD
    lo, hi = OUTLIER_THRESHOLD, 40.0
    for _ in range(100):  # bisection: tail is decreasing in t
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if tail(mid, dims) > target else (lo, mid)
    return hi


def equivalent_threshold(k: float, dims: int) -> float:
    """The level (sigmas) on the norm of a ``dims``-D whitened residual with the tail of ``k`` on a 1-D one.

    A robust threshold is given in 1-D sigmas (3: 0.27 % of clean rows beyond it); the Mahalanobis norm of a
    clean 3-D socket residual is chi with 3 degrees of freedom and exceeds 3 for 2.9 % of clean poses, so
    the M-estimator of a 3-row pose uses the chi quantile of the same tail (3.76 for ``k`` 3).
    """
    if dims == 1 or not math.isfinite(k):
        return k
    target = tail(k, 1)
    lo, hi = k, k + 40.0
    for _ in range(100):  # bisection: tail is decreasing in t, and tail(k, 3) > tail(k, 1)
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if tail(mid, dims) > target else (lo, mid)
    return 0.5 * (lo + hi)


def pose_thresholds(dims: np.ndarray) -> np.ndarray:
    """Per pose (``dims`` (N,) of 1 or 3): its flagging level in sigmas."""
    dims = np.asarray(dims, dtype=int)
    out = np.empty(dims.size)
    for d in (1, 3):
        out[dims == d] = threshold(dims.size, d)
    return out


def expected_by_chance(dims: np.ndarray) -> float:
    """How many poses data following the noise model would have flagged, on average."""
    dims = np.asarray(dims, dtype=int)
    return float(sum(tail(t, int(d)) for t, d in zip(pose_thresholds(dims), dims, strict=True)))
