"""Datasets in the graphcal contract (``docs/dataset-format.md``).

A dataset is a directory with ``experiment.toml`` (the set-up) and
``poses.csv`` (one row per recorded pose). A :class:`Dataset` is the same in
memory, immutable, and checked when it is made: :meth:`Dataset.from_arrays`
takes the experiment's tables (a mapping) and the poses as arrays and runs
every check (shapes, joint limits, fixture ids, unit plausibility, the
``[dynamics]`` and ``[friction]`` columns); :func:`load_dataset` parses the
two files and runs the same checks on what it read. Every malformed input
raises :class:`~graphcal.errors.DatasetError` with a one-line message
naming the file, row and column (``poses.csv: row 5 (line 7), column
'q3'``), or, in memory, the parameter, pose and column (``pose 5, column
q3``). The one writer is :func:`graphcal.data.write.write_dataset`.

Row numbers count data rows of ``poses.csv`` from 1, blank lines not counted
(row R is the R-th entry of ``pandas.read_csv``); messages give the file line
beside the row, "row 5 (line 7)" (:mod:`graphcal.data.tables`). A UTF-8
byte-order mark at the start of ``experiment.toml`` or ``poses.csv`` is tolerated.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from graphcal.data.compliance import Dynamics, approach_from_velocities, checked_signs
from graphcal.data.experiment import (
    EXPERIMENT,
    FIXTURE_KINDS,
    POSES,
    Experiment,
    Fixture,
    FixtureDistance,
    ParameterPrior,
)
from graphcal.data.tables import Table, degrees_hint, fingerprint, parse_floats, read_table, read_toml, readonly, shown
from graphcal.errors import DatasetError, GraphcalWarning
from graphcal.lazy import pandas as pd
from graphcal.robot.model import RobotModel
from graphcal.robot.positioner import Positioner

__all__ = ["EXPERIMENT", "FIXTURE_KINDS", "LIMIT_TOLERANCE", "POSES", "Dataset", "Experiment", "Fixture",
           "FixtureDistance", "ParameterPrior", "bundled_datasets", "limit_violation", "load_dataset",
           "in_degrees", "resolve_dataset", "widened_limits"]

#: Readings may exceed a joint limit by this much (rad) before they are refused:
#: encoder noise on a pose recorded at the limit must not reject the dataset.
LIMIT_TOLERANCE = 1e-3
#: The directory an in-memory dataset names when no ``path`` is given (its :attr:`Dataset.name`).
IN_MEMORY = Path("in-memory")


@dataclass(frozen=True, eq=False)
class Dataset:
    """A validated, immutable ball-bar dataset. SI units (m, rad, N m).

    Attributes
    ----------
    q_measured : (N, n) array, rad
        Joint readings as the controller reported them.
    q : (N, n) array, rad
        Joint positions for kinematics: ``q_measured`` corrected for joint
        compliance when ``dynamics`` is given, else equal to it.
    fixture_id : (N,) int array
        Fixture of each pose.
    torques : (N, n) array or None, N m
        Motor torques ``tau1..taun`` when the file has them.
    rows : (N,) int array
        Data row of each pose in ``poses.csv``, from 1 (blank lines not counted); 1..N when made in memory.
    fingerprint : str
        SHA-256 of experiment.toml, poses.csv and a robot TOML given by path, as read
        (empty when built in memory).
    extra_text : mapping column -> (N,) tuple of str
        Every other column of ``poses.csv``, kept as text; :attr:`extra` is
        the same as a DataFrame.
    """

    path: Path
    robot: RobotModel
    robot_spec: str
    rod_length: float
    rod_length_known: bool
    rod_length_sigma: float | None
    joint_noise: np.ndarray
    fixtures: tuple[Fixture, ...]
    fixture_distances: tuple[FixtureDistance, ...]
    dynamics: Dynamics | None
    fixed: tuple[str, ...] | None
    priors: tuple[ParameterPrior, ...]
    q_measured: np.ndarray
    q: np.ndarray
    fixture_id: np.ndarray
    torques: np.ndarray | None
    rows: np.ndarray
    extra_text: Mapping[str, tuple[str, ...]] = field(repr=False)
    config: Mapping[str, Any] = field(repr=False, default_factory=dict)
    fingerprint: str = ""
    #: joint velocities ``dq1..dqn`` (N, n) rad/s when the file has them (friction filtering, ``[friction]``)
    velocities: np.ndarray | None = None
    #: the sign of each joint's last motion (N, n) with ``[friction]``: the columns ``approach1..approachn``
    #: (also kept in :attr:`extra_text`), or from the ``dq`` history; the stiction at rest is filtered with it
    approach: np.ndarray | None = None
    #: the external positioner (``[positioner]``), the fixtures it carries (their centres are in its last
    #: frame) and its readings ``e1..em`` (N, m) rad; None, (), None without one
    positioner: Positioner | None = None
    positioner_fixtures: tuple[int, ...] = ()
    e: np.ndarray | None = None
    #: the positioner's encoder noise std per joint, rad (``[positioner] noise_sigma``; 0: exact readings)
    positioner_noise: tuple[float, ...] = ()

    @property
    def on_positioner(self) -> np.ndarray:
        """(N,) bool: whether each pose's fixture is carried by the positioner."""
        return np.isin(self.fixture_id, list(self.positioner_fixtures))

    @classmethod
    def from_arrays(cls, experiment: Mapping[str, Any], q: Any, fixture_id: Any = None, torques: Any = None,
                    velocities: Any = None, extra: Mapping[str, Sequence[str]] | None = None, *,
                    path: Path | str | None = None, base_dir: Path | str | None = None,
                    source: Path | str = "experiment", robot: RobotModel | None = None, e: Any = None) -> "Dataset":
        """A dataset made in memory, checked as :func:`load_dataset` checks a directory.

        ``experiment`` is experiment.toml's content (the tables, as ``tomllib`` parses them); ``q`` (N, n)
        joint readings in rad; ``fixture_id`` (N,) each pose's fixture id (needed with several fixtures);
        ``torques`` (N, n) motor torques in N m (needed with ``[dynamics]``); ``velocities`` (N, n) joint
        velocities in rad/s (needed with ``[friction]``; without it they are kept as the text columns
        ``dq1..dqn``, as the loader keeps them); ``extra`` other columns, name -> N cells of text. ``path``
        is the directory the dataset names (:attr:`name`; nothing is read there); a relative robot path is
        resolved against ``base_dir`` (default: the current directory); ``source`` starts the messages about
        ``experiment``; ``robot`` is the model to use instead of the one the experiment names (which is then
        only its name); ``e`` (N, m) the positioner's readings in rad (needed with ``[positioner]``). A
        refusal names the parameter, and the pose and column: ``pose 12, column q3``.
        """
        setup = Experiment.from_mapping(experiment, source=source, base_dir=base_dir, robot=robot)
        return cls.from_experiment(setup, q, fixture_id, torques, velocities, extra, path=path, e=e)

    @classmethod
    def from_experiment(cls, experiment: Experiment, q: Any, fixture_id: Any = None, torques: Any = None,
                        velocities: Any = None, extra: Mapping[str, Sequence[str]] | None = None, *,
                        path: Path | str | None = None, e: Any = None) -> "Dataset":
        """:meth:`from_arrays` for an experiment already checked (``Experiment.from_mapping``)."""
        rows = _ArrayRows(q, fixture_id, torques, velocities, extra, e)
        return _dataset(experiment, rows, IN_MEMORY if path is None else Path(path))

    @property
    def experiment(self) -> Mapping[str, Any]:
        """experiment.toml's content, as read or given (what :func:`~graphcal.data.write.write_dataset` writes)."""
        return self.config

    @property
    def load_torques(self) -> np.ndarray | None:
        """The torques (N, n) N m the joint springs feel: ``torques`` less the ``[friction]`` torque at the
        motor velocity (:meth:`graphcal.data.compliance.Dynamics.load_torque`); the torques themselves without
        friction filtering."""
        if self.torques is None or self.dynamics is None:
            return self.torques
        return self.dynamics.load_torque(self.torques, self.velocities, self.approach)

    @property
    def name(self) -> str:
        """The dataset directory's name."""
        return self.path.name

    @property
    def n_poses(self) -> int:
        return int(self.q.shape[0])

    @property
    def fixture_ids(self) -> tuple[int, ...]:
        return tuple(f.id for f in self.fixtures)

    def fixture(self, fixture_id: int) -> Fixture:
        """The fixture with this id."""
        for f in self.fixtures:
            if f.id == fixture_id:
                return f
        raise DatasetError(f"{self.path / EXPERIMENT}: no [[fixture]] with id {fixture_id}")

    def poses_per_fixture(self) -> dict[int, int]:
        """Number of poses recorded on each fixture id."""
        return {f.id: int(np.sum(self.fixture_id == f.id)) for f in self.fixtures}

    def subset(self, mask: np.ndarray) -> "Dataset":
        """A dataset of the poses where ``mask`` (N,) is true; nothing else changes."""
        mask = np.asarray(mask, dtype=bool)
        return replace(
            self,
            q_measured=readonly(self.q_measured[mask]),
            q=readonly(self.q[mask]),
            fixture_id=readonly(self.fixture_id[mask]),
            torques=None if self.torques is None else readonly(self.torques[mask]),
            velocities=None if self.velocities is None else readonly(self.velocities[mask]),
            approach=None if self.approach is None else readonly(self.approach[mask]),
            e=None if self.e is None else readonly(self.e[mask]),
            rows=readonly(self.rows[mask]),
            extra_text={name: tuple(np.asarray(cells, dtype=object)[mask]) for name, cells in self.extra_text.items()},
        )

    @property
    def extra(self) -> pd.DataFrame:
        """Every other column of ``poses.csv`` as text, indexed like the poses (0 .. N-1)."""
        return pd.DataFrame(dict(self.extra_text), index=pd.RangeIndex(self.n_poses), dtype=object)


