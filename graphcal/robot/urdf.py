"""Robots from a URDF: the serial chain from a base link to a tip link.

Parsed with ``urdf_parser_py`` (the ROS project's URDF parser; it needs only
lxml and PyYAML, no mesh library). The chain from ``base`` (default: the
root link) to ``tip`` keeps its movable joints (revolute, continuous,
prismatic) with their ``origin`` (xyz, rpy), ``axis`` and ``limit``; each
fixed joint is folded into the origin of the next movable joint, and the
fixed joints after the last one into the tip offset. A URDF origin is
``Trans(xyz) Rot_z(yaw) Rot_y(pitch) Rot_x(roll)``; a revolute joint then
rotates by ``q`` about its axis, a prismatic one translates by ``q`` along it.
"""

from __future__ import annotations

import math
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence
from xml.etree import ElementTree

import numpy as np

from graphcal.errors import ModelError
from graphcal.io import read_text
from graphcal.lazy import urdf_parser, urdf_xml_reflection
from graphcal.robot.kinematics import tool_positions
from graphcal.robot.model import MAX_JOINTS, RobotModel

#: URDF joint types in a chain: movable ones, and fixed (folded into the next transform).
MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfJoint:
    """A movable joint of the chain.

    ``xyz`` (m) and ``rpy`` (rad) place its frame in the previous movable joint's frame (fixed joints
    between them folded in); ``axis`` is a unit vector in its own frame; ``lower``/``upper`` its limits
    (rad or m; +/- inf for a continuous joint).
    """

    name: str
    kind: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float


@dataclass(frozen=True)
class UrdfChain:
    """The serial chain of a URDF from ``base`` to ``tip``: movable joints and the tip's fixed offset."""

    name: str
    path: str
    base: str
    tip: str
    joints: tuple[UrdfJoint, ...]
    tip_xyz: tuple[float, float, float]
    tip_rpy: tuple[float, float, float]
    #: per movable joint the mass (kg) its child link carries, with every link fixed to it (and any branch off the
    #: chain, at its joints' zero), and their centre of mass (m) in the child link's frame; None: no <inertial>
    mass: tuple[float, ...] | None = None
    com: tuple[tuple[float, float, float], ...] | None = None

    @property
    def n_joints(self) -> int:
        return len(self.joints)


def rpy_matrix(rpy) -> np.ndarray:
    """``Rot_z(yaw) Rot_y(pitch) Rot_x(roll)`` (3, 3), the URDF convention (fixed axes x, y, z)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_rpy(rot: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (rad) of a rotation (3, 3): the inverse of :func:`rpy_matrix`, pitch in
    [-pi/2, pi/2].

    Roll from the last row; yaw and pitch then from the entries of size one that roll leaves (the rotation
    ``R Rot_x(-roll) = Rot_z(yaw) Rot_y(pitch)``), so near gimbal lock, where roll and yaw are only defined
    together, the angles still compose back to ``rot`` to rounding. At the lock itself (``R[2, 1] = R[2, 2] = 0``)
    roll is 0 and the whole turn about z is yaw.
    """
    r = np.asarray(rot, dtype=float)
    roll = math.atan2(r[2, 1], r[2, 2])
    cr, sr = math.cos(roll), math.sin(roll)
    yaw = math.atan2(sr * r[0, 2] - cr * r[0, 1], cr * r[1, 1] - sr * r[1, 2])
    pitch = math.atan2(-r[2, 0], math.cos(yaw) * r[0, 0] + math.sin(yaw) * r[1, 0])
    return roll, pitch, yaw


def transform(xyz, rpy) -> np.ndarray:
    """The homogeneous transform ``Trans(xyz) Rot(rpy)`` (4, 4)."""
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(rpy)
    out[:3, 3] = xyz
    return out


def _xyz_rpy(origin) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    if origin is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    xyz = tuple(float(v) for v in (origin.xyz or (0.0, 0.0, 0.0)))
    rpy = tuple(float(v) for v in (origin.rpy or (0.0, 0.0, 0.0)))
    return xyz, rpy  # type: ignore[return-value]


