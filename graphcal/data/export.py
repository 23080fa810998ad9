"""Export of a calibrated model: robot TOML, URDF, and a table of changes.

The calibrated model comes from a result JSON (``graphcal solve --json``):
its ``model`` block (the full identified kinematics, ``docs/dataset-format.md``)
applied to the nominal robot named by its ``robot`` entry (a built-in name
or a robot TOML path), which supplies everything the result does not carry
(joint limits, gear ratios, masses, spring constants). Spring constants
estimated in the graph (``spring_constants`` block) replace the nominal
ones.

Three exports, all written atomically:

- :func:`robot_toml`: a robot TOML file in graphcal's own format
  (:meth:`graphcal.robot.model.RobotModel.to_dict`), every identified value at
  full precision, citing the source result. It loads back with
  ``load_robot(path)`` (or ``robot = "path"`` in ``experiment.toml``) to
  exactly the same parameters. The top-level ``nominal_robot`` key names
  the nominal model, so ``graphcal verify calibrated.toml`` can compare
  against it; graphcal's loader ignores the key otherwise.
- :func:`urdf`: one revolute joint per DH joint, origins ``xyz rpy`` from
  the constant parts of the joint transforms, rotation about the joint's
  local ``z``, and a fixed joint to a ``ball`` link at the tool point (see
  :func:`joint_origins` for the folding). Chaining the URDF joints
  reproduces :func:`graphcal.robot.kinematics.forward` exactly (both standard
  and modified DH, and Hayati ``beta``); URDF joint zero is the
  controller's zero (the joint offsets ``theta_i`` are folded into the
  origins).
- :func:`changes_table`: plain text, one line per parameter: nominal and
  calibrated value in mm or deg (what controllers take) and the change in
  um or mrad, with the result's std and ``(fixed)``.

Command line::

    graphcal export RESULT.json [--toml OUT.toml] [--urdf OUT.urdf] [--changes OUT.txt] [--nominal NAME]

Without any output flag the table of changes is printed.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence
from xml.sax.saxutils import quoteattr

import numpy as np
import tomli_w

from graphcal.errors import GraphcalError, ModelError, param
from graphcal.robot.chain import FORMULAS, TOOL_NAMES, finite_list
from graphcal.robot.files import has_urdf_suffix, load_robot, looks_like_path
from graphcal.robot.geometry import check_dimensions
from graphcal.robot.model import RobotModel, is_angle
from graphcal.robot.urdf import calibrated_urdf, matrix_rpy


# ============================================================ loading results
class Calibration(Protocol):
    """What an export (and a verification, a compensation) takes of a calibration: a result read from its file
    (``CalibrationResult.read``, :mod:`graphcal.estimation.result`) is one. SI units."""

    @property
    def nominal(self) -> RobotModel:
        """The nominal robot."""

    @property
    def calibrated(self) -> RobotModel:
        """The nominal robot with the identified kinematics and the estimated spring constants in."""

    @property
    def nominal_spec(self) -> str:
        """How the nominal was named: a built-in name or an absolute path."""

    @property
    def source(self) -> str:
        """The result file it was read from ("" for a result in memory)."""

    @property
    def dataset_name(self) -> str: ...

    @property
    def dataset_path(self) -> str: ...

    @property
    def converged(self) -> bool: ...

    @property
    def n_poses(self) -> int: ...

    @property
    def residual_rms(self) -> float:
        """m"""

    @property
    def status(self) -> str: ...

    def parameter_rows(self) -> Mapping[str, Mapping[str, Any]]:
        """Per parameter its ``nominal``, ``estimate``, ``stddev`` and ``fixed``."""


def calibration_name(cal: Calibration) -> str:
    """How messages and reports name a calibration: its result file, or for a result in memory its dataset."""
    return cal.source or f"the calibration of {cal.dataset_name or 'a dataset'} in memory"


def parameter_stddev(cal: Calibration) -> dict[str, float]:
    """The marginal std of every robot parameter with a finite one (m, rad; 0 for fixed)."""
    rows = cal.parameter_rows()
    return {name: float(rows[name]["stddev"]) for name in cal.nominal.parameter_names
            if math.isfinite(float(rows[name]["stddev"]))}


def fixed_parameters(cal: Calibration) -> set[str]:
    """Names of the robot parameters the calibration held fixed."""
    rows = cal.parameter_rows()
    return {name for name in cal.nominal.parameter_names if rows[name]["fixed"]}


def _locate(spec: str, bases: Sequence[Path]) -> Path:
    """A robot path: a relative one is tried against ``bases`` in turn, then as given (current directory)."""
    path = Path(spec)
    if not path.is_absolute():
        for base in bases:
            if (base / path).is_file():
                return base / path
    return path


def resolve_robot(spec: str, bases: Sequence[Path], **links: str) -> tuple[RobotModel, str]:
    """Load a robot spec (built-in name, TOML or URDF path; a URDF's ``tip``/``base`` links in ``links``);
    returns the model and its name or absolute path.

    A relative path is tried against ``bases`` in turn, then as given (current directory).
    """
    if looks_like_path(spec):
        path = _locate(spec, bases)
        model = load_robot(path, **links)
        return model, str(path.resolve())
    return load_robot(spec), spec


def model_from_block(nominal: RobotModel, block: Mapping[str, Any], origin: str) -> RobotModel:
    """The nominal robot with a result-contract ``model`` block applied.

    Parameters
    ----------
    nominal : RobotModel
        Supplies limits, masses, gear ratios and the parameters the block lacks.
    block : mapping
        ``{"convention": "dh" | "mdh" | [per joint], "joints": [{a, alpha, d, theta, beta}, ...],
        "tool": [x, y, z]}``, m and rad.
    origin : str
        Names the block in error messages (e.g. ``"result.json: model"``).
    """
    if not isinstance(block, Mapping):
        raise ModelError(f"{origin}: must be a table with 'convention', 'joints' and 'tool'")
    joints = block.get("joints")
    if not isinstance(joints, list) or not joints:
        raise ModelError(f"{origin}: 'joints' must be a non-empty list of {{a, alpha, d, theta}} tables")
    n = len(joints)
    if n != nominal.n_joints:
        raise ModelError(f"{origin}: has {n} joints, the nominal robot '{nominal.name}' has {nominal.n_joints}")
    conv = block.get("convention", "dh")
    chain = nominal.chain
    if (conv == "urdf") != (chain.kind == "urdf"):
        raise ModelError(f"{origin}: convention {conv!r} does not match the robot '{nominal.name}' "
                         f"({chain.description})")
    joined = chain.from_block(joints, conv, origin)
    return check_dimensions(replace(joined, tool=_tool(block, nominal, origin)), origin)


def _tool(block: Mapping[str, Any], nominal: RobotModel, origin: str) -> tuple[float, float, float]:
    tool = block.get("tool", list(nominal.tool))
    if not finite_list(tool, 3):
        raise ModelError(f"{origin}: 'tool' must be [x, y, z] in m")
    return tuple(float(v) for v in tool)  # type: ignore[return-value]


def with_spring_estimates(model: RobotModel, block: Any, nominal: RobotModel) -> RobotModel:
    """``model`` with the estimates of a result's ``spring_constants`` block put in: as its motor-side
    spring constants, or, on a robot whose file gives arm-side compliances and no spring constants, as its
    compliances (estimated against the robot's gravity torques, ``graphcal.estimation.gravity_load``)."""
    if nominal.compliance is not None and nominal.spring_constant is None:
        estimated = spring_estimates(block, replace(nominal, spring_constant=nominal.compliance))
        return replace(model, compliance=estimated)
    return replace(model, spring_constant=spring_estimates(block, nominal))


def spring_estimates(block: Any, nominal: RobotModel) -> tuple[float, ...] | None:
    """The nominal spring constants with the estimates of a result's ``spring_constants`` block
    (``{"spring<i>": {"estimate": ...}}``) put in."""
    if not isinstance(block, Mapping) or not block:
        return nominal.spring_constant
    k = list(nominal.spring_constant) if nominal.spring_constant is not None else [math.nan] * nominal.n_joints
    for name, entry in block.items():
        if not (isinstance(name, str) and name.startswith("spring") and name[6:].isdigit()):
            continue
        i = int(name[6:]) - 1
        if 0 <= i < nominal.n_joints and isinstance(entry, Mapping) and isinstance(entry.get("estimate"), (int, float)):
            k[i] = float(entry["estimate"])
    if any(math.isnan(v) for v in k):
        return nominal.spring_constant
    return tuple(k)


#: Nominal values (m or rad) of the result and of a --nominal robot must agree to this.
NOMINAL_TOLERANCE = 1e-9


def _check_same_nominal(path: Path, data: Mapping[str, Any], model: RobotModel, spec: str) -> None:
    """Refuse a --nominal robot whose nominal parameters are not the ones the result was solved from."""
    params = data.get("parameters")
    if not isinstance(params, dict):
        return
    names = [n for n in params if isinstance(params[n], dict) and "nominal" in params[n]]
    if len(names) != len(model.parameter_names) or set(names) != set(model.parameter_names):
        raise GraphcalError(f"{path}: {param('nominal')} {spec} has parameters {len(model.parameter_names)} "
                            f"({model.n_joints} joints); the result has {len(names)}: not the robot it was solved for")
    for name in model.parameter_names:
        recorded, given = float(params[name]["nominal"]), model.value(name)
        if not math.isclose(recorded, given, rel_tol=NOMINAL_TOLERANCE, abs_tol=NOMINAL_TOLERANCE):
            raise GraphcalError(f"{path}: {param('nominal')} {spec} has {name} = {given:.9g}, the result was solved "
                                f"from a nominal {name} = {recorded:.9g}: not the robot it was solved for")


def nominal_and_calibrated(data: Mapping[str, Any], path: Path, nominal: str | None = None, *,
                           nominal_model: RobotModel | None = None, springs: bool = True,
                           ) -> tuple[RobotModel, RobotModel, str]:
    """The nominal model, the calibrated model and how the nominal was named, of the result JSON ``data``.

    The one place a result's models are rebuilt (``CalibrationResult.from_json`` and ``read``). ``nominal`` overrides
    the result's ``robot`` (checked to be the robot it was solved for); ``nominal_model``
    is the nominal model itself when the file records it in full (the nominal's name is still located, as a
    relative robot path is: next to the dataset the result was solved from, then next to the result). ``springs`` puts
    the estimated spring constants into the calibrated model (what an export writes); a result's ``identified`` model
    keeps the nominal ones, as the solve does.
    """
    spec = nominal if nominal is not None else data.get("robot")
    if not isinstance(spec, str) or not spec:
        raise GraphcalError(f"{path}: no 'robot' entry naming the nominal model; give one ({param('nominal')})")
    bases = []
    dataset_path = data.get("dataset_path")
    if nominal is None and isinstance(dataset_path, str) and dataset_path:
        bases.append(Path(dataset_path))
    bases.append(path.parent)
    if nominal_model is not None and nominal is None:
        nominal_spec = str(_locate(spec, bases).resolve()) if looks_like_path(spec) else spec
    else:
        block = data.get("model")
        links = {k: block[k] for k in ("tip", "base") if isinstance(block, Mapping) and isinstance(block.get(k), str)
                 and block[k] and has_urdf_suffix(spec)}
        try:
            nominal_model, nominal_spec = resolve_robot(spec, bases, **links)
        except GraphcalError as exc:
            raise GraphcalError(f"{path}: nominal robot: {exc}") from None
    if nominal is not None:
        _check_same_nominal(path, data, nominal_model, spec)
    if "model" in data:
        calibrated = model_from_block(nominal_model, data["model"], f"{path}: 'model'")
    elif "dh" in data and nominal_model.is_standard_six_axis:
        dh = np.asarray(data["dh"], dtype=float)
        if dh.shape != (6, 4) or not np.all(np.isfinite(dh)):
            raise GraphcalError(f"{path}: 'dh' must be a 6x4 table [a, alpha, d, theta] in m and rad")
        calibrated = replace(nominal_model, a=tuple(dh[:, 0]), alpha=tuple(dh[:, 1]), d=tuple(dh[:, 2]),
                             theta=tuple(dh[:, 3]))
    else:
        raise GraphcalError(f"{path}: no 'model' block: not the result JSON graphcal solve writes")
    if springs:
        calibrated = with_spring_estimates(calibrated, data.get("spring_constants"), nominal_model)
    return nominal_model, calibrated, nominal_spec


# ================================================================ robot TOML
def export_summary(cal: Calibration) -> str:
    """One line naming the calibration: its file, dataset, poses, residual rms and status."""
    parts = [f"result {cal.source}" if cal.source else calibration_name(cal)]
    if cal.dataset_name:
        parts.append(f"dataset {cal.dataset_name}")
    parts.append(f"{cal.n_poses} poses")
    if math.isfinite(cal.residual_rms):
        parts.append(f"residual rms {cal.residual_rms * 1e6:.1f} um")
    parts.append(f"status {getattr(cal.status, 'value', cal.status)}")
    return ", ".join(parts)


def exported_model(cal: Calibration) -> RobotModel:
    """The calibrated model with the name, description and source the export writes."""
    nominal = cal.nominal
    return replace(
        cal.calibrated,
        name=f"{nominal.name}-calibrated",
        description=f"{nominal.description or nominal.name}, calibrated by graphcal".strip(),
        source=f"Identified by graphcal ({export_summary(cal)}); nominal model {cal.nominal_spec}: "
               f"{nominal.source}".strip(),
    )


def robot_toml(cal: Calibration) -> str:
    """Robot TOML text of the calibrated model (full precision; loads back exactly).

    ``load_robot(path)`` of the written file equals :func:`exported_model`
    field for field. ``nominal_robot`` (the nominal's built-in name or
    absolute path) and the ``[calibration]`` table (source result, dataset,
    residual) are extra keys the robot loader ignores.
    """
    model = exported_model(cal)
    data = model.to_dict()
    joints = data.pop("joint")
    data["nominal_robot"] = cal.nominal_spec
    calib: dict[str, Any] = {"result": str(Path(cal.source).resolve()), "dataset": cal.dataset_name,
                             "dataset_path": cal.dataset_path, "status": getattr(cal.status, "value", cal.status),
                             "n_poses": cal.n_poses}
    if math.isfinite(cal.residual_rms):
        calib["residual_rms"] = cal.residual_rms
    calib["converged"] = cal.converged
    data["calibration"] = calib
    data["joint"] = joints
    header = (
        "# Calibrated robot model written by graphcal export (SI: m, rad).\n"
        f"# Source: {export_summary(cal)}.\n"
        "# Load with robot = \"<this file>\" in experiment.toml or graphcal.load_robot(path).\n"
    )
    return header + tomli_w.dumps(data)


# ====================================================================== URDF
def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def _trans(axis: int, value: float) -> np.ndarray:
    m = np.eye(4)
    m[axis, 3] = value
    return m


def joint_origins(model: RobotModel) -> tuple[list[np.ndarray], np.ndarray]:
    """Constant joint origins (4, 4) that, chained with ``Rot_z(q_i)``, give the tool frame.

    The chain ``A_1 ... A_n Trans(tool)`` is split at every joint rotation
    ``Rot_z(q_i)``: everything before it since the previous joint rotation,
    including ``Rot_z(theta_i)``, is joint i's origin. For standard DH,
    ``O_1 = Rot_z(theta_1)`` and
    ``O_i = Trans_z(d_{i-1}) Trans_x(a_{i-1}) Rot_x(alpha_{i-1}) Rot_y(beta_{i-1}) Rot_z(theta_i)``;
    for modified DH ``O_i = Trans_z(d_{i-1}) Rot_x(alpha_i) Trans_x(a_i) Rot_y(beta_i) Rot_z(theta_i)``
    (``d_0 = 0``). What follows the last joint rotation, up to the tool
    point, is the fixed ``ball`` joint.

    Returns
    -------
    origins : list of n (4, 4) arrays, m
        ``O_i`` such that ``forward(model, q) = O_1 Rz(q_1) O_2 Rz(q_2) ... O_n Rz(q_n) T_ball``.
    ball : (4, 4) array, m
        ``T_ball``: the constant transform from the last joint frame to the tool frame.
    """
    origins: list[np.ndarray] = []
    current = np.eye(4)
    for steps in model.chain.motions:
        for step in steps:
            current = current @ (_rot(step.axis, step.value) if step.kind == "rot" else _trans(step.axis, step.value))
            if step.joint:
                origins.append(current)
                current = np.eye(4)
    current = current @ np.vstack([np.column_stack([np.eye(3), model.tool]), [0.0, 0.0, 0.0, 1.0]])
    return origins, current


def _numbers(values: Sequence[float]) -> str:
    return " ".join(repr(float(v) + 0.0) for v in values)


def _origin_xml(t: np.ndarray) -> str:
    return f'<origin xyz="{_numbers(t[:3, 3])}" rpy="{_numbers(matrix_rpy(t[:3, :3]))}"/>'


def urdf(model: RobotModel, name: str | None = None, source: str = "") -> str:
    """URDF text of ``model``: links ``base_link``, ``link1..linkn``, ``ball``.

    A model read from a URDF gets its own file back instead, with only the
    changed joint origins and the tip written (:func:`graphcal.robot.urdf.calibrated_urdf`).

    Joint ``joint<i>`` is revolute about its local z with ``<origin>`` from
    :func:`joint_origins`, limits from the model (rad). Effort and velocity
    limits are not known to graphcal: they are written as 0 and must be
    taken from the robot's data sheet before the file drives a simulator.
    ``ball_joint`` is fixed; the ``ball`` link's frame is graphcal's tool
    frame (origin at the tool point, axes of the last DH frame). Numbers
    are written at full precision (m, rad).
    """
    if model.chain.kind == "urdf":
        return calibrated_urdf(model)
    origins, ball = joint_origins(model)
    robot_name = name or model.name
    lines = ['<?xml version="1.0"?>']
    lines.append(f"<!-- {model.name}: written by graphcal export; lengths in m, angles in rad. -->")
    if source:
        lines.append(f"<!-- Source: {source.replace('--', '- -')} -->")
    lines.append("<!-- Joint zero is the controller's zero: the DH joint offsets theta_i are in the origins. -->")
    lines.append("<!-- effort and velocity limits are placeholders (0): take them from the data sheet. -->")
    lines.append(f"<robot name={quoteattr(robot_name)}>")
    links = ["base_link"] + [f"link{i + 1}" for i in range(model.n_joints)] + ["ball"]
    for link in links:
        lines.append(f'  <link name="{link}"/>')
    for i, origin in enumerate(origins):
        lines.append(f'  <joint name="joint{i + 1}" type="revolute">')
        lines.append(f'    <parent link="{links[i]}"/>')
        lines.append(f'    <child link="{links[i + 1]}"/>')
        lines.append(f"    {_origin_xml(origin)}")
        lines.append('    <axis xyz="0 0 1"/>')
        lines.append(f'    <limit lower="{repr(model.lower[i])}" upper="{repr(model.upper[i])}" effort="0" '
                     'velocity="0"/>')
        lines.append("  </joint>")
    lines.append('  <joint name="ball_joint" type="fixed">')
    lines.append(f'    <parent link="{links[-2]}"/>')
    lines.append('    <child link="ball"/>')
    lines.append(f"    {_origin_xml(ball)}")
    lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


# =========================================================== changes table
def changes_table(
    nominal: RobotModel,
    calibrated: RobotModel,
    stddev: Mapping[str, float] | None = None,
    fixed: set[str] | None = None,
    source: str = "",
) -> str:
    """Plain-text table of every parameter: nominal, calibrated, change.

    One line per parameter, joint by joint (``a_i, alpha_i, d_i, theta_i[, beta_i]``),
    then the tool offset. Values in mm (lengths) or deg (angles) as a
    controller takes them, 4 and 6 decimals; the change in um or mrad,
    with the result's std in the same unit, or ``(fixed)``.
    """
    stddev = dict(stddev or {})
    fixed = set(fixed or ())
    names: list[str] = []
    for i, row in enumerate(nominal.chain.joint_rows):
        names += [*row, *dict.fromkeys(nominal.chain.extras(i) + calibrated.chain.extras(i))]
    names += TOOL_NAMES
    conv = sorted(set(calibrated.convention))
    lines = [f"# Changes of {calibrated.name} against nominal {nominal.name}, for entering in a robot controller."]
    if source:
        lines.append(f"# Source: {source}.")
    for c in conv:
        lines.append(f"# {c}: {FORMULAS[c]}")
    lines.append("# Values in mm (lengths) and deg (angles); change = calibrated - nominal in um and mrad.")
    width = max(10, *(len(n) for n in names))
    lines.append(f"{'parameter':<{width}} {'unit':<4} {'nominal':>16} {'calibrated':>16} {'change':>12} {'':<4} "
                 f"{'stddev':>10}")
    for name in names:
        angle = is_angle(name)
        # a Hayati rotation one of the two models does not declare is zero in it
        nom = nominal.value(name) if name in nominal.parameter_names else 0.0
        cal = calibrated.value(name) if name in calibrated.parameter_names else 0.0
        show, small, unit, small_unit, digits = (
            (math.degrees, 1e3, "deg", "mrad", 6) if angle else ((lambda v: v * 1e3), 1e6, "mm", "um", 4)
        )
        change = (cal - nom) * small
        if name in fixed:
            std = "(fixed)"
        elif name in stddev:
            std = f"{stddev[name] * small:10.3f}"
        else:
            std = ""
        lines.append(f"{name:<{width}} {unit:<4} {show(nom):>16.{digits}f} {show(cal):>16.{digits}f} "
                     f"{change:>+12.3f} {small_unit:<4} {std:>10}")
    if calibrated.spring_constant is not None and nominal.spring_constant is not None \
            and calibrated.spring_constant != nominal.spring_constant:
        lines.append("# Spring constants (rad/(N m), motor side):")
        for i, (kn, kc) in enumerate(zip(nominal.spring_constant, calibrated.spring_constant, strict=True)):
            lines.append(f"{f'spring{i + 1}':<10} {'':<4} {kn:>16.6g} {kc:>16.6g}")
    return "\n".join(lines) + "\n"


# ======================================================================= CLI




