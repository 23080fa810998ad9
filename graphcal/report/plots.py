"""Plots of a calibration result, as :class:`matplotlib.figure.Figure` objects.

Every function builds a fresh ``Figure`` with its own Agg canvas and
returns it: nothing touches :mod:`matplotlib.pyplot` or its global state,
so the functions are safe in servers, tests and notebooks alike. Inputs
are SI (m, rad); axes show micrometres (um) and millimetres (mm), and
every axis label names its unit.

The plots:

- :func:`correlation_figure`: the correlation matrix of the estimates;
- :func:`residual_histogram_figure`: residuals (um) with the normal
  density expected from the per-pose sigmas, and the whitened residuals
  with N(0, 1);
- :func:`residual_index_figure`: residual (um) against pose index,
  coloured by fixture;
- :func:`sphere_figure`: thesis Figs 3.4/3.5, the tool points of the
  identified model on the fitted sphere, and their radial deviation from
  it for the nominal and the identified model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from graphcal.errors import GraphcalError
from graphcal.figures import IDENTIFIED_COLOUR, NOMINAL_COLOUR, fixture_colour, new_figure
from graphcal.robot.kinematics import tool_positions
from graphcal.units import MM, UM

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from graphcal.data.dataset import Dataset
    from graphcal.estimation.result import CalibrationResult
    from graphcal.robot.model import RobotModel


# ------------------------------------------------------------------ helpers


def radial_deviation(model: "RobotModel", q: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Distance of the tool points from a sphere's surface, m.

    Parameters
    ----------
    model : RobotModel
        Kinematic model giving the tool points ``p(q)``.
    q : (N, n_joints) array, rad
        Joint positions.
    centre : (3,) array, m
        Sphere centre in the base frame.
    radius : float, m
        Sphere radius (the rod length).

    Returns
    -------
    (N,) array, m
        ``||p(q) - centre|| - radius``: positive outside the sphere.
    """
    points = tool_positions(model, q)
    return np.linalg.norm(points - np.asarray(centre, dtype=float), axis=1) - radius


def fitted_poses(result: "CalibrationResult", dataset: "Dataset") -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (rad) and fixture ids of the poses the result was fitted to.

    Picks the dataset's poses by their poses.csv row (``result.rows``), so
    rows excluded from the fit are left out, in the result's order.

    Returns
    -------
    q : (N, n_joints) array, rad
    fixture_id : (N,) int array
    """
    index = {int(r): i for i, r in enumerate(dataset.rows)}
    missing = [int(r) for r in result.rows if int(r) not in index]
    if missing:
        raise GraphcalError(
            f"{dataset.path}: the dataset does not hold the result's poses (no row {missing[0]}); "
            "pass the dataset the result was solved from"
        )
    take = np.array([index[int(r)] for r in result.rows], dtype=int)
    if not np.array_equal(dataset.fixture_id[take], result.fixture_id):
        raise GraphcalError(f"{dataset.path}: the dataset's fixtures differ from the result's; "
                            "pass the dataset the result was solved from")
    return np.asarray(dataset.q)[take], np.asarray(dataset.fixture_id)[take]


def fitted_readings(result: "CalibrationResult", dataset: "Dataset") -> np.ndarray | None:
    """The positioner's readings ``e`` (N, m) rad of the poses the result was fitted to (None: no positioner)."""
    if dataset.e is None:
        return None
    index = {int(r): i for i, r in enumerate(dataset.rows)}
    return np.asarray(dataset.e)[[index[int(r)] for r in result.rows]]


def pose_centres(result: "CalibrationResult", dataset: "Dataset", fid: int, sel: np.ndarray,
                 identified: bool = True) -> np.ndarray:
    """The fitted centre of fixture ``fid`` (3,) m, or, carried by a positioner, each pose's centre (n, 3) m
    there: the fitted gimbal point carried by the identified (or the nominal) positioner."""
    centre = result.fixture_centre(fid)
    if result.positioner is None or fid not in result.positioner_fixtures:
        return centre
    positioner = result.positioner_identified if identified else result.positioner
    return positioner.fixture_points(fitted_readings(result, dataset)[sel], centre).centre


def sphere_deviations(result: "CalibrationResult", dataset: "Dataset") -> dict[str, np.ndarray]:
    """Radial deviation (m) of every fitted pose from its fixture's fitted sphere.

    Returns ``{"nominal": ..., "identified": ...}``, each (N,) in the
    result's pose order: the tool points of the nominal and of the
    identified model, both against the fitted centre
    ``result.fixture_centre(fid)`` and radius ``result.rod_length``. The
    identified deviation is the solver's residual.
    """
    q, fixture_id = fitted_poses(result, dataset)
    out = {"nominal": np.zeros(len(q)), "identified": np.zeros(len(q))}
    for fid in result.layout.fixture_ids:
        sel = fixture_id == fid
        out["nominal"][sel] = radial_deviation(result.nominal, q[sel], pose_centres(result, dataset, fid, sel, False),
                                               result.rod_length)
        out["identified"][sel] = radial_deviation(result.identified, q[sel], pose_centres(result, dataset, fid, sel),
                                                  result.rod_length)
    return out


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else float("nan")


