"""Collision check of a joint-space motion: the robot against the cell, the rod and itself.

:func:`check_motion` samples the motion (every target, and the straight
joint-space move between consecutive targets at ``step`` of the largest
joint's travel or finer) and computes at every sample, with coal (the
maintained successor of FCL, :mod:`coal`), the distance between

- every robot body (base, links, tool, ball) and the cell: the floor (the
  body that stands on it excepted), the fixture's stand, boxes, cylinders;
- the rod and every robot body it is not attached to;
- every two robot bodies that do not touch by construction
  (:func:`graphcal.cell.bodies.checked_pairs`).

Between two passes the ball-bar stays in its dock: the rod is held where
the last dock left it while the robot backs off, changes its
configuration and approaches the next dock. A
distance below the cell's margin is a collision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import coal
import numpy as np

from graphcal.cell.bodies import Capsule, body_names, checked_pairs, geometry_note, link_radii, robot_capsules
from graphcal.cell.description import Cell, CellError
from graphcal.cell.segments import point_distances, segment_distances
from graphcal.lazy import pandas as pd
from graphcal.protocol import Reportable
from graphcal.robot.kinematics import row_norms
from graphcal.robot.model import RobotModel
from graphcal.units import MM

#: The default sampling of a move: one sample per degree of the largest joint's travel.
DEFAULT_STEP = math.radians(1.0)
#: :meth:`CollisionCheck.report` lists this many collisions, then counts the rest.
LIST_COLLISIONS = 12


@dataclass(frozen=True)
class Contact:
    """The closest pair of bodies where a target or a move comes closest.

    ``where`` is the target's index in the motion (a move from target
    ``where`` to ``where + 1`` when ``fraction`` > 0, at that fraction of it),
    ``distance`` the clearance between bodies ``first`` and ``second`` (m,
    negative when they overlap).
    """

    where: int
    fraction: float
    first: str
    second: str
    distance: float

    @property
    def on_move(self) -> bool:
        return self.fraction > 0.0

    def describe(self, label: str) -> str:
        overlap = (f"{-self.distance * MM:.1f} mm into each other" if self.distance < 0
                   else f"{self.distance * MM:.1f} mm apart")
        where = (f"move {label} -> next target (at {self.fraction:.0%})" if self.on_move else label)
        return f"{where}: {self.first} vs {self.second}, {overlap}"


@dataclass(frozen=True)
class CollisionCheck(Reportable):
    """The outcome of :func:`check_motion`.

    Attributes
    ----------
    collisions : tuple of Contact
        Per target and per move that collides (clearance below ``margin``), its closest pair.
    closest : tuple of Contact
        Per pass, where it comes closest.
    labels : tuple of str
        Per target, how messages name it (``target 12 (spiral 3)``).
    n_samples : int
        Poses checked (targets and samples of the moves between them).
    step : float
        Sampling of the moves, rad of the largest joint's travel.
    margin : float
        The cell's margin, m.
    radii_note : str
        Where the link radii come from.
    replanned : str
        How the motion was re-planned about its collisions before this check ("" when it was not).
    """

    collisions: tuple[Contact, ...]
    closest: tuple[Contact, ...]
    labels: tuple[str, ...]
    n_samples: int
    step: float
    margin: float
    radii_note: str
    #: how the motion was re-planned about its collisions before this check ("" when it was not)
    replanned: str = ""

    @property
    def clean(self) -> bool:
        return not self.collisions

    @property
    def clearance(self) -> float:
        """The smallest clearance over the whole motion, m."""
        return min(c.distance for c in self.closest)

    def clearance_lines(self) -> list[str]:
        """One line per pass: its smallest clearance and where."""
        return [f"  pass {k}: smallest clearance {c.distance * MM:.1f} mm ({c.first} vs {c.second}, "
                f"{'move from ' if c.on_move else ''}{self.labels[c.where]})" for k, c in enumerate(self.closest)]

    def table(self) -> "pd.DataFrame":
        """One row per pass (its closest approach) and per collision: ``kind`` (closest / collision), the
        pass, the target's label, the two bodies, the distance (m, negative when they overlap), and whether it
        is on the move to the next target (at ``fraction`` of it)."""
        rows = [("closest", k, self.labels[c.where], c.first, c.second, c.distance, c.on_move, c.fraction)
                for k, c in enumerate(self.closest)]
        rows += [("collision", None, self.labels[c.where], c.first, c.second, c.distance, c.on_move, c.fraction)
                 for c in self.collisions]
        return pd.DataFrame(rows, columns=["kind", "pass", "target", "first", "second", "distance_m", "on_move",
                                           "fraction"])

    def report(self) -> str:
        """The sampling, the clearance per pass, and every collision (the first :data:`LIST_COLLISIONS`)."""
        lines = [f"collision check: {len(self.labels)} targets and the moves between them, {self.n_samples} poses "
                 f"(moves sampled every {math.degrees(self.step):g} deg of the largest joint's travel); "
                 f"{self.radii_note}"]
        if self.replanned:
            lines.append(f"  re-planned: {self.replanned}")
        lines += self.clearance_lines()
        if self.clean:
            lines.append(f"  collisions: none (every clearance at least {self.margin * MM:g} mm)")
        else:
            targets = sum(not c.on_move for c in self.collisions)
            lines.append(f"  COLLISIONS: {targets} target(s), {len(self.collisions) - targets} move(s) closer than "
                         f"{self.margin * MM:g} mm:")
            lines += [f"    {c.describe(self.labels[c.where])}" for c in self.collisions[:LIST_COLLISIONS]]
            if len(self.collisions) > LIST_COLLISIONS:
                lines.append(f"    ... and {len(self.collisions) - LIST_COLLISIONS} more")
        return "\n".join(lines) + "\n"


def _frames(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (N, 3), rotations (N, 3, 3) whose z axis runs a -> b, and the lengths (N,) of segments a -> b, m."""
    axis = b - a
    length = np.linalg.norm(axis, axis=1)
    z = np.where(length[:, None] > 0, axis / np.maximum(length, 1e-300)[:, None], [0.0, 0.0, 1.0])
    helper = np.where(np.abs(z[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=1)[:, None]
    y = np.cross(z, x)
    return (a + b) / 2, np.stack([x, y, z], axis=2), length


def _shape(radius: float, length: float):
    return coal.Sphere(radius) if length == 0.0 else coal.Capsule(radius, length)


class _Shapes:
    """coal shapes and per-sample transforms of a set of capsules (one shape per sample where the length varies:
    the rod held in its dock between passes, a prismatic joint's link), each capsule's made when first asked
    for (the broad phase leaves most of them to no coal call)."""

    def __init__(self, capsules: Sequence[Capsule]):
        self.capsules = list(capsules)
        self._frames: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, object]] = {}

    def _frame(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, object]:
        if k not in self._frames:
            c = self.capsules[k]
            if c.shape is not None:  # a URDF's own collision shape
                centre, rot, length = c.frame[:, :3, 3], c.frame[:, :3, :3], np.zeros(len(c.frame))
            else:
                centre, rot, length = _frames(c.a, c.b)
            same = np.ptp(length) <= 1e-12
            fixed = c.shape if c.shape is not None else _shape(c.radius, float(length[0])) if same else None
            self._frames[k] = (np.ascontiguousarray(centre), np.ascontiguousarray(rot), length, fixed)
        return self._frames[k]

    def shape(self, k: int, s: int):
        _, _, length, fixed = self._frame(k)
        return fixed if fixed is not None else _shape(self.capsules[k].radius, float(length[s]))

    def transform(self, k: int, s: int):
        centre, rot, _, _ = self._frame(k)
        return coal.Transform3s(rot[s], centre[s])


