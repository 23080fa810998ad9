"""The text report of a :class:`~graphcal.estimation.result.CalibrationResult`, and the rows it shares.

The report follows lmfit's ``fit_report``: a statistics block, one
line per parameter (``estimate +/- std``, or ``(fixed)``), then the
correlations above a threshold sorted by size. It is made of sections of
:mod:`graphcal.sections` (:func:`text_sections`), rendered by its plain-text
renderer, as the Markdown and HTML reports are by theirs. Deviations from nominal are
shown like thesis Table 5.2: lengths in um, angles in mrad, always labelled.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from graphcal.estimation.priors import uses_weak_priors
from graphcal.robot.model import is_angle
from graphcal.sections import TEXT_INDENT, Fields, Para, Section, Table, render_text, table

if TYPE_CHECKING:  # pragma: no cover
    from graphcal.estimation.result import CalibrationResult


def deviation_text(value: float, angle: bool, width: int = 10) -> str:
    """A deviation in um (lengths, m in) or mrad (angles, rad in), with its unit."""
    if not math.isfinite(value):
        return f"{'n/a':>{width}}"
    return f"{value * 1e3:>{width}.3f} mrad" if angle else f"{value * 1e6:>{width}.2f} um"


def _generalisation_text(result: "CalibrationResult") -> str:
    check = result.generalisation
    return check.verdict + (f": {'; '.join(check.reasons)}" if check.reasons else
                            " (residuals within the noise model, few outliers, predicted error at random in-limit "
                            f"configurations {check.predicted_error * 1e6:.0f} um against a change from nominal of "
                            f"{check.nominal_change * 1e6:.0f} um)")


def statistics_rows(result: "CalibrationResult") -> list[tuple[str, str]]:
    counts = {fid: int(np.sum(result.fixture_id == fid)) for fid in result.layout.fixture_ids}
    per_fix = ", ".join(f"fixture {fid}: {c}" for fid, c in counts.items())
    n_free = len(result.layout.free)
    n_fix = 3 * len(result.layout.fixture_ids)
    rod = "rod length" if result.layout.rod_free else "no rod length"
    sig = result.sigmas
    diag = result.diagnostics
    basis = diag.covariance_basis.text() if diag.covariance_basis else f"reduced chi-square {result.reduced_chi2:.4g}"
    scale = (
        f"scaled by the {basis}" if result.covariance_scaled
        else f"not scaled ({basis}"
        + (", at most 1" if result.options.covariance_scale == "auto" else ", scaling off") + ")"
    )
    how = "gtsam.LevenbergMarquardtOptimizer"
    if diag.gauss_newton_start:
        how += "; one of them a Gauss-Newton step that began the main run"
    rows = [
        ("status", f"{result.status}: {result.message}"),
        ("generalisation", _generalisation_text(result)),
        ("dataset", f"{result.dataset_name} (robot {result.robot_spec})"),
        ("poses", f"{result.n_poses} ({per_fix})"),
        ("variables", f"{len(result.names)}: {n_free} robot parameters, "
                      + (f"{len(result.layout.compliance)} spring constants, " if result.layout.compliance else "")
                      + (f"{len(result.layout.positioner)} positioner parameters, " if result.layout.positioner else "")
                      + f"{n_fix} fixture coordinates, {rod}"),
        ("iterations", f"{result.iterations} ({how})"),
        ("initial error", f"{result.initial_error:.6g} (GTSAM graph error: half the sum of the robust losses)"),
        ("final error", f"{result.final_error:.6g}"),
        ("chi-square", f"{result.chi2:.6g} (sum of squared whitened residuals, not robust)"),
        ("degrees of freedom", f"{result.dof}"),
        ("reduced chi-square", f"{result.reduced_chi2:.6g}"),
        ("residual rms", f"{result.residual_rms * 1e6:.2f} um (max {result.residual_max * 1e6:.2f} um)"),
        ("final step", f"{result.final_step:.3g} std (remaining Gauss-Newton step)"),
        ("noise model", f"{result.descriptions.get('noise', '')}; per-pose sigma "
                        + (f"{sig.min() * 1e6:.2f} .. {sig.max() * 1e6:.2f} um, median {np.median(sig) * 1e6:.2f} um"
                           if sig.size else "not in this result file (result_format 1)")),
        ("covariance", f"gtsam.Marginals at the solution, {scale}"),
        ("fixed parameters", f"{result.descriptions.get('fixed', '')}: {', '.join(result.layout.fixed) or 'none'}"),
        *([("positioner", result.descriptions["positioner"])] if result.descriptions.get("positioner") else []),
        *([("fixed from the data", "chosen at nominal by the identifiability analysis (fixtures kept first, "
            "then the chain from base to tip; graphcal.estimation.free_set): "
            + result.descriptions["chosen_fixed"])] if result.descriptions.get("chosen_fixed") else []),
        ("rod length", result.descriptions.get("rod", "")),
        ("scale fixed by", result.descriptions.get("scale", "")),
        *[("WARNING", text) for text in result.far_from_nominal],
        ("priors", result.descriptions.get("priors", "none")),
        ("weak priors", result.descriptions.get("weak_priors", "none")),
        ("robust", result.descriptions.get("robust", "")),
        ("outliers", f"{len(result.outlier_list)} pose(s) beyond {result.outlier_threshold_text()} "
                     f"({result.outliers_expected:.2g} expected by chance in {result.rows.size} poses; listed below)"),
        ("excluded rows", f"{len(result.excluded_rows)}: {result.descriptions.get('excluded', 'none')}"),
    ]
    for name, info in result.spring_constants().items():
        prior = f"prior +/- {info['prior_sigma']:.3g}" if info["prior_sigma"] else "no prior"
        rows.append((f"compliance {name}", f"{info['estimate']:.5g} +/- {info['stddev']:.3g} rad/(N m) ({prior}); "
                     f"{'seen' if info['seen_by_data'] else 'NOT seen'} by the data"))
    if result.rank is not None:
        cond = result.rank.condition_number
        rows.append(("identifiability", f"rank {result.rank.rank} of {result.rank.n_params}, "
                     f"scaled condition number {cond:.4g}"
                     + (f"; {result.rank.describe()}" if not result.rank.full_rank else "")))
    tied = diag.tied
    if tied:
        carry = ("the estimates carry the weak priors (see Data and prior)"
                 if uses_weak_priors(result.nominal, result.options.weak_priors)
                 else "the estimates carry no prior")
        names = ", ".join(tied.identified)
        rows.append(("away from nominal", f"identifiable only away from nominal: {names}; tied at the nominal "
                     f"geometry through {tied.tie}; the rank of the data alone was judged at a solution with weak "
                     f"priors toward nominal; {carry}"))
    if result.seating is not None:
        given = result.options.socket_sigma or 0.0
        rows.append(("socket seating", (diag.seating.text() if diag.seating else "")
                     or f"{given * 1e6:.1f} um per axis (given)"
                     + (f", {result.seating[0] * 1e6:.1f} um with the noise scale" if result.options.noise_scale
                        else "")))
    if result.held_out is not None:
        rows.append(("predicted held-out", result.held_out.text()))
    if diag.held is not None and diag.held.names:
        rows.append(("held at nominal", f"{', '.join(diag.held.names)}: free by default only where the "
                     f"data identify them (robot file: free_if_identified); tied here even away from nominal: "
                     f"{diag.held.because()}"))
    return rows


def _parameter_lines(result: "CalibrationResult") -> list[tuple[str, str, str, str]]:
    """(name, estimate, deviation +/- std, init) for every row of the table."""
    out = []
    for name, row in result.parameter_rows().items():
        angle = is_angle(str(name))
        unit = row["unit"]
        est = f"{row['estimate']:.9g} {unit}"
        if row["fixed"]:
            out.append((str(name), est, "(fixed)", ""))
            continue
        if unit == "rad/(N m)":  # spring constants: no um/mrad scaling
            dev, std = f"{row['deviation']:+.4g} {unit}", f"{row['stddev']:.3g} {unit}"
            out.append((str(name), est, f"{dev} +/- {std}", f"(init = {row['nominal']:.6g} {unit})"))
            continue
        dev = deviation_text(row["deviation"], angle).strip()
        std = deviation_text(row["stddev"], angle).strip()
        init = "guess" if str(name).startswith("fixture") else "init"
        out.append((str(name), est, f"{dev} +/- {std}", f"({init} = {row['nominal']:.9g} {unit})"))
    return out


def correlation_pairs(result: "CalibrationResult", min_correl: float) -> list[tuple[str, str, float]]:
    corr = result.correlation_matrix
    names = result.names
    pairs = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            c = corr[i, j]
            if math.isfinite(c) and abs(c) >= min_correl:
                pairs.append((names[i], names[j], float(c)))
    return sorted(pairs, key=lambda p: -abs(p[2]))


def deviation_table(result: "CalibrationResult") -> list[list[str]]:
    """Thesis Table 5.2's layout: per link a_i, alpha_i, d_i, theta_i; lr, x, y, z on link 1.

    Lengths in um, angles in mrad, ``f`` for fixed parameters; x, y, z are
    the fixture's move from its guess (fixture 0 when there are several).
    """
    table = result.parameter_rows()
    model = result.nominal
    chain = model.chain  # the same layout over a URDF chain's joint origins
    names, labels = chain.joint_rows, chain.joint_labels
    header = [chain.row_title, *(f"{kind} [{'mrad' if is_angle(name) else 'um'}]"
                                 for kind, name in zip(chain.column_kinds, names[0], strict=True))]
    rows = [header + ["lr [um]", "x [um]", "y [um]", "z [um]"]]
    fid = result.layout.fixture_ids[0]
    for i in range(model.n_joints):
        cells = [labels[i]]
        for name in names[i]:
            row = table[name]
            scale = 1e3 if is_angle(name) else 1e6
            cells.append("f" if row["fixed"] else f"{row['deviation'] * scale:.2f}")
        if i == 0:
            rod = table["rod_length"]
            cells.append("f" if rod["fixed"] else f"{rod['deviation'] * 1e6:.2f}")
            for axis in "xyz":
                cells.append(f"{table[f'fixture{fid}_{axis}']['deviation'] * 1e6:.2f}")
        else:
            cells.extend([""] * 4)
        rows.append(cells)
    return rows


PRIOR_HEADER = ("posterior std / prior std, per parameter with a prior: near 0 the data determined it, "
                "from 0.7 on the prior did")


def calibration_report(result: "CalibrationResult", fmt: str = "text", min_correl: float = 0.5) -> str:
    """The fit report as plain text: :func:`text_sections` through :func:`graphcal.sections.render_text` (the
    Markdown report is the document's sections: :func:`graphcal.estimation.report_sections.summary_markdown`)."""
    if fmt != "text":
        raise ValueError(f"fmt must be 'text' (or 'markdown' through CalibrationResult.report), got {fmt!r}")
    return render_text(text_sections(result, min_correl))


def text_sections(result: "CalibrationResult", min_correl: float = 0.5) -> tuple[Section, ...]:
    """The sections of the text report: statistics, parameters, deviations (the table of the Markdown report's
    section), data and prior (with priors), correlations from ``min_correl`` on, outliers."""
    params = _parameter_lines(result)
    dev = deviation_table(result)
    out = [
        Section("statistics", "Statistics", (Fields(tuple(statistics_rows(result))),), text_heading="Calibration"),
        Section("parameters", "Parameters", (Table((), tuple((f"{n}:", e, d, i) for n, e, d, i in params),
                                                   align="lrll", gaps=(1, 2, 2)),),
                note="deviation = estimate - nominal; lengths in um, angles in mrad"),
        Section("deviations", "Deviations in the layout of thesis Table 5.2", (table(dev[0], dev[1:]),),
                note="thesis Table 5.2 layout; f = fixed; x, y, z = fixture move from its guess",
                text_heading="Deviations"),
    ]
    if result.prior_shares():
        out.append(Section("priors", "Data and prior", tuple(Para(line.removeprefix(TEXT_INDENT))
                                                             for line in prior_lines(result)), note=PRIOR_HEADER))
    corrs = correlation_pairs(result, min_correl)
    out.append(Section("correlations", "Correlations",
                       tuple(Para(f"C({a}, {b}) = {c:+.4f}") for a, b, c in corrs) or (Para("none"),),
                       note=f"unreported correlations are < {min_correl:.3f}"))
    out.append(Section("outliers", "Outliers",
                       tuple(Para(line.removeprefix(TEXT_INDENT)) for line in _outlier_lines(result))
                       or (Para("none"),),
                       note=f"|residual| > {result.outlier_threshold_text()}; row = poses.csv data row"))
    return tuple(out)


#: Parameters whose posterior/prior std ratio is below this are summarised in one line of the report.
SHOWN_RATIO = 0.01


def prior_lines(result: "CalibrationResult") -> list[str]:
    """The Data and prior section: per parameter with a prior, its std against the prior's, largest ratio first."""
    shares = sorted(result.prior_shares().items(), key=lambda kv: -kv[1]["ratio"])
    out, rest = [], []
    for name, info in shares:
        if info["ratio"] < SHOWN_RATIO:
            rest.append(info["ratio"])
            continue
        angle = is_angle(name)
        kind = "weak prior" if info["weak"] else "prior"
        if info["determined_by"] == "prior":
            verdict = "the prior"
        else:
            verdict = "the data (with help from the prior)" if info["ratio"] > 0.3 else "the data"
        out.append(f"    {name + ':':<10} std {_short(info['stddev'], angle)}, {kind} "
                   f"{_short(info['prior_sigma'], angle)}, ratio {info['ratio']:.3f}: {verdict}")
    if rest:
        out.append(f"    {len(rest)} {'more' if out else 'parameters'}, each ratio below {SHOWN_RATIO:g} "
                   f"(largest {max(rest):.2g}): the data")
    return out


def _short(value: float, angle: bool) -> str:
    """A std in mrad or urad (angles), mm or um (lengths), labelled."""
    if angle:
        return f"{value * 1e3:.3g} mrad" if value >= 1e-3 else f"{value * 1e6:.3g} urad"
    return f"{value * 1e3:.3g} mm" if value >= 1e-3 else f"{value * 1e6:.3g} um"


def _outlier_lines(result: "CalibrationResult") -> list[str]:
    return [
        f"    row {int(r.row):>6}  fixture {int(r.fixture)}  residual {r.residual * 1e6:>10.2f} um  "
        f"({r.z:+.1f} sigma)"
        for r in result.outlier_list
    ]
