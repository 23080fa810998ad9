"""Gravity torques of a lumped-mass robot model, and the joint deflection they cause.

Each link i carries a point mass ``mass[i]`` (kg) at ``com[i]`` (m, in link
frame i, the frame after joint i's transform); a ``payload`` (kg) sits at
the tool point. Gravity is ``-9.81 m/s^2`` along the base z axis. The
arm-side torque joint i must supply to hold the robot still is

    tau_i = g * sum_{masses m beyond joint i} m * (z_{i-1} x (c - o_{i-1}))_z

and the motor torque is ``tau_i / G_i``. Through the joint's spring
constant k_i (rad/(N m), motor side) the encoder (motor side) reads the
arm position plus ``tau_motor * k / G`` (thesis eq. 5.1 in reverse).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from graphcal.errors import ModelError
from graphcal.robot.kinematics import cross, joint_axes, link_frames, tool_positions
from graphcal.robot.model import RobotModel

GRAVITY = 9.81  # m/s^2


def gravity_torques(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Arm-side joint torques (N m) holding the robot against gravity, shape (N, n_joints)."""
    if model.mass is None or model.com is None:
        raise ModelError(f"robot '{model.name}' has no link masses: add 'mass' and 'com' to each [[joint]]")
    q = np.atleast_2d(np.asarray(q, dtype=float))
    frames = link_frames(model, q)  # (N, n, 4, 4)
    com = np.asarray(model.com)  # (n, 3)
    centres = np.einsum("nlij,lj->nli", frames[:, :, :3, :3], com) + frames[:, :, :3, 3]  # (N, n, 3)
    masses = list(model.mass)
    points = [centres[:, i] for i in range(model.n_joints)]
    owner = list(range(model.n_joints))  # point j moves with joints 0..owner[j]
    if model.payload:
        masses.append(model.payload)
        points.append(tool_positions(model, q))
        owner.append(model.n_joints - 1)
    tau = np.zeros((q.shape[0], model.n_joints))
    z_axes, origins = joint_axes(model, q)
    for m, c, last in zip(masses, points, owner, strict=True):
        for i in range(last + 1):
            tau[:, i] += GRAVITY * m * cross(z_axes[:, i], c - origins[:, i])[:, 2]
    return tau


def motor_torques(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Motor torques (N m) = arm-side gravity torques / gear ratio, (N, n_joints)."""
    if model.gear_ratio is None:
        raise ModelError(f"robot '{model.name}' has no gear ratios")
    return gravity_torques(model, q) / np.asarray(model.gear_ratio)


def stiffness_deflection(tau_motor: np.ndarray, spring_constant, gear_ratio) -> np.ndarray:
    """Thesis eq. 5.1: the joint deflection (rad) ``tau * k / G``, the one place it is written.

    ``tau_motor`` (N, n) motor torques in N m, ``spring_constant`` k (n,) in
    rad/(N m) on the motor side, ``gear_ratio`` G (n,) motor turns per joint
    turn. The corrected joints are ``q_measured - stiffness_deflection(...)``.
    """
    return tau_motor * np.asarray(spring_constant) / np.asarray(gear_ratio)


def friction_torque(velocity: np.ndarray, x: Sequence[float]) -> np.ndarray:
    """Thesis eq. 3.6 at motor velocities ``velocity`` (rad/s), any shape; ``x = [Fc, Fs, vs, alpha, Fv]``
    (N m, N m, rad/s, 1, N m s/rad). N m: ``(Fc + Fs exp(-|v/vs|^alpha)) sign(v) + Fv v``."""
    fc, fs, vs, alpha, fv = x
    v = np.asarray(velocity, dtype=float)
    return (fc + fs * np.exp(-np.abs(v / vs) ** alpha)) * np.sign(v) + fv * v


def deflection(model: RobotModel, tau_motor: np.ndarray) -> np.ndarray:
    """Arm-side joint deflection (rad) of ``model`` for motor torques (N, n) in N m (eq. 5.1)."""
    if model.spring_constant is None or model.gear_ratio is None:
        raise ModelError(f"robot '{model.name}' needs spring constants and gear ratios for deflection")
    return stiffness_deflection(tau_motor, model.spring_constant, model.gear_ratio)
