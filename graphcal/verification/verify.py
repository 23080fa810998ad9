"""Verification of a calibrated model with an external measurement system (thesis 5.5).

The robot is sent to joint positions (``MoveAbsJ``); an external system (a
laser tracker, an optical CMM such as the thesis's Nikon K600) measures
where the tool really is, in its own frame. :func:`verify` predicts the
same poses with the nominal and with the calibrated model, fits each
model's unknown base frame (and tool frame) to the measurements, and
reports the remaining errors in the layout of thesis Tables 5.5-5.7, the
improvement in percent, ISO 9283 pose accuracy over repeated visits, and
plots like Figs 5.11-5.13.

Verification CSV
----------------
A header row, then one row per measured pose; columns in any order, other
columns are ignored. SI units (m, rad, N m).

========================  ========  ===================================================
column                    required  meaning
========================  ========  ===================================================
``q1`` ... ``qn``         yes       joint positions as the controller reports them, rad
``px``, ``py``, ``pz``    yes       measured position of the tool point, m, in the
                                    measurement system's frame
``gx``, ``gy``, ``gz``    no        measured orientation of the tool (marker) frame in
                                    the measurement frame as a rotation vector, rad:
                                    ``R = exp([g]x)``, axis ``g/|g|``, angle ``|g|``
                                    (from a quaternion: scipy's
                                    ``Rotation.from_quat([qx, qy, qz, qw]).as_rotvec()``)
``target``                no        integer id of the commanded pose: rows with the same
                                    id are repeated visits (ISO 9283 AP and RP)
``tau1`` ... ``taun``     no        motor torques, N m: the joints are corrected for
                                    compliance, ``q - tau k / G`` (thesis eq. 5.1), as
                                    the dataset loader does with ``[dynamics]``
========================  ========  ===================================================

The measured point is the tool point of the model (the ball centre, the
origin of the tool frame) unless ``fit_tool_offset`` is asked for, which
fits a constant marker offset in the tool frame. Row numbers in messages
count data rows from 1 (row R is line R + 1).

What is fitted
--------------
The ball-bar never sees the robot's base, so the base frame (measurement
frame <- robot base, a rotation ``R_b`` and translation ``t_b``) is fitted
to the measured positions, **separately for each model**: each model is
judged in the base frame that suits it best, so neither pays for the
other's base (the thesis had to define the base by hand and found that its
definition limited the verification). With ``u`` the marker offset in the
tool frame (zero unless fitted), the prediction of pose k is
``R_b (o_k + R_k u) + t_b`` for the model's tool frame ``(R_k, o_k)``;
``R_b, t_b`` are the least-squares rigid fit (Kabsch), and with
``fit_tool_offset`` ``(R_b, t_b, u)`` are fitted jointly by Gauss-Newton
(``u`` enters linearly; minimum-norm steps where the poses cannot tell
``u`` from ``t_b``, i.e. when the tool orientation hardly changes, which is
noted in the report). Orientations, when measured, do not enter the base
fit; the constant tool (marker) frame rotation ``R_t`` is then the
least-squares rotation average of ``(R_b R_k)^T R_measured,k`` (projection
onto SO(3)).

Errors are measured minus predicted, expressed along the axes of the
model's robot base frame (as thesis Tables 5.5-5.7): position
``dp = R_b^T (p_measured - p_predicted)``, orientation
``dg = R_b^T log(R_measured R_predicted^T)`` (rotation vector), with
``R_predicted = R_b R_k R_t``.

Command line::

    graphcal verify MODEL_OR_RESULT VERIFICATION.csv [--nominal NAME] [--plot FILE.png] [--json OUT]
    graphcal simulate-verification OUT.csv --truth DATASET_DIR [--path square|random] [--poses N]
        [--noise-position M] [--noise-orientation RAD] [--repeats K] [--seed S]

``MODEL_OR_RESULT`` is a result JSON of ``graphcal solve --json`` (the
calibrated model is its ``model`` block, the nominal the robot its
``robot`` entry names), or a robot TOML / built-in name (compared against
``--nominal``, or the file's ``nominal_robot`` as ``graphcal export``
writes it; alone otherwise).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from graphcal.errors import DatasetError, GraphcalError, where
from graphcal.simulation.options import DEFAULT_POSES
from graphcal.data.export import load_result, model_from_block, resolve_robot
from graphcal.robot.gravity import deflection, motor_torques
from graphcal.io import atomic_write, check_output_dir, json_number, parse_point
from graphcal.data.dataset import LIMIT_TOLERANCE
from graphcal.robot.ik import pose_ik
from graphcal.robot.kinematics import forward, link_frames
from graphcal.data.tables import numeric_columns, read_table
from graphcal.robot.geometry import best_fit_transform
from graphcal.robot.model import RobotModel, load_robot

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

POSITION_COLUMNS = ("px", "py", "pz")
ROTVEC_COLUMNS = ("gx", "gy", "gz")
TARGET_COLUMN = "target"
#: Fewest poses that determine a base frame (6 dof) with some redundancy.
MIN_POSES = 4
#: Joint readings may exceed the limits by this much (rad) before they are refused.
#: Below this spread (s_min / sqrt(N) of the centred tool rotations) a fitted tool offset is poorly determined.
TOOL_OFFSET_SPREAD = 0.05
MM = 1e3
MRAD = 1e3
_Q_RE = re.compile(r"^q([1-9][0-9]*)$")
_TAU_RE = re.compile(r"^tau([1-9][0-9]*)$")


# ===================================================================== data
@dataclass(frozen=True, eq=False)
class VerificationData:
    """A loaded verification CSV. SI units.

    Attributes
    ----------
    path : str
        The file it came from.
    q : (N, n) array, rad
        Joint positions as the controller reports them.
    position : (N, 3) array, m
        Measured tool points, measurement frame.
    rotvec : (N, 3) array or None, rad
        Measured tool (marker) frame orientations as rotation vectors, measurement frame.
    target : (N,) int array or None
        Commanded-pose id of every row; equal ids are repeated visits.
    torques : (N, n) array or None, N m
        Motor torques ``tau1..taun``.
    rows : (N,) int array
        Data row of each pose in the file (row R is line R + 1).
    """

    path: str
    q: np.ndarray
    position: np.ndarray
    rotvec: np.ndarray | None
    target: np.ndarray | None
    torques: np.ndarray | None
    rows: np.ndarray

    @property
    def n_poses(self) -> int:
        return int(self.q.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.q.shape[1])

    @property
    def rotation(self) -> np.ndarray | None:
        """Measured orientations as rotation matrices, (N, 3, 3), or None."""
        return None if self.rotvec is None else Rotation.from_rotvec(np.array(self.rotvec)).as_matrix()

    @property
    def n_repeated_targets(self) -> int:
        """Number of targets visited at least twice."""
        if self.target is None:
            return 0
        _, counts = np.unique(self.target, return_counts=True)
        return int(np.sum(counts >= 2))


def _joint_columns(header: list[str], regex: re.Pattern[str], prefix: str, path: Path) -> list[str]:
    """The contiguous ``<prefix>1..<prefix>n`` columns of the header ([] when none)."""
    found = sorted(int(m.group(1)) for h in header if (m := regex.match(h)))
    if not found:
        return []
    for k in range(1, found[-1] + 1):
        if k not in found:
            raise DatasetError(
                f"{where(path, column=f'{prefix}{k}')}: missing from the header (line 1), "
                f"which has {prefix}{found[-1]}: give {prefix}1..{prefix}{found[-1]}"
            )
    return [f"{prefix}{k}" for k in range(1, found[-1] + 1)]


def load_verification(path: Path | str) -> VerificationData:
    """Read and validate a verification CSV (format in the module docstring).

    Raises :class:`~graphcal.errors.DatasetError` with a one-line message
    naming the file, and the row and column where there is one.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: verification file not found")
    needs = "q1..qn (rad), px, py, pz (m)"
    header, body, arr = read_table(path, f"a verification file needs a header row {needs} and one row per pose",
                                   allow_empty=True)
    rows = arr.tolist()
    seen = set(header)
    q_cols = _joint_columns(header, _Q_RE, "q", path)
    if not q_cols:
        raise DatasetError(f"{where(path, column='q1')}: missing from the header (line 1); a verification file needs {needs}")
    for c in POSITION_COLUMNS:
        if c not in seen:
            raise DatasetError(f"{where(path, column=c)}: missing from the header (line 1); a verification file needs {needs}")
    present = [c for c in ROTVEC_COLUMNS if c in seen]
    if present and len(present) != 3:
        missing = next(c for c in ROTVEC_COLUMNS if c not in seen)
        raise DatasetError(
            f"{where(path, column=missing)}: missing from the header (line 1); an orientation needs all of "
            "gx, gy, gz (rotation vector, rad)"
        )
    tau_cols = _joint_columns(header, _TAU_RE, "tau", path)
    if tau_cols and len(tau_cols) != len(q_cols):
        raise DatasetError(
            f"{path}: has {len(tau_cols)} torque columns tau1..tau{len(tau_cols)} for {len(q_cols)} joints; "
            f"give tau1..tau{len(q_cols)} or none"
        )
    if not body:
        raise DatasetError(f"{path}: the table has a header but no data rows")

    def column(name: str) -> np.ndarray:
        return numeric_columns(path, header, body, arr, [name])[:, 0]

    q = np.column_stack([column(c) for c in q_cols])
    position = np.column_stack([column(c) for c in POSITION_COLUMNS])
    rotvec = np.column_stack([column(c) for c in ROTVEC_COLUMNS]) if present else None
    torques = np.column_stack([column(c) for c in tau_cols]) if tau_cols else None
    target = None
    if TARGET_COLUMN in seen:
        values = column(TARGET_COLUMN)
        bad = values != np.round(values)
        if bad.any():
            k = int(np.argmax(bad))
            cell = body[k][header.index(TARGET_COLUMN)].strip()
            raise DatasetError(f"{where(path, rows[k], TARGET_COLUMN)}: '{cell}' is not an integer target id")
        target = values.astype(int)
    if len(body) < MIN_POSES:
        raise DatasetError(
            f"{path}: {len(body)} poses; at least {MIN_POSES} are needed to fit the base frame (6 dof)"
        )
    spread = np.linalg.svd(position - position.mean(axis=0), compute_uv=False)
    if spread[1] < 1e-6 * max(spread[0], 1e-300) or spread[0] < 1e-9:
        raise DatasetError(
            f"{path}: the measured points (px, py, pz) lie on one line; the base frame's rotation about it "
            "is not determined: measure poses that span a plane or a volume"
        )
    for a in (q, position, rotvec, torques, arr, target):
        if a is not None:
            a.setflags(write=False)
    return VerificationData(path=str(path), q=q, position=position, rotvec=rotvec, target=target,
                            torques=torques, rows=arr)


