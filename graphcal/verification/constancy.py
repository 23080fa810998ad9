"""The thesis's checks of the ball-bar during an experiment (5.4): a constant rod, a still fixed point.

Both use a tracker (the thesis: a Nikon K600 and a diode) recording one
point while the robot runs its program.

- **Rod constancy** (Table 5.4): a diode on the cardan joint stays at a
  constant distance from the gimbal centre when the rod neither bends nor
  slips, so its positions lie on a sphere. :func:`rod_constancy` fits the
  sphere (eq. 3.1: the algebraic least-squares fit, then Gauss-Newton on the
  geometric distances) and reports the residuals ``|p - c| - R``: their sum
  of absolute values (the thesis's "residual"), rms and maximum, and the
  fraction of points within ``band`` (default the tracker's 90 um).
- **Fixed point** (Fig. 5.8): a diode on the gimbal must not move.
  :func:`fixed_point` reports the deviations from the mean position: rms,
  maximum, per-axis range and the fraction within ``band``.

The band says how the points compare with the tracker's tolerance; the
verdict judges *change*, not noise. With the tracker's noise std
(``noise``, or estimated from the successive differences of the points,
taken in the order they were recorded) each check tests its series for a
step or drift in time (:func:`drift_statistic`: the largest excursion of
the cumulative sum of the deviations from their mean, in units of
``noise * sqrt(N)``, whose distribution for white noise is Kolmogorov's; a
change above :data:`DRIFT_LIMIT`, its 0.1 % level) and, for the rod, for
structure with the pose (the residual fitted by the five degree-2
spherical harmonics of the direction from the centre, whose sum of squares
over ``noise**2`` is chi-square with 5 degrees of freedom for noise alone;
a change above :data:`POSE_LIMIT`, its 0.1 % level; degrees 0 and 1 are the
fit's radius and centre). The verdict names the evidence and
:attr:`RodConstancy.changed` / :attr:`FixedPoint.changed` say whether a
change was found (the command exits 1 then).

The tracker file is a CSV with ``px, py, pz`` (m, any frame) and a header
row; other columns are ignored. SI units.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from graphcal.data.tables import read_table
from graphcal.errors import DatasetError
from graphcal.lazy import pandas as pd
from graphcal.protocol import Reportable, dataclass_from, plain
from graphcal.units import ROD, TRACKER

#: the thesis's tracker tolerance (Nikon K600, 90 um): the default band of both checks, m
TRACKER_BAND = 90e-6
#: Points whose smallest spread is below this fraction of their largest lie on one plane: no sphere.
SPHERE_SPREAD = 1e-9
#: What to do with a tracker file in mm.
MM_FIX = "the positions look like mm: a tracker CSV is in m (divide px, py, pz by 1000)"
#: the 0.1 % level of the supremum of a Brownian bridge (Kolmogorov's distribution): a larger
#: :func:`drift_statistic` is a change in time, not noise
DRIFT_LIMIT = 1.949
#: the 0.1 % level of chi-square with 5 degrees of freedom: a larger pose statistic is structure, not noise
POSE_LIMIT = 20.52


def noise_from_differences(series: np.ndarray) -> float:
    """The noise std of ``series`` (N,) or (N, k) from its successive differences (robust: the median absolute
    difference over ``0.6745 sqrt 2``), which a slow drift or a few steps barely move; per column for (N, k)."""
    d = np.diff(np.asarray(series, dtype=float), axis=0)
    return np.median(np.abs(d - np.median(d, axis=0)), axis=0) / (0.6745 * np.sqrt(2.0))


def drift_statistic(series: np.ndarray, noise: float) -> float:
    """``max_k |sum_{i <= k} (x_i - mean)| / (noise sqrt N)`` of ``series`` (N,) in recorded order: about 1 for
    white noise of std ``noise`` (its 0.1 % level :data:`DRIFT_LIMIT`), far more for a step or a drift."""
    x = np.asarray(series, dtype=float)
    return float(np.max(np.abs(np.cumsum(x - x.mean()))) / (noise * np.sqrt(x.size)))


def pose_statistic(residual: np.ndarray, directions: np.ndarray, noise: float) -> float:
    """The sum of squares of ``residual`` (N,) fitted by the degree-2 spherical harmonics of the unit
    ``directions`` (N, 3), over ``noise**2``: chi-square with 5 degrees of freedom for noise alone."""
    x, y, z = np.asarray(directions, dtype=float).T
    basis = np.column_stack([x * y, y * z, x * z, x * x - y * y, 3 * z * z - 1])
    coef, *_ = np.linalg.lstsq(basis, residual, rcond=None)
    return float(np.sum((basis @ coef) ** 2) / noise**2)


def _noise(given: float | None, estimated: float, source: str) -> tuple[float, bool]:
    """The noise std used (m) and whether it was estimated."""
    if given is not None:
        if not given > 0:
            raise DatasetError(f"{source}: noise must be positive (m), got {given}")
        return float(given), False
    if not estimated > 0:
        raise DatasetError(f"{source}: the points repeat exactly: give the tracker's noise (m)")
    return float(estimated), True


def load_points(path: Path | str) -> np.ndarray:
    """The ``px, py, pz`` columns (N, 3) m of a tracker CSV; one-line errors name the file, row and column."""
    table = read_table(Path(path), "a header row px,py,pz and one row per tracker measurement (m)")
    missing = [c for c in ("px", "py", "pz") if c not in table.header]
    if missing:
        raise DatasetError(f"{path}: missing column(s) {', '.join(missing)} (the tracked point, m)")
    points = table.numeric(["px", "py", "pz"])
    table.check_plausible(points, ["px", "py", "pz"], TRACKER, MM_FIX)
    if points.shape[0] < 4:
        raise DatasetError(f"{path}: {points.shape[0]} point(s); a sphere fit needs at least 4")
    return points


def _points(points: np.ndarray, source: str) -> np.ndarray:
    """Tracker points (N, 3) m given as an array: at least 4, each coordinate a plausible tracker position."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 4:
        raise DatasetError(f"{source}: tracker points must be (N, 3) with N >= 4, got shape {p.shape}")
    bad = ~TRACKER.plausible(p)
    if bad.any():
        k, c = (int(v) for v in np.argwhere(bad)[0])
        raise DatasetError(f"{source}: point {k + 1}: {TRACKER.problem(p[k, c], 'p' + 'xyz'[c])}")
    return p


