"""Datasets in the graphcal contract (``docs/dataset-format.md``).

A dataset is a directory with ``experiment.toml`` (the set-up) and
``poses.csv`` (one row per recorded pose). :func:`load_dataset` reads and
validates both into an immutable :class:`Dataset`; every malformed input
raises :class:`~graphcal.errors.DatasetError` with a one-line message that
names the file, and the row and column where there is one.

Row numbers count data rows of ``poses.csv`` from 1, blank lines not counted
(row R is the R-th entry of ``pandas.read_csv``); messages give the file line
beside the row, "row 5 (line 7)" (:mod:`graphcal.data.tables`). A UTF-8
byte-order mark at the start of ``experiment.toml`` or ``poses.csv`` is tolerated.
"""

from __future__ import annotations

import math
import difflib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from graphcal.errors import DatasetError, GraphcalError
from graphcal.lazy import pandas as pd
from graphcal.data.setup_checks import check_setup
from graphcal.data.compliance import FRICTION_KEYS, Dynamics, Friction
from graphcal.data.tables import Table, degrees_hint, fingerprint, quoted, read_table, read_toml, readonly
from graphcal.robot.model import RobotModel
from graphcal.robot.files import load_robot

EXPERIMENT = "experiment.toml"
POSES = "poses.csv"
FIXTURE_KINDS = ("sphere", "socket")
#: Readings may exceed a joint limit by this much (rad) before they are refused:
#: encoder noise on a pose recorded at the limit must not reject the dataset.
LIMIT_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Fixture:
    """One gimbal (or socket) position: ``centre`` is a rough guess in m, base frame."""

    id: int
    centre: tuple[float, float, float]
    kind: str = "sphere"
    group: str | None = None


@dataclass(frozen=True)
class FixtureDistance:
    """A measured distance (m) between two fixture centres, with its std (m)."""

    between: tuple[int, int]
    distance: float
    sigma: float


@dataclass(frozen=True)
class ParameterPrior:
    """A measured value (m or rad) of one robot parameter, with its std: ``[[parameter_prior]]``.

    A prior on a link length fixes the scale when the rod length is unknown
    (the thesis's further-work idea for repaired robots).
    """

    name: str
    value: float
    sigma: float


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
        Data row of each pose in ``poses.csv``, from 1 (blank lines not counted).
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

    @property
    def load_torques(self) -> np.ndarray | None:
        """The torques (N, n) N m the joint springs feel: ``torques`` less the ``[friction]`` torque at the
        motor velocity (:meth:`graphcal.data.compliance.Dynamics.load_torque`); the torques themselves without
        friction filtering."""
        if self.torques is None or self.dynamics is None:
            return self.torques
        return self.dynamics.load_torque(self.torques, self.velocities)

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


