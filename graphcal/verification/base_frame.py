"""The robot's base frame measured as the thesis measured it (5.5), and the TCP frame from three markers.

Base frame
----------
A tracker (the thesis: a Nikon K600) records one marker while the robot
makes five motions:

- ``joint1``: a marker on link 1 while joint 1 turns (the others still):
  it runs on a circle about axis 1. The circle fit gives the axis: its
  direction is the plane's normal, its centre a point on the axis.
- ``joint2``: a marker on link 2 while joint 2 turns: the circle's centre
  is a point on axis 2.
- ``x``, ``y`` and optionally ``z``: a marker on the last link while the
  tool moves along a straight line along the base x (y, z) axis, in the
  direction of the axis. The line fits give the base axes; without ``z``
  it is ``x cross y``. The three are made one rotation (the nearest, in the
  least-squares sense, to the measured directions).

The base origin then lies on axis 1, the nominal distance below the height
of axis 2 ("z moved down the nominal distance", 352 mm on the IRB 140): in
the robot's nominal model the point of axis 1 level with axis 2 has base
coordinates ``P``; measured it is the foot of axis 2's centre on axis 1,
``P_m``; the translation is ``t = P_m - R P``. The joint axes of a real
robot need not be where the nominal model puts them, which is what the
report's angle between axis 1 and the base z axis shows.

That is the ``circles`` method. When the tracker file also carries the
robot's joint readings at every point (columns ``q1`` ... ``qn``, rad), the
``joints`` method fits all points of the ``joint1`` and ``joint2`` motions
at once with the nominal kinematics (:func:`joint_fit`): ``x_i = R (F_k(q_i)
m_k) + t`` with ``F_k`` the nominal frame of link ``k`` at the reading
``q_i``, ``m_k`` the marker in it (unknown) and ``(R, t)`` the base frame
(unknown). With known angles every point informs the circle's centre in
every direction of its plane, and axis 2 (perpendicular to axis 1, its
direction known from the nominal model at the reading of joint 1) informs
axis 1's tilt and the turn about it. What the points cannot see is fixed as
the thesis fixed it: the marker's height on link 1 hides the base's height,
which comes from axis 2, the nominal distance above the origin. The linear
moves, when present, add their directions (each line along its base axis,
its position free). Gauss-Newton from the circle fits; the covariance of the
frame is ``s^2 (J^T J)^-1`` with ``s`` the points' rms residual, and its
standard deviations are written with the frame. The circle method remains
for files without joint readings.

Tracker CSV for the base frame: a header row ``motion, px, py, pz`` and
optionally ``q1`` ... ``qn`` (other columns are ignored), one row per tracker
measurement in the order recorded; ``motion`` is ``joint1``, ``joint2``,
``x``, ``y`` or ``z``; ``px, py, pz`` the marker's position in the tracker's
frame, m; ``q1`` ... ``qn`` the robot's joint readings at that point, rad
(all of them, on every row). A circle needs at least :data:`MIN_CIRCLE`
points over at least :data:`MIN_ARC` rad of arc, a line :data:`MIN_LINE`
points.

The result, :class:`BaseFrame`, writes the TOML file
``graphcal verify --base-frame`` reads (``base_frame = [x, y, z, rx, ry,
rz]``, the translation in m and the rotation vector in rad of the
measurement frame <- robot base).

TCP frame
---------
Three markers on the tool, at the TCP frame's origin and on its x and y
axes, give the TCP frame (thesis Fig. 5.9): ``x`` from the origin towards
the x marker, ``z = x cross y'`` with ``y'`` towards the y marker, and ``y =
z cross x`` (the y axis, the least accurate, redefined so that the frame is
orthogonal): :func:`tcp_frames`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from graphcal.data.tables import read_table
from graphcal.errors import DatasetError, GraphcalError
from graphcal.protocol import Reportable, dataclass_from, plain
from graphcal.robot.kinematics import joint_axes, link_frames
from graphcal.robot.model import RobotModel
from graphcal.units import JOINT_ANGLE, LINK, TRACKER
from graphcal.verification.constancy import round_fit
from graphcal.verification.frames import project_rotation

#: The motions of a base-frame tracker file.
MOTIONS = ("joint1", "joint2", "x", "y", "z")
#: Fewest points of a circle fit (3 determine it; one more checks it).
MIN_CIRCLE = 4
#: Smallest arc, rad, a circle fit accepts: on a shorter one its centre is poorly determined.
MIN_ARC = math.radians(20.0)
#: Fewest points of a line fit.
MIN_LINE = 3
#: The measured axis directions must be this close to orthogonal (|cos| of the angle between two).
MAX_SKEW = 0.1
#: Points whose spread across a plane is below this fraction of their spread along it lie on a line.
LINE_SPREAD = 1e-6
#: The base-frame methods: ``joints`` needs the joint readings; ``auto`` is ``joints`` when the file has them.
METHODS = ("auto", "joints", "circles")
#: The joint fit refuses readings that leave its points this many times farther off than their circles are ...
MAX_RMS_RATIO = 3.0
#: ... plus this much, m (noise-free points fit both to rounding).
RMS_FLOOR = 1e-6
#: The joint fit refuses a design whose normal matrix is this ill-conditioned (the points do not fix the frame).
MAX_CONDITION = 1e12


@dataclass(frozen=True)
class Circle:
    """A circle fitted to tracker points: ``centre`` (3,) m, unit ``normal`` (3,) (the axis it turns
    about), ``radius`` m, ``rms`` m (of the distances from the circle), ``arc`` rad covered, ``n`` points."""

    centre: np.ndarray
    normal: np.ndarray
    radius: float
    rms: float
    arc: float
    n: int


@dataclass(frozen=True)
class Line:
    """A line fitted to tracker points: a point ``origin`` (3,) m on it, unit ``direction`` (3,) (the
    direction of travel, first point to last), ``length`` m travelled, ``rms`` m off it, ``n`` points."""

    origin: np.ndarray
    direction: np.ndarray
    length: float
    rms: float
    n: int


def fit_circle(points: np.ndarray, what: str = "circle", iterations: int = 20) -> Circle:
    """The circle through ``points`` (N, 3) m: the plane by SVD, then the algebraic circle fit in it
    refined by Gauss-Newton on the distances from the circle. The normal points along the right-hand
    turn of the points in the order given."""
    p = np.asarray(points, dtype=float)
    if p.shape[0] < MIN_CIRCLE:
        raise DatasetError(f"{what}: {p.shape[0]} point(s); a circle fit needs at least {MIN_CIRCLE}")
    mean = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - mean, full_matrices=False)
    if not s[1] > LINE_SPREAD * s[0]:
        raise DatasetError(f"{what}: the points lie on a line; they determine no circle (turn the joint further)")
    u, v, normal = vt[0], vt[1], vt[2]
    xy = np.column_stack([(p - mean) @ u, (p - mean) @ v])
    c, r = round_fit(xy, iterations)
    d = xy - c
    angle = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    if angle[-1] < angle[0]:
        normal = -normal
    arc = float(np.ptp(angle))
    if arc < MIN_ARC:
        raise DatasetError(f"{what}: the points cover {math.degrees(arc):.3g} deg of arc; a circle fit needs "
                           f"{math.degrees(MIN_ARC):.3g} deg or more (turn the joint further)")
    rms = float(np.sqrt(np.mean((np.linalg.norm(d, axis=1) - r) ** 2 + ((p - mean) @ vt[2]) ** 2)))
    return Circle(centre=mean + c[0] * u + c[1] * v, normal=normal, radius=r, rms=rms, arc=arc, n=len(p))


def fit_line(points: np.ndarray, what: str = "line") -> Line:
    """The line through ``points`` (N, 3) m (SVD), directed from the first point towards the last."""
    p = np.asarray(points, dtype=float)
    if p.shape[0] < MIN_LINE:
        raise DatasetError(f"{what}: {p.shape[0]} point(s); a line fit needs at least {MIN_LINE}")
    mean = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - mean, full_matrices=False)
    direction = vt[0] if (p[-1] - p[0]) @ vt[0] >= 0 else -vt[0]
    along = (p - mean) @ direction
    if not s[0] > 0:
        raise DatasetError(f"{what}: the points do not move; they determine no direction")
    rms = float(np.sqrt(np.mean(np.sum((p - mean - along[:, None] * direction) ** 2, axis=1))))
    return Line(origin=mean, direction=direction, length=float(np.ptp(along)), rms=rms, n=len(p))


def nominal_axis_points(model: RobotModel) -> tuple[np.ndarray, np.ndarray, float]:
    """In the nominal model's base frame (at zero joints): a point on axis 1 and its unit direction, and
    the height of axis 2 above the base origin along axis 1 (m)."""
    axes, points = joint_axes(model, np.zeros(model.n_joints))
    a1, p1, a2, p2 = axes[0, 0], points[0, 0], axes[0, 1], points[0, 1]
    if abs(a1 @ a2) > MAX_SKEW:
        raise GraphcalError(f"robot '{model.name}': axes 1 and 2 are not perpendicular (angle "
                            f"{math.degrees(math.acos(np.clip(a1 @ a2, -1, 1))):.3g} deg); the base frame from "
                            "their circles needs them so")
    return p1, a1, float(p2 @ a1)


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3, 3): the cross-product matrices ``[v]x`` of the rows of ``v`` (N, 3)."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    return out - out.transpose(0, 2, 1)


def _turning_normal(circle: Circle, points: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The circle's normal turned, if need be, so that the points turn about it as the joint reading ``q`` grows."""
    u = np.cross(circle.normal, [1.0, 0.0, 0.0] if abs(circle.normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    d = points - circle.centre
    angle = np.unwrap(np.arctan2(d @ np.cross(circle.normal, u), d @ u))
    return circle.normal if (angle - angle.mean()) @ (q - q.mean()) >= 0 else -circle.normal


@dataclass(frozen=True)
class JointFit:
    """The joint least-squares fit (:func:`joint_fit`): ``rotation`` (3, 3) and ``translation`` (3,) m of the
    base frame in the tracker frame; ``markers``: each motion's marker in its link frame (3,) m;
    ``covariance`` (6, 6): of ``translation`` (m) and of the rotation's error ``w`` (rad, ``R = exp([w]x) R_fit``,
    tracker axes, from all points); ``rms`` m: the joint1 and joint2 points' residual per axis (the lines' own are
    their angles from the fitted axes); ``iterations`` of Gauss-Newton."""

    rotation: np.ndarray
    translation: np.ndarray
    markers: Mapping[str, np.ndarray]
    covariance: np.ndarray
    rms: float
    iterations: int


def joint_fit(motions: Mapping[str, np.ndarray], joints: Mapping[str, np.ndarray], model: RobotModel,
              rotation: np.ndarray, source: str = "<tracker points>", iterations: int = 50) -> JointFit:
    """All points of the ``joint1`` and ``joint2`` motions (and the lines ``x``, ``y``, ``z`` present) fitted at
    once: ``x_i = R (F_k(q_i) m_k) + t``, ``F_k`` the nominal frame of link ``k`` at the joint readings ``q_i``
    (rad, (N, n_joints) per motion), ``m_k`` the marker on it; a line's points on a line along ``R e_axis``
    (its position free). Gauss-Newton from ``rotation`` (3, 3), the translation and markers solved linearly
    first. Raises :class:`DatasetError` when the points do not fix the frame."""
    frames = [link_frames(model, joints[m])[:, k] for k, m in enumerate(("joint1", "joint2"))]
    rot = [f[:, :3, :3] for f in frames]
    off = [f[:, :3, 3] for f in frames]
    x = np.concatenate([motions["joint1"], motions["joint2"]])
    counts = [len(motions["joint1"]), len(motions["joint2"])]
    lines = [(k, motions[m] - motions[m].mean(axis=0)) for k, m in enumerate("xyz") if m in motions]
    n = len(x)
    R = np.asarray(rotation, dtype=float)

    def design(R: np.ndarray) -> np.ndarray:
        """The circles' residual's derivative by t, m_1 and m_2 at ``R``: (3n, 9)."""
        a = np.zeros((3 * n, 9))
        a[:, 0:3] = -np.tile(np.eye(3), (n, 1))
        start = 0
        for k in range(2):
            rows = slice(3 * start, 3 * (start + counts[k]))
            a[rows, 3 + 3 * k:6 + 3 * k] = -(R @ rot[k]).reshape(-1, 3)
            start += counts[k]
        return a

    def base_points(markers: list[np.ndarray]) -> np.ndarray:
        return np.concatenate([rot[k] @ markers[k] + off[k] for k in range(2)])

    def solve(normal: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        if not np.linalg.cond(normal) < MAX_CONDITION:
            raise DatasetError(f"{source}: the joint1 and joint2 points do not fix the base frame (a marker on its "
                               "joint's axis, or joint readings that do not change?)")
        return np.linalg.solve(normal, rhs)

    a = design(R)
    sol = solve(a.T @ a, -a.T @ (x - base_points([np.zeros(3), np.zeros(3)]) @ R.T).reshape(-1))
    t, markers = sol[0:3], [sol[3:6], sol[6:9]]
    done = 0
    for done in range(1, iterations + 1):
        p = base_points(markers) @ R.T
        a = design(R)
        blocks = [np.column_stack([a[:, 0:3], _skew(p).reshape(-1, 3), a[:, 3:9]])]
        residuals = [(x - p - t).reshape(-1)]
        for k, y in lines:
            d = R[:, k]
            along = y @ d
            residuals.append((y - along[:, None] * d).reshape(-1))
            jw = along[:, None, None] * _skew(np.tile(d, (len(y), 1))) - d[None, :, None] * np.cross(d, y)[:, None, :]
            block = np.zeros((3 * len(y), 12))
            block[:, 3:6] = jw.reshape(-1, 3)
            blocks.append(block)
        jac, r = np.vstack(blocks), np.concatenate(residuals)
        normal = jac.T @ jac
        step = solve(normal, -jac.T @ r)
        t = t + step[0:3]
        R = Rotation.from_rotvec(step[3:6]).as_matrix() @ R
        markers = [markers[0] + step[6:9], markers[1] + step[9:12]]
        if np.linalg.norm(step) < 1e-12:
            break
    else:
        raise DatasetError(f"{source}: the joint fit of the base frame did not converge in {iterations} iterations "
                           f"(last step {max(np.abs(step[0:3]).max(), np.abs(step[6:12]).max()) * 1e6:.3g} um, "
                           f"{np.linalg.norm(step[3:6]) * 1e3:.3g} mrad); do the joint readings belong to the points?")
    dof = r.size - 12 - sum(len(y) + 2 for _, y in lines)  # a line's residual has no part along it; 2 for its place
    s2 = float(r @ r) / max(dof, 1)
    covariance = s2 * np.linalg.inv(normal)[:6, :6]
    circles = residuals[0]
    return JointFit(rotation=project_rotation(R), translation=t, covariance=covariance,
                    markers={"joint1": markers[0], "joint2": markers[1]},
                    rms=math.sqrt(float(circles @ circles) / max(circles.size - 12, 1)), iterations=done)


@dataclass(frozen=True, eq=False)
class BaseFrame(Reportable):
    """A measured base frame (see the module docstring). SI units.

    ``rotation`` (3, 3): the robot base axes in the tracker frame; ``translation`` (3,) m: the base
    origin in the tracker frame; ``circles`` and ``lines``: the fits by motion; ``height`` m: the nominal
    height of axis 2 above the base origin, along axis 1; ``source``: the tracker file; ``method``:
    ``circles`` or ``joints``; with ``joints``, ``covariance`` (6, 6) of ``[x, y, z]`` (m) and the rotation's
    error (rad, tracker axes), ``markers`` (each motion's marker in its link frame, m) and ``rms`` (the
    points' residual per axis, m).
    """

    rotation: np.ndarray
    translation: np.ndarray
    circles: Mapping[str, Circle]
    lines: Mapping[str, Line]
    height: float
    source: str
    robot: str
    method: str = "circles"
    covariance: np.ndarray | None = None
    markers: Mapping[str, np.ndarray] | None = None
    rms: float | None = None

    @property
    def rotation_vector(self) -> np.ndarray:
        return Rotation.from_matrix(self.rotation).as_rotvec()

    @property
    def values(self) -> list[float]:
        """``[x, y, z, rx, ry, rz]``: ``graphcal verify --base-frame``'s six numbers (m, rad)."""
        return [*map(float, self.translation), *map(float, self.rotation_vector)]

    @property
    def std(self) -> np.ndarray | None:
        """The joint fit's standard deviations (6,): of x, y, z (m) and of the rotation about the tracker's
        x, y, z axes (rad); None for the circle method."""
        return None if self.covariance is None else np.sqrt(np.diag(self.covariance))

    @property
    def axis_tilt(self) -> float:
        """Angle (rad) between the measured axis 1 (the joint1 circle's normal) and the base z axis."""
        n, z = self.circles["joint1"].normal, self.rotation[:, 2]
        return float(math.atan2(np.linalg.norm(np.cross(n, z)), n @ z))

    def line_angles(self) -> dict[str, float]:
        """Per linear move, the angle (rad) between its fitted direction and the base axis it moves along."""
        return {m: float(math.atan2(np.linalg.norm(np.cross(ln.direction, self.rotation[:, "xyz".index(m)])),
                                    ln.direction @ self.rotation[:, "xyz".index(m)])) for m, ln in self.lines.items()}

    def toml(self) -> str:
        """The ``--base-frame`` file: ``base_frame = [x, y, z, rx, ry, rz]`` (m, rad); with the joint fit also
        ``base_frame_std``, the standard deviations of x, y, z (m) and of the rotation about x, y, z (rad)."""
        numbers = ", ".join(repr(v) for v in self.values)
        text = (f"# base frame measured from {self.source} ({self.method}, thesis 5.5): tracker frame <- robot "
                f"base of {self.robot}\n# translation x, y, z (m), rotation vector rx, ry, rz (rad)\n"
                f"base_frame = [{numbers}]\n")
        if self.std is not None:
            text += ("# standard deviations from the joint fit: x, y, z (m), rotation about the tracker's x, y, z "
                     "(rad)\n"
                     f"base_frame_std = [{', '.join(repr(float(v)) for v in self.std)}]\n")
        return text

    def table(self) -> pd.DataFrame:
        """One row per fit: kind, points, radius or length (m), rms (m)."""
        rows = [[m, "circle", c.n, c.radius, c.rms] for m, c in self.circles.items()]
        rows += [[m, "line", ln.n, ln.length, ln.rms] for m, ln in self.lines.items()]
        return pd.DataFrame(rows, columns=["motion", "fit", "points", "size", "rms"]).set_index("motion")

    def report(self) -> str:
        t, rv = self.translation, self.rotation_vector
        how = ("joint fit of the joint1 and joint2 points with the joint readings and the nominal kinematics"
               if self.method == "joints" else "circles of joints 1 and 2, axes from linear moves")
        lines = [f"Base frame of {self.robot} from {self.source} (thesis 5.5: {how}):",
                 f"  translation [{', '.join(f'{v * 1e3:.3f}' for v in t)}] mm, rotation vector "
                 f"[{', '.join(f'{math.degrees(v):.4f}' for v in rv)}] deg (tracker frame <- robot base)"]
        if self.std is not None:
            lines.append(f"  std translation [{', '.join(f'{v * 1e6:.1f}' for v in self.std[:3])}] um, rotation "
                         f"[{', '.join(f'{v * 1e6:.1f}' for v in self.std[3:])}] urad about the tracker's x, y, z "
                         f"(from the fit; the joint1, joint2 points' rms residual {(self.rms or 0.0) * 1e6:.1f} um "
                         "per axis)")
            for m, marker in (self.markers or {}).items():
                lines.append(f"  {m}: marker at [{', '.join(f'{v * 1e3:.2f}' for v in marker)}] mm in link "
                             f"{m[-1]}'s frame")
        lines.append(f"  origin {self.height * 1e3:.3f} mm (the nominal height of axis 2) below axis 2, on axis 1")
        for m, c in self.circles.items():
            lines.append(f"  {m}: circle of {c.n} points, radius {c.radius * 1e3:.3f} mm over "
                         f"{math.degrees(c.arc):.1f} deg, rms {c.rms * 1e6:.1f} um")
        angles = self.line_angles()
        for m, ln in self.lines.items():
            lines.append(f"  {m}: line of {ln.n} points, {ln.length * 1e3:.1f} mm long, rms {ln.rms * 1e6:.1f} um"
                         + (f", {angles[m] * 1e3:.3f} mrad from the fitted base {m} axis" if self.method == "joints"
                            else ""))
        lines.append(f"  axis 1 is {math.degrees(self.axis_tilt) * 60:.2f} arcmin from the base z axis "
                     + ("of the fit" if self.method == "joints" else "of the linear moves"))
        return "\n".join(lines) + "\n"

    def to_json(self) -> dict[str, Any]:
        data = {"source": self.source, "robot": self.robot, "method": self.method, "base_frame": self.values,
                "rotation": self.rotation.tolist(), "translation": self.translation.tolist(),
                "height": self.height, "axis_tilt": self.axis_tilt,
                "circles": {m: plain(c) for m, c in self.circles.items()},
                "lines": {m: plain(ln) for m, ln in self.lines.items()}}
        if self.covariance is not None:
            data.update(covariance=self.covariance.tolist(), base_frame_std=plain(self.std), rms=self.rms,
                        markers={m: plain(v) for m, v in (self.markers or {}).items()})
        return data

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> BaseFrame:
        """The base frame :meth:`to_json` wrote."""
        joint = data.get("covariance") is not None
        return cls(rotation=np.asarray(data["rotation"], dtype=float),
                   translation=np.asarray(data["translation"], dtype=float),
                   circles={m: dataclass_from(Circle, c) for m, c in data["circles"].items()},
                   lines={m: dataclass_from(Line, ln) for m, ln in data["lines"].items()},
                   height=float(data["height"]), source=str(data["source"]), robot=str(data["robot"]),
                   method=str(data.get("method", "circles")),
                   covariance=np.asarray(data["covariance"], dtype=float) if joint else None,
                   markers={m: np.asarray(v, dtype=float) for m, v in data["markers"].items()} if joint else None,
                   rms=float(data["rms"]) if joint else None)


def _required(motions: Mapping[str, np.ndarray], needed: tuple[str, ...], source: str, why: str) -> None:
    missing = [m for m in needed if m not in motions]
    if missing:
        raise DatasetError(f"{source}: no points of motion {', '.join(missing)} ({why})")


def base_frame_from_points(motions: Mapping[str, np.ndarray], model: RobotModel, height: float | None = None,
                           source: str = "<tracker points>", joints: Mapping[str, np.ndarray] | None = None,
                           method: str = "auto") -> BaseFrame:
    """The base frame from the tracker points of each motion (``joint1``, ``joint2``, ``x``, ``y``,
    optionally ``z``; (N, 3) m each) and the nominal ``model``; ``height`` (m) overrides the model's height
    of axis 2 above the base origin. ``joints``: the joint readings (N, n_joints) rad of each motion's
    points; ``method``: ``joints`` (the joint fit, needs ``joints``), ``circles``, or ``auto`` (``joints``
    when ``joints`` are given)."""
    if method not in METHODS:
        raise GraphcalError(f"method '{method}' is not one of {', '.join(METHODS)}")
    if method == "auto":
        method = "joints" if joints is not None else "circles"
    if method == "joints" and joints is None:
        raise DatasetError(f"{source}: the joints method needs the joint readings q1..q{model.n_joints} (rad) at "
                           "every point; without them use the circles method")
    if method == "joints":
        _required(motions, MOTIONS[:2], source, "the joint fit needs joint1 and joint2; x, y, z optional")
    else:
        _required(motions, MOTIONS[:4], source, f"needs {', '.join(MOTIONS[:4])}; z optional")
    p1, a1, h2 = nominal_axis_points(model)
    nominal = h2
    if height is not None:
        LINK.check(height, "height")
        h2 = float(height)
    c1 = fit_circle(motions["joint1"], f"{source}: motion joint1")
    c2 = fit_circle(motions["joint2"], f"{source}: motion joint2")
    lines = {m: fit_line(motions[m], f"{source}: motion {m}") for m in ("x", "y", "z") if m in motions}
    if method == "joints":
        assert joints is not None
        n1 = _turning_normal(c1, motions["joint1"], joints["joint1"][:, 0])
        n2 = _turning_normal(c2, motions["joint2"], joints["joint2"][:, 1])
        if abs(n1 @ n2) > MAX_SKEW:
            raise DatasetError(f"{source}: the joint1 and joint2 circles turn about axes "
                               f"{math.degrees(math.acos(np.clip(abs(n1 @ n2), 0, 1))):.3g} deg apart; axes 1 and 2 "
                               "are perpendicular")
        axes, _ = joint_axes(model, joints["joint2"].mean(axis=0))
        start = Rotation.align_vectors(np.array([n1, n2]), axes[0, :2])[0].as_matrix()
        fit = joint_fit(motions, joints, model, start, source)
        circle_rms = max(c1.rms, c2.rms) / math.sqrt(2.0)  # per axis: a circle's rms is of two directions
        if fit.rms > MAX_RMS_RATIO * circle_rms + RMS_FLOOR:
            raise DatasetError(f"{source}: the points are {fit.rms * 1e6:.1f} um rms per axis from the joint fit but "
                               f"{circle_rms * 1e6:.1f} um from their circles: the joint readings do not match the "
                               "points (another robot, or rows out of order?); the circles method does without them")
        rotation = fit.rotation
        # the nominal model puts axis 2 the nominal height above the origin: another height moves it along axis 1
        translation = fit.translation + rotation @ a1 * (nominal - h2)
        c1 = Circle(c1.centre, n1, c1.radius, c1.rms, c1.arc, c1.n)
        return BaseFrame(rotation=rotation, translation=translation, circles={"joint1": c1, "joint2": c2},
                         lines=lines, height=h2, source=source, robot=model.name, method="joints",
                         covariance=fit.covariance, markers=fit.markers, rms=fit.rms)
    dx, dy = lines["x"].direction, lines["y"].direction
    dz = lines["z"].direction if "z" in lines else np.cross(dx, dy)
    for a, u, b, w in (("x", dx, "y", dy), ("x", dx, "z", dz), ("y", dy, "z", dz)):
        cos = float(u @ w / (np.linalg.norm(u) * np.linalg.norm(w)))
        if abs(cos) > MAX_SKEW:
            raise DatasetError(f"{source}: the {a} and {b} moves are "
                               f"{math.degrees(math.acos(np.clip(cos, -1, 1))):.3g} deg apart, not along two base axes")
    rotation = project_rotation(np.column_stack([dx, dy, dz / np.linalg.norm(dz)]))
    normal = c1.normal if c1.normal @ rotation @ a1 >= 0 else -c1.normal  # axis 1 along the model's
    c1 = Circle(c1.centre, normal, c1.radius, c1.rms, c1.arc, c1.n)
    foot = c1.centre + normal * ((c2.centre - c1.centre) @ normal)  # on axis 1, level with axis 2
    # down axis 1 by the nominal height to the base origin's level, then across to the origin (no way
    # across when axis 1 passes through the base origin, as on the IRB 140)
    translation = foot - normal * h2 - rotation @ (p1 - (p1 @ a1) * a1)
    return BaseFrame(rotation=rotation, translation=translation, circles={"joint1": c1, "joint2": c2},
                     lines=lines, height=h2, source=source, robot=model.name)


def load_tracker(path: Path | str, n_joints: int = 6) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray] | None]:
    """The points (N, 3) m of each motion of a base-frame tracker CSV (format in the module docstring) and,
    when the file has the columns ``q1`` ... ``q<n_joints>``, the joint readings (N, n_joints) rad of each
    motion's points (else None)."""
    table = read_table(Path(path), "a header row motion,px,py,pz and one row per tracker measurement (m)")
    missing = [c for c in ("motion", "px", "py", "pz") if c not in table.header]
    if missing:
        raise table.missing(missing[0], "a base-frame tracker file needs motion, px, py, pz (m)")
    points = table.numeric(["px", "py", "pz"])
    table.check_plausible(points, ["px", "py", "pz"], TRACKER,
                          "the positions look like mm: a tracker CSV is in m (divide px, py, pz by 1000)")
    names = [f"q{j + 1}" for j in range(n_joints)]
    readings = None
    if any(q in table.header for q in names):
        absent = [q for q in names if q not in table.header]
        if absent:
            raise table.missing(absent[0], f"joint readings need all of q1..q{n_joints} (rad), or none")
        readings = table.numeric(names)
        table.check_plausible(readings, names, JOINT_ANGLE, "the joint readings look like deg: q1..qn are in rad")
    motion = [table.cell(k, "motion").strip() for k in range(len(table.body))]
    for k, m in enumerate(motion):
        if m not in MOTIONS:
            raise DatasetError(f"{table.where(k, 'motion')}: '{m}' is not a motion ({', '.join(MOTIONS)})")
    rows = {m: [k for k, v in enumerate(motion) if v == m] for m in MOTIONS if m in motion}
    return ({m: points[k] for m, k in rows.items()},
            None if readings is None else {m: readings[k] for m, k in rows.items()})


def load_motions(path: Path | str) -> dict[str, np.ndarray]:
    """The points (N, 3) m of each motion of a base-frame tracker CSV (format in the module docstring)."""
    return load_tracker(path)[0]


def measure_base_frame(path: Path | str, model: RobotModel, height: float | None = None,
                       method: str = "auto") -> BaseFrame:
    """:func:`base_frame_from_points` of a base-frame tracker CSV (with its joint readings when it has them)."""
    motions, joints = load_tracker(path, model.n_joints)
    return base_frame_from_points(motions, model, height=height, source=str(path), joints=joints, method=method)


def collinear_markers(origin: np.ndarray, x_marker: np.ndarray, y_marker: np.ndarray) -> np.ndarray:
    """(N,) bool: the poses whose three markers (each (N, 3) m) lie on one line and define no frame."""
    o, px, py = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (origin, x_marker, y_marker))
    x, y = px - o, py - o
    nx, ny = np.linalg.norm(x, axis=1), np.linalg.norm(y, axis=1)
    return ~((nx > 0) & (np.linalg.norm(np.cross(x, y), axis=1) > 1e-6 * nx * ny))


def tcp_frames(origin: np.ndarray, x_marker: np.ndarray, y_marker: np.ndarray) -> np.ndarray:
    """The TCP frames (N, 3, 3) from three markers per pose (each (N, 3) m): at the origin, on the x axis,
    on the y axis. ``x`` towards the x marker; ``z = x cross (y marker - origin)``, normalised; ``y = z
    cross x`` (redefined, so that the frame is orthogonal)."""
    o, px, py = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (origin, x_marker, y_marker))
    bad = collinear_markers(o, px, py)
    if bad.any():
        raise DatasetError(f"pose {int(np.argmax(bad)) + 1}: the three markers lie on one line; they define no frame")
    x = (px - o) / np.linalg.norm(px - o, axis=1)[:, None]
    z = np.cross(x, py - o)
    z = z / np.linalg.norm(z, axis=1)[:, None]
    return np.stack([x, np.cross(z, x), z], axis=2)
