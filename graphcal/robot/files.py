"""Robot files: built-in names, robot TOML files and URDFs -> :class:`~graphcal.robot.model.RobotModel`.

A robot spec is a built-in name (``"irb140"``), the path of a robot TOML
file, or the path of a URDF (``*.urdf``, with the ``tip`` link and
optionally the ``base`` link of the chain; :mod:`graphcal.robot.urdf`).
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from graphcal.errors import ModelError, param
from graphcal.io import read_text
from graphcal.robot.geometry import check_dimensions
from graphcal.robot.model import RobotModel, parse_parameter_name
from graphcal.robot.urdf import link_masses, parse, robot_from_urdf

#: per-joint keys of a robot file: the arm-side compliance (rad/(N m)) gravity deflects the joint by, its std
COMPLIANCE_KEYS = ("compliance", "compliance_sigma")


def builtin_robots() -> list[str]:
    """Names of the robot models shipped with graphcal."""
    root = resources.files("graphcal.robot.builtin")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def looks_like_path(spec: str) -> bool:
    """Whether a robot spec names a file (``arm.toml``, ``arm.urdf``, ``./arm``, ``dir/arm``) rather than a
    built-in robot."""
    return spec.endswith((".toml", ".urdf")) or "/" in spec or "\\" in spec or spec.startswith(".")


def has_urdf_suffix(spec: str | Path) -> bool:
    """Whether a robot spec names a URDF file (``*.urdf``)."""
    return str(spec).lower().endswith(".urdf")


def load_robot(spec: str | Path, base_dir: Path | str | None = None, *, tip: str | None = None,
               base: str | None = None, inertials: str | Path | None = None) -> RobotModel:
    """Load a robot model by built-in name (``"irb140"``), robot TOML path or URDF path.

    Relative paths are resolved against ``base_dir`` (default: the current
    directory). A URDF needs the ``tip`` link (the ball) and takes the chain
    from ``base`` (default: its root link); ``inertials`` (a built-in name,
    robot TOML or URDF) gives it its link masses by link name
    (``graphcal.robot.files.load_inertials``). Raises :class:`ModelError` for
    unknown names, missing or malformed files.
    """
    if (tip is not None or base is not None) and not has_urdf_suffix(spec):
        raise ModelError(f"robot '{spec}': tip and base links are for a URDF robot (a path ending in .urdf)")
    if inertials is not None and not has_urdf_suffix(spec):
        raise ModelError(f"robot '{spec}': {param('inertials')} by link name are for a URDF robot (a path ending "
                         "in .urdf); give a robot file its own mass and com per [[joint]]")
    if isinstance(spec, str) and not looks_like_path(spec):
        names = builtin_robots()
        if spec.lower() in names:
            text = resources.files("graphcal.robot.builtin").joinpath(f"{spec.lower()}.toml").read_text()
            return robot_from_toml_text(text, f"<built-in {spec.lower()}>")
        raise ModelError(
            f"unknown robot '{spec}': built-in models are {', '.join(names)}; "
            "or give the path to a robot TOML file"
        )
    path = Path(spec)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if not path.is_file():
        raise ModelError(f"{path}: robot model file not found")
    if has_urdf_suffix(path):
        if tip is None:
            links = ", ".join(link.name for link in parse(path).links)
            raise ModelError(f"{path}: a URDF robot needs its tip link (tip = \"...\" in experiment.toml, "
                             f"{param('tip')}): the link of the ball centre (links: {links})")
        if inertials is None:
            return check_dimensions(robot_from_urdf(path, tip, base), str(path))
        given = load_inertials(inertials, base_dir)
        try:
            model = robot_from_urdf(path, tip, base, given.masses, given.compliance)
        except ModelError as exc:
            raise ModelError(f"{exc} (inertials from {given.spec})") from None
        return check_dimensions(model, str(path))
    return robot_from_toml_text(read_text(path, ModelError), str(path))


def toml_tables(text: str, origin: str) -> dict[str, Any]:
    """The tables of a robot or positioner file's TOML text; ``origin`` names the file in a
    :class:`~graphcal.errors.ModelError`."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{origin}: TOML syntax error: {exc}") from None
    except ValueError:  # tomllib's int() of more than 4300 digits
        raise ModelError(f"{origin}: an integer too long to read (more than 4300 digits)") from None


