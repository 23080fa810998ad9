"""The verification measurement and the models it judges (thesis 5.5).

The robot is sent to joint positions (``MoveAbsJ``); an external system (a
laser tracker, an optical CMM such as the thesis's Nikon K600) measures
where the tool really is, in its own frame. This module reads that
measurement (:func:`load_verification`) and the model(s) to verify against
it (:func:`load_models`); :mod:`graphcal.verification.verify` compares them.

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
``dq1`` ... ``dqn``       no        joint velocities, rad/s (0 at rest): with the
                                    dataset's ``[friction]`` block the friction of eq. 3.6
                                    is filtered out of the torques first
``approach1`` ...         no        the sign of each joint's last motion (+1, -1, 0):
                                    at rest the stiction ``(Fc + Fs) approach`` is filtered
                                    out too (:mod:`graphcal.data.compliance`)
``xpx, xpy, xpz``,        no        instead of ``gx, gy, gz``: the positions (m) of two
``ypx, ypy, ypz``                   more markers, on the TCP frame's x and y axes
                                    (thesis Fig. 5.9; ``px, py, pz`` is the one at its
                                    origin): the orientation is the frame they define
                                    (:func:`graphcal.verification.base_frame.tcp_frames`)
========================  ========  ===================================================

The measured point is the tool point of the model (the ball centre, the
origin of the tool frame) unless ``fit_tool_offset`` is asked for, which
fits a constant marker offset in the tool frame. Row numbers in messages
count data rows from 1, blank lines not counted; the message gives the
file line beside it (:mod:`graphcal.data.tables`).

MODEL_OR_RESULT
---------------
A calibration result (``CalibrationResult.read`` of a ``graphcal solve --json``
file: the calibrated model is its ``model`` block, the nominal the robot its
``robot`` entry names), or a robot TOML / built-in name (compared against
``--nominal``, or the file's ``nominal_robot`` as ``graphcal export`` writes it;
alone otherwise).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from graphcal.data.compliance import Dynamics, checked_signs
from graphcal.data.experiment import Experiment
from graphcal.data.export import Calibration, calibration_name, resolve_robot
from graphcal.data.tables import Table, read_table, read_toml
from graphcal.errors import DatasetError, GraphcalError, param
from graphcal.io import read_text
from graphcal.robot.files import has_urdf_suffix, load_robot
from graphcal.robot.model import RobotModel
from graphcal.units import TRACKER
from graphcal.verification.base_frame import collinear_markers, tcp_frames

POSITION_COLUMNS = ("px", "py", "pz")
ROTVEC_COLUMNS = ("gx", "gy", "gz")
#: the markers on the TCP frame's x and y axes (their positions, m), an orientation instead of gx, gy, gz
MARKER_COLUMNS = ("xpx", "xpy", "xpz", "ypx", "ypy", "ypz")
TARGET_COLUMN = "target"
#: Fewest poses that determine a base frame (6 dof) with some redundancy.
MIN_POSES = 4
#: Largest |px|, |py|, |pz| (m) read as a position: beyond it (a damaged cell, not a unit mistake,
#: which :mod:`graphcal.verification.verify` names) the base-frame fit would only overflow.
MAX_POSITION = 1e6
#: Largest |target| id (an integer a float holds exactly).
MAX_TARGET = 1e15
_Q_RE = re.compile(r"^q([1-9][0-9]*)$")
_TAU_RE = re.compile(r"^tau([1-9][0-9]*)$")
_DQ_RE = re.compile(r"^dq([1-9][0-9]*)$")
_APPROACH_RE = re.compile(r"^approach([1-9][0-9]*)$")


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
        Data row of each pose in the file, from 1 (blank lines not counted).
    lines : (N,) int array or None
        The file line of each pose (None: not read from a file); messages name it
        beside the row (:func:`graphcal.data.tables.located`).
    """

    path: str
    q: np.ndarray
    position: np.ndarray
    rotvec: np.ndarray | None
    target: np.ndarray | None
    torques: np.ndarray | None
    rows: np.ndarray
    lines: np.ndarray | None = None
    #: joint velocities ``dq1..dqn`` (N, n) rad/s, when the file has them (friction filtering)
    velocities: np.ndarray | None = None
    #: the sign of each joint's last motion ``approach1..approachn`` (N, n), when the file has them (stiction)
    approach: np.ndarray | None = None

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


