"""Ball-bar programs (thesis 4.2, Figs 4.4-4.6): spirals, IK, RAPID and CSV, simulation.

A program is what the robot runs while its tool ball is tied to the fixture
by the rod. Everything happens on the ball-bar *sphere* (centre = fixture,
radius = rod length):

1. **Targets** (:func:`plan_targets`). Around each chosen direction (a unit
   vector from the fixture centre) a spherical spiral: angular distance
   from its centre ``radius * t`` (rad), azimuth ``2 pi density t``
   (``density`` revolutions), ``t`` from 0 to 1, with one target every
   ``spacing`` m of arc length on the sphere, starting at the spiral's
   centre and ending on its rim. Along the spiral the *tool* (the cardan
   joint's robot side) re-orients: the tool z axis is tilted away from the
   rod (the direction ball -> fixture) by a tilt vector that traces a
   rosette ``T(u) = limit sin(u) (cos k u, sin k u)`` (``k`` = 0.618..., so
   the petals sweep the whole disc) inside the cardan ``orientation_limit``
   (rad), travelled at ``orientation_rate`` rad per m of ball travel.
   The rate is rounded so that every spiral ends on a whole number of
   petals, i.e. with tilt zero: the tilt is zero at every spiral's start
   and end, on every transport path and at the dock, so the orientation
   schedule is continuous over the whole program.
   Spirals are joined by **transport paths**: great circles on the sphere
   (slerp between the end of one spiral and the start of the next) with the
   same spacing. They stay *on* the sphere because the rod stays attached
   during the whole program (a path off the sphere would stretch the rod).
   The program starts and ends at the **dock** (a point on the sphere,
   tilt zero), where the ball-bar is attached and released:
   dock -> transport -> spiral 1 -> transport -> spiral 2 ... -> transport -> dock.

2. **Inverse kinematics** (:func:`solve_path`, :func:`track_ik`) of the
   *nominal* model, task-priority Gauss-Newton: the ball position (3 DOF)
   is the hard primary task; in its null space a secondary task pulls the
   tool z axis towards its schedule (2 DOF) while penalising joint motion
   from the previous target (weight ``orientation_damping``). The roll
   about the tool axis is not constrained by the ball-bar (the cardan
   joint has 2 DOF, the gimbal 3, so the rod may spin); it follows a roll
   schedule of the last joint (``roll_limit``, ``roll_rate``) so that the
   parameters it moves are observed. Along a path the tool axis is tracked
   by one damped step per target (resolved rate): near the wrist
   singularity (tool axis along the forearm) the tool lags behind its
   schedule instead of spinning joint 4, and the wrist may pass through
   the singularity smoothly. Joint limits (thesis Tables B.1, B.2, less
   ``limit_margin``) are an active set (a joint that reaches its limit is
   held there) and, within 0.5 rad of a limit, the joint regulariser pulls
   inwards. The solver is vectorised over a batch of targets (every array
   operation works on (M, ...) stacks; the start is found from 64 seeds in
   one batch). Along a path it runs target by target, a Python loop over
   the few hundred targets of a program, because each target is
   warm-started from the previous solution (with a linear predictor from
   the two before): that chain is what keeps the arm in one
   configuration. Checking the finished program is one vectorised pass.
   A target is **unreachable** when the ball cannot be put there inside
   the limits, the tool tilt would exceed the cardan limit, the arm
   configuration would change (sign of the determinant of the
   wrist-point Jacobian over joints 1-3: a shoulder or elbow flip), a
   joint would jump more than ``max_joint_step`` from the previous target,
   or the joint-space move from the previous target would take the ball
   more than ``max_excursion`` off the sphere. Unreachable targets are left
   out of the program and listed in :attr:`Program.unreachable`, in the
   CSV and RAPID headers and on the command line, never dropped silently.

3. **Export**: :meth:`Program.rapid` writes a RAPID module (``MODULE ...
   ENDMODULE``, one ``CONST jointtarget`` per target in degrees with the
   external axes 9E9, ``MoveAbsJ`` through them in order; recorded spiral
   targets and the dock use zone ``fine``, transport targets ``z5``);
   :func:`parse_rapid` reads it back. :meth:`Program.csv` writes the same
   program in radians (columns ``q1..q6, kind, spiral, target``, with the
   set-up in ``#`` header lines); :func:`load_program` reads it. graphcal's
   joint angles are exported as they are, i.e. the models are taken to use
   the controller's axis angles and signs.

   Between two targets the controller interpolates in joint space, so the
   nominal ball leaves the sphere by roughly ``spacing**2 / (8 l)`` (0.2 mm
   for 20 mm on a 0.25 m rod), which the soft-servoed robot and the rod
   take up.

4. **Simulation** (:func:`simulate_program`): the shadow robot (nominal
   plus errors, :mod:`graphcal.simulate`) runs the program. At every target
   it makes the least joint motion from the programmed joints that puts
   its own tool ball on the true sphere (:func:`graphcal.ik.project_to_sphere`:
   the rod pulls the soft-servoed robot there), and its joint readings get
   encoder noise. Only spiral targets are recorded poses; transport and
   dock targets are motion between the measurements and are not recorded
   (the thesis logs while the spirals run). The result is a
   :class:`graphcal.simulate.Simulation`, written as a dataset with
   ``truth.json`` exactly like ``graphcal simulate``.

SI units throughout (m, rad); degrees only in the RAPID text.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from graphcal.errors import GraphcalError
from graphcal.robot.gravity import deflection, motor_torques
from graphcal.robot.ik import project_to_sphere
from graphcal.io import atomic_write, check_output_dir, parse_point
from graphcal.robot.kinematics import jacobians, link_frames, tool_positions
from graphcal.robot.model import RobotModel, load_robot
from graphcal.robot.geometry import default_setup
from graphcal.program.options import DEFAULT_DIRECTIONS, ProgramError, ProgramOptions, SpiralOptions

#: Target kinds, in the CSV's ``kind`` column.
KINDS = ("dock", "transport", "spiral")
#: Rosette frequency ratio of the tilt schedule (1 / golden ratio): the petals never repeat.
ROSETTE_RATIO = (math.sqrt(5.0) - 1.0) / 2.0
#: Within this distance (rad) of a joint limit the IK's joint regulariser
#: pulls the joint back towards the inside of its range.
LIMIT_ZONE = 0.5
#: External axes of a jointtarget when the robot has none.
RAPID_NO_AXIS = "9E9"




# ---------------------------------------------------------------- options


#: Default spiral centres (directions from the fixture, base frame, robot
#: base towards -x): the top of the sphere, three 55 deg from vertical (away
#: from the robot and to both sides) and two 30 deg from vertical on the
#: robot's side (cf. thesis Fig. 4.6). Lower on the robot's side, and on its
#: left there, the wrist of the IRB140 and IRB6640 meets its singularity
#: (tool axis along the forearm) and targets become unreachable.




# ------------------------------------------------------------ target path
@dataclass(frozen=True, eq=False)
class TargetPath:
    """The planned targets of a program, before IK. Base frame, SI.

    Attributes
    ----------
    centre : (3,) array, m
        Fixture (sphere) centre.
    rod_length : float, m
        Sphere radius.
    positions : (M, 3) array, m
        Tool-ball targets on the sphere.
    tool_axis : (M, 3) array
        Desired tool z axis (unit vectors).
    tilt : (M,) array, rad
        Angle of ``tool_axis`` from the rod direction (ball -> centre).
    kinds : tuple of str, length M
        ``"dock"``, ``"transport"`` or ``"spiral"``.
    spiral : (M,) int array
        Spiral index (0-based) of spiral targets, -1 otherwise.
    roll : (M,) array, rad
        Scheduled position of the last joint (the roll about the tool axis).
    rates : tuple of float, rad per m
        The orientation rate each spiral actually uses (after rounding).
    """

    centre: np.ndarray
    rod_length: float
    positions: np.ndarray
    tool_axis: np.ndarray
    tilt: np.ndarray
    kinds: tuple[str, ...]
    spiral: np.ndarray
    roll: np.ndarray
    rates: tuple[float, ...] = ()

    @property
    def n_targets(self) -> int:
        return int(self.positions.shape[0])


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _spiral_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``axis`` to a right-handed frame (b1, b2, axis)."""
    ref = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    b1 = _unit(ref - (ref @ axis) * axis)
    return b1, np.cross(axis, b1)


