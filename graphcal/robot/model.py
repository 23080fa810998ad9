"""Robot kinematic models: a frozen :class:`RobotModel` and its TOML files.

A model is a serial chain of revolute joints. Each joint carries the four
Denavit-Hartenberg numbers ``a`` (m), ``alpha`` (rad), ``d`` (m) and
``theta`` (rad, the joint offset), an optional Hayati rotation ``beta``
(rad) and its convention:

- ``"dh"`` (standard, thesis appendix A):
  ``A_i = Rot_z(q_i + theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i) Rot_y(beta_i)``
- ``"mdh"`` (Craig's modified):
  ``A_i = Rot_x(alpha_i) Trans_x(a_i) Rot_y(beta_i) Rot_z(q_i + theta_i) Trans_z(d_i)``

The tool point (the ball centre) is ``tool`` (m), a 3-vector in the last
frame, zero by default.

Parameters are addressed by name everywhere: ``a1..an``, ``alpha1..alphan``,
``d1..dn``, ``theta1..thetan``, ``beta<i>`` for joints that declare a Hayati
rotation, and ``tool_x``, ``tool_y``, ``tool_z``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Mapping

import numpy as np

from graphcal.errors import ModelError

CONVENTIONS = ("dh", "mdh")
DH_KINDS = ("a", "alpha", "d", "theta")
TOOL_NAMES = ("tool_x", "tool_y", "tool_z")

_NAME_RE = re.compile(r"^(a|alpha|d|theta|beta)([1-9][0-9]*)$")


def parse_parameter_name(name: str) -> tuple[str, int]:
    """Split a joint parameter name into ``(kind, joint_index0)``.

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
    """True for a robot's angular parameters (``alpha``, ``theta``, ``beta``: rad).

    False for every other name: link and tool lengths (m), fixture
    coordinates, the rod length, spring constants.
    """
    match = _NAME_RE.match(name)
    return bool(match) and match.group(1) in ("alpha", "theta", "beta")


