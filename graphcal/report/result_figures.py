"""The figures of the results other than a calibration's, as functions of the result (one spelling).

Every figure graphcal draws is a function in :mod:`graphcal.report` taking the result and returning a fresh
:class:`matplotlib.figure.Figure` with its own Agg canvas (:func:`graphcal.figures.new_figure`; pyplot is not
used): the calibration report's in :mod:`graphcal.report.plots`, the robot and program views in
:mod:`graphcal.report.robot_plots`, and here a verification's (thesis Figs 5.11-5.13), a cross-validation's,
a fleet's and a friction fit's (thesis Fig. 3.12). Matplotlib is imported when the first figure is drawn.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from graphcal.figures import IDENTIFIED_COLOUR, NOMINAL_COLOUR, new_figure
from graphcal.units import MM, MRAD

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from graphcal.batch.fleet import FleetReport
    from graphcal.dynamics.friction import FrictionResult
    from graphcal.studies.crossval import CrossValidation
    from graphcal.verification.verify import Verification

#: Fleet plots: deviations in um and mrad, scale factors in ppm.
UM, PPM = 1e6, 1e6


def _target_groups(target: np.ndarray | None, n: int) -> list[np.ndarray]:
    """Row indices of every target, targets in order of first visit (one row each without targets)."""
    if target is None:
        return [np.array([k]) for k in range(n)]
    _, first = np.unique(target, return_index=True)
    return [np.flatnonzero(target == target[f]) for f in np.sort(first)]


def _jitter(n: int) -> np.ndarray:
    """Deterministic horizontal offsets for n points of a strip plot."""
    if n <= 1:
        return np.zeros(n)
    return np.linspace(-0.18, 0.18, n)


def verification_figure(verification: Verification, width: float = 10.0, height: float = 8.0) -> Figure:
    """Plots like thesis Figs 5.11-5.13: the path seen from above with a zoom, errors along it.

    All curves are in the robot base frame of the last model (the
    calibrated one): measured points mapped through its best-fit base,
    each model's predictions through its own best-fit base and then the
    same map. Top left: x-y view (mm) of the measured path and the
    predictions; top right: zoom on its lower right corner (largest
    x - y); bottom left: |dp| per pose (mm); bottom right: |dg| per pose
    (mrad) when orientations were measured, else the signed height
    error dpz per pose (mm).
    """
    ref = verification.results[-1].fit
    to_base = lambda p: (np.asarray(p) - ref.translation) @ ref.rotation  # noqa: E731
    measured = to_base(verification.data.position) * MM
    colours = {"nominal": NOMINAL_COLOUR, "calibrated": IDENTIFIED_COLOUR, "model": IDENTIFIED_COLOUR}
    curves = [(r.label, to_base(r.predicted) * MM, colours[r.label]) for r in verification.results]
    fig = new_figure(width, height)
    axes = fig.subplots(2, 2)
    index = np.arange(verification.data.n_poses)
    # The path panels show one point per target (the mean over its visits), in visiting order.
    groups = _target_groups(verification.data.target, verification.data.n_poses)
    path_measured = np.array([measured[g].mean(axis=0) for g in groups])
    path_curves = [(label, np.array([pts[g].mean(axis=0) for g in groups]), colour) for label, pts, colour in curves]
    for ax in axes[0]:
        for label, pts, colour in path_curves:
            ax.plot(pts[:, 0], pts[:, 1], "-o", color=colour, ms=3, lw=1, label=f"{label} prediction")
        ax.plot(path_measured[:, 0], path_measured[:, 1], "-o", color="black", ms=3, lw=1, label="measured")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
    axes[0, 0].set_aspect("equal", adjustable="datalim")
    title = "path, robot base frame (top view)" + (", mean of the visits" if len(groups) < verification.data.n_poses
                                                   else "")
    axes[0, 0].set_title(title, fontsize=10)
    axes[0, 0].legend(fontsize=8, loc="best")
    k = int(np.argmax(path_measured[:, 0] - path_measured[:, 1]))
    dev = max(float(np.max(np.abs(pts[k, :2] - path_measured[k, :2]))) for _, pts, _ in path_curves)
    half = max(3.0 * dev, 0.05)
    axes[0, 1].set_xlim(path_measured[k, 0] - half, path_measured[k, 0] + half)
    axes[0, 1].set_ylim(path_measured[k, 1] - half, path_measured[k, 1] + half)
    axes[0, 1].set_aspect("equal", adjustable="box")
    axes[0, 1].set_title(f"zoom on the lower right corner (x {path_measured[k, 0]:.1f} mm, "
                         f"y {path_measured[k, 1]:.1f} mm)", fontsize=10)
    for r, (label, _, colour) in zip(verification.results, curves, strict=True):
        axes[1, 0].plot(index + 1, r.position_norm * MM, "-o", color=colour, ms=3, lw=1, label=label)
    axes[1, 0].set_xlabel("measurement (file order)")
    axes[1, 0].set_ylabel("|dp| [mm]")
    axes[1, 0].set_title("position error", fontsize=10)
    axes[1, 0].legend(fontsize=8)
    if verification.data.rotvec is not None:
        for r, (label, _, colour) in zip(verification.results, curves, strict=True):
            axes[1, 1].plot(index + 1, r.orientation_norm * MRAD, "-o", color=colour, ms=3, lw=1, label=label)
        axes[1, 1].set_ylabel("|dg| [mrad]")
        axes[1, 1].set_title("orientation error", fontsize=10)
    else:
        for r, (label, _, colour) in zip(verification.results, curves, strict=True):
            axes[1, 1].plot(index + 1, r.position_error[:, 2] * MM, "-o", color=colour, ms=3, lw=1, label=label)
        axes[1, 1].axhline(0.0, color="black", lw=0.5)
        axes[1, 1].set_ylabel("dpz [mm]")
        axes[1, 1].set_title("height error (measured - predicted)", fontsize=10)
    axes[1, 1].set_xlabel("measurement (file order)")
    axes[1, 1].legend(fontsize=8)
    return fig


def crossval_figure(cv: CrossValidation) -> Figure:
    """Held-out consistency per training size (box plot, um), calibrated against nominal and the floor."""
    fig = new_figure(7, 4, layout=None)
    ax = fig.add_subplot(1, 1, 1)
    sizes = sorted(cv.folds["train_size"].unique())
    data = [cv.folds.loc[cv.folds["train_size"] == k, "consistency"] * 1e6 for k in sizes]
    ax.boxplot(data)
    ax.set_xticks(range(1, len(sizes) + 1), [f"train on {int(k)}" for k in sizes])
    nominal = cv.folds["nominal_consistency"].median() * 1e6
    ax.axhline(nominal, color="grey", ls="--", label=f"nominal model (median {nominal:.0f} um)")
    floor = cv.folds["floor"].median() * 1e6
    ax.axhline(floor, color="tab:green", ls=":",
               label=f"floor: each placement fitted to itself (median {floor:.0f} um)")
    ax.set_ylabel("held-out consistency [um]")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title("Cross-validation by fixture group")
    return fig


def fleet_figure(fleet: FleetReport) -> Figure:
    """Box plots of the deviations (lengths um, angles mrad) and the scale factors (ppm).

    Every robot is a point; flagged ones are red and labelled.
    """
    lengths = [p for p in fleet.stats.index if fleet.stats.loc[p, "unit"] == "m"]
    angles = [p for p in fleet.stats.index if fleet.stats.loc[p, "unit"] == "rad"]
    panels = [(lengths, UM, "deviation from nominal [um]", "lengths"),
              (angles, MRAD, "deviation from nominal [mrad]", "angles")]
    panels = [p for p in panels if p[0]]
    n_panels = len(panels) + (1 if len(fleet.scale) else 0)
    fig = new_figure(max(6.0, 0.45 * len(fleet.stats) + 4.0), 3.2 * max(n_panels, 1))
    axes = fig.subplots(max(n_panels, 1), 1, squeeze=False)[:, 0]
    flagged = {(r.robot, r.parameter) for r in fleet.flags.itertuples(index=False)}
    offsets = _jitter(len(fleet.robots))
    for ax, (names, k, label, title) in zip(axes, panels, strict=False):
        data = [fleet.deviation[p].to_numpy() * k for p in names]
        ax.boxplot(data, positions=range(len(names)), widths=0.5, showfliers=False)
        for j, p in enumerate(names):
            for i, robot in enumerate(fleet.robots):
                v = fleet.deviation.loc[robot, p] * k
                red = (robot, p) in flagged
                ax.plot(j + offsets[i], v, "o", ms=4, color="tab:red" if red else "tab:blue",
                        alpha=0.9 if red else 0.6)
                if red:
                    ax.annotate(robot, (j + offsets[i], v), xytext=(4, 2), textcoords="offset points",
                                fontsize=7, color="tab:red")
        ax.set_xticks(range(len(names)), names)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_ylabel(label)
        ax.set_title(f"{fleet.robot}: {title} across {len(fleet.robots)} robots", fontsize=10)
    if len(fleet.scale):
        ax = axes[len(panels)]
        ppm = (fleet.scale["s"].to_numpy() - 1.0) * PPM
        err = np.nan_to_num(fleet.scale["s_std"].to_numpy() * PPM)
        x = np.arange(len(fleet.scale))
        ax.errorbar(x, ppm, yerr=err, fmt="o", ms=4, color="tab:blue")
        ax.axhline((fleet.scale_mean - 1.0) * PPM, color="tab:green", lw=1.0,
                   label=f"fleet mean {(fleet.scale_mean - 1) * PPM:.0f} ppm")
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_xticks(x, list(fleet.scale.index), rotation=45, ha="right", fontsize=7)
        ax.set_ylabel("scale s - 1 [ppm]")
        ax.set_title(f"scale factor identified / nominal ({', '.join(fleet.scale_lengths)})", fontsize=10)
        ax.legend(fontsize=8, loc="best")
    return fig


def friction_figure(result: FrictionResult, width: float = 4.0, height: float = 3.2) -> Figure:
    """Thesis Fig. 3.12 per joint: torque (N m) against motor velocity (rad/s), data and fit.

    One panel per joint (up to three per row), measured points as dots and
    the fitted eq. 3.6 curve as a line on each side of ``v = 0``. A fresh
    :class:`matplotlib.figure.Figure` with its own Agg canvas; pyplot is
    not used.
    """
    n = len(result.fits)
    ncols = min(3, max(n, 1))
    nrows = max(1, math.ceil(n / ncols))
    fig = new_figure(width * ncols, height * nrows)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    data = result.data
    for ax, f in zip(axes.flat, result.fits, strict=True):
        sel = data.joint == f.joint
        v, tau = data.velocity[sel], data.torque[sel]
        ax.plot(v, tau, ".", ms=3, alpha=0.5, color="tab:blue", label="measured")
        vmax = float(np.abs(v).max())
        vmin = max(float(np.abs(v[v != 0]).min()) / 2, vmax * 1e-4) if np.any(v != 0) else vmax * 1e-4
        grid = np.geomspace(vmin, vmax, 400)
        for sgn in (1.0, -1.0):
            ax.plot(sgn * grid, f.parameters.torque(sgn * grid), "-", color="tab:red", lw=1.5,
                    label="eq. 3.6 fit" if sgn > 0 else None)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.axvline(0.0, color="0.7", lw=0.5)
        ax.set_xlabel("motor velocity [rad/s]")
        ax.set_ylabel("motor torque [N m]")
        p = f.parameters
        ax.set_title(f"joint {f.joint}: Fc {p.fc:.3g} N m, Fs {p.fs:.3g} N m, vs {p.vs:.3g} rad/s", fontsize=9)
        ax.legend(loc="lower right", fontsize=8)
    return fig
