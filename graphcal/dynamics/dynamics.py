"""Joint dynamics from the robot's own sensors: clamping and friction (thesis 3.6, 5.3).

Two experiments identify the non-geometric joint properties that the
stiffness correction of thesis eq. 5.1, ``q = q_measured - tau * k / G``,
needs. Everything here is on the **motor side**: motor position (rad),
motor velocity (rad/s), motor torque (N m); ``G`` (motor turns per joint
turn) takes a value to the joint side.

Clamping (thesis 3.6, Figs 3.10, 3.11, 5.6)
-------------------------------------------
The tool is clamped to a rigid environment and each joint's motor is moved
back and forth while motor position and motor torque are recorded. Beyond
the backlash band the motor position is linear in the motor torque::

    phi_m = phi0 + sign(tau) * b / 2 + k * tau        (|tau| beyond the band)

with ``k`` the spring constant (rad/(N m), the quantity of Table 5.1 and
eq. 5.1), ``b`` the backlash width (rad) and ``phi0`` the motor position at
the middle of the backlash (rad). Inside the band the motor crosses the
backlash against friction only, so the torque there is small but not zero
(Fig. 3.11). :func:`fit_clamping` drops the band (``|tau|`` below a
fraction ``band`` of the joint's largest ``|tau|``, default 0.3) and fits
one shared slope and two intercepts (positive and negative torque) by
linear least squares, giving ``k``, ``b`` and ``phi0`` with standard
deviations from the least-squares covariance scaled by the residual
variance.

Which variable carries the noise decides the regression: a motor encoder
resolves micro-radians while a torque estimated from motor current is
noisy, so by default (``regress="torque"``) the torque is regressed on the
position, ``tau = (phi - phi0 - sign(tau) b / 2) / k``, and the points are
picked a second time by their *fitted* torque so the band cut does not
select on the noisy variable. ``regress="position"`` fits
``phi = phi0 + sign(tau) b / 2 + k tau`` directly; it is biased towards a
smaller ``k`` by the factor ``var(tau) / (var(tau) + sigma_tau^2)`` when
the torque is noisy.

Clamping file (CSV, header row, one row per sample, columns in any order;
other columns are ignored; one file may hold several joints)::

    joint,time,motor_position,motor_torque
    1,0.00,0.0000123,0.0312
    1,0.01,0.0021004,0.0298
    ...

=================== ======== ===========================================
column              required meaning
=================== ======== ===========================================
``joint``           yes      joint number, 1-based integer
``motor_position``  yes      motor position, rad (motor side)
``motor_torque``    yes      motor torque, N m
``time``            no       sample time, s (kept, not used by the fit)
=================== ======== ===========================================

Friction (thesis eq. 3.6, Figs 3.12, 5.7)
-----------------------------------------
Each joint moves forward and backward at several constant motor speeds;
the torque against the motor velocity ``v`` (rad/s) follows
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

Friction file (CSV, as above)::

    joint,velocity,torque
    2,0.5,0.612
    2,-0.5,-0.598
    ...

=============== ======== ============================================
column          required meaning
=============== ======== ============================================
``joint``       yes      joint number, 1-based integer
``velocity``    yes      motor velocity, rad/s (motor side)
``torque``      yes      motor torque, N m
=============== ======== ============================================

In both files, messages count rows as in ``poses.csv``: row R is on file
line R + 1 (line 1 is the header); blank lines are skipped. Every malformed input raises
:class:`~graphcal.errors.DatasetError` with a one-line message naming the
file, and the row and column where there is one.

Command line (registered by :func:`add_dynamics_parsers`)::

    graphcal clamping FILE [--band FRACTION] [--regress torque|position] [--robot NAME] [--toml OUT]
    graphcal friction FILE [--plot FILE.png] [--json OUT]
    graphcal simulate-clamping OUT.csv [--robot irb140] [--backlash B] [--seed N]
    graphcal simulate-friction OUT.csv [--seed N]
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Mapping, Sequence

import numpy as np

from graphcal.dynamics.options import DEFAULT_BAND
from graphcal.errors import DatasetError, GraphcalError, where
from graphcal.io import atomic_write, check_output_dir, json_number
from graphcal.robot.model import RobotModel, load_robot
from graphcal.data.tables import numeric_columns, read_table, readonly

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

CLAMPING_COLUMNS = ("joint", "motor_position", "motor_torque")
FRICTION_COLUMNS = ("joint", "velocity", "torque")

#: Bounds of the Stribeck exponent alpha in the friction fit.
ALPHA_BOUNDS = (0.1, 5.0)
#: Friction parameter names (thesis eq. 3.6) and their units, in fit order.
FRICTION_NAMES = ("Fc", "Fs", "vs", "alpha", "Fv")
FRICTION_UNITS = {"Fc": "N m", "Fs": "N m", "vs": "rad/s", "alpha": "1", "Fv": "N m s/rad"}
_UNIT_TEXT = dict(FRICTION_UNITS, alpha="")

Regress = Literal["torque", "position"]


# ====================================================================== CSV
def _read_table(path: Path | str, required: Sequence[str], optional: Sequence[str], kind: str
                ) -> tuple[Path, dict[str, np.ndarray], np.ndarray]:
    """Read a numeric CSV table: the named columns as float arrays, and the data rows.

    ``kind`` names the file in messages ("clamping", "friction"). Raises
    :class:`DatasetError` naming file, row and column on any problem.
    """
    path = Path(path)
    needs = ", ".join(required)
    if not path.is_file():
        raise DatasetError(f"{path}: {kind} file not found")
    header, body, rows = read_table(path, f"a {kind} file needs a header row {needs} and one row per sample")
    missing = [c for c in required if c not in header]
    if missing:
        raise DatasetError(
            f"{where(path, column=missing[0])}: missing from the header (line 1); "
            f"a {kind} file needs columns {needs}"
        )
    names = [*required, *(c for c in optional if c in header)]
    out = dict(zip(names, numeric_columns(path, header, body, rows, names).T))
    joint = out["joint"]
    bad = (joint != np.round(joint)) | (joint < 1)
    if bad.any():
        k = int(np.argmax(bad))
        raise DatasetError(
            f"{where(path, rows[k], 'joint')}: '{body[k][header.index('joint')].strip()}' "
            "is not a joint number (a 1-based integer)"
        )
    return path, out, rows


def _csv_text(header: Sequence[str], columns: Sequence[np.ndarray]) -> str:
    """CSV text with ints as ints and floats in their shortest round-trip form."""
    lines = [",".join(header)]
    for values in zip(*columns):
        lines.append(",".join(str(int(v)) if isinstance(v, (int, np.integer)) else repr(float(v)) for v in values))
    return "\n".join(lines) + "\n"


@dataclass(frozen=True, eq=False)
class ClampingData:
    """Samples of a clamping experiment, motor side. All arrays (N,).

    Attributes
    ----------
    path : Path or None
        The file the samples came from.
    joint : (N,) int array
        1-based joint number of each sample.
    position : (N,) array, rad
        Motor position.
    torque : (N,) array, N m
        Motor torque.
    time : (N,) array, s, or None
        Sample times when the file has a ``time`` column.
    rows : (N,) int array
        Data row of each sample in the file (row R is file line R + 1).
    """

    path: Path | None
    joint: np.ndarray
    position: np.ndarray
    torque: np.ndarray
    time: np.ndarray | None
    rows: np.ndarray

    @property
    def joints(self) -> tuple[int, ...]:
        """The joint numbers present, ascending."""
        return tuple(int(j) for j in np.unique(self.joint))

    def write(self, path: Path | str) -> Path:
        """Write the samples as a clamping CSV file, atomically."""
        header = ["joint"] + (["time"] if self.time is not None else []) + ["motor_position", "motor_torque"]
        cols = [self.joint] + ([self.time] if self.time is not None else []) + [self.position, self.torque]
        return atomic_write(path, _csv_text(header, cols))


@dataclass(frozen=True, eq=False)
class FrictionData:
    """Samples of a friction experiment, motor side. All arrays (N,).

    Attributes
    ----------
    path : Path or None
        The file the samples came from.
    joint : (N,) int array
        1-based joint number of each sample.
    velocity : (N,) array, rad/s
        Motor velocity.
    torque : (N,) array, N m
        Motor torque.
    rows : (N,) int array
        Data row of each sample in the file (row R is file line R + 1).
    """

    path: Path | None
    joint: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    rows: np.ndarray

    @property
    def joints(self) -> tuple[int, ...]:
        """The joint numbers present, ascending."""
        return tuple(int(j) for j in np.unique(self.joint))

    def write(self, path: Path | str) -> Path:
        """Write the samples as a friction CSV file, atomically."""
        return atomic_write(path, _csv_text(FRICTION_COLUMNS, [self.joint, self.velocity, self.torque]))


def load_clamping(path: Path | str) -> ClampingData:
    """Read and validate a clamping CSV file (format in the module docstring)."""
    path, cols, rows = _read_table(path, CLAMPING_COLUMNS, ("time",), "clamping")
    return ClampingData(
        path=path,
        joint=readonly(cols["joint"].astype(int)),
        position=readonly(cols["motor_position"]),
        torque=readonly(cols["motor_torque"]),
        time=readonly(cols["time"]) if "time" in cols else None,
        rows=readonly(rows),
    )


def load_friction(path: Path | str) -> FrictionData:
    """Read and validate a friction CSV file (format in the module docstring)."""
    path, cols, rows = _read_table(path, FRICTION_COLUMNS, (), "friction")
    return FrictionData(
        path=path,
        joint=readonly(cols["joint"].astype(int)),
        velocity=readonly(cols["velocity"]),
        torque=readonly(cols["torque"]),
        rows=readonly(rows),
    )


# ================================================================= clamping
@dataclass(frozen=True)
class ClampingFit:
    """The clamping fit of one joint; motor side, SI units.

    Attributes
    ----------
    joint : int
        1-based joint number.
    k, k_std : float, rad/(N m)
        Spring constant (the slope beyond the backlash band) and its std.
    backlash, backlash_std : float, rad
        Backlash width ``b`` (offset between the two branches) and its std.
    phi0, phi0_std : float, rad
        Motor position of the middle of the backlash and its std.
    threshold : float, N m
        Band limit: points with ``|tau|`` below it were not used.
    n_points : int
        Points used (beyond the band).
    n_samples : int
        Samples of this joint in the file.
    residual_rms : float, rad
        RMS of the position residuals ``phi - phi0 - sign(tau) b/2 - k tau``.
    residual_rms_torque : float, N m
        The same residuals expressed as torque (``residual_rms / k``).
    regress : str
        ``"torque"`` (torque regressed on position) or ``"position"``.
    """

    joint: int
    k: float
    k_std: float
    backlash: float
    backlash_std: float
    phi0: float
    phi0_std: float
    threshold: float
    n_points: int
    n_samples: int
    residual_rms: float
    residual_rms_torque: float
    regress: str

    def model_position(self, torque: np.ndarray) -> np.ndarray:
        """Fitted motor position (rad) at motor torques ``torque`` (N m), beyond the band."""
        tau = np.asarray(torque, dtype=float)
        return self.phi0 + np.sign(tau) * self.backlash / 2 + self.k * tau


def _ols(X: np.ndarray, y: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ordinary least squares: coefficients, covariance scaled by s^2, residuals."""
    n, p = X.shape
    scale = np.linalg.norm(X, axis=0)
    scale[scale == 0] = 1.0
    Xs = X / scale
    if np.linalg.matrix_rank(Xs, tol=1e-10) < p:
        raise DatasetError(
            f"{what}: motor position and torque do not vary independently beyond the backlash band; "
            "a clamping sweep must move the motor through a range of positions on each side"
        )
    coef_s, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    resid = y - Xs @ coef_s
    s2 = float(resid @ resid) / (n - p)
    cov_s = s2 * np.linalg.inv(Xs.T @ Xs)
    return coef_s / scale, cov_s / np.outer(scale, scale), resid