# ------------------------------------------------------------------ locating
def bundled_datasets() -> list[str]:
    """Names of the datasets bundled with graphcal."""
    root = resources.files("graphcal.bundled")
    return sorted(p.name for p in root.iterdir() if p.is_dir() and (p / EXPERIMENT).is_file())


def resolve_dataset(spec: str | Path) -> Path:
    """A dataset directory from a path, or from a bundled dataset's name."""
    path = Path(spec)
    if path.is_dir():
        return path
    if path.exists():
        raise DatasetError(f"{path}: is a file; a dataset is a directory holding {EXPERIMENT} and {POSES}")
    names = bundled_datasets()
    if str(spec) in names:
        return Path(str(resources.files("graphcal.bundled").joinpath(str(spec))))
    raise DatasetError(
        f"{path}: no such dataset directory, and no bundled dataset of that name "
        f"(bundled: {', '.join(names) or 'none'})"
    )


def limit_violation(q: np.ndarray, robot: RobotModel, file: str = "poses.csv") -> tuple[int, int, str] | None:
    """The first reading of ``q`` (N, n) rad outside the robot's limits (beyond :data:`LIMIT_TOLERANCE`).

    Returns ``(pose index, joint index, what is wrong)`` or None when every reading is inside;
    ``file`` names the file in the degrees hint (:func:`~graphcal.data.tables.degrees_hint`), which is given
    only when the readings look like degrees: the value is beyond a turn, or it is half as far again as the
    joint's largest limit and every reading, read as degrees, is inside the limits. A reading a little
    beyond a limit is a limit narrower than the robot (a URDF's), not a unit.
    """
    lo = np.asarray(robot.lower) - LIMIT_TOLERANCE
    hi = np.asarray(robot.upper) + LIMIT_TOLERANCE
    bad = (q < lo) | (q > hi)
    if not bad.any():
        return None
    k, j = (int(v) for v in np.argwhere(bad)[0])
    count = int(bad.any(axis=1).sum())
    value = float(q[k, j])
    what = (f"{value:.6g} rad is outside joint {j + 1}'s limits "
            f"[{math.degrees(robot.lower[j]):.1f}, {math.degrees(robot.upper[j]):.1f}] deg "
            f"({count} row(s) outside)")
    # Beyond a turn (or the joint's own range when it is larger) no reading in rad can be: degrees.
    reach = max(abs(float(robot.lower[j])), abs(float(robot.upper[j])))
    turn = max(2 * math.pi, reach) + LIMIT_TOLERANCE
    hint = degrees_hint(value, turn, what, file)
    if hint:
        return k, j, hint
    as_degrees = np.radians(q)
    if abs(value) > 1.5 * reach and not ((as_degrees < lo) | (as_degrees > hi)).any():
        return k, j, f"{what}; the readings may be in degrees, {file} must be in rad"
    return k, j, what