def _joint_columns(table: Table, regex: re.Pattern[str], prefix: str) -> list[str]:
    """The contiguous ``<prefix>1..<prefix>n`` columns of the header ([] when none)."""
    found = sorted(int(m.group(1)) for h in table.header if (m := regex.match(h)))
    if not found:
        return []
    for k in range(1, found[-1] + 1):
        if k not in found:
            raise table.missing(f"{prefix}{k}", f"it has {prefix}{found[-1]}: give {prefix}1..{prefix}{found[-1]}")
    return [f"{prefix}{k}" for k in range(1, found[-1] + 1)]


def _marker_columns(table: Table, rotvec: bool) -> bool:
    """Whether the file gives the orientation by the markers xpx..ypz (all of them, and no gx, gy, gz)."""
    markers = [c for c in MARKER_COLUMNS if c in table.header]
    if markers and len(markers) != len(MARKER_COLUMNS):
        missing = next(c for c in MARKER_COLUMNS if c not in table.header)
        raise table.missing(missing, "a TCP frame from markers needs xpx, xpy, xpz and ypx, ypy, ypz (m)")
    if markers and rotvec:
        raise DatasetError(f"{table.path}: has both gx, gy, gz and the markers xpx..ypz; give one orientation")
    return bool(markers)


def _marker_orientation(table: Table, position: np.ndarray) -> np.ndarray:
    """The orientations (N, 3) rad, rotation vectors, of the TCP frames the markers px, xpx, ypx define."""
    marked = table.numeric(list(MARKER_COLUMNS))
    table.check_plausible(marked, list(MARKER_COLUMNS), TRACKER,
                          "the markers look like mm: a verification CSV is in m (divide by 1000)")
    bad = collinear_markers(position, marked[:, :3], marked[:, 3:])
    if bad.any():
        raise DatasetError(f"{table.where(int(np.argmax(bad)), 'xpx')}: the markers at px, xpx and ypx lie on one "
                           "line; they define no TCP frame")
    return Rotation.from_matrix(tcp_frames(position, marked[:, :3], marked[:, 3:])).as_rotvec()


def _approach(table: Table, columns: list[str]) -> np.ndarray:
    """The columns ``approach1..approachn`` (N, n): each cell +1, -1 or 0."""
    return checked_signs(table.numeric(columns), columns, table.where, table.cell)


def _dynamics_columns(table: Table, path: Path, n: int) -> tuple[list[str], list[str], list[str]]:
    """The columns ``tau1..``, ``dq1..`` and ``approach1..``: each none or one per joint (``n``)."""
    tau_cols = _joint_columns(table, _TAU_RE, "tau")
    if tau_cols and len(tau_cols) != n:
        raise DatasetError(
            f"{path}: has {len(tau_cols)} torque columns tau1..tau{len(tau_cols)} for {n} joints; "
            f"give tau1..tau{n} or none"
        )
    dq_cols = _joint_columns(table, _DQ_RE, "dq")
    approach_cols = _joint_columns(table, _APPROACH_RE, "approach")
    for cols, prefix in ((dq_cols, "dq"), (approach_cols, "approach")):
        if cols and len(cols) != n:
            raise DatasetError(f"{path}: has {len(cols)} columns {prefix}1..{prefix}{len(cols)} for {n} "
                               f"joints; give {prefix}1..{prefix}{n} or none")
    return tau_cols, dq_cols, approach_cols