def _cell_shapes(cell: Cell, fixture: np.ndarray) -> list[tuple[str, object, object, tuple]]:
    """The cell's obstacles as (name, coal shape, coal transform, bound): the bound is ``(z,)`` for the
    floor, else a sphere ``(centre, radius)`` about the obstacle (m) for the broad phase."""
    out: list[tuple[str, object, object, tuple]] = []
    eye = np.eye(3)
    if cell.floor is not None:
        out.append(("floor", coal.Halfspace(np.array([0.0, 0.0, 1.0]), cell.floor), coal.Transform3s(),
                    (cell.floor,)))
    bottom = cell.floor if cell.floor is not None else 0.0
    if cell.stand_radius > 0 and fixture[2] > bottom:
        height = fixture[2] - bottom
        centre = np.array([fixture[0], fixture[1], bottom + height / 2])
        out.append(("stand", coal.Cylinder(cell.stand_radius, height), coal.Transform3s(eye, centre),
                    (centre, math.hypot(cell.stand_radius, height / 2))))
    for box in cell.boxes:
        lo, hi = np.asarray(box.lower), np.asarray(box.upper)
        out.append((f"box '{box.name}'", coal.Box(*(hi - lo)), coal.Transform3s(eye, (lo + hi) / 2),
                    ((lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2)))
    for cyl in cell.cylinders:
        centre = np.array([*cyl.centre, (cyl.bottom + cyl.top) / 2])
        out.append((f"cylinder '{cyl.name}'", coal.Cylinder(cyl.radius, cyl.top - cyl.bottom),
                    coal.Transform3s(eye, centre), (centre, math.hypot(cyl.radius, (cyl.top - cyl.bottom) / 2))))
    return out


def check_setup(cell: Cell, fixture: Sequence[float], rod_length: float) -> None:
    """Refuse a fixture (gimbal centre) below the floor or inside an obstacle, and a rod thinner than nothing."""
    x, y, z = (float(v) for v in fixture)
    if cell.floor is not None and z <= cell.floor:
        raise CellError(f"{cell.origin}: the fixture ({x:g}, {y:g}, {z:g}) m is not above the floor "
                        f"(z {cell.floor:g} m)")
    for box in cell.boxes:
        if all(lo < v < hi for v, lo, hi in zip((x, y, z), box.lower, box.upper, strict=True)):
            raise CellError(f"{cell.origin}: the fixture ({x:g}, {y:g}, {z:g}) m is inside box '{box.name}'")
    for cyl in cell.cylinders:
        if cyl.bottom < z < cyl.top and math.hypot(x - cyl.centre[0], y - cyl.centre[1]) < cyl.radius:
            raise CellError(f"{cell.origin}: the fixture ({x:g}, {y:g}, {z:g}) m is inside cylinder '{cyl.name}'")
    if not rod_length > cell.ball_radius:
        raise CellError(f"rod_length {rod_length:g} m is not longer than the ball's radius ({cell.ball_radius:g} m)")


def sample_motion(joints: np.ndarray, step: float = DEFAULT_STEP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every target and the straight joint-space moves between them, at most ``step`` rad of any joint apart.

    Returns the joints (M, n), each sample's target index (M,) and its fraction of the move to the next (M,).
    """
    if not step > 0:
        raise CellError(f"step {step:g} rad: the sampling of a move must be positive")
    q = np.asarray(joints, dtype=float)
    travel = np.abs(np.diff(q, axis=0)).max(axis=1) if len(q) > 1 else np.zeros(0)
    counts = np.append(np.maximum(1, np.ceil(travel / step).astype(int)), 1)
    where = np.repeat(np.arange(len(q)), counts)
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    fraction = (np.arange(counts.sum()) - starts) / np.repeat(counts, counts)
    nxt = np.minimum(where + 1, len(q) - 1)
    samples = q[where] + fraction[:, None] * (q[nxt] - q[where])
    return samples, where, fraction


def _closest(values: np.ndarray, names: list[tuple[str, str]]) -> tuple[np.ndarray, np.ndarray]:
    """Per sample the smallest distance and the index of its pair."""
    if not names:
        return np.full(values.shape[0], np.inf), np.zeros(values.shape[0], dtype=int)
    k = np.argmin(values, axis=1)
    return values[np.arange(values.shape[0]), k], k


def check_motion(model: RobotModel, joints: np.ndarray, fixture: Sequence[float], rod_length: float,
                 cell: Cell, *, passes: np.ndarray | None = None, labels: Sequence[str] | None = None,
                 step: float = DEFAULT_STEP, free: np.ndarray | None = None) -> CollisionCheck:
    """Check every target of ``joints`` (N, n_joints) rad and the moves between them for collisions.

    Parameters
    ----------
    model : RobotModel (its ``link_radius`` give the links' capsules)
    joints : (N, n_joints) array, rad, in the order the robot runs them
    fixture : the gimbal centre (x, y, z), m, base frame
    rod_length : m, the rod from the ball centre to the gimbal centre
    cell : Cell
    passes : (N,) int array, the pass of every target (None: one pass); between passes the rod stays in
        the dock the previous pass ended at
    labels : per target, how messages name it (default ``target K``)
    step : the sampling of the moves, rad of the largest joint's travel
    free : (N,) bool array, the targets where the ball-bar is left in its dock (None: none); the rod stays
        in that dock at them and on the moves to and from them

    Returns
    -------
    CollisionCheck
    """
    fixture = np.asarray(fixture, dtype=float)
    check_setup(cell, fixture, rod_length)
    q = np.atleast_2d(np.asarray(joints, dtype=float))
    passes = np.zeros(len(q), dtype=int) if passes is None else np.asarray(passes, dtype=int)
    labels = tuple(labels) if labels is not None else tuple(f"target {k}" for k in range(len(q)))
    samples, where, fraction = sample_motion(q, step)
    nxt = np.minimum(where + 1, len(q) - 1)
    between = (fraction > 0) & (passes[nxt] != passes[where])
    if free is not None:
        free = np.asarray(free, dtype=bool)
        between |= free[where] | ((fraction > 0) & free[nxt])
    best, which, pair_names = _clearances_in_chunks(model, samples, fixture, cell, between, passes[where])
    _, _, found = link_radii(model)
    note = ("link radii from the robot file" if found
            else f"no link radii in the robot file: every link {link_radii(model)[1][0] * MM:.0f} mm")
    note = ", ".join(filter(None, [note, geometry_note(model), _cell_note(cell)]))
    return _summary(best, which, pair_names, where, fraction, passes, labels, cell.margin, step, note)


#: samples :func:`check_motion` checks at a time (the arrays of one chunk stay small)
CHECK_CHUNK = 8192


def _clearances_in_chunks(model: RobotModel, samples: np.ndarray, fixture: np.ndarray, cell: Cell,
                          between: np.ndarray, groups: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """``clearances(..., within=cell.margin, closest_of=groups)`` of about :data:`CHECK_CHUNK` samples at a
    time, each chunk from a sample where the rod is not held in a dock (its dock is then in the chunk). A
    chunk's groups are screened against their own closest rows, no further than the whole groups' are: the
    rows within the margin and each group's closest come out the same (the other rows are +inf or more)."""
    starts = [0]
    while starts[-1] + CHECK_CHUNK < len(samples):
        free = np.flatnonzero(~between[starts[-1] + CHECK_CHUNK:])
        if not free.size:
            break
        starts.append(starts[-1] + CHECK_CHUNK + int(free[0]))
    parts = [clearances(model, samples[a:b], fixture, cell, between[a:b], within=cell.margin,
                        closest_of=groups[a:b]) for a, b in zip(starts, starts[1:] + [len(samples)], strict=True)]
    if any(part[2] != parts[0][2] for part in parts):  # a body solid in one chunk only (a prismatic link)
        return clearances(model, samples, fixture, cell, between, within=cell.margin, closest_of=groups)
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]), parts[0][2]


def clearances(model: RobotModel, samples: np.ndarray, fixture: Sequence[float], cell: Cell,
               between: np.ndarray | None = None, broad_phase: bool = True, within: float | None = None,
               closest_of: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, list[tuple[str, str]]]:
    """Per joint row of ``samples`` (M, n) rad the smallest distance (m) of any checked pair, that pair's
    index, and every pair's names; ``between`` (M,) bool marks the rows where the rod stays in its dock.
    ``broad_phase``: coal computes only the pairs that can be a row's closest (the same answer, sooner).
    ``within`` (m): coal computes only the pairs that can be closer than it; a row none of whose pairs can
    is given +inf (the question "is anything closer than ``within``?" answered exactly, much sooner).
    ``closest_of`` (M,) int, with ``within``: also each group of rows' closest row is computed exactly (the rows
    that can be closer than ``within`` or be their group's closest; the others +inf)."""
    fixture = np.asarray(fixture, dtype=float)
    n = model.n_joints
    robot = robot_capsules(model, samples, cell)
    ball = next(c for c in robot if c.body == n + 2).a.copy()
    if between is not None and between.any():
        ball[between] = _dock_ball(ball, between)
    rod = Capsule(n + 3, cell.rod_radius, ball, np.broadcast_to(fixture, ball.shape))
    shapes = _Shapes([*robot, rod])
    names = body_names(model)
    solid = {c.body for c in robot if c.solid}
    allowed = set(checked_pairs(n + 4, solid)) - set(touching_pairs(model, cell))
    pairs = [(i, j) for i, ci in enumerate(shapes.capsules) for j, cj in enumerate(shapes.capsules)
             if i < j and (min(ci.body, cj.body), max(ci.body, cj.body)) in allowed]
    obstacles = _cell_shapes(cell, fixture)
    standing = min(solid) if solid else None  # the body that stands on the floor
    against_cell = [(k, o) for k, c in enumerate(robot) for o, (name, *_) in enumerate(obstacles)
                    if not (name == "floor" and c.body == standing)]
    pair_names = ([(names[shapes.capsules[i].body], names[shapes.capsules[j].body]) for i, j in pairs]
                  + [(names[robot[k].body], obstacles[o][0]) for k, o in against_cell])
    distances = _distances(shapes, pairs, obstacles, against_cell, len(samples), closest_only=broad_phase,
                           within=within, closest_of=closest_of)
    best, which = _closest(distances, pair_names)
    return best, which, pair_names


def carried_clearances(model: RobotModel, q: np.ndarray, centres: np.ndarray, docked: np.ndarray, cell: Cell
                       ) -> tuple[np.ndarray, list[tuple[str, str]]]:
    """Per sample of a positioner's sweep with the robot holding still at ``q`` (n,) rad, the smallest distance
    (m) between the robot's bodies and what the positioner carries, and that pair's names: the rod left in
    its dock, from ``docked`` (S, 3) to the gimbal centre ``centres`` (S, 3) m, and the fixture's stand under
    the gimbal. The ball has left the dock, so every robot body is checked against both; the robot's bodies
    against each other and the rest of the cell do not move and are not checked here."""
    centres, docked = np.atleast_2d(centres).astype(float), np.atleast_2d(docked).astype(float)
    robot = robot_capsules(model, np.asarray(q, dtype=float)[None], cell)
    shapes, names = _Shapes(robot), body_names(model)
    mid, rot, length = _frames(docked, centres)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    best, pairs = np.full(len(centres), np.inf), [("", "")] * len(centres)
    for s in range(len(centres)):
        carried = [("rod", _shape(cell.rod_radius, float(length[s])), coal.Transform3s(rot[s], mid[s]))]
        carried += [(name, shape, pose) for name, shape, pose, _ in _cell_shapes(cell, centres[s]) if name == "stand"]
        for k, capsule in enumerate(robot):
            for name, shape, pose in carried:
                result.clear()
                d = coal.distance(shapes.shape(k, 0), shapes.transform(k, 0), shape, pose, request, result)
                if d < best[s]:
                    best[s], pairs[s] = d, (names[capsule.body], name)
    return best, pairs


def clear_poses(model: RobotModel, q: np.ndarray, fixture: Sequence[float], cell: Cell,
                clearance: float = 0.0) -> np.ndarray:
    """The rows of ``q`` (M, n) rad whose every checked pair is more than ``clearance`` m beyond the cell's
    margin apart (:func:`clearances`, asking coal only about the pairs that can be closer)."""
    if not q.shape[0]:
        return q
    limit = cell.margin + clearance
    return q[clearances(model, q, fixture, cell, within=limit)[0] > limit]


#: Random configurations inside the joint limits in which two robot bodies are tried against each other.
TOUCH_SAMPLES = 400
#: Two bodies that overlap in at least this fraction of them touch by construction and are not checked.
TOUCH_FRACTION = 0.95


@lru_cache(maxsize=32)
def touching_pairs(model: RobotModel, cell: Cell) -> tuple[tuple[int, int], ...]:
    """Pairs of robot bodies (numbers as :func:`body_names`) whose capsules overlap nearly everywhere.

    Two housings of one joint (the IRB 120's upper arm and forearm about
    its elbow, a wrist's last link and the ball on its flange) overlap in
    every configuration: their capsules are a coarse picture of one joint,
    not a collision. Such pairs overlap in :data:`TOUCH_FRACTION` or more of
    :data:`TOUCH_SAMPLES` random configurations inside the joint limits
    (seed 0) and are left out of the check.
    """
    lo, hi = model.sampling_range()
    q = np.random.default_rng(0).uniform(lo, hi, (TOUCH_SAMPLES, model.n_joints))
    capsules = robot_capsules(model, q, cell)
    shapes = _Shapes(capsules)
    solid = {c.body for c in capsules if c.solid}
    body_pairs = checked_pairs(model.n_joints + 3, solid)
    pairs = [(i, j) for i, ci in enumerate(capsules) for j, cj in enumerate(capsules)
             if i < j and (min(ci.body, cj.body), max(ci.body, cj.body)) in body_pairs]
    distances = _distances(shapes, pairs, [], [], TOUCH_SAMPLES)
    out = []
    for bodies in body_pairs:
        cols = [k for k, (i, j) in enumerate(pairs)
                if (min(capsules[i].body, capsules[j].body), max(capsules[i].body, capsules[j].body)) == bodies]
        if cols and np.mean(distances[:, cols].min(axis=1) < 0) >= TOUCH_FRACTION:
            out.append(bodies)
    return tuple(out)


def _dock_ball(ball: np.ndarray, between: np.ndarray) -> np.ndarray:
    """For the samples between two passes, the ball where the last dock before them left it."""
    idx = np.arange(len(ball))
    last = np.maximum.accumulate(np.where(~between, idx, 0))
    return ball[last[between]]


def _cell_note(cell: Cell) -> str:
    floor = "no floor" if cell.floor is None else f"floor z {cell.floor:g} m"
    return (f"cell {cell.origin}: {floor}, stand {cell.stand_radius * MM:g} mm, rod {cell.rod_radius * MM:g} mm, "
            f"ball {cell.ball_radius * MM:g} mm, tool {cell.tool_radius * MM:g} mm (radii), "
            f"{len(cell.boxes)} box(es), {len(cell.cylinders)} cylinder(s)")


#: slack (m) of the broad phase's bounds against floating-point rounding
BOUND_SLACK = 1e-9


def _chunked(distances, *ends: np.ndarray) -> np.ndarray:
    """``distances(*ends)`` (M,) over :data:`DISTANCE_CHUNK` rows of ``ends`` (each (M, 3)) at a time: the
    temporaries of one chunk stay in the cache."""
    out = np.empty(len(ends[0]))
    for start in range(0, len(out), DISTANCE_CHUNK):
        rows = slice(start, start + DISTANCE_CHUNK)
        out[rows] = distances(*(e[rows] for e in ends))
    return out


#: samples whose capsule pairs' midpoints are compared at a time (the arrays of one chunk stay in the cache)
BOUND_CHUNK = 1024
#: rows of :func:`_chunked`'s segment distances computed at a time
DISTANCE_CHUNK = 8192


def _bounds(shapes: _Shapes, pairs, obstacles, against_cell, within: float | None = None,
            closest_of: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per sample and pair a lower and an upper bound (m) of the distance: the broad phase that spares coal
    the pairs that cannot be the closest, or cannot come within a clearance. Two capsules: the distance of
    their segments less the radii (:func:`segment_distances`); a capsule and the floor: its lowest end less
    its radius (both exact but for :data:`BOUND_SLACK`); a capsule and another obstacle: the distance of its
    segment from the obstacle's bounding sphere (a lower bound only). A URDF's own shape is unbounded.

    Two capsules whose bounding spheres (about their segments' midpoints) show them further apart than the
    sample's threshold get +inf for both bounds instead (:func:`_thresholds`: ``within``, or the smallest
    upper bound a row's or, with ``closest_of``, its group's pairs can have): the same pairs come out
    needed by :func:`_distances` as with every segment distance computed."""
    caps = shapes.capsules
    n = len(caps[0].a) if caps else 0
    capsule = np.array([cap.shape is None for cap in caps], dtype=bool)
    radius = np.array([cap.radius for cap in caps])
    lower = np.full((len(pairs) + len(against_cell), n), -np.inf)  # a pair's samples in a row, transposed at the end
    upper = np.full(lower.shape, np.inf)
    spheres = []  # (column, capsule, obstacle's bounding sphere)
    for col, (k, o) in enumerate(against_cell, start=len(pairs)):
        ck, bound = caps[k], obstacles[o][3]
        if not capsule[k]:
            continue
        if len(bound) == 1:  # the floor
            gap = np.minimum(ck.a[:, 2], ck.b[:, 2]) - bound[0] - radius[k]
            lower[col], upper[col] = gap - BOUND_SLACK, gap + BOUND_SLACK
        else:
            spheres.append((col, k, bound))
    for col, k, bound in spheres:
        gap = _chunked(point_distances, caps[k].a, caps[k].b, np.broadcast_to(bound[0], caps[k].a.shape))
        lower[col] = gap - radius[k] - bound[1] - BOUND_SLACK
    both = [(c, i, j) for c, (i, j) in enumerate(pairs) if capsule[i] and capsule[j]]
    if both:
        cols, first, second = (np.array(v) for v in zip(*both, strict=True))
        a, b = (np.stack([getattr(cap, end) for cap in caps]) for end in "ab")  # (C, n, 3)
        mid = np.ascontiguousarray((0.5 * (a + b)).transpose(2, 0, 1))  # (3, C, n): x, y, z of every capsule
        half = 0.5 * row_norms(b - a)  # (C, n)
        radii = (radius[first] + radius[second])[:, None]
        near = np.empty((len(both), n))  # the midpoints' distances less the radii: at least the gap
        for start in range(0, n, BOUND_CHUNK):  # every pair at once, a chunk of samples at a time
            m = mid[:, :, start:start + BOUND_CHUNK]
            near[:, start:start + BOUND_CHUNK] = row_norms(np.moveaxis(m[:, first] - m[:, second], 0, -1))
        near -= radii
        far = near - half[first] - half[second]  # at most the gap: no point is further from its midpoint
        limit = _thresholds(np.minimum(upper.min(axis=0), near.min(axis=0)), within, closest_of) + 4 * BOUND_SLACK
        pair, row = np.nonzero(far <= limit)
        gap = np.empty(len(pair))
        for start in range(0, len(pair), DISTANCE_CHUNK):  # the ends gathered a chunk at a time
            k = slice(start, start + DISTANCE_CHUNK)
            one, other, at = first[pair[k]], second[pair[k]], row[k]
            gap[k] = segment_distances(a[one, at], b[one, at], a[other, at], b[other, at])
        gap -= radii[pair, 0]
        lower[cols], upper[cols] = np.inf, np.inf
        lower[cols[pair], row], upper[cols[pair], row] = gap - BOUND_SLACK, gap + BOUND_SLACK
    return lower.T, upper.T


def _thresholds(nearest: np.ndarray, within: float | None, closest_of: np.ndarray | None) -> np.ndarray:
    """Per sample the largest distance (m) at which a pair can still be needed by :func:`_distances`, from
    ``nearest`` (M,), an upper bound of each sample's closest pair: that bound (the closest only), ``within``,
    or with ``closest_of`` the larger of ``within`` and the smallest bound of the sample's group."""
    if within is None:
        return nearest
    out = np.full(len(nearest), float(within))
    if closest_of is not None:
        for group in np.unique(closest_of):
            rows = closest_of == group
            out[rows] = max(float(within), float(nearest[rows].min()))
    return out


def _distances(shapes: _Shapes, pairs, obstacles, against_cell, n_samples: int, closest_only: bool = False,
               within: float | None = None, closest_of: np.ndarray | None = None) -> np.ndarray:
    """(n_samples, pairs) coal distances, m: the body pairs, then the bodies against the obstacles.

    ``closest_only``: only the pairs that can be a sample's closest (:func:`_bounds`) are computed;
    ``within``: only those that can be closer than it, and with ``closest_of`` (a group per sample) those that
    can be their group's closest; the others are +inf.
    """
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    out = np.full((n_samples, len(pairs) + len(against_cell)), np.inf)
    todo = [(0, i, j, None) for i, j in pairs] + [(1, k, None, o) for k, o in against_cell]
    needed = None
    if (closest_only or within is not None) and todo:
        lower, upper = _bounds(shapes, pairs, obstacles, against_cell, within, closest_of)
        needed = lower <= _thresholds(upper.min(axis=1), within, closest_of)[:, None]
    for s in range(n_samples) if needed is None else np.flatnonzero(needed.any(axis=1)):
        cols = range(len(todo)) if needed is None else np.flatnonzero(needed[s])
        tf, body = {}, {}
        for col in cols:
            kind, i, j, o = todo[col]
            for k in (i,) if kind else (i, j):
                if k not in tf:
                    tf[k], body[k] = shapes.transform(k, s), shapes.shape(k, s)
            result.clear()  # a result keeps an overlap's depth from the call before: each call starts afresh
            if kind == 0:
                out[s, col] = coal.distance(body[i], tf[i], body[j], tf[j], request, result)
            else:
                _, shape, pose, _ = obstacles[o]
                out[s, col] = coal.distance(body[i], tf[i], shape, pose, request, result)
    return out


def _summary(best, which, pair_names, where, fraction, passes, labels, margin, step, note) -> CollisionCheck:
    """Per target and move its closest sample; the collisions and each pass's closest."""
    collisions, closest = [], []
    key = where * 2 + (fraction > 0)
    order = np.lexsort((best, key))
    first = order[np.concatenate([[True], key[order][1:] != key[order][:-1]])]  # the closest sample of each
    for s in first:
        if best[s] < margin:
            collisions.append(_contact(s, best, which, pair_names, where, fraction))
    for p in range(int(passes.max()) + 1 if passes.size else 0):
        in_pass = np.flatnonzero(passes[where] == p)
        s = in_pass[np.argmin(best[in_pass])]
        closest.append(_contact(s, best, which, pair_names, where, fraction))
    return CollisionCheck(collisions=tuple(collisions), closest=tuple(closest), labels=tuple(labels),
                          n_samples=len(best), step=step, margin=margin, radii_note=note)


def _contact(s, best, which, pair_names, where, fraction) -> Contact:
    first, second = pair_names[which[s]]
    return Contact(where=int(where[s]), fraction=float(fraction[s]), first=first, second=second,
                   distance=float(best[s]))
