"""The full calibration report: one self-contained HTML file, or Markdown with PNGs.

Both formats are rendered from the same list of sections (:data:`SECTIONS`), each a heading with an
id and a few blocks (paragraphs, tables, figures) of :mod:`graphcal.sections`, by its one Markdown
and one HTML renderer; the first five need the result alone (:mod:`graphcal.estimation.report_sections`,
which a result's own Markdown report and notebook view use too):

- Statistics: the statistics block of the lmfit-style text report;
- Parameters: estimate, deviation from nominal and std (um or mrad), fixed;
- Deviations: thesis Table 5.2's layout (:func:`graphcal.report.deviation_table`);
- Correlations: heat map and the strongest pairs;
- Residuals: histogram, residual against pose index, outliers;
- Poses on the fitted sphere: thesis Figs 3.4/3.5;
- Identifiability: thesis Table 3.1 marks, non-identifiable parameters with
  reasons, dependencies;
- Observability: O1..O4, condition number, verdict.

The HTML is one file: inline CSS, images as base64 ``data:`` URIs, no
external URL of any kind, every text escaped. Values are SI inside
graphcal; the report shows lengths in um (or mm for positions) and angles
in mrad, always labelled.

``graphcal report DATASET_OR_RESULT --html OUT.html --markdown OUT.md``
solves a dataset (or reads a ``graphcal solve --json`` result, loading its
dataset for the poses) and writes both.
"""

from __future__ import annotations

import base64
import math
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence
from urllib.parse import quote

import numpy as np

from graphcal.estimation.identifiability import GOOD_CONDITION, UNUSABLE_CONDITION
from graphcal.estimation.report_sections import SECTIONS as SECTIONS  # the report's section ids, in order (re-exported)
from graphcal.estimation.report_sections import (
    report_subtitle,
    report_title,
    result_sections,
)
from graphcal.figures import figure_png
from graphcal.io import atomic_write
from graphcal.progress import progress
from graphcal.report.plots import (
    correlation_figure,
    fitted_poses,
    residual_histogram_figure,
    residual_index_figure,
    sphere_deviations,
    sphere_figure,
)
from graphcal.sections import Block, Image, Para, Section, render_html, render_markdown, table
from graphcal.studies.linearised import linearised_identifiability

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.data.dataset import Dataset
    from graphcal.estimation.identifiability import Identifiability
    from graphcal.estimation.result import CalibrationResult

# ------------------------------------------------------------------ figures
def figure_pngs(result: CalibrationResult, dataset: Dataset) -> dict[str, bytes]:
    """Every figure of the report as PNG bytes, keyed as the sections refer to them."""
    figures = {
        "correlation": correlation_figure,
        "residual_histogram": residual_histogram_figure,
        "residual_index": residual_index_figure,
        "sphere": lambda r: sphere_figure(r, dataset),
    }
    out = {}
    with progress(f"report {result.dataset_name}", total=len(figures), unit="figure") as bar:
        for key, draw in figures.items():
            out[key] = figure_png(draw(result))
            bar.update(1)
    return out


def _sphere(result: CalibrationResult, dataset: Dataset) -> Section:
    dev = sphere_deviations(result, dataset)
    _, fixture_id = fitted_poses(result, dataset)
    rows = []
    for fid in result.layout.fixture_ids:
        sel = fixture_id == fid
        c, s = result.fixture_centre(fid), result.fixture_stddev(fid)
        moved = (c - np.asarray(result.fixture_guess[fid], dtype=float)) * 1e6
        rows.append((
            str(fid), str(int(sel.sum())),
            ", ".join(f"{v * 1e3:.3f}" for v in c),
            ", ".join(f"{v * 1e6:.2f}" for v in s),
            ", ".join(f"{v:.1f}" for v in moved),
            f"{math.sqrt(float(np.mean(dev['nominal'][sel] ** 2))) * 1e6:.1f}",
            f"{math.sqrt(float(np.mean(dev['identified'][sel] ** 2))) * 1e6:.2f}",
        ))
    return Section("sphere", "Poses on the fitted sphere", (
        Para("Like thesis Figs 3.4 and 3.5: the tool points p(q) of the identified model on each fixture's fitted "
             f"sphere (radius = rod length {result.rod_length:.6f} m), and every pose's distance from the "
             "sphere's surface for the nominal and for the identified model."
             + (" A fixture on the positioner has its centre (and guess) in the positioner's last frame; each pose "
                "is measured from, and drawn about, its own station's centre." if result.positioner is not None
                else "")),
        Image("sphere", "tool points on the fitted sphere, and their radial deviation in um",
              "Left: tool points (mm) and the fitted sphere. Right: radial deviation (um) from the fitted sphere, "
              "nominal model against identified model."),
        table(("fixture", "poses", "centre (mm)", "centre std (um)", "move from guess (um)",
                "rms deviation, nominal (um)", "rms deviation, identified (um)"), rows),
    ))