def fit_clamping_joint(
    position: np.ndarray,
    torque: np.ndarray,
    *,
    joint: int = 1,
    band: float = DEFAULT_BAND,
    threshold: float | None = None,
    regress: Regress = "torque",
    source: str = "<clamping data>",
) -> ClampingFit:
    """Fit spring constant, backlash and offset to one joint's clamping curve.

    Parameters
    ----------
    position : (N,) array, rad
        Motor positions.
    torque : (N,) array, N m
        Motor torques.
    joint : int
        1-based joint number, for the result and for messages.
    band : float
        Band as a fraction of the largest ``|torque|`` (0 < band < 1);
        ignored when ``threshold`` is given.
    threshold : float, N m, optional
        Absolute band limit: points with ``|torque|`` below it are dropped.
    regress : {"torque", "position"}
        Which variable is regressed on the other (see the module docstring).
    source : str
        Names the data in error messages (the file).

    Returns
    -------
    ClampingFit
    """
    phi = np.asarray(position, dtype=float)
    tau = np.asarray(torque, dtype=float)
    what = f"{source}: joint {joint}"
    if regress not in ("torque", "position"):
        raise GraphcalError(f"regress must be 'torque' or 'position', got {regress!r}")
    if threshold is None:
        if not 0.0 < band < 1.0:
            raise GraphcalError(f"{what}: band must be a fraction between 0 and 1, got {band}")
        threshold = band * float(np.max(np.abs(tau))) if tau.size else 0.0
    elif not threshold > 0:
        raise GraphcalError(f"{what}: the band threshold must be positive (N m), got {threshold}")
    sign = np.sign(tau)
    use = np.abs(tau) >= threshold
    _check_branches(what, sign, use, threshold)

    if regress == "position":
        X = np.column_stack([tau, np.ones_like(tau), sign / 2])
        coef, cov, resid = _ols(X[use], phi[use], what)
        k, phi0, b = coef
        if not k > 0:
            raise DatasetError(_slope_message(what, k))
        std = np.sqrt(np.diag(cov))
        rms_pos = float(np.sqrt(np.mean(resid**2)))
        return ClampingFit(joint, float(k), float(std[0]), float(b), float(std[2]), float(phi0), float(std[1]),
                           float(threshold), int(use.sum()), int(tau.size), rms_pos, rms_pos / float(k), regress)

    # tau = a phi + c0 + c1 sign, a = 1/k, c0 = -phi0/k, c1 = -b/(2k)
    X = np.column_stack([phi, np.ones_like(phi), sign])
    coef, cov, resid = _ols(X[use], tau[use], what)
    if coef[0] > 0:
        # Pick the points again by their fitted torque: the cut is then on
        # the (precise) position and does not select on the torque noise.
        use = (sign * (X @ coef) >= threshold) & (sign != 0)
        _check_branches(what, sign, use, threshold)
        coef, cov, resid = _ols(X[use], tau[use], what)
    a, c0, c1 = coef
    if not a > 0:
        raise DatasetError(_slope_message(what, 1.0 / a if a else math.inf))
    k, phi0, b = 1.0 / a, -c0 / a, -2.0 * c1 / a
    jac = np.array([
        [-1.0 / a**2, 0.0, 0.0],
        [c0 / a**2, -1.0 / a, 0.0],
        [2.0 * c1 / a**2, 0.0, -2.0 / a],
    ])
    std = np.sqrt(np.diag(jac @ cov @ jac.T))
    rms_tau = float(np.sqrt(np.mean(resid**2)))
    return ClampingFit(joint, float(k), float(std[0]), float(b), float(std[2]), float(phi0), float(std[1]),
                       float(threshold), int(use.sum()), int(tau.size), rms_tau * float(k), rms_tau, regress)


