"""Targets of a ball-bar program on the sphere (thesis 4.2, Figs 4.4-4.6): spirals, transport paths, dock.

Everything happens on the ball-bar *sphere* (centre = fixture, radius = rod
length). :func:`plan_targets` lays out a whole program:

- around each chosen direction (a unit vector from the fixture centre) a
  spherical **spiral** (:func:`spiral_targets`): angular distance from its
  centre ``radius * t`` (rad), azimuth ``2 pi density t`` (``density``
  revolutions), ``t`` from 0 to 1, with one target every ``spacing`` m of
  arc length on the sphere, starting at the spiral's centre and ending on
  its rim. Along the spiral the *tool* (the cardan joint's robot side)
  re-orients: the tool z axis is tilted away from the rod (the direction
  ball -> fixture) by a tilt vector that traces a rosette
  ``T(u) = limit sin(u) (cos k u, sin k u)`` (``k`` = 0.618..., so the
  petals sweep the whole disc) inside the cardan ``orientation_limit``
  (rad), travelled at ``orientation_rate`` rad per m of ball travel. The
  rate is rounded so that every spiral ends on a whole number of petals,
  i.e. with tilt zero: the tilt is zero at every spiral's start and end,
  on every transport path and at the dock, so the orientation schedule is
  continuous over the whole program;
- spirals are joined by **transport paths** (:func:`great_circle`): great
  circles on the sphere (slerp between the end of one spiral and the start
  of the next) with the same spacing. They stay *on* the sphere because the
  rod stays attached during the whole program (a path off the sphere would
  stretch the rod);
- the program starts and ends at the **dock** (a point on the sphere, tilt
  zero), where the ball-bar is attached and released:
  dock -> transport -> spiral 1 -> transport -> spiral 2 ... -> transport -> dock;
- the last joint (the roll about the tool axis, which the ball-bar leaves
  free) gets a roll schedule along the program's arc length;
- no two consecutive targets are further apart than
  ``ProgramOptions.motion_spacing`` (20 mm): transport paths use the
  smaller of it and the spacing, and recorded spiral targets further apart
  get transport *via-points* between them along the spiral (with its tilt
  schedule), which the robot flies through without recording.

Every target carries its arc length along the whole program
(:attr:`TargetPath.arc`), a coordinate that does not depend on the
spacing: :meth:`TargetPath.guide` is the same program at
``motion_spacing``, which the IK follows target by target, and every
program is solved by interpolating its joints along the guide's
(:mod:`graphcal.program.tracking`, :mod:`graphcal.program.follow`).

The result is a :class:`TargetPath`, the input of the IK. SI units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import NamedTuple, Sequence

import numpy as np

from graphcal.program.options import ProgramError, ProgramOptions, SpiralOptions
from graphcal.robot.kinematics import row_norms
from graphcal.units import POSITION, ROD

#: Target kinds, in the CSV's ``kind`` column: the tool's ``retract`` from the docked ball and its ``approach`` to
#: the next dock are off the sphere, the ball-bar left in its dock (:mod:`graphcal.program.docking`).
KINDS = ("dock", "transport", "spiral", "retract", "approach")
#: the kinds of target where the ball-bar is in its dock, not on the tool
FREE_KINDS = ("retract", "approach")
#: Rosette frequency ratio of the tilt schedule (1 / golden ratio): the petals never repeat.
ROSETTE_RATIO = (math.sqrt(5.0) - 1.0) / 2.0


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
    arc : (M,) array, m, or None
        Arc length on the sphere from the start dock along the planned
        curves (spirals and great circles), non-decreasing; the same
        coordinate whatever the spacing.
    options : ProgramOptions or None
        The options the path was planned with (:meth:`guide` needs them).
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
    arc: np.ndarray | None = None
    options: ProgramOptions | None = None

    @property
    def n_targets(self) -> int:
        return int(self.positions.shape[0])

    def guide(self) -> "TargetPath | None":
        """The same program planned at ``options.motion_spacing`` (the path the IK follows target by target).

        None when the path was not made by :func:`plan_targets`; the path
        itself when it is already at that spacing.
        """
        if self.options is None or self.arc is None:
            return None
        options = self.options
        if options.spiral.spacing == options.motion_spacing:
            return self
        return plan_targets(self.centre, self.rod_length,
                            replace(options, spiral=replace(options.spiral, spacing=options.motion_spacing)))


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / row_norms(v)[..., None] if v.shape[-1] == 3 else v / np.linalg.norm(v, axis=-1, keepdims=True)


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


def options_for_poses(options: ProgramOptions, poses: int, rod_length: float) -> ProgramOptions:
    """``options`` with the spiral spacing (m) that gives about ``poses`` recorded spiral targets in all: half
    per wrist configuration when ``options.wrist`` is ``"both"``, at least one per spiral."""
    per = max(poses // (2 if options.wrist == "both" else 1), len(options.directions))
    spacing = spacing_for_poses(per, len(options.directions), options.spiral, rod_length)
    return replace(options, spiral=replace(options.spiral, spacing=spacing))


def _cumulative(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


@lru_cache(maxsize=16)
def _rosette_arc(limit: float) -> tuple[np.ndarray, np.ndarray]:
    """The rosette's parameter ``u`` over 30 petals and the tilt travelled (rad) along it, for a tilt
    ``limit`` (rad); the same for every spiral of a program, so computed once (read-only arrays)."""
    u = np.linspace(0.0, 60.0 * math.pi, 30001)
    rosette = limit * np.sin(u)[:, None] * np.column_stack([np.cos(ROSETTE_RATIO * u), np.sin(ROSETTE_RATIO * u)])
    arc = _cumulative(rosette)
    u.flags.writeable = False
    arc.flags.writeable = False
    return u, arc


def _tilt_schedule(s: np.ndarray, total: float, options: SpiralOptions) -> tuple[np.ndarray, float]:
    """Tilt vectors (len(s), 2) in rad along a spiral of arc length ``total`` (m), and the rate used."""
    limit, rate = options.orientation_limit, options.orientation_rate
    if limit == 0.0 or rate == 0.0 or total == 0.0:
        return np.zeros((s.size, 2)), 0.0
    u, arc = _rosette_arc(limit)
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


class Spiral(NamedTuple):
    """One spiral's targets (:func:`spiral_targets`), recorded targets and via-points in order."""

    positions: np.ndarray  #: (M, 3) m
    tool_axis: np.ndarray  #: (M, 3) unit vectors
    tilt: np.ndarray  #: (M,) rad, tool axis from the rod direction
    rate: float  #: rad per m, the orientation rate used
    arc: np.ndarray  #: (M,) m, arc length from the spiral's centre
    recorded: np.ndarray  #: (M,) bool, False for the via-points between recorded targets


