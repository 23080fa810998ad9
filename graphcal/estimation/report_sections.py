"""The sections of a calibration result's report that need the result alone, and the summary made of them.

:mod:`graphcal.report.document` puts these first in the full report (with their figures) and adds the
sections that need the dataset and the identifiability analysis; :func:`summary_markdown` (a result's
``report(fmt="markdown")``) and :func:`summary_html` (its notebook view) render them without figures.
All through :mod:`graphcal.sections`: one section model, one Markdown and one HTML renderer.
"""

from __future__ import annotations

import html
import math
from typing import TYPE_CHECKING

import numpy as np

from graphcal.estimation.fit_report import (
    PRIOR_HEADER,
    correlation_pairs,
    deviation_table,
    deviation_text,
    prior_lines,
    statistics_rows,
)
from graphcal.robot.model import is_angle
from graphcal.sections import Block, Fields, Image, Para, Section, render_html_body, render_markdown, table
from graphcal.version import __version__

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.estimation.result import CalibrationResult

#: (id, heading) of every section, in order. Both formats use these ids.
SECTIONS: tuple[tuple[str, str], ...] = (
    ("statistics", "Statistics"),
    ("parameters", "Parameters"),
    ("deviations", "Deviations in the layout of thesis Table 5.2"),
    ("priors", "Data and prior"),
    ("correlations", "Correlations"),
    ("residuals", "Residuals"),
    ("sphere", "Poses on the fitted sphere"),
    ("identifiability", "Identifiability"),
    ("observability", "Observability"),
)
#: Correlations at least this large (in magnitude) are listed under the heat map.
MIN_CORREL = 0.5


def statistics_section(result: CalibrationResult) -> Section:
    rows = list(statistics_rows(result))
    return Section("statistics", "Statistics", (
        Para(f"Fit of {result.n_poses} poses of {result.dataset_name} (robot {result.robot_spec}); "
             f"the same statistics as the text report of graphcal solve."),
        Fields(tuple(rows)),
    ))


def _unit_cells(value: float, angle: bool) -> str:
    return deviation_text(value, angle).strip()


def parameters_section(result: CalibrationResult) -> Section:
    rows = []
    for name, row in result.table().iterrows():
        name = str(name)
        angle = (name in result.nominal.parameter_names or name.startswith("pos_")) and is_angle(name)
        fixed = bool(row["fixed"])
        rows.append((
            name,
            f"{row['estimate']:.9g} {row['unit']}",
            f"{row['nominal']:.9g} {row['unit']}",
            "0 (fixed)" if fixed else _unit_cells(row["deviation"], angle),
            "-" if fixed else _unit_cells(row["stddev"], angle),
            "fixed" if fixed else "",
        ))
    return Section("parameters", "Parameters", (
        Para("deviation = estimate - nominal (for fixture coordinates: - the guess); lengths in um, angles in "
             "mrad; std is the marginal standard deviation from gtsam.Marginals. Fixed parameters are "
             f"{result.descriptions.get('fixed', 'held at nominal')}."
             + (f" The fixed set was chosen from the data (fixed from the data: the identifiability analysis "
                f"at nominal, fixtures kept first, then the chain from base to tip): "
                f"{result.descriptions['chosen_fixed']}." if result.descriptions.get("chosen_fixed") else "")),
        table(("name", "estimate (m or rad)", "nominal / guess (m or rad)", "deviation (um or mrad)",
                "std (um or mrad)", "fixed"), rows),
    ))


def deviations_section(result: CalibrationResult) -> Section:
    rows = deviation_table(result)
    fid = result.layout.fixture_ids[0]
    return Section("deviations", SECTIONS[2][1], (
        Para(f"Deviation from nominal per link (lengths in um, angles in mrad); f = fixed; lr = rod length; "
             f"x, y, z = the move of fixture {fid}'s centre from its guess (um)."),
        table(rows[0], rows[1:]),
    ))


def priors_section(result: CalibrationResult) -> Section | None:
    """Per parameter with a prior, its std against the prior's and which of the two determined it (None
    without priors)."""
    if not result.prior_shares():
        return None
    return Section("priors", "Data and prior", (
        Para(f"{PRIOR_HEADER[0].upper()}{PRIOR_HEADER[1:]}."),
        *(Para(line.strip()) for line in prior_lines(result)),
    ))