# ------------------------------------------------------------- TOML section
def _number(value: Any, what: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DatasetError(f"{what} must be a number, got {quoted(value)}")
    if isinstance(value, int) and abs(value) > 1e308:  # beyond a float's range
        raise DatasetError(f"{what} must be finite, got an integer of {len(str(abs(value)))} digits")
    value = float(value)
    if not math.isfinite(value):
        raise DatasetError(f"{what} must be finite, got {value}")
    if positive and value <= 0:
        raise DatasetError(f"{what} must be positive, got {value}")
    if nonnegative and value < 0:
        raise DatasetError(f"{what} must not be negative, got {value}")
    return value


def _per_joint(value: Any, n: int, what: str, *, positive: bool = False, nonnegative: bool = False) -> tuple[float, ...]:
    """A scalar (applied to every joint) or a list of n numbers."""
    if isinstance(value, list):
        if len(value) != n:
            raise DatasetError(f"{what} has {len(value)} entries; the robot has {n} joints")
        return tuple(
            _number(v, f"{what}[{i}]", positive=positive, nonnegative=nonnegative) for i, v in enumerate(value)
        )
    return (_number(value, what, positive=positive, nonnegative=nonnegative),) * n


def _table(config: Mapping[str, Any], key: str, toml_path: Path) -> Mapping[str, Any]:
    value = config.get(key, {})
    if not isinstance(value, dict):
        raise DatasetError(f"{toml_path}: '{key}' must be a table [{key}]")
    return value


def _tables(value: Any, key: str, toml_path: Path) -> list[Mapping[str, Any]]:
    """An array of tables ``[[key]]``, refused with a clear message when it is anything else."""
    if value is None or value == []:
        return []
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise DatasetError(f"{toml_path}: '{key}' must be an array of tables [[{key}]], got {quoted(value)}")
    return value


def _fixtures(config: Mapping[str, Any], toml_path: Path) -> tuple[Fixture, ...]:
    raw = config.get("fixture")
    if not raw:
        raise DatasetError(f"{toml_path}: no [[fixture]] table; at least one fixture is needed")
    raw = _tables(raw, "fixture", toml_path)
    fixtures = []
    seen: set[int] = set()
    for k, fx in enumerate(raw):
        what = f"{toml_path}: [[fixture]] #{k + 1}"
        fid = fx.get("id")
        if isinstance(fid, bool) or not isinstance(fid, int) or abs(fid) >= 2**31:
            raise DatasetError(f"{what}: 'id' must be an integer (|id| < 2^31), got {quoted(fid)}")
        if fid in seen:
            raise DatasetError(f"{what}: duplicate fixture id {fid}")
        seen.add(fid)
        centre = fx.get("centre")
        if not isinstance(centre, list) or len(centre) != 3:
            raise DatasetError(f"{what}: 'centre' must be [x, y, z] in m, got {quoted(centre)}")
        kind = fx.get("kind", "sphere")
        if kind not in FIXTURE_KINDS:
            raise DatasetError(f"{what}: 'kind' must be 'sphere' or 'socket', got {quoted(kind)}")
        group = fx.get("group")
        if group is not None and not isinstance(group, str):
            raise DatasetError(f"{what}: 'group' must be a string (e.g. the board placement), got {quoted(group)}")
        fixtures.append(
            Fixture(
                id=fid,
                centre=tuple(_number(c, f"{what}: centre") for c in centre),  # type: ignore[arg-type]
                kind=kind,
                group=group,
            )
        )
    return tuple(fixtures)


def _distances(config: Mapping[str, Any], ids: set[int], toml_path: Path) -> tuple[FixtureDistance, ...]:
    out = []
    for k, fd in enumerate(_tables(config.get("fixture_distance", []), "fixture_distance", toml_path)):
        what = f"{toml_path}: [[fixture_distance]] #{k + 1}"
        between = fd.get("between")
        if (
            not isinstance(between, list)
            or len(between) != 2
            or not all(isinstance(b, int) and not isinstance(b, bool) for b in between)
        ):
            raise DatasetError(f"{what}: 'between' must be two fixture ids, got {quoted(between)}")
        for b in between:
            if b not in ids:
                raise DatasetError(f"{what}: fixture id {b} has no [[fixture]]")
        if between[0] == between[1]:
            raise DatasetError(f"{what}: 'between' names fixture {between[0]} twice")
        out.append(
            FixtureDistance(
                between=(between[0], between[1]),
                distance=_number(fd.get("distance"), f"{what}: 'distance'", positive=True),
                sigma=_number(fd.get("sigma", 1e-5), f"{what}: 'sigma'", positive=True),
            )
        )
    return tuple(out)


def _priors(config: Mapping[str, Any], robot: RobotModel, toml_path: Path) -> tuple[ParameterPrior, ...]:
    out = []
    for k, pr in enumerate(_tables(config.get("parameter_prior", []), "parameter_prior", toml_path)):
        what = f"{toml_path}: [[parameter_prior]] #{k + 1}"
        name = pr.get("name")
        if not isinstance(name, str):
            raise DatasetError(f"{what}: 'name' must be a parameter name such as 'a2'")
        try:
            robot.check_names([name])
        except GraphcalError as exc:
            raise DatasetError(f"{what}: {exc}") from None
        out.append(ParameterPrior(name, _number(pr.get("value"), f"{what}: 'value'"),
                                  _number(pr.get("sigma"), f"{what}: 'sigma'", positive=True)))
    return tuple(out)


def _dynamics(config: Mapping[str, Any], robot: RobotModel, toml_path: Path) -> Dynamics | None:
    if "dynamics" not in config:
        if "friction" in config:
            raise DatasetError(f"{toml_path}: [friction] filters the torques of the stiffness correction; it needs "
                               "a [dynamics] block (spring_constant, gear_ratio)")
        return None
    dyn = _table(config, "dynamics", toml_path)
    n = robot.n_joints
    what = f"{toml_path}: [dynamics]"
    k = dyn.get("spring_constant", robot.spring_constant)
    g = dyn.get("gear_ratio", robot.gear_ratio)
    if k is None:
        raise DatasetError(f"{what}: no 'spring_constant' (rad/(N m)), and robot '{robot.name}' has none")
    if g is None:
        raise DatasetError(f"{what}: no 'gear_ratio', and robot '{robot.name}' has none")
    return Dynamics(
        spring_constant=_per_joint(list(k) if isinstance(k, tuple) else k, n, f"{what} spring_constant",
                                   nonnegative=True),
        gear_ratio=_per_joint(list(g) if isinstance(g, tuple) else g, n, f"{what} gear_ratio", positive=True),
        spring_constant_sigma=_per_joint(
            dyn.get("spring_constant_sigma", 0.0), n, f"{what} spring_constant_sigma", nonnegative=True
        ),
        torque_sigma=_per_joint(dyn.get("torque_sigma", 0.0), n, f"{what} torque_sigma", nonnegative=True),
        friction=_friction(config, n, toml_path),
    )


def _friction(config: Mapping[str, Any], n: int, toml_path: Path) -> Friction | None:
    """The ``[friction]`` block: eq. 3.6 per joint (``Fc, Fs, vs, alpha, Fv``, motor side), or None."""
    if "friction" not in config:
        return None
    block = _table(config, "friction", toml_path)
    what = f"{toml_path}: [friction]"
    missing = [k for k in FRICTION_KEYS if k not in block]
    if missing:
        raise DatasetError(f"{what}: missing {', '.join(missing)} (eq. 3.6 per joint, as graphcal friction --toml "
                           "writes them)")
    columns = [_per_joint(block[k], n, f"{what} {k}", positive=k in ("vs", "alpha"), nonnegative=k not in ("vs", "alpha"))
               for k in FRICTION_KEYS]
    return Friction(parameters=tuple(tuple(float(c[j]) for c in columns) for j in range(n)))


# ------------------------------------------------------------------- CSV part
def _check_columns(table: Table, n: int, robot: RobotModel) -> None:
    missing = [f"q{i + 1}" for i in range(n) if f"q{i + 1}" not in table.header]
    if missing:
        raise DatasetError(
            f"{table.path}: missing joint column(s) {', '.join(missing)}; robot '{robot.name}' has {n} joints "
            f"and needs q1..q{n} in rad"
        )


def limit_violation(q: np.ndarray, robot: RobotModel, file: str = "poses.csv") -> tuple[int, int, str] | None:
    """The first reading of ``q`` (N, n) rad outside the robot's limits (beyond :data:`LIMIT_TOLERANCE`).

    Returns ``(pose index, joint index, what is wrong)`` or None when every reading is inside;
    ``file`` names the file in the degrees hint (:func:`~graphcal.data.tables.degrees_hint`).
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
    turn = max(2 * math.pi, abs(float(robot.lower[j])), abs(float(robot.upper[j]))) + LIMIT_TOLERANCE
    hint = degrees_hint(value, turn, what, file)
    return k, j, hint or f"{what}; the readings may be in degrees, {file} must be in rad"


# --------------------------------------------------------------------- loader
#: The keys of experiment.toml that graphcal reads, per table ("" is the top level). The contract lets other
#: tools add fields freely, so an unknown key is kept; one that is a near miss of a known key is a typo.
KNOWN_KEYS: dict[str, tuple[str, ...]] = {
    "": ("robot", "tip", "base", "ballbar", "joints", "fixture", "fixture_distance", "dynamics", "friction", "identification", "parameter_prior"),
    "ballbar": ("rod_length", "rod_length_known", "rod_length_sigma"),
    "joints": ("noise_sigma",),
    "fixture": ("id", "centre", "kind", "group"),
    "fixture_distance": ("between", "distance", "sigma"),
    "dynamics": ("spring_constant", "gear_ratio", "spring_constant_sigma", "torque_sigma"),
    "friction": FRICTION_KEYS,
    "identification": ("fixed",),
    "parameter_prior": ("name", "value", "sigma"),
}


def _check_key_spelling(config: Mapping[str, Any], toml_path: Path) -> None:
    """Refuse a key or table that is a near miss of one graphcal reads (``rod_lenght_sigma``), naming the right one."""
    def check(keys, table: str) -> None:
        known = KNOWN_KEYS[table]
        for key in keys:
            if key in known:
                continue
            close = difflib.get_close_matches(key, known, n=1, cutoff=0.8)
            if close:
                where_ = f"[{table}]" if table else "the top level"
                kind = "table" if not table and isinstance(config.get(key), (dict, list)) else "key"
                raise DatasetError(f"{toml_path}: unknown {kind} '{key}' in {where_}; did you mean '{close[0]}'?")

    check(config.keys(), "")
    for table in KNOWN_KEYS:
        value = config.get(table)
        for entry in value if isinstance(value, list) else [value]:
            if table and isinstance(entry, dict):
                check(entry.keys(), table)


def _robot(config: Mapping[str, Any], toml_path: Path) -> tuple[str, RobotModel]:
    """``robot = NAME_OR_PATH``: the spec as written and the loaded model."""
    robot_spec = config.get("robot")
    if not isinstance(robot_spec, str) or not robot_spec:
        raise DatasetError(f"{toml_path}: 'robot' must name a built-in model or a robot TOML or URDF path")
    links = {}
    for key in ("tip", "base"):
        if key in config:
            if not isinstance(config[key], str) or not config[key]:
                raise DatasetError(f"{toml_path}: '{key}' must name a link of the URDF, got {quoted(config[key])}")
            links[key] = config[key]
    try:
        return robot_spec, load_robot(robot_spec, base_dir=toml_path.parent, **links)
    except GraphcalError as exc:
        raise DatasetError(f"{toml_path}: robot: {exc}") from None


def _ballbar(ballbar: Mapping[str, Any], toml_path: Path, needs_rod: bool) -> tuple[float, bool, float | None]:
    """``[ballbar]``: rod length (m), whether it is known, its sigma (m) or None."""
    if "rod_length" not in ballbar and needs_rod:
        raise DatasetError(f"{toml_path}: [ballbar] has no 'rod_length' (m)")
    rod_length = _number(
        ballbar.get("rod_length", 0.0), f"{toml_path}: [ballbar] rod_length", positive=needs_rod, nonnegative=True
    )
    known = ballbar.get("rod_length_known", True)
    if not isinstance(known, bool):
        raise DatasetError(f"{toml_path}: [ballbar] rod_length_known must be true or false, got {quoted(known)}")
    sigma = ballbar.get("rod_length_sigma")
    if sigma is not None:
        sigma = _number(sigma, f"{toml_path}: [ballbar] rod_length_sigma", positive=True)
    return rod_length, known, sigma


def _fixed(config: Mapping[str, Any], robot: RobotModel, toml_path: Path) -> tuple[str, ...] | None:
    """``[identification] fixed``: the fixed set as given, checked against the robot's names (None: not given)."""
    fixed = _table(config, "identification", toml_path).get("fixed")
    if fixed is None:
        return None
    if not isinstance(fixed, list) or not all(isinstance(x, str) for x in fixed):
        raise DatasetError(f"{toml_path}: [identification] fixed must be a list of parameter names")
    try:
        return robot.check_names(fixed)
    except GraphcalError as exc:
        raise DatasetError(f"{toml_path}: [identification] fixed: {exc}") from None


def _fixture_ids(table: Table, fixtures: tuple[Fixture, ...]) -> np.ndarray:
    """Each pose's fixture id: the ``fixture`` column, or the one fixture's id when there is no column."""
    ids = {f.id for f in fixtures}
    if "fixture" in table.header:
        fcol = table.numeric(["fixture"])[:, 0]
        bad = ~np.isin(fcol, list(ids))  # the ids are integers: a non-integer is not one of them
        if bad.any():
            k = int(np.argmax(bad))
            raise DatasetError(
                f"{table.where(k, 'fixture')}: fixture id {table.cell(k, 'fixture')} "
                f"has no [[fixture]] in {EXPERIMENT} (ids: {', '.join(map(str, sorted(ids)))})"
            )
        return fcol.astype(int)
    if len(fixtures) > 1:
        raise DatasetError(
            f"{table.path}: no 'fixture' column, but {EXPERIMENT} has {len(fixtures)} fixtures; "
            "add a column giving each pose's fixture id"
        )
    return np.full(len(table.body), fixtures[0].id, dtype=int)


def load_dataset(spec: str | Path) -> Dataset:
    """Load and validate a dataset directory (path or bundled name)."""
    root = resolve_dataset(spec)
    toml_path = root / EXPERIMENT
    csv_path = root / POSES
    config = read_toml(toml_path, f"a dataset directory needs {EXPERIMENT} and {POSES}")

    _check_key_spelling(config, toml_path)
    robot_spec, robot = _robot(config, toml_path)
    n = robot.n_joints
    ballbar = _table(config, "ballbar", toml_path)
    fixtures = _fixtures(config, toml_path)
    ids = {f.id for f in fixtures}
    has_sphere = any(f.kind == "sphere" for f in fixtures)  # a rod only ties sphere fixtures
    rod_length, known, sigma = _ballbar(ballbar, toml_path, needs_rod=has_sphere)

    joints = _table(config, "joints", toml_path)
    if "noise_sigma" not in joints:
        raise DatasetError(f"{toml_path}: [joints] has no 'noise_sigma' (rad, per-joint encoder noise std)")
    noise = _per_joint(joints["noise_sigma"], n, f"{toml_path}: [joints] noise_sigma", positive=True)

    distances = _distances(config, ids, toml_path)
    check_setup(toml_path, robot, rod_length if has_sphere else 0.0, fixtures, distances, noise)
    priors = _priors(config, robot, toml_path)
    dynamics = _dynamics(config, robot, toml_path)

    fixed = _fixed(config, robot, toml_path)

    table = read_table(csv_path, "a header row q1,...,q6 and one row per pose")
    header, body = table.header, table.body
    _check_columns(table, n, robot)
    qcols = [f"q{i + 1}" for i in range(n)]
    q_measured = table.numeric(qcols)

    fixture_id = _fixture_ids(table, fixtures)
    empty = [f.id for f in fixtures if not np.any(fixture_id == f.id)]
    if empty:
        raise DatasetError(
            f"{csv_path}: no pose uses fixture id(s) {', '.join(map(str, empty))} of {EXPERIMENT}; "
            "remove the [[fixture]] or record poses on it"
        )
    found = limit_violation(q_measured, robot)
    if found is not None:
        raise DatasetError(f"{table.where(found[0], f'q{found[1] + 1}')}: {found[2]}")

    tcols = [f"tau{i + 1}" for i in range(n)]
    has_tau = all(t in header for t in tcols)
    torques = table.numeric(tcols) if has_tau else None
    if dynamics is not None and torques is None:
        missing = [t for t in tcols if t not in header]
        raise DatasetError(
            f"{csv_path}: {EXPERIMENT} has a [dynamics] block but poses.csv lacks torque column(s) "
            f"{', '.join(missing)} (motor torques in N m)"
        )
    vcols = [f"dq{i + 1}" for i in range(n)]
    velocities = None  # read only for friction filtering: without it dq1..dqn are other columns, kept as text
    if dynamics is not None and dynamics.friction is not None:
        missing = [v for v in vcols if v not in header]
        if missing:
            raise DatasetError(f"{csv_path}: {EXPERIMENT} has a [friction] block but poses.csv lacks joint velocity "
                               f"column(s) {', '.join(missing)} (rad/s)")
        velocities = table.numeric(vcols)
    q = q_measured - dynamics.correction(torques, velocities) if dynamics is not None else q_measured

    known_cols = set(qcols) | set(tcols) | {"fixture"} | (set(vcols) if velocities is not None else set())
    extra_names = [h for h in header if h not in known_cols]
    extra = {h: tuple(r[header.index(h)] for r in body) for h in extra_names}

    return Dataset(
        path=root,
        robot=robot,
        robot_spec=robot_spec,
        rod_length=rod_length,
        rod_length_known=known,
        rod_length_sigma=sigma,
        joint_noise=readonly(np.asarray(noise)),
        fixtures=fixtures,
        fixture_distances=distances,
        dynamics=dynamics,
        fixed=fixed,
        priors=priors,
        q_measured=readonly(q_measured),
        q=readonly(q),  # without [dynamics] the same (read-only) array: 48 B per pose not copied
        fixture_id=readonly(fixture_id),
        torques=None if torques is None else readonly(torques),
        rows=readonly(table.rows),
        extra_text=extra,
        config=config,
        fingerprint=fingerprint(toml_path, csv_path, *([Path(robot.path)] if robot.path and Path(robot.path).is_file() else [])),
        velocities=None if velocities is None else readonly(velocities),
    )