def parse(path: Path | str):
    """The parsed URDF (``urdf_parser_py.urdf.Robot``), its parser's complaints kept out of the terminal."""
    path = Path(path)
    text = read_text(path, ModelError)
    _check_elements(text, path)
    previous = urdf_xml_reflection.core.on_error
    urdf_xml_reflection.core.on_error = lambda message: None  # unknown tags (gazebo, transmission): noise here
    try:
        return urdf_parser.URDF.from_xml_string(text.encode())
    except Exception as exc:  # lxml's XMLSyntaxError, the parser's own AssertionError/KeyError
        said = " ".join(str(exc).split())  # the parser's messages run over several lines
        raise ModelError(f"{path}: not a URDF the parser reads ({type(exc).__name__}: {said})") from None
    finally:
        urdf_xml_reflection.core.on_error = previous


def _check_elements(text: str, path: Path) -> None:
    """The faults the parser reports without naming the element: XML that is not well formed (line and
    column), a ``<joint>`` without name or type, an ``<origin>`` or ``<axis>`` that is not 3 numbers."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        line, column = exc.position
        raise ModelError(f"{path}: not well-formed XML at line {line}, column {column + 1}") from None
    for joint in root.findall("joint"):
        name = joint.get("name")
        if not name or not joint.get("type"):
            raise ModelError(f"{path}: a <joint{f' name={name!r}' if name else ''}> needs a name and a type")
        for element, key in (("origin", "xyz"), ("origin", "rpy"), ("axis", "xyz")):
            child = joint.find(element)
            value = None if child is None else child.get(key)
            if value is None:
                continue
            try:
                ok = len([float(v) for v in value.split()]) == 3
            except ValueError:
                ok = False
            if not ok:
                raise ModelError(f"{path}: joint '{name}': <{element} {key}=\"{value}\"> must be 3 numbers")


def _segments(robot, base: str, tip: str) -> tuple[list[tuple[tuple[str, ...], str]], tuple[str, ...]]:
    """The chain ``base`` -> ``tip`` as ``[(fixed joints before it, movable joint)]`` and the fixed joints
    after the last movable one (names, in chain order)."""
    segments, fixed = [], []
    for name in robot.get_chain(base, tip, links=False):
        if robot.joint_map[name].type == "fixed":
            fixed.append(name)
        else:
            segments.append((tuple(fixed), name))
            fixed = []
    return segments, tuple(fixed)


def _composed(robot, names: Sequence[str]) -> np.ndarray:
    """The product (4, 4) of the named joints' origins."""
    out = np.eye(4)
    for name in names:
        out = out @ transform(*_xyz_rpy(robot.joint_map[name].origin))
    return out


def load_urdf(path: str | Path, tip: str, base: str | None = None, inertials: LinkMasses | None = None) -> UrdfChain:
    """The chain of the URDF at ``path`` from ``base`` (default: the root link) to the link ``tip``.

    ``inertials`` (masses by link name) replace the file's ``<inertial>`` elements; a chain joint whose link
    they do not name is refused, the names listed. Raises :class:`~graphcal.errors.ModelError` naming the file for a tip
    or base that is not a link, a tip not below the base (with the links that
    are), a ``mimic`` joint or a floating/planar joint in the chain.
    """
    path = Path(path)
    robot = parse(path)
    links = [link.name for link in robot.links]
    parents: dict[str, list[str]] = {}
    for joint in robot.joints:
        parents.setdefault(joint.child, []).append(joint.name)
    for link, joints in parents.items():
        if len(joints) > 1:
            raise ModelError(f"{path}: link '{link}' is the child of joints {', '.join(joints)}: a closed chain; "
                             "a URDF must be a tree")
    try:
        root = robot.get_root()
    except AssertionError as exc:
        raise ModelError(f"{path}: the links do not form one tree ({exc})") from None
    base = root if base is None else base
    for what, name in (("base", base), ("tip", tip)):
        if name not in links:
            raise ModelError(f"{path}: {what} link '{name}' is not a link of this URDF (links: {', '.join(links)})")
    below = _links_below(robot, base)
    if tip not in below or tip == base:
        raise ModelError(f"{path}: tip link '{tip}' is not below the base link '{base}' "
                         f"(links below it: {', '.join(n for n in below if n != base) or 'none'})")
    segments, after = _segments(robot, base, tip)
    if len(segments) > MAX_JOINTS:
        raise ModelError(f"{path}: the chain {base} -> {tip} has {len(segments)} movable joints; graphcal calibrates "
                         f"chains of at most {MAX_JOINTS} (an arm, with a track or a positioner): give the arm's own "
                         "base and tip links")
    joints = [_chain_joint(path, robot, fixed, name, base, tip) for fixed, name in segments]
    if not joints:
        raise ModelError(f"{path}: the chain {base} -> {tip} has no movable joint")
    tip_frame = _composed(robot, after)
    if inertials is not None:
        missing = [robot.joint_map[name].child for _, name in segments
                   if robot.joint_map[name].child not in inertials]
        if missing:
            raise ModelError(f"{path}: the inertials given have no link named {', '.join(missing)} "
                             f"(they name {', '.join(inertials) or 'none'})")
    mass, com = _inertials(robot, [name for _, name in segments], inertials)
    return UrdfChain(name=robot.name or path.stem, path=str(path), base=base, tip=tip, joints=tuple(joints),
                     tip_xyz=tuple(float(v) for v in tip_frame[:3, 3]), tip_rpy=matrix_rpy(tip_frame[:3, :3]),
                     mass=mass, com=com)


