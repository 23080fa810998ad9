"""A robot model's kinematic chain: one interface over its parametrisations.

A :class:`Chain` is what the rest of graphcal asks about a model's geometry:
the parameter names and values, the elementary motions of every joint (what
:mod:`graphcal.robot.kinematics` walks and :mod:`graphcal.data.export` folds
into URDF origins), the model block of a result and the robot file's joint
entries, and the few capabilities that depend on the parametrisation. Two
implementations:

- :class:`DHChain`: the DH family, per joint standard DH (``"dh"``) or
  Craig's modified DH (``"mdh"``), each with an optional Hayati rotation
  ``beta``; parameters ``a<i>``, ``alpha<i>``, ``d<i>``, ``theta<i>``,
  ``beta<i>``.
- :class:`URDFChain`: a chain read from a URDF, six origin numbers per joint
  (``<joint>_x`` ... ``<joint>_yaw``), revolute or prismatic about a unit
  axis.

Both end in the tool offset ``tool_x``, ``tool_y``, ``tool_z``. A model's
chain is :attr:`graphcal.robot.model.RobotModel.chain`. Code that depends on
the parametrisation asks a capability of the chain (:attr:`Chain.kind`,
:attr:`Chain.redundant`, :attr:`Chain.dh_table`, :attr:`Chain.plans_programs`,
:attr:`Chain.urdf_source`); the capabilities are declared here and nowhere
else.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar, Mapping

import numpy as np

from graphcal.errors import ModelError

if TYPE_CHECKING:
    from graphcal.robot.model import RobotModel

CONVENTIONS = ("dh", "mdh", "urdf")
DH_KINDS = ("a", "alpha", "d", "theta")
TOOL_NAMES = ("tool_x", "tool_y", "tool_z")
#: a URDF joint origin's components: translations (m), then the rotations (rad)
ORIGIN_KINDS = ("x", "y", "z", "roll", "pitch", "yaw")
ORIGIN_ANGLES = ("_roll", "_pitch", "_yaw")
JOINT_TYPES = ("revolute", "prismatic")

#: each convention's joint transform, as the reports and the table of changes print it
FORMULAS = {
    "dh": "A_i = Rot_z(q_i + theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i) Rot_y(beta_i)",
    "mdh": "A_i = Rot_x(alpha_i) Trans_x(a_i) Rot_y(beta_i) Rot_z(q_i + theta_i) Trans_z(d_i)",
    "urdf": "A_i = Trans(x, y, z) Rot_z(yaw) Rot_y(pitch) Rot_x(roll) Motion_i(q_i) (the URDF joint origin)",
}

_NAME_RE = re.compile(r"^(a|alpha|d|theta|beta)([1-9][0-9]*)$")

# a DH-family joint's elementary motions, (kind, parameter kind, local axis) in application order; the
# theta step carries the joint's own rotation
_DH_OPS = {
    "dh": (("rot", "theta", 2), ("trans", "d", 2), ("trans", "a", 0), ("rot", "alpha", 0), ("rot", "beta", 1)),
    "mdh": (("rot", "alpha", 0), ("trans", "a", 0), ("rot", "beta", 1), ("rot", "theta", 2), ("trans", "d", 2)),
}
# a URDF origin: (kind, index into the origin 6-vector, local axis) in application order
_URDF_OPS = (("trans", 0, 0), ("trans", 1, 1), ("trans", 2, 2), ("rot", 5, 2), ("rot", 4, 1), ("rot", 3, 0))


def parse_parameter_name(name: str) -> tuple[str, int]:
    """Split a DH joint parameter name into ``(kind, joint_index0)``.

    ``"theta3"`` -> ``("theta", 2)``; ``"tool_y"`` -> ``("tool", 1)``.
    Raises :class:`ModelError` for anything else.
    """
    if name in TOOL_NAMES:
        return "tool", TOOL_NAMES.index(name)
    match = _NAME_RE.match(name)
    if not match:
        raise ModelError(
            f"unknown parameter name '{name}': expected a1.., alpha1.., d1.., theta1.., "
            "beta1.., or tool_x/tool_y/tool_z"
        )
    return match.group(1), int(match.group(2)) - 1


def is_angle(name: str) -> bool:
    """True for a robot's angular parameters (``alpha``, ``theta``, ``beta``, a URDF origin's
    ``_roll``, ``_pitch``, ``_yaw``: rad).

    True too for an external positioner's angles (``pos_alpha<i>``, ``pos_theta<i>``, ``pos_rx/ry/rz``,
    :mod:`graphcal.robot.positioner`). False for every other name: link and tool lengths (m), fixture
    coordinates, the rod length, spring constants.
    """
    if name.startswith("pos_"):
        return bool(re.fullmatch(r"pos_(alpha\d+|theta\d+|r[xyz])", name))
    match = _NAME_RE.match(name)
    return (bool(match) and match.group(1) in ("alpha", "theta", "beta")) or name.endswith(ORIGIN_ANGLES)


def origin_prefix(joint_name: str) -> str:
    """The parameter prefix of a URDF joint: its name with every character but a letter, digit or ``_`` made ``_``."""
    return re.sub(r"[^A-Za-z0-9_]", "_", joint_name)


def finite(value: Any) -> bool:
    """Whether ``value`` is a number a float holds, finite (an integer beyond 1e308 is not)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and (abs(value) <= 1e308 if isinstance(value, int) else math.isfinite(value)))


