"""Gravity torques from a URDF's own inertials, against the derivative of the potential energy."""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from graphcal.robot.files import load_robot
from graphcal.robot.gravity import GRAVITY, gravity_torques

URDF = Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "gen3lite.urdf"  # vendored, with inertials


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


def _about(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def _numbers(element, key: str, default: str) -> np.ndarray:
    return np.array([float(v) for v in (element.get(key, default) if element is not None else default).split()])


def potential(text: str, joints: dict[str, float]) -> float:
    """m g z summed over every link of the URDF, each placed by walking the tree from its root with the named
    joints at the given values (others at zero): written from the URDF text alone."""
    root = ElementTree.fromstring(text)
    children: dict[str, list] = {}
    parents = set()
    for joint in root.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)
        parents.add(joint.find("child").get("link"))
    start = next(link.get("name") for link in root.findall("link") if link.get("name") not in parents)
    links = {link.get("name"): link for link in root.findall("link")}
    total, stack = 0.0, [(start, np.eye(3), np.zeros(3))]
    while stack:
        name, rot, pos = stack.pop()
        inertial = links[name].find("inertial")
        if inertial is not None:
            com = _numbers(inertial.find("origin"), "xyz", "0 0 0")
            total += float(inertial.find("mass").get("value")) * GRAVITY * (rot @ com + pos)[2]
        for joint in children.get(name, []):
            origin = joint.find("origin")
            r = rot @ _rpy(*_numbers(origin, "rpy", "0 0 0"))
            p = pos + rot @ _numbers(origin, "xyz", "0 0 0")
            value = joints.get(joint.get("name"), 0.0)
            axis = _numbers(joint.find("axis"), "xyz", "1 0 0")
            if joint.get("type") in ("revolute", "continuous"):
                r = r @ _about(axis / np.linalg.norm(axis), value)
            elif joint.get("type") == "prismatic":
                p = p + r @ axis * value
            stack.append((joint.find("child").get("link"), r, p))
    return total


def test_gravity_torques_from_the_urdf_inertials_are_the_potentials_slope():
    model = load_robot(URDF, tip="ball_link")
    assert model.mass is not None and len(model.mass) == model.n_joints and min(model.mass) > 0.1
    text = URDF.read_text()
    rng = np.random.default_rng(3)
    q = rng.uniform(np.maximum(model.lower, -3.0), np.minimum(model.upper, 3.0), (12, model.n_joints))
    tau = gravity_torques(model, q)
    h = 1e-3
    for row, got in zip(q, tau, strict=True):
        want = []
        for i, name in enumerate(model.joint_names):
            def v(step: float) -> float:
                values = dict(zip(model.joint_names, row, strict=True))
                values[name] += step
                return potential(text, values)
            want.append((-v(2 * h) + 8 * v(h) - 8 * v(-h) + v(-2 * h)) / (12 * h))  # five-point stencil
        assert np.abs(got - np.array(want)).max() < 1e-9, (got, want)
    assert np.abs(tau).max() > 1.0  # the arm's own weight: N m, not noise
