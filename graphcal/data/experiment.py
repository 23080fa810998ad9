"""The set-up of a dataset: ``experiment.toml``'s content, checked (``docs/dataset-format.md``).

:meth:`Experiment.from_mapping` checks the parsed TOML tables (a file's, or
a mapping built in memory) and holds what they say: the robot, the rod, the
joint noise, the fixtures, their distances, the priors, ``[dynamics]`` and
``[friction]``, the fixed set. Every refusal is a
:class:`~graphcal.errors.DatasetError` whose message starts with ``source``
(the file's path, or the parameter's name for a mapping) and names the
table and key. The poses are added by :meth:`Experiment.dataset`
(:mod:`graphcal.data.dataset`).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from graphcal.data.compliance import FRICTION_KEYS, Dynamics, Friction
from graphcal.data.setup_checks import check_setup
from graphcal.data.tables import quoted
from graphcal.errors import DatasetError, GraphcalError
from graphcal.robot.files import load_robot
from graphcal.robot.model import RobotModel
from graphcal.robot.positioner import Positioner, load_positioner
from graphcal.units import JOINT_NOISE

EXPERIMENT = "experiment.toml"
POSES = "poses.csv"
FIXTURE_KINDS = ("sphere", "socket")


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


def _per_joint(value: Any, n: int, what: str, *, positive: bool = False,
               nonnegative: bool = False) -> tuple[float, ...]:
    """A scalar (applied to every joint) or a list of n numbers."""
    if isinstance(value, list):
        if len(value) != n:
            raise DatasetError(f"{what} has {len(value)} entries; the robot has {n} joints")
        return tuple(
            _number(v, f"{what}[{i}]", positive=positive, nonnegative=nonnegative) for i, v in enumerate(value)
        )
    return (_number(value, what, positive=positive, nonnegative=nonnegative),) * n


def _quantised(joints: Mapping[str, Any], noise: tuple[float, ...], source: Path | str) -> tuple[float, ...]:
    """The joint noise with ``[joints] quantum`` (the encoders' resolution, rad, scalar or per joint): a
    reading rounded to it errs uniformly, variance ``quantum**2 / 12``, added to ``noise_sigma**2``."""
    if "quantum" not in joints:
        return noise
    what = f"{source}: [joints] quantum"
    quantum = _per_joint(joints["quantum"], len(noise), what, nonnegative=True)
    for j, q in enumerate(quantum):
        if q > 0:
            JOINT_NOISE.check(q, f"{what}[{j}]" if len(set(quantum)) > 1 else what, DatasetError)
    return tuple(math.sqrt(s**2 + q**2 / 12.0) for s, q in zip(noise, quantum, strict=True))


def _table(config: Mapping[str, Any], key: str, source: Path | str) -> Mapping[str, Any]:
    value = config.get(key, {})
    if not isinstance(value, dict):
        raise DatasetError(f"{source}: '{key}' must be a table [{key}]")
    return value


def _tables(value: Any, key: str, source: Path | str) -> list[Mapping[str, Any]]:
    """An array of tables ``[[key]]``, refused with a clear message when it is anything else."""
    if value is None or value == []:
        return []
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise DatasetError(f"{source}: '{key}' must be an array of tables [[{key}]], got {quoted(value)}")
    return value


def _fixtures(config: Mapping[str, Any], source: Path | str) -> tuple[Fixture, ...]:
    raw = config.get("fixture")
    if not raw:
        raise DatasetError(f"{source}: no [[fixture]] table; at least one fixture is needed")
    raw = _tables(raw, "fixture", source)
    fixtures = []
    seen: set[int] = set()
    for k, fx in enumerate(raw):
        what = f"{source}: [[fixture]] #{k + 1}"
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


def _distances(config: Mapping[str, Any], ids: set[int], source: Path | str) -> tuple[FixtureDistance, ...]:
    out = []
    for k, fd in enumerate(_tables(config.get("fixture_distance", []), "fixture_distance", source)):
        what = f"{source}: [[fixture_distance]] #{k + 1}"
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


def _priors(config: Mapping[str, Any], robot: RobotModel, source: Path | str) -> tuple[ParameterPrior, ...]:
    out = []
    for k, pr in enumerate(_tables(config.get("parameter_prior", []), "parameter_prior", source)):
        what = f"{source}: [[parameter_prior]] #{k + 1}"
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


def _dynamics(config: Mapping[str, Any], robot: RobotModel, source: Path | str) -> Dynamics | None:
    if "dynamics" not in config:
        if "friction" in config:
            raise DatasetError(f"{source}: [friction] filters the torques of the stiffness correction; it needs "
                               "a [dynamics] block (spring_constant, gear_ratio)")
        return None
    dyn = _table(config, "dynamics", source)
    n = robot.n_joints
    what = f"{source}: [dynamics]"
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
        friction=_friction(config, n, source),
    )


def _friction(config: Mapping[str, Any], n: int, source: Path | str) -> Friction | None:
    """The ``[friction]`` block: eq. 3.6 per joint (``Fc, Fs, vs, alpha, Fv``, motor side), or None."""
    if "friction" not in config:
        return None
    block = _table(config, "friction", source)
    what = f"{source}: [friction]"
    missing = [k for k in FRICTION_KEYS if k not in block]
    if missing:
        raise DatasetError(f"{what}: missing {', '.join(missing)} (eq. 3.6 per joint, as the TOML of "
                           "graphcal friction has them)")
    columns = [_per_joint(block[k], n, f"{what} {k}", positive=k in ("vs", "alpha"),
                          nonnegative=k not in ("vs", "alpha"))
               for k in FRICTION_KEYS]
    return Friction(parameters=tuple(tuple(float(c[j]) for c in columns) for j in range(n)))


#: the keys of ``[positioner]``
POSITIONER_KEYS = ("model", "placement", "placement_rotation", "fixtures", "noise_sigma", "fixed")


def _positioner(config: Mapping[str, Any], ids: set[int], source: Path | str,
                base_dir: Path | None) -> tuple[Positioner | None, tuple[int, ...], tuple[float, ...]]:
    """``[positioner]``: the positioner (its placement and fixed set overridden when given), the fixtures it
    carries (default: every fixture) and its encoder noise per joint (rad, default 0); (None, (), ()) without
    it."""
    if "positioner" not in config:
        return None, (), ()
    block = _table(config, "positioner", source)
    what = f"{source}: [positioner]"
    spec = block.get("model")
    if not isinstance(spec, str) or not spec:
        raise DatasetError(f"{what} 'model' must name a built-in positioner or a positioner TOML path")
    try:
        pos = load_positioner(spec, base_dir=base_dir)
    except GraphcalError as exc:
        raise DatasetError(f"{what} model: {exc}") from None
    values = {}
    for key, names in (("placement", ("pos_x", "pos_y", "pos_z")),
                       ("placement_rotation", ("pos_rx", "pos_ry", "pos_rz"))):
        if key in block:
            given = block[key]
            unit = "m" if key == "placement" else "rad"
            if not isinstance(given, list) or len(given) != 3:
                raise DatasetError(f"{what} '{key}' must be three numbers in {unit}, got {quoted(given)}")
            values.update({n: _number(v, f"{what} {key}") for n, v in zip(names, given, strict=True)})
    for name in ("pos_x", "pos_y", "pos_z"):
        v = values.get(name, pos.value(name))
        if abs(v) > 10.0:
            raise DatasetError(f"{what} placement: {name} {v:g} m is not a plausible position (a robot cell "
                               f"is within 10 m); in mm it would be {v * 1e-3:g} m")
    pos = pos.with_parameters(values) if values else pos
    pos = _positioner_fixed(block, pos, what)
    carried = block.get("fixtures", sorted(ids))
    if not isinstance(carried, list) or not carried or not all(
            isinstance(f, int) and not isinstance(f, bool) for f in carried):
        raise DatasetError(f"{what} 'fixtures' must list the fixture ids it carries, got {quoted(carried)}")
    unknown = [f for f in carried if f not in ids]
    if unknown:
        raise DatasetError(f"{what} fixtures: fixture id {unknown[0]} has no [[fixture]]")
    noise = _per_joint(block.get("noise_sigma", 0.0), pos.n_joints, f"{what} noise_sigma", nonnegative=True)
    for j, v in enumerate(noise):
        if v:
            JOINT_NOISE.check(v, f"{what} noise_sigma" + (f"[{j + 1}]" if len(set(noise)) > 1 else ""), DatasetError)
    return pos, tuple(sorted(set(carried))), noise


def _positioner_fixed(block: Mapping[str, Any], pos: Positioner, what: str) -> Positioner:
    """``pos`` with ``[positioner] fixed`` (its parameters held at nominal) as its default fixed set, if given."""
    if "fixed" not in block:
        return pos
    fixed = block["fixed"]
    if not isinstance(fixed, list) or not all(isinstance(f, str) for f in fixed):
        raise DatasetError(f"{what} 'fixed' must be a list of positioner parameter names, got {quoted(fixed)}")
    try:
        return replace(pos, fixed=pos.check_names(fixed), fixed_by=f"{what} fixed")
    except GraphcalError as exc:
        raise DatasetError(f"{what} fixed: {exc}") from None


# ------------------------------------------------------------ the set-up
#: The keys of experiment.toml that graphcal reads, per table ("" is the top level). The contract lets other
#: tools add fields freely, so an unknown key is kept; one that is a near miss of a known key is a typo.
KNOWN_KEYS: dict[str, tuple[str, ...]] = {
    "": ("robot", "tip", "base", "inertials", "ballbar", "joints", "fixture", "fixture_distance", "dynamics",
         "friction", "identification", "parameter_prior", "positioner"),
    "ballbar": ("rod_length", "rod_length_known", "rod_length_sigma"),
    "joints": ("noise_sigma", "limits", "quantum"),
    "fixture": ("id", "centre", "kind", "group"),
    "fixture_distance": ("between", "distance", "sigma"),
    "dynamics": ("spring_constant", "gear_ratio", "spring_constant_sigma", "torque_sigma"),
    "friction": FRICTION_KEYS,
    "identification": ("fixed",),
    "parameter_prior": ("name", "value", "sigma"),
    "positioner": POSITIONER_KEYS,
}


def _check_key_spelling(config: Mapping[str, Any], source: Path | str) -> None:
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
                raise DatasetError(f"{source}: unknown {kind} '{key}' in {where_}; did you mean '{close[0]}'?")

    check(config.keys(), "")
    for table in KNOWN_KEYS:
        value = config.get(table)
        for entry in value if isinstance(value, list) else [value]:
            if table and isinstance(entry, dict):
                check(entry.keys(), table)


def _robot(config: Mapping[str, Any], source: Path | str, base_dir: Path | None,
           model: RobotModel | None) -> tuple[str, RobotModel]:
    """``robot = NAME_OR_PATH``: the spec as written and the loaded model (``model`` when given, a relative
    path resolved against ``base_dir``, default the current directory)."""
    robot_spec = config.get("robot")
    if not isinstance(robot_spec, str) or not robot_spec:
        raise DatasetError(f"{source}: 'robot' must name a built-in model or a robot TOML or URDF path")
    links = {}
    for key in ("tip", "base"):
        if key in config:
            if not isinstance(config[key], str) or not config[key]:
                raise DatasetError(f"{source}: '{key}' must name a link of the URDF, got {quoted(config[key])}")
            links[key] = config[key]
    if "inertials" in config:  # a URDF robot's link masses from another description, by link name
        if not isinstance(config["inertials"], str) or not config["inertials"]:
            raise DatasetError(f"{source}: 'inertials' must name a built-in robot, a robot TOML or a URDF, "
                               f"got {quoted(config['inertials'])}")
        links["inertials"] = config["inertials"]
    if model is not None:
        return robot_spec, model
    try:
        return robot_spec, load_robot(robot_spec, base_dir=base_dir, **links)
    except GraphcalError as exc:
        raise DatasetError(f"{source}: robot: {exc}") from None


def _ballbar(ballbar: Mapping[str, Any], source: Path | str, needs_rod: bool) -> tuple[float, bool, float | None]:
    """``[ballbar]``: rod length (m), whether it is known, its sigma (m) or None."""
    if "rod_length" not in ballbar and needs_rod:
        raise DatasetError(f"{source}: [ballbar] has no 'rod_length' (m)")
    rod_length = _number(
        ballbar.get("rod_length", 0.0), f"{source}: [ballbar] rod_length", positive=needs_rod, nonnegative=True
    )
    known = ballbar.get("rod_length_known", True)
    if not isinstance(known, bool):
        raise DatasetError(f"{source}: [ballbar] rod_length_known must be true or false, got {quoted(known)}")
    sigma = ballbar.get("rod_length_sigma")
    if sigma is not None:
        sigma = _number(sigma, f"{source}: [ballbar] rod_length_sigma", positive=True)
    return rod_length, known, sigma


def _fixed(config: Mapping[str, Any], robot: RobotModel, source: Path | str) -> tuple[str, ...] | None:
    """``[identification] fixed``: the fixed set as given, checked against the robot's names (None: not given)."""
    fixed = _table(config, "identification", source).get("fixed")
    if fixed is None:
        return None
    if not isinstance(fixed, list) or not all(isinstance(x, str) for x in fixed):
        raise DatasetError(f"{source}: [identification] fixed must be a list of parameter names")
    try:
        return robot.check_names(fixed)
    except GraphcalError as exc:
        raise DatasetError(f"{source}: [identification] fixed: {exc}") from None


@dataclass(frozen=True, eq=False)
class Experiment:
    """A checked ``experiment.toml``: what :class:`~graphcal.data.dataset.Dataset` holds besides its poses.

    ``config`` is the mapping as given (written back as it is by
    :func:`graphcal.data.write.write_dataset`); ``source`` names it in messages.
    """

    config: Mapping[str, Any] = field(repr=False)
    source: Path | str
    robot: RobotModel
    robot_spec: str
    rod_length: float
    rod_length_known: bool
    rod_length_sigma: float | None
    joint_noise: tuple[float, ...]
    fixtures: tuple[Fixture, ...]
    fixture_distances: tuple[FixtureDistance, ...]
    dynamics: Dynamics | None
    fixed: tuple[str, ...] | None
    priors: tuple[ParameterPrior, ...]
    #: ``[joints] limits``: "robot" (the robot file's) or "data" (widened to the readings, with a warning)
    limits: str = "robot"
    #: the external positioner (``[positioner]``) and the fixtures it carries, whose centres are then in
    #: its last frame
    positioner: Positioner | None = None
    positioner_fixtures: tuple[int, ...] = ()
    positioner_noise: tuple[float, ...] = ()

    @classmethod
    def from_mapping(cls, config: Mapping[str, Any], *, source: Path | str = "experiment",
                     base_dir: Path | str | None = None, robot: RobotModel | None = None) -> "Experiment":
        """Check ``config`` (experiment.toml's tables) as the loader checks a file; messages start with
        ``source``. A relative robot path is resolved against ``base_dir`` (default: the current directory);
        ``robot`` is the model to use instead of loading the one ``config`` names (a program's own tool)."""
        if not isinstance(config, Mapping):
            raise DatasetError(f"{source}: must be a mapping of experiment.toml's tables, got {quoted(config)}")
        _check_key_spelling(config, source)
        robot_spec, model = _robot(config, source, None if base_dir is None else Path(base_dir), robot)
        n = model.n_joints
        ballbar = _table(config, "ballbar", source)
        fixtures = _fixtures(config, source)
        ids = {f.id for f in fixtures}
        has_sphere = any(f.kind == "sphere" for f in fixtures)  # a rod only ties sphere fixtures
        rod_length, known, sigma = _ballbar(ballbar, source, needs_rod=has_sphere)

        joints = _table(config, "joints", source)
        if "noise_sigma" not in joints:
            raise DatasetError(f"{source}: [joints] has no 'noise_sigma' (rad, per-joint encoder noise std)")
        noise = _per_joint(joints["noise_sigma"], n, f"{source}: [joints] noise_sigma", positive=True)
        limits = joints.get("limits", "robot")
        if limits not in ("robot", "data"):
            raise DatasetError(f"{source}: [joints] limits must be \"robot\" (the robot file's, the default) or "
                               f"\"data\" (widened to the readings), got {quoted(limits)}")

        distances = _distances(config, ids, source)
        check_setup(source, model, rod_length if has_sphere else 0.0, fixtures, distances, noise)
        noise = _quantised(joints, noise, source)
        priors = _priors(config, model, source)
        dynamics = _dynamics(config, model, source)
        fixed = _fixed(config, model, source)
        positioner, carried, pos_noise = _positioner(config, ids, source, None if base_dir is None else Path(base_dir))
        return cls(config=config, source=source, robot=model, robot_spec=robot_spec, rod_length=rod_length,
                   rod_length_known=known, rod_length_sigma=sigma, joint_noise=noise, fixtures=fixtures,
                   fixture_distances=distances, dynamics=dynamics, fixed=fixed, priors=priors, limits=limits,
                   positioner=positioner, positioner_fixtures=carried, positioner_noise=pos_noise)

    @property
    def fixture_ids(self) -> tuple[int, ...]:
        return tuple(f.id for f in self.fixtures)

    def columns(self) -> tuple[str, ...]:
        """The ``poses.csv`` columns this experiment needs, in the order the dataset writer writes them:
        ``q1..qn``, ``fixture`` with several fixtures, ``tau1..taun`` with ``[dynamics]``, ``dq1..dqn``
        with ``[friction]``, ``e1..em`` with ``[positioner]``."""
        n = self.robot.n_joints
        out = tuple(f"q{i + 1}" for i in range(n)) + (("fixture",) if len(self.fixtures) > 1 else ())
        if self.positioner is not None:
            out += self.positioner.joint_columns
        if self.dynamics is not None:
            out += tuple(f"tau{i + 1}" for i in range(n))
            if self.dynamics.friction is not None:
                out += tuple(f"dq{i + 1}" for i in range(n))
        return out