def robot_from_toml_text(text: str, origin: str) -> RobotModel:
    """Parse robot TOML text; ``origin`` names the file in error messages."""
    return check_dimensions(robot_from_dict(toml_tables(text, origin), origin), origin)


def _angle(joint: Mapping[str, Any], key: str, origin: str, index: int) -> float:
    """A joint angle given in rad as ``key`` or in degrees as ``key_deg``."""
    if key in joint and f"{key}_deg" in joint:
        raise ModelError(f"{origin}: joint {index + 1} gives both '{key}' and '{key}_deg'")
    if f"{key}_deg" in joint:
        return math.radians(_number(joint[f"{key}_deg"], f"{origin}: joint {index + 1} '{key}_deg'"))
    return _number(joint.get(key, 0.0), f"{origin}: joint {index + 1} '{key}'")


def _number(value: Any, what: str) -> float:
    """``value`` as a finite float; ``what`` locates it in the error message."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"{what} must be a number, got {_shown(value)}")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond a float's range
        raise ModelError(f"{what} must be a finite number, got an integer of {len(str(abs(value)))} digits") from None
    if not math.isfinite(value):
        raise ModelError(f"{what} must be finite, got {value}")
    return value


def _shown(value: Any) -> str:
    """A TOML value as a message quotes it: its repr, cut at 40 characters (a message stays short)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:30]}...({len(text)} characters)"


def _joint_tables(joints: Any, origin: str) -> list[Mapping[str, Any]]:
    """The ``[[joint]]`` tables: a non-empty list of tables."""
    if not isinstance(joints, list) or not joints:
        raise ModelError(f"{origin}: no [[joint]] tables: a robot needs at least one joint")
    for i, joint in enumerate(joints):
        if not isinstance(joint, dict):
            raise ModelError(f"{origin}: joint {i + 1} must be a [[joint]] table, got {_shown(joint)}")
    return joints


def _fixed_default(data: Mapping[str, Any], origin: str, key: str = "default_fixed") -> tuple[str, ...] | None:
    value = data.get(key)
    if value is None:
        return None
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ModelError(f"{origin}: '{key}' must be a list of parameter names")
    if data.get("convention") != "urdf":  # a URDF chain's names are checked against its joints
        for name in value:
            parse_parameter_name(name)
    return tuple(value)


def _vector(joint: Mapping[str, Any], key: str, origin: str, index: int, default=None) -> tuple[float, ...]:
    """A joint's 3-vector ``key`` (or ``key_deg``, converted to rad)."""
    deg = f"{key}_deg" in joint
    value = joint.get(f"{key}_deg" if deg else key, default)
    where = f"joint {index + 1} '{key}'" if index >= 0 else f"'{key}'"
    if not isinstance(value, list) or len(value) != 3:
        raise ModelError(f"{origin}: {where} must be a list of 3 numbers, got {_shown(value)}")
    out = tuple(_number(v, f"{origin}: {where}") for v in value)
    return tuple(math.radians(v) for v in out) if deg else out


def _radii(data: Mapping[str, Any], joints: list, origin: str) -> dict[str, Any]:
    """The collision capsules' ``link_radius`` (per joint, all or none) and ``base_radius`` (m)."""
    given = [i for i, joint in enumerate(joints) if "link_radius" in joint]
    if given and len(given) != len(joints):
        raise ModelError(f"{origin}: 'link_radius' is given for {len(given)} of {len(joints)} joints; give all or none")
    radii = tuple(_number(j["link_radius"], f"{origin}: joint {i + 1} 'link_radius'") for i, j in enumerate(joints)
                  ) if given else None
    base = _number(data["base_radius"], f"{origin}: 'base_radius'") if "base_radius" in data else None
    return {"link_radius": radii, "base_radius": base}