# =================================================================== models
@dataclass(frozen=True, eq=False)
class ModelsToVerify:
    """The model(s) a verification compares.

    ``calibrated`` is the model under test; ``nominal`` the reference it
    is compared with (None: the model is verified alone). ``source`` is
    MODEL_OR_RESULT as given; ``kind`` is ``"result"`` or ``"robot"``.
    """

    calibrated: RobotModel
    nominal: RobotModel | None
    source: str
    kind: str

    def labelled(self) -> list[tuple[str, RobotModel]]:
        """``[("nominal", ...), ("calibrated", ...)]``, or ``[("model", ...)]`` alone."""
        if self.nominal is None:
            return [("model", self.calibrated)]
        return [("nominal", self.nominal), ("calibrated", self.calibrated)]


def load_models(spec: str | Path, nominal: str | None = None) -> ModelsToVerify:
    """Load MODEL_OR_RESULT: a result JSON, a robot TOML path or a built-in robot name.

    Parameters
    ----------
    spec : a ``graphcal solve --json`` result (``*.json``), robot TOML path or built-in name.
    nominal : the nominal robot to compare with (built-in name or TOML path). For a
        result, default its ``robot``; for a robot TOML, default its
        ``nominal_robot`` key (as ``graphcal export`` writes it), else none.
    """
    text = str(spec)
    if text.endswith(".json"):
        cal = load_result(text, nominal=nominal)
        return ModelsToVerify(calibrated=cal.calibrated, nominal=cal.nominal, source=text, kind="result")
    model = load_robot(text)
    ref = nominal
    bases: list[Path] = []
    if model.path and Path(model.path).is_file():
        bases.append(Path(model.path).parent)
        if ref is None:
            try:
                ref = tomllib.loads(Path(model.path).read_text()).get("nominal_robot")
            except (tomllib.TOMLDecodeError, OSError):  # pragma: no cover - load_robot parsed it already
                ref = None
            ref = ref if isinstance(ref, str) and ref else None
    reference = None
    if ref is not None:
        try:
            reference, _ = resolve_robot(ref, bases)
        except GraphcalError as exc:
            raise GraphcalError(f"{text}: nominal robot: {exc}") from None
        if reference.n_joints != model.n_joints:
            raise GraphcalError(f"{text}: has {model.n_joints} joints, the nominal '{reference.name}' "
                                f"has {reference.n_joints}")
    return ModelsToVerify(calibrated=model, nominal=reference, source=text, kind="robot")