def in_degrees(text: str) -> bool:
    """Whether a :func:`limit_violation` message says the readings look like degrees (or are no angle at all):
    limits are never widened to such readings."""
    return "degrees" in text


def widened_limits(q: np.ndarray, robot: RobotModel, where: str) -> RobotModel:
    """``robot`` with each joint's limits widened to the readings ``q`` (N, n) rad where they lie beyond
    them, one warning per joint widened naming it, the amount and ``where`` the limits came from."""
    lower, upper = np.asarray(robot.lower, dtype=float), np.asarray(robot.upper, dtype=float)
    low, high = np.minimum(lower, q.min(axis=0)), np.maximum(upper, q.max(axis=0))
    for j in np.flatnonzero((low < lower - LIMIT_TOLERANCE) | (high > upper + LIMIT_TOLERANCE)):
        name = f" ({robot.joint_names[j]})" if robot.joint_names else ""
        parts = [f"{side} limit {limit:.4g} rad by {abs(now - limit):.4g} rad "
                 f"({math.degrees(abs(now - limit)):.1f} deg)"
                 for side, limit, now in (("lower", lower[j], low[j]), ("upper", upper[j], high[j]))
                 if abs(now - limit) > LIMIT_TOLERANCE]
        warnings.warn(f"{where}: joint {j + 1}{name} reads beyond its {' and its '.join(parts)}: "
                      f"limits widened to the data [{low[j]:.4g}, {high[j]:.4g}] rad", GraphcalWarning, stacklevel=2)
    if np.array_equal(low, lower) and np.array_equal(high, upper):
        return robot
    return replace(robot, lower=tuple(low.tolist()), upper=tuple(high.tolist()))