def _mass(joint: Mapping[str, Any], origin: str, i: int) -> tuple[float, tuple[float, float, float]]:
    """A joint table's link ``mass`` (kg) and centre of mass ``com`` (m, link frame; default the origin)."""
    c = joint.get("com", [0.0, 0.0, 0.0])
    if not isinstance(c, list) or len(c) != 3:
        raise ModelError(f"{origin}: joint {i + 1} 'com' must be [x, y, z] in m (link frame)")
    return (_number(joint["mass"], f"{origin}: joint {i + 1} 'mass'"),
            tuple(_number(v, f"{origin}: joint {i + 1} 'com'") for v in c))


def _urdf_chain_from_dict(data: Mapping[str, Any], joints: list, origin: str) -> RobotModel:
    """A robot TOML with ``convention = "urdf"``: per ``[[joint]]`` a ``name``, ``type`` (revolute or
    prismatic), ``xyz`` (m), ``rpy`` (rad; or ``rpy_deg``), ``axis`` and ``limits`` (or ``limits_deg``)."""
    cols: dict[str, list[Any]] = {k: [] for k in ("name", "type", "origin", "axis", "lower", "upper")}
    for i, joint in enumerate(joints):
        if not isinstance(joint.get("name"), str):
            raise ModelError(f"{origin}: joint {i + 1} needs a 'name' (a URDF chain's parameters are named after it)")
        cols["name"].append(joint["name"])
        cols["type"].append(joint.get("type", "revolute"))
        cols["origin"].append(_vector(joint, "xyz", origin, i, [0.0, 0.0, 0.0])
                              + _vector(joint, "rpy", origin, i, [0.0, 0.0, 0.0]))
        cols["axis"].append(_vector(joint, "axis", origin, i, [0.0, 0.0, 1.0]))
        lo, hi = _limits(joint, origin, i, continuous=True)
        cols["lower"].append(lo)
        cols["upper"].append(hi)
        for key in ("gear_ratio", "spring_constant", *COMPLIANCE_KEYS):
            if key in joint:
                cols.setdefault(key, []).append(_number(joint[key], f"{origin}: joint {i + 1} '{key}'"))
        if "mass" in joint:
            m, c = _mass(joint, origin, i)
            cols.setdefault("mass", []).append(m)
            cols.setdefault("com", []).append(c)
    per_joint = {}
    for key in ("gear_ratio", "spring_constant", "mass", "com", *COMPLIANCE_KEYS):
        if key in cols and len(cols[key]) != len(joints):
            raise ModelError(f"{origin}: '{key}' is given for {len(cols[key])} of {len(joints)} joints; "
                             "give all or none")
        per_joint[key] = tuple(cols[key]) if key in cols else None
    tool = data.get("tool", [0.0, 0.0, 0.0])
    if not isinstance(tool, list) or len(tool) != 3:
        raise ModelError(f"{origin}: 'tool' must be a list of 3 numbers in m")
    urdf_file = str(data.get("urdf", ""))
    if urdf_file and not Path(urdf_file).is_absolute() and not origin.startswith("<"):  # beside the TOML file
        urdf_file = str((Path(origin).parent / urdf_file).resolve())
    urdf = (urdf_file, str(data.get("base", "")), str(data.get("tip", "")))
    try:
        model = RobotModel(
            name=str(data.get("name", Path(origin).stem)), a=(), alpha=(), d=(), theta=(),
            lower=tuple(cols["lower"]), upper=tuple(cols["upper"]), joint_names=tuple(cols["name"]),
            joint_type=tuple(cols["type"]), axis=tuple(cols["axis"]), origin=tuple(cols["origin"]),
            tool=tuple(_number(v, f"{origin}: 'tool'") for v in tool),
            tip_rpy=_vector(data, "tip_rpy", origin, -1, [0.0, 0.0, 0.0]),
            urdf=urdf if any(urdf) else None, payload=_number(data.get("payload", 0.0), f"{origin}: 'payload'"),
            fixed_default=_fixed_default(data, origin),
            free_if_identified=_fixed_default(data, origin, "free_if_identified") or (), **per_joint,
            **_radii(data, joints, origin),
            description=str(data.get("description", "")), source=str(data.get("source", "")), path=origin,
        )
        for names in (model.fixed_default or (), model.free_if_identified):
            model.check_names(names)
        return model
    except ModelError as exc:
        raise ModelError(f"{origin}: {exc}") from None