def _check_branches(what: str, sign: np.ndarray, use: np.ndarray, threshold: float) -> None:
    pos = int(np.sum(use & (sign > 0)))
    neg = int(np.sum(use & (sign < 0)))
    if pos < 3 or neg < 3:
        raise DatasetError(
            f"{what}: {pos} point(s) with motor torque >= {threshold:.4g} N m and {neg} with <= "
            f"-{threshold:.4g} N m beyond the backlash band; the fit needs at least 3 on each side "
            "(move the joint further both ways, or lower --band)"
        )


def _slope_message(what: str, k: float) -> str:
    return (
        f"{what}: fitted spring constant {k:.4g} rad/(N m) is not positive; beyond the backlash the "
        "motor position must grow with the motor torque (check the signs of motor_position and motor_torque)"
    )


@dataclass(frozen=True, eq=False)
class ClampingResult:
    """Per-joint clamping fits of one data set, and the data."""

    fits: tuple[ClampingFit, ...]
    data: ClampingData = field(repr=False)
    band: float | None
    regress: str

    @property
    def source(self) -> str:
        return str(self.data.path) if self.data.path is not None else "<clamping data>"

    def fit(self, joint: int) -> ClampingFit:
        """The fit of joint ``joint`` (1-based)."""
        for f in self.fits:
            if f.joint == joint:
                return f
        raise GraphcalError(f"{self.source}: no clamping samples for joint {joint}")

    def table(self, robot: RobotModel | None = None) -> str:
        """A per-joint text table: k +/- std (rad/(N m)), backlash +/- std (mrad), points, rms.

        With a ``robot`` that has spring constants, a column shows them for comparison.
        """
        how = ("motor torque regressed on motor position" if self.regress == "torque"
               else "motor position regressed on motor torque")
        band = (f"|tau| < {self.band:.0%} of each joint's max |tau|" if self.band is not None
                else "|tau| below the given threshold")
        nominal = robot.spring_constant if robot is not None else None
        lines = [f"clamping fit: {self.source}",
                 f"model: phi = phi0 + sign(tau) b/2 + k tau beyond the band ({band}); {how}"]
        head = f"{'joint':>5}  {'k [rad/(N m)]':>24}  {'backlash [mrad]':>20}  {'points':>7}  " \
               f"{'rms [mrad]':>10}  {'rms [N m]':>10}"
        if nominal is not None:
            head += f"  {'robot k':>8}"
        lines.append(head)
        for f in self.fits:
            k = f"{f.k:.5g} +/- {f.k_std:.2g}"
            b = f"{f.backlash * 1e3:.4g} +/- {f.backlash_std * 1e3:.2g}"
            line = (f"{f.joint:>5}  {k:>24}  {b:>20}  {f.n_points:>3}/{f.n_samples:<3}  "
                    f"{f.residual_rms * 1e3:>10.4g}  {f.residual_rms_torque:>10.4g}")
            if nominal is not None and f.joint <= len(nominal):
                line += f"  {nominal[f.joint - 1]:>8.4g}"
            lines.append(line)
        return "\n".join(lines) + "\n"