# -------------------------------------------------------------- correlation
def correlation_figure(result: "CalibrationResult") -> Figure:
    """Heat map of the correlation matrix of the estimated quantities.

    Diverging colormap (``RdBu_r``) fixed to -1..1, every row and column
    labelled with its parameter name. Undefined entries (zero std) are
    left blank.
    """
    corr = result.correlation_matrix
    names = list(result.names)
    n = len(names)
    size = min(12.0, 3.0 + 0.28 * n)
    fig = new_figure(size + 1.2, size)
    ax = fig.add_subplot()
    image = ax.imshow(np.ma.masked_invalid(corr), cmap="RdBu_r", vmin=-1.0, vmax=1.0, interpolation="nearest")
    ticks = np.arange(n)
    font = 9 if n <= 24 else 7
    ax.set_xticks(ticks, names, rotation=90, fontsize=font)
    ax.set_yticks(ticks, names, fontsize=font)
    ax.set_xlabel("estimated parameter (name)")
    ax.set_ylabel("estimated parameter (name)")
    ax.set_title("Correlation of the estimates")
    bar = fig.colorbar(image, ax=ax, shrink=0.8)
    bar.set_label("correlation coefficient (dimensionless, -1 .. 1)")
    return fig


# ---------------------------------------------------------------- residuals
def expected_counts(x_um: np.ndarray, sigmas: np.ndarray, bin_width_um: float) -> np.ndarray:
    """Expected histogram height of zero-mean normal residuals with per-pose sigmas.

    Parameters
    ----------
    x_um : array, um
        Where to evaluate.
    sigmas : (N,) array, m
        Per-pose residual std.
    bin_width_um : float, um
        Histogram bin width.

    Returns
    -------
    array
        Poses per bin: ``bin_width * sum_i N(x; 0, sigma_i^2)`` (a mixture of
        normals, since every pose has its own std).
    """
    s = np.asarray(sigmas, dtype=float)[None, :] * UM
    x = np.asarray(x_um, dtype=float)[:, None]
    density = np.exp(-0.5 * (x / s) ** 2) / (s * np.sqrt(2.0 * np.pi))
    return bin_width_um * density.sum(axis=1)


def _bins(n: int) -> int:
    return int(np.clip(round(np.sqrt(n)), 10, 60))


def _residual_panel(ax: "Axes", result: "CalibrationResult") -> None:
    r = result.residuals * UM
    counts, edges, _ = ax.hist(r, bins=_bins(r.size), color=IDENTIFIED_COLOUR, alpha=0.6,
                               label=f"residuals (rms {result.residual_rms * UM:.2f} um)")
    width = float(edges[1] - edges[0])
    span = max(abs(edges[0]), abs(edges[-1]), 4.0 * float(np.median(result.sigmas)) * UM)
    x = np.linspace(-span, span, 400)
    ax.plot(x, expected_counts(x, result.sigmas, width), color="black", lw=1.5,
            label="expected: normal, per-pose sigmas")
    ax.set_xlabel("sphere residual ||p(q) - c|| - l (um)")
    ax.set_ylabel(f"poses per {width:.3g} um bin (count)")
    ax.set_title("Residuals")
    ax.legend(fontsize=8, loc="upper right")


def _whitened_panel(ax: "Axes", result: "CalibrationResult") -> None:
    w = result.whitened_residuals
    counts, edges, _ = ax.hist(w, bins=_bins(w.size), color="tab:green", alpha=0.6,
                               label=f"whitened (rms {_rms(w):.3f})")
    width = float(edges[1] - edges[0])
    span = max(abs(edges[0]), abs(edges[-1]), 4.0)
    x = np.linspace(-span, span, 400)
    ax.plot(x, w.size * width * np.exp(-0.5 * x**2) / np.sqrt(2.0 * np.pi), color="black", lw=1.5,
            label="expected: N(0, 1)")
    ax.set_xlabel("whitened residual r / sigma (dimensionless)")
    ax.set_ylabel(f"poses per {width:.3g} bin (count)")
    ax.set_title("Whitened residuals")
    ax.legend(fontsize=8, loc="upper right")


def residual_histogram_figure(result: "CalibrationResult") -> Figure:
    """Histogram of the residuals (um) and of the whitened residuals.

    Left: residuals in um with the density expected from the per-pose
    sigmas (a mixture of zero-mean normals). Right: residuals divided by
    their sigma, with the standard normal density.
    """
    fig = new_figure(11.0, 4.0)
    left, right = fig.subplots(1, 2)
    _residual_panel(left, result)
    _whitened_panel(right, result)
    return fig