def correlations_section(result: CalibrationResult, images: bool = True) -> Section:
    pairs = correlation_pairs(result, MIN_CORREL)
    rows = [(a, b, f"{c:+.4f}") for a, b, c in pairs]
    blocks: list[Block] = [
        Image("correlation", "correlation heat map of the estimated parameters",
              "Correlation matrix of the estimates (dimensionless, -1 .. 1; blue negative, red positive)."),
    ] if images else []
    if rows:
        blocks.append(table(("parameter", "parameter", "correlation"), rows,
                             f"Pairs with |C| >= {MIN_CORREL}, largest first."))
    else:
        blocks.append(Para(f"No pair of estimates correlates with |C| >= {MIN_CORREL}."))
    return Section("correlations", "Correlations", tuple(blocks))


def residuals_section(result: CalibrationResult, images: bool = True) -> Section:
    r = result.residuals
    z = result.whitened_residuals
    blocks: list[Block] = [
        Para(f"Sphere residual ||p(q) - c|| - l per pose: rms {result.residual_rms * 1e6:.2f} um, "
             f"max |r| {np.max(np.abs(r)) * 1e6:.2f} um, mean {np.mean(r) * 1e6:+.2f} um; "
             f"whitened rms {math.sqrt(float(np.mean(z**2))):.3f}; reduced chi-square {result.reduced_chi2:.4g}."),
    ]
    if images:
        blocks += [
            Image("residual_histogram", "histogram of the residuals in um and of the whitened residuals",
                  "Residuals (um) with the normal density expected from the per-pose sigmas, and residuals divided "
                  "by their sigma with N(0, 1)."),
            Image("residual_index", "residual in um against pose index, coloured by fixture",
                  "Residual (um) against pose index, coloured by fixture; the grey dashes mark +/- 2 sigma of each "
                  "pose."),
        ]
    outliers = result.outliers
    if len(outliers):
        rows = [(str(int(o.row)), str(int(o.fixture)), f"{o.residual * 1e6:.2f} um", f"{o.sigma * 1e6:.2f} um",
                 f"{o.z:+.2f}") for o in outliers.itertuples()]
        blocks.append(table(("poses.csv row", "fixture", "residual (um)", "sigma (um)", "residual / sigma"), rows,
                             f"Outliers: poses beyond {result.outlier_threshold_text()} "
                             f"({result.outliers_expected:.2g} expected by chance in {result.rows.size} poses)."))
    else:
        blocks.append(Para(f"No pose lies beyond {result.outlier_threshold_text()} "
                           f"({result.outliers_expected:.2g} expected by chance in {result.rows.size} poses)."))
    if result.excluded_rows:
        blocks.append(Para("Excluded from the fit (poses.csv rows): "
                           + ", ".join(map(str, result.excluded_rows)) + "."))
    return Section("residuals", "Residuals", tuple(blocks))


def report_title(result: CalibrationResult) -> str:
    return f"graphcal calibration report: {result.dataset_name}"


def report_subtitle(result: CalibrationResult) -> str:
    return (f"robot {result.robot_spec}, {result.n_poses} poses, status {result.status}; "
            f"dataset {result.dataset_path}; graphcal {__version__}")


def summary_sections(result: CalibrationResult) -> tuple[Section, ...]:
    """Statistics, parameters, deviations, correlations and residuals, without figures."""
    return result_sections(result, images=False)


def result_sections(result: CalibrationResult, images: bool = True) -> tuple[Section, ...]:
    """The sections that need the result alone, in :data:`SECTIONS` order (with their figures by key when
    ``images``): statistics, parameters, deviations, data and prior (when there are priors), correlations,
    residuals."""
    priors = priors_section(result)
    return (statistics_section(result), parameters_section(result), deviations_section(result),
            *((priors,) if priors is not None else ()), correlations_section(result, images=images),
            residuals_section(result, images=images))


def summary_markdown(result: CalibrationResult) -> str:
    """The result's Markdown report: :func:`summary_sections` as the full report renders them."""
    return render_markdown(report_title(result), report_subtitle(result), summary_sections(result), {})


def summary_html(result: CalibrationResult) -> str:
    """The result's notebook view: its title and :func:`summary_sections` as HTML (no page around them)."""
    esc = html.escape
    return (f"<h4>{esc(report_title(result))}</h4>\n<p>{esc(report_subtitle(result))}</p>\n"
            + render_html_body(summary_sections(result), {}))