def _limit(value: Any, what: str, continuous: bool) -> float:
    """A limit: finite, or +/- inf for a URDF chain's continuous joint (TOML ``inf``)."""
    if continuous and isinstance(value, float) and math.isinf(value):
        return value
    return _number(value, what)


def _limits(joint: Mapping[str, Any], origin: str, i: int, continuous: bool = False) -> tuple[float, float]:
    """A joint's ``limits`` (rad or m) or ``limits_deg``, as (lower, upper); ``continuous`` allows +/- inf."""
    key = "limits_deg" if "limits_deg" in joint else "limits"
    if key not in joint:
        raise ModelError(f"{origin}: joint {i + 1} has no 'limits' (rad) or 'limits_deg'")
    given = joint[key]
    if not isinstance(given, list) or len(given) != 2:
        raise ModelError(f"{origin}: joint {i + 1} '{key}' must be [lower, upper], got {_shown(given)}")
    lim = [_limit(v, f"{origin}: joint {i + 1} '{key}'", continuous) for v in given]
    if key == "limits_deg":
        lim = [math.radians(v) for v in lim]
    return lim[0], lim[1]


def robot_from_dict(data: Mapping[str, Any], origin: str) -> RobotModel:
    """Build a :class:`RobotModel` from parsed robot-TOML data."""
    joints = _joint_tables(data.get("joint"), origin)
    default_conv = data.get("convention", "dh")
    if default_conv == "urdf":
        return _urdf_chain_from_dict(data, joints, origin)
    cols: dict[str, list[Any]] = {
        k: []
        for k in ("a", "alpha", "d", "theta", "beta", "has_beta", "lower", "upper", "convention")
    }
    gear: list[float] = []
    spring: list[float] = []
    compliance: dict[str, list[float]] = {key: [] for key in COMPLIANCE_KEYS}
    mass: list[float] = []
    com: list[tuple[float, ...]] = []
    for i, joint in enumerate(joints):
        cols["a"].append(_number(joint.get("a", 0.0), f"{origin}: joint {i + 1} 'a'"))
        cols["d"].append(_number(joint.get("d", 0.0), f"{origin}: joint {i + 1} 'd'"))
        cols["alpha"].append(_angle(joint, "alpha", origin, i))
        cols["theta"].append(_angle(joint, "theta", origin, i))
        has_beta = "beta" in joint or "beta_deg" in joint
        cols["has_beta"].append(has_beta)
        cols["beta"].append(_angle(joint, "beta", origin, i))
        cols["convention"].append(joint.get("convention", default_conv))
        lo, hi = _limits(joint, origin, i)
        cols["lower"].append(lo)
        cols["upper"].append(hi)
        if "gear_ratio" in joint:
            gear.append(_number(joint["gear_ratio"], f"{origin}: joint {i + 1} 'gear_ratio'"))
        if "spring_constant" in joint:
            spring.append(_number(joint["spring_constant"], f"{origin}: joint {i + 1} 'spring_constant'"))
        if "mass" in joint:
            m, c = _mass(joint, origin, i)
            mass.append(m)
            com.append(c)
        for key in COMPLIANCE_KEYS:
            if key in joint:
                compliance[key].append(_number(joint[key], f"{origin}: joint {i + 1} '{key}'"))
    n = len(joints)
    for key, vals in (("gear_ratio", gear), ("spring_constant", spring), ("mass", mass), *compliance.items()):
        if vals and len(vals) != n:
            raise ModelError(f"{origin}: '{key}' is given for {len(vals)} of {n} joints; give all or none")
    tool = data.get("tool", [0.0, 0.0, 0.0])
    if not isinstance(tool, list) or len(tool) != 3:
        raise ModelError(f"{origin}: 'tool' must be a list of 3 numbers in m")
    try:
        return RobotModel(
            name=str(data.get("name", Path(origin).stem)),
            a=tuple(cols["a"]),
            alpha=tuple(cols["alpha"]),
            d=tuple(cols["d"]),
            theta=tuple(cols["theta"]),
            lower=tuple(cols["lower"]),
            upper=tuple(cols["upper"]),
            convention=tuple(cols["convention"]),
            beta=tuple(cols["beta"]),
            has_beta=tuple(cols["has_beta"]),
            tool=tuple(_number(v, f"{origin}: 'tool'") for v in tool),
            gear_ratio=tuple(gear) if gear else None,
            spring_constant=tuple(spring) if spring else None,
            mass=tuple(mass) if mass else None,
            com=tuple(com) if com else None,
            **{key: tuple(vals) if vals else None for key, vals in compliance.items()},
            payload=_number(data.get("payload", 0.0), f"{origin}: 'payload'"),
            fixed_default=_fixed_default(data, origin),
            free_if_identified=_fixed_default(data, origin, "free_if_identified") or (),
            **_radii(data, joints, origin),
            description=str(data.get("description", "")),
            source=str(data.get("source", "")),
            path=origin,
        )
    except ModelError as exc:
        raise ModelError(f"{origin}: {exc}") from None