def fit_clamping(
    source: ClampingData | Path | str,
    *,
    band: float = DEFAULT_BAND,
    threshold: Mapping[int, float] | None = None,
    regress: Regress = "torque",
) -> ClampingResult:
    """Fit every joint of a clamping file (or loaded data).

    Parameters
    ----------
    source : ClampingData, or path of a clamping CSV file
    band : float
        Band as a fraction of each joint's largest ``|tau|`` (default 0.3).
    threshold : {joint: N m}, optional
        Absolute band limits per joint, overriding ``band`` for those joints.
    regress : {"torque", "position"}
        See the module docstring; default ``"torque"``.

    Returns
    -------
    ClampingResult
        One :class:`ClampingFit` per joint, in ascending joint order.
    """
    data = source if isinstance(source, ClampingData) else load_clamping(source)
    threshold = dict(threshold or {})
    fits = tuple(
        fit_clamping_joint(data.position[sel], data.torque[sel], joint=j, band=band,
                           threshold=threshold.get(j), regress=regress, source=name)
        for j, sel, name in _per_joint(data, "clamping")
    )
    return ClampingResult(fits, data, None if threshold else band, regress)


def _per_joint(data: "ClampingData | FrictionData", kind: str):
    """(joint, sample mask, source name) for every joint of the samples, in ascending order."""
    name = str(data.path) if data.path is not None else f"<{kind} data>"
    return [(j, data.joint == j, name) for j in data.joints]