# ============================================================ frame fitting
@dataclass(frozen=True, eq=False)
class FrameFit:
    """The best-fit frames of one model (see "What is fitted" in the module docstring).

    Attributes
    ----------
    rotation : (3, 3) array
        ``R_b``: robot base axes in the measurement frame.
    translation : (3,) array, m
        ``t_b``: robot base origin in the measurement frame.
    tool_offset : (3,) array, m
        ``u``: measured point in the tool frame (zeros unless fitted or given).
    tool_offset_fitted : bool
    tool_offset_spread : float
        Smallest singular value / sqrt(N) of the centred ``R_b R_k`` (0 when the
        tool never re-orients; NaN when ``u`` was not fitted).
    tool_rotation : (3, 3) array or None
        ``R_t``: the measured (marker) frame in the tool frame, when orientations were measured.
    """

    rotation: np.ndarray
    translation: np.ndarray
    tool_offset: np.ndarray
    tool_offset_fitted: bool
    tool_offset_spread: float
    tool_rotation: np.ndarray | None

    @property
    def tool_offset_determined(self) -> bool:
        return not self.tool_offset_fitted or self.tool_offset_spread >= TOOL_OFFSET_SPREAD

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "base_rotation": self.rotation.tolist(),
            "base_rotation_vector": Rotation.from_matrix(self.rotation).as_rotvec().tolist(),
            "base_translation": self.translation.tolist(),
            "tool_offset": self.tool_offset.tolist(),
            "tool_offset_fitted": self.tool_offset_fitted,
        }
        if self.tool_offset_fitted:
            out["tool_offset_spread"] = self.tool_offset_spread
        if self.tool_rotation is not None:
            out["tool_rotation"] = self.tool_rotation.tolist()
            out["tool_rotation_vector"] = Rotation.from_matrix(self.tool_rotation).as_rotvec().tolist()
        return out


