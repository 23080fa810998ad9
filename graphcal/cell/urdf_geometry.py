"""A URDF robot's own collision geometry, per body of the chain, as coal shapes.

Body 0 is the base link and every link fixed to it; body ``i`` the child
link of the chain's ``i``-th movable joint and every link fixed to it (a
hand on the flange). A ``<collision>`` box, cylinder or sphere becomes the
same coal shape; a mesh is loaded by coal's mesh loader from its file
(relative to the URDF). A body with no ``<collision>`` element, or with a
mesh that cannot be read (a ``package://`` path, a file not shipped), keeps
its capsules (:mod:`graphcal.cell.bodies`).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import coal
import numpy as np

from graphcal.robot.model import RobotModel
from graphcal.robot.urdf import parse, transform


def _xyz_rpy(origin) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if origin is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return tuple(origin.xyz or (0.0, 0.0, 0.0)), tuple(origin.rpy or (0.0, 0.0, 0.0))


def _shape(geometry, folder: Path):
    """The coal shape of a URDF ``<geometry>``; None for one that cannot be read."""
    kind = type(geometry).__name__
    if kind == "Box":
        return coal.Box(*(float(v) for v in geometry.size))
    if kind == "Cylinder":
        return coal.Cylinder(float(geometry.radius), float(geometry.length))
    if kind == "Sphere":
        return coal.Sphere(float(geometry.radius))
    if kind == "Mesh" and geometry.filename and "://" not in geometry.filename:
        path = (folder / geometry.filename).resolve()
        if path.is_file():
            scale = np.asarray(geometry.scale if geometry.scale is not None else (1.0, 1.0, 1.0), dtype=float)
            try:
                return coal.MeshLoader().load(str(path), scale)
            except Exception:  # noqa: BLE001 - a mesh coal cannot read: the body keeps its capsules
                return None
    return None


def _fixed_below(robot, link: str, movable: set[str]) -> list[tuple[str, np.ndarray]]:
    """``link`` and every link joined to it by fixed joints, each with its frame in ``link``'s frame."""
    out, stack = [], [(link, np.eye(4))]
    while stack:
        name, frame = stack.pop()
        out.append((name, frame))
        for joint, child in robot.child_map.get(name, []):
            if joint not in movable and robot.joint_map[joint].type == "fixed":
                stack.append((child, frame @ transform(*_xyz_rpy(robot.joint_map[joint].origin))))
    return out


@lru_cache(maxsize=16)
def _geometry(path: str, base: str, joints: tuple[str, ...]) -> tuple[tuple[tuple[object, np.ndarray], ...], ...]:
    robot = parse(path)
    folder = Path(path).parent
    movable = {j.name for j in robot.joints if j.type != "fixed"}
    roots = [base or robot.get_root(), *(robot.joint_map[j].child for j in joints)]
    out = []
    for root in roots:
        parts: list[tuple[object, np.ndarray]] = []
        complete = True
        for link, frame in _fixed_below(robot, root, movable):
            for collision in robot.link_map[link].collisions or []:
                shape = _shape(collision.geometry, folder)
                if shape is None:
                    complete = False
                    continue
                parts.append((shape, frame @ transform(*_xyz_rpy(collision.origin))))
        out.append(tuple(parts) if complete else ())
    return tuple(out)


def urdf_collision_shapes(model: RobotModel) -> dict[int, tuple[tuple[object, np.ndarray], ...]]:
    """Per body (0: base, ``i``: link ``i``) of a URDF robot the coal shapes of its ``<collision>`` elements,
    each with its pose (4, 4) in the body's frame; bodies without (readable) geometry are absent."""
    if model.urdf is None or not model.urdf[0] or not Path(model.urdf[0]).is_file():
        return {}
    path, base, _ = model.urdf
    return {k: parts for k, parts in enumerate(_geometry(path, base, model.joint_names)) if parts}
