"""The closed-form IK of the spherical-wrist arms: every branch reproduces the pose, and the solutions are all there.

Forward-kinematics round trips over random joints of the whole circle
(the wrist singularity included), the eight branches distinct for a
generic pose, the derivative of a branch against finite differences of
the pose, and the robots it refuses named with the reason.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from graphcal.robot.files import load_robot
from graphcal.robot.ik import BRANCHES, spherical_wrist, spherical_wrist_ik, tool_pose_ik
from graphcal.robot.kinematics import forward, link_frames


def _flange(model, q):
    frames = link_frames(model, q)[:, -1]
    return frames[:, :3, :3], frames[:, :3, 3]


def _angle_gap(a, b):
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


@pytest.mark.parametrize("robot", ["irb140", "irb6640", "irb120"])
def test_every_branch_reproduces_the_flange_pose(robot):
    model = load_robot(robot)
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, (5000, 6))
    q[:200, 4] = rng.normal(0.0, 1e-7, 200)  # at the wrist singularity
    q[200:300, 2] = q[200, 2]  # an elbow pose repeated with other wrists
    rot, pos = _flange(model, q)
    sols, reached = spherical_wrist_ik(model, rot, pos)
    assert sols.shape == (5000, 8, 6) and reached.shape == (5000, 8)
    assert reached.mean() > 0.75 and np.isnan(sols[~reached]).all()
    frames = link_frames(model, np.where(reached[..., None], sols, 0.0).reshape(-1, 6))[:, -1].reshape(5000, 8, 4, 4)
    err = np.abs(frames[:, :, :3, :] - link_frames(model, q)[:, None, -1, :3, :]).max(axis=(2, 3))
    assert err[reached].max() < 1e-12, err[reached].max()
    # the joints the pose came from are one of the branches (mod 2 pi; q4, q6 undefined at the singularity)
    gap = np.where(reached[..., None], _angle_gap(sols, q[:, None]), np.inf)
    generic = np.abs(np.sin(q[:, 4])) > 1e-3
    assert np.min(gap.max(axis=2), axis=1)[generic].max() < 1e-9
    assert np.min(gap[..., :3].max(axis=2), axis=1).max() < 1e-9
    assert np.all((sols[reached] >= -np.pi) & (sols[reached] < np.pi))


def test_the_eight_branches_are_distinct_and_in_their_order():
    """A pose in front of the IRB 140, well inside its reach: eight different solutions, the shoulder, elbow and
    wrist branches where BRANCHES says, the wrist pair related by q4 + pi, -q5, q6 + pi."""
    model = load_robot("irb140")
    q = np.array([[0.3, 0.2, -0.4, 0.5, 0.7, -0.2]])
    sols, reached = spherical_wrist_ik(model, *_flange(model, q))
    assert reached.all()
    s = sols[0]
    gaps = _angle_gap(s[:, None], s[None]).max(axis=2) + np.eye(8)
    assert gaps.min() > 1e-3
    for i, (shoulder, elbow, wrist) in enumerate(BRANCHES):
        if wrist == 1:
            other = s[i - 1]
            assert np.allclose(_angle_gap(s[i, [0, 1, 2]], other[[0, 1, 2]]), 0.0, atol=1e-12)
            assert s[i, 4] == pytest.approx(-other[4], abs=1e-12)
            assert _angle_gap(s[i, 3], other[3] + np.pi) < 1e-12 and _angle_gap(s[i, 5], other[5] + np.pi) < 1e-12
    # branch (0, *, *) faces the wrist point, (1, *, *) reaches over the robot's head
    wrist = link_frames(model, s)[:, 3, :2, 3]
    facing = np.cos(s[:, 0]) * wrist[:, 0] + np.sin(s[:, 0]) * wrist[:, 1]
    assert np.all(facing[:4] > 0) and np.all(facing[4:] < 0)


def test_a_branch_moves_with_the_pose_as_its_jacobian_says():
    """Finite differences: moving the flange by a small twist moves a branch's joints by J^-1 times the twist."""
    from graphcal.robot.kinematics import geometric_jacobian

    model = load_robot("irb6640")
    q = np.array([[0.2, 0.1, -0.3, 0.4, 0.9, 0.3]])
    rot, pos = _flange(model, q)
    h = 1e-6
    assert model.tool == (0.0, 0.0, 0.0)  # the Jacobian's point is the flange's origin
    jac = geometric_jacobian(model, q)[1][0]
    for k in range(6):
        twist = np.zeros(6)
        twist[k] = h
        w = twist[3:]
        skew = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
        moved_rot = (np.eye(3) + skew + 0.5 * skew @ skew) @ rot[0]
        plus, _ = spherical_wrist_ik(model, moved_rot[None], (pos[0] + twist[:3])[None])
        own = int(np.nanargmin(_angle_gap(plus[0], q).max(axis=1)))
        dq = (plus[0, own] - q[0] + np.pi) % (2 * np.pi) - np.pi
        assert np.allclose(jac @ dq, twist, atol=1e-11), (k, jac @ dq - twist)


def test_tool_point_ik_puts_the_ball_on_the_target():
    model = replace(load_robot("irb140"), tool=(0.0, 0.03, 0.15))
    rng = np.random.default_rng(5)
    q = rng.uniform(model.lower, model.upper, (500, 6))
    frames = forward(model, q)
    sols, reached = tool_pose_ik(model, frames[:, :3, 3], frames[:, :3, :3])
    ball = forward(model, np.where(reached[..., None], sols, 0.0).reshape(-1, 6))[:, :3, 3].reshape(500, 8, 3)
    assert np.abs(ball - frames[:, None, :3, 3])[reached].max() < 1e-12


def test_arms_without_a_spherical_wrist_are_named():
    assert spherical_wrist(load_robot("irb140")) == ""
    assert "ur5e" in spherical_wrist(load_robot("ur5e"))
    assert "six-joint standard-DH" in spherical_wrist(load_robot("panda"))
    with pytest.raises(ValueError, match="ur5e"):
        spherical_wrist_ik(load_robot("ur5e"), np.eye(3)[None], np.zeros((1, 3)))