def residual_index_figure(result: "CalibrationResult") -> Figure:
    """Residual (um) against pose index, coloured by fixture, with the +/-2 sigma band."""
    fig = new_figure(11.0, 4.0)
    ax = fig.add_subplot()
    index = np.arange(result.n_poses)
    band = 2.0 * result.sigmas * UM
    ax.scatter(np.concatenate([index, index]), np.concatenate([band, -band]), s=14, marker="_",
               color="0.65", linewidths=1.0, label="+/- 2 sigma of each pose")
    for fid in result.layout.fixture_ids:
        sel = result.fixture_id == fid
        ax.scatter(index[sel], result.residuals[sel] * UM, s=7, color=fixture_colour(fid),
                   label=f"fixture {fid} ({int(sel.sum())} poses)")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlabel("pose index (0-based, dataset order)")
    ax.set_ylabel("sphere residual (um)")
    ax.set_title("Residual against pose index")
    ax.set_xlim(-0.5, max(result.n_poses - 0.5, 0.5))
    ax.legend(fontsize=8, loc="upper right", ncols=2)
    return fig


# ------------------------------------------------------------------- sphere
def _wireframe(ax: "Axes", centre: np.ndarray, radius: float, colour: str) -> None:
    u = np.linspace(0.0, 2.0 * np.pi, 37)
    v = np.linspace(0.0, np.pi, 19)
    x = centre[0] + radius * np.outer(np.cos(u), np.sin(v))
    y = centre[1] + radius * np.outer(np.sin(u), np.sin(v))
    z = centre[2] + radius * np.outer(np.ones_like(u), np.cos(v))
    ax.plot_wireframe(x * MM, y * MM, z * MM, color=colour, linewidth=0.4, alpha=0.5)


def _equal_box(ax: "Axes", points_mm: np.ndarray) -> None:
    lo, hi = points_mm.min(axis=0), points_mm.max(axis=0)
    mid, half = (lo + hi) / 2.0, float(np.max(hi - lo)) / 2.0 or 1.0
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def _sphere_panel(ax: "Axes", result: "CalibrationResult", dataset: "Dataset") -> None:
    q, fixture_id = fitted_poses(result, dataset)
    points = tool_positions(result.identified, q)
    extent = [points * MM]
    for fid in result.layout.fixture_ids:
        sel = fixture_id == fid
        centre = result.fixture_centre(fid)
        carried = pose_centres(result, dataset, fid, sel)
        if carried.ndim == 2:  # on a positioner: each pose about its own centre, drawn about the first one's
            centre = carried[0]
            points[sel] = points[sel] - carried + centre
        _wireframe(ax, centre, result.rod_length, "0.45")
        ax.scatter(*(points[sel] * MM).T, s=5, color=fixture_colour(fid), depthshade=False,
                   label=f"fixture {fid}: {int(sel.sum())} poses" + (" (each about its positioner station's "
                                                                     "centre)" if carried.ndim == 2 else ""))
        ax.scatter(*(centre * MM), s=40, marker="+", color="black")
        extent.append(np.vstack([centre - result.rod_length, centre + result.rod_length]) * MM)
    _equal_box(ax, np.vstack(extent))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"Tool points p(q), identified model, on the fitted sphere\n"
                 f"(radius = rod length {result.rod_length * MM:.3f} mm; + = fitted centre)", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")


def _deviation_panel(ax: "Axes", result: "CalibrationResult", dataset: "Dataset") -> None:
    dev = sphere_deviations(result, dataset)
    index = np.arange(result.n_poses)
    ax.scatter(index, dev["nominal"] * UM, s=6, color=NOMINAL_COLOUR, alpha=0.7,
               label=f"nominal model (rms {_rms(dev['nominal']) * UM:.1f} um)")
    ax.scatter(index, dev["identified"] * UM, s=6, color=IDENTIFIED_COLOUR,
               label=f"identified model (rms {_rms(dev['identified']) * UM:.1f} um)")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlabel("pose index (0-based, dataset order)")
    ax.set_ylabel("radial deviation ||p(q) - c|| - l (um)")
    ax.set_title("Distance from the fitted sphere's surface (zoom on the surface, cf. thesis Fig. 3.5)",
                 fontsize=10)
    ax.legend(fontsize=8, loc="upper right")


def sphere_figure(result: "CalibrationResult", dataset: "Dataset") -> Figure:
    """Thesis Figs 3.4/3.5: the poses on the fitted sphere, and near its surface.

    Left: a 3-D scatter (mm) of the tool points ``p(q)`` of the identified
    model for every pose, with a wireframe of each fixture's fitted sphere
    (centre ``result.fixture_centre(fid)``, radius ``result.rod_length``).
    Right: the radial deviation from that sphere (um) against pose index,
    for the nominal model and the identified one.
    """
    fig = new_figure(13.0, 5.8)
    grid = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.25))
    _sphere_panel(fig.add_subplot(grid[0, 0], projection="3d"), result, dataset)
    _deviation_panel(fig.add_subplot(grid[0, 1]), result, dataset)
    return fig