def _chain_joint(path: Path, robot, fixed: tuple[str, ...], name: str, base: str, tip: str) -> UrdfJoint:
    """The movable joint ``name`` of the chain, checked, with the fixed joints ``fixed`` before it folded
    into its origin."""
    joint = robot.joint_map[name]
    xyz, rpy = _xyz_rpy(joint.origin)
    if joint.type not in MOVABLE:
        raise ModelError(f"{path}: joint '{name}' is {joint.type}; a chain joint must be revolute, continuous, "
                         "prismatic or fixed")
    if joint.mimic is not None:
        raise ModelError(f"{path}: joint '{name}' mimics '{joint.mimic.joint}'; mimic joints in the chain "
                         f"{base} -> {tip} are not supported")
    axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
    if axis.shape != (3,) or not np.all(np.isfinite(axis)) or abs(np.linalg.norm(axis) - 1.0) > 1e-6:
        raise ModelError(f"{path}: joint '{name}': <axis xyz=\"{' '.join(f'{v:g}' for v in axis.ravel())}\"> "
                         "is not a unit vector")
    axis = axis / np.linalg.norm(axis)
    if joint.type == "continuous":
        lower, upper = -math.inf, math.inf
    elif joint.limit is None or joint.limit.lower is None or joint.limit.upper is None:
        raise ModelError(f"{path}: joint '{name}' is {joint.type} but has no <limit lower=... upper=...>: "
                         "graphcal takes the joint limits from the URDF")
    else:
        lower, upper = float(joint.limit.lower), float(joint.limit.upper)
        if not lower < upper:
            raise ModelError(f"{path}: joint '{name}': <limit lower=\"{lower:g}\" upper=\"{upper:g}\"> "
                             "is not increasing")
    if fixed:  # the fixed joints before it, folded into its origin
        origin = _composed(robot, fixed) @ transform(xyz, rpy)
        xyz, rpy = tuple(float(v) for v in origin[:3, 3]), matrix_rpy(origin[:3, :3])
    return UrdfJoint(name=name, kind="prismatic" if joint.type == "prismatic" else "revolute",
                     xyz=xyz, rpy=rpy, axis=tuple(float(v) for v in axis), lower=lower, upper=upper)


#: link name -> (mass kg, centre of mass m in the link's frame): inertials given by link name
LinkMasses = Mapping[str, tuple[float, tuple[float, float, float]]]


def link_masses(robot) -> dict[str, tuple[float, tuple[float, float, float]]]:
    """Every link of a parsed URDF with an ``<inertial>`` of positive mass: name -> (mass kg, centre m)."""
    out = {}
    for link in robot.links:
        inertial = link.inertial
        if inertial is not None and inertial.mass:
            centre = (0.0, 0.0, 0.0) if inertial.origin is None else tuple(float(v) for v in inertial.origin.xyz)
            out[link.name] = (float(inertial.mass), centre)
    return out


def _inertials(robot, chain: Sequence[str], given: LinkMasses | None = None
               ) -> tuple[tuple[float, ...] | None, tuple[tuple[float, float, float], ...] | None]:
    """Per movable joint of ``chain`` (names) the mass (kg) and centre of mass (m, in its child link's frame) of
    everything that moves with that link and not with the next chain joint: the link's own ``<inertial>``, every
    link fixed below it, and any branch off the chain (a gripper's fingers) at its joints' zero. A link without
    an ``<inertial>`` weighs nothing; (None, None) when no link of the chain has one. ``given``: the masses by
    link name to use instead of the file's ``<inertial>`` elements."""
    masses, coms, found = [], [], False
    stop = set(chain)
    own = link_masses(robot) if given is None else given
    for name in chain:
        total, moment = 0.0, np.zeros(3)
        stack = [(robot.joint_map[name].child, np.eye(4))]
        while stack:
            link, frame = stack.pop()
            if link in own:
                found = True
                mass, centre = own[link]
                total += float(mass)
                moment += float(mass) * (frame[:3, :3] @ np.asarray(centre, dtype=float) + frame[:3, 3])
            for joint, child in robot.child_map.get(link, []):
                if joint not in stop:
                    stack.append((child, frame @ transform(*_xyz_rpy(robot.joint_map[joint].origin))))
        masses.append(total)
        coms.append(tuple(float(v) for v in (moment / total if total > 0 else np.zeros(3))))
    return (tuple(masses), tuple(coms)) if found else (None, None)