def spiral_length(options: SpiralOptions, rod_length: float) -> float:
    """Arc length (m) of one spiral on a sphere of radius ``rod_length`` (m)."""
    t = np.linspace(0.0, 1.0, 4001 + int(400 * options.density))
    speed = rod_length * np.hypot(options.radius, np.sin(options.radius * t) * 2 * math.pi * options.density)
    return float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t)))


def spacing_for_poses(n_poses: int, n_spirals: int, options: SpiralOptions, rod_length: float) -> float:
    """The spacing (m) that gives about ``n_poses`` spiral targets over ``n_spirals`` spirals."""
    per = max(n_poses / max(n_spirals, 1) - 1.0, 1.0)
    return spiral_length(options, rod_length) / per


def _cumulative(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _tilt_schedule(s: np.ndarray, total: float, options: SpiralOptions) -> tuple[np.ndarray, float]:
    """Tilt vectors (len(s), 2) in rad along a spiral of arc length ``total`` (m), and the rate used."""
    limit, rate = options.orientation_limit, options.orientation_rate
    if limit == 0.0 or rate == 0.0 or total == 0.0:
        return np.zeros((s.size, 2)), 0.0
    u = np.linspace(0.0, 60.0 * math.pi, 30001)
    rosette = limit * np.sin(u)[:, None] * np.column_stack([np.cos(ROSETTE_RATIO * u), np.sin(ROSETTE_RATIO * u)])
    arc = _cumulative(rosette)  # tilt travelled (rad) as a function of u
    u_nominal = np.interp(rate * total, arc, u)
    petals = max(1, int(round(u_nominal / math.pi)))
    if petals * math.pi > u[-1]:
        raise ProgramError(f"orientation rate {rate} rad/m is too high for a {total:.3f} m spiral")
    arc_end = float(np.interp(petals * math.pi, u, arc))
    us = np.interp(s / total * arc_end, arc, u)
    tilt = limit * np.sin(us)[:, None] * np.column_stack([np.cos(ROSETTE_RATIO * us), np.sin(ROSETTE_RATIO * us)])
    return tilt, arc_end / total


def _tool_axis(normal: np.ndarray, b1: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """Tool z axes (M, 3) for outward sphere normals (M, 3) and tilt vectors (M, 2) rad.

    The tilt vector's components are along ``e1`` (``b1`` projected on the
    tangent plane) and ``e2 = n x e1``; tilt zero points the tool at the centre.
    """
    e1 = _unit(b1 - np.sum(b1 * normal, axis=1, keepdims=True) * normal)
    e2 = np.cross(normal, e1)
    angle = np.linalg.norm(tilt, axis=1)
    sinc = np.where(angle > 0, np.sin(angle) / np.where(angle > 0, angle, 1.0), 1.0)
    return _unit(-np.cos(angle)[:, None] * normal + sinc[:, None] * (tilt[:, :1] * e1 + tilt[:, 1:] * e2))


def spiral_targets(
    centre: np.ndarray, rod_length: float, direction: np.ndarray, options: SpiralOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """One spiral's targets.

    Parameters
    ----------
    centre : (3,) array, m
    rod_length : float, m
    direction : (3,) array, the spiral's centre direction from ``centre``
    options : SpiralOptions

    Returns
    -------
    positions : (M, 3) array, m
    tool_axis : (M, 3) array of unit vectors
    tilt : (M,) array, rad, tool axis from the rod direction
    rate : float, rad per m, the orientation rate used
    """
    axis = _unit(direction)
    b1, b2 = _spiral_basis(axis)
    t = np.linspace(0.0, 1.0, 4001 + int(400 * options.density))
    theta = options.radius * t
    phi = 2 * math.pi * options.density * t
    normals = (np.cos(theta)[:, None] * axis
               + np.sin(theta)[:, None] * (np.cos(phi)[:, None] * b1 + np.sin(phi)[:, None] * b2))
    s_dense = _cumulative(rod_length * normals)
    total = float(s_dense[-1])
    s = np.linspace(0.0, total, int(math.ceil(total / options.spacing - 1e-9)) + 1)
    t_k = np.interp(s, s_dense, t)
    theta, phi = options.radius * t_k, 2 * math.pi * options.density * t_k
    n = (np.cos(theta)[:, None] * axis
         + np.sin(theta)[:, None] * (np.cos(phi)[:, None] * b1 + np.sin(phi)[:, None] * b2))
    tilt, rate = _tilt_schedule(s, total, options)
    tool = _tool_axis(n, np.broadcast_to(b1, n.shape), tilt)
    return np.asarray(centre) + rod_length * n, tool, np.linalg.norm(tilt, axis=1), rate


def great_circle(a: np.ndarray, b: np.ndarray, rod_length: float, spacing: float) -> np.ndarray:
    """Unit directions strictly between ``a`` and ``b`` on their great circle, ``spacing`` m apart.

    Opposite points are joined over the point halfway between them that is
    highest (largest z), or, for the poles, over +x.

    Parameters
    ----------
    a, b : (3,) unit vectors (directions from the fixture)
    rod_length : float, m (sphere radius)
    spacing : float, m (arc length between points)

    Returns
    -------
    (K, 3) array of unit vectors, K >= 0, end points excluded.
    """
    cos = float(np.clip(a @ b, -1.0, 1.0))
    angle = math.acos(cos)
    if angle < 1e-12:
        return np.zeros((0, 3))
    if math.pi - angle < 1e-6:  # opposite points: no unique great circle, go over a point between them
        ref = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        mid = _unit(ref - (ref @ a) * a)
        first = great_circle(a, mid, rod_length, spacing)
        return np.vstack([first, mid[None], great_circle(mid, b, rod_length, spacing)])
    k = int(math.ceil(angle * rod_length / spacing))
    f = np.arange(1, k) / k
    sin = math.sin(angle)
    return (np.sin((1 - f) * angle)[:, None] * a + np.sin(f * angle)[:, None] * b) / sin


def plan_targets(centre: Sequence[float], rod_length: float, options: ProgramOptions = ProgramOptions()) -> TargetPath:
    """All targets of a program: dock, spirals joined by transport paths, dock.

    Parameters
    ----------
    centre : (3,) fixture centre, m, base frame
    rod_length : sphere radius, m
    options : ProgramOptions

    Returns
    -------
    TargetPath
    """
    centre = np.asarray(centre, dtype=float)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise ProgramError(f"fixture centre must be X,Y,Z in m, got {centre.tolist()}")
    if not rod_length > 0:
        raise ProgramError(f"rod length must be positive (m), got {rod_length}")
    sp = options.spiral
    dock = _unit(np.asarray(options.dock if options.dock is not None else (0.0, 0.0, 1.0)))
    pos: list[np.ndarray] = []
    axis: list[np.ndarray] = []
    tilt: list[np.ndarray] = []
    kinds: list[str] = []
    spiral: list[np.ndarray] = []
    rates: list[float] = []

    def add(p: np.ndarray, a: np.ndarray, tl: np.ndarray, kind: str, index: int) -> None:
        pos.append(p)
        axis.append(a)
        tilt.append(tl)
        kinds.extend([kind] * len(p))
        spiral.append(np.full(len(p), index, dtype=int))

    def transport(a: np.ndarray, b: np.ndarray) -> None:
        n = great_circle(a, b, rod_length, sp.spacing)
        add(centre + rod_length * n, -n, np.zeros(len(n)), "transport", -1)

    add(centre + rod_length * dock[None], -dock[None], np.zeros(1), "dock", -1)
    last = dock
    for k, direction in enumerate(options.directions):
        p, a, tl, rate = spiral_targets(centre, rod_length, np.asarray(direction, float), sp)
        first = _unit(p[0] - centre)
        transport(last, first)
        add(p, a, tl, "spiral", k)
        rates.append(rate)
        last = _unit(p[-1] - centre)
    transport(last, dock)
    add(centre + rod_length * dock[None], -dock[None], np.zeros(1), "dock", -1)
    positions = np.concatenate(pos)
    travelled = _cumulative(positions)
    if options.roll_limit > 0 and options.roll_rate > 0:
        roll = options.roll_limit * np.sin(options.roll_rate / options.roll_limit * travelled)
    else:
        roll = np.zeros(len(positions))
    return TargetPath(
        centre=centre, rod_length=float(rod_length), positions=positions, tool_axis=np.concatenate(axis),
        tilt=np.concatenate(tilt), kinds=tuple(kinds), spiral=np.concatenate(spiral), roll=roll, rates=tuple(rates),
    )


# -------------------------------------------------------------------- IK
@dataclass(frozen=True)
class Unreachable:
    """A planned target left out of the program, and why.

    ``target`` is its index in the planned :class:`TargetPath`; ``spiral``
    is -1 for transport and dock targets.
    """

    target: int
    kind: str
    spiral: int
    reason: str

    def __str__(self) -> str:
        where = f"spiral {self.spiral}" if self.spiral >= 0 else self.kind
        return f"target {self.target} ({where}): {self.reason}"


def _tool_kinematics(model: RobotModel, shifted: RobotModel, q: np.ndarray):
    """Tool point, tool z axis and their joint Jacobians for q (M, n) rad.

    The tool axis Jacobian is the difference of the position Jacobians of
    the tool point and of a point 1 m further along the tool z axis
    (``shifted``), which works for either DH convention.
    """
    jp = jacobians(model, q, ())
    jz = jacobians(shifted, q, ())
    return jp.position, jp.joints, jz.position - jp.position, jz.joints - jp.joints


def _damped_pinv(jac: np.ndarray, damping: float | np.ndarray) -> np.ndarray:
    """Damped pseudo-inverses J^T (J J^T + mu^2 I)^-1 of a stack (M, r, n) -> (M, n, r)."""
    r = jac.shape[1]
    mu2 = np.broadcast_to(np.asarray(damping, float) ** 2, (jac.shape[0],))
    jjt = jac @ jac.transpose(0, 2, 1) + mu2[:, None, None] * np.eye(r)
    return np.linalg.solve(jjt, jac).transpose(0, 2, 1)


def _arm_sign(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Arm configuration (M,) +/-1: sign of det d(wrist point)/d(q1, q2, q3).

    The wrist point is the origin of frame 4; the sign flips only when the
    shoulder or the elbow passes a singular pose.
    """
    frames = link_frames(model, q)
    m = q.shape[0]
    base = np.broadcast_to(np.eye(4), (m, 1, 4, 4))
    chain = np.concatenate([base, frames], axis=1)  # frame 0..n
    wrist = chain[:, 4, :3, 3]
    cols = []
    for i in range(3):
        k = i if model.convention[i] == "dh" else i + 1
        z, o = chain[:, k, :3, 2], chain[:, k, :3, 3]
        cols.append(np.cross(z, wrist - o))
    return np.sign(np.linalg.det(np.stack(cols, axis=2)))


def track_ik(
    model: RobotModel,
    positions: np.ndarray,
    tool_axis: np.ndarray,
    q0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    q_ref: np.ndarray | None = None,
    tol: float = 1e-10,
    max_iter: int = 80,
    orientation_damping: float = 0.05,
    max_step: float = 0.2,
    orientation_iterations: int | None = None,
    centring: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints that put the tool point on ``positions`` and the tool z axis near ``tool_axis``.

    Task-priority Gauss-Newton, vectorised over M targets: the position is
    the primary task (solved exactly when reachable); in its null space the
    secondary task minimises

        ||z(q) - tool_axis||^2 + mu^2 ||q - q_ref||^2 + nu^2 sum_j ((q_j - m_j) / h_j)^2,

    (``mu = orientation_damping``, ``nu = centring``, ``m_j`` and ``h_j`` the
    middle and half-width of joint j's range),

    so the tool axis follows its schedule where that costs little joint
    motion and yields (lags behind the schedule) near a wrist singularity
    instead of spinning joint 4. Without ``q_ref`` the secondary task is
    plain damped least squares on the tool axis, iterated to convergence.
    Joints are clipped to ``[lower, upper]``; a joint that hits a limit is
    held there for the remaining iterations (an active set).

    Parameters
    ----------
    model : RobotModel
    positions : (M, 3) array, m
    tool_axis : (M, 3) array of unit vectors
    q0 : (M, n) array, rad, starting joints
    lower, upper : (n,) arrays, rad, joint limits to respect
    q_ref : (M, n) array, rad, or None: joints to stay near (the previous
        target; :func:`solve_path` puts the roll schedule in its last joint)
    tol : m, position tolerance
    max_iter : iterations
    orientation_damping : mu above (tool-axis error, unitless, per rad of joint motion)
    max_step : rad, largest joint step norm per iteration
    centring : nu above: a weak pull of every joint towards the middle of
        its range (with ``q_ref``), so that a wrist that keeps turning one way
        unwinds instead of running into its limit
    orientation_iterations : number of iterations with the tool-axis task
        (None: all). Along a path 1 gives resolved-rate tracking: one damped
        step towards the scheduled axis per target, then minimum-norm
        position corrections.

    Returns
    -------
    q : (M, n) array, rad
    position_error : (M,) array, m
    at_limit : (M, n) bool array, joints at a limit
    """
    shifted = model.with_parameters(tool_z=model.tool[2] + 1.0)
    q = np.clip(np.array(q0, dtype=float), lower, upper)
    m, n = q.shape
    locked = np.zeros((m, n), dtype=bool)
    eye = np.eye(n)
    mu2 = orientation_damping**2
    nu2 = centring**2
    mid = 0.5 * (lower + upper)
    weight = 1.0 / (0.5 * (upper - lower)) ** 2
    active = np.ones(m, dtype=bool)
    best = np.full(m, np.inf)
    stalled = np.zeros(m, dtype=int)
    for it in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        p, jp, z, jz = _tool_kinematics(model, shifted, q[idx])
        ep = positions[idx] - p
        eo = tool_axis[idx] - z
        err = np.linalg.norm(ep, axis=1)
        free = (~locked[idx]).astype(float)
        jp = jp * free[:, None, :]
        jz = jz * free[:, None, :]
        pinv_p = _damped_pinv(jp, 1e-4 * np.minimum(err, 1.0) + 1e-6)
        dq1 = (pinv_p @ ep[:, :, None])[:, :, 0]
        null = (eye - pinv_p @ jp) * free[:, None, :] * free[:, :, None]
        a = jz @ null
        rhs = eo - (jz @ dq1[:, :, None])[:, :, 0]
        if orientation_iterations is not None and it >= orientation_iterations:
            x = 0.0
        elif q_ref is None:
            x = (_damped_pinv(a, orientation_damping) @ rhs[:, :, None])[:, :, 0]
        else:
            b = (q[idx] + dq1 - q_ref[idx]) * free
            c = (q[idx] + dq1 - mid) * free * weight
            lhs = a.transpose(0, 2, 1) @ a + mu2 * null + nu2 * (null * weight[None, None, :]) @ null + 1e-12 * eye
            g = (a.transpose(0, 2, 1) @ rhs[:, :, None] - mu2 * (null @ b[:, :, None])
                 - nu2 * (null @ c[:, :, None]))
            x = (null @ np.linalg.solve(lhs, g))[:, :, 0]
        dq = dq1 + x
        norm = np.linalg.norm(dq, axis=1)
        dq *= np.minimum(1.0, max_step / np.maximum(norm, 1e-300))[:, None]
        new = q[idx] + dq
        locked[idx] |= (new < lower) | (new > upper)
        q[idx] = np.clip(new, lower, upper)
        done = (err < tol) & (norm < 1e-10)
        # Give up on a target whose position error has stopped falling (out of reach).
        better = err < 0.99 * best[idx]
        best[idx] = np.minimum(best[idx], err)
        stalled[idx] = np.where(better | (err < tol), 0, stalled[idx] + 1)
        active[idx[done | (stalled[idx] >= 10)]] = False
    err = np.linalg.norm(positions - tool_positions(model, q), axis=1)
    at_limit = (q <= lower + 1e-12) | (q >= upper - 1e-12)
    return q, err, at_limit


def _start_joints(model: RobotModel, position: np.ndarray, axis: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray, tol: float, seeds: int = 64, roll: float = 0.0) -> np.ndarray | None:
    """A start for the path: the IK solution nearest the zero position over a batch of seeds.

    ``roll`` (rad) is the scheduled last joint; the seeds start there.
    """
    rng = np.random.default_rng(0)
    mid = np.clip(np.zeros(model.n_joints), lower, upper)
    mid[-1] = np.clip(roll, lower[-1], upper[-1])
    q0 = np.vstack([mid, rng.uniform(lower, upper, (seeds - 1, model.n_joints))])
    q0[:, 0] = np.clip(math.atan2(position[1], position[0]) - model.theta[0], lower[0], upper[0])
    q0[1:, 0] += rng.normal(0.0, 0.05, seeds - 1)
    q0[:, -1] = mid[-1]
    m = q0.shape[0]
    q, err, _ = track_ik(model, np.repeat(position[None], m, 0), np.repeat(axis[None], m, 0),
                         np.clip(q0, lower, upper), lower, upper, tol=tol, max_iter=120)
    z = _tool_z(model, q)
    tilt_err = np.arccos(np.clip(np.sum(z * axis, axis=1), -1.0, 1.0))
    ok = err < tol
    if not ok.any():
        return None
    cost = np.linalg.norm(q - mid, axis=1) + 10.0 * tilt_err
    cost[~ok] = np.inf
    return q[int(np.argmin(cost))]


def _tool_z(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Tool z axes (M, 3) for joints q (M, n) rad (the last frame's z column)."""
    return link_frames(model, q)[:, -1, :3, 2]


# ---------------------------------------------------------------- program
@dataclass(frozen=True, eq=False)
class Program:
    """Joint targets of a ball-bar program, in the order the robot runs them.

    Attributes
    ----------
    robot : str
        Robot spec (built-in name or TOML path) the joints are for.
    fixture : (3,) tuple, m
        Fixture (sphere) centre the program was made for.
    rod_length : float, m
        Rod length (sphere radius) the program was made for.
    joints : (N, n) array, rad
        Joint targets of the nominal model.
    kinds : tuple of str, length N
        ``"dock"``, ``"transport"`` or ``"spiral"`` per target.
    spiral : (N,) int array
        Spiral index per target (0-based), -1 for transport and dock.
    target : (N,) int array
        Index of each target in the planned path (gaps are unreachable targets).
    n_planned : int
        Number of planned targets.
    unreachable : tuple of Unreachable
        Planned targets left out, with the reason.
    path : TargetPath or None
        The planned targets (for plots); None for a program read from CSV.
    """

    robot: str
    fixture: tuple[float, float, float]
    rod_length: float
    joints: np.ndarray
    kinds: tuple[str, ...]
    spiral: np.ndarray
    target: np.ndarray
    n_planned: int
    unreachable: tuple[Unreachable, ...] = ()
    path: TargetPath | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.joints, dtype=float)
        if q.ndim != 2 or q.shape[0] == 0:
            raise ProgramError(f"a program needs (N, n_joints) joints with N >= 1, got shape {q.shape}")
        object.__setattr__(self, "joints", q)
        object.__setattr__(self, "spiral", np.asarray(self.spiral, dtype=int))
        object.__setattr__(self, "target", np.asarray(self.target, dtype=int))
        object.__setattr__(self, "fixture", tuple(float(v) for v in self.fixture))
        if not (len(self.kinds) == q.shape[0] == self.spiral.size == self.target.size):
            raise ProgramError("program joints, kinds, spiral and target have different lengths")
        bad = sorted(set(self.kinds) - set(KINDS))
        if bad:
            raise ProgramError(f"unknown target kind '{bad[0]}' (use {', '.join(KINDS)})")

    # ------------------------------------------------------------ basics
    @property
    def n_targets(self) -> int:
        """Number of exported joint targets."""
        return int(self.joints.shape[0])

    @property
    def recorded(self) -> np.ndarray:
        """(N,) bool mask of the targets that are recorded poses (the spiral targets)."""
        return np.array([k == "spiral" for k in self.kinds])

    @property
    def n_spirals(self) -> int:
        return int(self.spiral.max() + 1) if (self.spiral >= 0).any() else 0

    def model(self) -> RobotModel:
        """The nominal robot model the program was made for."""
        return load_robot(self.robot)

    def sphere_error(self, model: RobotModel | None = None) -> np.ndarray:
        """``||p(q) - c|| - l`` (N,) in m of ``model``'s tool ball (default: nominal) at every target."""
        model = self.model() if model is None else model
        return np.linalg.norm(tool_positions(model, self.joints) - np.asarray(self.fixture), axis=1) - self.rod_length

    def tool_tilt(self, model: RobotModel | None = None) -> np.ndarray:
        """Angle (N,) rad between the tool z axis and the rod (ball -> fixture) at every target."""
        model = self.model() if model is None else model
        frames = link_frames(model, self.joints)
        rod = _unit(np.asarray(self.fixture) - tool_positions(model, self.joints))
        return np.arccos(np.clip(np.sum(frames[:, -1, :3, 2] * rod, axis=1), -1.0, 1.0))

    def summary(self) -> str:
        """A few lines: targets per kind, spirals, unreachable targets and their reasons."""
        counts = {k: self.kinds.count(k) for k in KINDS}
        err = np.abs(self.sphere_error())
        lines = [
            f"program for {self.robot}: fixture [{', '.join(f'{v:.4f}' for v in self.fixture)}] m, "
            f"rod {self.rod_length:.4f} m",
            f"  {self.n_targets} of {self.n_planned} planned targets exported: {counts['spiral']} spiral "
            f"(recorded) in {self.n_spirals} spirals, {counts['transport']} transport, {counts['dock']} dock",
            f"  nominal tool ball on the sphere to {err.max():.1e} m; joints inside the limits: "
            f"{'yes' if self.model().within_limits(self.joints).all() else 'NO'}",
        ]
        if self.n_targets > 1:
            off = excursion(self.model(), self.joints, np.asarray(self.fixture), self.rod_length)
            lines.append(f"  largest excursion of the ball off the sphere between targets (joint-space "
                         f"midpoint): {off.max():.1e} m")
        if self.unreachable:
            lines.append(f"  {len(self.unreachable)} unreachable target(s) left out:")
            lines += [f"    {u}" for u in self.unreachable]
        else:
            lines.append("  unreachable targets: none")
        return "\n".join(lines) + "\n"

    # ------------------------------------------------------------ export
    def rapid(self, module: str = "GraphcalBallbar", speed: str = "v50", transport_speed: str = "v100",
              tool: str = "tool0") -> str:
        """The program as a RAPID module.

        One ``CONST jointtarget`` per target (axes in degrees, printed to
        1e-6 deg; external axes 9E9), and a ``PROC main()`` that runs
        ``MoveAbsJ`` through them in order: recorded spiral targets and
        the dock at ``speed`` with zone ``fine`` (the robot stops there),
        transport targets at ``transport_speed`` with zone ``z5``.
        """
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,31}", module):
            raise ProgramError(f"RAPID module name '{module}' must be a letter then up to 31 letters, digits or _")
        width = max(4, len(str(self.n_targets)))
        names = [f"jt{k + 1:0{width}d}" for k in range(self.n_targets)]
        deg = np.degrees(self.joints)
        ext = ",".join([RAPID_NO_AXIS] * 6)
        lines = [
            f"MODULE {module}",
            "    ! Double ball-bar calibration program, generated by graphcal.",
            f"    ! robot {self.robot}; fixture [{', '.join(f'{v:.6f}' for v in self.fixture)}] m; "
            f"rod {self.rod_length:.6f} m",
            f"    ! {self.n_targets} joint targets (deg): {self.kinds.count('spiral')} spiral (record), "
            f"{self.kinds.count('transport')} transport, {self.kinds.count('dock')} dock",
        ]
        if self.unreachable:
            lines.append(f"    ! {len(self.unreachable)} planned target(s) unreachable and left out:")
            lines += [f"    !   {u}" for u in self.unreachable]
        for name, row in zip(names, deg):
            axes = ",".join(f"{_no_negative_zero(v, 6):.6f}" for v in row)
            lines.append(f"    CONST jointtarget {name}:=[[{axes}],[{ext}]];")
        lines += ["", "    PROC main()"]
        previous = None
        for name, kind, spiral in zip(names, self.kinds, self.spiral):
            label = f"spiral {spiral}" if kind == "spiral" else kind
            if label != previous:
                lines.append(f"        ! {label}")
                previous = label
            if kind == "spiral":
                lines.append(f"        MoveAbsJ {name}, {speed}, fine, {tool};")
            elif kind == "dock":
                lines.append(f"        MoveAbsJ {name}, {speed}, fine, {tool};")
            else:
                lines.append(f"        MoveAbsJ {name}, {transport_speed}, z5, {tool};")
        lines += ["    ENDPROC", "ENDMODULE", ""]
        return "\n".join(lines)

    def csv(self) -> str:
        """The program as CSV: ``#`` set-up lines, then ``q1..qn`` (rad), ``kind``, ``spiral``, ``target``."""
        n = self.joints.shape[1]
        lines = [
            "# graphcal ball-bar program (joints in rad)",
            f"# robot = {self.robot}",
            f"# fixture = {', '.join(repr(v) for v in self.fixture)}",
            f"# rod_length = {self.rod_length!r}",
            f"# planned = {self.n_planned}",
            f"# unreachable = {len(self.unreachable)}",
        ]
        lines += [f"# unreachable {u}" for u in self.unreachable]
        lines.append(",".join([f"q{i + 1}" for i in range(n)] + ["kind", "spiral", "target"]))
        for row, kind, sp, tg in zip(self.joints, self.kinds, self.spiral, self.target):
            lines.append(",".join([repr(float(v)) for v in row] + [kind, str(int(sp)), str(int(tg))]))
        return "\n".join(lines) + "\n"

    def write_rapid(self, path: Path | str, module: str = "GraphcalBallbar") -> Path:
        """Write :meth:`rapid` to ``path`` atomically."""
        return atomic_write(path, self.rapid(module))

    def write_csv(self, path: Path | str) -> Path:
        """Write :meth:`csv` to ``path`` atomically."""
        return atomic_write(path, self.csv())


def excursion(model: RobotModel, q: np.ndarray, centre: np.ndarray, rod_length: float) -> np.ndarray:
    """Distance (N-1,) m of the tool ball from the sphere halfway between consecutive joint rows.

    The controller interpolates ``MoveAbsJ`` in joint space; the midpoint
    ``(q[k] + q[k+1]) / 2`` is where the nominal ball is furthest from the
    sphere for a short move (about ``spacing**2 / (8 l)`` on a smooth path).

    Parameters
    ----------
    model : RobotModel
    q : (N, n) array, rad, consecutive targets
    centre : (3,) array, m
    rod_length : float, m
    """
    q = np.asarray(q, dtype=float)
    mid = 0.5 * (q[1:] + q[:-1])
    return np.abs(np.linalg.norm(tool_positions(model, mid) - np.asarray(centre), axis=1) - rod_length)


def solve_path(model: RobotModel, path: TargetPath, options: ProgramOptions = ProgramOptions(),
               robot: str | None = None) -> Program:
    """IK of the nominal ``model`` for every planned target, in order, on one arm configuration.

    Each target is warm-started from the previous solution (plus a linear
    predictor from the two before); the first reachable target starts from
    ``options.start`` or from the best of a batch of seeds. Targets that
    fail (see the module docstring) are reported in
    :attr:`Program.unreachable` and left out.

    Parameters
    ----------
    model : RobotModel (the nominal robot)
    path : TargetPath
    options : ProgramOptions (limit margin, joint step, start, tolerance)
    robot : robot spec stored in the program (default ``model.name``)

    Returns
    -------
    Program
    """
    if model.n_joints != 6:
        raise ProgramError(f"robot '{model.name}' has {model.n_joints} joints; programs need six")
    lower = np.asarray(model.lower) + options.limit_margin
    upper = np.asarray(model.upper) - options.limit_margin
    if np.any(lower >= upper):
        raise ProgramError(f"limit margin {options.limit_margin} rad leaves no joint range on {model.name}")
    limit = options.tilt_limit
    tol = options.tolerance
    zone = np.minimum(LIMIT_ZONE, 0.25 * (upper - lower))
    keep: list[int] = []
    joints: list[np.ndarray] = []
    unreachable: list[Unreachable] = []
    q_prev: np.ndarray | None = None
    q_prev2: np.ndarray | None = None
    sign_ref = 0.0
    def check(q: np.ndarray, err: float, at_limit: np.ndarray, k: int) -> tuple[str, float]:
        """Why the IK solution q of target k is unusable ("" if usable), and its arm sign."""
        if err >= tol:
            lim = [f"q{i + 1}" for i in np.flatnonzero(at_limit)]
            return f"position not reached (off by {err:.2e} m)" + (
                f" with {', '.join(lim)} at the joint limit" if lim else ""), 0.0
        z = _tool_z(model, q[None])[0]
        tilt = math.acos(float(np.clip(z @ _unit(path.centre - path.positions[k]), -1.0, 1.0)))
        sign = float(_arm_sign(model, q[None])[0])
        if tilt > limit:
            return f"tool tilt {tilt:.3f} rad beyond the cardan limit {limit:.3f} rad", sign
        if q_prev is not None and sign != sign_ref:
            return "the arm configuration would change (shoulder or elbow passes a singular pose)", sign
        if q_prev is not None and np.max(np.abs(q - q_prev)) > options.max_joint_step:
            j = int(np.argmax(np.abs(q - q_prev)))
            return (f"q{j + 1} would jump {abs(q[j] - q_prev[j]):.3f} rad from the previous target "
                    f"(more than {options.max_joint_step} rad)"), sign
        if q_prev is not None:
            off = float(excursion(model, np.vstack([q_prev, q]), path.centre, path.rod_length)[0])
            if off > options.max_excursion:
                return (f"the joint move from the previous target would take the ball {off:.2e} m off "
                        f"the sphere (more than {options.max_excursion} m)"), sign
        return "", sign

    for k in range(path.n_targets):
        pos, axis = path.positions[k : k + 1], path.tool_axis[k : k + 1]
        kind, sp = path.kinds[k], int(path.spiral[k])
        # Attempts: (start joints, joints to stay near, tool-axis iterations).
        if q_prev is None:
            guess = (np.asarray(options.start, dtype=float) if options.start is not None
                     else _start_joints(model, pos[0], axis[0], lower, upper, tol, roll=float(path.roll[k])))
            if guess is None:
                unreachable.append(Unreachable(k, kind, sp, "no IK solution inside the joint limits from 64 seeds"))
                continue
            attempts = [(guess, None, None)]
        else:
            # Stay near the previous joints, but away from the limits (so a
            # wrist that keeps turning one way unwinds), and follow the roll schedule.
            ref = np.clip(q_prev, lower + zone, upper - zone)
            ref[-1] = np.clip(path.roll[k], lower[-1] + zone[-1], upper[-1] - zone[-1])
            attempts = [(q_prev, ref, 1), (q_prev, ref, 3), (q_prev, ref, None)]
            if q_prev2 is not None:
                attempts.insert(0, (2 * q_prev - q_prev2, ref, 1))
        first_reason = ""
        for guess, ref, iterations in attempts:
            q, err, at_limit = track_ik(
                model, pos, axis, guess[None], lower, upper, q_ref=None if ref is None else ref[None], tol=tol,
                orientation_damping=options.orientation_damping, orientation_iterations=iterations,
                centring=options.centring,
            )
            reason, sign = check(q[0], float(err[0]), at_limit[0], k)
            first_reason = first_reason or reason
            if not reason or (reason.startswith("position") and guess is q_prev):
                break  # reached, or out of reach from the previous joints whatever the tool does
        if reason:
            unreachable.append(Unreachable(k, kind, sp, first_reason))
            q_prev2 = None
            continue
        if q_prev is None:
            sign_ref = sign
        keep.append(k)
        joints.append(q[0])
        q_prev2, q_prev = q_prev, q[0]
    if not keep:
        raise ProgramError(
            f"no target of the program is reachable by {model.name} (fixture "
            f"{np.round(path.centre, 4).tolist()} m, rod {path.rod_length} m): move the fixture or shorten the rod"
        )
    idx = np.asarray(keep)
    return Program(
        robot=robot or model.name, fixture=tuple(path.centre), rod_length=path.rod_length, joints=np.array(joints),
        kinds=tuple(path.kinds[i] for i in idx), spiral=path.spiral[idx], target=idx, n_planned=path.n_targets,
        unreachable=tuple(unreachable), path=path,
    )


def make_program(robot: str | RobotModel, fixture: Sequence[float], rod_length: float,
                 options: ProgramOptions = ProgramOptions()) -> Program:
    """Plan the targets and solve the IK: the whole program for a robot, fixture and rod.

    Parameters
    ----------
    robot : built-in robot name, robot TOML path, or a RobotModel
    fixture : (3,) fixture centre, m, base frame
    rod_length : rod length (sphere radius), m
    options : ProgramOptions
    """
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    spec = robot if isinstance(robot, str) else model.name
    return solve_path(model, plan_targets(fixture, rod_length, options), options, robot=spec)


def _no_negative_zero(value: float, digits: int) -> float:
    """``value`` rounded to ``digits`` decimals, with -0.0 printed as 0.0."""
    r = round(float(value), digits)
    return 0.0 if r == 0.0 else r


# ------------------------------------------------------------ RAPID/CSV in
@dataclass(frozen=True, eq=False)
class RapidProgram:
    """A parsed RAPID module: the joint targets in the order ``MoveAbsJ`` visits them.

    ``joints`` (N, 6) in rad, ``names`` the jointtarget names, ``external``
    (N, 6) the external axes as written (9E9 for none).
    """

    module: str
    names: tuple[str, ...]
    joints: np.ndarray
    external: np.ndarray


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_CONST_RE = re.compile(
    r"CONST\s+jointtarget\s+([A-Za-z][A-Za-z0-9_]*)\s*:=\s*\[\s*\[([^\]]*)\]\s*,\s*\[([^\]]*)\]\s*\]\s*;",
    re.IGNORECASE,
)
_MOVE_RE = re.compile(r"^\s*MoveAbsJ\s+([A-Za-z][A-Za-z0-9_]*)", re.IGNORECASE)


def _numbers(text: str, what: str) -> list[float]:
    items = [v.strip() for v in text.split(",")]
    if len(items) != 6 or not all(re.fullmatch(_NUM, v) for v in items):
        raise ProgramError(f"{what}: expected 6 numbers, got '{text.strip()}'")
    return [float(v) for v in items]


def parse_rapid(text: str, origin: str = "<RAPID>") -> RapidProgram:
    """Read the joint targets back from a RAPID module written by :meth:`Program.rapid`.

    Parameters
    ----------
    text : the module's text
    origin : name of the file, for messages

    Returns
    -------
    RapidProgram with joints in rad, in ``MoveAbsJ`` order.
    """
    lines = [ln.split("!", 1)[0] for ln in text.splitlines()]
    head = re.match(r"\s*MODULE\s+([A-Za-z][A-Za-z0-9_]*)", "\n".join(lines))
    if head is None or not re.search(r"^\s*ENDMODULE\s*$", "\n".join(lines), re.MULTILINE):
        raise ProgramError(f"{origin}: not a RAPID module (MODULE name ... ENDMODULE)")
    targets: dict[str, tuple[list[float], list[float]]] = {}
    order: list[str] = []
    for number, line in enumerate(lines, start=1):
        if "jointtarget" in line.lower():
            m = _CONST_RE.search(line)
            if m is None:
                raise ProgramError(f"{origin}: line {number}: malformed jointtarget")
            what = f"{origin}: line {number}: jointtarget {m.group(1)}"
            targets[m.group(1)] = (_numbers(m.group(2), what), _numbers(m.group(3), what))
            continue
        m = _MOVE_RE.match(line)
        if m is not None:
            if m.group(1) not in targets:
                raise ProgramError(f"{origin}: line {number}: MoveAbsJ to undeclared jointtarget {m.group(1)}")
            order.append(m.group(1))
    if not order:
        raise ProgramError(f"{origin}: no MoveAbsJ instructions")
    return RapidProgram(
        module=head.group(1),
        names=tuple(order),
        joints=np.radians(np.array([targets[n][0] for n in order])),
        external=np.array([targets[n][1] for n in order]),
    )


_UNREACHABLE_RE = re.compile(r"^target (\d+) \((?:spiral (\d+)|(dock|transport))\): (.*)$")


def load_program(path: Path | str) -> Program:
    """Read a program CSV written by :meth:`Program.csv` (joints in rad).

    Raises :class:`ProgramError` naming the file, line and column of anything malformed.
    """
    path = Path(path)
    if not path.is_file():
        raise ProgramError(f"{path}: program file not found")
    meta: dict[str, str] = {}
    unreachable: list[Unreachable] = []
    rows: list[list[str]] = []
    header: list[str] | None = None
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if body.startswith("unreachable target"):
                m = _UNREACHABLE_RE.match(body[len("unreachable "):])
                if m:
                    sp = int(m.group(2)) if m.group(2) is not None else -1
                    unreachable.append(Unreachable(int(m.group(1)), m.group(3) or "spiral", sp, m.group(4)))
            elif "=" in body:
                key, _, value = body.partition("=")
                meta[key.strip()] = value.strip()
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = cells
            continue
        if len(cells) != len(header):
            raise ProgramError(f"{path}: line {number}: {len(cells)} columns, the header has {len(header)}")
        rows.append(cells + [str(number)])
    if header is None or not rows:
        raise ProgramError(f"{path}: no program rows (expected a header q1..q6,kind,spiral,target and targets)")
    qcols = [c for c in header if re.fullmatch(r"q\d+", c)]
    for col in ("kind",):
        if col not in header:
            raise ProgramError(f"{path}: missing column '{col}'")
    for key in ("robot", "fixture", "rod_length"):
        if key not in meta:
            raise ProgramError(f"{path}: missing header line '# {key} = ...'")
    q = np.empty((len(rows), len(qcols)))
    kinds, spiral, target = [], [], []
    for r, cells in enumerate(rows):
        line = cells[-1]
        for j, col in enumerate(qcols):
            try:
                q[r, j] = float(cells[header.index(col)])
            except ValueError:
                raise ProgramError(f"{path}: line {line}, column '{col}': not a number") from None
            if not math.isfinite(q[r, j]):
                raise ProgramError(f"{path}: line {line}, column '{col}': not finite")
        kind = cells[header.index("kind")]
        if kind not in KINDS:
            raise ProgramError(f"{path}: line {line}, column 'kind': '{kind}' is not one of {', '.join(KINDS)}")
        kinds.append(kind)
        try:
            spiral.append(int(cells[header.index("spiral")]) if "spiral" in header else -1)
            target.append(int(cells[header.index("target")]) if "target" in header else r)
        except ValueError:
            raise ProgramError(f"{path}: line {line}: 'spiral' and 'target' must be integers") from None
    try:
        fixture = tuple(float(v) for v in meta["fixture"].split(","))
        rod = float(meta["rod_length"])
        planned = int(meta.get("planned", len(rows)))
    except ValueError:
        raise ProgramError(f"{path}: malformed fixture, rod_length or planned header line") from None
    if len(fixture) != 3:
        raise ProgramError(f"{path}: '# fixture = X, Y, Z' needs three numbers (m)")
    return Program(robot=meta["robot"], fixture=fixture, rod_length=rod, joints=q, kinds=tuple(kinds),
                   spiral=np.array(spiral), target=np.array(target), n_planned=planned,
                   unreachable=tuple(unreachable))


# -------------------------------------------------------------- simulation






# -------------------------------------------------------------------- CLI












