"""Identifiability of the calibration parameters (thesis 3.5).

Works on the whitened identification Jacobian (rows: poses and priors,
columns: named parameters). Columns are scaled to unit norm so that metres
and radians compare; the numerical rank is the number of singular values
above ``tolerance`` times the largest. Directions in the null space tie
parameters together: each *group* is a set of parameters that move
together without changing any residual (for example ``d1`` and
``fixture0_z``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from graphcal.estimation.rank import GROUP_THRESHOLD, RankAnalysis, analyse_rank
from graphcal.lazy import pandas as pd
from graphcal.lazy import scipy_linalg
from graphcal.protocol import Reportable, dataclass_from, plain
from graphcal.robot.model import is_angle

#: A null-space component below this (unit null vectors, scaled columns) does not tie a parameter.








# ---------------------------------------------------------------------------
# Full identifiability analysis of a dataset (thesis 3.5, Table 3.1)
# ---------------------------------------------------------------------------

#: Physical thresholds above which a parameter's std makes it non-identifiable.
DEFAULT_THRESHOLD_LENGTH = 1e-3  # m
DEFAULT_THRESHOLD_ANGLE = 1e-3  # rad
#: Scaled condition number verdicts (Nahvi and Hollerbach's practice).
GOOD_CONDITION = 100.0
UNUSABLE_CONDITION = 600.0


@dataclass(frozen=True)
class Observability:
    """Observability indices of a pose set from the singular values of the
    column-scaled, whitened identification Jacobian (``n_rows`` rows).

    O1 (Borm and Menq) = (s_1 ... s_m)^(1/m) / sqrt(n_rows);
    O2 = s_m / s_1 (inverse condition number);
    O3 = s_m (minimum singular value);
    O4 (noise amplification, Nahvi and Hollerbach) = s_m^2 / s_1.
    """

    o1: float
    o2: float
    o3: float
    o4: float
    condition_number: float
    n_rows: int
    n_params: int

    @property
    def verdict(self) -> str:
        c = self.condition_number
        if c < GOOD_CONDITION:
            return f"good (scaled condition number {c:.4g} < {GOOD_CONDITION:g})"
        if c > UNUSABLE_CONDITION:
            return f"unusable (scaled condition number {c:.4g} > {UNUSABLE_CONDITION:g})"
        return f"marginal (scaled condition number {c:.4g} between {GOOD_CONDITION:g} and {UNUSABLE_CONDITION:g})"

    def to_json(self) -> dict[str, float | str | int]:
        return {"O1": self.o1, "O2": self.o2, "O3": self.o3, "O4": self.o4,
                "condition_number": self.condition_number, "verdict": self.verdict,
                "n_rows": self.n_rows, "n_params": self.n_params}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Observability:
        """The indices :meth:`to_json` wrote (a condition number written as null is infinite)."""
        cond = data["condition_number"]
        return cls(float(data["O1"]), float(data["O2"]), float(data["O3"]), float(data["O4"]),
                   math.inf if cond is None else float(cond), int(data["n_rows"]), int(data["n_params"]))


def observability(singular_values: np.ndarray, n_rows: int) -> Observability:
    """The indices O1..O4 and the condition number from singular values (any order)."""
    s = np.sort(np.asarray(singular_values, dtype=float))[::-1]
    m = s.size
    if m == 0 or s[-1] <= 0:
        return Observability(0.0, 0.0, 0.0, 0.0, float("inf"), n_rows, m)
    o1 = float(np.exp(np.mean(np.log(s))) / np.sqrt(n_rows))
    return Observability(o1, float(s[-1] / s[0]), float(s[-1]), float(s[-1] ** 2 / s[0]),
                         float(s[0] / s[-1]), n_rows, m)


@dataclass(frozen=True)
class Identifiability(Reportable):
    """What a dataset can identify, at one point (nominal or a solution).

    All decisions are made on the whitened Jacobian with unit-norm columns
    (so metres and radians compare); ``tolerance`` is the relative singular
    value (SVD), relative |R_ii| (pivoted QR) and relative residual norm
    (greedy selection) below which a direction counts as unobservable.
    Standard deviations are in SI units (m, rad) under the dataset's noise:
    ``conditional_std`` is each parameter's std with every other one known
    (1/sqrt of its information), ``marginal_std`` its std when all
    identifiable parameters are estimated together.
    """

    names: tuple[str, ...]
    at: str
    tolerance: float
    threshold_length: float
    threshold_angle: float
    rank_svd: int
    rank_qr: int
    singular_values: np.ndarray
    qr_diagonal: np.ndarray
    qr_order: tuple[str, ...]
    rank: RankAnalysis
    non_identifiable: tuple[str, ...]
    reasons: dict[str, str]
    conditional_std: dict[str, float]
    marginal_std: dict[str, float]
    suggested_fixed: tuple[str, ...]
    observability: Observability
    n_rows: int
    n_joints: int = 0
    dependencies: dict[str, dict[str, float]] = field(default_factory=dict)
    #: a URDF chain's joint parameter prefixes (Table 3.1 then shows each joint's origin), else empty
    joint_prefixes: tuple[str, ...] = ()

    @property
    def n_params(self) -> int:
        return len(self.names)

    @property
    def identifiable(self) -> tuple[str, ...]:
        return tuple(n for n in self.names if n not in self.non_identifiable)

    @property
    def full_rank(self) -> bool:
        return self.rank_svd == self.n_params

    def mark(self, name: str) -> str:
        """Thesis Table 3.1 marks: '0' zero Jacobian, 'n' non-identifiable, '-' identifiable, 'f' not analysed.

        A column zero to round-off only (theta6's, with the ball on joint 6's axis) is 'n', as the thesis's
        pivoted QR marks it: its |R_ii| is below the numerical zero, its column not exactly zero.
        """
        if name not in self.names:
            return "f"
        if name in self.rank.zero_columns and self.reasons[name].startswith("zero Jacobian column"):
            return "0"
        return "n" if name in self.non_identifiable else "-"

    def table_3_1(self, n_joints: int, fixture_id: int = 0) -> list[list[str]]:
        """Thesis Table 3.1's layout: per link a_i alpha_i d_i theta_i (a URDF chain: per joint its origin's
        x y z roll pitch yaw); lr x y z on link 1."""
        if self.joint_prefixes:
            rows = [["Joint", "x", "y", "z", "roll", "pitch", "yaw", "lr", "x", "y", "z"]]
            labels = self.joint_prefixes
            names = [[f"{j}_{k}" for k in ("x", "y", "z", "roll", "pitch", "yaw")] for j in labels]
        else:
            rows = [["Link", "a_i", "alpha_i", "d_i", "theta_i", "lr", "x", "y", "z"]]
            labels = tuple(str(i + 1) for i in range(n_joints))
            names = [[f"{k}{i + 1}" for k in ("a", "alpha", "d", "theta")] for i in range(n_joints)]
        for i in range(len(labels)):
            cells = [labels[i]] + [self.mark(n) for n in names[i]]
            if i == 0:
                cells += [self.mark("rod_length")] + [self.mark(f"fixture{fixture_id}_{a}") for a in "xyz"]
            else:
                cells += [""] * 4
            rows.append(cells)
        return rows

    def table(self) -> pd.DataFrame:
        """One row per analysed parameter: identifiable, conditional and marginal std (m or rad), reason."""
        return pd.DataFrame(
            {
                "identifiable": [n not in self.non_identifiable for n in self.names],
                "conditional_std": [self.conditional_std.get(n, np.nan) for n in self.names],
                "marginal_std": [self.marginal_std.get(n, np.nan) for n in self.names],
                "reason": [self.reasons.get(n, "") for n in self.names],
            },
            index=pd.Index(self.names, name="name"),
        )

    def report(self) -> str:
        """A text report: ranks, non-identifiable parameters with reasons, groups, indices."""
        lines = [
            f"[[Identifiability]] at the {self.at}, {self.n_params} parameters, {self.n_rows} rows",
            f"    rank (SVD)           = {self.rank_svd} of {self.n_params} (relative tolerance {self.tolerance:g})",
            f"    rank (pivoted QR)    = {self.rank_qr} of {self.n_params} (Khalil and Gautier; |R_ii| relative "
            f"tolerance {self.tolerance:g})",
            f"    full rank            = {'yes' if self.full_rank else 'no'}",
            f"    non-identifiable     = {len(self.non_identifiable)}: {', '.join(self.non_identifiable) or 'none'}",
        ]
        for name in self.non_identifiable:
            lines.append(f"        {name}: {self.reasons[name]}")
        for name, direction in self.dependencies.items():
            ties = " ".join(f"{c:+.3g} {n}" for n, c in direction.items() if n != name)
            lines.append(f"    group {name:<14} = {name} ~ {', '.join(n for n in direction if n != name) or '-'}"
                         f"   (direction +1 {name} {ties})")
        lines.append(f"    suggested fixed set  = {', '.join(self.suggested_fixed) or 'none'}")
        o = self.observability
        lines.append(f"    observability        = O1 {o.o1:.4g}, O2 {o.o2:.4g}, O3 {o.o3:.4g}, O4 {o.o4:.4g} "
                     f"(identifiable set, unit-norm columns)")
        lines.append(f"    verdict              = {o.verdict}")
        lines.append("[[Table 3.1]] (-: identifiable, n: non-identifiable, 0: zero Jacobian, f: not analysed)")
        fid = next((int(n[7:-2]) for n in self.names if n.startswith("fixture")), 0)
        table = self.table_3_1(self.n_joints, fid)
        widths = [max(len(r[c]) for r in table) for c in range(len(table[0]))]
        lines += ["    " + "  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in table]
        table = self.positioner_table()
        if table:
            lines.append("[[Positioner]] (the same marks; the placement is its base frame in the robot's)")
            widths = [max(len(r[c]) for r in table) for c in range(len(table[0]))]
            lines += ["    " + "  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in table]
        return "\n".join(lines) + "\n"

    def positioner_table(self) -> list[list[str]]:
        """The positioner's marks (as :meth:`table_3_1`'s): per joint a, alpha, d, theta, then the placement
        x, y, z, rx, ry, rz; empty when no positioner parameter was analysed."""
        analysed = [n for n in self.names if n.startswith("pos_")]
        if not analysed:
            return []
        joints = sorted({int(n[len(n.rstrip("0123456789")):]) for n in analysed if n[-1].isdigit()})
        rows = [["Joint", "a_i", "alpha_i", "d_i", "theta_i", "", ""]]
        rows += [[f"e{j}"] + [self.mark(f"pos_{k}{j}") for k in ("a", "alpha", "d", "theta")] + ["", ""]
                 for j in joints]
        rows += [["Place", "x", "y", "z", "rx", "ry", "rz"],
                 [""] + [self.mark(f"pos_{k}") for k in ("x", "y", "z", "rx", "ry", "rz")]]
        return rows

    def to_json(self) -> dict:
        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        return {
            "at": self.at,
            "rank": self.rank_svd,
            "rank_qr": self.rank_qr,
            "n_params": self.n_params,
            "tolerance": self.tolerance,
            "names": list(self.names),
            "non_identifiable": list(self.non_identifiable),
            "reasons": dict(self.reasons),
            "zero_columns": list(self.rank.zero_columns),
            "groups": [list(d) for d in self.dependencies.values()],
            "dependencies": {k: dict(v) for k, v in self.dependencies.items()},
            "null_space_components": [list(g) for g in self.rank.groups],
            "condition_number": num(self.singular_values[0] / self.singular_values[-1])
            if self.singular_values.size and self.singular_values[-1] > 0 else None,
            "identifiable_condition_number": num(self.observability.condition_number),
            "observability": self.observability.to_json(),
            "suggested_fixed": list(self.suggested_fixed),
            "conditional_std": {k: num(v) for k, v in self.conditional_std.items()},
            "marginal_std": {k: num(v) for k, v in self.marginal_std.items()},
            "thresholds": {"length_m": self.threshold_length, "angle_rad": self.threshold_angle},
            "singular_values": plain(self.singular_values),
            "qr_diagonal": plain(self.qr_diagonal),
            "qr_order": list(self.qr_order),
            "rank_analysis": plain(self.rank),
            "n_rows": self.n_rows,
            "n_joints": self.n_joints,
            "joint_prefixes": list(self.joint_prefixes),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Identifiability:
        """The analysis :meth:`to_json` wrote (a std written as null is one the data do not bound: infinite)."""
        rank = data["rank_analysis"]
        cond = rank["condition_number"]
        stds = {key: {n: math.inf if v is None else float(v) for n, v in data[key].items()}
                for key in ("conditional_std", "marginal_std")}
        return dataclass_from(
            cls, data, **stds, rank_svd=int(data["rank"]), threshold_length=float(data["thresholds"]["length_m"]),
            threshold_angle=float(data["thresholds"]["angle_rad"]),
            observability=Observability.from_json(data["observability"]),
            rank=dataclass_from(RankAnalysis, rank, condition_number=math.inf if cond is None else float(cond)),
        )


def keep_priority(names: tuple[str, ...], preferred_fixed: tuple[str, ...]) -> list[str]:
    """Order in which parameters are admitted to the identifiable set.

    Fixture coordinates first (the thesis keeps them and fixes d1, theta1),
    then robot parameters in model order, then the preferred fixed set
    (thesis choices) in its own order, the rod length last (the scale).
    """
    preferred = [n for n in preferred_fixed if n in names]
    fixtures = [n for n in names if n.startswith("fixture")]
    rest = [n for n in names if n not in preferred and n not in fixtures and n != "rod_length"]
    tail = ["rod_length"] if "rod_length" in names and "rod_length" not in preferred else []
    return fixtures + rest + preferred + tail


def analyse(
    jacobian: np.ndarray,
    names: tuple[str, ...],
    *,
    at: str = "nominal",
    tolerance: float = 1e-8,
    threshold_length: float = DEFAULT_THRESHOLD_LENGTH,
    threshold_angle: float = DEFAULT_THRESHOLD_ANGLE,
    preferred_fixed: tuple[str, ...] = (),
    n_joints: int = 0,
    joint_prefixes: tuple[str, ...] = (),
) -> Identifiability:
    """Identifiability of ``names`` from a whitened Jacobian (rows x len(names)).

    1. SVD and pivoted QR ranks of the column-scaled Jacobian;
    2. greedy selection of an independent set in :func:`keep_priority`
       order: a parameter whose scaled column lies (to ``tolerance``) in the
       span of those already admitted is dependent (or a zero column);
    3. marginal std of the admitted set; an admitted parameter whose std
       exceeds the physical threshold is non-identifiable too.
    """
    names = tuple(names)
    jac = np.asarray(jacobian, dtype=float)
    rank = analyse_rank(jac, names, tolerance)
    norms = np.linalg.norm(jac, axis=0)
    zero = np.isin(names, rank.zero_columns)
    # a round-off column (theta6's is 5e-12 against 2e5) is zero: scaled to unit length it would count in the rank
    scaled = np.where(zero, 0.0, jac / np.where(norms > 0, norms, 1.0))
    s = np.linalg.svd(scaled, compute_uv=False)
    rank_svd = int(np.sum(s > tolerance * s[0])) if s.size else 0
    _, r, piv = scipy_linalg.qr(scaled, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    rank_qr = int(np.sum(diag > tolerance * diag[0])) if diag.size else 0

    with np.errstate(divide="ignore"):
        conditional = dict(zip(names, 1.0 / norms, strict=True))
    index = {n: i for i, n in enumerate(names)}
    reasons: dict[str, str] = {}
    admitted: list[str] = []
    basis = np.zeros((jac.shape[0], 0))
    dependencies: dict[str, dict[str, float]] = {}
    for name in keep_priority(names, preferred_fixed):
        i = index[name]
        if name in rank.zero_columns:
            reasons[name] = ("zero Jacobian column: it moves no residual" if norms[i] == 0.0 else
                             f"numerically zero Jacobian column (norm {norms[i]:.1e}, {norms[i] / norms.max():.1e} "
                             "of the largest: round-off): it moves no residual")
            continue
        col = scaled[:, i]
        resid = col - basis @ (basis.T @ col)
        resid = resid - basis @ (basis.T @ resid)
        rel = float(np.linalg.norm(resid))
        limit = threshold_angle if is_angle(name) else threshold_length
        std_given = 1.0 / (norms[i] * rel) if rel > 0 else float("inf")
        if rel < tolerance or std_given > limit:
            coef = np.linalg.lstsq(scaled[:, [index[a] for a in admitted]], col, rcond=None)[0] if admitted else []
            # ties are meaningful when the column lies (nearly) in the span of the admitted ones
            ties = ({a: -float(c) for a, c in zip(admitted, coef, strict=True) if abs(c) > GROUP_THRESHOLD}
                    if rel < 0.1 else {})
            dependencies[name] = {name: 1.0, **ties}
            tied = ", ".join(ties) or ("no strong tie: its column is small" if rel >= 0.1 else "nothing admitted")
            if rel < tolerance:
                reasons[name] = f"linearly dependent (relative residual {rel:.1e}): {name} ~ {tied}"
            else:
                unit, scale = ("mrad", 1e3) if is_angle(name) else ("mm", 1e3)
                reasons[name] = (f"weakly identifiable: std {std_given * scale:.3g} {unit} given the others "
                                 f"exceeds {limit * scale:g} {unit} (relative residual {rel:.1e}): {name} ~ {tied}")
            continue
        basis = np.column_stack([basis, resid / rel])
        admitted.append(name)

    def marginal(selected: list[str]) -> dict[str, float]:
        if not selected:
            return {}
        idx = [index[n] for n in selected]
        cov = np.linalg.pinv(jac[:, idx].T @ jac[:, idx])
        return dict(zip(selected, np.sqrt(np.clip(np.diag(cov), 0, None)), strict=True))

    std = marginal(admitted)
    for name in admitted:
        limit = threshold_angle if is_angle(name) else threshold_length
        if std[name] > limit:
            unit, scale = ("mrad", 1e3) if is_angle(name) else ("mm", 1e3)
            reasons[name] = f"std {std[name] * scale:.3g} {unit} exceeds {limit * scale:g} {unit}"
    good = [n for n in admitted if n not in reasons]
    std = marginal(good)
    marginal_std = {n: std.get(n, float("inf")) for n in names}
    non_identifiable = tuple(n for n in names if n in reasons)
    idx = [index[n] for n in good]
    sv = np.linalg.svd(scaled[:, idx], compute_uv=False) if idx else np.zeros(0)
    return Identifiability(
        names=names,
        at=at,
        tolerance=tolerance,
        threshold_length=threshold_length,
        threshold_angle=threshold_angle,
        rank_svd=rank_svd,
        rank_qr=rank_qr,
        singular_values=s,
        qr_diagonal=diag / diag[0] if diag.size else diag,
        qr_order=tuple(names[i] for i in piv),
        rank=rank,
        non_identifiable=non_identifiable,
        reasons=reasons,
        conditional_std=conditional,
        marginal_std=marginal_std,
        suggested_fixed=tuple(n for n in non_identifiable if n in keep_priority(names, preferred_fixed)),
        observability=observability(sv, jac.shape[0]),
        n_rows=int(jac.shape[0]),
        n_joints=n_joints,
        dependencies=dependencies,
        joint_prefixes=joint_prefixes,
    )