@dataclass(frozen=True)
class RobotModel:
    """A serial revolute robot in DH or modified-DH form. SI units throughout.

    All per-joint fields are tuples of length ``n_joints``. Use
    :meth:`with_parameters` to derive a changed model; a model is never
    changed in place.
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
    payload: float = 0.0
    fixed_default: tuple[str, ...] | None = None
    #: parameters free by default only where the data identify them (TOML ``free_if_identified``): tied
    #: at the nominal geometry, they are estimated when the data see them away from it and held at nominal
    #: otherwise, with the reason in the report
    free_if_identified: tuple[str, ...] = ()
    description: str = ""
    source: str = ""
    path: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        n = len(self.a)
        if n == 0:
            raise ModelError(f"robot '{self.name}' has no joints")
        defaults = {
            "convention": ("dh",) * n,
            "beta": (0.0,) * n,
            "has_beta": (False,) * n,
        }
        for key, value in defaults.items():
            if len(getattr(self, key)) == 0:
                object.__setattr__(self, key, value)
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
        for key in ("gear_ratio", "spring_constant", "mass"):
            value = getattr(self, key)
            if value is not None:
                value = tuple(float(v) for v in value)
                object.__setattr__(self, key, value)
                if len(value) != n:
                    raise ModelError(
                        f"robot '{self.name}': '{key}' has {len(value)} entries, expected {n}"
                    )
        for conv in self.convention:
            if conv not in CONVENTIONS:
                raise ModelError(
                    f"robot '{self.name}': unknown convention '{conv}' (use 'dh' or 'mdh')"
                )
        values = self.a + self.alpha + self.d + self.theta + self.beta + self.tool
        if not all(math.isfinite(v) for v in values):
            raise ModelError(f"robot '{self.name}': parameters must be finite numbers")
        for i, (lo, hi) in enumerate(zip(self.lower, self.upper)):
            if not lo < hi:
                raise ModelError(
                    f"robot '{self.name}': joint {i + 1} limits [{lo}, {hi}] rad are not increasing"
                )

    # ------------------------------------------------------------------ shape
    @property
    def n_joints(self) -> int:
        """Number of revolute joints."""
        return len(self.a)

    @property
    def is_standard_six_axis(self) -> bool:
        """True for a six-joint, all-standard-DH model with no Hayati rotation."""
        return (
            self.n_joints == 6
            and all(c == "dh" for c in self.convention)
            and not any(self.has_beta)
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
    def parameter_names(self) -> tuple[str, ...]:
        """Every geometric parameter of the model, in a fixed order.

        The DH names (:attr:`dh_names`), then ``beta<i>`` for joints that
        declare a Hayati rotation, then the tool offset components.
        """
        betas = tuple(f"beta{i + 1}" for i in range(self.n_joints) if self.has_beta[i])
        return self.dh_names + betas + TOOL_NAMES

    def value(self, name: str) -> float:
        """The value of one named parameter (m or rad)."""
        kind, index = parse_parameter_name(name)
        if kind == "tool":
            return self.tool[index]
        if index >= self.n_joints:
            raise ModelError(
                f"parameter '{name}' names joint {index + 1}, but robot '{self.name}' "
                f"has {self.n_joints} joints"
            )
        if kind == "beta" and not self.has_beta[index]:
            raise ModelError(
                f"parameter '{name}': joint {index + 1} of robot '{self.name}' has no Hayati "
                "rotation (declare beta on the joint in the robot file)"
            )
        return getattr(self, kind)[index]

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
        updates = dict(values or {}, **kw)
        fields: dict[str, list[float]] = {}
        for name, val in updates.items():
            self.value(name)  # validate
            kind, index = parse_parameter_name(name)
            key = "tool" if kind == "tool" else kind
            current = fields.setdefault(key, list(getattr(self, key)))
            current[index] = float(val)
        return replace(self, **{k: tuple(v) for k, v in fields.items()})

    def with_errors(self, errors: Mapping[str, float]) -> "RobotModel":
        """A copy with ``errors`` (m, rad) added to the named parameters."""
        return self.with_parameters({n: self.value(n) + float(e) for n, e in errors.items()})

    def deviations(self, other: "RobotModel") -> dict[str, float]:
        """``other - self`` for every parameter (m, rad)."""
        return {n: other.value(n) - self.value(n) for n in self.parameter_names}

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
            joint: dict[str, Any] = {
                "a": self.a[i],
                "alpha": self.alpha[i],
                "d": self.d[i],
                "theta": self.theta[i],
            }
            if self.has_beta[i]:
                joint["beta"] = self.beta[i]
            if self.convention[i] != "dh":
                joint["convention"] = self.convention[i]
            joint["limits"] = [self.lower[i], self.upper[i]]
            if self.gear_ratio is not None:
                joint["gear_ratio"] = self.gear_ratio[i]
            if self.spring_constant is not None:
                joint["spring_constant"] = self.spring_constant[i]
            if self.mass is not None and self.com is not None:
                joint["mass"] = self.mass[i]
                joint["com"] = list(self.com[i])
            joints.append(joint)
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        if self.source:
            out["source"] = self.source
        out["tool"] = list(self.tool)
        if self.payload:
            out["payload"] = self.payload
        if self.fixed_default is not None:
            out["default_fixed"] = list(self.fixed_default)
        if self.free_if_identified:
            out["free_if_identified"] = list(self.free_if_identified)
        out["joint"] = joints
        return out

    def model_block(self) -> dict[str, Any]:
        """The result contract's ``model`` block: convention, joints, tool."""
        conventions = set(self.convention)
        return {
            "convention": self.convention[0] if len(conventions) == 1 else list(self.convention),
            "joints": [
                {
                    "a": self.a[i],
                    "alpha": self.alpha[i],
                    "d": self.d[i],
                    "theta": self.theta[i],
                    "beta": self.beta[i],
                    **({"convention": self.convention[i]} if len(conventions) > 1 else {}),
                }
                for i in range(self.n_joints)
            ],
            "tool": list(self.tool),
        }

    def __str__(self) -> str:
        lines = [f"{self.name}: {self.description}".rstrip(": ")]
        lines.append(
            f"{'joint':>5} {'conv':>4} {'a [m]':>10} {'alpha [deg]':>12} {'d [m]':>10} "
            f"{'theta [deg]':>12} {'limits [deg]':>18}"
        )
        for i in range(self.n_joints):
            lines.append(
                f"{i + 1:>5} {self.convention[i]:>4} {self.a[i]:>10.5f} "
                f"{math.degrees(self.alpha[i]):>12.4f} {self.d[i]:>10.5f} "
                f"{math.degrees(self.theta[i]):>12.4f} "
                f"{math.degrees(self.lower[i]):>8.1f} {math.degrees(self.upper[i]):>8.1f}"
            )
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
    if model.is_standard_six_axis:
        return THESIS_FIXED + TOOL_NAMES
    raise ModelError(
        f"robot '{model.name}': no default fixed set for a {model.n_joints}-joint "
        f"{'/'.join(sorted(set(model.convention)))} model; name the fixed parameters "
        "in [identification] fixed"
    )
