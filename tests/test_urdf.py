"""Robots from a URDF (issue 18, first part): the chain from base to tip, fixed joints folded, refusals."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graphcal import load_robot
from graphcal.errors import ModelError
from graphcal.robot.kinematics import forward
from graphcal.robot.urdf import load_urdf, matrix_rpy, robot_from_urdf, rpy_matrix
from tests.urdf_reference import naive_forward

URDF = Path(__file__).resolve().parent / "data" / "mukca" / "urdf"  # vendored, MIT (data/mukca/LICENSE)


def _random_q(chain, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.array([max(j.lower, -3.0) for j in chain.joints])
    hi = np.array([min(j.upper, 3.0) for j in chain.joints])
    return rng.uniform(lo, hi, (n, chain.n_joints))


@pytest.mark.parametrize("name, n_joints, base", [("panda", 7, "panda_link0"), ("iiwa14", 7, "base_link"),
                                                   ("gen3lite", 6, "world")])
def test_the_three_mukca_urdfs_load_and_fold_their_fixed_joints_exactly(name, n_joints, base):
    chain = load_urdf(URDF / f"{name}.urdf", "ball_link")
    assert chain.n_joints == n_joints and chain.base == base and chain.tip == "ball_link"
    q = _random_q(chain, 20, seed=n_joints)
    model = robot_from_urdf(URDF / f"{name}.urdf", "ball_link")  # the folded chain, through graphcal's kinematics
    np.testing.assert_allclose(forward(model, q), naive_forward(URDF / f"{name}.urdf", base, "ball_link", q),
                               atol=1e-12)


def test_the_panda_urdf_is_the_built_in_panda():
    """Franka's URDF and graphcal's modified-DH Panda (Franka's published table) agree: flange and ball."""
    flange = load_urdf(URDF / "panda.urdf", "panda_link8")
    model = load_robot("panda")
    q = _random_q(flange, 50, seed=1)
    ours = forward(replace(model, tool=(0.0, 0.0, 0.107)), q)
    np.testing.assert_allclose(forward(robot_from_urdf(URDF / "panda.urdf", "panda_link8"), q), ours, atol=1e-9)
    ball = load_urdf(URDF / "panda.urdf", "ball_link")
    np.testing.assert_allclose(naive_forward(URDF / "panda.urdf", "panda_link0", "ball_link", q)[:, :3, 3],
                               forward(replace(model, tool=ball.tip_xyz), q)[:, :3, 3], atol=1e-9)
    assert abs(ball.tip_xyz[2] - model.tool[2]) < 1e-4  # the TOML's 0.2405 m: flange + hand + ball
    for joint, lo, hi in zip(ball.joints, model.lower, model.upper, strict=True):  # limits come from the URDF
        assert (joint.lower, joint.upper) == pytest.approx((lo, hi), abs=1e-4)


def test_rpy_near_gimbal_lock_composes_back_to_rounding():
    """Rotations that carry ordinary rounding (products), pitch within 1e-13 to 1e-6 of +/- 90 deg: the rpy
    compose back to the rotation to rounding (roll and yaw from entries of size cos(pitch) alone would carry
    their rounding divided by cos(pitch): 3e-6 at 1e-10 from the lock)."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for offset in (0.0, 1e-13, 1e-12, 1e-11, 1e-10, 1e-8, 1e-6):
        for sign in (1.0, -1.0):
            for _ in range(40):
                exact = rpy_matrix((rng.uniform(-np.pi, np.pi), sign * (np.pi / 2 - offset),
                                    rng.uniform(-np.pi, np.pi)))
                a = rpy_matrix(rng.uniform(-np.pi, np.pi, 3))
                rot = a @ (a.T @ exact)  # the same rotation, with rounding in every entry
                worst = max(worst, float(np.max(np.abs(rpy_matrix(matrix_rpy(rot)) - rot))))
                assert abs(matrix_rpy(rot)[1]) <= np.pi / 2 + 1e-15
    assert worst < 1e-14


def test_rpy_round_trip():
    rng = np.random.default_rng(3)
    for rpy in rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], (50, 3)):
        np.testing.assert_allclose(matrix_rpy(rpy_matrix(rpy)), rpy, atol=1e-12)
        r = rpy_matrix(rpy)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)


def test_refusals_name_the_file_and_what_is_wrong(tmp_path):
    path = URDF / "panda.urdf"
    with pytest.raises(ModelError,
                       match=r"panda\.urdf: tip link 'nope' is not a link of this URDF \(links: panda_link0"):
        load_urdf(path, "nope")
    with pytest.raises(ModelError, match=r"tip link 'panda_link0' is not below the base link 'panda_link7' "
                                         r"\(links below it: panda_link8"):
        load_urdf(path, "panda_link0", base="panda_link7")
    with pytest.raises(ModelError, match="joint 'panda_finger_joint2' mimics 'panda_finger_joint1'"):
        load_urdf(path, "panda_rightfinger")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'/>")
    with pytest.raises(ModelError, match=r"broken\.urdf: not well-formed XML at line 1, column"):
        load_urdf(broken, "a")
    with pytest.raises(ModelError, match=r"missing\.urdf: cannot read it"):
        load_urdf(tmp_path / "missing.urdf", "a")