# ------------------------------------------------------------------- the poses
class _FileRows:
    """The poses of a ``poses.csv`` (:class:`~graphcal.data.tables.Table`), as :func:`_dataset` asks for them."""

    experiment = EXPERIMENT

    def __init__(self, table: Table) -> None:
        self.table = table
        self.names = table.header
        self.n = len(table.body)
        self.rows = table.rows

    def check_columns(self, n: int, robot: RobotModel) -> None:
        missing = [f"q{i + 1}" for i in range(n) if f"q{i + 1}" not in self.names]
        if missing:
            raise DatasetError(
                f"{self.table.path}: missing joint column(s) {', '.join(missing)}; robot '{robot.name}' has {n} "
                f"joints and needs q1..q{n} in rad"
            )

    def where(self, k: int | None = None, column: str | None = None) -> str:
        return self.table.where(k, column)

    def scope(self, parameter: str) -> str:
        return str(self.table.path)

    def text(self, k: int, column: str) -> str:
        return self.table.cell(k, column)

    def numeric(self, names: Sequence[str]) -> np.ndarray:
        return self.table.numeric(names)

    def no_fixture(self, count: int) -> str:
        return (f"{self.table.path}: no 'fixture' column, but {EXPERIMENT} has {count} fixtures; "
                "add a column giving each pose's fixture id")

    def lacks(self, parameter: str, block: str, missing: list[str], n: int) -> str:
        what = ("torque column(s)", "motor torques in N m") if parameter == "torques" else (
            "joint velocity column(s)", "rad/s")
        return (f"{self.table.path}: {EXPERIMENT} has a {block} block but poses.csv lacks {what[0]} "
                f"{', '.join(missing)} ({what[1]})")

    def extra(self, names: Sequence[str]) -> dict[str, tuple[str, ...]]:
        body, header = self.table.body, self.table.header
        return {h: tuple(r[header.index(h)] for r in body) for h in names}


def _array(value: Any, parameter: str, what: str) -> np.ndarray:
    """``value`` as a float array, or the refusal naming ``parameter`` (``what`` says what it should be)."""
    try:
        out = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DatasetError(f"{parameter}: must be {what}, got {shown(repr(value))}") from None
    return out


