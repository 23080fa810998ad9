"""Studies of a dataset beyond one solve: identifiability at a point, and the
thesis's sensitivity tables (Tables 3.2-3.8).

Both work from the dataset's own poses, so they answer "what can *these*
poses identify, and what does a wrong fixed value do to the rest".
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
import pandas as pd

from graphcal.data.dataset import Dataset
from graphcal.data.tables import readonly
from graphcal.errors import SolveError
from graphcal.estimation.fit_report import deviation_table
from graphcal.estimation.graph import build_problem, fixture_names
from graphcal.estimation.identifiability import (
    DEFAULT_THRESHOLD_ANGLE,
    DEFAULT_THRESHOLD_LENGTH,
    Identifiability,
    analyse,
)
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.result import CalibrationResult
from graphcal.estimation.solve import solve
from graphcal.robot.ik import position_ik, project_to_sphere
from graphcal.robot.model import THESIS_FIXED, RobotModel, default_fixed, is_angle


def _preferred_fixed(model: RobotModel) -> tuple[str, ...]:
    try:
        return default_fixed(model)
    except Exception:  # noqa: BLE001 - robots without a default fixed set
        return ()


def dataset_identifiability(
    dataset: Dataset,
    parameters: Sequence[str] | None = None,
    at: str = "nominal",
    result: CalibrationResult | None = None,
    tolerance: float = 1e-8,
    threshold_length: float = DEFAULT_THRESHOLD_LENGTH,
    threshold_angle: float = DEFAULT_THRESHOLD_ANGLE,
    options: SolveOptions = SolveOptions(),
) -> Identifiability:
    """Identifiability of ``parameters`` (default: every robot parameter, all
    fixture coordinates and the rod length) with the dataset's poses and noise.

    ``at`` is ``"nominal"`` (nominal model, fixture guesses, measured rod) or
    ``"solution"`` (the identified model, fixtures and rod of ``result``,
    solving with ``options`` first when no result is given).
    """
    model = dataset.robot
    if parameters is None:
        robot_params = tuple(n for n in model.parameter_names if not n.startswith("tool_"))
        if any(model.tool):
            robot_params = model.parameter_names
        rod = True
    else:
        model.check_names([p for p in parameters if p != "rod_length" and not p.startswith("fixture")])
        robot_params = tuple(n for n in model.parameter_names if n in parameters)
        rod = "rod_length" in parameters
    centres = None
    rod_length = None
    if at == "solution":
        if result is None:
            result = solve(dataset, options)
            if result.status == "rank-deficient":
                raise SolveError(f"{dataset.path}: cannot analyse at the solution: {result.message}")
        model = result.identified
        centres = {fid: result.fixture_centre(fid) for fid in result.layout.fixture_ids}
        rod_length = result.rod_length
    elif at != "nominal":
        raise SolveError(f"--at must be 'nominal' or 'solution', got '{at}'")
    fixed = tuple(n for n in model.parameter_names if n not in robot_params)
    opts = replace(options, fixed=fixed, fix=(), free=(), rod="free" if rod else "fixed")
    # Structural identifiability: linearise where the poses are consistent with the
    # point (readings moved onto its sphere by the least joint motion), so that exact
    # symmetries such as the global scale show as exact null directions, not as
    # directions the residuals' noise happens to make weakly observable.
    point_centres = centres or {f.id: np.asarray(f.centre, dtype=float) for f in dataset.fixtures}
    point_rod = dataset.rod_length if rod_length is None else rod_length
    consistent = exact_dataset(dataset, model, point_centres, point_rod)
    # The moved poses differ from the readings by about the joint noise, so their
    # propagated noise model (sphere sigmas and socket covariances alike) is the dataset's.
    problem = build_problem(consistent, opts, model=model, centres=centres, rod_length=rod_length, check_scale=False)
    jac, _ = problem.whitened_jacobian(problem.initial)
    names = problem.layout.estimated_names
    if parameters is not None:
        keep = [i for i, n in enumerate(names) if n in parameters or n in robot_params or (rod and n == "rod_length")
                or (n.startswith("fixture") and n in parameters)]
        if any(p.startswith("fixture") for p in parameters):
            jac, names = jac[:, keep], tuple(names[i] for i in keep)
    preferred = _preferred_fixed(dataset.robot) + ("rod_length",)
    return analyse(
        jac, names, at=at, tolerance=tolerance, threshold_length=threshold_length,
        threshold_angle=threshold_angle, preferred_fixed=preferred, n_joints=model.n_joints,
    )


# ---------------------------------------------------------------- sensitivity
@dataclass(frozen=True)
class Sensitivity:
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

    def table(self, fixture_id: int = 0) -> list[list[str]]:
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

    def text(self) -> str:
        rows = self.table()
        widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
        head = (f"[[Sensitivity]] {self.parameter} fixed with an error of {self.error:g} "
                f"{'rad' if self.parameter != 'rod_length' and is_angle(self.parameter) else 'm'}; "
                f"affected = moved more than {self.threshold_length * 1e6:g} um / {self.threshold_angle * 1e6:g} urad "
                f"(f: fixed, e: error, -: not affected, a: affected); residual rms {self.residual_rms * 1e6:.2f} um")
        return "\n".join([head] + ["    " + "  ".join(c.rjust(w) for c, w in zip(r, widths)).rstrip() for r in rows]) + "\n"

    def to_json(self) -> dict:
        return {"parameter": self.parameter, "error": self.error, "marks": self.marks,
                "moved": self.moved, "residual_rms": self.residual_rms}


def exact_dataset(dataset: Dataset, truth: RobotModel, centres: dict[int, np.ndarray], rod: float) -> Dataset:
    """The dataset's poses moved (least joint motion) onto the truth's spheres (or into its
    sockets): noise-free readings."""
    q = np.array(dataset.q)
    kinds = {f.id: f.kind for f in dataset.fixtures}
    for fid, c in centres.items():
        sel = dataset.fixture_id == fid
        if kinds[fid] == "socket":  # the ball exactly in the socket
            q[sel], ok = position_ik(truth, np.broadcast_to(c, (int(sel.sum()), 3)), q[sel], tol=1e-12)
        else:
            q[sel], ok = project_to_sphere(truth, q[sel], c, rod)
        if not ok.all():
            raise SolveError(f"{dataset.path}: could not place {int((~ok).sum())} poses on the sphere")

    return replace(dataset, q=readonly(q), q_measured=readonly(q), dynamics=None, torques=None)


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
    (or ``fixed``), with ``parameter`` in it; the rod is held fixed.
    """
    truth = dataset.robot
    centres = {f.id: np.asarray(f.centre, dtype=float) for f in dataset.fixtures}
    exact = exact_dataset(dataset, truth, centres, dataset.rod_length)
    base = tuple(fixed) if fixed is not None else THESIS_FIXED
    if parameter == "rod_length":
        start_rod = dataset.rod_length + error
        fixed_set = base
        model = truth
    else:
        truth.check_names([parameter])
        start_rod = dataset.rod_length
        fixed_set = tuple(dict.fromkeys((*base, parameter)))
        model = truth.with_errors({parameter: error})
    opts = SolveOptions(fixed=fixed_set + tuple(n for n in truth.parameter_names if n.startswith("tool_")),
                        rod="fixed", covariance_scale="never")
    exact = replace(exact, rod_length=start_rod)
    result = solve(exact, opts, model=model)
    if result.status == "rank-deficient":
        raise SolveError(f"{dataset.path}: sensitivity of {parameter}: {result.message}")
    moved: dict[str, float] = {}
    marks: dict[str, str] = {}
    table = result.table
    for name in truth.parameter_names:
        if name.startswith("tool_"):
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