def _skew(v: np.ndarray) -> np.ndarray:
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def project_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation matrix nearest to ``m`` (3, 3) in the Frobenius norm."""
    u, _, vt = np.linalg.svd(m)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def fit_frames(
    frames: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray | None = None,
    fit_tool_offset: bool = False,
    tool_offset: Sequence[float] | None = None,
    max_iter: int = 50,
) -> FrameFit:
    """Best-fit base frame (and tool offset, tool rotation) of one model.

    Parameters
    ----------
    frames : (N, 4, 4) array
        The model's tool frames at the verification joints (``forward``), m.
    position : (N, 3) array, m
        Measured points, measurement frame.
    rotation : (N, 3, 3) array or None
        Measured orientations, measurement frame.
    fit_tool_offset : bool
        Fit ``u`` jointly with the base frame (Gauss-Newton, minimum-norm steps).
    tool_offset : (3,) m, the known (or starting) ``u``; default zero.
    """
    frames = np.asarray(frames, dtype=float)
    position = np.asarray(position, dtype=float)
    rk, ok = frames[:, :3, :3], frames[:, :3, 3]
    u = np.zeros(3) if tool_offset is None else np.asarray(tool_offset, dtype=float).copy()
    rb, t = best_fit_transform(ok + rk @ u, position)
    spread = math.nan
    if fit_tool_offset:
        for _ in range(max_iter):
            w = (ok + rk @ u) @ rb.T
            r = (position - w - t).ravel()
            jac = np.empty((position.shape[0], 3, 9))
            jac[:, :, 0:3] = -_skew(w)
            jac[:, :, 3:6] = np.eye(3)
            jac[:, :, 6:9] = rb @ rk
            x = np.linalg.lstsq(jac.reshape(-1, 9), r, rcond=1e-10)[0]
            rb = Rotation.from_rotvec(x[0:3]).as_matrix() @ rb
            t = t + x[3:6]
            u = u + x[6:9]
            if np.linalg.norm(x) < 1e-14:
                break
        a = rb @ rk
        a = (a - a.mean(axis=0)).reshape(-1, 3)
        spread = float(np.linalg.svd(a, compute_uv=False)[-1] / math.sqrt(position.shape[0]))
    tool_rotation = None
    if rotation is not None:
        tool_rotation = project_rotation(np.einsum("nji,njk->ik", rb @ rk, np.asarray(rotation, dtype=float)))
    return FrameFit(rotation=rb, translation=t, tool_offset=u, tool_offset_fitted=fit_tool_offset,
                    tool_offset_spread=spread, tool_rotation=tool_rotation)


# =============================================================== accuracy
@dataclass(frozen=True, eq=False)
class TargetAccuracy:
    """ISO 9283 position accuracy AP_p and repeatability RP_l per repeated target.

    For target j with n_j >= 2 visits, attained positions ``p_ji`` (measured)
    and commanded position ``c_j`` (the model's prediction, mapped into the
    measurement frame by the model's best-fit base; the mean over the visits
    when their joint readings differ):

    - ``AP_p = |mean_i p_ji - c_j|`` (distance of the barycentre from the command),
    - ``RP_l = mean(l) + 3 S_l`` with ``l_i = |p_ji - mean_i p_ji|`` and ``S_l``
      the sample std (n - 1) of the ``l_i``.

    Attributes
    ----------
    target, visits : (T,) int arrays
    accuracy, repeatability : (T,) arrays, m
    barycentre, commanded : (T, 3) arrays, m, measurement frame
    """

    target: np.ndarray
    visits: np.ndarray
    accuracy: np.ndarray
    repeatability: np.ndarray
    barycentre: np.ndarray
    commanded: np.ndarray

    @property
    def max(self) -> float:
        """Largest AP_p over the targets, m."""
        return float(np.max(self.accuracy))

    @property
    def mean(self) -> float:
        """Mean AP_p over the targets, m."""
        return float(np.mean(self.accuracy))

    def to_json(self) -> dict[str, Any]:
        return {
            "max": self.max,
            "mean": self.mean,
            "per_target": [
                {"target": int(t), "visits": int(n), "ap": float(a), "rp": float(r)}
                for t, n, a, r in zip(self.target, self.visits, self.accuracy, self.repeatability)
            ],
        }


def position_accuracy(attained: np.ndarray, commanded: np.ndarray, target: np.ndarray) -> TargetAccuracy | None:
    """ISO 9283 AP_p and RP_l of every target visited at least twice (None when none is).

    Parameters
    ----------
    attained : (N, 3) array, m: measured positions, one per visit
    commanded : (N, 3) array, m: commanded position of each visit, same frame
    target : (N,) int array: target id of each visit
    """
    attained = np.asarray(attained, dtype=float)
    commanded = np.asarray(commanded, dtype=float)
    target = np.asarray(target)
    ids, counts = np.unique(target, return_counts=True)
    ids = ids[counts >= 2]
    if ids.size == 0:
        return None
    visits, ap, rp, bary, cmd = [], [], [], [], []
    for tid in ids:
        sel = target == tid
        p = attained[sel]
        b = p.mean(axis=0)
        c = commanded[sel].mean(axis=0)
        dist = np.linalg.norm(p - b, axis=1)
        visits.append(int(sel.sum()))
        ap.append(float(np.linalg.norm(b - c)))
        rp.append(float(dist.mean() + 3.0 * dist.std(ddof=1)))
        bary.append(b)
        cmd.append(c)
    return TargetAccuracy(target=ids.astype(int), visits=np.asarray(visits), accuracy=np.asarray(ap),
                          repeatability=np.asarray(rp), barycentre=np.asarray(bary), commanded=np.asarray(cmd))


# ============================================================ verification
@dataclass(frozen=True, eq=False)
class ModelErrors:
    """One model's verification errors. SI units.

    Attributes
    ----------
    label : str
        ``"nominal"``, ``"calibrated"`` or ``"model"``.
    model : RobotModel
    fit : FrameFit
    predicted : (N, 3) array, m
        The model's predicted measured points in the measurement frame.
    predicted_rotation : (N, 3, 3) array or None
        Predicted measured orientations (``R_b R_k R_t``), measurement frame.
    position_error : (N, 3) array, m
        ``dp`` along the model's base axes.
    orientation_error : (N, 3) array or None, rad
        ``dg`` along the model's base axes.
    accuracy : TargetAccuracy or None
        ISO 9283 AP_p over repeated visits.
    """

    label: str
    model: RobotModel
    fit: FrameFit
    predicted: np.ndarray
    predicted_rotation: np.ndarray | None
    position_error: np.ndarray
    orientation_error: np.ndarray | None
    accuracy: TargetAccuracy | None

    @property
    def position_norm(self) -> np.ndarray:
        """|dp| per pose, (N,) m."""
        return np.linalg.norm(self.position_error, axis=1)

    @property
    def orientation_norm(self) -> np.ndarray | None:
        """|dg| per pose, (N,) rad, or None."""
        return None if self.orientation_error is None else np.linalg.norm(self.orientation_error, axis=1)

    def summary(self) -> dict[str, float]:
        """The table entries, SI: ``dpx..dpz`` (mean |.|), ``dp_mean/rms/max``, ``dgx..``, ``dg_..``, AP."""
        dp = self.position_error
        n = self.position_norm
        out = {"dpx": float(np.mean(np.abs(dp[:, 0]))), "dpy": float(np.mean(np.abs(dp[:, 1]))),
               "dpz": float(np.mean(np.abs(dp[:, 2]))), "dp_mean": float(n.mean()),
               "dp_rms": float(np.sqrt(np.mean(n**2))), "dp_max": float(n.max())}
        if self.orientation_error is not None:
            dg = self.orientation_error
            g = np.linalg.norm(dg, axis=1)
            out.update({"dgx": float(np.mean(np.abs(dg[:, 0]))), "dgy": float(np.mean(np.abs(dg[:, 1]))),
                        "dgz": float(np.mean(np.abs(dg[:, 2]))), "dg_mean": float(g.mean()),
                        "dg_rms": float(np.sqrt(np.mean(g**2))), "dg_max": float(g.max())})
        if self.accuracy is not None:
            out.update({"ap_max": self.accuracy.max, "ap_mean": self.accuracy.mean})
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "robot": self.model.name,
            **self.summary(),
            "frames": self.fit.to_json(),
            "accuracy": None if self.accuracy is None else self.accuracy.to_json(),
        }


#: Table rows: (key, label, scale, unit).
_TABLE_ROWS = (
    ("dpx", "|dpx| mean", MM, "mm"), ("dpy", "|dpy| mean", MM, "mm"), ("dpz", "|dpz| mean", MM, "mm"),
    ("dp_mean", "|dp| mean", MM, "mm"), ("dp_rms", "|dp| rms", MM, "mm"), ("dp_max", "|dp| max", MM, "mm"),
    ("dgx", "|dgx| mean", MRAD, "mrad"), ("dgy", "|dgy| mean", MRAD, "mrad"), ("dgz", "|dgz| mean", MRAD, "mrad"),
    ("dg_mean", "|dg| mean", MRAD, "mrad"), ("dg_rms", "|dg| rms", MRAD, "mrad"), ("dg_max", "|dg| max", MRAD, "mrad"),
    ("ap_max", "AP_p max", MM, "mm"), ("ap_mean", "AP_p mean", MM, "mm"),
)


def _improvement(before: float, after: float) -> float:
    return 100.0 * (1.0 - after / before) if before > 0 else math.nan


@dataclass(frozen=True, eq=False)
class Verification:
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
        return _improvement(self.results[0].summary()["dp_mean"], self.results[-1].summary()["dp_mean"])

    @property
    def improvement_orientation(self) -> float | None:
        """Reduction of the mean orientation error |dg|, percent (None without orientations)."""
        if len(self.results) < 2 or self.data.rotvec is None:
            return None
        return _improvement(self.results[0].summary()["dg_mean"], self.results[-1].summary()["dg_mean"])

    def table(self) -> pd.DataFrame:
        """Thesis Tables 5.5-5.7: one row per quantity (mm, mrad), one column per model,
        and ``improvement [%]`` when two models are compared."""
        summaries = [r.summary() for r in self.results]
        records = []
        index = []
        for key, label, scale, unit in _TABLE_ROWS:
            if key not in summaries[0]:
                continue
            index.append(f"{label} [{unit}]")
            row = [s[key] * scale for s in summaries]
            if len(summaries) == 2:
                row.append(_improvement(summaries[0][key], summaries[1][key]))
            records.append(row)
        columns = [r.label for r in self.results] + (["improvement [%]"] if len(summaries) == 2 else [])
        return pd.DataFrame(records, index=index, columns=columns)

    def text(self) -> str:
        """The verification report as plain text."""
        d = self.data
        parts = [f"{d.n_poses} poses", "positions" + (" and orientations" if d.rotvec is not None else "") + " measured"]
        if d.target is not None:
            parts.append(f"{len(np.unique(d.target))} targets, {d.n_repeated_targets} visited repeatedly")
        if self.compliance_applied:
            parts.append("joints corrected for compliance with tau (eq. 5.1)")
        lines = [f"Verification of {self.source} on {d.path}: " + ", ".join(parts)]
        lines.append("Best-fit frames, fitted separately for each model (measurement frame <- robot base):")
        width = max(len(r.label) for r in self.results)
        for r in self.results:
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
            lines.append(text)
        table = self.table()
        lines.append("")
        lines.append(table.to_string(float_format=lambda v: f"{v:.4f}", na_rep="-"))
        if len(self.results) == 2:
            text = f"Improvement of {self.results[1].label} over {self.results[0].label}: position " \
                   f"{self.improvement_position:.2f} % (mean |dp|)"
            if self.improvement_orientation is not None:
                text += f", orientation {self.improvement_orientation:.2f} % (mean |dg|)"
            lines.append("")
            lines.append(text)
        acc = [r.accuracy for r in self.results]
        if acc[0] is not None:
            lines.append("")
            lines.append(f"ISO 9283 position accuracy AP_p (barycentre of the visits - commanded = model prediction) "
                         f"and repeatability RP_l, {len(acc[0].target)} repeated targets:")
            head = f"  {'target':>6} {'visits':>6} " + " ".join(f"{'AP ' + r.label + ' [mm]':>20}" for r in self.results)
            lines.append(head + f" {'RP [mm]':>10}")
            for k, tid in enumerate(acc[0].target):
                lines.append(f"  {tid:>6} {acc[0].visits[k]:>6} "
                             + " ".join(f"{a.accuracy[k] * MM:>20.4f}" for a in acc if a is not None)
                             + f" {acc[0].repeatability[k] * MM:>10.4f}")
            for name, fn in (("max", np.max), ("mean", np.mean)):
                lines.append(f"  {name:>6} {'':>6} " + " ".join(f"{fn(a.accuracy) * MM:>20.4f}" for a in acc if a is not None)
                             + f" {fn(acc[0].repeatability) * MM:>10.4f}")
        elif d.target is not None:
            lines.append("")
            lines.append("ISO 9283 AP_p: no target is visited twice")
        for note in self.notes:
            lines.append(f"Note: {note}")
        return "\n".join(lines) + "\n"

    def to_json(self) -> dict[str, Any]:
        """The verification in SI units (m, rad), percent for improvements."""
        return {
            "source": self.source,
            "data": self.data.path,
            "n_poses": self.data.n_poses,
            "orientation_measured": self.data.rotvec is not None,
            "compliance_applied": self.compliance_applied,
            "models": {r.label: r.to_json() for r in self.results},
            "improvement_percent": {"position": json_number(self.improvement_position),
                                    "orientation": json_number(self.improvement_orientation)},
            "notes": list(self.notes),
        }

    def figure(self, width: float = 10.0, height: float = 8.0) -> "Figure":
        """Plots like thesis Figs 5.11-5.13: the path seen from above with a zoom, errors along it.

        All curves are in the robot base frame of the last model (the
        calibrated one): measured points mapped through its best-fit base,
        each model's predictions through its own best-fit base and then the
        same map. Top left: x-y view (mm) of the measured path and the
        predictions; top right: zoom on its lower right corner (largest
        x - y); bottom left: |dp| per pose (mm); bottom right: |dg| per pose
        (mrad) when orientations were measured, else the signed height
        error dpz per pose (mm).
        """
        from graphcal.figures import IDENTIFIED_COLOUR, NOMINAL_COLOUR, new_figure

        ref = self.results[-1].fit
        to_base = lambda p: (np.asarray(p) - ref.translation) @ ref.rotation  # noqa: E731
        measured = to_base(self.data.position) * MM
        colours = {"nominal": NOMINAL_COLOUR, "calibrated": IDENTIFIED_COLOUR, "model": IDENTIFIED_COLOUR}
        curves = [(r.label, to_base(r.predicted) * MM, colours[r.label]) for r in self.results]
        fig = new_figure(width, height)
        axes = fig.subplots(2, 2)
        index = np.arange(self.data.n_poses)
        # The path panels show one point per target (the mean over its visits), in visiting order.
        groups = _target_groups(self.data.target, self.data.n_poses)
        path_measured = np.array([measured[g].mean(axis=0) for g in groups])
        path_curves = [(label, np.array([pts[g].mean(axis=0) for g in groups]), colour) for label, pts, colour in curves]
        for ax in axes[0]:
            for label, pts, colour in path_curves:
                ax.plot(pts[:, 0], pts[:, 1], "-o", color=colour, ms=3, lw=1, label=f"{label} prediction")
            ax.plot(path_measured[:, 0], path_measured[:, 1], "-o", color="black", ms=3, lw=1, label="measured")
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
        axes[0, 0].set_aspect("equal", adjustable="datalim")
        title = "path, robot base frame (top view)" + (", mean of the visits" if len(groups) < self.data.n_poses else "")
        axes[0, 0].set_title(title, fontsize=10)
        axes[0, 0].legend(fontsize=8, loc="best")
        k = int(np.argmax(path_measured[:, 0] - path_measured[:, 1]))
        dev = max(float(np.max(np.abs(pts[k, :2] - path_measured[k, :2]))) for _, pts, _ in path_curves)
        half = max(3.0 * dev, 0.05)
        axes[0, 1].set_xlim(path_measured[k, 0] - half, path_measured[k, 0] + half)
        axes[0, 1].set_ylim(path_measured[k, 1] - half, path_measured[k, 1] + half)
        axes[0, 1].set_aspect("equal", adjustable="box")
        axes[0, 1].set_title(f"zoom on the lower right corner (x {path_measured[k, 0]:.1f} mm, "
                             f"y {path_measured[k, 1]:.1f} mm)", fontsize=10)
        for r, (label, _, colour) in zip(self.results, curves):
            axes[1, 0].plot(index + 1, r.position_norm * MM, "-o", color=colour, ms=3, lw=1, label=label)
        axes[1, 0].set_xlabel("measurement (file order)")
        axes[1, 0].set_ylabel("|dp| [mm]")
        axes[1, 0].set_title("position error", fontsize=10)
        axes[1, 0].legend(fontsize=8)
        if self.data.rotvec is not None:
            for r, (label, _, colour) in zip(self.results, curves):
                axes[1, 1].plot(index + 1, r.orientation_norm * MRAD, "-o", color=colour, ms=3, lw=1, label=label)
            axes[1, 1].set_ylabel("|dg| [mrad]")
            axes[1, 1].set_title("orientation error", fontsize=10)
        else:
            for r, (label, _, colour) in zip(self.results, curves):
                axes[1, 1].plot(index + 1, r.position_error[:, 2] * MM, "-o", color=colour, ms=3, lw=1, label=label)
            axes[1, 1].axhline(0.0, color="black", lw=0.5)
            axes[1, 1].set_ylabel("dpz [mm]")
            axes[1, 1].set_title("height error (measured - predicted)", fontsize=10)
        axes[1, 1].set_xlabel("measurement (file order)")
        axes[1, 1].legend(fontsize=8)
        return fig


def _target_groups(target: np.ndarray | None, n: int) -> list[np.ndarray]:
    """Row indices of every target, targets in order of first visit (one row each without targets)."""
    if target is None:
        return [np.array([k]) for k in range(n)]
    _, first = np.unique(target, return_index=True)
    return [np.flatnonzero(target == target[f]) for f in np.sort(first)]




def _check_joints(model: RobotModel, data: VerificationData) -> None:
    if data.n_joints != model.n_joints:
        raise DatasetError(
            f"{data.path}: has joint columns q1..q{data.n_joints}, robot '{model.name}' has {model.n_joints} joints"
        )
    lo = np.asarray(model.lower) - LIMIT_TOLERANCE
    hi = np.asarray(model.upper) + LIMIT_TOLERANCE
    bad = (data.q < lo) | (data.q > hi)
    if bad.any():
        k, j = map(int, np.argwhere(bad)[0])
        hint = " (degrees instead of radians?)" if abs(data.q[k, j]) > 2 * math.pi + 0.1 else ""
        raise DatasetError(
            f"{where(data.path, int(data.rows[k]), f'q{j + 1}')}: {data.q[k, j]:.6g} rad is outside joint {j + 1}'s "
            f"limits [{model.lower[j]:.4f}, {model.upper[j]:.4f}] rad of robot '{model.name}'{hint}"
        )


def corrected_joints(model: RobotModel, data: VerificationData, compliance: bool = True) -> np.ndarray:
    """Joint positions for the kinematics: ``q - tau k / G`` when the file has torques.

    Uses the model's spring constants and gear ratios (a result's estimated
    spring constants when it has them). Without torques, or with
    ``compliance`` False, the readings as they are.
    """
    if data.torques is None or not compliance:
        return np.asarray(data.q)
    try:
        return np.asarray(data.q) - deflection(model, data.torques)
    except GraphcalError as exc:
        raise DatasetError(f"{data.path}: has torques tau1..tau{data.n_joints} for the compliance correction, "
                           f"but {exc}; or verify without it (--no-compliance)") from None


def evaluate(
    label: str,
    model: RobotModel,
    data: VerificationData,
    fit_tool_offset: bool = False,
    compliance: bool = True,
) -> ModelErrors:
    """Fit one model's frames to the measurements and compute its errors (see the module docstring)."""
    _check_joints(model, data)
    frames = forward(model, corrected_joints(model, data, compliance))
    measured_rot = data.rotation
    fit = fit_frames(frames, data.position, measured_rot, fit_tool_offset=fit_tool_offset)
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


