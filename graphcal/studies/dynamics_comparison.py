"""Thesis Tables 5.2 vs 5.3: the identification with and without the joint-stiffness correction, side by side."""

from __future__ import annotations

from dataclasses import dataclass, replace

import pandas as pd

from graphcal.data.dataset import Dataset
from graphcal.errors import SolveError
from graphcal.estimation.fit_report import deviation_table
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import solve
from graphcal.protocol import Reportable
from graphcal.robot.model import is_angle


@dataclass(frozen=True)
class DynamicsComparison(Reportable):
    """The same data identified without and with the stiffness correction (thesis Tables 5.2 vs 5.3)."""

    without: CalibrationResult
    with_correction: CalibrationResult

    def table(self):
        """DataFrame per free parameter: deviations and stds without/with (SI), and the change."""

        a, b = self.without.table(), self.with_correction.table()
        names = [n for n in a.index if not a.loc[n, "fixed"] and n in b.index and not n.startswith("spring")]
        return pd.DataFrame({
            "without": a.loc[names, "deviation"], "without_std": a.loc[names, "stddev"],
            "with": b.loc[names, "deviation"], "with_std": b.loc[names, "stddev"],
            "change": b.loc[names, "deviation"] - a.loc[names, "deviation"],
        })

    def report(self) -> str:
        lines = ["[[Dynamics comparison]] identification without (thesis Table 5.2) and with (Table 5.3) "
                 "the joint-stiffness correction of eq. 5.1, same poses; lengths in um, angles in mrad"]
        for label, r in (("without", self.without), ("with", self.with_correction)):
            lines.append(f"    {label:<8} residual rms {r.residual_rms * 1e6:8.2f} um, reduced chi-square "
                         f"{r.reduced_chi2:8.4f}, status {r.status}")
        df = self.table()
        lines.append(f"    {'name':<12} {'without':>22} {'with':>22} {'change':>10}")
        for name, row in df.iterrows():
            scale, unit = (1e3, "mrad") if is_angle(str(name)) else (1e6, "um")
            lines.append(
                f"    {str(name):<12} {row['without'] * scale:>10.2f} +/- {row['without_std'] * scale:<7.2f}"
                f" {row['with'] * scale:>10.2f} +/- {row['with_std'] * scale:<7.2f} "
                f"{row['change'] * scale:>10.2f} {unit}"
            )
        for label, r in (("Table 5.2 layout, without", self.without), ("Table 5.3 layout, with", self.with_correction)):
            rows = deviation_table(r)
            widths = [max(len(x[c]) for x in rows) for c in range(len(rows[0]))]
            lines.append(f"    [{label}]")
            lines += ["    " + "  ".join(c.rjust(w) for c, w in zip(x, widths, strict=True)).rstrip() for x in rows]
        return "\n".join(lines) + "\n"


def dynamics_comparison(dataset: Dataset, options: SolveOptions = SolveOptions()) -> DynamicsComparison:
    """Identify ``dataset`` with its ``[dynamics]`` correction and again on the raw readings."""
    if dataset.dynamics is None:
        raise SolveError(f"{dataset.path}: the comparison with and without the [dynamics] correction needs a "
                         "[dynamics] block and torque columns")
    raw = replace(dataset, dynamics=None, q=dataset.q_measured)
    return DynamicsComparison(without=solve(raw, replace(options, compliance=())),
                              with_correction=solve(dataset, options))