class _ArrayRows:
    """Poses given as arrays (:meth:`Dataset.from_arrays`), as :func:`_dataset` asks for them: the columns
    the writer would write (``q1..``, ``fixture``, ``tau1..``, ``dq1..``, the ``extra`` ones), by name."""

    experiment = "the experiment"

    def __init__(self, q: Any, fixture_id: Any, torques: Any, velocities: Any,
                 extra: Mapping[str, Sequence[str]] | None, e: Any = None) -> None:
        self.q = _array(q, "q", "an (N, n) array of joint readings in rad")
        if self.q.ndim != 2 or self.q.shape[0] < 1:
            raise DatasetError(f"q: must be an (N, n) array of joint readings in rad with N >= 1, got shape "
                               f"{self.q.shape}")
        self.n = int(self.q.shape[0])
        self.rows = np.arange(1, self.n + 1)
        self.columns: dict[str, np.ndarray] = {f"q{j + 1}": self.q[:, j] for j in range(self.q.shape[1])}
        self.given = {"q": self.q}
        if fixture_id is not None:
            ids = _array(fixture_id, "fixture_id", "an (N,) array of fixture ids")
            if ids.shape != (self.n,):
                raise DatasetError(f"fixture_id: must have one id per pose, shape ({self.n},), got {ids.shape}")
            self.columns["fixture"] = ids
        for name, prefix, value, unit in (("torques", "tau", torques, "N m"), ("velocities", "dq", velocities,
                                                                                 "rad/s")):
            if value is None:
                continue
            arr = _array(value, name, f"an (N, n) array in {unit}")
            if arr.shape != self.q.shape:
                raise DatasetError(f"{name}: must have the shape of q, {self.q.shape}, got {arr.shape}")
            self.given[name] = arr
            self.columns.update({f"{prefix}{j + 1}": arr[:, j] for j in range(arr.shape[1])})
        if e is not None:
            arr = _array(e, "e", "an (N, m) array of positioner readings in rad")
            if arr.ndim != 2 or arr.shape[0] != self.n:
                raise DatasetError(f"e: must be an (N, m) array of positioner readings in rad with N = {self.n}, "
                                   f"got shape {arr.shape}")
            self.columns.update({f"e{j + 1}": arr[:, j] for j in range(arr.shape[1])})
        self.text_columns: dict[str, tuple[str, ...]] = {}
        for name, cells in (extra or {}).items():
            if not isinstance(name, str) or not name.strip() or name != name.strip():
                raise DatasetError(f"extra: column name {shown(repr(name))} must be a non-empty name without "
                                   "spaces around it")
            if name in self.columns:
                raise DatasetError(f"extra: column '{shown(name)}' is also given as an array")
            cells = tuple(cells) if not isinstance(cells, str) else cells
            if isinstance(cells, str) or len(cells) != self.n or not all(isinstance(c, str) for c in cells):
                raise DatasetError(f"extra: column '{shown(name)}' must be {self.n} cells of text, one per pose")
            self.text_columns[name] = cells
        self.names = [*self.columns, *self.text_columns]

    def check_columns(self, n: int, robot: RobotModel) -> None:
        if self.q.shape[1] != n:
            raise DatasetError(f"q: has {self.q.shape[1]} columns; robot '{robot.name}' has {n} joints and needs "
                               f"(N, {n}) joint readings in rad")

    def where(self, k: int | None = None, column: str | None = None) -> str:
        parts = ([f"pose {k + 1}"] if k is not None else []) + ([f"column {column}"] if column else [])
        return ", ".join(parts)

    def scope(self, parameter: str) -> str:
        return parameter

    def _values(self, name: str) -> np.ndarray:
        if name in self.columns:
            return self.columns[name]
        return parse_floats([c.strip() for c in self.text_columns[name]])

    def text(self, k: int, column: str) -> str:
        if column in self.text_columns:
            return shown(self.text_columns[column][k].strip())
        value = float(self.columns[column][k])
        return str(int(value)) if value.is_integer() else repr(value)

    def numeric(self, names: Sequence[str]) -> np.ndarray:
        out = np.empty((self.n, len(names)))
        for c, name in enumerate(names):
            values = self._values(name)
            bad = ~np.isfinite(values)
            if bad.any():
                k = int(np.argmax(bad))
                shown_value = (repr(self.text_columns[name][k].strip()) if name in self.text_columns
                               else repr(float(values[k])))
                raise DatasetError(f"{self.where(k, name)}: {shown(shown_value)} is not a finite number")
            out[:, c] = values
        return out

    def no_fixture(self, count: int) -> str:
        return (f"fixture_id: not given, but the experiment has {count} fixtures; give each pose's fixture id")

    def lacks(self, parameter: str, block: str, missing: list[str], n: int) -> str:
        unit = "motor torques in N m" if parameter == "torques" else "joint velocities in rad/s"
        return f"{parameter}: not given, but the experiment has a {block} block: give the {unit}, (N, {n})"

    def extra(self, names: Sequence[str]) -> dict[str, tuple[str, ...]]:
        return {h: self.text_columns[h] if h in self.text_columns else tuple(repr(float(v)) for v in self.columns[h])
                for h in names}