def _toml_list(values: Sequence[float], fmt: str) -> str:
    return "[" + ", ".join(format(float(v), fmt) for v in values) + "]"


def dynamics_toml(
    fits: Sequence[ClampingFit] | ClampingResult,
    robot: RobotModel | None = None,
    source: str | Path | None = None,
) -> str:
    """The ``[dynamics]`` block of ``experiment.toml`` from clamping fits.

    Writes ``spring_constant`` and ``spring_constant_sigma`` (rad/(N m),
    motor side), ``backlash`` (rad, motor side; an extra field the stiffness
    correction ignores) and, when ``robot`` has gear ratios, ``gear_ratio``.
    The fits must cover joints 1..n (n: the robot's joint count, else the
    highest joint fitted), since every list has one entry per joint.
    """
    if isinstance(fits, ClampingResult):
        source = source if source is not None else fits.source
        fits = fits.fits
    by_joint = {f.joint: f for f in fits}
    n = robot.n_joints if robot is not None else max(by_joint, default=0)
    where_ = f"{source}: " if source is not None else ""
    missing = [j for j in range(1, n + 1) if j not in by_joint]
    if n == 0 or missing:
        raise DatasetError(
            f"{where_}no clamping fit for joint(s) {', '.join(map(str, missing)) or '1'}; the [dynamics] "
            f"block needs one spring constant per joint (1..{max(n, 1)})"
        )
    extra = sorted(j for j in by_joint if j > n)
    if extra and robot is not None:
        raise DatasetError(f"{where_}joint {extra[0]} is fitted, but robot '{robot.name}' has {n} joints")
    ordered = [by_joint[j] for j in range(1, n + 1)]
    lines = ["[dynamics]" + (f"  # clamping fit of {source}" if source is not None else "")]
    lines.append(f"spring_constant = {_toml_list([f.k for f in ordered], '.6g')}  # rad/(N m), motor side")
    lines.append(f"spring_constant_sigma = {_toml_list([f.k_std for f in ordered], '.3g')}  # rad/(N m)")
    lines.append(f"backlash = {_toml_list([f.backlash for f in ordered], '.6g')}  # rad, motor side")
    if robot is not None and robot.gear_ratio is not None:
        lines.append(f"gear_ratio = {_toml_list(robot.gear_ratio, 'g')}  # motor turns per joint turn ({robot.name})")
    return "\n".join(lines) + "\n"


