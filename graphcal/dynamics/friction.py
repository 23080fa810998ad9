"""Friction: the model of thesis eq. 3.6 fitted per joint (thesis 3.6, Figs 3.12, 5.7).

Each joint moves forward and backward at several constant motor speeds;
the torque against the motor velocity ``v`` (rad/s, **motor side**) follows
[Bittencourt et al., 2010]::

    tau_f(v) = (Fc + Fs * exp(-|v / vs|^alpha)) * sign(v) + Fv * v

``Fc`` Coulomb friction (N m), ``Fs`` the Stribeck (static minus Coulomb)
part (N m), ``vs`` the Stribeck velocity (rad/s), ``alpha`` the Stribeck
exponent (dimensionless), ``Fv`` the viscous coefficient (N m s/rad).
:func:`fit_friction` fits them per joint with
:func:`scipy.optimize.least_squares` (bounds ``vs > 0``,
``0.1 <= alpha <= 5``), starting from the best point of a grid over
``(vs, alpha)`` on which the other three enter linearly; standard
deviations come from the Jacobian at the solution, scaled by the residual
variance. Rows with ``v == 0`` exactly are left out (the model gives no
torque at standstill; stiction is not modelled).

The friction file is described in :mod:`graphcal.dynamics.data`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from graphcal.data.compliance import FRICTION_KEYS, FRICTION_UNITS
from graphcal.data.tables import readonly
from graphcal.dynamics.data import FrictionData, load_friction, per_joint, source_name
from graphcal.errors import DatasetError, GraphcalError
from graphcal.io import json_number
from graphcal.protocol import Reportable, dataclass_from, plain
from graphcal.robot.gravity import friction_torque

#: Bounds of the Stribeck exponent alpha in the friction fit.
ALPHA_BOUNDS = (0.1, 5.0)
#: Friction parameter names (thesis eq. 3.6) and their units, in fit order (the ``[friction]`` block's keys).
FRICTION_NAMES = FRICTION_KEYS
_UNIT_TEXT = dict(FRICTION_UNITS, alpha="")


@dataclass(frozen=True)
class FrictionParameters:
    """The friction model of thesis eq. 3.6, motor side.

    ``tau_f(v) = (fc + fs exp(-|v/vs|^alpha)) sign(v) + fv v``

    Attributes
    ----------
    fc : float, N m
        Coulomb friction ``Fc``.
    fs : float, N m
        Stribeck part ``Fs`` (static minus Coulomb friction).
    vs : float, rad/s
        Stribeck velocity.
    alpha : float
        Stribeck exponent (dimensionless).
    fv : float, N m s/rad
        Viscous coefficient ``Fv``.
    """

    fc: float
    fs: float
    vs: float
    alpha: float
    fv: float

    def as_array(self) -> np.ndarray:
        """``[fc, fs, vs, alpha, fv]``."""
        return np.array([self.fc, self.fs, self.vs, self.alpha, self.fv], dtype=float)

    @classmethod
    def from_array(cls, x: Sequence[float]) -> "FrictionParameters":
        return cls(*(float(v) for v in x))

    def as_dict(self) -> dict[str, float]:
        """``{"Fc": .., "Fs": .., "vs": .., "alpha": .., "Fv": ..}`` (thesis names)."""
        return dict(zip(FRICTION_NAMES, self.as_array().tolist(), strict=True))

    def torque(self, velocity: np.ndarray) -> np.ndarray:
        """Friction torque (N m) at motor velocities ``velocity`` (rad/s), any shape."""
        return friction_torque(velocity, self.as_array())


def _friction_jacobian(v: np.ndarray, x: np.ndarray) -> np.ndarray:
    """d tau / d [Fc, Fs, vs, alpha, Fv], shape (N, 5)."""
    fc, fs, vs, alpha, fv = x
    s = np.sign(v)
    u = np.abs(v) / vs
    ua = u**alpha
    e = np.exp(-ua)
    with np.errstate(divide="ignore", invalid="ignore"):
        lnu = np.where(u > 0, np.log(np.where(u > 0, u, 1.0)), 0.0)
    return np.column_stack([
        s,
        s * e,
        fs * s * e * alpha * ua / vs,
        -fs * s * e * ua * lnu,
        v,
    ])


@dataclass(frozen=True, eq=False)
class FrictionFit:
    """The eq. 3.6 fit of one joint.

    Attributes
    ----------
    joint : int
        1-based joint number.
    parameters, std : FrictionParameters
        Estimates and their standard deviations (units as in
        :class:`FrictionParameters`); std is NaN when the problem is
        singular at the solution.
    initial : FrictionParameters
        The automatic initial guess.
    correlation : (5, 5) array
        Correlation of the estimates, order ``Fc, Fs, vs, alpha, Fv``.
    n_points : int
        Points used (``v != 0``).
    n_zero : int
        Points left out because ``v == 0``.
    residual_rms : float, N m
        RMS torque residual at the solution.
    converged : bool
        Whether :func:`scipy.optimize.least_squares` reported success.
    message : str
        Its message, and notes (parameters at a bound, singularity).
    at_bound : tuple of str
        Parameters that ended on a bound (their std is not meaningful).
    """

    joint: int
    parameters: FrictionParameters
    std: FrictionParameters
    initial: FrictionParameters
    correlation: np.ndarray = field(repr=False)
    n_points: int
    n_zero: int
    residual_rms: float
    converged: bool
    message: str
    at_bound: tuple[str, ...] = ()


def _initial_friction(v: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Best point of a (vs, alpha) grid; Fc, Fs, Fv by linear least squares at each."""
    s = np.sign(v)
    av = np.abs(v)
    vmax = float(av.max())
    vmin = float(av[av > 0].min())
    best: tuple[float, np.ndarray] | None = None
    for vs in np.geomspace(max(vmin, 1e-6 * vmax), vmax, 25):
        for alpha in (0.5, 1.0, 1.5, 2.0, 3.0):
            X = np.column_stack([s, s * np.exp(-(av / vs) ** alpha), v])
            coef, *_ = np.linalg.lstsq(X, tau, rcond=None)
            rss = float(np.sum((tau - X @ coef) ** 2))
            if best is None or rss < best[0]:
                best = (rss, np.array([coef[0], coef[1], vs, alpha, coef[2]]))
    assert best is not None
    return best[1]