def verify(
    models: ModelsToVerify,
    data: VerificationData,
    fit_tool_offset: bool = False,
    compliance: bool = True,
) -> Verification:
    """Verify the model(s) against measured poses: best-fit frames, errors, AP.

    Parameters
    ----------
    models : from :func:`load_models`.
    data : from :func:`load_verification`.
    fit_tool_offset : fit a constant marker offset in the tool frame jointly with the base.
    compliance : correct the joints with the file's torques (eq. 5.1) when it has them.
    """
    results = tuple(evaluate(label, model, data, fit_tool_offset, compliance) for label, model in models.labelled())
    notes = []
    for r in results:
        if not r.fit.tool_offset_determined:
            notes.append(
                f"{r.label}: the tool offset is poorly determined (the tool hardly re-orients: spread "
                f"{r.fit.tool_offset_spread:.3g}); it trades off against the base translation"
            )
    return Verification(data=data, results=results, source=models.source,
                        compliance_applied=data.torques is not None and compliance, notes=tuple(notes))


# ===================================================== simulated verification
@dataclass(frozen=True, eq=False)
class ShadowTruth:
    """The nominal and the true (shadow) robot of a simulated dataset.

    ``gravity``: the dataset was simulated with gravity deflection.
    """

    nominal: RobotModel
    true: RobotModel
    gravity: bool
    robot_spec: str
    path: str


