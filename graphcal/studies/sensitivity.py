"""Thesis Tables 3.2-3.8: fix one parameter with an error, re-solve noise-free data, see what the others absorb."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from graphcal.data.dataset import Dataset
from graphcal.errors import GraphcalWarning, SolveError
from graphcal.estimation.consistent import exact_dataset
from graphcal.estimation.graph import fixture_names
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.protocol import Reportable, dataclass_from
from graphcal.robot.model import THESIS_FIXED, TOOL_NAMES, is_angle


@dataclass(frozen=True)
class Sensitivity(Reportable):
    """What fixing one parameter with an error does to the others (thesis Tables 3.2-3.8).

    ``moved`` maps every estimated quantity to its change (m or rad) from the
    truth; ``marks`` gives thesis marks: ``f`` fixed, ``e`` the parameter
    fixed with the error, ``a`` affected (moved by more than the threshold),
    ``-`` not affected.
    """

    parameter: str
    error: float
    threshold_length: float
    threshold_angle: float
    moved: dict[str, float]
    marks: dict[str, str]
    residual_rms: float
    n_joints: int

    def table_rows(self, fixture_id: int = 0) -> list[list[str]]:
        """The thesis table's rows (marks as text), header first."""
        rows = [["Link", "a_i", "alpha_i", "d_i", "theta_i", "lr", "x", "y", "z"]]
        for i in range(self.n_joints):
            cells = [str(i + 1)] + [self.marks.get(f"{k}{i + 1}", "f") for k in ("a", "alpha", "d", "theta")]
            if i == 0:
                cells += [self.marks.get("rod_length", "f")]
                cells += [self.marks.get(n, "-") for n in fixture_names(fixture_id)]
            else:
                cells += [""] * 4
            rows.append(cells)
        return rows

    def table(self) -> pd.DataFrame:
        """One row per parameter: its thesis mark and its change from the truth (m or rad; NaN when held fixed)."""
        names = list(self.marks)
        return pd.DataFrame({"mark": [self.marks[n] for n in names],
                             "moved": [self.moved.get(n, np.nan) for n in names]},
                            index=pd.Index(names, name="name"))

    def report(self) -> str:
        rows = self.table_rows()
        widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
        head = (f"[[Sensitivity]] {self.parameter} fixed with an error of {self.error:g} "
                f"{'rad' if self.parameter != 'rod_length' and is_angle(self.parameter) else 'm'}; "
                f"affected = moved more than {self.threshold_length * 1e6:g} um / {self.threshold_angle * 1e6:g} urad "
                f"(f: fixed, e: error, -: not affected, a: affected); residual rms {self.residual_rms * 1e6:.2f} um")
        body = ["    " + "  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
        return "\n".join([head] + body) + "\n"

    def to_json(self) -> dict:
        return {"parameter": self.parameter, "error": self.error, "marks": self.marks,
                "moved": self.moved, "residual_rms": self.residual_rms, "threshold_length": self.threshold_length,
                "threshold_angle": self.threshold_angle, "n_joints": self.n_joints}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Sensitivity:
        """The table :meth:`to_json` wrote (one without thresholds, written before they were, gets the defaults
        of :func:`sensitivity` and six joints)."""
        return dataclass_from(cls, {"threshold_length": 50e-6, "threshold_angle": 50e-6, "n_joints": 6, **data})




def sensitivity(
    dataset: Dataset,
    parameter: str,
    error: float = 0.01,
    fixed: Sequence[str] | None = None,
    threshold_length: float = 50e-6,
    threshold_angle: float = 50e-6,
) -> Sensitivity:
    """Fix ``parameter`` with ``error`` (m or rad), re-solve, see what moves.

    The truth is the nominal robot with the dataset's fixture guesses and rod
    length; the dataset's poses are moved onto that truth's sphere (noise
    free) so only the error moves anything. The fixed set is the thesis's
    (or ``fixed``), with ``parameter`` in it, and the Hayati betas the robot
    file holds at nominal by default (the thesis's model has none); the rod
    is held fixed.
    """
    truth = dataset.robot
    if not truth.chain.dh_table:
        raise SolveError(f"{dataset.path}: sensitivity (thesis Tables 3.2-3.8) fixes one DH parameter of the thesis's "
                         f"set with an error; robot '{truth.name}' is a URDF chain (see graphcal identifiability)")
    if parameter != "rod_length":
        truth.check_names([parameter])
    centres = {f.id: np.asarray(f.centre, dtype=float) for f in dataset.fixtures}
    exact = exact_dataset(dataset, truth, centres, dataset.rod_length)
    # the thesis's model has no Hayati beta: one its robot file holds at nominal by default stays held
    held_betas = tuple(n for n in truth.fixed_default or () if n.startswith("beta"))
    base = tuple(fixed) if fixed is not None else THESIS_FIXED + held_betas
    if parameter == "rod_length":
        start_rod = dataset.rod_length + error
        fixed_set = base
        model = truth
    else:
        truth.check_names([parameter])
        start_rod = dataset.rod_length
        fixed_set = tuple(dict.fromkeys((*base, parameter)))
        model = truth.with_errors({parameter: error})
    opts = SolveOptions(fixed=fixed_set + tuple(n for n in truth.parameter_names if n in TOOL_NAMES),
                        rod="fixed", covariance_scale="never")
    exact = replace(exact, rod_length=start_rod)
    with warnings.catch_warnings():  # a compensation far from nominal is what this study measures
        warnings.simplefilter("ignore", GraphcalWarning)
        result = solve(exact, opts, model=model)
    if not result.status.ok:
        raise SolveError(f"{dataset.path}: sensitivity of {parameter}: {result.message}")
    moved: dict[str, float] = {}
    marks: dict[str, str] = {}
    table = result.table()
    for name in truth.parameter_names:
        if name in TOOL_NAMES:
            continue
        if name == parameter:
            marks[name] = "e"
        elif name in result.layout.fixed:
            marks[name] = "f"
        else:
            moved[name] = float(table.loc[name, "estimate"] - truth.value(name))
            limit = threshold_angle if is_angle(name) else threshold_length
            marks[name] = "a" if abs(moved[name]) > limit else "-"
    for fid in result.layout.fixture_ids:
        for axis, name in enumerate(fixture_names(fid)):
            moved[name] = float(result.fixture_centre(fid)[axis] - centres[fid][axis])
            marks[name] = "a" if abs(moved[name]) > threshold_length else "-"
    marks["rod_length"] = "e" if parameter == "rod_length" else "f"
    return Sensitivity(parameter, error, threshold_length, threshold_angle, moved, marks,
                       result.residual_rms, truth.n_joints)