# ------------------------------------------------------------------ inertials by link name
# A URDF without <inertial> elements (the MUKCa iiwa 14) takes its link masses and centres of mass from a
# built-in robot or a robot TOML whose [[joint]] tables name their ``link`` (the mass and ``com`` of everything
# that moves with that link, in its frame), or from a URDF's own <inertial> elements. Links are matched by
# name; two links of one name are taken to have the same frame.
class Inertials:
    """Link masses (kg) and centres of mass (m, link frame) by link name, with compliance priors where given."""

    def __init__(self, spec: str, masses: dict, compliance: dict) -> None:
        self.spec, self.masses, self.compliance = spec, masses, compliance


def load_inertials(spec: str | Path, base_dir: Path | str | None = None) -> Inertials:
    """The inertials of ``spec``: a built-in robot's name, a robot TOML or a URDF (relative to ``base_dir``)."""
    text, origin = None, str(spec)
    if isinstance(spec, str) and not looks_like_path(spec):
        if spec.lower() not in builtin_robots():
            raise ModelError(f"inertials '{spec}': not a built-in robot ({', '.join(builtin_robots())}) "
                             "nor a robot TOML or URDF path")
        text = resources.files("graphcal.robot.builtin").joinpath(f"{spec.lower()}.toml").read_text()
        origin = f"<built-in {spec.lower()}>"
    else:
        path = Path(spec)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.is_file():
            raise ModelError(f"{path}: inertials file not found")
        if has_urdf_suffix(path):
            masses = link_masses(parse(path))
            if not masses:
                raise ModelError(f"{path}: no link has an <inertial> with a mass: no inertials to take")
            return Inertials(str(spec), masses, {})
        text, origin = read_text(path, ModelError), str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{origin}: TOML syntax error: {exc}") from None
    model = robot_from_dict(data, origin)
    joints = data.get("joint", [])
    names = [j.get("link") for j in joints]
    if model.mass is None or model.com is None or not all(isinstance(n, str) and n for n in names):
        raise ModelError(f"{origin}: gives no link masses by link name (each [[joint]] needs link, mass and com)")
    masses = {name: (m, c) for name, m, c in zip(names, model.mass, model.com, strict=True)}
    compliance = {}
    if model.compliance is not None and model.compliance_sigma is not None:
        compliance = {name: (c, sd) for name, c, sd in zip(names, model.compliance, model.compliance_sigma,
                                                           strict=True)}
    return Inertials(str(spec), masses, compliance)
