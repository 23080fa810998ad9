"""An external positioner: a 1- or 2-axis mechanism beside the robot that carries the gimbal.

The fixture centre of a pose with positioner readings ``e`` is, in the
robot's base frame,

    c(e) = T_base_positioner  A_1(e_1) ... A_m(e_m)  c_local

with ``T_base_positioner = Trans(x, y, z) Rot_z(rz) Rot_y(ry) Rot_x(rx)``
(the positioner's placement, six parameters), standard DH joints
``A_i = Rot_z(e_i + theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)``
and ``c_local`` the gimbal point in the positioner's last frame (the
dataset's ``fixture<id>_x/_y/_z`` of a fixture the positioner carries).

Parameter names: ``pos_a<i>``, ``pos_alpha<i>``, ``pos_d<i>``,
``pos_theta<i>`` per joint, then ``pos_x``, ``pos_y``, ``pos_z`` (m) and
``pos_rx``, ``pos_ry``, ``pos_rz`` (rad). A ball-bar sees only the path of
the gimbal point: for two or more axes the first joint's ``d`` and
``theta`` move the same way as the placement (its own z), and the last
joint's ``a``, ``alpha``, ``d``, ``theta`` the same way as the gimbal point
in the last frame, so those six are held at nominal by default
(:meth:`Positioner.default_fixed`). A positioner file is a TOML file like a
robot file (:func:`load_positioner`); the built-in ones live in
``graphcal/robot/positioners/``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from graphcal.errors import ModelError
from graphcal.io import read_text
from graphcal.robot.files import toml_tables
from graphcal.units import LINK, POSITION

PREFIX = "pos_"
DH_KEYS = ("a", "alpha", "d", "theta")
PLACEMENT = ("x", "y", "z", "rx", "ry", "rz")


def placement_names() -> tuple[str, ...]:
    """``pos_x`` .. ``pos_rz``: the positioner's base frame in the robot's base frame."""
    return tuple(PREFIX + k for k in PLACEMENT)


def is_positioner_name(name: str) -> bool:
    """Whether ``name`` names a positioner parameter (``pos_...``)."""
    return name.startswith(PREFIX)


def positioner_is_angle(name: str) -> bool:
    """Whether the positioner parameter ``name`` is an angle (rad)."""
    key = name[len(PREFIX):]
    return key.startswith(("alpha", "theta")) or key in ("rx", "ry", "rz")


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    """``Rot_z(rz) Rot_y(ry) Rot_x(rx)`` (3, 3)."""
    return _rz(rz) @ _ry(ry) @ _rx(rx)


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


#: d Rot / d angle = Rot @ [axis]x: the generators of the three elementary rotations
_GEN = {ax: g for ax, g in zip("xyz", (np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]], float),
                                       np.array([[0, 0, 1], [0, 0, 0], [-1, 0, 0]], float),
                                       np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]], float)), strict=True)}


@dataclass(frozen=True)
class FixturePoints:
    """The fixture centres of N poses and their derivatives (all in the robot's base frame, m).

    centre (N, 3); d_parameters (N, 3, P) on the names asked for; d_local (N, 3, 3) on the gimbal point in
    the last frame; d_joints (N, 3, m) on the positioner's readings.
    """

    centre: np.ndarray
    d_parameters: np.ndarray
    d_local: np.ndarray
    d_joints: np.ndarray


@dataclass(frozen=True)
class Positioner:
    """A positioner's nominal geometry. ``dh`` (m, 4): a, alpha, d, theta per joint (m, rad); ``placement``
    (x, y, z m, rx, ry, rz rad); ``lower``/``upper`` joint limits (rad); ``fixed`` the default fixed set
    (None: :meth:`default_fixed`'s rule) and ``fixed_by`` where it was given when not in the positioner's
    file (an experiment's ``[positioner] fixed``)."""

    name: str
    dh: tuple[tuple[float, float, float, float], ...]
    placement: tuple[float, float, float, float, float, float]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    description: str = ""
    fixed: tuple[str, ...] | None = None
    path: str | None = None
    fixed_by: str | None = None

    @property
    def n_joints(self) -> int:
        return len(self.dh)

    @property
    def joint_columns(self) -> tuple[str, ...]:
        """The ``poses.csv`` columns of its readings: ``e1`` .. ``em``."""
        return tuple(f"e{i + 1}" for i in range(self.n_joints))

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Every parameter: the DH ones joint by joint, then the placement."""
        return tuple(f"{PREFIX}{k}{i + 1}" for i in range(self.n_joints) for k in DH_KEYS) + placement_names()

    @property
    def parameters(self) -> dict[str, float]:
        values = [v for row in self.dh for v in row] + list(self.placement)
        return dict(zip(self.parameter_names, values, strict=True))

    def value(self, name: str) -> float:
        try:
            return self.parameters[name]
        except KeyError:
            raise ModelError(f"positioner '{self.name}' has no parameter '{name}' "
                             f"(it has {', '.join(self.parameter_names)})") from None

    def parameter_vector(self, names: Iterable[str]) -> np.ndarray:
        p = self.parameters
        return np.array([p[n] for n in names], dtype=float)

    def check_names(self, names: Iterable[str]) -> tuple[str, ...]:
        names = tuple(names)
        for n in names:
            self.value(n)
        return names

    def with_parameters(self, values: Mapping[str, float]) -> "Positioner":
        """This positioner with the named parameters set (m, rad)."""
        p = self.parameters
        for name, v in values.items():
            self.value(name)
            p[name] = float(v)
        m = self.n_joints
        dh = tuple(tuple(p[f"{PREFIX}{k}{i + 1}"] for k in DH_KEYS) for i in range(m))
        return replace(self, dh=dh, placement=tuple(p[n] for n in placement_names()))  # type: ignore[arg-type]

    def default_fixed(self) -> tuple[str, ...]:
        """The parameters held at nominal unless told otherwise: the file's ``fixed`` (a one-axis positioner's
        file must give it), else the first joint's ``d``, ``theta`` and the last joint's ``a``, ``alpha``,
        ``d``, ``theta``."""
        if self.fixed is not None:
            return self.fixed
        m = self.n_joints
        return (f"{PREFIX}d1", f"{PREFIX}theta1") + tuple(f"{PREFIX}{k}{m}" for k in DH_KEYS)

    def fixed_reason(self, name: str) -> str:
        """Why a default-fixed parameter is held: for two or more axes the first joint's ``d``, ``theta`` and the
        last joint's four cannot be seen by a ball-bar; any other is held because a fixed set names it."""
        m = self.n_joints
        if m >= 2 and name in (f"{PREFIX}d1", f"{PREFIX}theta1"):
            return "they move the gimbal as the placement does, along and about the first axis"
        if m >= 2 and name in tuple(f"{PREFIX}{k}{m}" for k in DH_KEYS):
            return "they move the gimbal as its point in the last frame, the fixture coordinates, does"
        return f"in {self.fixed_by}" if self.fixed_by else f"in the fixed set of positioner '{self.name}'"

    def in_limits(self, e: np.ndarray, tol: float = 0.0) -> np.ndarray:
        e = np.atleast_2d(e)
        return np.all((e >= np.asarray(self.lower) - tol) & (e <= np.asarray(self.upper) + tol), axis=1)

    def fixture_points(self, e: np.ndarray, local: np.ndarray, names: Iterable[str] = ()) -> FixturePoints:
        """The gimbal point ``local`` (N, 3) or (3,) m in the last frame carried to the robot's base frame at
        the readings ``e`` (N, m) rad, with its derivatives (on ``names``, the local point and the readings)."""
        e = np.atleast_2d(np.asarray(e, dtype=float))
        n, m = e.shape
        if m != self.n_joints:
            raise ModelError(f"positioner '{self.name}' has {self.n_joints} joints; got readings of {m}")
        local = np.broadcast_to(np.asarray(local, dtype=float), (n, 3))
        names = tuple(names)
        # the chain in the positioner's base frame: origins o_i and axes x_i, z_i of frames 0..m
        rot = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        org = np.zeros((n, 3))
        origins, xs, zs = [org], [rot[:, :, 0]], [rot[:, :, 2]]
        for i, (a, alpha, d, theta) in enumerate(self.dh):
            q = e[:, i] + theta
            cq, sq = np.cos(q), np.sin(q)
            ca, sa = math.cos(alpha), math.sin(alpha)
            a_rot = np.empty((n, 3, 3))
            a_rot[:, 0] = np.column_stack([cq, -sq * ca, sq * sa])
            a_rot[:, 1] = np.column_stack([sq, cq * ca, -cq * sa])
            a_rot[:, 2] = np.array([0.0, sa, ca])
            a_pos = np.column_stack([a * cq, a * sq, np.full(n, d)])
            org = org + np.einsum("nij,nj->ni", rot, a_pos)
            rot = np.einsum("nij,njk->nik", rot, a_rot)
            origins.append(org)
            xs.append(rot[:, :, 0])
            zs.append(rot[:, :, 2])
        p = org + np.einsum("nij,nj->ni", rot, local)  # in the positioner's base frame
        x, y, z, rx, ry, rz = self.placement
        r0 = rotation(rx, ry, rz)
        centre = np.array([x, y, z]) + p @ r0.T
        d_joint_local = np.empty((n, 3, m))
        for i in range(m):
            d_joint_local[:, :, i] = np.cross(zs[i], p - origins[i])
        d_joints = np.einsum("ij,njm->nim", r0, d_joint_local)
        d_local = np.einsum("ij,njk->nik", r0, rot)
        d_par = np.zeros((n, 3, len(names)))
        for c, name in enumerate(names):
            key = name[len(PREFIX):] if is_positioner_name(name) else ""
            if key in ("x", "y", "z"):
                d_par[:, "xyz".index(key), c] = 1.0
                continue
            if key in ("rx", "ry", "rz"):
                factors = [_rz(rz), _ry(ry), _rx(rx)]
                k = "zyx".index(key[1])
                factors.insert(k + 1, _GEN[key[1]])
                dr = factors[0] @ factors[1] @ factors[2] @ factors[3]
                d_par[:, :, c] = p @ dr.T
                continue
            kind = key.rstrip("0123456789")
            if kind not in DH_KEYS or not key[len(kind):].isdigit() or not 1 <= int(key[len(kind):]) <= m:
                self.value(name)  # raises, naming the parameters it has
            i = int(key[len(kind):])  # 1-based joint: frames i-1 (before) and i (after)
            if kind == "theta":
                v = np.cross(zs[i - 1], p - origins[i - 1])
            elif kind == "d":
                v = zs[i - 1]
            elif kind == "a":
                v = xs[i]
            else:
                v = np.cross(xs[i], p - origins[i])
            d_par[:, :, c] = v @ r0.T
        return FixturePoints(centre=centre, d_parameters=d_par, d_local=d_local, d_joints=d_joints)

    def to_dict(self) -> dict[str, Any]:
        """The positioner as a TOML-able mapping (the form :func:`positioner_from_dict` reads)."""
        out: dict[str, Any] = {"name": self.name, "placement": list(self.placement[:3]),
                               "placement_rotation": list(self.placement[3:])}
        if self.description:
            out["description"] = self.description
        if self.fixed is not None:
            out["fixed"] = list(self.fixed)
        out["joint"] = [{"a": a, "alpha": al, "d": d, "theta": th, "limits": [lo, hi]}
                        for (a, al, d, th), lo, hi in zip(self.dh, self.lower, self.upper, strict=True)]
        return out


# ------------------------------------------------------------------------- files
def builtin_positioners() -> list[str]:
    """Names of the positioners shipped with graphcal."""
    root = resources.files("graphcal.robot.positioners")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_positioner(spec: str | Path, base_dir: Path | str | None = None) -> Positioner:
    """A positioner by built-in name (``"positioner2"``) or TOML path (relative to ``base_dir``)."""
    text_spec = str(spec)
    if not text_spec.endswith(".toml") and "/" not in text_spec and "\\" not in text_spec:
        names = builtin_positioners()
        if text_spec.lower() not in names:
            raise ModelError(f"unknown positioner '{text_spec}': built-in positioners are {', '.join(names)}; "
                             "or give the path to a positioner TOML file")
        text = resources.files("graphcal.robot.positioners").joinpath(f"{text_spec.lower()}.toml").read_text()
        return positioner_from_toml_text(text, f"<built-in positioner {text_spec.lower()}>")
    path = Path(spec)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if not path.is_file():
        raise ModelError(f"{path}: no such positioner file")
    pos = positioner_from_toml_text(read_text(path), str(path))
    return replace(pos, path=str(path))


def positioner_from_toml_text(text: str, origin: str) -> Positioner:
    """Parse positioner TOML text; ``origin`` names the file in error messages."""
    return positioner_from_dict(toml_tables(text, origin), origin)


def _num(value: Any, what: str) -> float:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 1e308:  # beyond a float's range
        raise ModelError(f"{what} must be finite, got an integer of {len(str(abs(value)))} digits")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ModelError(f"{what} must be a finite number, got {_shown(value)}")
    return float(value)


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _angle(table: Mapping[str, Any], key: str, what: str) -> float:
    if f"{key}_deg" in table:
        return math.radians(_num(table[f"{key}_deg"], f"{what} '{key}_deg'"))
    return _num(table.get(key, 0.0), f"{what} '{key}'")


def _triple(value: Any, what: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise ModelError(f"{what} must be [x, y, z], got {_shown(value)}")
    return tuple(_num(v, what) for v in value)  # type: ignore[return-value]


def positioner_from_dict(data: Mapping[str, Any], origin: str) -> Positioner:
    """A :class:`Positioner` from a positioner file's tables: ``name``, ``placement = [x, y, z]`` (m),
    ``placement_rotation = [rx, ry, rz]`` (rad, or ``placement_rotation_deg``), ``[[joint]]`` with ``a``,
    ``alpha``, ``d``, ``theta`` (or ``alpha_deg``, ``theta_deg``) and ``limits`` (or ``limits_deg``), and
    optionally ``fixed`` (the default fixed set)."""
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise ModelError(f"{origin}: 'name' must name the positioner")
    joints = data.get("joint")
    if not isinstance(joints, list) or not 1 <= len(joints) <= 2 or not all(isinstance(j, dict) for j in joints):
        raise ModelError(f"{origin}: a positioner has one or two [[joint]] tables")
    dh, lower, upper = [], [], []
    for i, joint in enumerate(joints):
        what = f"{origin}: joint {i + 1}"
        a, d = (LINK.check(_num(joint.get(k, 0.0), f"{what} '{k}'"), f"{what} '{k}'", ModelError) for k in "ad")
        dh.append((a, _angle(joint, "alpha", what), d, _angle(joint, "theta", what)))
        key = "limits_deg" if "limits_deg" in joint else "limits"
        lim = joint.get(key)
        if not isinstance(lim, list) or len(lim) != 2:
            raise ModelError(f"{what} needs 'limits' (rad) or 'limits_deg' as [lower, upper]")
        lo, hi = (_num(v, f"{what} '{key}'") for v in lim)
        if key == "limits_deg":
            lo, hi = math.radians(lo), math.radians(hi)
        if not lo < hi:
            raise ModelError(f"{what} '{key}': lower {_shown(lim[0])} must be below upper {_shown(lim[1])}")
        lower.append(lo)
        upper.append(hi)
    xyz = tuple(POSITION.check(v, f"{origin}: 'placement' {k}", ModelError)
                for k, v in zip("xyz", _triple(data.get("placement"), f"{origin}: 'placement' (m)"), strict=True))
    if "placement_rotation_deg" in data:
        rot = tuple(math.radians(v) for v in _triple(data["placement_rotation_deg"],
                                                     f"{origin}: 'placement_rotation_deg'"))
    else:
        rot = _triple(data.get("placement_rotation", [0.0, 0.0, 0.0]), f"{origin}: 'placement_rotation' (rad)")
    pos = Positioner(name=name, dh=tuple(dh), placement=(*xyz, *rot), lower=tuple(lower), upper=tuple(upper),
                     description=str(data.get("description", "")))
    fixed = data.get("fixed")
    if fixed is None and pos.n_joints == 1:
        raise ModelError(f"{origin}: a one-axis positioner names its fixed set (fixed = [...]): its joint's four "
                         "DH parameters and the two placement parameters along and about its axis (pos_z, pos_rz "
                         "for a vertical axis), which its gimbal point absorbs")
    if fixed is not None:
        if not isinstance(fixed, list) or not all(isinstance(f, str) for f in fixed):
            raise ModelError(f"{origin}: 'fixed' must be a list of positioner parameter names")
        try:
            pos = replace(pos, fixed=pos.check_names(fixed))
        except ModelError as exc:
            raise ModelError(f"{origin}: fixed: {exc}") from None
    return pos