def _targets(table: Table) -> np.ndarray:
    """The ``target`` column: integer target ids (N,)."""
    values = table.numeric([TARGET_COLUMN])[:, 0]
    bad = (values != np.round(values)) | (np.abs(values) > MAX_TARGET)
    if bad.any():
        k = int(np.argmax(bad))
        raise DatasetError(f"{table.where(k, TARGET_COLUMN)}: '{table.cell(k, TARGET_COLUMN)}' is not an "
                           f"integer target id (up to {MAX_TARGET:.0e})")
    return values.astype(int)


def load_verification(path: Path | str) -> VerificationData:
    """Read and validate a verification CSV (format in the module docstring).

    Raises :class:`~graphcal.errors.DatasetError` with a one-line message
    naming the file, and the row and column where there is one.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: verification file not found")
    needs = "q1..qn (rad), px, py, pz (m)"
    table = read_table(path, f"a verification file needs a header row {needs} and one row per pose",
                       allow_empty=True)
    header, body = table.header, table.body
    seen = set(header)
    q_cols = _joint_columns(table, _Q_RE, "q")
    if not q_cols:
        raise table.missing("q1", f"a verification file needs {needs}")
    for c in POSITION_COLUMNS:
        if c not in seen:
            raise table.missing(c, f"a verification file needs {needs}")
    present = [c for c in ROTVEC_COLUMNS if c in seen]
    if present and len(present) != 3:
        missing = next(c for c in ROTVEC_COLUMNS if c not in seen)
        raise table.missing(missing, "an orientation needs all of gx, gy, gz (rotation vector, rad)")
    markers = _marker_columns(table, bool(present))
    tau_cols, dq_cols, approach_cols = _dynamics_columns(table, path, len(q_cols))
    if not body:
        raise DatasetError(f"{path}: the table has a header but no data rows")

    def column(name: str) -> np.ndarray:
        return table.numeric([name])[:, 0]

    q = np.column_stack([column(c) for c in q_cols])
    position = np.column_stack([column(c) for c in POSITION_COLUMNS])
    rotvec = np.column_stack([column(c) for c in ROTVEC_COLUMNS]) if present else None
    if markers:
        rotvec = _marker_orientation(table, position)
    torques = np.column_stack([column(c) for c in tau_cols]) if tau_cols else None
    velocities = np.column_stack([column(c) for c in dq_cols]) if dq_cols else None
    approach = _approach(table, approach_cols) if approach_cols else None
    target = _targets(table) if TARGET_COLUMN in seen else None
    if len(body) < MIN_POSES:
        raise DatasetError(
            f"{path}: {len(body)} poses; at least {MIN_POSES} are needed to fit the base frame (6 dof)"
        )
    big = np.abs(position) > MAX_POSITION
    if big.any():
        k, c = (int(v) for v in np.argwhere(big)[0])
        raise DatasetError(f"{table.where(k, POSITION_COLUMNS[c])}: {position[k, c]:.6g} m is not a measured "
                           f"position (more than {MAX_POSITION:g} m from the measurement frame's origin)")
    table.check_plausible(position, POSITION_COLUMNS, TRACKER,
                          "the positions look like mm: a verification CSV is in m (divide px, py, pz by 1000)")
    with np.errstate(over="ignore", invalid="ignore"):
        spread = np.linalg.svd(position - position.mean(axis=0), compute_uv=False)
    if spread[1] < 1e-6 * max(spread[0], 1e-300) or spread[0] < 1e-9:
        raise DatasetError(
            f"{path}: the measured points (px, py, pz) lie on one line; the base frame's rotation about it "
            "is not determined: measure poses that span a plane or a volume"
        )
    rows, lines = table.rows, table.lines
    for a in (q, position, rotvec, torques, rows, lines, target, velocities, approach):
        if a is not None:
            a.setflags(write=False)
    return VerificationData(path=str(path), q=q, position=position, rotvec=rotvec, target=target,
                            torques=torques, rows=rows, lines=lines, velocities=velocities, approach=approach)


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
    #: a result's dataset directory (its ``dataset_path``, found as the result's own loader finds it), or None
    dataset: str | None = None

    def labelled(self) -> list[tuple[str, RobotModel]]:
        """``[("nominal", ...), ("calibrated", ...)]``, or ``[("model", ...)]`` alone."""
        if self.nominal is None:
            return [("model", self.calibrated)]
        return [("nominal", self.nominal), ("calibrated", self.calibrated)]


def is_result_spec(spec: str | Path) -> bool:
    """Whether MODEL_OR_RESULT names a result JSON (read with ``CalibrationResult.read``)."""
    return str(spec).endswith(".json")


def load_models(spec: str | Path | Calibration, nominal: str | None = None) -> ModelsToVerify:
    """The models of MODEL_OR_RESULT: a calibration result, a robot TOML path or a built-in robot name.

    Parameters
    ----------
    spec : a calibration result (``CalibrationResult.read(path, nominal=...)`` of a ``graphcal solve --json``
        file; its nominal is the one it was read with), a robot TOML path or a built-in name.
    nominal : for a robot TOML or name, the nominal robot to compare with (built-in name or TOML path);
        default the file's ``nominal_robot`` key (as ``graphcal export`` writes it), else none.
    """
    if not isinstance(spec, (str, Path)):
        if nominal is not None:
            raise GraphcalError(f"{calibration_name(spec)}: a result's nominal is the one it was read with: "
                                f"give {param('nominal')} to CalibrationResult.read")
        return ModelsToVerify(calibrated=spec.calibrated, nominal=spec.nominal, source=calibration_name(spec),
                              kind="result", dataset=_dataset_directory(spec.dataset_path, Path(spec.source or ".")))
    text = str(spec)
    if is_result_spec(text):
        raise GraphcalError(f"{text}: a result JSON is read with CalibrationResult.read(path); pass the result")
    model = load_robot(text)
    ref = nominal
    bases: list[Path] = []
    if model.path and Path(model.path).is_file():
        bases.append(Path(model.path).parent)
        if ref is None:
            try:
                ref = tomllib.loads(read_text(model.path)).get("nominal_robot")
            except (tomllib.TOMLDecodeError, GraphcalError):  # pragma: no cover - load_robot parsed it already
                ref = None
            ref = ref if isinstance(ref, str) and ref else None
    reference = None
    if ref is not None:
        try:
            links = ({"tip": model.urdf[2], **({"base": model.urdf[1]} if model.urdf[1] else {})}
                     if has_urdf_suffix(ref) and model.urdf is not None else {})
            reference, _ = resolve_robot(ref, bases, **links)
        except GraphcalError as exc:
            raise GraphcalError(f"{text}: nominal robot: {exc}") from None
        if reference.n_joints != model.n_joints:
            raise GraphcalError(f"{text}: has {model.n_joints} joints, the nominal '{reference.name}' "
                                f"has {reference.n_joints}")
    return ModelsToVerify(calibrated=model, nominal=reference, source=text, kind="robot")


def _dataset_directory(recorded: object, result: Path) -> str | None:
    """A result's ``dataset_path`` as a directory holding experiment.toml: as recorded, else beside the result."""
    if not isinstance(recorded, str) or not recorded:
        return None
    for candidate in (Path(recorded), result.parent / recorded):
        if (candidate / "experiment.toml").is_file():
            return str(candidate)
    return None


def load_dynamics(directory: Path | str) -> Dynamics | None:
    """The ``[dynamics]`` block (with ``[friction]``) of a dataset directory's experiment.toml, as the dataset
    loader reads it (None when it has none)."""
    root = Path(directory)
    source = root / "experiment.toml"
    if not source.is_file():
        raise DatasetError(f"{root}: no experiment.toml; the dynamics come from a dataset directory")
    return Experiment.from_mapping(read_toml(source, "a dataset's experiment.toml"), source=source,
                                   base_dir=root).dynamics