def finite_list(value: Any, size: int) -> bool:
    """Whether ``value`` is a list of ``size`` :func:`finite` numbers."""
    return isinstance(value, list) and len(value) == size and all(finite(v) for v in value)


@dataclass(frozen=True)
class Motion:
    """One elementary motion of a joint's transform, in the frame it starts from.

    ``kind`` is ``"rot"`` (by ``value`` rad about the axis) or ``"trans"``
    (by ``value`` m along it). ``axis`` is a local axis index (0, 1, 2) or,
    for a URDF joint's own motion, a unit 3-vector. ``name`` is the parameter
    whose value ``value`` is (None for none). ``joint`` marks the motion the
    joint variable ``q_i`` adds to (about or along the same axis).
    """

    kind: str
    axis: int | tuple[float, float, float]
    value: float
    name: str | None
    joint: bool = False


class Chain:
    """A model's parametrisation: names, values, elementary motions and capabilities (see the module)."""

    #: the family: ``"dh"`` (DH, MDH, Hayati) or ``"urdf"``
    kind: ClassVar[str]
    #: how messages name the family
    description: ClassVar[str]
    #: a redundant parametrisation (six origin numbers per joint): the free set is chosen from the data to be
    #: exactly independent, and no prior toward nominal goes on the free ones
    redundant: ClassVar[bool]
    #: the chain is a DH table (a, alpha, d, theta per joint): what the thesis's studies address
    dh_table: ClassVar[bool]
    #: the program planner's wrist tracking and RAPID targets are written for this family (six-axis arms)
    plans_programs: ClassVar[bool]
    #: the deviation table's first column and the per-joint columns (:meth:`joint_rows` order)
    row_title: ClassVar[str]
    column_kinds: ClassVar[tuple[str, ...]]

    def __init__(self, model: RobotModel) -> None:
        self.model = model

    # ------------------------------------------------------------ parameters
    @property
    def joint_parameter_names(self) -> tuple[str, ...]:
        """The joints' parameters without the tool, in the model's fixed order."""
        raise NotImplementedError

    @cached_property
    def parameter_names(self) -> tuple[str, ...]:
        """Every geometric parameter: :attr:`joint_parameter_names`, extras (DH: ``beta<i>``), the tool."""
        return self.joint_parameter_names + TOOL_NAMES

    @cached_property
    def joint_rows(self) -> tuple[tuple[str, ...], ...]:
        """Per joint the parameters of its row in the deviation table (:attr:`column_kinds`)."""
        raise NotImplementedError

    def extras(self, joint: int) -> tuple[str, ...]:
        """Joint ``joint``'s (0-based) parameters beyond its row (DH: a declared ``beta``)."""
        return ()

    @property
    def joint_labels(self) -> tuple[str, ...]:
        """How tables label each joint."""
        raise NotImplementedError

    def joint_label(self, joint: int) -> str:
        """How messages name joint ``joint`` (0-based)."""
        raise NotImplementedError

    def value(self, name: str) -> float:
        """The value of one named parameter (m or rad)."""
        raise NotImplementedError

    def with_parameters(self, updates: Mapping[str, float]) -> RobotModel:
        """The model with the named parameters set (m, rad)."""
        raise NotImplementedError

    # -------------------------------------------------------------- geometry
    @cached_property
    def motions(self) -> tuple[tuple[Motion, ...], ...]:
        """Per joint its elementary motions in application order, one of them the joint's own."""
        raise NotImplementedError

    @property
    def prismatic(self) -> tuple[bool, ...]:
        """Per joint: True for a prismatic joint (q in m), False for a revolute one (q in rad)."""
        return (False,) * self.model.n_joints

    @property
    def local_axes(self) -> tuple[tuple[float, float, float], ...]:
        """Every joint's axis (unit) in its own frame."""
        return ((0.0, 0.0, 1.0),) * self.model.n_joints

    @property
    def tip_rpy(self) -> tuple[float, float, float]:
        """The tool frame's fixed rotation ``(roll, pitch, yaw)`` (rad) in the last joint's frame."""
        return (0.0, 0.0, 0.0)

    def dimensions(self, joint: int) -> list[tuple[str, float, str]]:
        """Joint ``joint``'s geometry for the plausibility check: ``(quantity, value, what)``, quantity
        ``"length"`` (m) or ``"angle"`` (rad)."""
        raise NotImplementedError

    def size(self) -> float:
        """An upper bound of the robot's reach (m)."""
        raise NotImplementedError

    def corner(self, joint: int, origin: np.ndarray, rot: np.ndarray) -> tuple[int, np.ndarray, int]:
        """Where joint ``joint``'s link body bends: ``(owner before, point (N, 3) m, owner after)``, from
        the previous frame's ``origin`` (N, 3) and rotation ``rot`` (N, 3, 3); owners are link indices
        (0 the base)."""
        raise NotImplementedError

    def own_axis_rotations(self, joint: int) -> tuple[str, ...]:
        """Origin rotations of joint ``joint`` (0-based) about the joint's own axis (none in a DH chain)."""
        return ()

    @property
    def fixed_from_data(self) -> bool:
        """Whether the fixed set is chosen from the data: a redundant chain whose robot file names none."""
        return self.redundant and self.model.fixed_default is None

    @property
    def urdf_source(self) -> tuple[str, str, str] | None:
        """The URDF file (absolute path), base and tip links the chain was read from; None for none."""
        return None

    # ---------------------------------------------------------------- files
    def joint_entry(self, joint: int) -> dict[str, Any]:
        """Joint ``joint``'s geometry in the robot TOML's ``[[joint]]`` table."""
        raise NotImplementedError

    def file_block(self) -> dict[str, Any]:
        """The robot TOML's top-level keys for this chain."""
        return {}

    def model_block(self) -> dict[str, Any]:
        """The result contract's ``model`` block: convention, joints, tool."""
        raise NotImplementedError

    def from_block(self, joints: list, conv: Any, origin: str) -> RobotModel:
        """The model with a ``model`` block's ``joints`` and ``convention`` applied, checked (``origin``
        names the block in messages)."""
        raise NotImplementedError

    def table_lines(self) -> list[str]:
        """The joint table of the model's text form."""
        raise NotImplementedError