def load_truth(dataset_dir: Path | str) -> ShadowTruth:
    """The shadow robot of a dataset written by ``graphcal simulate`` (its ``truth.json``)."""
    from graphcal.data.dataset import load_dataset

    root = Path(dataset_dir)
    truth_path = root / "truth.json"
    if not truth_path.is_file():
        raise GraphcalError(f"{truth_path}: not found; --truth takes a dataset directory written by graphcal simulate")
    ds = load_dataset(root)
    try:
        truth = json.loads(truth_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GraphcalError(f"{truth_path}: not valid JSON: {exc}") from None
    if not isinstance(truth, dict):
        raise GraphcalError(f"{truth_path}: must be a JSON object with the true 'model' (or 'dh')")
    if "model" in truth:
        true = model_from_block(ds.robot, truth["model"], f"{truth_path}: 'model'")
    elif "dh" in truth:
        dh = np.asarray(truth["dh"], dtype=float)
        if dh.shape != (ds.robot.n_joints, 4):
            raise GraphcalError(f"{truth_path}: 'dh' must be a {ds.robot.n_joints}x4 table [a, alpha, d, theta]")
        true = model_from_block(ds.robot, {"convention": list(ds.robot.convention),
                                           "joints": [dict(zip(("a", "alpha", "d", "theta"), row)) for row in dh.tolist()],
                                           "tool": list(ds.robot.tool)}, f"{truth_path}: 'dh'")
    else:
        raise GraphcalError(f"{truth_path}: has neither 'model' nor 'dh': not written by graphcal simulate")
    return ShadowTruth(nominal=ds.robot, true=true, gravity=bool(truth.get("gravity", False)),
                       robot_spec=ds.robot_spec, path=str(root))



#: Tool frame of the square path: tool z pointing down, tool x along the base x (forward).
SQUARE_ORIENTATION = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class VerificationSpec:
    """What to simulate. Lengths in m, angles in rad.

    ``path`` ``"square"``: thesis Fig. 5.10, a square of side ``side`` in a
    horizontal plane at ``centre`` in front of the robot, ``n_poses``
    points evenly spaced along it (the corners included when ``n_poses``
    is a multiple of 4), joints by 6-D IK of the *nominal* model with the
    tool pointing down (:data:`SQUARE_ORIENTATION`); defaults scale with
    the robot: for summed link lengths L, centre ``(0.4 L, 0, 0.25 L)``,
    side ``0.2 L`` (IRB140: (0.49, 0, 0.31) m, 0.25 m). ``"random"``:
    joints uniform in the middle 70 % of every joint range, tool and wrist
    above ``0.1 L``.

    The measurement frame is the robot base moved by ``base_translation``
    (m) and turned by the rotation vector ``base_rotation`` (rad); None
    draws them from ``seed`` (3 cm per axis; 3 deg about a random axis).
    The measured frame is the tool frame turned by ``tool_rotation``
    (rotation vector; None: 2 deg about a random axis), the measured point
    ``marker_offset`` (m, tool frame) from the tool point. ``repeats``
    visits the whole path that many times (``target`` = pose index);
    ``joint_noise`` (rad) is the arm's unseen repeatability per visit.
    Measurement noise: ``noise_position`` (m per axis),
    ``noise_orientation`` (rad per axis). ``gravity`` None follows the truth
    dataset: with gravity the arm sags from the commanded joints by the
    deflection of its own gravity torques and the file gets the motor
    torques ``tau1..taun``.
    """

    path: str = "square"
    n_poses: int | None = None
    noise_position: float = 20e-6
    noise_orientation: float = 1e-4
    repeats: int = 1
    seed: int = 1
    joint_noise: float = 0.0
    orientation: bool = True
    centre: tuple[float, float, float] | None = None
    side: float | None = None
    base_translation: tuple[float, float, float] | None = None
    base_rotation: tuple[float, float, float] | None = None
    tool_rotation: tuple[float, float, float] | None = None
    marker_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity: bool | None = None
    limit_margin: float = 0.02


@dataclass(frozen=True, eq=False)
class SimulatedVerification:
    """A simulated verification measurement; :meth:`write` makes it a CSV.

    ``q_command`` (N, n) rad are the commanded joints (the CSV's q),
    ``q_true`` the shadow robot's arm joints, ``position`` (N, 3) m and
    ``rotvec`` (N, 3) rad the noisy measurements in the measurement frame;
    ``base_rotation`` (3, 3) and ``base_translation`` (3,) m the true
    measurement frame <- base, ``tool_rotation`` (3, 3) the true marker
    frame in the tool frame.
    """

    spec: VerificationSpec
    truth: ShadowTruth
    q_command: np.ndarray
    q_true: np.ndarray
    target: np.ndarray
    position: np.ndarray
    rotvec: np.ndarray | None
    torques: np.ndarray | None
    base_rotation: np.ndarray
    base_translation: np.ndarray
    tool_rotation: np.ndarray
    gravity: bool

    def csv_text(self) -> str:
        """The verification CSV: q1..qn, px, py, pz[, gx, gy, gz], target[, tau1..taun]."""
        n = self.q_command.shape[1]
        header = [f"q{i + 1}" for i in range(n)] + list(POSITION_COLUMNS)
        if self.rotvec is not None:
            header += list(ROTVEC_COLUMNS)
        header.append(TARGET_COLUMN)
        if self.torques is not None:
            header += [f"tau{i + 1}" for i in range(n)]
        lines = [",".join(header)]
        for k in range(self.q_command.shape[0]):
            row = [repr(float(v)) for v in self.q_command[k]] + [repr(float(v)) for v in self.position[k]]
            if self.rotvec is not None:
                row += [repr(float(v)) for v in self.rotvec[k]]
            row.append(str(int(self.target[k])))
            if self.torques is not None:
                row += [repr(float(v)) for v in self.torques[k]]
            lines.append(",".join(row))
        return "\n".join(lines) + "\n"

    def truth_json(self) -> dict[str, Any]:
        """What the measurement does not tell: the true frames, noise and arm joints."""
        s = self.spec
        return {
            "truth_dataset": self.truth.path,
            "robot": self.truth.robot_spec,
            "path": s.path,
            "n_poses": int(self.q_command.shape[0]),
            "repeats": s.repeats,
            "seed": s.seed,
            "noise_position": s.noise_position,
            "noise_orientation": s.noise_orientation,
            "joint_noise": s.joint_noise,
            "gravity": self.gravity,
            "base_rotation": self.base_rotation.tolist(),
            "base_rotation_vector": Rotation.from_matrix(self.base_rotation).as_rotvec().tolist(),
            "base_translation": self.base_translation.tolist(),
            "tool_rotation_vector": Rotation.from_matrix(self.tool_rotation).as_rotvec().tolist(),
            "marker_offset": list(s.marker_offset),
            "model": self.truth.true.model_block(),
            "q_true": self.q_true.tolist(),
        }

    def write(self, path: Path | str) -> tuple[Path, Path]:
        """Write the CSV and, beside it, ``<stem>.truth.json``, each atomically."""
        path = Path(path)
        truth_path = path.with_name(path.stem + ".truth.json")
        atomic_write(path, self.csv_text())
        atomic_write(truth_path, json.dumps(self.truth_json(), indent=2) + "\n")
        return path, truth_path


def robot_size(model: RobotModel) -> float:
    """Summed link lengths and offsets ``sum |a_i| + |d_i|``, m."""
    return float(sum(abs(v) for v in model.a + model.d))


def square_points(centre: Sequence[float], side: float, n: int) -> np.ndarray:
    """n points (n, 3) evenly spaced along a horizontal square, m.

    Starts at the corner (x - s/2, y - s/2) and runs counter-clockwise seen
    from above (+x first); with n a multiple of 4 the corners are points 0,
    n/4, n/2 and 3n/4.
    """
    c = np.asarray(centre, dtype=float)
    h = side / 2.0
    corners = c + np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0]])
    s = 4.0 * np.arange(n) / n
    k = np.floor(s).astype(int)
    frac = (s - k)[:, None]
    return corners[k] * (1.0 - frac) + corners[k + 1] * frac