def fit_sphere(points: np.ndarray, iterations: int = 20) -> tuple[np.ndarray, float]:
    """Centre (3,) m and radius m of the sphere through ``points`` (N, 3): eq. 3.1's algebraic fit
    ``|p|^2 = 2 p.c + (R^2 - |c|^2)`` by linear least squares, then Gauss-Newton on ``|p - c| - R``.

    Points on one plane determine no sphere (on a circle its centre could be anywhere on the circle's
    axis): they are a :class:`DatasetError`, as is a fit that does not converge.
    """
    p = np.asarray(points, dtype=float)
    spread = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    if not spread[-1] > SPHERE_SPREAD * spread[0]:
        raise DatasetError(f"the {len(p)} tracker points lie on one plane (spread {spread[-1]:.3g} m across it, "
                           f"{spread[0]:.3g} m along it): they determine no sphere; record over a cap of the sphere")
    centre, radius = round_fit(p, iterations)
    if not (np.all(np.isfinite(centre)) and np.isfinite(radius)):
        raise DatasetError(f"the sphere fit of the {len(p)} tracker points does not converge")
    return centre, radius


def round_fit(points: np.ndarray, iterations: int) -> tuple[np.ndarray, float]:
    """Centre (d,) and radius of the circle (d = 2) or sphere (d = 3) through ``points`` (N, d), in their
    unit: the algebraic fit ``|p|^2 = 2 p.c + (R^2 - |c|^2)`` by linear least squares, then at most
    ``iterations`` Gauss-Newton steps on ``|p - c| - R``."""
    a = np.column_stack([2.0 * points, np.ones(len(points))])
    x = np.linalg.lstsq(a, np.sum(points**2, axis=1), rcond=None)[0]
    centre = x[:-1]
    radius = float(np.sqrt(max(x[-1] + centre @ centre, 0.0)))
    for _ in range(iterations):
        d = points - centre
        dist = np.linalg.norm(d, axis=1)
        jac = np.column_stack([-d / dist[:, None], -np.ones(len(points))])
        step = np.linalg.lstsq(jac, -(dist - radius), rcond=None)[0]
        centre, radius = centre + step[:-1], radius + float(step[-1])
        if np.linalg.norm(step) < 1e-15:
            break
    return centre, radius


