"""A simulated verification measurement of a shadow robot (thesis 5.5, Fig. 5.10).

The truth is a dataset written by ``graphcal simulate`` (:func:`load_truth`:
its nominal and its true, shadow, robot). :func:`simulate_verification`
commands joints from the *nominal* model (the thesis's square by 6-D IK, or
random joints), measures the *true* robot there (sagged under gravity when
the truth has it) from an unknown measurement frame, adds noise, and writes
a verification CSV (format in :mod:`graphcal.verification.data`) that
:func:`graphcal.verification.verify.verify` reads, with the true frames
beside it in ``<stem>.truth.json``.

Command line::

    graphcal simulate-verification OUT.csv --truth DATASET_DIR [--path square|random] [--poses N]
        [--noise-position M] [--noise-orientation RAD] [--repeats K] [--seed S]
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from graphcal.data.compliance import Friction
from graphcal.data.dataset import load_dataset
from graphcal.data.export import model_from_block
from graphcal.errors import GraphcalError, param
from graphcal.io import read_text, write_outputs
from graphcal.robot.geometry import robot_size
from graphcal.robot.gravity import deflection, motor_torques
from graphcal.robot.ik import pose_ik
from graphcal.robot.kinematics import forward, link_frames
from graphcal.robot.model import RobotModel
from graphcal.simulation.encoders import approach_signs
from graphcal.simulation.options import DEFAULT_POSES
from graphcal.simulation.reach import ik_seeds_toward
from graphcal.simulation.shadow import check_pose_count
from graphcal.units import JOINT_NOISE, LINK, POSITION
from graphcal.verification.data import MIN_POSES, POSITION_COLUMNS, ROTVEC_COLUMNS, TARGET_COLUMN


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
    #: the dataset's ``[friction]`` block: the robot stops at every verification pose holding stiction
    friction: Friction | None = None


def load_truth(dataset_dir: Path | str) -> ShadowTruth:
    """The shadow robot of a dataset written by ``graphcal simulate`` (its ``truth.json``)."""
    root = Path(dataset_dir)
    truth_path = root / "truth.json"
    if not truth_path.is_file():
        raise GraphcalError(f"{truth_path}: not found; {param('truth')} takes a dataset directory written by "
                            "graphcal simulate")
    ds = load_dataset(root)
    try:
        truth = json.loads(read_text(truth_path))
    except json.JSONDecodeError as exc:
        raise GraphcalError(f"{truth_path}: not valid JSON: {exc}") from None
    if not isinstance(truth, dict):
        raise GraphcalError(f"{truth_path}: must be a JSON object with the true 'model' (or 'dh')")
    if "model" in truth:
        true = model_from_block(ds.robot, truth["model"], f"{truth_path}: 'model'")
    elif "dh" in truth:
        try:
            dh = np.asarray(truth["dh"], dtype=float)
        except (TypeError, ValueError, OverflowError):
            dh = np.empty(0)
        if dh.shape != (ds.robot.n_joints, 4):
            raise GraphcalError(f"{truth_path}: 'dh' must be a {ds.robot.n_joints}x4 table [a, alpha, d, theta]")
        true = model_from_block(ds.robot, {"convention": list(ds.robot.convention),
                                           "joints": [dict(zip(("a", "alpha", "d", "theta"), row, strict=True))
                                                      for row in dh.tolist()],
                                           "tool": list(ds.robot.tool)}, f"{truth_path}: 'dh'")
    else:
        raise GraphcalError(f"{truth_path}: has neither 'model' nor 'dh': not written by graphcal simulate")
    return ShadowTruth(friction=None if ds.dynamics is None else ds.dynamics.friction,
                       nominal=ds.robot, true=true, gravity=bool(truth.get("gravity", False)),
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
    torques ``tau1..taun``. When the truth dataset has a ``[friction]`` block
    the robot stops at every pose (``MoveAbsJ`` fine points): its torques also
    hold the stiction ``(Fc + Fs)`` with the sign of each joint's last motion
    along the path, and the file gets ``dq1..dqn = 0`` and ``approach1..approachn``.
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
    #: with the truth's ``[friction]``: at rest (zeros) and the sign of each joint's last motion, (N, n)
    velocities: np.ndarray | None = None
    approach: np.ndarray | None = None

    def csv_text(self) -> str:
        """The verification CSV: q1..qn, px, py, pz[, gx, gy, gz], target[, tau1..taun][, dq1..dqn,
        approach1..approachn]."""
        n = self.q_command.shape[1]
        header = [f"q{i + 1}" for i in range(n)] + list(POSITION_COLUMNS)
        if self.rotvec is not None:
            header += list(ROTVEC_COLUMNS)
        header.append(TARGET_COLUMN)
        if self.torques is not None:
            header += [f"tau{i + 1}" for i in range(n)]
        if self.approach is not None:
            header += [f"dq{i + 1}" for i in range(n)] + [f"approach{i + 1}" for i in range(n)]
        lines = [",".join(header)]
        for k in range(self.q_command.shape[0]):
            row = [repr(float(v)) for v in self.q_command[k]] + [repr(float(v)) for v in self.position[k]]
            if self.rotvec is not None:
                row += [repr(float(v)) for v in self.rotvec[k]]
            row.append(str(int(self.target[k])))
            if self.torques is not None:
                row += [repr(float(v)) for v in self.torques[k]]
            if self.approach is not None:
                row += [repr(float(v)) for v in self.velocities[k]] + [str(int(v)) for v in self.approach[k]]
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
        write_outputs({path: self.csv_text(), truth_path: json.dumps(self.truth_json(), indent=2) + "\n"})
        return path, truth_path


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
    mid, half = nominal.sampling_range()
    lo, hi = mid - half, mid + half
    centre = points.mean(axis=0)
    seeds = ik_seeds_toward(nominal, rng, np.tile(centre, (48, 1)))
    seeds[0, 1:] = mid[1:]  # the first seed: every joint but the base in the middle of its range
    rot = np.broadcast_to(SQUARE_ORIENTATION, (len(seeds), 3, 3))
    q_c, ok = pose_ik(nominal, np.broadcast_to(centre, (len(seeds), 3)), rot, seeds)
    ok &= _inside(nominal, q_c, margin)
    if not ok.any():
        raise GraphcalError(
            f"the square's centre {np.round(centre, 4).tolist()} m is out of reach of {nominal.name} with the tool "
            f"pointing down; give another {param('centre')}"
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
        f"{nominal.name} with the tool pointing down; give a smaller {param('side')} or another {param('centre')}"
    )


def _random_joints_above_floor(nominal: RobotModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """n joint vectors uniform in the middle 70 % of the ranges whose tool and every link frame
    stay above 0.1 L (L: :func:`robot_size`), by rejection."""
    mid, half = nominal.sampling_range()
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
        raise GraphcalError(f"{param('path')} must be one of {', '.join(DEFAULT_POSES)}, got '{spec.path}'")
    n = DEFAULT_POSES[spec.path] if spec.n_poses is None else spec.n_poses
    if n < MIN_POSES:
        raise GraphcalError(f"{param('n_poses')} must be at least {MIN_POSES}, got {n}")
    if spec.repeats < 1:
        raise GraphcalError(f"{param('repeats')} must be at least 1, got {spec.repeats}")
    for name in ("noise_position", "noise_orientation", "joint_noise"):
        if not getattr(spec, name) >= 0:
            raise GraphcalError(f"{param(name)} must not be negative, got {getattr(spec, name)}")
    if spec.joint_noise > 0:  # zero: the arm repeats exactly
        JOINT_NOISE.check(spec.joint_noise, "joint_noise")
    for axis, value in zip("xyz", spec.centre if spec.centre is not None else (), strict=False):
        POSITION.check(value, f"centre {axis}")
    for axis, value in zip("xyz", spec.marker_offset, strict=True):
        LINK.check(value, f"marker_offset {axis}")
    if spec.side is not None:
        LINK.check(spec.side, "side")
    check_pose_count(n * spec.repeats)
    nominal, true = truth.nominal, truth.true
    rng = np.random.default_rng(spec.seed)
    size = robot_size(nominal)
    if spec.path == "square":
        centre = spec.centre if spec.centre is not None else (0.4 * size, 0.0, 0.25 * size)
        side = spec.side if spec.side is not None else 0.2 * size
        if not side > 0:
            raise GraphcalError(f"{param('side')} must be positive, got {side} m")
        q_path = _square_joints(nominal, square_points(centre, side, n), rng, spec.limit_margin)
    else:
        q_path = _random_joints_above_floor(nominal, n, rng)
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
    velocities = approach = None
    if torques is not None and truth.friction is not None:  # stopped at every pose (MoveAbsJ fine points)
        approach = approach_signs(q_command)
        velocities = np.zeros(q_command.shape)
        torques = torques + truth.friction.static * approach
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
                                 base_translation=tb, tool_rotation=rt, gravity=bool(gravity),
                                 velocities=velocities, approach=approach)