def spiral_targets(centre: np.ndarray, rod_length: float, direction: np.ndarray, options: SpiralOptions,
                   motion_spacing: float | None = None) -> Spiral:
    """One spiral's targets.

    Parameters
    ----------
    centre : (3,) array, m
    rod_length : float, m
    direction : (3,) array, the spiral's centre direction from ``centre``
    options : SpiralOptions
    motion_spacing : m or None: recorded targets further apart than this get
        evenly spaced via-points between them (along the spiral, with its
        tilt schedule)

    Returns
    -------
    Spiral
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
    n_recorded = int(math.ceil(total / options.spacing - 1e-9)) + 1
    sub = 1
    if motion_spacing is not None and n_recorded > 1:
        sub = max(1, int(math.ceil(total / (n_recorded - 1) / motion_spacing - 1e-9)))
    s = np.linspace(0.0, total, (n_recorded - 1) * sub + 1)
    t_k = np.interp(s, s_dense, t)
    theta, phi = options.radius * t_k, 2 * math.pi * options.density * t_k
    n = (np.cos(theta)[:, None] * axis
         + np.sin(theta)[:, None] * (np.cos(phi)[:, None] * b1 + np.sin(phi)[:, None] * b2))
    tilt, rate = _tilt_schedule(s, total, options)
    tool = _tool_axis(n, np.broadcast_to(b1, n.shape), tilt)
    recorded = np.arange(s.size) % sub == 0
    return Spiral(np.asarray(centre) + rod_length * n, tool, np.linalg.norm(tilt, axis=1), rate, s, recorded)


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


def _arc_along(directions: np.ndarray, rod_length: float) -> np.ndarray:
    """Arc length (K,) m along consecutive unit ``directions`` (K, 3) joined by great circles, from the first."""
    cos = np.clip(np.sum(directions[1:] * directions[:-1], axis=1), -1.0, 1.0)
    return np.concatenate([[0.0], np.cumsum(rod_length * np.arccos(cos))])


def check_setup(centre: Sequence[float], rod_length: float) -> None:
    """Refuse a fixture centre or rod length no cell can have (:mod:`graphcal.units`: m, not mm)."""
    ROD.check(rod_length, "rod_length", ProgramError)
    for axis, value in zip("xyz", centre, strict=True):
        POSITION.check(value, f"fixture {axis}", ProgramError)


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
    check_setup(centre, rod_length)
    sp = options.spiral
    transport_spacing = min(sp.spacing, options.motion_spacing)
    dock = _unit(np.asarray(options.dock if options.dock is not None else (0.0, 0.0, 1.0)))
    pos: list[np.ndarray] = []
    axis: list[np.ndarray] = []
    tilt: list[np.ndarray] = []
    kinds: list[str] = []
    spiral: list[np.ndarray] = []
    arcs: list[np.ndarray] = []
    rates: list[float] = []
    end = 0.0  # arc length (m) of the last point added

    def add(p: np.ndarray, a: np.ndarray, tl: np.ndarray, kind: str | list[str], index: np.ndarray | int,
            arc: np.ndarray) -> None:
        pos.append(p)
        axis.append(a)
        tilt.append(tl)
        kinds.extend([kind] * len(p) if isinstance(kind, str) else kind)
        spiral.append(np.broadcast_to(np.asarray(index, dtype=int), (len(p),)))
        arcs.append(arc)

    def transport(a: np.ndarray, b: np.ndarray) -> float:
        """Add the great circle from a to b (end points excluded); the arc length at b."""
        n = great_circle(a, b, rod_length, transport_spacing)
        arc = end + _arc_along(np.vstack([a[None], n, b[None]]), rod_length)
        add(centre + rod_length * n, -n, np.zeros(len(n)), "transport", -1, arc[1:-1])
        return float(arc[-1])

    add(centre + rod_length * dock[None], -dock[None], np.zeros(1), "dock", -1, np.zeros(1))
    last = dock
    for k, direction in enumerate(options.directions):
        sp_k = spiral_targets(centre, rod_length, np.asarray(direction, float), sp, options.motion_spacing)
        end = transport(last, _unit(sp_k.positions[0] - centre))
        add(sp_k.positions, sp_k.tool_axis, sp_k.tilt, ["spiral" if r else "transport" for r in sp_k.recorded],
            np.where(sp_k.recorded, k, -1), end + sp_k.arc)
        end += float(sp_k.arc[-1])
        rates.append(sp_k.rate)
        last = _unit(sp_k.positions[-1] - centre)
    end = transport(last, dock)
    add(centre + rod_length * dock[None], -dock[None], np.zeros(1), "dock", -1, np.array([end]))
    positions = np.concatenate(pos)
    arc = np.maximum.accumulate(np.concatenate(arcs))  # rounding only: the arcs are built in order
    if options.roll_limit > 0 and options.roll_rate > 0:
        roll = options.roll_limit * np.sin(options.roll_rate / options.roll_limit * arc)
    else:
        roll = np.zeros(len(positions))
    return TargetPath(
        centre=centre, rod_length=float(rod_length), positions=positions, tool_axis=np.concatenate(axis),
        tilt=np.concatenate(tilt), kinds=tuple(kinds), spiral=np.concatenate(spiral), roll=roll, rates=tuple(rates),
        arc=arc, options=options,
    )