def _links_below(robot, base: str) -> list[str]:
    """``base`` and every link below it, depth first."""
    out, stack = [], [base]
    while stack:
        link = stack.pop()
        out.append(link)
        stack.extend(child for _, child in reversed(robot.child_map.get(link, [])))
    return out


def robot_from_urdf(path: str | Path, tip: str, base: str | None = None, inertials: LinkMasses | None = None,
                    compliance: Mapping[str, tuple[float, float]] | None = None) -> RobotModel:
    """The chain ``base`` -> ``tip`` of a URDF as a :class:`RobotModel` in the ``"urdf"`` convention.

    Its parameters are each joint's origin (``<joint>_x .. <joint>_yaw``,
    fixed joints before it folded in) and the tool point: the tip link's
    origin in the last joint's frame (``tool_x/_y/_z``, m). Joint limits come
    from the URDF (rad, or m for a prismatic joint; +/- inf for a continuous one). ``inertials`` replace the
    file's link masses (:func:`load_urdf`); ``compliance`` (link name -> (compliance rad/(N m), its std)) gives
    the joints' compliance prior when it names every chain joint's link.
    """
    chain = load_urdf(path, tip, base, inertials)
    path = str(Path(path).resolve())
    links = [parse(path).joint_map[j.name].child for j in chain.joints] if compliance else []
    prior = [compliance[link] for link in links if link in compliance] if compliance else []
    if len(prior) != len(chain.joints):
        prior = []
    try:
        return RobotModel(
            name=chain.name, a=(), alpha=(), d=(), theta=(),
            lower=tuple(j.lower for j in chain.joints), upper=tuple(j.upper for j in chain.joints),
            joint_names=tuple(j.name for j in chain.joints), joint_type=tuple(j.kind for j in chain.joints),
            axis=tuple(j.axis for j in chain.joints), origin=tuple(j.xyz + j.rpy for j in chain.joints),
            tool=chain.tip_xyz, tip_rpy=chain.tip_rpy, urdf=(path, chain.base, chain.tip), mass=chain.mass,
            com=chain.com, compliance=tuple(c for c, _ in prior) or None,
            compliance_sigma=tuple(sd for _, sd in prior) or None,
            description=f"URDF chain {chain.base} -> {chain.tip}", source=path, path=path,
        )
    except ModelError as exc:
        raise ModelError(f"{path}: {exc}") from None


# ------------------------------------------------------------------ writing back
def _number_text(value: float) -> str:
    return repr(float(value)) if value != 0.0 else "0"


def _same(token: str, value: float) -> bool:
    try:
        return math.isclose(float(token), float(value), rel_tol=1e-14, abs_tol=1e-15)  # round-off of the folding
    except ValueError:
        return False


def _origin_attributes(xyz, rpy) -> str:
    return (f'xyz="{" ".join(_number_text(v) for v in xyz)}" '
            f'rpy="{" ".join(_number_text(v) for v in rpy)}"')


def _without_comments(text: str) -> str:
    """``text`` with every ``<!-- ... -->`` blanked out (same length: offsets into it are offsets into ``text``)."""
    return re.sub(r"<!--.*?-->", lambda m: " " * len(m.group(0)), text, flags=re.S)


def _joint_span(text: str, name: str, path: str) -> tuple[int, int]:
    """Start and end offsets of the ``<joint name="NAME" ...>...</joint>`` element in the URDF text
    (comments do not count)."""
    found = [m for m in re.finditer(r"<joint\b[^>]*>.*?</joint\s*>", _without_comments(text), flags=re.S)
             if re.search(r"""\bname\s*=\s*(["'])""" + re.escape(name) + r"\1", m.group(0).split(">", 1)[0])
             and re.search(r"\btype\s*=", m.group(0).split(">", 1)[0])]  # not a <transmission>'s <joint>
    if len(found) != 1:
        raise ModelError(f"{path}: cannot find the element <joint name=\"{name}\"> to write its origin")
    return found[0].start(), found[0].end()