def _inside(model: RobotModel, q: np.ndarray, margin: float) -> np.ndarray:
    return np.all((q >= np.asarray(model.lower) + margin) & (q <= np.asarray(model.upper) - margin), axis=-1)


def _square_joints(nominal: RobotModel, points: np.ndarray, rng: np.random.Generator, margin: float) -> np.ndarray:
    """Joints (n, joints) of the nominal model on the square with the tool pointing down."""
    lo, hi = np.asarray(nominal.lower), np.asarray(nominal.upper)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    centre = points.mean(axis=0)
    seeds = mid + half * rng.uniform(-0.6, 0.6, (48, nominal.n_joints))
    seeds[0] = mid
    seeds[:, 0] = np.clip(np.arctan2(centre[1], centre[0]) - nominal.theta[0], lo[0], hi[0])
    rot = np.broadcast_to(SQUARE_ORIENTATION, (len(seeds), 3, 3))
    q_c, ok = pose_ik(nominal, np.broadcast_to(centre, (len(seeds), 3)), rot, seeds)
    ok &= _inside(nominal, q_c, margin)
    if not ok.any():
        raise GraphcalError(
            f"the square's centre {np.round(centre, 4).tolist()} m is out of reach of {nominal.name} with the tool "
            "pointing down; give another --centre"
        )
    clearance = np.min(np.minimum(q_c - lo, hi - q_c) / half, axis=1)
    order = [int(i) for i in np.argsort(-clearance) if ok[i]]
    n = points.shape[0]
    for i in order[:8]:
        q, conv = pose_ik(nominal, points, np.broadcast_to(SQUARE_ORIENTATION, (n, 3, 3)),
                          np.broadcast_to(q_c[i], (n, nominal.n_joints)))
        if np.all(conv & _inside(nominal, q, margin)):
            return q
    raise GraphcalError(
        f"the square (centre {np.round(centre, 4).tolist()} m) is not reachable inside the joint limits of "
        f"{nominal.name} with the tool pointing down; give a smaller --side or another --centre"
    )


