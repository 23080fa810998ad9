"""The result of an identification: :class:`CalibrationResult` and its JSON contract."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping, NamedTuple

import numpy as np

from graphcal.data.export import with_spring_estimates
from graphcal.estimation.diagnostics import Diagnostics, Status
from graphcal.estimation.far import far_from_nominal
from graphcal.estimation.fit_report import calibration_report
from graphcal.estimation.generalisation import Generalisation, generalisation
from graphcal.estimation.heldout import HeldOutPrediction
from graphcal.estimation.layout import Layout, fixture_names
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.outliers import expected_by_chance, pose_thresholds, threshold
from graphcal.estimation.priors import prior_shares
from graphcal.estimation.rank import RankAnalysis
from graphcal.estimation.report_sections import summary_html, summary_markdown
from graphcal.estimation.result_json import read_result_fields, result_fields, result_to_json
from graphcal.io import json_number
from graphcal.lazy import pandas as pd
from graphcal.protocol import Reportable
from graphcal.robot.model import RobotModel, is_angle
from graphcal.robot.positioner import Positioner

#: The columns of :meth:`CalibrationResult.table` (and keys of :meth:`~CalibrationResult.parameter_rows`).
PARAMETER_COLUMNS = ("nominal", "estimate", "deviation", "stddev", "fixed", "unit")


class Outlier(NamedTuple):
    """A pose the noise model does not explain (:attr:`CalibrationResult.outlier_list`)."""

    row: int  #: poses.csv data row
    fixture: int
    residual: float  #: m
    sigma: float  #: m
    z: float  #: residual / sigma


#: A free parameter whose std exceeds this is reported non-identifiable (m, rad).
NON_IDENTIFIABLE_STD = {"length": 1e-3, "angle": 1e-3}


@dataclass(frozen=True, eq=False)
class CalibrationResult(Reportable):
    """Everything an identification produced. SI units (m, rad).

    ``names`` (``layout.estimated_names``) orders ``estimates``, ``initial``
    and ``covariance``: free robot parameters, fixture coordinates, then the
    rod length when it was estimated. ``residuals`` and ``sigmas`` (m) are
    per pose, in dataset order, with ``rows`` their poses.csv rows.
    ``final_error`` and ``initial_error`` are GTSAM's graph error (half the sum of the
    robust losses); ``chi2`` is the plain sum of squared whitened residuals.
    """

    dataset_name: str
    dataset_path: str
    robot_spec: str
    nominal: RobotModel
    identified: RobotModel
    layout: Layout
    options: SolveOptions
    estimates: np.ndarray
    initial: np.ndarray
    covariance: np.ndarray
    covariance_scale: float
    fixture_guess: Mapping[int, tuple[float, float, float]]
    rod_length: float
    rod_length_nominal: float
    residuals: np.ndarray
    sigmas: np.ndarray
    rows: np.ndarray
    fixture_id: np.ndarray
    status: Status
    message: str
    iterations: int
    initial_error: float
    final_error: float
    chi2: float
    dof: int
    final_step: float
    rank: RankAnalysis | None
    descriptions: Mapping[str, str] = field(default_factory=dict)
    excluded_rows: tuple[int, ...] = ()
    #: True when this is the refit without outliers (:func:`graphcal.estimation.solve.refit_without_outliers`).
    refit: bool = False
    reduced_chi2_inliers: float = float("nan")
    pose_z: np.ndarray | None = None
    #: Residual dimension of each pose: 1 (sphere) or 3 (socket); None: all 1.
    pose_dims: np.ndarray | None = None
    spring_nominal: Mapping[str, float] = field(default_factory=dict)
    spring_prior_sigma: Mapping[str, float] = field(default_factory=dict)
    #: std (m or rad) of every robot parameter's prior, the user's and the weak ones toward nominal
    prior_sigma: Mapping[str, float] = field(default_factory=dict)
    #: the robot parameters whose prior is a weak prior toward nominal (SolveOptions.weak_priors)
    weak_prior_names: tuple[str, ...] = ()
    #: socket poses: (seating error m per axis as the noise model has it, its std m when estimated from the
    #: residuals, else None)
    seating: tuple[float, float | None] | None = None
    dataset_fingerprint: str = ""
    #: a result read from a file without per-pose residuals (result_format 1): its recorded ``n_poses``,
    #: ``residual_rms`` and ``residual_max``
    recorded: Mapping[str, Any] = field(default_factory=dict)
    #: what the solve found on its way: ties, held parameters, the Gauss-Newton start, the seating, the
    #: covariance basis (:mod:`graphcal.estimation.diagnostics`)
    diagnostics: Diagnostics = field(default_factory=Diagnostics)
    #: the dataset's external positioner at its nominal geometry (None: none), and the fixtures it carries
    #: (their coordinates are in its last frame)
    positioner: Positioner | None = None
    positioner_fixtures: tuple[int, ...] = ()
    #: the predicted held-out consistency at virtual sockets (socket data; :mod:`graphcal.estimation.heldout`)
    held_out: HeldOutPrediction | None = None
    #: how the nominal robot was named: a built-in name or an absolute path ("": :attr:`robot_spec`)
    nominal_spec: str = ""
    #: the result file this was read from ("" for a result in memory)
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.status, Status):  # a status read as a string
            object.__setattr__(self, "status", Status(self.status))
        if not self.nominal_spec:
            object.__setattr__(self, "nominal_spec", self.robot_spec)

    # -------------------------------------------------------------- basics
    @property
    def names(self) -> tuple[str, ...]:
        return self.layout.estimated_names

    @property
    def positioner_identified(self) -> Positioner | None:
        """The positioner with its free parameters at their estimates (None: the dataset has none)."""
        if self.positioner is None or not self.layout.positioner:
            return self.positioner
        est = dict(zip(self.names, self.estimates.tolist(), strict=True))
        return self.positioner.with_parameters({n: est[n] for n in self.layout.positioner})

    @property
    def far_from_nominal(self) -> tuple[str, ...]:
        """What the solve moved beyond any manufacturing error, with the likely cause
        (:mod:`graphcal.estimation.far`); empty when nothing did."""
        return far_from_nominal(self)

    @cached_property
    def generalisation(self) -> Generalisation:
        """Will the calibration generalise beyond its poses: a verdict (``ok``, ``doubtful``, ``poor``) with
        its reasons (:mod:`graphcal.estimation.generalisation`)."""
        return generalisation(self)

    @property
    def calibrated(self) -> RobotModel:
        """The identified model with the estimated spring constants in: what ``graphcal export`` writes, what
        ``graphcal verify`` and ``compensate`` use (:attr:`identified` keeps the nominal ones, as the solve does)."""
        return with_spring_estimates(self.identified, self.spring_constants(), self.nominal)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def has_poses(self) -> bool:
        """Whether the per-pose residuals are here (False for a result file of format 1: see
        :func:`graphcal.estimation.evaluate.with_poses`)."""
        return "n_poses" not in self.recorded

    @property
    def n_poses(self) -> int:
        return int(self.residuals.size) if self.has_poses else int(self.recorded["n_poses"])

    @property
    def residual_max(self) -> float:
        """Largest absolute residual, m."""
        if not self.has_poses:
            return float(self.recorded.get("residual_max", math.nan))
        return float(np.max(np.abs(self.residuals))) if self.residuals.size else math.nan

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    @property
    def covariance_scaled(self) -> bool:
        return self.covariance_scale != 1.0

    @property
    def stddev(self) -> np.ndarray:
        """Marginal std of every estimated quantity, in :attr:`names` order."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    @property
    def correlation_matrix(self) -> np.ndarray:
        """Correlation matrix of the estimated quantities (P, P), in :attr:`names` order."""
        std = self.stddev
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.covariance / np.outer(std, std)

    @property
    def correlation(self) -> pd.DataFrame:
        """Correlation matrix of the estimated quantities, labelled by name."""
        return pd.DataFrame(self.correlation_matrix, index=self.names, columns=self.names)

    @property
    def residual_rms(self) -> float:
        """RMS of the per-pose residuals (radial for sphere poses, distance for socket poses), m."""
        if not self.has_poses:
            return float(self.recorded.get("residual_rms", math.nan))
        return float(np.sqrt(np.mean(self.residuals**2)))

    @property
    def whitened_residuals(self) -> np.ndarray:
        """Residuals in units of their std: r / sigma for sphere poses, the Mahalanobis
        norm for socket poses (dimensionless)."""
        return self.residuals / self.sigmas if self.pose_z is None else self.pose_z

    @property
    def dims(self) -> np.ndarray:
        """Residual dimension of each pose: 1 (sphere) or 3 (socket)."""
        return np.ones(self.rows.size, dtype=int) if self.pose_dims is None else np.asarray(self.pose_dims)

    @property
    def outlier_thresholds(self) -> np.ndarray:
        """Per pose, the whitened size (sigmas) beyond which it is an outlier (:mod:`graphcal.estimation.outliers`)."""
        return pose_thresholds(self.dims)

    @property
    def outliers_expected(self) -> float:
        """How many outliers data that follow the noise model would show, on average."""
        return expected_by_chance(self.dims)

    def outlier_threshold_text(self) -> str:
        """The threshold(s) in words, e.g. ``3.84 sigma`` or ``3.84 sigma (sphere), 4.2 sigma (socket)``."""
        levels = {int(d): threshold(self.rows.size, int(d)) for d in np.unique(self.dims)}
        if len(levels) == 1:
            return f"{next(iter(levels.values())):.3g} sigma"
        return ", ".join(f"{t:.3g} sigma ({'sphere' if d == 1 else 'socket'})" for d, t in sorted(levels.items()))

    @property
    def outlier_list(self) -> list[Outlier]:
        """Poses the noise model does not explain: whitened residual beyond :attr:`outlier_thresholds`.

        Each an :class:`Outlier` (poses.csv data row, fixture, residual m,
        sigma m, ``z = residual / sigma``), sorted by ``|z|``, largest first.
        """
        z = self.whitened_residuals
        sel = np.flatnonzero(np.abs(z) > self.outlier_thresholds)
        sel = sel[np.argsort(-np.abs(z[sel]), kind="stable")]
        return [Outlier(int(self.rows[k]), int(self.fixture_id[k]), float(self.residuals[k]), float(self.sigmas[k]),
                        float(z[k])) for k in sel]

    @property
    def outliers(self) -> pd.DataFrame:
        """:attr:`outlier_list` as a table: columns ``row``, ``fixture``, ``residual`` (m), ``sigma`` (m), ``z``."""
        return pd.DataFrame(self.outlier_list, columns=list(Outlier._fields))

    def fixture_centre(self, fixture_id: int) -> np.ndarray:
        """Estimated centre of a fixture, m."""
        i = self.names.index(fixture_names(fixture_id)[0])
        return self.estimates[i : i + 3].copy()

    def fixture_stddev(self, fixture_id: int) -> np.ndarray:
        i = self.names.index(fixture_names(fixture_id)[0])
        return self.stddev[i : i + 3].copy()

    @property
    def rod_length_std(self) -> float:
        return float(self.stddev[self.names.index("rod_length")]) if self.layout.rod_free else 0.0

    # --------------------------------------------------------------- table
    def table(self) -> pd.DataFrame:
        """One row per robot parameter, fixture coordinate and the rod length (:meth:`parameter_rows`).

        Columns: ``nominal``, ``estimate``, ``deviation``, ``stddev`` (all SI),
        ``fixed`` (bool), ``unit`` ("m" or "rad").
        """
        df = pd.DataFrame.from_dict(self.parameter_rows(), orient="index", columns=list(PARAMETER_COLUMNS))
        df.index.name = "name"
        return df

    def parameter_rows(self) -> dict[str, dict[str, Any]]:
        """``{name: {nominal, estimate, deviation, stddev, fixed, unit}}`` for every robot parameter,
        spring constant, positioner parameter, fixture coordinate and the rod length, in that order (SI
        units)."""
        std = dict(zip(self.names, self.stddev, strict=True))
        est = dict(zip(self.names, self.estimates, strict=True))
        records = []
        for name in self.nominal.parameter_names:
            nominal = self.nominal.value(name)
            fixed = name in self.layout.fixed
            estimate = nominal if fixed else est[name]
            records.append((name, nominal, estimate, 0.0 if fixed else std[name], fixed,
                            "rad" if is_angle(name) else "m"))
        for name in self.layout.compliance:
            records.append((name, self.spring_nominal[name], est[name], std[name], False, "rad/(N m)"))
        if self.positioner is not None:
            for name in self.positioner.parameter_names:
                nominal = self.positioner.value(name)
                fixed = name not in self.layout.positioner
                records.append((name, nominal, nominal if fixed else est[name], 0.0 if fixed else std[name], fixed,
                                "rad" if is_angle(name) else "m"))
        for fid in self.layout.fixture_ids:
            for axis, name in enumerate(fixture_names(fid)):
                records.append((name, self.fixture_guess[fid][axis], est[name], std[name], False, "m"))
        records.append(("rod_length", self.rod_length_nominal, self.rod_length, self.rod_length_std,
                        not self.layout.rod_free, "m"))
        return {name: {"nominal": nominal, "estimate": estimate, "deviation": estimate - nominal, "stddev": std,
                       "fixed": fixed, "unit": unit}
                for name, nominal, estimate, std, fixed, unit in records}

    def spring_constants(self) -> dict[str, dict[str, float | bool | None]]:
        """Estimated spring constants with their std, prior std and whether the data see them.

        Seen: the data shrink the std below 70 % of the prior's (or, without a
        prior, below 20 % of the value).
        """
        out = {}
        for name in self.layout.compliance:
            i = self.names.index(name)
            est, std = float(self.estimates[i]), float(self.stddev[i])
            prior = self.spring_prior_sigma.get(name)
            seen = std < 0.7 * prior if prior else std < 0.2 * abs(est)
            out[name] = {"nominal": self.spring_nominal[name], "estimate": est, "stddev": json_number(std),
                         "prior_sigma": prior, "seen_by_data": bool(seen)}
        return out

    @property
    def problem_options(self) -> SolveOptions:
        """Options that build this result's problem exactly: :attr:`options` (which re-estimate what the solve
        estimated) with an estimated seating error in place."""
        if self.seating is None or self.options.socket_sigma is not None:
            return self.options
        return replace(self.options, socket_sigma=self.seating[0] / (self.options.noise_scale or 1.0))

    def prior_shares(self) -> dict[str, dict[str, float | bool | str]]:
        """Per robot parameter with a prior: std, prior std, their ratio, weak or not, and whether the data or
        the prior determined it (:func:`graphcal.estimation.priors.prior_shares`)."""
        return prior_shares(dict(zip(self.names, self.stddev.tolist(), strict=True)), self.prior_sigma,
                            self.weak_prior_names)

    def non_identifiable(self) -> tuple[str, ...]:
        """Free quantities in the null space, or with a std above 1 mm / 1 mrad."""
        tied = set(self.rank.non_identifiable) if self.rank is not None else set()
        out = []
        for name, s in zip(self.names, self.stddev, strict=True):
            kind = "angle" if name in self.nominal.parameter_names and is_angle(name) else "length"
            if name in tied or not math.isfinite(s) or s > NON_IDENTIFIABLE_STD[kind]:
                out.append(name)
        return tuple(out)

    # ---------------------------------------------------------------- JSON
    def to_json(self) -> dict[str, Any]:
        """The result in the contract of ``docs/dataset-format.md``, with its ``solution`` block
        (:mod:`graphcal.estimation.result_json`)."""
        return result_to_json(self)

    @classmethod
    def from_json(cls, data: Mapping[str, Any], path: Path | str | None = None) -> CalibrationResult:
        """The result a result JSON's data record (:func:`graphcal.estimation.result_json.result_fields`):
        ``CalibrationResult.from_json(r.to_json())`` reports, tables and writes as ``r`` does.
        ``path`` names the file in messages and locates a relative robot file."""
        return cls(**result_fields(data, path))

    @classmethod
    def read(cls, path: Path | str, what: str = "", nominal: str | None = None) -> CalibrationResult:
        """The result in the file ``path`` (written by ``graphcal solve --json`` or :meth:`write_json`);
        ``what`` is added to the message when the file is missing (e.g. how to make it). ``nominal`` (a built-in
        name or robot path) replaces the nominal robot the file names, checked to be the one it was solved for.

        A relative robot path is looked up next to the dataset the result was solved from (``dataset_path``,
        as ``experiment.toml`` does), then next to the result, then in the current directory."""
        return cls(**read_result_fields(path, what, nominal))

    # -------------------------------------------------------------- report
    def report(self, fmt: str = "text", min_correl: float = 0.5) -> str:
        """The report: "text", a fit report in the spirit of lmfit's (correlations from ``min_correl`` on), or
        "markdown", the sections of ``graphcal report``'s document that need the result alone, without figures
        (:func:`graphcal.estimation.report_sections.summary_markdown`)."""
        if fmt == "markdown":
            return summary_markdown(self)
        return calibration_report(self, fmt=fmt, min_correl=min_correl)

    def __str__(self) -> str:
        return self.report()

    def _repr_html_(self) -> str:
        return summary_html(self)

