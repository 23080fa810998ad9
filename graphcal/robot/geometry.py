"""Geometry of a cell: a fixture set-up that suits a robot, and accuracy metrics for tool positions.

The ball-bar cannot see the robot's base frame (thesis 5.5: the verification
had to define it from measurements), so predictions are compared after the
best-fit rigid transform between predicted and true points (Kabsch).
"""

from __future__ import annotations

import math

import numpy as np

from graphcal.errors import ModelError
from graphcal.robot.model import RobotModel
from graphcal.units import ANGLE, JOINT_ANGLE, LINK


def best_fit_transform(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3) and translation t (3,) minimising ||R source + t - target|| over points (N, 3)."""
    source = np.asarray(source, dtype=float)
    target = np.asarray(target, dtype=float)
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    h = (source - cs).T @ (target - ct)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, ct - rot @ cs


def position_rms(predicted: np.ndarray, true: np.ndarray, align: bool = True) -> float:
    """RMS distance (m) between predicted and true points (N, 3), after best-fit alignment by default."""
    predicted = np.asarray(predicted, dtype=float)
    if align:
        rot, t = best_fit_transform(predicted, true)
        predicted = predicted @ rot.T + t
    return float(np.sqrt(np.mean(np.sum((predicted - np.asarray(true)) ** 2, axis=1))))


def check_dimensions(model: RobotModel, origin: str) -> RobotModel:
    """``model`` when every dimension is one a real robot can have (:mod:`graphcal.units`), else a ModelError.

    Lengths (DH ``a``, ``d``, joint origins, tool, centres of mass) are
    refused beyond :data:`~graphcal.units.LINK` (a robot TOML in mm), fixed
    angles beyond :data:`~graphcal.units.ANGLE` and revolute joint limits
    beyond :data:`~graphcal.units.JOINT_ANGLE` (in degrees); ``origin``
    names the file in the message.
    """
    def check(table, value: float, what: str) -> None:
        found = table.problem(value, what)
        if found is not None:
            raise ModelError(f"{origin}: {found}")

    chain = model.chain
    for i in range(model.n_joints):
        joint = chain.joint_label(i)
        for quantity, value, what in chain.dimensions(i):
            check(LINK if quantity == "length" else ANGLE, value, f"{joint} {what}")
        if not model.prismatic[i]:
            for key, value in (("lower", model.lower[i]), ("upper", model.upper[i])):
                if math.isfinite(value):  # a continuous joint has none
                    check(JOINT_ANGLE, value, f"{joint} {key} limit")
        for value in (model.com[i] if model.com is not None else ()):
            check(LINK, value, f"{joint} 'com'")
    for key, value in zip("xyz", model.tool, strict=True):
        check(LINK, value, f"tool {key}")
    for key, value in zip(("roll", "pitch", "yaw"), model.tip_rpy, strict=True):
        check(ANGLE, value, f"tip_rpy {key}")
    return model


def robot_size(model: RobotModel) -> float:
    """Summed link lengths and offsets ``sum |a_i| + |d_i|`` (a URDF chain: the lengths of the joint origins'
    translations, of the tool offset and the prismatic joints' strokes), m: an upper bound of the robot's
    reach (:meth:`graphcal.robot.chain.Chain.size`)."""
    return model.chain.size()


def unit_hint(length: float, model: RobotModel, what: str) -> str | None:
    """A message when a length (m) cannot be one in this robot's cell but could be the same number in mm.

    Anything beyond twice the robot's size (:func:`robot_size`) is out of
    its cell; returns None for a plausible length.
    """
    size = robot_size(model)
    if not abs(length) > 2.0 * size:
        return None
    return (f"{what} {length:g} m is more than twice the size of the {model.name} ({size:.3g} m): lengths are in "
            f"metres; in mm it would be {length / 1000:g} m")


#: Fixture centres to try for a default program, as fractions of the summed link lengths L (x, y, z):
#: the default set-up's centre first, then centres off to either side and higher, where the wrist
#: does not wind to a joint limit over the spirals (the IRB140's (0.45, 0, 0.15) does: its joint 4
#: reaches -300 deg and the end dock falls outside the cardan limit).
DEFAULT_FIXTURE_FRACTIONS = ((0.37, 0.0, 0.12), (0.285, -0.245, 0.163), (0.366, -0.163, 0.244),
                             (0.244, 0.244, 0.244), (0.407, -0.081, 0.203), (0.244, -0.285, 0.203))


def default_fixture_candidates(model: RobotModel) -> list[tuple[float, float, float]]:
    """Fixture centres (m) to try, in order, when no fixture is given: :data:`DEFAULT_FIXTURE_FRACTIONS` x L."""
    size = robot_size(model)
    return [tuple(round(f * size, 3) for f in frac) for frac in DEFAULT_FIXTURE_FRACTIONS]  # type: ignore[misc]


def default_setup(model: RobotModel) -> tuple[tuple[float, float, float], float]:
    """A fixture centre and rod length (m) that suit the robot's size.

    Scaled by the summed link lengths L: centre (0.37 L, 0, 0.12 L), rod
    0.2 L (the IRB140 gets about (0.45, 0, 0.15) and 0.25 m).
    """
    return default_fixture_candidates(model)[0], round(0.2 * robot_size(model), 3)