# ---------------------------------------------------------- dynamics comparison
@dataclass(frozen=True)
class DynamicsComparison:
    """The same data identified without and with the stiffness correction (thesis Tables 5.2 vs 5.3)."""

    without: CalibrationResult
    with_correction: CalibrationResult

    def table(self):
        """DataFrame per free parameter: deviations and stds without/with (SI), and the change."""

        a, b = self.without.table, self.with_correction.table
        names = [n for n in a.index if not a.loc[n, "fixed"] and n in b.index and not n.startswith("spring")]
        return pd.DataFrame({
            "without": a.loc[names, "deviation"], "without_std": a.loc[names, "stddev"],
            "with": b.loc[names, "deviation"], "with_std": b.loc[names, "stddev"],
            "change": b.loc[names, "deviation"] - a.loc[names, "deviation"],
        })

    def text(self) -> str:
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
                f" {row['with'] * scale:>10.2f} +/- {row['with_std'] * scale:<7.2f} {row['change'] * scale:>10.2f} {unit}"
            )
        for label, r in (("Table 5.2 layout, without", self.without), ("Table 5.3 layout, with", self.with_correction)):
            rows = deviation_table(r)
            widths = [max(len(x[c]) for x in rows) for c in range(len(rows[0]))]
            lines.append(f"    [{label}]")
            lines += ["    " + "  ".join(c.rjust(w) for c, w in zip(x, widths)).rstrip() for x in rows]
        return "\n".join(lines) + "\n"


def dynamics_comparison(dataset: Dataset, options: SolveOptions = SolveOptions()) -> DynamicsComparison:
    """Identify ``dataset`` with its ``[dynamics]`` correction and again on the raw readings."""
    if dataset.dynamics is None:
        raise SolveError(f"{dataset.path}: --compare-dynamics needs a [dynamics] block and torque columns")
    raw = replace(dataset, dynamics=None, q=dataset.q_measured)
    return DynamicsComparison(without=solve(raw, replace(options, compliance=())), with_correction=solve(dataset, options))