def _identifiability(ident: Identifiability, n_joints: int, fixed: Sequence[str]) -> Section:
    fid = next((int(n[len("fixture"):-2]) for n in ident.names if n.startswith("fixture")), 0)
    marks = ident.table_3_1(n_joints, fid)
    positioner = ident.positioner_table()
    blocks: list[Block] = [
        Para(f"Linearised at the {ident.at} over {ident.n_params} parameters and {ident.n_rows} rows: rank "
             f"{ident.rank_svd} (SVD) / {ident.rank_qr} (pivoted QR) of {ident.n_params}, relative tolerance "
             f"{ident.tolerance:g}; a parameter with a std above {ident.threshold_length * 1e3:g} mm or "
             f"{ident.threshold_angle * 1e3:g} mrad counts as non-identifiable."),
        table(marks[0], marks[1:], "Thesis Table 3.1 marks: - identifiable, n non-identifiable, "
                                    "0 zero Jacobian column, f not analysed."),
        *([table(positioner[0][:5], [r[:5] for r in positioner[1:-2]], "The positioner's marks per joint (the "
                 "same marks)."),
           table(positioner[-2][1:], [positioner[-1][1:]], "The marks of the positioner's placement in the robot's "
                 "base frame.")] if positioner else []),
    ]
    if ident.non_identifiable:
        blocks.append(table(("parameter", "reason"), [(n, ident.reasons[n]) for n in ident.non_identifiable],
                             "Non-identifiable parameters."))
    else:
        blocks.append(Para("Every analysed parameter is identifiable."))
    deps = []
    for name, direction in ident.dependencies.items():
        others = [n for n in direction if n != name]
        coeffs = " ".join(f"{c:+.3g} {n}" for n, c in direction.items())
        deps.append((name, ", ".join(others) or "-", coeffs))
    if deps:
        blocks.append(table(("parameter", "tied to", "null direction (unit-norm columns)"), deps, "Dependencies."))
    used = ", ".join(fixed) or "none"
    blocks.append(Para(f"Suggested fixed set: {', '.join(ident.suggested_fixed) or 'none'}. "
                       f"Fixed in this solve: {used}."))
    return Section("identifiability", "Identifiability", tuple(blocks))


def _observability(ident: Identifiability) -> Section:
    o = ident.observability
    rows = [
        ("O1", f"{o.o1:.4g}", "(s_1 ... s_m)^(1/m) / sqrt(n_rows) (Borm and Menq)"),
        ("O2", f"{o.o2:.4g}", "s_m / s_1, inverse condition number"),
        ("O3", f"{o.o3:.4g}", "s_m, minimum singular value"),
        ("O4", f"{o.o4:.4g}", "s_m^2 / s_1, noise amplification (Nahvi and Hollerbach)"),
        ("condition number", f"{o.condition_number:.4g}", "s_1 / s_m"),
    ]
    return Section("observability", "Observability", (
        Para(f"Singular values s_1 >= ... >= s_m of the whitened identification Jacobian with unit-norm columns "
             f"(dimensionless), over the {o.n_params} identifiable parameters and {o.n_rows} rows."),
        table(("index", "value (dimensionless)", "definition"), rows),
        Para(f"Verdict: {o.verdict}. A scaled condition number below {GOOD_CONDITION:g} is good, above "
             f"{UNUSABLE_CONDITION:g} unusable."),
    ))


