"""Verification of a calibrated model with an external measurement system (thesis 5.5).

The robot is sent to joint positions (``MoveAbsJ``); an external system (a
laser tracker, an optical CMM such as the thesis's Nikon K600) measures
where the tool really is, in its own frame. :func:`verify` predicts the
same poses with the nominal and with the calibrated model, fits each
model's unknown base frame (and tool frame) to the measurements, and
reports the remaining errors in the layout of thesis Tables 5.5-5.7, the
improvement in percent, ISO 9283 pose accuracy over repeated visits, and
plots like Figs 5.11-5.13.

The stage, bottom up:

- :mod:`graphcal.verification.data`: the verification CSV (its format) and the
  model(s) to verify (MODEL_OR_RESULT);
- :mod:`graphcal.verification.frames`: each model's best-fit base (and tool)
  frame ("What is fitted");
- :mod:`graphcal.verification.accuracy`: one model's errors (how they are
  measured) and ISO 9283 AP_p / RP_l;
- this module: :func:`verify` and its result, :class:`Verification`.

A simulated measurement of a shadow robot comes from
:mod:`graphcal.simulation.verification`.

Command line::

    graphcal verify MODEL_OR_RESULT VERIFICATION.csv [--nominal NAME] [--plot FILE.png] [--json OUT]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from graphcal.data.compliance import Dynamics, approach_from_velocities
from graphcal.data.dataset import limit_violation
from graphcal.data.tables import located
from graphcal.errors import DatasetError, GraphcalError, param
from graphcal.io import json_number
from graphcal.protocol import Reportable, dataclass_from, plain
from graphcal.robot.files import robot_from_dict
from graphcal.robot.gravity import deflection
from graphcal.robot.kinematics import forward
from graphcal.robot.model import RobotModel
from graphcal.units import ANGLE, LINK, MM, MRAD, POSITION
from graphcal.verification.accuracy import ModelErrors, improvement, position_accuracy, thesis_improvement
from graphcal.verification.data import ModelsToVerify, VerificationData
from graphcal.verification.frames import FrameFit, fit_frames

#: Table rows: (key, label, scale, unit).
_TABLE_ROWS = (
    ("dpx", "|dpx| mean", MM, "mm"), ("dpy", "|dpy| mean", MM, "mm"), ("dpz", "|dpz| mean", MM, "mm"),
    ("dp_mean", "|dp| mean", MM, "mm"), ("dp_rms", "|dp| rms", MM, "mm"), ("dp_max", "|dp| max", MM, "mm"),
    ("dgx", "|dgx| mean", MRAD, "mrad"), ("dgy", "|dgy| mean", MRAD, "mrad"), ("dgz", "|dgz| mean", MRAD, "mrad"),
    ("dg_mean", "|dg| mean", MRAD, "mrad"), ("dg_rms", "|dg| rms", MRAD, "mrad"), ("dg_max", "|dg| max", MRAD, "mrad"),
    ("ap_max", "AP_p max", MM, "mm"), ("ap_mean", "AP_p mean", MM, "mm"),
)


#: The fields of :class:`ModelErrors` a verification's JSON keeps besides its model.
_ERROR_FIELDS = ("label", "fit", "predicted", "predicted_rotation", "position_error", "orientation_error", "accuracy")


def _model(data: Mapping[str, Any]) -> RobotModel:
    """A robot model from its plain data (:meth:`RobotModel.to_dict` through JSON: an infinite limit is null)."""
    joints = [{**j, "limits": [-math.inf if j["limits"][0] is None else j["limits"][0],
                               math.inf if j["limits"][1] is None else j["limits"][1]]} if "limits" in j else j
              for j in data.get("joints", [])]
    return robot_from_dict({**data, "joints": joints}, "<verification JSON>")


@dataclass(frozen=True, eq=False)
class Verification(Reportable):
    """The verification of one or two models against one measurement file.

    ``results`` holds :class:`ModelErrors` per model, the nominal first.
    ``compliance_applied``: the joints were corrected with ``tau1..taun``
    (eq. 5.1) before the kinematics. ``notes`` are warnings for the report.
    """

    data: VerificationData
    results: tuple[ModelErrors, ...]
    source: str
    compliance_applied: bool = False
    notes: tuple[str, ...] = ()
    #: the dataset whose ``[dynamics]`` (and ``[friction]``) the compliance correction used ("": the models')
    dynamics_source: str = ""
    #: that block had ``[friction]``: the friction (and, with ``approach1..``, the stiction) was filtered first
    friction_filtered: bool = False

    def result(self, label: str) -> ModelErrors:
        """The :class:`ModelErrors` labelled ``label`` ("nominal", "calibrated" or "model")."""
        for r in self.results:
            if r.label == label:
                return r
        raise GraphcalError(f"no model labelled '{label}' in this verification "
                            f"(have {', '.join(r.label for r in self.results)})")

    @property
    def improvement_position(self) -> float | None:
        """Reduction of the mean 3-D position error, calibrated against nominal, percent."""
        if len(self.results) < 2:
            return None
        return improvement(self.results[0].as_dict()["dp_mean"], self.results[-1].as_dict()["dp_mean"])

    @property
    def improvement_orientation(self) -> float | None:
        """Reduction of the mean orientation error |dg|, percent (None without orientations)."""
        if len(self.results) < 2 or self.data.rotvec is None:
            return None
        return improvement(self.results[0].as_dict()["dg_mean"], self.results[-1].as_dict()["dg_mean"])

    @property
    def thesis_improvement_position(self) -> float | None:
        """The thesis's position improvement (5.5): ``1 - ||(mean|dx|, mean|dy|, mean|dz|)||`` ratio, percent."""
        return self._thesis_improvement(("dpx", "dpy", "dpz")) if len(self.results) >= 2 else None

    @property
    def thesis_improvement_orientation(self) -> float | None:
        """The thesis's orientation improvement (5.5), from the per-axis mean ``|dg|``, percent."""
        if len(self.results) < 2 or self.data.rotvec is None:
            return None
        return self._thesis_improvement(("dgx", "dgy", "dgz"))

    def _thesis_improvement(self, keys: tuple[str, str, str]) -> float:
        first, last = self.results[0].as_dict(), self.results[-1].as_dict()
        return thesis_improvement([first[k] for k in keys], [last[k] for k in keys])

    def table(self) -> pd.DataFrame:
        """The numbers of thesis Tables 5.5-5.7 in SI units: one row per model, indexed by its label.

        Columns, in the tables' order (the keys of :meth:`ModelErrors.summary`):
        ``dpx``, ``dpy``, ``dpz`` (mean ``|dp|`` along each base axis), ``dp_mean``,
        ``dp_rms``, ``dp_max`` (3-D ``|dp|``), m; with measured orientations
        ``dgx`` ... ``dg_max`` likewise, rad; with repeated targets ``ap_max``,
        ``ap_mean`` (ISO 9283 AP_p), m. :meth:`report` shows them in mm and mrad
        with the improvement.
        """
        summaries = [r.as_dict() for r in self.results]
        columns = [key for key, *_ in _TABLE_ROWS if key in summaries[0]]
        return pd.DataFrame([[s[key] for key in columns] for s in summaries], columns=columns,
                            index=pd.Index([r.label for r in self.results], name="model"))

    def _report_table(self) -> pd.DataFrame:
        """Thesis Tables 5.5-5.7 as printed: one row per quantity (mm, mrad), one column per model,
        and ``improvement [%]`` when two models are compared."""
        summaries = [r.as_dict() for r in self.results]
        records = []
        index = []
        for key, label, scale, unit in _TABLE_ROWS:
            if key not in summaries[0]:
                continue
            index.append(f"{label} [{unit}]")
            row = [s[key] * scale for s in summaries]
            if len(summaries) == 2:
                row.append(improvement(summaries[0][key], summaries[1][key]))
            records.append(row)
        columns = [r.label for r in self.results] + (["improvement [%]"] if len(summaries) == 2 else [])
        return pd.DataFrame(records, index=index, columns=columns)

    def report(self) -> str:
        """The verification report as plain text: frames, Tables 5.5-5.7, improvement, ISO 9283 AP_p."""
        d = self.data
        parts = [f"{d.n_poses} poses",
                 "positions" + (" and orientations" if d.rotvec is not None else "") + " measured"]
        if d.target is not None:
            parts.append(f"{len(np.unique(d.target))} targets, {d.n_repeated_targets} visited repeatedly")
        if self.compliance_applied and self.dynamics_source:
            parts.append(f"joints corrected for compliance with tau (eq. 5.1) by the [dynamics] of "
                         f"{self.dynamics_source}" + (", friction filtered" if self.friction_filtered else ""))
        elif self.compliance_applied:
            parts.append("joints corrected for compliance with tau (eq. 5.1)")
        lines = [f"Verification of {self.source} on {d.path}: " + ", ".join(parts)]
        lines.append(_frames_heading(self.results[0].fit))
        width = max(len(r.label) for r in self.results)
        lines += [_frame_line(r, width) for r in self.results]
        lines.append("")
        lines.append(self._report_table().to_string(float_format=lambda v: f"{v:.4f}", na_rep="-"))
        if len(self.results) == 2:
            text = f"Improvement of {self.results[1].label} over {self.results[0].label}: position " \
                   f"{self.improvement_position:.2f} % (mean |dp|)"
            if self.improvement_orientation is not None:
                text += f", orientation {self.improvement_orientation:.2f} % (mean |dg|)"
            lines.append("")
            lines.append(text)
            text = (f"Improvement as the thesis computes it (5.5: 1 - |(mean|dx|, mean|dy|, mean|dz|)| / the same "
                    f"of {self.results[0].label}): position {self.thesis_improvement_position:.2f} %")
            if self.thesis_improvement_orientation is not None:
                text += f", orientation {self.thesis_improvement_orientation:.2f} %"
            lines.append(text)
        lines += self._accuracy_lines()
        lines += [f"Note: {note}" for note in self.notes]
        return "\n".join(lines) + "\n"

    def _accuracy_lines(self) -> list[str]:
        """The report's ISO 9283 AP_p / RP_l table per repeated target (with a blank line before it)."""
        acc = [r.accuracy for r in self.results]
        if acc[0] is None:
            return [] if self.data.target is None else ["", "ISO 9283 AP_p: no target is visited twice"]
        lines = ["", f"ISO 9283 position accuracy AP_p (barycentre of the visits - commanded = model prediction) "
                     f"and repeatability RP_l, {len(acc[0].target)} repeated targets:"]
        head = f"  {'target':>6} {'visits':>6} " + " ".join(f"{'AP ' + r.label + ' [mm]':>20}" for r in self.results)
        lines.append(head + f" {'RP [mm]':>10}")
        for k, tid in enumerate(acc[0].target):
            lines.append(f"  {tid:>6} {acc[0].visits[k]:>6} "
                         + " ".join(f"{a.accuracy[k] * MM:>20.4f}" for a in acc if a is not None)
                         + f" {acc[0].repeatability[k] * MM:>10.4f}")
        for name, fn in (("max", np.max), ("mean", np.mean)):
            lines.append(f"  {name:>6} {'':>6} "
                         + " ".join(f"{fn(a.accuracy) * MM:>20.4f}" for a in acc if a is not None)
                         + f" {fn(acc[0].repeatability) * MM:>10.4f}")
        return lines

    def to_json(self) -> dict[str, Any]:
        """The verification in SI units (m, rad), percent for improvements."""
        return {
            "source": self.source,
            "data": self.data.path,
            "n_poses": self.data.n_poses,
            "orientation_measured": self.data.rotvec is not None,
            "compliance_applied": self.compliance_applied,
            "dynamics_source": self.dynamics_source,
            "friction_filtered": self.friction_filtered,
            "models": {r.label: r.to_json() for r in self.results},
            "improvement_percent": {"position": json_number(self.improvement_position),
                                    "orientation": json_number(self.improvement_orientation),
                                    "thesis_position": json_number(self.thesis_improvement_position),
                                    "thesis_orientation": json_number(self.thesis_improvement_orientation)},
            "notes": list(self.notes),
            # everything the report and the table are made of, to read the verification back (from_json)
            "state": {"data": plain(self.data),
                      "results": [{**plain({f: getattr(r, f) for f in _ERROR_FIELDS}),
                                   "model": plain(r.model.to_dict())}
                                  for r in self.results]},
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Verification:
        """The verification :meth:`to_json` wrote."""
        state = data["state"]
        results = tuple(dataclass_from(ModelErrors, r, model=_model(r["model"])) for r in state["results"])
        return cls(data=dataclass_from(VerificationData, state["data"]), results=results, source=data["source"],
                   compliance_applied=bool(data["compliance_applied"]), notes=tuple(data["notes"]),
                   dynamics_source=str(data.get("dynamics_source", "")),
                   friction_filtered=bool(data.get("friction_filtered", False)))


def _frames_heading(fit: FrameFit) -> str:
    """What the report's frames are: fitted to each model, or measured."""
    base = ("Base frame measured (given, the same for every model)" if fit.base_measured else
            "Base frame fitted separately for each model (best fit)")
    tool = ("; tool offset measured (given)" if fit.tool_offset_measured else
            "; tool offset fitted" if fit.tool_offset_fitted else "; tool offset zero (the ball centre)")
    rotation = ("; tool rotation measured (given)" if fit.tool_rotation_measured else
                "; tool rotation fitted" if fit.tool_rotation is not None else "")
    return f"{base}{tool}{rotation} (measurement frame <- robot base):"


def _frame_line(r: ModelErrors, width: int) -> str:
    """One model's best-fit frames as a report line (mm, deg, mrad)."""
    f = r.fit
    rv = Rotation.from_matrix(f.rotation).as_rotvec()
    text = (f"  {r.label:<{width}}  base: translation [{', '.join(f'{v * MM:.3f}' for v in f.translation)}] mm, "
            f"rotation vector [{', '.join(f'{math.degrees(v):.4f}' for v in rv)}] deg")
    if f.tool_offset_fitted or np.any(f.tool_offset):
        text += (f"; tool offset{' (fitted)' if f.tool_offset_fitted else ''} "
                 f"[{', '.join(f'{v * MM:.3f}' for v in f.tool_offset)}] mm")
    if f.tool_rotation is not None:
        tv = Rotation.from_matrix(f.tool_rotation).as_rotvec()
        text += f"; tool rotation [{', '.join(f'{v * MRAD:.3f}' for v in tv)}] mrad"
    return text


def _check_joints(model: RobotModel, data: VerificationData) -> None:
    if data.n_joints != model.n_joints:
        raise DatasetError(
            f"{data.path}: has joint columns q1..q{data.n_joints}, robot '{model.name}' has {model.n_joints} joints"
        )
    found = limit_violation(data.q, model, file=Path(data.path).name)
    if found is not None:
        k, j, what = found
        line = int(data.lines[k]) if data.lines is not None else None
        raise DatasetError(f"{located(data.path, int(data.rows[k]), line, f'q{j + 1}')}: {what} "
                           f"of robot '{model.name}'")


def corrected_joints(model: RobotModel, data: VerificationData, compliance: bool = True,
                     dynamics: Dynamics | None = None) -> np.ndarray:
    """Joint positions for the kinematics: ``q - tau k / G`` when the file has torques.

    With ``dynamics`` (a dataset's ``[dynamics]`` block, :func:`~graphcal.verification.data.load_dynamics`)
    its spring constants and gear ratios, with the friction of its ``[friction]`` block (eq. 3.6 at the
    velocities ``dq1..dqn``, and the stiction at rest with ``approach1..approachn`` or the ``dq``
    history) filtered out of the torques first, as the dataset loader does for the solve. Without, the model's spring
    constants and gear ratios (a result's estimated spring constants when it has them). Without torques, or with
    ``compliance`` False, the readings as they are.
    """
    if data.torques is None or not compliance:
        return np.asarray(data.q)
    if dynamics is not None:
        if len(dynamics.spring_constant) != data.n_joints:
            raise DatasetError(f"{data.path}: has {data.n_joints} joints, the dataset's [dynamics] block "
                               f"{len(dynamics.spring_constant)}")
        if dynamics.friction is not None and data.velocities is None:
            raise DatasetError(f"{data.path}: the dataset's [friction] block filters the torques: the file needs "
                               f"the joint velocities dq1..dq{data.n_joints} (rad/s, 0 at rest)")
        approach = data.approach
        if approach is None and data.velocities is not None:
            approach = approach_from_velocities(data.velocities)
        return np.asarray(data.q) - dynamics.correction(data.torques, data.velocities, approach)
    try:
        return np.asarray(data.q) - deflection(model, data.torques)
    except GraphcalError as exc:
        raise DatasetError(f"{data.path}: has torques tau1..tau{data.n_joints} for the compliance correction, "
                           f"but {exc}; or verify without it ({param('compliance=False')})") from None


def evaluate(
    label: str,
    model: RobotModel,
    data: VerificationData,
    fit_tool_offset: bool = False,
    compliance: bool = True,
    base: tuple[np.ndarray, np.ndarray] | None = None,
    tool_offset: Sequence[float] | None = None,
    tool_rotation: np.ndarray | None = None,
    dynamics: Dynamics | None = None,
) -> ModelErrors:
    """Fit one model's frames to the measurements and compute its errors.

    The frames as in :mod:`graphcal.verification.frames`, the errors as in
    :mod:`graphcal.verification.accuracy`.
    """
    _check_joints(model, data)
    frames = forward(model, corrected_joints(model, data, compliance, dynamics))
    measured_rot = data.rotation
    fit = fit_frames(frames, data.position, measured_rot, fit_tool_offset=fit_tool_offset, tool_offset=tool_offset,
                     base=base, tool_rotation=tool_rotation)
    rk, ok = frames[:, :3, :3], frames[:, :3, 3]
    predicted = (ok + rk @ fit.tool_offset) @ fit.rotation.T + fit.translation
    position_error = (data.position - predicted) @ fit.rotation
    predicted_rot = None
    orientation_error = None
    if measured_rot is not None and fit.tool_rotation is not None:
        predicted_rot = fit.rotation @ rk @ fit.tool_rotation
        dg = Rotation.from_matrix(measured_rot @ predicted_rot.transpose(0, 2, 1)).as_rotvec()
        orientation_error = dg @ fit.rotation
    accuracy = None
    if data.target is not None:
        accuracy = position_accuracy(data.position, predicted, data.target)
    return ModelErrors(label=label, model=model, fit=fit, predicted=predicted, predicted_rotation=predicted_rot,
                       position_error=position_error, orientation_error=orientation_error, accuracy=accuracy)


def _model_dynamics(dynamics: Dynamics | None, model: RobotModel, nominal: RobotModel | None) -> Dynamics | None:
    """The dataset's block for ``model``: with the spring constants a result estimated (those where the
    calibrated model's differ from its nominal's), as the solve applied them, the block's elsewhere."""
    if dynamics is None or nominal is None or model is nominal or None in (model.spring_constant,
                                                                          nominal.spring_constant):
        return dynamics
    k = tuple(m if m != n else d for m, n, d in zip(model.spring_constant, nominal.spring_constant,
                                                    dynamics.spring_constant, strict=True))
    return replace(dynamics, spring_constant=k)


#: Measured positions spread this many times more than the model's predicted ones: not metres.
UNIT_SPREAD_RATIO = 30.0


def _spread(points: np.ndarray) -> float:
    """RMS distance of points (N, 3) from their centroid, m."""
    return float(np.sqrt(np.mean(np.sum((points - points.mean(axis=0)) ** 2, axis=1))))


def _check_position_units(data: VerificationData, model: RobotModel) -> None:
    """Refuse measured positions whose spread the robot cannot make in metres (a tracker export in mm)."""
    _check_joints(model, data)
    predicted = _spread(forward(model, data.q)[:, :3, 3])
    measured = _spread(data.position)
    if predicted > 0 and measured > UNIT_SPREAD_RATIO * predicted:
        raise DatasetError(
            f"{data.path}: the measured positions px, py, pz spread {measured:.4g} units where the robot's poses "
            f"spread {predicted:.3g} m ({measured / predicted:.0f} times): they look like mm; the verification CSV "
            "is in metres (divide px, py, pz by 1000)"
        )


def verify(
    models: ModelsToVerify,
    data: VerificationData,
    fit_tool_offset: bool = False,
    compliance: bool = True,
    base_frame: Sequence[float] | None = None,
    tool_offset: Sequence[float] | None = None,
    tool_rotation: Sequence[float] | None = None,
    dynamics: Dynamics | None = None,
    dynamics_source: str = "",
) -> Verification:
    """Verify the model(s) against measured poses: best-fit frames, errors, AP.

    Parameters
    ----------
    models : from :func:`load_models`.
    data : from :func:`load_verification`.
    fit_tool_offset : fit a constant marker offset in the tool frame jointly with the base.
    compliance : correct the joints with the file's torques (eq. 5.1) when it has them.
    base_frame : ``(x, y, z, rx, ry, rz)``, a measured base frame (measurement frame <- robot base:
        translation m, rotation vector rad), as the thesis measured it (5.5, circle fits of joints 1 and 2);
        every model is judged in it instead of its own best-fit base.
    tool_offset : ``(x, y, z)`` m, the measured point in the tool frame (a measured TCP, thesis Fig. 5.9),
        used as it is (with ``fit_tool_offset`` only its start).
    tool_rotation : ``(rx, ry, rz)`` rad, a measured TCP rotation ``R_t`` (the measured marker frame in the
        tool frame, as a rotation vector), used with measured orientations instead of fitting ``R_t``.
    dynamics : a dataset's ``[dynamics]`` (and ``[friction]``) block for the compliance correction
        (:func:`corrected_joints`), named ``dynamics_source`` in the report; None: the models' own.
    """
    base = None
    if base_frame is not None:
        values = np.asarray(base_frame, dtype=float)
        if values.shape != (6,) or not np.all(np.isfinite(values)):
            raise GraphcalError("the base frame needs X,Y,Z (m) and a rotation vector RX,RY,RZ (rad), got "
                                f"{base_frame}")
        for key, value in zip(("x", "y", "z"), values[:3], strict=True):
            POSITION.check(value, f"base_frame {key}")
        for key, value in zip(("rx", "ry", "rz"), values[3:], strict=True):
            ANGLE.check(value, f"base_frame {key}")
        base = (Rotation.from_rotvec(values[3:]).as_matrix(), values[:3])
    if tool_offset is not None and (len(tool_offset) != 3 or not np.all(np.isfinite(tool_offset))):
        raise GraphcalError(f"the tool offset needs X,Y,Z in m, got {tool_offset}")
    for key, value in zip("xyz", tool_offset if tool_offset is not None else (), strict=False):
        LINK.check(value, f"tool_offset {key}")
    rt = None
    if tool_rotation is not None:
        values = np.asarray(tool_rotation, dtype=float)
        if values.shape != (3,) or not np.all(np.isfinite(values)):
            raise GraphcalError(f"the tool rotation needs a rotation vector RX,RY,RZ (rad), got {tool_rotation}")
        for key, value in zip(("rx", "ry", "rz"), values, strict=True):
            ANGLE.check(value, f"tool_rotation {key}")
        if data.rotvec is None:
            raise DatasetError(f"{data.path}: a measured tool rotation needs measured orientations (gx, gy, gz, or "
                               "the markers xpx..ypz)")
        rt = Rotation.from_rotvec(values).as_matrix()
    _check_position_units(data, models.labelled()[0][1])
    results = tuple(evaluate(label, model, data, fit_tool_offset, compliance, base, tool_offset, rt,
                             _model_dynamics(dynamics, model, models.nominal))
                    for label, model in models.labelled())
    notes = []
    for r in results:
        if not r.fit.tool_offset_determined:
            notes.append(
                f"{r.label}: the tool offset is poorly determined (the tool hardly re-orients: spread "
                f"{r.fit.tool_offset_spread:.3g}); it trades off against the base translation"
            )
    applied = data.torques is not None and compliance
    return Verification(data=data, results=results, source=models.source, compliance_applied=applied,
                        notes=tuple(notes), dynamics_source=dynamics_source if applied and dynamics is not None else "",
                        friction_filtered=applied and dynamics is not None and dynamics.friction is not None)

