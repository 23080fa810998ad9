"""Fleet report: one robot type, many robots, each calibrated by ``graphcal batch``.

From a batch directory (``summary.csv``/``summary.parquet`` and the result
JSONs, :mod:`graphcal.batch`) of datasets of one robot type, each dataset
one robot:

1. **Distribution.** For every parameter estimated on every robot, the
   deviation from nominal (identified - nominal) across the fleet: mean,
   std, min, max, median, MAD; :func:`graphcal.report.result_figures.fleet_figure` draws them as
   box plots with every robot as a point (lengths in um, angles in mrad).
2. **Outliers.** A robot is flagged on a parameter when its robust z-score
   ``z = (x - median) / (1.4826 MAD)`` exceeds ``z_threshold`` (3.5, the
   Iglewicz-Hoaglin modified z-score). The spread ``1.4826 MAD`` is
   floored at the median of the robots' own stds of that parameter, so a
   fleet more alike than its measurements can tell does not flag noise.
   Flags need at least ``min_robots`` (3) robots.
3. **Scale from the fleet** (the thesis's further work, section 6.1,
   "Solution for scalability", first bullet). A ball-bar fit fixes the
   robot's size only through the rod length: the sphere condition
   ``||p(q; DH) - c|| = l`` is unchanged when every length (the a_i and
   d_i, the fixture centre and l) is multiplied by the same factor, since
   the tool position is homogeneous of degree one in the lengths. When a
   rod is only roughly measured and held at its rough value l_r, the fit
   returns the robot scaled by ``l_r / l_true``: every identified length
   is off by that factor. One robot cannot tell this from its own link
   errors, but a fleet can: the manufacturing errors of its links are
   small (tens to hundreds of um on lengths of hundreds of mm) and
   scatter around the nominal, while a rod error scales all lengths of a
   robot together. So for robot i the scale factor

       s_i = sum_k(L_id,k L_nom,k) / sum_k(L_nom,k ** 2)

   (the least-squares ratio of identified to nominal over the robot's
   large free lengths: a1, a2, d4, d6 for the IRB 140; lengths whose
   |nominal| is at least ``scale_min_fraction`` of the largest) estimates
   ``l_r / l_true`` to about the relative size of its link errors (~5e-4
   for the IRB 140, i.e. ~0.1 mm on a 0.25 m rod), and ``l_r / s_i`` is a
   corrected rod length. The fleet's mean and std of s say how well the
   rods were measured; with one rod shared by the whole fleet, ``l_r /
   mean(s)`` estimates it with the standard error of the mean. Precise
   rod measurement, the costly step, becomes a rough one plus the fleet.
   Fixed lengths (d1, d3, d5 by default) do not enter s: they are held at
   nominal (d1's share of the scale goes into the fixture height, to which
   it is tied).

   A rod is "held at its rough value" when the solves hold it fixed by
   choice (``SolveOptions(rod="fixed")``, the result's ``options.rod``)
   or give it a prior (``rod_length_sigma``; the solve's rod estimate
   then moves with the scale, and s with it, while rod / s stays the
   corrected rod). A rod the solve held fixed
   because the dataset declares it known exactly (``rod_length_known``
   without ``rod_length_sigma``, ``rod = "auto"``) gets no correction:
   there s - 1 is the links' common scale error, not a rod error, and the
   report says the rods were fixed. Nor does a robot whose scale was also
   fixed by something else (a fixture distance, a prior on a length: the
   result's ``scale_fixed_by``).
4. **One robot, one dataset.** Results of the same dataset (the same
   ``dataset_sha256``, e.g. one dataset given twice to ``graphcal batch``)
   are one robot: the first is used and the report says so.

A robot flagged on all its large lengths at once, with an outlying s_i,
points to its rod rather than its links.
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from graphcal.batch.options import FleetOptions
from graphcal.batch.summary import read_summary
from graphcal.errors import GraphcalError, param
from graphcal.estimation.result import CalibrationResult
from graphcal.figures import figure_png
from graphcal.protocol import Reportable
from graphcal.report.result_figures import fleet_figure
from graphcal.robot.model import is_angle

#: 1 / Phi^-1(3/4): MAD to std for normal data.
MAD_TO_STD = 1.4826
UM, MRAD, PPM = 1e6, 1e3, 1e6
#: Rod lengths (m) closer than this are one rod for :attr:`FleetReport.shared_rod`.
SHARED_ROD_TOLERANCE = 1e-9
#: ``scale_fixed_by`` of a result whose scale only the rod fixed.
SCALE_BY_ROD = "the rod length"




@dataclass(frozen=True, eq=False)
class FleetReport(Reportable):
    """The fleet analysis. SI units in every table (m, rad); the text shows um, mrad, ppm.

    Attributes
    ----------
    robot : the robot type (the results' ``robot``).
    robots : robot (dataset) names, in batch order.
    deviation, stddev : (robots x parameters) identified - nominal and its std, m or rad.
    z : (robots x parameters) robust z-scores (NaN with fewer than ``min_robots``).
    stats : per parameter: unit, n, mean, std, min, max, median, mad, spread
        (the z denominator), flagged (comma-separated robots).
    flags : one row per flag: robot, parameter, unit, deviation, median, z.
    scale : per robot: s, s_std (from the solve's covariance), rod_length
        (as solved, m), rod_fixed (held fixed in the solve), rod_exact (held
        fixed because the dataset declares it known exactly), rod_corrected
        (rod_length / s, m; NaN where no correction applies: an exact rod,
        or a scale fixed by more than the rod), z.
    scale_lengths : the lengths s is computed from.
    excluded : (dataset, status, message) of datasets left out (not converged).
    notes : what was left out of the analysis and why.
    """

    robot: str
    robots: tuple[str, ...]
    deviation: pd.DataFrame
    stddev: pd.DataFrame
    z: pd.DataFrame
    stats: pd.DataFrame
    flags: pd.DataFrame
    scale: pd.DataFrame
    scale_lengths: tuple[str, ...]
    excluded: tuple[tuple[str, str, str], ...]
    notes: tuple[str, ...]
    options: FleetOptions

    # ------------------------------------------------------------- numbers
    @property
    def scale_mean(self) -> float:
        """Mean scale factor of the fleet (dimensionless)."""
        return float(self.scale["s"].mean()) if len(self.scale) else math.nan

    @property
    def scale_std(self) -> float:
        """Std of the scale factors across robots (ddof 1)."""
        return float(self.scale["s"].std(ddof=1)) if len(self.scale) > 1 else math.nan

    @property
    def scale_sem(self) -> float:
        """Standard error of :attr:`scale_mean`."""
        return self.scale_std / math.sqrt(len(self.scale)) if len(self.scale) > 1 else math.nan

    @property
    def rods_exact(self) -> bool:
        """True when every robot's rod was held fixed in its solve as known exactly (no correction applies)."""
        return bool(len(self.scale)) and bool(self.scale["rod_exact"].all())

    @property
    def shared_rod(self) -> float | None:
        """The rod length (m) when every robot's rod can be corrected and all were solved at the same value, else None.

        The same value to ``SHARED_ROD_TOLERANCE``: a roughly measured rod
        (a prior) stays at its measured value, the data being blind to the
        scale.
        """
        if not len(self.scale) or not self.scale["rod_corrected"].notna().all():
            return None
        rods = self.scale["rod_length"].to_numpy()
        return float(rods[0]) if np.ptp(rods) <= SHARED_ROD_TOLERANCE else None

    @property
    def flagged_robots(self) -> tuple[str, ...]:
        """Robots with at least one flag, in batch order."""
        names = set(self.flags["robot"])
        return tuple(r for r in self.robots if r in names)

    # ----------------------------------------------------------------- text
    def table(self) -> pd.DataFrame:
        """Per parameter statistics across the fleet, SI: :attr:`stats`."""
        return self.stats

    def report(self) -> str:
        """The fleet tables as plain text."""
        lines = [f"[[Fleet]] {self.robot}: {len(self.robots)} robot(s) ({', '.join(self.robots)})"]
        for name, status, message in self.excluded:
            lines.append(f"  left out {name}: {status}: {message}")
        lines += [f"  note: {n}" for n in self.notes]
        lines.append("[[Parameters]] deviation from nominal across robots (lengths um, angles mrad)")
        w = max([8, *(len(str(n)) for n in self.stats.index)])
        lines.append(f"  {'name':<{w}} {'unit':>4} {'n':>3} {'mean':>9} {'std':>9} {'min':>9} {'max':>9} "
                     f"{'median':>9} {'spread':>9}  flagged")
        for name, r in self.stats.iterrows():
            k = MRAD if r["unit"] == "rad" else UM
            unit = "mrad" if r["unit"] == "rad" else "um"
            cells = " ".join(f"{_fmt(r[c] * k):>9}" for c in ("mean", "std", "min", "max", "median", "spread"))
            lines.append(f"  {name:<{w}} {unit:>4} {int(r['n']):>3} {cells}  {r['flagged']}")
        lines.append(
            f"[[Flagged]] |robust z| > {self.options.z_threshold:g}, z = (x - median) / max(1.4826 MAD, median std)"
        )
        if len(self.robots) < self.options.min_robots:
            lines.append(f"  not computed: fewer than {self.options.min_robots} robots")
        elif not len(self.flags):
            lines.append("  none")
        for r in self.flags.itertuples(index=False):
            k, unit = (MRAD, "mrad") if r.unit == "rad" else (UM, "um")
            lines.append(f"  {r.robot:<20} {r.parameter:<{w}} deviation {r.deviation * k:10.2f} {unit:<4} "
                         f"(fleet median {r.median * k:.2f}) z {r.z:+.1f}")
        lines.append("[[Scale]] s = identified / nominal (least squares over "
                     f"{', '.join(self.scale_lengths) or 'none'}); rod / s corrects a roughly measured rod")
        if not len(self.scale):
            lines.append("  not computed: no free lengths to compare")
        else:
            lines.append(f"  {'robot':<20} {'s - 1 ppm':>10} {'+/- ppm':>8} {'rod m':>10} {'rod/s m':>10} {'z':>6}")
            for name, r in self.scale.iterrows():
                rod = f"{r['rod_length']:.6f}" + ("" if r["rod_fixed"] else "*")
                corrected = "-" if pd.isna(r["rod_corrected"]) else f"{r['rod_corrected']:.6f}"
                lines.append(f"  {name:<20} {(r['s'] - 1) * PPM:10.1f} {_fmt(r['s_std'] * PPM):>8} {rod:>10} "
                             f"{corrected:>10} {_fmt(r['z']):>6}")
            if not self.scale["rod_fixed"].all():
                lines.append("  * rod estimated by the solve (not held at a measured value)")
            exact = self.scale["rod_exact"]
            if self.rods_exact:
                lines.append("  no rod correction: every rod length was held fixed in the solves as known exactly "
                             "(rod_length_known without rod_length_sigma), so s - 1 is the links' common scale error, "
                             "not a rod error")
            elif exact.any():
                lines.append(f"  no rod correction for {', '.join(self.scale.index[exact])}: rod held fixed in the "
                             "solve as known exactly")
            other = self.scale[~exact & self.scale["rod_corrected"].isna()]
            if len(other):
                lines.append(f"  no rod correction for {', '.join(other.index)}: the scale was fixed by more than the "
                             "rod (the result's scale_fixed_by)")
            lines.append(f"  fleet: mean s - 1 = {(self.scale_mean - 1) * PPM:.1f} ppm, std "
                         f"{_fmt(self.scale_std * PPM)} ppm, standard error {_fmt(self.scale_sem * PPM)} ppm "
                         f"({len(self.scale)} robots)")
            rod = self.shared_rod
            if rod is not None:
                est = rod / self.scale_mean
                sem = rod * self.scale_sem / self.scale_mean**2
                lines.append(f"  one rod for the fleet: {rod:.6f} m as measured -> {est:.6f} m +/- {_fmt(sem * 1e6)} "
                             "um from the fleet's mean scale")
        return "\n".join(lines) + "\n"

    def png(self) -> bytes:
        """:func:`graphcal.report.result_figures.fleet_figure` as PNG bytes."""
        return figure_png(fleet_figure(self))

    # ----------------------------------------------------------------- HTML
    def html(self) -> str:
        """One self-contained HTML page: the tables and the figure (embedded PNG)."""
        esc = html.escape
        image = base64.b64encode(self.png()).decode("ascii")
        text = esc(self.report())
        return (
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>Fleet report: {esc(self.robot)}</title>\n"
            "<style>body{font-family:sans-serif;margin:20px auto;max-width:1100px;color:#1b1f24}"
            "pre{font-size:0.85em;background:#f6f8fa;padding:10px;overflow-x:auto}"
            "img{max-width:100%;border:1px solid #dde3e8}</style>\n</head>\n<body>\n"
            f"<h1>Fleet report: {esc(self.robot)}, {len(self.robots)} robots</h1>\n"
            f"<pre>{text}</pre>\n"
            f"<figure><img src=\"data:image/png;base64,{image}\" alt=\"fleet parameter distributions\">"
            "<figcaption>Deviation of each identified parameter from nominal, every robot a point "
            "(red: flagged), and each robot's scale factor.</figcaption></figure>\n"
            "</body>\n</html>\n"
        )


def _fmt(value: float) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.2f}"


# ----------------------------------------------------------------- analysis
def _parameters(result: CalibrationResult) -> dict[str, dict[str, Any]]:
    """The result's robot parameters: ``{name: {nominal, estimate, stddev, fixed, ...}}`` (SI units)."""
    rows = result.parameter_rows()
    return {name: rows[name] for name in result.nominal.parameter_names}


def _std(value: float) -> float:
    """A std as the result file holds it: a zero or non-finite one is unknown (NaN)."""
    return float(value) if value and math.isfinite(value) else math.nan


def _covariance(result: CalibrationResult, names: Sequence[str]) -> np.ndarray:
    """Covariance of ``names`` from the result's correlations and stds (NaN when missing)."""
    params = _parameters(result)
    order = list(result.names)
    std = np.array([_std(params[n]["stddev"]) for n in names], dtype=float)
    if not all(n in order for n in names):
        return np.diag(std**2)
    idx = [order.index(n) for n in names]
    return result.correlation_matrix[np.ix_(idx, idx)] * np.outer(std, std)


def scale_factor(result: CalibrationResult, lengths: Sequence[str]) -> tuple[float, float]:
    """Least-squares ratio of identified to nominal over ``lengths``, and its std.

    ``s = sum(L_id L_nom) / sum(L_nom^2)``; the std propagates the solve's
    covariance of the lengths (the measurement noise only, not the link
    errors, which dominate the spread across a fleet).
    """
    params = _parameters(result)
    nom = np.array([params[n]["nominal"] for n in lengths], dtype=float)
    est = np.array([params[n]["estimate"] for n in lengths], dtype=float)
    w = nom / float(nom @ nom)
    cov = _covariance(result, lengths)
    return float(w @ est), float(math.sqrt(max(float(w @ cov @ w), 0.0)))


def _median(values: np.ndarray) -> float:
    """Median of the finite values (NaN when there are none), without numpy's all-NaN warning."""
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else math.nan


def _robust_z(values: np.ndarray, floor: float) -> tuple[np.ndarray, float, float, float]:
    median = float(np.median(values))
    mad = float(np.median(np.abs(values - median)))
    spread = max(MAD_TO_STD * mad, floor if math.isfinite(floor) else 0.0)
    if spread <= 0:
        return np.zeros_like(values), median, mad, spread
    return (values - median) / spread, median, mad, spread


def fleet_report(
    results: Sequence[CalibrationResult],
    names: Sequence[str] | None = None,
    options: FleetOptions = FleetOptions(),
    excluded: Sequence[tuple[str, str, str]] = (),
) -> FleetReport:
    """Analyse a fleet from its results (one robot each, one robot type).

    Parameters
    ----------
    results : the robots' results, e.g. ``CalibrationResult.read(path)`` of each result JSON (SI).
    names : robot names (default: each result's dataset name), unique.
    options : thresholds and the scale-factor lengths.
    excluded : datasets left out before (shown in the report).

    Returns
    -------
    FleetReport. Raises :class:`GraphcalError` for no results, duplicate
    names or more than one robot type.
    """
    if not results:
        raise GraphcalError("the fleet has no solved dataset to analyse")
    names = [r.dataset_name or f"robot{i}" for i, r in enumerate(results)] if names is None else list(names)
    if len(set(names)) != len(names):
        raise GraphcalError(f"fleet robot names must be unique, got {', '.join(names)}")
    if len(names) != len(results):
        raise GraphcalError(f"fleet: {len(results)} results but {len(names)} names")
    types = sorted({r.robot_spec for r in results})
    if len(types) > 1:
        raise GraphcalError(f"a fleet is one robot type, these results are of {', '.join(types)}: choose one with "
                            f"{param('robot')}")
    results, names, notes = _one_result_per_dataset(results, names)
    tables = [_parameters(r) for r in results]
    order = list(tables[0])
    free = [p for p in order if all(p in t and not t[p]["fixed"] for t in tables)]
    mixed = [p for p in order if p not in free and any(p in t and not t[p]["fixed"] for t in tables)]
    if mixed:
        notes.append(f"left out {', '.join(mixed)}: estimated on some robots and fixed on others")
    dev = pd.DataFrame(
        [[t[p]["estimate"] - t[p]["nominal"] for p in free] for t in tables],
        index=names, columns=free, dtype=float,
    )
    std = pd.DataFrame(
        [[t[p]["stddev"] if math.isfinite(t[p]["stddev"]) else math.nan for p in free] for t in tables],
        index=names, columns=free, dtype=float,
    )
    z = pd.DataFrame(np.nan, index=names, columns=free)
    enough = len(results) >= options.min_robots
    stats_rows, flag_rows = [], []
    for p in free:
        x = dev[p].to_numpy()
        zp, median, mad, spread = _robust_z(x, _median(std[p].to_numpy()))
        if enough:
            z[p] = zp
        hits = [n for n, v in zip(names, zp, strict=True) if enough and abs(v) > options.z_threshold]
        for n in hits:
            flag_rows.append({"robot": n, "parameter": p, "unit": "rad" if is_angle(p) else "m",
                              "deviation": float(dev.loc[n, p]), "median": median, "z": float(z.loc[n, p])})
        stats_rows.append({
            "name": p, "unit": "rad" if is_angle(p) else "m", "n": len(x), "mean": float(np.mean(x)),
            "std": float(np.std(x, ddof=1)) if len(x) > 1 else math.nan, "min": float(np.min(x)),
            "max": float(np.max(x)), "median": median, "mad": mad, "spread": spread, "flagged": ", ".join(hits),
        })
    stats = pd.DataFrame.from_records(
        stats_rows, columns=["name", "unit", "n", "mean", "std", "min", "max", "median", "mad", "spread", "flagged"]
    ).set_index("name")
    flags = pd.DataFrame.from_records(flag_rows, columns=["robot", "parameter", "unit", "deviation", "median", "z"])
    if len(flags):  # batch order of robots, then parameter order
        flags = flags.sort_values(["robot", "parameter"], key=lambda c: c.map(
            {n: i for i, n in enumerate(names)} if c.name == "robot" else {q: i for i, q in enumerate(free)}
        )).reset_index(drop=True)

    lengths = _scale_lengths(results[0], free, options)
    scale_rows = []
    if lengths:
        for n, r in zip(names, results, strict=True):
            s, s_std = scale_factor(r, lengths)
            rod = float(r.rod_length)
            exact = _rod_exact(r)
            correctable = not exact and r.descriptions.get("scale", SCALE_BY_ROD) == SCALE_BY_ROD
            scale_rows.append({"robot": n, "s": s, "s_std": s_std, "rod_length": rod,
                               "rod_fixed": not r.layout.rod_free, "rod_exact": exact,
                               "rod_corrected": rod / s if correctable else math.nan})
    else:
        notes.append("no scale factor: no free length with a nominal value large enough")
    scale = pd.DataFrame.from_records(
        scale_rows, columns=["robot", "s", "s_std", "rod_length", "rod_fixed", "rod_exact", "rod_corrected"]
    ).set_index("robot")
    scale["z"] = math.nan
    if enough and len(scale):
        scale["z"] = _robust_z(scale["s"].to_numpy(), _median(scale["s_std"].to_numpy()))[0]
    return FleetReport(
        robot=types[0], robots=tuple(names), deviation=dev, stddev=std, z=z, stats=stats, flags=flags,
        scale=scale, scale_lengths=tuple(lengths), excluded=tuple(excluded), notes=tuple(notes), options=options,
    )


def _rod_exact(result: CalibrationResult) -> bool:
    """Whether the solve held the rod fixed because the dataset declares it known exactly.

    That is a fixed rod under ``rod = "auto"`` (the dataset's word); one
    held fixed by ``rod = "fixed"`` is the user's choice (a rough rod held
    at its rough value, the case the fleet's scale corrects).
    """
    if result.layout.rod_free:
        return False
    return result.options.rod != "fixed"


def _one_result_per_dataset(
    results: Sequence[CalibrationResult], names: Sequence[str]
) -> tuple[list[CalibrationResult], list[str], list[str]]:
    """The first result of each dataset (``dataset_sha256``), their names, and a note per dataset counted once.

    Results without a fingerprint are each their own robot.
    """
    first: dict[str, int] = {}
    repeats: dict[str, list[str]] = {}
    keep = []
    for i, r in enumerate(results):
        sha = r.dataset_fingerprint
        if sha and sha in first:
            repeats[sha].append(names[i])
            continue
        if sha:
            first[sha], repeats[sha] = i, []
        keep.append(i)
    notes = [f"{1 + len(rest)} results of one dataset (sha256 {sha[:12]}...) counted once: {names[first[sha]]} used, "
             f"{', '.join(rest)} left out" for sha, rest in repeats.items() if rest]
    return [results[i] for i in keep], [names[i] for i in keep], notes


def _scale_lengths(result: CalibrationResult, free: Sequence[str], options: FleetOptions) -> list[str]:
    params = _parameters(result)
    if options.scale_lengths is not None:
        bad = [n for n in options.scale_lengths if n not in free or is_angle(n)]
        if bad:
            raise GraphcalError(f"scale lengths must be lengths estimated on every robot: {', '.join(bad)}")
        return list(options.scale_lengths)
    candidates = [p for p in free if not is_angle(p)]
    if not candidates:
        return []
    largest = max(abs(params[p]["nominal"]) for p in candidates)
    return [p for p in candidates if largest > 0 and abs(params[p]["nominal"]) >= options.scale_min_fraction * largest]


# ------------------------------------------------------------------ loading
def load_fleet(
    batch_dir: Path | str, robot: str | None = None, options: FleetOptions = FleetOptions()
) -> FleetReport:
    """:func:`fleet_report` of a ``graphcal batch`` output directory.

    Uses the datasets whose status is ``converged`` (the others are listed
    as left out), reading each ``<dataset>.json``. ``robot`` selects one
    robot type from a mixed batch.
    """
    batch_dir = Path(batch_dir)
    summary = read_summary(batch_dir)
    results, names, excluded = [], [], []
    for row in summary.itertuples(index=False):
        name, status = str(row.dataset), str(row.status)
        if robot is not None and not pd.isna(row.robot) and str(row.robot) != robot:
            continue
        if status != "converged":
            message = "" if pd.isna(row.message) else str(row.message)
            excluded.append((name, status, message))
            continue
        results.append(CalibrationResult.read(batch_dir / f"{name}.json",
                                              what=" (listed in the summary): re-run graphcal batch"))
        names.append(name)
    if not results:
        which = f" of robot {robot}" if robot else ""
        raise GraphcalError(f"{batch_dir}: no converged dataset{which} in the summary to build a fleet from")
    return fleet_report(results, names, options, excluded)


# ---------------------------------------------------------------------- CLI