def _covariance(J: np.ndarray, s2: float) -> tuple[np.ndarray, str | None]:
    """Covariance ``s2 (J^T J)^-1`` through a column-scaled SVD, and a note when it is singular (NaN)."""
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    _, sv, vt = np.linalg.svd(J / scale, full_matrices=False)
    if sv[-1] <= 1e-10 * sv[0]:
        return (np.full((5, 5), np.nan),
                "singular at the solution: some parameters are not identifiable from these speeds")
    return s2 * (vt.T / sv**2) @ vt / np.outer(scale, scale), None


def fit_friction_joint(
    velocity: np.ndarray,
    torque: np.ndarray,
    *,
    joint: int = 1,
    initial: FrictionParameters | None = None,
    source: str = "<friction data>",
) -> FrictionFit:
    """Fit eq. 3.6 to one joint's torque against motor velocity.

    Parameters
    ----------
    velocity : (N,) array, rad/s
        Motor velocities; rows with ``v == 0`` are left out.
    torque : (N,) array, N m
        Motor torques.
    joint : int
        1-based joint number, for the result and for messages.
    initial : FrictionParameters, optional
        Start here instead of the automatic grid guess.
    source : str
        Names the data in error messages (the file).

    Returns
    -------
    FrictionFit
    """
    v_all = np.asarray(velocity, dtype=float)
    tau_all = np.asarray(torque, dtype=float)
    moving = v_all != 0
    v, tau = v_all[moving], tau_all[moving]
    what = f"{source}: joint {joint}"
    n_speeds = np.unique(np.round(np.abs(v), 12)).size
    if v.size <= 5 or n_speeds < 3:
        raise DatasetError(
            f"{what}: {v.size} moving sample(s) at {n_speeds} distinct speed(s); the friction fit "
            "(5 parameters) needs more than 5 samples at 3 or more speeds"
        )
    vmax = float(np.abs(v).max())
    lower = np.array([-np.inf, -np.inf, 1e-9 * vmax, ALPHA_BOUNDS[0], -np.inf])
    upper = np.array([np.inf, np.inf, np.inf, ALPHA_BOUNDS[1], np.inf])
    x0 = initial.as_array() if initial is not None else _initial_friction(v, tau)
    x0 = np.clip(x0, lower + 1e-12, upper - 1e-12)

    def residual(x: np.ndarray) -> np.ndarray:
        return friction_torque(v, x) - tau

    sol = least_squares(residual, x0, jac=lambda x: _friction_jacobian(v, x), bounds=(lower, upper),
                        x_scale="jac", method="trf", max_nfev=2000)
    x = sol.x
    r = residual(x)
    cov, singular = _covariance(_friction_jacobian(v, x), float(r @ r) / (v.size - x.size))
    notes = [sol.message] + ([singular] if singular else [])
    std = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    at_bound = tuple(FRICTION_NAMES[i] for i in np.flatnonzero(sol.active_mask))
    if at_bound:
        notes.append(f"at a bound: {', '.join(at_bound)} (its std is not meaningful)")
    return FrictionFit(
        joint=joint,
        parameters=FrictionParameters.from_array(x),
        std=FrictionParameters.from_array(std),
        initial=FrictionParameters.from_array(x0),
        correlation=readonly(corr),
        n_points=int(v.size),
        n_zero=int((~moving).sum()),
        residual_rms=float(np.sqrt(np.mean(r**2))),
        converged=bool(sol.success),
        message="; ".join(notes),
        at_bound=at_bound,
    )