#: Default largest motor deflection of a simulated clamping sweep, rad (motor side).
SIM_DEFLECTION = 0.2


def simulate_clamping(
    spring_constants: Sequence[float],
    backlash: float | Sequence[float],
    rng: np.random.Generator,
    path: Path | str | None = None,
    *,
    max_torque: Sequence[float] | None = None,
    offset: float | Sequence[float] = 0.0,
    cycles: int = 2,
    samples_per_cycle: int = 400,
    dt: float = 0.01,
    band_torque: float = 0.03,
    torque_noise: float = 0.01,
    position_noise: float = 2e-5,
) -> ClampingData:
    """Simulate a clamping experiment of every joint and (optionally) write the file.

    Each joint ``j`` (1-based, in the order of ``spring_constants``) gets a
    triangular motor-position sweep starting at ``phi0``, ``cycles`` times
    up to ``phi0 + A``, down to ``phi0 - A`` and back, with
    ``A = b/2 + k * max_torque`` and ``samples_per_cycle`` samples per cycle
    ``dt`` s apart. The true torque is ``(phi - phi0 - b/2)/k`` above the
    backlash, ``(phi - phi0 + b/2)/k`` below it, and inside it a friction
    torque ``band_torque * max_torque`` in the direction of motion (Fig. 3.11).

    Noise, Gaussian and independent: on the torque ``torque_noise *
    max_torque`` (default 1 % of the joint's largest torque), on the
    position ``position_noise`` rad (default 2e-5 rad, motor side).

    Parameters
    ----------
    spring_constants : (n,) rad/(N m)
        True spring constants k (motor side), e.g. Table 5.1.
    backlash : float or (n,), rad
        True backlash widths b (motor side).
    rng : numpy.random.Generator
    path : path, optional
        Write the samples here as a clamping CSV file (atomically).
    max_torque : (n,) N m, optional
        Largest motor torque of each sweep; default ``SIM_DEFLECTION / k``
        (0.2 rad of motor deflection: illustrative, not measured data).
    offset : float or (n,), rad
        ``phi0``, the middle of the backlash.

    Returns
    -------
    ClampingData
        The samples as written (``path`` set when written).
    """
    k = np.asarray(spring_constants, dtype=float)
    n = k.size
    b = np.broadcast_to(np.asarray(backlash, dtype=float), (n,))
    phi0 = np.broadcast_to(np.asarray(offset, dtype=float), (n,))
    tmax = SIM_DEFLECTION / k if max_torque is None else np.broadcast_to(np.asarray(max_torque, dtype=float), (n,))
    if not (np.all(k > 0) and np.all(b >= 0) and np.all(tmax > 0)):
        raise GraphcalError("simulate_clamping: spring constants and max torques must be positive, backlash >= 0")
    m = cycles * samples_per_cycle
    u = np.arange(m) / samples_per_cycle
    frac = np.mod(u, 1.0)
    tri = 4.0 * np.abs(np.mod(u - 0.25, 1.0) - 0.5) - 1.0
    direction = np.where((frac < 0.25) | (frac >= 0.75), 1.0, -1.0)
    joints, times, positions, torques = [], [], [], []
    for i in range(n):
        amp = b[i] / 2 + k[i] * tmax[i]
        d = amp * tri
        tau = np.where(d > b[i] / 2, (d - b[i] / 2) / k[i],
                       np.where(d < -b[i] / 2, (d + b[i] / 2) / k[i], band_torque * tmax[i] * direction))
        joints.append(np.full(m, i + 1))
        times.append(np.arange(m) * dt)
        positions.append(phi0[i] + d + rng.normal(0.0, position_noise, m))
        torques.append(tau + rng.normal(0.0, torque_noise * tmax[i], m))
    data = ClampingData(
        path=None if path is None else Path(path),
        joint=readonly(np.concatenate(joints)),
        position=readonly(np.concatenate(positions)),
        torque=readonly(np.concatenate(torques)),
        time=readonly(np.concatenate(times)),
        rows=readonly(np.arange(1, n * m + 1)),
    )
    if path is not None:
        data.write(path)
    return data