class DHChain(Chain):
    """Standard or modified DH per joint, with optional Hayati rotations."""

    kind = "dh"
    description = "DH/MDH"
    redundant = False
    dh_table = True
    plans_programs = True
    row_title = "Link"
    column_kinds = ("a_i", "alpha_i", "d_i", "theta_i")

    @cached_property
    def joint_parameter_names(self) -> tuple[str, ...]:
        """The 4n DH names, grouped by kind: a1..an, alpha1.., d1.., theta1..."""
        n = self.model.n_joints
        return tuple(f"{kind}{i + 1}" for kind in DH_KINDS for i in range(n))

    @cached_property
    def parameter_names(self) -> tuple[str, ...]:
        m = self.model
        betas = tuple(f"beta{i + 1}" for i in range(m.n_joints) if m.has_beta[i])
        return self.joint_parameter_names + betas + TOOL_NAMES

    @cached_property
    def joint_rows(self) -> tuple[tuple[str, ...], ...]:
        return tuple(tuple(f"{k}{i + 1}" for k in DH_KINDS) for i in range(self.model.n_joints))

    def extras(self, joint: int) -> tuple[str, ...]:
        return (f"beta{joint + 1}",) if self.model.has_beta[joint] else ()

    @property
    def joint_labels(self) -> tuple[str, ...]:
        return tuple(str(i + 1) for i in range(self.model.n_joints))

    def joint_label(self, joint: int) -> str:
        return f"joint {joint + 1}"

    def value(self, name: str) -> float:
        m = self.model
        kind, index = parse_parameter_name(name)
        if kind == "tool":
            return m.tool[index]
        if index >= m.n_joints:
            raise ModelError(f"parameter '{name}' names joint {index + 1}, but robot '{m.name}' "
                             f"has {m.n_joints} joints")
        if kind == "beta" and not m.has_beta[index]:
            raise ModelError(f"parameter '{name}': joint {index + 1} of robot '{m.name}' has no Hayati "
                             "rotation (declare beta on the joint in the robot file)")
        return getattr(m, kind)[index]

    def with_parameters(self, updates: Mapping[str, float]) -> RobotModel:
        fields: dict[str, list[float]] = {}
        for name, val in updates.items():
            self.value(name)  # validate
            kind, index = parse_parameter_name(name)
            current = fields.setdefault(kind, list(getattr(self.model, kind)))
            current[index] = float(val)
        return replace(self.model, **{k: tuple(v) for k, v in fields.items()})

    @cached_property
    def motions(self) -> tuple[tuple[Motion, ...], ...]:
        """Every joint's motions (:data:`FORMULAS`); a Hayati rotation only where declared or not zero."""
        m = self.model
        out = []
        for i in range(m.n_joints):
            steps = []
            for kind, pkind, axis in _DH_OPS[m.convention[i]]:
                value = getattr(m, pkind)[i]
                if pkind == "beta" and not m.has_beta[i] and value == 0.0:
                    continue
                steps.append(Motion(kind, axis, value, f"{pkind}{i + 1}", joint=pkind == "theta"))
            out.append(tuple(steps))
        return tuple(out)

    def dimensions(self, joint: int) -> list[tuple[str, float, str]]:
        m = self.model
        return [("length", m.a[joint], "'a'"), ("length", m.d[joint], "'d'"),
                *(("angle", getattr(m, key)[joint], f"'{key}'") for key in ("alpha", "theta", "beta"))]

    def size(self) -> float:
        """Summed link lengths and offsets ``sum |a_i| + |d_i|`` (m)."""
        return float(sum(abs(v) for v in self.model.a + self.model.d))

    def corner(self, joint: int, origin: np.ndarray, rot: np.ndarray) -> tuple[int, np.ndarray, int]:
        m = self.model
        if m.convention[joint] == "mdh":  # Rot_x(alpha) Trans_x(a) ... Rot_z(q) Trans_z(d)
            return joint, origin + m.a[joint] * rot[:, :, 0], joint + 1
        # Rot_z(q) Trans_z(d) Trans_x(a) Rot_x(alpha)
        return joint + 1, origin + m.d[joint] * rot[:, :, 2], joint + 1

    def joint_entry(self, joint: int) -> dict[str, Any]:
        m = self.model
        entry: dict[str, Any] = {"a": m.a[joint], "alpha": m.alpha[joint], "d": m.d[joint], "theta": m.theta[joint]}
        if m.has_beta[joint]:
            entry["beta"] = m.beta[joint]
        if m.convention[joint] != "dh":
            entry["convention"] = m.convention[joint]
        return entry

    def model_block(self) -> dict[str, Any]:
        m = self.model
        conventions = set(m.convention)
        return {
            "convention": m.convention[0] if len(conventions) == 1 else list(m.convention),
            "joints": [{"a": m.a[i], "alpha": m.alpha[i], "d": m.d[i], "theta": m.theta[i], "beta": m.beta[i],
                        **({"convention": m.convention[i]} if len(conventions) > 1 else {})}
                       for i in range(m.n_joints)],
            "tool": list(m.tool),
        }

    def from_block(self, joints: list, conv: Any, origin: str) -> RobotModel:
        nominal, n = self.model, len(joints)
        if isinstance(conv, str):
            conv_list = [conv] * n
        elif isinstance(conv, list) and len(conv) == n:
            conv_list = list(conv)
        else:
            raise ModelError(f"{origin}: 'convention' must be 'dh', 'mdh' or one per joint")
        values: dict[str, list[float]] = {k: [] for k in ("a", "alpha", "d", "theta", "beta")}
        for i, joint in enumerate(joints):
            if not isinstance(joint, Mapping):
                raise ModelError(f"{origin}: joint {i + 1} must be a table")
            conv_list[i] = joint.get("convention", conv_list[i])
            if conv_list[i] not in CONVENTIONS:
                raise ModelError(f"{origin}: joint {i + 1}: unknown convention {conv_list[i]!r} (use 'dh' or 'mdh')")
            for key in values:
                default = 0.0 if key == "beta" else getattr(nominal, key)[i]
                value = joint.get(key, default)
                if not finite(value):
                    raise ModelError(f"{origin}: joint {i + 1} '{key}' must be a finite number (m or rad), "
                                     f"got {value!r}")
                values[key].append(float(value))
        has_beta = tuple(nominal.has_beta[i] or values["beta"][i] != 0.0 for i in range(n))
        return replace(
            nominal,
            a=tuple(values["a"]), alpha=tuple(values["alpha"]), d=tuple(values["d"]), theta=tuple(values["theta"]),
            beta=tuple(values["beta"]), has_beta=has_beta, convention=tuple(conv_list),
        )

    def table_lines(self) -> list[str]:
        m = self.model
        lines = [f"{'joint':>5} {'conv':>4} {'a [m]':>10} {'alpha [deg]':>12} {'d [m]':>10} "
                 f"{'theta [deg]':>12} {'limits [deg]':>18}"]
        for i in range(m.n_joints):
            lines.append(f"{i + 1:>5} {m.convention[i]:>4} {m.a[i]:>10.5f} {math.degrees(m.alpha[i]):>12.4f} "
                         f"{m.d[i]:>10.5f} {math.degrees(m.theta[i]):>12.4f} "
                         f"{math.degrees(m.lower[i]):>8.1f} {math.degrees(m.upper[i]):>8.1f}")
        return lines