def report_sections(result: CalibrationResult, dataset: Dataset, ident: Identifiability) -> tuple[Section, ...]:
    """The report's sections, in :data:`SECTIONS` order, as format-free blocks."""
    return (
        *result_sections(result),
        _sphere(result, dataset),
        _identifiability(ident, result.nominal.n_joints, result.layout.fixed),
        _observability(ident),
    )


def report_html(result: CalibrationResult, dataset: Dataset, ident: Identifiability) -> str:
    """The full report as one self-contained HTML page (images as data URIs, inline CSS).

    Parameters
    ----------
    result : the identification (SI units inside; the page shows um, mm and mrad)
    dataset : the dataset it was solved from (the poses for the sphere plot)
    ident : identifiability at the solution, e.g.
        ``graphcal.studies.identifiability.dataset_identifiability(dataset, at="solution", result=result)``
    """
    return render_html(report_title(result), report_subtitle(result), report_sections(result, dataset, ident),
                       figure_pngs(result, dataset))


def image_filenames(prefix: str = "") -> dict[str, str]:
    """File name of each figure's PNG in a Markdown report: ``<prefix><key>.png``."""
    keys = ("correlation", "residual_histogram", "residual_index", "sphere")
    return {key: f"{prefix}{key}.png" for key in keys}


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def markdown_parts(
    result: CalibrationResult, dataset: Dataset, ident: Identifiability, linked: bool, prefix: str = "",
    images: Mapping[str, bytes] | None = None,
) -> tuple[str, dict[str, bytes]]:
    """The Markdown text and the PNG files it links (file name -> bytes), nothing written.

    ``linked`` False embeds the images as data URIs and returns no files.
    """
    images = figure_pngs(result, dataset) if images is None else images
    sections = report_sections(result, dataset, ident)
    if not linked:
        return render_markdown(report_title(result), report_subtitle(result), sections,
                               {k: _data_uri(v) for k, v in images.items()}), {}
    names = image_filenames(prefix)
    # link by URL (a space or parenthesis in a file name would end a Markdown link early)
    links = {k: quote(v) for k, v in names.items()}
    text = render_markdown(report_title(result), report_subtitle(result), sections, links)
    return text, {names[k]: images[k] for k in names}


def report_markdown(
    result: CalibrationResult, dataset: Dataset, ident: Identifiability, image_dir: Path | str | None = None,
    *, image_prefix: str = "",
) -> str:
    """The full report as Markdown.

    Parameters
    ----------
    result, dataset, ident : as for :func:`report_html`
    image_dir : None embeds the figures as ``data:`` URIs (one self-contained
        file). A directory writes them there (atomically) as
        ``<image_prefix><figure>.png`` and links them by file name, i.e.
        relative to a Markdown file saved in ``image_dir``.
    image_prefix : prefix of the PNG file names, e.g. ``"report_"``.
    """
    text, files = markdown_parts(result, dataset, ident, linked=image_dir is not None, prefix=image_prefix)
    if image_dir is not None:
        for name, data in files.items():
            atomic_write(Path(image_dir) / name, data)
    return text


# ---------------------------------------------------------------- the CLI
def report_identifiability(result: CalibrationResult, dataset: Dataset) -> Identifiability:
    """Identifiability at the solution over the poses the result was fitted to."""

    fitted = dataset.subset(np.isin(dataset.rows, result.rows))
    # the result's noise model: its noise scale and seating error
    return linearised_identifiability(
        fitted, at="solution", model=result.identified,
        centres={fid: result.fixture_centre(fid) for fid in result.layout.fixture_ids}, rod_length=result.rod_length,
        options=result.problem_options, positioner=result.positioner_identified)


















def render_outputs(
    result: CalibrationResult, dataset: Dataset, ident: Identifiability, html_path: Path | None, md_path: Path | None,
) -> dict[Path, str | bytes]:
    """Everything ``graphcal report`` writes (path -> content), rendered in memory first."""
    images = figure_pngs(result, dataset)
    out: dict[Path, str | bytes] = {}
    if md_path is not None:
        text, files = markdown_parts(result, dataset, ident, linked=True, prefix=f"{md_path.stem}_", images=images)
        out.update({md_path.parent / name: data for name, data in files.items()})
        out[md_path] = text
    if html_path is not None:
        out[html_path] = render_html(report_title(result), report_subtitle(result),
                                     report_sections(result, dataset, ident),
                                     images)
    return out