# ================================================================= friction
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
        return dict(zip(FRICTION_NAMES, self.as_array().tolist()))

    def torque(self, velocity: np.ndarray) -> np.ndarray:
        """Friction torque (N m) at motor velocities ``velocity`` (rad/s), any shape."""
        return friction_torque(velocity, self.as_array())


def friction_torque(velocity: np.ndarray, x: Sequence[float]) -> np.ndarray:
    """Eq. 3.6 at motor velocities ``velocity`` (rad/s); ``x = [Fc, Fs, vs, alpha, Fv]``. N m."""
    fc, fs, vs, alpha, fv = x
    v = np.asarray(velocity, dtype=float)
    return (fc + fs * np.exp(-np.abs(v / vs) ** alpha)) * np.sign(v) + fv * v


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
    from scipy.optimize import least_squares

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
    dof = v.size - x.size
    s2 = float(r @ r) / dof
    J = _friction_jacobian(v, x)
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    _, sv, vt = np.linalg.svd(J / scale, full_matrices=False)
    notes = [sol.message]
    if sv[-1] <= 1e-10 * sv[0]:
        cov = np.full((5, 5), np.nan)
        notes.append("singular at the solution: some parameters are not identifiable from these speeds")
    else:
        cov = s2 * (vt.T / sv**2) @ vt / np.outer(scale, scale)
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
class FrictionResult:
    """Per-joint friction fits of one data set, and the data."""

    fits: tuple[FrictionFit, ...]
    data: FrictionData = field(repr=False)

    @property
    def source(self) -> str:
        return str(self.data.path) if self.data.path is not None else "<friction data>"

    @property
    def converged(self) -> bool:
        return all(f.converged for f in self.fits)

    def fit(self, joint: int) -> FrictionFit:
        """The fit of joint ``joint`` (1-based)."""
        for f in self.fits:
            if f.joint == joint:
                return f
        raise GraphcalError(f"{self.source}: no friction samples for joint {joint}")

    def table(self) -> str:
        """Per joint: Fc, Fs, vs, alpha, Fv as value +/- std with units, and the fit statistics."""
        lines = [f"friction fit: {self.source}",
                 "model: tau_f(v) = (Fc + Fs exp(-|v/vs|^alpha)) sign(v) + Fv v  (thesis eq. 3.6, motor side)"]
        for f in self.fits:
            status = "converged" if f.converged else "NOT CONVERGED"
            zero = f", {f.n_zero} at v = 0 left out" if f.n_zero else ""
            lines.append(f"joint {f.joint}: {f.n_points} points{zero}, rms {f.residual_rms:.4g} N m, {status}")
            for name, value, std, init in zip(FRICTION_NAMES, f.parameters.as_array(), f.std.as_array(),
                                              f.initial.as_array()):
                flag = "  (at bound)" if name in f.at_bound else ""
                lines.append(f"  {name:<6} {value:>12.6g} +/- {std:<10.3g} {_UNIT_TEXT[name]:<10}"
                             f" (init = {init:.4g}){flag}")
            if not f.converged or "singular" in f.message:
                lines.append(f"  note: {f.message}")
        return "\n".join(lines) + "\n"

    def to_json(self) -> dict[str, Any]:
        """Plain data: model, units and per joint every parameter's value and stddev."""
        joints: dict[str, Any] = {}
        for f in self.fits:
            entry: dict[str, Any] = {
                name: {"value": json_number(val), "stddev": json_number(sd)}
                for name, val, sd in zip(FRICTION_NAMES, f.parameters.as_array(), f.std.as_array())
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
        }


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
        for j, sel, name in _per_joint(data, "friction")
    )
    return FrictionResult(fits, data)


#: Illustrative motor-side friction of a six-axis arm for simulations (not measured data):
#: Fc, Fs (N m), vs (rad/s), alpha, Fv (N m s/rad) per joint.
DEFAULT_FRICTION: tuple[FrictionParameters, ...] = (
    FrictionParameters(0.40, 0.20, 8.0, 1.0, 1.5e-3),
    FrictionParameters(0.45, 0.25, 6.0, 1.2, 1.8e-3),
    FrictionParameters(0.30, 0.15, 6.0, 1.0, 1.2e-3),
    FrictionParameters(0.12, 0.06, 10.0, 0.8, 4.0e-4),
    FrictionParameters(0.10, 0.05, 10.0, 1.5, 3.0e-4),
    FrictionParameters(0.05, 0.03, 12.0, 1.0, 1.5e-4),
)
#: Default constant motor speeds of a simulated friction sweep, rad/s.
SIM_SPEEDS = tuple(np.geomspace(0.5, 300.0, 16).tolist())