class URDFChain(Chain):
    """A chain read from a URDF: per joint an origin ``(x, y, z, roll, pitch, yaw)`` and a unit axis."""

    kind = "urdf"
    description = "a URDF chain"
    redundant = True
    dh_table = False
    plans_programs = False
    row_title = "Joint"
    column_kinds = ORIGIN_KINDS

    @cached_property
    def index(self) -> dict[str, tuple[int, int]]:
        """``{parameter name: (joint, origin component)}``."""
        return {f"{origin_prefix(j)}_{k}": (i, c) for i, j in enumerate(self.model.joint_names)
                for c, k in enumerate(ORIGIN_KINDS)}

    @cached_property
    def joint_parameter_names(self) -> tuple[str, ...]:
        """The origin names ``<joint>_x .. <joint>_yaw``, joint by joint."""
        return tuple(self.index)

    @cached_property
    def joint_rows(self) -> tuple[tuple[str, ...], ...]:
        return tuple(tuple(f"{origin_prefix(j)}_{k}" for k in ORIGIN_KINDS) for j in self.model.joint_names)

    @property
    def joint_labels(self) -> tuple[str, ...]:
        return self.model.joint_names

    def joint_label(self, joint: int) -> str:
        return f"joint '{self.model.joint_names[joint]}'"

    def value(self, name: str) -> float:
        m = self.model
        if name in TOOL_NAMES:
            return m.tool[TOOL_NAMES.index(name)]
        if name not in self.index:
            raise ModelError(f"unknown parameter name '{name}': robot '{m.name}' (a URDF chain) has "
                             f"{', '.join(self.joint_parameter_names[:6])}, ... and tool_x/tool_y/tool_z")
        i, c = self.index[name]
        return m.origin[i][c]

    def with_parameters(self, updates: Mapping[str, float]) -> RobotModel:
        origins = [list(o) for o in self.model.origin]
        tool = list(self.model.tool)
        for name, val in updates.items():
            self.value(name)  # validate
            if name in TOOL_NAMES:
                tool[TOOL_NAMES.index(name)] = float(val)
            else:
                i, c = self.index[name]
                origins[i][c] = float(val)
        return replace(self.model, origin=tuple(tuple(o) for o in origins), tool=tuple(tool))

    @cached_property
    def motions(self) -> tuple[tuple[Motion, ...], ...]:
        """Per joint the origin's three translations and three rotations, then the joint's motion."""
        m = self.model
        out = []
        for i in range(m.n_joints):
            prefix = origin_prefix(m.joint_names[i])
            steps = [Motion(kind, axis, m.origin[i][c], f"{prefix}_{ORIGIN_KINDS[c]}") for kind, c, axis in _URDF_OPS]
            steps.append(Motion("trans" if m.joint_type[i] == "prismatic" else "rot", m.axis[i], 0.0, None, joint=True))
            out.append(tuple(steps))
        return tuple(out)

    @property
    def prismatic(self) -> tuple[bool, ...]:
        return tuple(k == "prismatic" for k in self.model.joint_type)

    @property
    def local_axes(self) -> tuple[tuple[float, float, float], ...]:
        return self.model.axis

    @property
    def tip_rpy(self) -> tuple[float, float, float]:
        return self.model.tip_rpy

    def dimensions(self, joint: int) -> list[tuple[str, float, str]]:
        origin = self.model.origin[joint]
        return [*(("length", v, f"origin {k}") for k, v in zip(("x", "y", "z"), origin[:3], strict=True)),
                *(("angle", v, f"origin {k}") for k, v in zip(("roll", "pitch", "yaw"), origin[3:], strict=True))]

    def size(self) -> float:
        """The lengths of the joint origins' translations and of the tool offset, and the prismatic
        joints' strokes (m)."""
        m = self.model
        stroke = sum(max(abs(lo), abs(hi)) for lo, hi, p in zip(m.lower, m.upper, self.prismatic, strict=True) if p)
        return float(sum(np.linalg.norm(o[:3]) for o in m.origin) + np.linalg.norm(m.tool) + stroke)

    def corner(self, joint: int, origin: np.ndarray, rot: np.ndarray) -> tuple[int, np.ndarray, int]:
        # the joint's origin, in the previous link's frame, belongs to the previous link
        return joint, origin + rot @ np.asarray(self.model.origin[joint][:3]), joint + 1

    def own_axis_rotations(self, joint: int) -> tuple[str, ...]:
        """The origin rotations that turn about the joint's own axis.

        The origin is ``Rot_z(yaw) Rot_y(pitch) Rot_x(roll)`` before the joint's
        motion about ``axis``; a rotation whose axis, seen in the joint's frame,
        is that axis is the joint's zero offset under another name (on the last
        joint it trades with the tool offset, which the ball cannot tell apart).
        Empty for a prismatic joint.
        """
        m = self.model
        if m.joint_type[joint] == "prismatic":
            return ()
        roll, pitch, _ = m.origin[joint][3:6]
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        # each rotation's axis in the joint's frame: x; Rot_x(roll)^T y; (Rot_y(pitch) Rot_x(roll))^T z
        axes = {"roll": (1.0, 0.0, 0.0), "pitch": (0.0, cr, -sr), "yaw": (-sp, sr * cp, cr * cp)}
        unit = np.asarray(m.axis[joint], dtype=float)
        prefix = origin_prefix(m.joint_names[joint])
        return tuple(f"{prefix}_{kind}" for kind, a in axes.items() if abs(abs(float(np.dot(a, unit))) - 1.0) < 1e-9)

    @property
    def urdf_source(self) -> tuple[str, str, str] | None:
        urdf = self.model.urdf
        return urdf if urdf is not None and urdf[0] else None

    def joint_entry(self, joint: int) -> dict[str, Any]:
        m = self.model
        entry: dict[str, Any] = {"name": m.joint_names[joint], "type": m.joint_type[joint],
                                 "xyz": list(m.origin[joint][:3]), "rpy": list(m.origin[joint][3:]),
                                 "axis": list(m.axis[joint])}
        if m.has_beta[joint]:
            entry["beta"] = m.beta[joint]
        return entry

    def _source_block(self) -> dict[str, Any]:
        """Where the chain came from: ``urdf`` (file), ``base`` and ``tip`` links, ``tip_rpy`` (rad)."""
        path, base, tip = self.model.urdf or ("", "", "")
        return {**({"urdf": path} if path else {}), "base": base, "tip": tip, "tip_rpy": list(self.model.tip_rpy)}

    def file_block(self) -> dict[str, Any]:
        return {"convention": "urdf", **self._source_block()}

    def model_block(self) -> dict[str, Any]:
        """``"convention": "urdf"``, per joint ``name``, ``type``, ``xyz`` (m), ``rpy`` (rad) and ``axis``,
        and the ``urdf`` file with its ``base`` and ``tip`` links (an addition to the contract, which names
        only ``dh`` and ``mdh``)."""
        m = self.model
        return {"convention": "urdf",
                "joints": [{"name": m.joint_names[i], "type": m.joint_type[i], "xyz": list(m.origin[i][:3]),
                            "rpy": list(m.origin[i][3:]), "axis": list(m.axis[i])}
                           for i in range(m.n_joints)],
                "tool": list(m.tool), **self._source_block()}

    def from_block(self, joints: list, conv: Any, origin: str) -> RobotModel:
        return replace(self.model, origin=tuple(self._block_origin(j, i, origin) for i, j in enumerate(joints)))

    def _block_origin(self, joint: Any, i: int, origin: str) -> tuple[float, ...]:
        """A model block's joint ``{name, xyz, rpy, ...}`` as its origin 6-vector (m, rad)."""
        m = self.model
        name = m.joint_names[i]
        if not isinstance(joint, Mapping) or joint.get("name", name) != name:
            raise ModelError(f"{origin}: joint {i + 1} must be a table for URDF joint '{name}'")
        xyz, rpy = joint.get("xyz", list(m.origin[i][:3])), joint.get("rpy", list(m.origin[i][3:]))
        if not finite_list(xyz, 3) or not finite_list(rpy, 3):
            raise ModelError(f"{origin}: joint '{name}' needs 'xyz' (m) and 'rpy' (rad), 3 finite numbers each")
        return tuple(float(v) for v in xyz + rpy)

    def table_lines(self) -> list[str]:
        m = self.model
        lines = [f"{'joint':>16} {'type':>9} {'xyz [m]':>27} {'rpy [deg]':>27} {'axis':>16} {'limits':>18}"]
        for i in range(m.n_joints):
            xyz = " ".join(f"{v:8.5f}" for v in m.origin[i][:3])
            rpy = " ".join(f"{math.degrees(v):8.3f}" for v in m.origin[i][3:])
            unit = (1.0, "m") if self.prismatic[i] else (math.degrees(1.0), "deg")
            lines.append(f"{m.joint_names[i]:>16} {m.joint_type[i]:>9} {xyz:>27} {rpy:>27} "
                         f"{' '.join(f'{v:g}' for v in m.axis[i]):>16} "
                         f"{m.lower[i] * unit[0]:>8.1f} {m.upper[i] * unit[0]:>8.1f} {unit[1]}")
        return lines


def chain_of(model: RobotModel) -> Chain:
    """The chain of ``model``: a URDF chain when it names URDF joints, else the DH family."""
    return URDFChain(model) if model.joint_names else DHChain(model)