@dataclass(frozen=True, eq=False)
class RodConstancy(Reportable):
    """Thesis Table 5.4: the sphere fit of a point on the cardan joint. ``residual`` (N,) m is ``|p - c| - R``."""

    source: str
    centre: np.ndarray
    radius: float
    residual: np.ndarray
    band: float
    noise: float = TRACKER_BAND / 3  #: the tracker's noise std used by the verdict, m
    noise_estimated: bool = False  #: whether ``noise`` was estimated from the points
    drift: float = 0.0  #: :func:`drift_statistic` of the residual
    pose: float = 0.0  #: :func:`pose_statistic` of the residual

    @property
    def n_points(self) -> int:
        return int(self.residual.size)

    @property
    def changed(self) -> bool:
        """Whether the residual steps or drifts in time, or follows the pose, beyond its noise."""
        return self.drift > DRIFT_LIMIT or self.pose > POSE_LIMIT

    @property
    def within_band(self) -> float:
        """Fraction of points with ``|residual| <= band``."""
        return float(np.mean(np.abs(self.residual) <= self.band))

    def summary(self) -> dict[str, float]:
        r = np.abs(self.residual)
        return {"points": self.n_points, "radius": self.radius, "residual_sum": float(r.sum()),
                "residual_sum_squares": float(np.sum(r**2)),
                "residual_rms": float(np.sqrt(np.mean(r**2))), "residual_max": float(r.max()),
                "within_band": self.within_band, "band": self.band, "noise": self.noise,
                "noise_estimated": self.noise_estimated, "drift": self.drift, "pose": self.pose,
                "changed": self.changed}

    def table(self) -> pd.DataFrame:
        """One row per point: ``residual`` (m)."""
        return pd.DataFrame({"residual": self.residual}, index=pd.RangeIndex(self.n_points, name="point"))

    def report(self) -> str:
        s = self.summary()
        return "\n".join([
            f"[[Rod constancy]] {self.source}: {self.n_points} tracker points of the cardan joint (thesis Table 5.4)",
            f"    sphere fit (eq. 3.1) = centre [{', '.join(f'{v:.6f}' for v in self.centre)}] m, "
            f"radius {self.radius:.6f} m",
            f"    residual |p - c| - R = sum of squares {s['residual_sum_squares'] * 1e6:.4g} mm^2 (lsqnonlin's "
            f"residual: the thesis's Table 5.4 number), sum {s['residual_sum'] * 1e3:.4g} mm, "
            f"rms {s['residual_rms'] * 1e6:.4g} um, max {s['residual_max'] * 1e6:.4g} um",
            f"    within the band      = {s['within_band'] * 100:.2f} % of the points within "
            f"{self.band * 1e6:g} um",
            _noise_line(self.noise, self.noise_estimated),
            f"    in time              = drift {self.drift:.2f} (noise alone: below {DRIFT_LIMIT}, its 0.1 % level)",
            f"    with the pose        = chi-square {self.pose:.1f} of the 5 degree-2 terms (noise alone: below "
            f"{POSE_LIMIT}, its 0.1 % level)",
            f"    verdict              = {self._verdict()}",
        ]) + "\n"

    def _verdict(self) -> str:
        if not self.changed:
            return "the rod length is constant: the residual is the tracker's noise"
        evidence = [f"steps or drifts in time (drift {self.drift:.1f})" if self.drift > DRIFT_LIMIT else "",
                    f"follows the pose (chi-square {self.pose:.1f})" if self.pose > POSE_LIMIT else ""]
        return ("CHANGE: the residual " + " and ".join(filter(None, evidence))
                + ": the rod bends or slips, or the fixed point moves (run the fixed-point check)")

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.report())}</pre>\n{self.table().to_html(max_rows=20)}"

    def to_json(self) -> dict:
        return {"source": self.source, "centre": self.centre.tolist(), **self.summary(),
                "residual": plain(self.residual)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RodConstancy:
        """The check :meth:`to_json` wrote."""
        return dataclass_from(cls, data)


@dataclass(frozen=True, eq=False)
class FixedPoint(Reportable):
    """Thesis Fig. 5.8: a point on the gimbal during the experiment. ``deviation`` (N, 3) m from the mean."""

    source: str
    mean: np.ndarray
    deviation: np.ndarray
    band: float
    noise: np.ndarray = field(default_factory=lambda: np.full(3, TRACKER_BAND / 3))  #: per axis, m
    noise_estimated: bool = False  #: whether ``noise`` was estimated from the points
    drift: np.ndarray = field(default_factory=lambda: np.zeros(3))  #: :func:`drift_statistic` per axis

    @property
    def changed(self) -> bool:
        """Whether the point steps or drifts in time beyond its noise along an axis."""
        return bool(np.max(self.drift) > DRIFT_LIMIT)

    @property
    def distance(self) -> np.ndarray:
        """``|p - mean|`` (N,) m."""
        return np.linalg.norm(self.deviation, axis=1)

    @property
    def within_band(self) -> float:
        return float(np.mean(self.distance <= self.band))

    def summary(self) -> dict[str, float]:
        d = self.distance
        span = np.ptp(self.deviation, axis=0)
        return {"points": int(d.size), "rms": float(np.sqrt(np.mean(d**2))), "max": float(d.max()),
                "range_x": float(span[0]), "range_y": float(span[1]), "range_z": float(span[2]),
                "within_band": self.within_band, "band": self.band,
                **{f"noise_{c}": float(v) for c, v in zip("xyz", self.noise, strict=True)},
                "noise_estimated": self.noise_estimated,
                **{f"drift_{c}": float(v) for c, v in zip("xyz", self.drift, strict=True)}, "changed": self.changed}

    def table(self) -> pd.DataFrame:
        """One row per point: ``dx, dy, dz`` (m) from the mean and ``distance`` (m)."""
        return pd.DataFrame({"dx": self.deviation[:, 0], "dy": self.deviation[:, 1], "dz": self.deviation[:, 2],
                             "distance": self.distance}, index=pd.RangeIndex(len(self.distance), name="point"))

    def report(self) -> str:
        s = self.summary()
        moved = [f"{c} (drift {v:.1f})" for c, v in zip("xyz", self.drift, strict=True) if v > DRIFT_LIMIT]
        still = ("the fixed point stays still: its scatter is the tracker's noise" if not moved else
                 f"CHANGE: the point steps or drifts in time along {', '.join(moved)}: fasten the gimbal")
        return "\n".join([
            f"[[Fixed point]] {self.source}: {s['points']} tracker points of the gimbal (thesis Fig. 5.8)",
            f"    mean position        = [{', '.join(f'{v:.6f}' for v in self.mean)}] m",
            f"    distance from it     = rms {s['rms'] * 1e6:.4g} um, max {s['max'] * 1e6:.4g} um; range x "
            f"{s['range_x'] * 1e6:.4g}, y {s['range_y'] * 1e6:.4g}, z {s['range_z'] * 1e6:.4g} um",
            f"    within the band      = {s['within_band'] * 100:.2f} % of the points within {self.band * 1e6:g} um",
            _noise_line(self.noise, self.noise_estimated),
            f"    in time              = drift x {self.drift[0]:.2f}, y {self.drift[1]:.2f}, z {self.drift[2]:.2f} "
            f"(noise alone: below {DRIFT_LIMIT}, its 0.1 % level)",
            f"    verdict              = {still}",
        ]) + "\n"

    def _repr_html_(self) -> str:
        return f"<pre>{html.escape(self.report())}</pre>\n{self.table().to_html(max_rows=20)}"

    def to_json(self) -> dict:
        return {"source": self.source, "mean": self.mean.tolist(), **self.summary(),
                "noise": plain(self.noise), "drift": plain(self.drift), "deviation": plain(self.deviation)}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> FixedPoint:
        """The check :meth:`to_json` wrote."""
        return dataclass_from(cls, data)


def _noise_line(noise, estimated: bool) -> str:
    values = ", ".join(f"{v * 1e6:.3g}" for v in np.atleast_1d(noise))
    how = "estimated from the successive differences" if estimated else "given"
    return f"    tracker noise        = {values} um ({how})"


def rod_constancy(points: np.ndarray | Path | str, band: float = TRACKER_BAND,
                  noise: float | None = None) -> RodConstancy:
    """Table 5.4's check on tracker points (N, 3) m of the cardan joint (or a tracker CSV), in recorded order;
    ``noise`` the tracker's noise std (m; None: estimated from the points)."""
    source = str(points) if isinstance(points, (str, Path)) else "<points>"
    p = load_points(points) if isinstance(points, (str, Path)) else _points(points, source)
    if not band > 0:
        raise DatasetError(f"the band must be positive (m), got {band}")
    try:
        centre, radius = fit_sphere(p)
    except DatasetError as exc:
        raise DatasetError(f"{source}: {exc}") from None
    if not ROD.plausible(radius):
        raise DatasetError(f"{source}: the sphere through the points has radius {radius:.6g} m, not a plausible rod "
                           f"length ({ROD.reason}): the points are not on a ball-bar's sphere")
    offset = p - centre
    residual = np.linalg.norm(offset, axis=1) - radius
    sigma, estimated = _noise(noise, float(noise_from_differences(residual)), source)
    return RodConstancy(source=source, centre=centre, radius=radius, residual=residual, band=band, noise=sigma,
                        noise_estimated=estimated, drift=drift_statistic(residual, sigma),
                        pose=pose_statistic(residual, offset / np.linalg.norm(offset, axis=1)[:, None], sigma))


def fixed_point(points: np.ndarray | Path | str, band: float = TRACKER_BAND,
                noise: float | None = None) -> FixedPoint:
    """Fig. 5.8's check on tracker points (N, 3) m of the gimbal (or a tracker CSV), in recorded order;
    ``noise`` the tracker's noise std (m, every axis; None: estimated per axis from the points)."""
    source = str(points) if isinstance(points, (str, Path)) else "<points>"
    p = load_points(points) if isinstance(points, (str, Path)) else _points(points, source)
    if not band > 0:
        raise DatasetError(f"the band must be positive (m), got {band}")
    mean = p.mean(axis=0)
    estimated = noise_from_differences(p)
    sigmas = [_noise(noise, float(e), source) for e in estimated]
    sigma = np.array([v for v, _ in sigmas])
    drift = np.array([drift_statistic(p[:, k], sigma[k]) for k in range(3)])
    return FixedPoint(source=source, mean=mean, deviation=p - mean, band=band, noise=sigma,
                      noise_estimated=noise is None, drift=drift)
