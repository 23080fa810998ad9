"""The robot as capsules: one or two per link along its kinematic chain, the tool, the ball and the rod.

Each link (the body joint ``i`` moves) is the polyline of the chain's
translations between its joint and the next one, each segment a capsule of
the link's radius (``link_radius`` in the robot file): for a DH joint
``o_{i-1} -> o_{i-1} + d_i z_{i-1} -> o_i``; for a modified-DH joint the
``a_{i+1}`` step of the next joint belongs to it, and for a URDF chain the
origin of the next joint. A link with no length of its own (the IRB 140's
elbow and wrist links) is a sphere of its radius about its joint. The fixed
base is the chain before joint 1 (``base_radius``). The tool is a capsule
from the flange to the ball centre (its round end on the flange face; none
when the ball is closer to the flange than the tool's radius), the ball a sphere about it (the last link's
round end, like the tool's, on the flange face), and the rod
a capsule from the ball centre to the gimbal centre. A URDF robot's body
with ``<collision>`` geometry of its own is that geometry instead
(:mod:`graphcal.cell.urdf_geometry`).

Bodies are numbered along the chain (base 0, link ``i`` as ``i``, the tool
``n + 1``, the ball ``n + 2``, the rod ``n + 3``); two bodies are checked
against each other unless they touch by construction: neighbours, or bodies
with only joint spheres (or nothing: a tool of zero length) between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphcal.cell.description import Cell
from graphcal.cell.urdf_geometry import urdf_collision_shapes
from graphcal.robot.geometry import robot_size
from graphcal.robot.kinematics import link_frames
from graphcal.robot.model import RobotModel

#: Without link radii in the robot file, every link's radius is the robot's size over this.
DEFAULT_RADIUS_FRACTION = 25.0
#: Segments shorter than this (m) are no segment.
_SHORT = 1e-9


@dataclass(frozen=True)
class Capsule:
    """A capsule of ``radius`` (m) from ``a`` to ``b`` (each (N, 3), m, base frame) of body ``body``.

    A URDF's own collision geometry is a coal ``shape`` placed by ``frame``
    (N, 4, 4) instead (``a`` = ``b`` = the frame's origin, ``radius`` 0).
    """

    body: int
    radius: float
    a: np.ndarray
    b: np.ndarray
    shape: object | None = None
    frame: np.ndarray | None = None

    @property
    def solid(self) -> bool:
        """Whether it is more than a sphere about a joint (a segment of the chain, or a URDF shape)."""
        return self.shape is not None or bool(np.any(self.b != self.a))


def body_names(model: RobotModel) -> list[str]:
    """Names of the chain's bodies by number: ``base``, ``link 1`` .. ``link n``, ``tool``, ``ball``, ``rod``."""
    return ["base", *(f"link {i + 1}" for i in range(model.n_joints)), "tool", "ball", "rod"]


def link_radii(model: RobotModel) -> tuple[float, tuple[float, ...], bool]:
    """The base's and every link's capsule radius (m), and whether they come from the robot file."""
    if model.link_radius is not None:
        links = model.link_radius
        base = model.base_radius if model.base_radius is not None else links[0]
        return base, links, True
    r = robot_size(model) / DEFAULT_RADIUS_FRACTION
    return (model.base_radius if model.base_radius is not None else r), (r,) * model.n_joints, False


def _segments(model: RobotModel, q: np.ndarray, frames: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """The chain's translations as (body, start (N, 3), end (N, 3)), base frame, from the base to the flange."""
    n_poses, n = q.shape[0], model.n_joints
    origin = np.zeros((n_poses, 3))
    rot = np.broadcast_to(np.eye(3), (n_poses, 3, 3))
    out = []
    for i in range(n):
        o_next, r_next = frames[:, i, :3, 3], frames[:, i, :3, :3]
        before, corner, after = model.chain.corner(i, origin, rot)
        out += [(before, origin, corner), (after, corner, o_next)]
        origin, rot = o_next, r_next
    out.append((n + 1, origin, origin + rot @ np.asarray(model.tool)))
    return out


def robot_capsules(model: RobotModel, q: np.ndarray, cell: Cell) -> list[Capsule]:
    """The base, links, tool and ball of ``model`` at joints ``q`` (N, n_joints) rad as capsules."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    base_r, radii, _ = link_radii(model)
    n = model.n_joints
    radius = {0: base_r, **{i + 1: r for i, r in enumerate(radii)}, n + 1: cell.tool_radius}
    frames = link_frames(model, q)
    segments = _segments(model, q, frames)
    flange, ball = segments[-1][1], segments[-1][2]
    last = max(k for k, seg in enumerate(segments[:-1]) if _longest(seg[1], seg[2]) > _SHORT)
    body, start, end = segments[last]
    length = np.linalg.norm(end - start, axis=1)[:, None]
    if body == n and length.min() > radius[n]:  # the last link's round end sits on the flange face, not beyond it
        segments[last] = (body, start, end - radius[n] * (end - start) / length)
    reach = np.linalg.norm(ball - flange, axis=1)[:, None]
    if reach.max() > cell.tool_radius:  # the tool's round end sits on the flange face, not behind it
        segments[-1] = (n + 1, flange + cell.tool_radius * (ball - flange) / reach, ball)
    else:
        segments.pop()
    capsules = [Capsule(body, radius[body], a, b) for body, a, b in segments if _longest(a, b) > _SHORT]
    with_length = {c.body for c in capsules}
    for i in range(n):  # a link with no length of its own: a sphere about its joint
        if i + 1 not in with_length:
            centre = frames[:, i, :3, 3]
            capsules.append(Capsule(i + 1, radius[i + 1], centre, centre))
    capsules.append(Capsule(n + 2, cell.ball_radius, ball, ball))
    # ends of their own, not views of the frames: the (N, n, 4, 4) frames go when the caller no longer needs them
    capsules = [Capsule(c.body, c.radius, np.ascontiguousarray(c.a), np.ascontiguousarray(c.b)) for c in capsules]
    return _with_urdf_geometry(model, capsules, frames)


def _longest(a: np.ndarray, b: np.ndarray) -> float:
    """The longest of the segments ``a -> b`` (each (N, 3), m)."""
    d = b - a
    return float(np.sqrt(np.einsum("ij,ij->i", d, d).max())) if len(d) else 0.0


def _with_urdf_geometry(model: RobotModel, capsules: list[Capsule], frames: np.ndarray) -> list[Capsule]:
    """The capsules of every body that has a URDF's own collision geometry replaced by it."""
    geometry = urdf_collision_shapes(model)
    if not geometry:
        return capsules
    out = [c for c in capsules if c.body not in geometry]
    n_poses = frames.shape[0]
    for body, parts in geometry.items():
        body_frame = np.broadcast_to(np.eye(4), (n_poses, 4, 4)) if body == 0 else frames[:, body - 1]
        for shape, local in parts:
            frame = body_frame @ local
            origin = frame[:, :3, 3]
            out.append(Capsule(body, 0.0, origin, origin, shape=shape, frame=frame))
    return out


def geometry_note(model: RobotModel) -> str:
    """Which bodies of a URDF robot are its own collision geometry ("" for none)."""
    bodies = sorted(urdf_collision_shapes(model))
    names = body_names(model)
    return f"the URDF's collision geometry for {', '.join(names[b] for b in bodies)}" if bodies else ""


def checked_pairs(n_bodies: int, solid: set[int]) -> list[tuple[int, int]]:
    """Body pairs ``(i, j)``, i < j < ``n_bodies``, that do not touch by construction.

    ``solid`` holds the bodies with a length of their own; the others (joint
    spheres, the ball, a tool of zero length) join their neighbours.
    """
    pairs = []
    for i in range(n_bodies):
        for j in range(i + 2, n_bodies):
            if any(k in solid for k in range(i + 1, j)):
                pairs.append((i, j))
    return pairs