def simulate_friction(
    params: Sequence[FrictionParameters] | Mapping[int, FrictionParameters],
    rng: np.random.Generator,
    path: Path | str | None = None,
    *,
    speeds: Sequence[float] = SIM_SPEEDS,
    samples: int = 20,
    torque_noise: float = 0.02,
    velocity_noise: float = 0.005,
) -> FrictionData:
    """Simulate a forward/backward friction sweep of every joint and (optionally) write the file.

    For each joint and each speed in ``speeds`` (ascending), ``samples``
    samples moving forward at ``+v`` then ``samples`` moving backward at
    ``-v``. The torque is eq. 3.6 at the true velocity; noise is Gaussian:
    on the torque ``torque_noise * (Fc + Fs)`` N m (default 2 % of the
    static friction), on the recorded velocity ``velocity_noise * |v|``
    (default 0.5 % of the speed, as from differentiated encoder positions).

    Parameters
    ----------
    params : sequence (joint 1, 2, ...) or {joint: FrictionParameters}
        True friction parameters, motor side.
    rng : numpy.random.Generator
    path : path, optional
        Write the samples here as a friction CSV file (atomically).
    speeds : sequence of float, rad/s
        Positive motor speeds of the constant-speed segments.

    Returns
    -------
    FrictionData
    """
    items = sorted(params.items()) if isinstance(params, Mapping) else list(enumerate(params, start=1))
    sp = np.sort(np.asarray(speeds, dtype=float))
    if sp.size == 0 or not np.all(sp > 0):
        raise GraphcalError("simulate_friction: speeds must be positive (rad/s)")
    v_true = np.concatenate([np.concatenate([np.full(samples, s), np.full(samples, -s)]) for s in sp])
    joints, vel, tq = [], [], []
    for j, p in items:
        m = v_true.size
        joints.append(np.full(m, int(j)))
        tq.append(p.torque(v_true) + rng.normal(0.0, torque_noise * abs(p.fc + p.fs), m))
        vel.append(v_true * (1.0 + rng.normal(0.0, velocity_noise, m)))
    n = sum(a.size for a in joints)
    data = FrictionData(
        path=None if path is None else Path(path),
        joint=readonly(np.concatenate(joints)),
        velocity=readonly(np.concatenate(vel)),
        torque=readonly(np.concatenate(tq)),
        rows=readonly(np.arange(1, n + 1)),
    )
    if path is not None:
        data.write(path)
    return data


def friction_figure(result: FrictionResult, width: float = 4.0, height: float = 3.2) -> "Figure":
    """Thesis Fig. 3.12 per joint: torque (N m) against motor velocity (rad/s), data and fit.

    One panel per joint (up to three per row), measured points as dots and
    the fitted eq. 3.6 curve as a line on each side of ``v = 0``. A fresh
    :class:`matplotlib.figure.Figure` with its own Agg canvas; pyplot is
    not used.
    """
    from graphcal.figures import new_figure

    n = len(result.fits)
    ncols = min(3, max(n, 1))
    nrows = max(1, math.ceil(n / ncols))
    fig = new_figure(width * ncols, height * nrows)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    data = result.data
    for ax, f in zip(axes.flat, result.fits):
        sel = data.joint == f.joint
        v, tau = data.velocity[sel], data.torque[sel]
        ax.plot(v, tau, ".", ms=3, alpha=0.5, color="tab:blue", label="measured")
        vmax = float(np.abs(v).max())
        vmin = max(float(np.abs(v[v != 0]).min()) / 2, vmax * 1e-4) if np.any(v != 0) else vmax * 1e-4
        grid = np.geomspace(vmin, vmax, 400)
        for sgn in (1.0, -1.0):
            ax.plot(sgn * grid, f.parameters.torque(sgn * grid), "-", color="tab:red", lw=1.5,
                    label="eq. 3.6 fit" if sgn > 0 else None)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.axvline(0.0, color="0.7", lw=0.5)
        ax.set_xlabel("motor velocity [rad/s]")
        ax.set_ylabel("motor torque [N m]")
        p = f.parameters
        ax.set_title(f"joint {f.joint}: Fc {p.fc:.3g} N m, Fs {p.fs:.3g} N m, vs {p.vs:.3g} rad/s", fontsize=9)
        ax.legend(loc="lower right", fontsize=8)
    return fig


# ====================================================================== CLI