def _fixture_ids(rows: _FileRows | _ArrayRows, fixtures: tuple[Fixture, ...]) -> np.ndarray:
    """Each pose's fixture id: the ``fixture`` column, or the one fixture's id when there is no column."""
    ids = {f.id for f in fixtures}
    if "fixture" in rows.names:
        fcol = rows.numeric(["fixture"])[:, 0]
        bad = ~np.isin(fcol, list(ids))  # the ids are integers: a non-integer is not one of them
        if bad.any():
            k = int(np.argmax(bad))
            raise DatasetError(
                f"{rows.where(k, 'fixture')}: fixture id {rows.text(k, 'fixture')} "
                f"has no [[fixture]] in {rows.experiment} (ids: {', '.join(map(str, sorted(ids)))})"
            )
        return fcol.astype(int)
    if len(fixtures) > 1:
        raise DatasetError(rows.no_fixture(len(fixtures)))
    return np.full(rows.n, fixtures[0].id, dtype=int)


def _dataset(exp: Experiment, rows: _FileRows | _ArrayRows, path: Path, digest: str = "") -> Dataset:
    """The poses ``rows`` checked against the experiment ``exp``: the one set of checks of every dataset."""
    robot, fixtures, dynamics = exp.robot, exp.fixtures, exp.dynamics
    n = robot.n_joints
    rows.check_columns(n, robot)
    qcols = [f"q{i + 1}" for i in range(n)]
    q_measured = rows.numeric(qcols)

    fixture_id = _fixture_ids(rows, fixtures)
    empty = [f.id for f in fixtures if not np.any(fixture_id == f.id)]
    if empty:
        raise DatasetError(
            f"{rows.scope('fixture_id')}: no pose uses fixture id(s) {', '.join(map(str, empty))} of "
            f"{rows.experiment}; remove the [[fixture]] or record poses on it"
        )
    found = limit_violation(q_measured, robot)
    if found is not None and exp.limits == "data" and not in_degrees(found[2]):
        robot = widened_limits(q_measured, robot, f"{path / rows.experiment}: [joints] limits = \"data\"")
        found = None
    if found is not None:
        widen = "" if in_degrees(found[2]) else (f"; if the robot reaches beyond its file's limits, "
                                                  f"[joints] limits = \"data\" in {rows.experiment} widens them")
        raise DatasetError(f"{rows.where(found[0], f'q{found[1] + 1}')}: {found[2]}{widen}")

    tcols = [f"tau{i + 1}" for i in range(n)]
    has_tau = all(t in rows.names for t in tcols)
    torques = rows.numeric(tcols) if has_tau else None
    if dynamics is not None and torques is None:
        raise DatasetError(rows.lacks("torques", "[dynamics]", [t for t in tcols if t not in rows.names], n))
    vcols = [f"dq{i + 1}" for i in range(n)]
    velocities = None  # read only for friction filtering: without it dq1..dqn are other columns, kept as text
    if dynamics is not None and dynamics.friction is not None:
        missing = [v for v in vcols if v not in rows.names]
        if missing:
            raise DatasetError(rows.lacks("velocities", "[friction]", missing, n))
        velocities = rows.numeric(vcols)
    approach = _approach(rows, n, velocities) if velocities is not None else None  # columns: kept as text too
    q = q_measured - dynamics.correction(torques, velocities, approach) if dynamics is not None else q_measured
    e = _positioner_readings(exp, rows)

    known_cols = set(qcols) | set(tcols) | {"fixture"} | (set(vcols) if velocities is not None else set())
    if e is not None:
        known_cols |= set(exp.positioner.joint_columns)
    extra = rows.extra([h for h in rows.names if h not in known_cols])

    return Dataset(
        path=path,
        robot=robot,
        robot_spec=exp.robot_spec,
        rod_length=exp.rod_length,
        rod_length_known=exp.rod_length_known,
        rod_length_sigma=exp.rod_length_sigma,
        joint_noise=readonly(np.asarray(exp.joint_noise)),
        fixtures=fixtures,
        fixture_distances=exp.fixture_distances,
        dynamics=dynamics,
        fixed=exp.fixed,
        priors=exp.priors,
        q_measured=readonly(q_measured),
        q=readonly(q),  # without [dynamics] the same (read-only) array: 48 B per pose not copied
        fixture_id=readonly(fixture_id),
        torques=None if torques is None else readonly(torques),
        rows=readonly(rows.rows),
        extra_text=extra,
        config=exp.config,
        fingerprint=digest,
        velocities=None if velocities is None else readonly(velocities),
        approach=None if approach is None else readonly(approach),
        positioner=exp.positioner,
        positioner_fixtures=exp.positioner_fixtures,
        e=None if e is None else readonly(e),
        positioner_noise=exp.positioner_noise,
    )


