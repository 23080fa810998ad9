"""Robot kinematic models: a frozen :class:`RobotModel` and its TOML files.

A model is a serial chain of joints (revolute; a URDF chain's may be prismatic). A DH joint carries the four
Denavit-Hartenberg numbers ``a`` (m), ``alpha`` (rad), ``d`` (m) and
``theta`` (rad, the joint offset), an optional Hayati rotation ``beta``
(rad) and its convention:

- ``"dh"`` (standard, thesis appendix A):
  ``A_i = Rot_z(q_i + theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i) Rot_y(beta_i)``
- ``"mdh"`` (Craig's modified):
  ``A_i = Rot_x(alpha_i) Trans_x(a_i) Rot_y(beta_i) Rot_z(q_i + theta_i) Trans_z(d_i)``

- ``"urdf"`` (a chain read from a URDF, :mod:`graphcal.robot.urdf`): each joint has an
  origin ``(x, y, z, roll, pitch, yaw)`` in the previous joint's frame, a
  unit ``axis`` and a type,
  ``A_i = Trans(x, y, z) Rot_z(yaw) Rot_y(pitch) Rot_x(roll) Motion_i(q_i)``,
  ``Motion_i`` a rotation by ``q_i`` about the axis (revolute) or a
  translation by ``q_i`` along it (prismatic). A model is all ``urdf`` or
  none.

The tool point (the ball centre) is ``tool`` (m), a 3-vector in the last
frame, zero by default.

Parameters are addressed by name everywhere: ``a1..an``, ``alpha1..alphan``,
``d1..dn``, ``theta1..thetan``, ``beta<i>`` for joints that declare a Hayati
rotation, and ``tool_x``, ``tool_y``, ``tool_z``. A URDF chain's parameters are
``<joint>_x``, ``<joint>_y``, ``<joint>_z`` (m), ``<joint>_roll``,
``<joint>_pitch``, ``<joint>_yaw`` (rad), ``<joint>`` the URDF joint's name
with every character other than a letter, digit or ``_`` made ``_``, and the
tool offset.

The parametrisation (parameter names and values, the elementary motions of
each joint, the model block, the capabilities that depend on it) is the
model's :attr:`RobotModel.chain`, a :mod:`graphcal.robot.chain` class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Iterable, Mapping

import numpy as np

from graphcal.errors import ModelError
from graphcal.robot.chain import (  # noqa: F401  (the model's public names since before the chain module)
    CONVENTIONS,
    DH_KINDS,
    JOINT_TYPES,
    ORIGIN_ANGLES,
    ORIGIN_KINDS,
    TOOL_NAMES,
    Chain,
    chain_of,
    is_angle,
    origin_prefix,
    parse_parameter_name,
)

#: the most joints a chain may have: an arm of up to 7 with a track and a positioner is 10, a URDF's whole
#: tree of a humanoid or a conveyor of links is not one chain to calibrate
MAX_JOINTS = 16


@dataclass(frozen=True)
class RobotModel:
    """A serial robot in DH, modified-DH or URDF form. SI units throughout.

    All per-joint fields are tuples of length ``n_joints``. Use
    :meth:`with_parameters` to derive a changed model; a model is never
    changed in place. A URDF chain (convention ``"urdf"``) has
    ``joint_names``, ``joint_type``, ``axis`` and ``origin`` per joint and
    zeros in the DH fields.
    """

    name: str
    a: tuple[float, ...]
    alpha: tuple[float, ...]
    d: tuple[float, ...]
    theta: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    convention: tuple[str, ...] = ()
    beta: tuple[float, ...] = ()
    has_beta: tuple[bool, ...] = ()
    tool: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gear_ratio: tuple[float, ...] | None = None
    spring_constant: tuple[float, ...] | None = None
    mass: tuple[float, ...] | None = None
    com: tuple[tuple[float, float, float], ...] | None = None
    #: per joint the arm-side compliance (rad/(N m)) gravity deflects it by, and its std: the prior of
    #: a gravity-driven compliance estimate (TOML ``compliance``, ``compliance_sigma``); None: not given
    compliance: tuple[float, ...] | None = None
    compliance_sigma: tuple[float, ...] | None = None
    payload: float = 0.0
    fixed_default: tuple[str, ...] | None = None
    #: parameters free by default only where the data identify them (TOML ``free_if_identified``): tied
    #: at the nominal geometry, they are estimated when the data see them away from it and held at nominal
    #: otherwise, with the reason in the report
    free_if_identified: tuple[str, ...] = ()
    description: str = ""
    source: str = ""
    path: str | None = field(default=None, compare=False)
    #: URDF chains: the URDF joint names, ``"revolute"``/``"prismatic"``, unit axes (own frame) and
    #: origins ``(x, y, z, roll, pitch, yaw)`` (m, rad) in the previous joint's frame
    joint_names: tuple[str, ...] = ()
    joint_type: tuple[str, ...] = ()
    axis: tuple[tuple[float, float, float], ...] = ()
    origin: tuple[tuple[float, ...], ...] = ()
    #: URDF chains: the file (absolute path), its base and tip links, and the tip's fixed rotation
    #: ``(roll, pitch, yaw)`` in the last joint's frame (the tool point is :attr:`tool`)
    urdf: tuple[str, str, str] | None = None
    tip_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the collision check's capsule radius (m) of every link (the body joint i moves), TOML ``link_radius``;
    #: None when the file gives none (``graphcal.cell`` then estimates them from the robot's size)
    link_radius: tuple[float, ...] | None = None
    #: the capsule radius (m) of the fixed base (the chain before joint 1), TOML ``base_radius``
    base_radius: float | None = None

    def _fill_defaults(self) -> int:
        """Fill the per-joint fields left empty (a URDF chain's DH fields are zeros); returns n_joints."""
        if self.joint_names and not self.a:
            zeros = (0.0,) * len(self.joint_names)
            for key in ("a", "alpha", "d", "theta"):
                object.__setattr__(self, key, zeros)
            object.__setattr__(self, "convention", ("urdf",) * len(self.joint_names))
        n = len(self.a)
        if n == 0:
            raise ModelError(f"robot '{self.name}' has no joints")
        defaults = {"convention": ("dh",) * n, "beta": (0.0,) * n, "has_beta": (False,) * n}
        for key, value in defaults.items():
            if len(getattr(self, key)) == 0:
                object.__setattr__(self, key, value)
        return n

    def __post_init__(self) -> None:
        n = self._fill_defaults()
        if n > MAX_JOINTS:
            raise ModelError(f"robot '{self.name}': {n} joints; graphcal calibrates chains of at most {MAX_JOINTS} "
                             "(an arm, with a track or a positioner)")
        self._check_per_joint(n)
        self._check_radii(n)
        for conv in self.convention:
            if conv not in CONVENTIONS:
                raise ModelError(
                    f"robot '{self.name}': unknown convention '{conv}' (use 'dh', 'mdh' or 'urdf')"
                )
        if self.joint_names or "urdf" in self.convention:
            self._check_urdf(n)
        values = self.a + self.alpha + self.d + self.theta + self.beta + self.tool
        if not all(math.isfinite(v) for v in values):
            raise ModelError(f"robot '{self.name}': parameters must be finite numbers")
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper, strict=True)):
            if not lo < hi:
                raise ModelError(
                    f"robot '{self.name}': joint {i + 1} limits [{lo}, {hi}] rad are not increasing"
                )

    def _check_per_joint(self, n: int) -> None:
        """The per-joint tuples as floats, one entry per joint; the tool a 3-vector (m), ``com`` one
        [x, y, z] per joint (m), the optional dynamics tuples one per joint."""
        for key in ("a", "alpha", "d", "theta", "lower", "upper", "beta"):
            object.__setattr__(self, key, tuple(float(v) for v in getattr(self, key)))
        object.__setattr__(self, "tool", tuple(float(v) for v in self.tool))
        for key in ("alpha", "d", "theta", "lower", "upper", "convention", "beta", "has_beta"):
            if len(getattr(self, key)) != n:
                raise ModelError(
                    f"robot '{self.name}': '{key}' has {len(getattr(self, key))} entries, "
                    f"expected one per joint ({n})"
                )
        if len(self.tool) != 3:
            raise ModelError(f"robot '{self.name}': tool must be a 3-vector in m")
        if self.com is not None:
            object.__setattr__(self, "com", tuple(tuple(float(v) for v in c) for c in self.com))
            if len(self.com) != n or any(len(c) != 3 for c in self.com):
                raise ModelError(f"robot '{self.name}': 'com' needs one [x, y, z] (m, link frame) per joint")
        object.__setattr__(self, "payload", float(self.payload))
        for key in ("gear_ratio", "spring_constant", "mass", "compliance", "compliance_sigma"):
            value = getattr(self, key)
            if value is not None:
                value = tuple(float(v) for v in value)
                object.__setattr__(self, key, value)
                if len(value) != n:
                    raise ModelError(
                        f"robot '{self.name}': '{key}' has {len(value)} entries, expected {n}"
                    )

    def _check_radii(self, n: int) -> None:
        """``link_radius`` (one per joint) and ``base_radius``: finite and >= 0, m."""
        if self.link_radius is not None:
            object.__setattr__(self, "link_radius", tuple(float(v) for v in self.link_radius))
            if len(self.link_radius) != n:
                raise ModelError(f"robot '{self.name}': 'link_radius' has {len(self.link_radius)} entries, "
                                 f"expected {n}")
        if self.base_radius is not None:
            object.__setattr__(self, "base_radius", float(self.base_radius))
        for i, r in [*enumerate(self.link_radius or ()), (-1, self.base_radius if self.base_radius is not None else 0)]:
            if not (math.isfinite(r) and r >= 0):
                what = f"joint {i + 1} 'link_radius'" if i >= 0 else "'base_radius'"
                raise ModelError(f"robot '{self.name}': {what} {r:g} m must be zero or positive")

    def _check_urdf(self, n: int) -> None:
        if set(self.convention) != {"urdf"}:
            raise ModelError(f"robot '{self.name}': a chain is all 'urdf' joints or none")
        object.__setattr__(self, "origin", tuple(tuple(float(v) for v in o) for o in self.origin))
        object.__setattr__(self, "axis", tuple(tuple(float(v) for v in a) for a in self.axis))
        for key in ("joint_names", "joint_type", "axis", "origin"):
            if len(getattr(self, key)) != n:
                raise ModelError(f"robot '{self.name}': '{key}' has {len(getattr(self, key))} entries, expected {n}")
        for i, (kind, axis, origin) in enumerate(zip(self.joint_type, self.axis, self.origin, strict=True)):
            where = f"robot '{self.name}': joint '{self.joint_names[i]}'"
            if kind not in JOINT_TYPES:
                raise ModelError(f"{where}: type '{kind}' (use revolute or prismatic)")
            if len(axis) != 3 or abs(math.hypot(*axis) - 1.0) > 1e-6:
                raise ModelError(f"{where}: axis {list(axis)} is not a unit 3-vector")
            if len(origin) != 6 or not all(math.isfinite(v) for v in origin):
                raise ModelError(f"{where}: origin must be 6 finite numbers (x, y, z m; roll, pitch, yaw rad)")
        prefixes = [origin_prefix(j) for j in self.joint_names]
        clash = {p for p in prefixes if prefixes.count(p) > 1 or p in ("tool", "rod") or p.startswith("fixture")}
        if clash:
            raise ModelError(f"robot '{self.name}': joint names {', '.join(sorted(clash))} give clashing parameter "
                             "names (a joint's parameters are <name>_x ... <name>_yaw)")

    # ------------------------------------------------------------------ shape
    @property
    def n_joints(self) -> int:
        """Number of joints (revolute, or prismatic in a URDF chain)."""
        return len(self.a)

    @cached_property
    def chain(self) -> Chain:
        """The model's parametrisation (:mod:`graphcal.robot.chain`): names, values, elementary motions,
        capabilities."""
        return chain_of(self)

    def __getstate__(self) -> dict[str, Any]:
        """The fields without the cached :attr:`chain`: a pickled or copied model builds its own chain
        (a copy's chain would otherwise describe the original)."""
        return {k: v for k, v in self.__dict__.items() if k != "chain"}

    @property
    def is_urdf(self) -> bool:
        """True for a chain in the URDF convention (``chain.kind == "urdf"``)."""
        return self.chain.kind == "urdf"

    @property
    def prismatic(self) -> tuple[bool, ...]:
        """Per joint: True for a prismatic joint (q in m), False for a revolute one (q in rad)."""
        return self.chain.prismatic

    @property
    def is_standard_six_axis(self) -> bool:
        """True for a six-joint, all-standard-DH model with no Hayati rotation (or only zero ones)."""
        return (
            self.n_joints == 6
            and all(c == "dh" for c in self.convention)
            and not any(self.beta)
        )

    @property
    def dh(self) -> np.ndarray:
        """The (n_joints, 4) table ``[a, alpha, d, theta]`` in m and rad."""
        return np.column_stack([self.a, self.alpha, self.d, self.theta])

    @property
    def limits(self) -> np.ndarray:
        """Joint limits, shape (n_joints, 2), ``[lower, upper]`` in rad."""
        return np.column_stack([self.lower, self.upper])

    # ------------------------------------------------------------- parameters
    @property
    def dh_names(self) -> tuple[str, ...]:
        """The 4n DH parameter names, grouped by kind: a1..an, alpha1.., d1.., theta1..."""
        n = self.n_joints
        return tuple(f"{kind}{i + 1}" for kind in DH_KINDS for i in range(n))

    @property
    def joint_parameter_names(self) -> tuple[str, ...]:
        """The joints' parameters without the tool: :attr:`dh_names`, or a URDF chain's origin names
        (``<joint>_x .. <joint>_yaw`` joint by joint)."""
        return self.chain.joint_parameter_names

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Every geometric parameter of the model, in a fixed order.

        The DH names (:attr:`dh_names`), then ``beta<i>`` for joints that
        declare a Hayati rotation, then the tool offset components; for a
        URDF chain the origin names joint by joint, then the tool offset.
        """
        return self.chain.parameter_names

    def value(self, name: str) -> float:
        """The value of one named parameter (m or rad)."""
        return self.chain.value(name)

    def parameters(self) -> dict[str, float]:
        """All parameters as an ordered ``{name: value}`` dict (m, rad)."""
        return {name: self.value(name) for name in self.parameter_names}

    def parameter_vector(self, names: Iterable[str]) -> np.ndarray:
        """Values of the named parameters as a float array, in the given order."""
        return np.array([self.value(n) for n in names], dtype=float)

    def check_names(self, names: Iterable[str]) -> tuple[str, ...]:
        """Validate parameter names against this model; returns them as a tuple."""
        names = tuple(names)
        valid = set(self.parameter_names)
        for name in names:
            if name not in valid:
                self.value(name)  # raises a specific message
                raise ModelError(f"parameter '{name}' is not a parameter of robot '{self.name}'")
        return names

    def with_parameters(self, values: Mapping[str, float] | None = None, **kw: float) -> "RobotModel":
        """A copy with the named parameters set (m, rad); ``self`` is unchanged."""
        return self.chain.with_parameters(dict(values or {}, **kw))

    def with_errors(self, errors: Mapping[str, float]) -> "RobotModel":
        """A copy with ``errors`` (m, rad) added to the named parameters."""
        return self.with_parameters({n: self.value(n) + float(e) for n, e in errors.items()})

    def deviations(self, other: "RobotModel") -> dict[str, float]:
        """``other - self`` for every parameter (m, rad)."""
        return {n: other.value(n) - self.value(n) for n in self.parameter_names}

    def sampling_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Per joint the middle and half-width (rad or m) of the range that poses are drawn from: the
        limits, or one turn either way of zero for a continuous joint (infinite limits)."""
        lo, hi = np.asarray(self.lower), np.asarray(self.upper)
        finite = np.isfinite(lo) & np.isfinite(hi)
        lo, hi = np.where(finite, lo, -math.pi), np.where(finite, hi, math.pi)
        return (lo + hi) / 2, (hi - lo) / 2

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Boolean mask (N,) of joint rows inside the limits (rad), with a tolerance."""
        q = np.asarray(q, dtype=float)
        lo = np.asarray(self.lower) - tol
        hi = np.asarray(self.upper) + tol
        return np.all((q >= lo) & (q <= hi), axis=-1)

    # ----------------------------------------------------------------- output
    def to_dict(self) -> dict[str, Any]:
        """The model as plain data, in the layout of the robot TOML file (radians)."""
        joints = []
        for i in range(self.n_joints):
            joint = self.chain.joint_entry(i)
            joint["limits"] = [self.lower[i], self.upper[i]]
            if self.gear_ratio is not None:
                joint["gear_ratio"] = self.gear_ratio[i]
            if self.spring_constant is not None:
                joint["spring_constant"] = self.spring_constant[i]
            if self.mass is not None and self.com is not None:
                joint["mass"] = self.mass[i]
                joint["com"] = list(self.com[i])
            for key in ("compliance", "compliance_sigma"):
                if getattr(self, key) is not None:
                    joint[key] = getattr(self, key)[i]
            if self.link_radius is not None:
                joint["link_radius"] = self.link_radius[i]
            joints.append(joint)
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        if self.source:
            out["source"] = self.source
        out.update(self.chain.file_block())
        out["tool"] = list(self.tool)
        if self.payload:
            out["payload"] = self.payload
        if self.fixed_default is not None:
            out["default_fixed"] = list(self.fixed_default)
        if self.free_if_identified:
            out["free_if_identified"] = list(self.free_if_identified)
        if self.base_radius is not None:
            out["base_radius"] = self.base_radius
        out["joint"] = joints
        return out

    def model_block(self) -> dict[str, Any]:
        """The result contract's ``model`` block: convention, joints, tool
        (:meth:`graphcal.robot.chain.Chain.model_block`)."""
        return self.chain.model_block()

    def __str__(self) -> str:
        lines = [f"{self.name}: {self.description}".rstrip(": "), *self.chain.table_lines()]
        if any(self.tool):
            lines.append(f"tool [m]: {list(self.tool)}")
        return "\n".join(lines)


#: The thesis's fixed set for a six-axis robot on one sphere (Collin 2016,
#: sections 3.5 and 5.2): non-identifiable, or tied to the fixture centre.
THESIS_FIXED = ("alpha6", "d1", "d3", "d5", "theta1", "theta5", "theta6")


def default_fixed(model: RobotModel) -> tuple[str, ...]:
    """Parameters held fixed unless the user says otherwise.

    The robot file's ``default_fixed`` when it has one; for a six-axis
    standard-DH robot the thesis's set :data:`THESIS_FIXED` plus the tool
    offset.
    """
    if model.fixed_default is not None:
        return model.fixed_default
    if model.is_standard_six_axis and not any(model.has_beta):
        return THESIS_FIXED + TOOL_NAMES
    raise ModelError(
        f"robot '{model.name}': no default fixed set for a {model.n_joints}-joint "
        f"{'/'.join(sorted(set(model.convention)))} model; name the fixed parameters "
        "in [identification] fixed"
    )


def own_axis_rotations(model: RobotModel, joint: int) -> tuple[str, ...]:
    """The origin rotations of URDF joint ``joint`` (0-based) that turn about the joint's own axis
    (:meth:`graphcal.robot.chain.URDFChain.own_axis_rotations`); empty for a prismatic joint or a DH model."""
    return model.chain.own_axis_rotations(joint)