def _set_origin(text: str, joint: str, xyz, rpy, path: str) -> str:
    """``text`` with the ``<origin>`` of ``<joint name=joint>`` set to ``xyz rpy`` (inserted when absent)."""
    start, end = _joint_span(text, joint, path)
    element = text[start:end]
    origin = re.search(r"<origin\b[^>]*?/?>", _without_comments(element))
    if origin is None:
        head = element.index(">") + 1
        element = element[:head] + f"<origin {_origin_attributes(xyz, rpy)}/>" + element[head:]
        return text[:start] + element + text[end:]
    tag = origin.group(0)
    for key, values in (("xyz", xyz), ("rpy", rpy)):  # in place: the other attributes and their order stay
        found = re.search(r"""\b""" + key + r"""\s*=\s*(["'])([^"']*)\1""", tag)
        tokens = found.group(2).split() if found else []
        if len(tokens) != 3:
            tokens = ["0"] * 3
        # a number that did not change keeps its text
        value = " ".join(old if _same(old, v) else _number_text(v) for old, v in zip(tokens, values, strict=True))
        if found:
            tag = tag[:found.start()] + f'{key}="{value}"' + tag[found.end():]
        else:
            cut = len(tag) - (2 if tag.endswith("/>") else 1)
            tag = tag[:cut].rstrip() + f' {key}="{value}"' + tag[cut:]
    element = element[:origin.start()] + tag + element[origin.end():]
    return text[:start] + element + text[end:]


def calibrated_urdf(model: RobotModel) -> str:
    """The text of ``model``'s URDF with each changed joint origin and the tip written back.

    Only the ``<origin>`` elements change: of each movable joint whose
    origin differs from the file's (the fixed joints folded into it keep
    theirs, the movable joint takes the difference), and of the last fixed
    joint before the tip when the tool point moved. Links, inertials,
    meshes, limits, comments and the order of everything stay as they are,
    so a ``diff`` shows the calibration alone. Reloaded, the file gives
    ``model``'s forward kinematics.
    """
    source = model.chain.urdf_source
    if source is None:
        raise ModelError(f"robot '{model.name}' was not read from a URDF: no URDF to write back")
    path, base, tip = source
    if not Path(path).is_file():
        raise ModelError(f"{path}: the URDF robot '{model.name}' was read from is not there any more")
    text = read_text(path, ModelError)
    robot = parse(path)
    nominal = robot_from_urdf(path, tip, base)
    segments, after = _segments(robot, base, tip)
    for (fixed, name), new, old in zip(segments, model.origin, nominal.origin, strict=True):
        if new != old and not fixed:  # the parameters are the file's own xyz and rpy
            text = _set_origin(text, name, new[:3], new[3:], path)
        elif new != old:  # the movable joint's own origin: (folded fixed joints)^-1 (calibrated origin)
            own = np.linalg.inv(_composed(robot, fixed)) @ transform(new[:3], new[3:])
            text = _set_origin(text, name, own[:3, 3], matrix_rpy(own[:3, :3]), path)
    if tuple(model.tool) != tuple(nominal.tool):
        if not after:
            raise ModelError(f"{path}: the tip link '{tip}' is the child of the last movable joint: a moved tool "
                             "point has no fixed joint to go into (add a fixed joint to a ball link)")
        before = _composed(robot, after[:-1])
        last = robot.joint_map[after[-1]]
        xyz, rpy = _xyz_rpy(last.origin)
        local = before[:3, :3].T @ (np.asarray(model.tool) - before[:3, 3])
        text = _set_origin(text, last.name, local, rpy, path)
    _check_written(text, model, path)
    return text


def _check_written(text: str, model: RobotModel, path: str) -> None:
    """Refuse a written URDF whose chain is not ``model``'s: the ball 1e-9 m apart or more at random joints."""
    with tempfile.TemporaryDirectory() as tmp:
        written = Path(tmp) / Path(path).name
        written.write_text(text)
        back = robot_from_urdf(written, model.urdf[2], model.urdf[1])
    mid, half = model.sampling_range()
    q = mid + half * np.random.default_rng(0).uniform(-1.0, 1.0, (64, model.n_joints))
    apart = float(np.max(np.abs(tool_positions(back, q) - tool_positions(model, q))))
    if not apart < 1e-9:
        raise ModelError(f"{path}: the URDF written back puts the ball {apart:.1e} m from the calibrated chain's; "
                         "not written")