def _approach(rows: _FileRows | _ArrayRows, n: int, velocities: np.ndarray) -> np.ndarray | None:
    """The sign of each joint's last motion, for stiction at rest (:mod:`graphcal.data.compliance`): the
    columns ``approach1..approachn`` when poses.csv has all of them (each cell +1, -1 or 0), else from the
    ``dq`` history when a pose at rest follows motion (None when none does)."""
    cols = [f"approach{i + 1}" for i in range(n)]
    if not all(c in rows.names for c in cols):
        derived = approach_from_velocities(velocities)
        return derived if np.any((velocities == 0) & (derived != 0)) else None
    return checked_signs(rows.numeric(cols), cols, rows.where, rows.text)


def _positioner_readings(exp: Experiment, rows: _FileRows | _ArrayRows) -> np.ndarray | None:
    """The positioner's readings ``e1..em`` (N, m) rad, checked against its limits; None without a
    ``[positioner]`` (whose absence with e columns present is refused: the fixture would be taken as still)."""
    pos = exp.positioner
    ecols = [h for h in rows.names if len(h) > 1 and h[0] == "e" and h[1:].isdigit()]
    if pos is None:
        if ecols:
            raise DatasetError(f"{rows.scope('e')}: has positioner column(s) {', '.join(ecols)} but "
                               f"{rows.experiment} has no [positioner] table naming the positioner that moves "
                               "the fixture")
        return None
    names = list(pos.joint_columns)
    missing = [c for c in names if c not in rows.names]
    if missing:
        raise DatasetError(f"{rows.scope('e')}: lacks positioner column(s) {', '.join(missing)} (rad); "
                           f"positioner '{pos.name}' of {rows.experiment} has {pos.n_joints} joint(s)")
    surplus = [c for c in ecols if c not in names]
    if surplus:
        raise DatasetError(f"{rows.scope('e')}: has column(s) {', '.join(surplus)} but positioner '{pos.name}' "
                           f"has only {pos.n_joints} joint(s), {', '.join(names)}")
    e = rows.numeric(names)
    lo = np.asarray(pos.lower) - LIMIT_TOLERANCE
    hi = np.asarray(pos.upper) + LIMIT_TOLERANCE
    bad = (e < lo) | (e > hi)
    if bad.any():
        k, j = (int(v) for v in np.argwhere(bad)[0])
        value = float(e[k, j])
        what = (f"{value:.6g} rad is outside positioner joint e{j + 1}'s limits "
                f"[{math.degrees(pos.lower[j]):.1f}, {math.degrees(pos.upper[j]):.1f}] deg")
        turn = max(2 * math.pi, abs(pos.lower[j]), abs(pos.upper[j])) + LIMIT_TOLERANCE
        hint = degrees_hint(value, turn, what, "poses.csv")
        raise DatasetError(f"{rows.where(k, f'e{j + 1}')}: {hint or what + '; e columns must be in rad'}")
    return e


def load_dataset(spec: str | Path) -> Dataset:
    """Load and validate a dataset directory (path or bundled name): its two files parsed, then the checks of
    :meth:`Dataset.from_arrays`, with messages naming the file, row and column."""
    root = resolve_dataset(spec)
    toml_path = root / EXPERIMENT
    csv_path = root / POSES
    config = read_toml(toml_path, f"a dataset directory needs {EXPERIMENT} and {POSES}")
    exp = Experiment.from_mapping(config, source=toml_path, base_dir=root)
    table = read_table(csv_path, "a header row q1,...,q6 and one row per pose")
    robot = exp.robot
    digest = fingerprint(toml_path, csv_path, *([Path(robot.path)] if robot.path and Path(robot.path).is_file()
                                                 else []))
    return _dataset(exp, _FileRows(table), root, digest)