def _random_joints(nominal: RobotModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """n joint vectors in the middle 70 % of the ranges, tool and wrist above 0.1 L."""
    lo, hi = np.asarray(nominal.lower), np.asarray(nominal.upper)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    floor = 0.1 * robot_size(nominal)
    found: list[np.ndarray] = []
    total = 0
    for _ in range(50):
        q = mid + half * rng.uniform(-0.7, 0.7, (max(64, 4 * n), nominal.n_joints))
        links = link_frames(nominal, q)[:, 1:, 2, 3]
        tool = forward(nominal, q)[:, 2, 3]
        keep = np.all(links > floor, axis=1) & (tool > floor)
        found.append(q[keep])
        total += int(keep.sum())
        if total >= n:
            break
    if total < n:
        raise GraphcalError(f"only {total} of {n} random poses of {nominal.name} keep the tool above the floor")
    return np.concatenate(found)[:n]


def _random_rotation(rng: np.random.Generator, angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    return Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()


def sagged_joints(true: RobotModel, q_command: np.ndarray, iterations: int = 20) -> np.ndarray:
    """Arm joints (N, n) rad under gravity: ``q = q_command - deflection(tau_motor(q))``.

    The encoders (motor side) read the commanded joints; the arm gives way
    by its own gravity torques through the spring constants (the inverse of
    thesis eq. 5.1), solved by fixed-point iteration.
    """
    q = np.array(q_command, dtype=float)
    for _ in range(iterations):
        q_new = q_command - deflection(true, motor_torques(true, q))
        if np.max(np.abs(q_new - q)) < 1e-15:
            return q_new
        q = q_new
    return q


def simulate_verification(truth: ShadowTruth, spec: VerificationSpec = VerificationSpec()) -> SimulatedVerification:
    """Simulate a verification measurement of the shadow robot (seeded, reproducible).

    The commanded joints come from the *nominal* model (the square by IK, or
    random joints); the measurement is the *true* robot at those joints
    (sagged under gravity when the truth has it), seen from the
    measurement frame, plus noise. See :class:`VerificationSpec`.
    """
    if spec.path not in DEFAULT_POSES:
        raise GraphcalError(f"--path must be one of {', '.join(DEFAULT_POSES)}, got '{spec.path}'")
    n = DEFAULT_POSES[spec.path] if spec.n_poses is None else spec.n_poses
    if n < MIN_POSES:
        raise GraphcalError(f"--poses must be at least {MIN_POSES}, got {n}")
    if spec.repeats < 1:
        raise GraphcalError(f"--repeats must be at least 1, got {spec.repeats}")
    for name in ("noise_position", "noise_orientation", "joint_noise"):
        if not getattr(spec, name) >= 0:
            raise GraphcalError(f"--{name.replace('_', '-')} must not be negative, got {getattr(spec, name)}")
    nominal, true = truth.nominal, truth.true
    rng = np.random.default_rng(spec.seed)
    size = robot_size(nominal)
    if spec.path == "square":
        centre = spec.centre if spec.centre is not None else (0.4 * size, 0.0, 0.25 * size)
        side = spec.side if spec.side is not None else 0.2 * size
        if not side > 0:
            raise GraphcalError(f"--side must be positive, got {side} m")
        q_path = _square_joints(nominal, square_points(centre, side, n), rng, spec.limit_margin)
    else:
        q_path = _random_joints(nominal, n, rng)
    rb = (Rotation.from_rotvec(spec.base_rotation).as_matrix() if spec.base_rotation is not None
          else _random_rotation(rng, math.radians(3.0)))
    tb = np.asarray(spec.base_translation if spec.base_translation is not None else rng.normal(0.0, 0.03, 3), float)
    rt = (Rotation.from_rotvec(spec.tool_rotation).as_matrix() if spec.tool_rotation is not None
          else _random_rotation(rng, math.radians(2.0)))
    q_command = np.tile(q_path, (spec.repeats, 1))
    target = np.tile(np.arange(n), spec.repeats)
    gravity = truth.gravity if spec.gravity is None else spec.gravity
    q_arm = sagged_joints(true, q_command) if gravity else q_command.copy()
    q_arm = q_arm + rng.normal(0.0, 1.0, q_arm.shape) * spec.joint_noise
    torques = motor_torques(true, q_arm) if gravity else None
    frames = forward(true, q_arm)
    u = np.asarray(spec.marker_offset, dtype=float)
    points = (frames[:, :3, 3] + frames[:, :3, :3] @ u) @ rb.T + tb
    position = points + rng.normal(0.0, 1.0, points.shape) * spec.noise_position
    rotvec = None
    if spec.orientation:
        rot = rb @ frames[:, :3, :3] @ rt
        noise = Rotation.from_rotvec(rng.normal(0.0, 1.0, (rot.shape[0], 3)) * spec.noise_orientation).as_matrix()
        rotvec = Rotation.from_matrix(noise @ rot).as_rotvec()
    return SimulatedVerification(spec=spec, truth=truth, q_command=q_command, q_true=q_arm, target=target,
                                 position=position, rotvec=rotvec, torques=torques, base_rotation=rb,
                                 base_translation=tb, tool_rotation=rt, gravity=bool(gravity))


# ====================================================================== CLI