@dataclass(frozen=True, eq=False)
class FrictionResult(Reportable):
    """Per-joint friction fits of one data set, and the data."""

    fits: tuple[FrictionFit, ...]
    data: FrictionData = field(repr=False)

    @property
    def source(self) -> str:
        return source_name(self.data, "friction")

    @property
    def converged(self) -> bool:
        return all(f.converged for f in self.fits)

    def fit(self, joint: int) -> FrictionFit:
        """The fit of joint ``joint`` (1-based)."""
        for f in self.fits:
            if f.joint == joint:
                return f
        raise GraphcalError(f"{self.source}: no friction samples for joint {joint}")

    def report(self) -> str:
        """Per joint: Fc, Fs, vs, alpha, Fv as value +/- std with units, and the fit statistics."""
        lines = [f"friction fit: {self.source}",
                 "model: tau_f(v) = (Fc + Fs exp(-|v/vs|^alpha)) sign(v) + Fv v  (thesis eq. 3.6, motor side)"]
        for f in self.fits:
            status = "converged" if f.converged else "NOT CONVERGED"
            zero = f", {f.n_zero} at v = 0 left out" if f.n_zero else ""
            lines.append(f"joint {f.joint}: {f.n_points} points{zero}, rms {f.residual_rms:.4g} N m, {status}")
            for name, value, std, init in zip(FRICTION_NAMES, f.parameters.as_array(), f.std.as_array(),
                                              f.initial.as_array(), strict=True):
                flag = "  (at bound)" if name in f.at_bound else ""
                lines.append(f"  {name:<6} {value:>12.6g} +/- {std:<10.3g} {_UNIT_TEXT[name]:<10}"
                             f" (init = {init:.4g}){flag}")
            if not f.converged or "singular" in f.message:
                lines.append(f"  note: {f.message}")
        return "\n".join(lines) + "\n"

    def toml(self, n_joints: int | None = None) -> str:
        """The ``[friction]`` block of ``experiment.toml``: ``Fc, Fs, vs, alpha, Fv``, one value per joint
        1..n (n: ``n_joints``, else the highest joint fitted), which the loader filters out of the torques
        before the stiffness correction (:mod:`graphcal.data.compliance`)."""
        by_joint = {f.joint: f for f in self.fits}
        n = n_joints if n_joints is not None else max(by_joint, default=0)
        missing = [j for j in range(1, n + 1) if j not in by_joint]
        if n == 0 or missing:
            raise DatasetError(f"{self.source}: no friction fit for joint(s) {', '.join(map(str, missing)) or '1'}; "
                               f"the [friction] block needs one value per joint (1..{max(n, 1)})")
        rows = np.array([by_joint[j].parameters.as_array() for j in range(1, n + 1)])
        lines = [f"[friction]  # thesis eq. 3.6, motor side, fitted to {self.source}"]
        lines += [f"{name} = [{', '.join(format(float(v), '.6g') for v in rows[:, i])}]  # {FRICTION_UNITS[name]}"
                  for i, name in enumerate(FRICTION_NAMES)]
        return "\n".join(lines) + "\n"

    def table(self) -> pd.DataFrame:
        """One row per joint (index ``joint``): ``Fc``, ``Fs``, ``vs``, ``alpha``, ``Fv`` (units in
        :data:`FRICTION_UNITS`), their stds ``Fc_std``..``Fv_std``, ``n_points``, ``n_zero``,
        ``residual_rms`` (N m) and ``converged``."""
        columns = [*FRICTION_NAMES, *(f"{n}_std" for n in FRICTION_NAMES),
                   "n_points", "n_zero", "residual_rms", "converged"]
        records = [[*f.parameters.as_array().tolist(), *f.std.as_array().tolist(),
                    f.n_points, f.n_zero, f.residual_rms, f.converged] for f in self.fits]
        index = pd.Index([f.joint for f in self.fits], name="joint")
        return pd.DataFrame(records, index=index, columns=columns)

    def to_json(self) -> dict[str, Any]:
        """Plain data: model, units and per joint every parameter's value and stddev."""
        joints: dict[str, Any] = {}
        for f in self.fits:
            entry: dict[str, Any] = {
                name: {"value": json_number(val), "stddev": json_number(sd)}
                for name, val, sd in zip(FRICTION_NAMES, f.parameters.as_array(), f.std.as_array(), strict=True)
            }
            entry.update(
                initial={k: json_number(v) for k, v in f.initial.as_dict().items()},
                correlation=[[json_number(c) for c in row] for row in np.asarray(f.correlation)],
                n_points=f.n_points, n_zero=f.n_zero, residual_rms=f.residual_rms,
                converged=f.converged, message=f.message, at_bound=list(f.at_bound),
            )
            joints[str(f.joint)] = entry
        return {
            "file": self.source,
            "model": "tau_f(v) = (Fc + Fs exp(-|v/vs|^alpha)) sign(v) + Fv v",
            "units": dict(FRICTION_UNITS, velocity="rad/s", torque="N m", residual_rms="N m"),
            "covariance": "from the Jacobian at the solution, scaled by the residual variance",
            "joints": joints,
            "samples": {"joint": plain(self.data.joint), "velocity": plain(self.data.velocity),
                        "torque": plain(self.data.torque), "rows": plain(self.data.rows)},
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> FrictionResult:
        """The fits and samples :meth:`to_json` wrote (``file`` ``<friction data>``: samples not from a file)."""
        def parameters(entry: Mapping[str, Any], key: str) -> FrictionParameters:
            return FrictionParameters.from_array([math.nan if entry[n][key] is None else entry[n][key]
                                                  for n in FRICTION_NAMES])

        fits = tuple(FrictionFit(
            joint=int(joint), parameters=parameters(entry, "value"), std=parameters(entry, "stddev"),
            initial=FrictionParameters.from_array([math.nan if entry["initial"][n] is None else entry["initial"][n]
                                                   for n in FRICTION_NAMES]),
            correlation=np.array([[math.nan if c is None else c for c in row] for row in entry["correlation"]],
                                 dtype=float),
            n_points=int(entry["n_points"]), n_zero=int(entry["n_zero"]), residual_rms=float(entry["residual_rms"]),
            converged=bool(entry["converged"]), message=str(entry["message"]), at_bound=tuple(entry["at_bound"]),
        ) for joint, entry in data["joints"].items())
        path = None if data["file"] == "<friction data>" else Path(data["file"])
        return cls(fits, dataclass_from(FrictionData, data["samples"], path=path))


def fit_friction(source: FrictionData | Path | str, *,
                 initial: Mapping[int, FrictionParameters] | None = None) -> FrictionResult:
    """Fit eq. 3.6 to every joint of a friction file (or loaded data).

    Parameters
    ----------
    source : FrictionData, or path of a friction CSV file
    initial : {joint: FrictionParameters}, optional
        Initial guesses overriding the automatic one for those joints.

    Returns
    -------
    FrictionResult
        One :class:`FrictionFit` per joint, in ascending joint order.
    """
    data = source if isinstance(source, FrictionData) else load_friction(source)
    initial = dict(initial or {})
    fits = tuple(
        fit_friction_joint(data.velocity[sel], data.torque[sel], joint=j, initial=initial.get(j), source=name)
        for j, sel, name in per_joint(data, "friction")
    )
    return FrictionResult(fits, data)
