"""Forward kinematics against an independent DH implementation; Jacobians against finite differences."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graphcal import forward, jacobians, joint_jacobian, load_robot, parameter_jacobian, tool_positions
from graphcal.robot.model import RobotModel

from .helpers import random_joints


def dh_matrix(theta, d, a, alpha):
    """Thesis eq. A.1, written out element by element."""
    ct, st_, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st_ * ca, st_ * sa, a * ct],
            [st_, ct * ca, -ct * sa, a * st_],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def reference_forward(model: RobotModel, q):
    """T = A1 ... An (eq. A.2), one pose at a time, plus the tool offset."""
    t = np.eye(4)
    for i in range(model.n_joints):
        t = t @ dh_matrix(q[i] + model.theta[i], model.d[i], model.a[i], model.alpha[i])
    tool = np.eye(4)
    tool[:3, 3] = model.tool
    return t @ tool


@pytest.mark.parametrize("name", ["irb140", "irb6640", "irb120"])
def test_forward_matches_reference(name):
    model = load_robot(name)
    q = random_joints(model, 200, seed=3)
    frames = forward(model, q)
    assert frames.shape == (200, 4, 4)
    ref = np.array([reference_forward(model, qk) for qk in q])
    assert np.max(np.abs(frames - ref)) < 1e-12


def test_forward_with_tool_and_single_pose():
    model = load_robot("irb140").with_parameters(tool_x=0.01, tool_y=-0.02, tool_z=0.1)
    q = random_joints(model, 5, seed=4)
    ref = np.array([reference_forward(model, qk) for qk in q])
    assert np.max(np.abs(forward(model, q) - ref)) < 1e-12
    assert forward(model, q[0]).shape == (4, 4)
    assert np.allclose(tool_positions(model, q), ref[:, :3, 3], atol=1e-12)


def test_zero_pose_matches_abb_dimensions():
    # IRB140 at all-zero joints: flange at x = 70 + 380 + 65 mm, z = 352 + 360 mm.
    p = tool_positions(load_robot("irb140"), np.zeros((1, 6)))[0]
    assert np.allclose(p, [0.515, 0.0, 0.712], atol=1e-12)


def test_rejects_wrong_joint_count():
    with pytest.raises(Exception, match=r"needs \(N, 6\)"):
        forward(load_robot("irb140"), np.zeros((3, 5)))


def _fd_parameter_jacobian(model, q, names, h=1e-6):
    cols = []
    for name in names:
        v = model.value(name)
        plus = tool_positions(model.with_parameters({name: v + h}), q)
        minus = tool_positions(model.with_parameters({name: v - h}), q)
        cols.append((plus - minus) / (2 * h))
    return np.stack(cols, axis=-1)


def _fd_joint_jacobian(model, q, h=1e-6):
    cols = []
    for i in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[i] = h
        cols.append((tool_positions(model, q + dq) - tool_positions(model, q - dq)) / (2 * h))
    return np.stack(cols, axis=-1)


def _perturbed(model: RobotModel, rng: np.random.Generator) -> RobotModel:
    errors = {n: rng.normal(0, 0.01) for n in model.dh_names}
    return model.with_errors(errors).with_parameters(
        tool_x=rng.normal(0, 0.05), tool_y=rng.normal(0, 0.05), tool_z=rng.normal(0, 0.05)
    )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(["irb140", "irb6640", "irb120"]))
def test_parameter_jacobian_matches_finite_differences(seed, name):
    rng = np.random.default_rng(seed)
    model = _perturbed(load_robot(name), rng)
    q = random_joints(model, 8, seed=seed % 1000)
    names = model.parameter_names
    analytic = jacobians(model, q, names).parameters
    assert analytic.shape == (8, 3, 27 + sum(model.has_beta))  # 24 DH, the tool, the declared betas
    numeric = _fd_parameter_jacobian(model, q, names)
    assert np.max(np.abs(analytic - numeric)) < 1e-7


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(["irb140", "irb6640"]))
def test_joint_jacobian_matches_finite_differences(seed, name):
    rng = np.random.default_rng(seed)
    model = _perturbed(load_robot(name), rng)
    q = random_joints(model, 8, seed=seed % 997)
    analytic = joint_jacobian(model, q)
    assert analytic.shape == (8, 3, 6)
    assert np.max(np.abs(analytic - _fd_joint_jacobian(model, q))) < 1e-7


def test_default_parameter_jacobian_shape_and_alpha6_column_is_zero():
    model = load_robot("irb140")
    q = random_joints(model, 50)
    jp = parameter_jacobian(model, q)
    assert jp.shape == (50, 3, 24)
    # With the ball at the origin of frame 6, alpha6 rotates the tool point about itself.
    assert np.max(np.abs(jp[:, :, model.dh_names.index("alpha6")])) < 1e-15


def test_geometric_jacobian_matches_finite_differences():
    from graphcal.robot.kinematics import geometric_jacobian

    for name in ("irb140", "panda"):
        model = load_robot(name)
        q = random_joints(model, 6, seed=2)
        frames, jac = geometric_jacobian(model, q)
        h = 1e-6
        for i in range(model.n_joints):
            dq = np.zeros(model.n_joints)
            dq[i] = h
            fp, fm = forward(model, q + dq), forward(model, q - dq)
            np.testing.assert_allclose(jac[:, :3, i], (fp[:, :3, 3] - fm[:, :3, 3]) / (2 * h), atol=1e-8)
            dr = (fp[:, :3, :3] - fm[:, :3, :3]) / (2 * h) @ frames[:, :3, :3].transpose(0, 2, 1)
            omega = np.stack([dr[:, 2, 1], dr[:, 0, 2], dr[:, 1, 0]], axis=1)
            np.testing.assert_allclose(jac[:, 3:, i], omega, atol=1e-8)


def test_the_fast_cross_product_is_numpys_bit_for_bit():
    """The cross products (``cross``: the Jacobians, written into a column, and the tracking IK) are ``np.cross``'s, the
    same floating-point operations, so no result moves by even one rounding."""
    from graphcal.robot.kinematics import cross

    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(500, 3)), rng.normal(size=(500, 3)) * 1e3
    out = np.zeros((500, 3, 2))
    cross(a, b, out[:, :, 1])
    assert np.array_equal(out[:, :, 1], np.cross(a, b))
    assert not out[:, :, 0].any()
    stacked, one = rng.normal(size=(7, 6, 3)), rng.normal(size=(7, 1, 3))  # broadcast, as the tracking IK has it
    assert np.array_equal(cross(stacked, one), np.cross(stacked, one))
    assert np.array_equal(cross(a[0], b[0]), np.cross(a[0], b[0]))


@pytest.mark.parametrize("spec,tip", [("irb140", None), ("ur5e", None), ("panda", None),
                                      ("tests/data/mukca/urdf/panda.urdf", "ball_link")])
def test_tool_points_and_axes_are_one_walk_of_the_two_functions_bit_for_bit(spec, tip):
    from dataclasses import replace

    from graphcal.robot.kinematics import link_frames, tool_points_and_axes

    model = load_robot(spec, tip=tip)
    model = replace(model, tool=(0.01, -0.02, 0.15))  # a tool beyond the flange moves the point, not the axis
    q = np.random.default_rng(4).uniform(model.lower, model.upper, (200, model.n_joints))
    point, axis = tool_points_and_axes(model, q)
    assert np.array_equal(point, tool_positions(model, q))
    assert np.array_equal(axis, link_frames(model, q)[:, -1, :3, 2])


def test_row_norms_are_numpys_bit_for_bit():
    from graphcal.robot.kinematics import row_norms

    rng = np.random.default_rng(6)
    for shape in [(20000, 3), (40, 7, 3), (3,)]:
        v = rng.standard_normal(shape) * 10.0 ** rng.uniform(-9, 3, shape[:-1] + (1,))
        assert np.array_equal(row_norms(v), np.linalg.norm(v, axis=-1))


@pytest.mark.parametrize("robot", ["irb140", "iiwa14", "gen3lite.urdf"])
def test_a_pose_alone_and_in_a_large_batch_has_the_same_frames_to_the_bit(robot):
    """The walk of the chain broadcasts a joint's cosine and sine over a few rows and repeats them over many, takes a
    URDF joint's principal axis as its frame's column and a constant angle's cosine and sine once, and walks one row in
    Python floats: the same floating-point products either way, so a tracking IK step (one row) and a pool
    (thousands) agree bit for bit, frames, tool points and joint Jacobians."""
    from pathlib import Path

    from graphcal.robot.kinematics import link_frames, tool_points_and_axes

    urdf = Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / robot
    model = load_robot(urdf, tip="ball_link") if robot.endswith(".urdf") else load_robot(robot)
    q = random_joints(model, 300, seed=7)
    def walks(rows):
        jac = jacobians(model, rows, ())
        return (link_frames(model, rows), tool_positions(model, rows), *tool_points_and_axes(model, rows),
                jac.position, jac.joints)

    many = walks(q)
    for k in (0, 150, 299):
        for a, b in zip(many, walks(q[k:k + 1]), strict=True):
            assert np.array_equal(a[k], b[0])


@pytest.mark.parametrize("robot", ["irb140", "iiwa14", "gen3lite.urdf"])
def test_the_trackers_tool_kinematics_of_one_row_are_a_batchs_row_to_the_bit(robot):
    """The tracking IK's tool point, tool axis and their joint Jacobians of one row (its crosses taken in floats)
    equal the row of a batch of 50, bit for bit."""
    from pathlib import Path

    from graphcal.program.tracking import _tool_kinematics

    urdf = Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / robot
    model = load_robot(urdf, tip="ball_link") if robot.endswith(".urdf") else load_robot(robot)
    q = random_joints(model, 50, seed=3)
    many = _tool_kinematics(model, q)
    for k in (0, 49):
        for a, b in zip(many, _tool_kinematics(model, q[k:k + 1]), strict=True):
            assert np.array_equal(a[k], b[0])
