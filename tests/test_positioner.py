"""The external positioner: its file, its kinematics and their derivatives (against finite differences)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphcal.errors import ModelError
from graphcal.robot.positioner import (
    builtin_positioners,
    load_positioner,
    positioner_from_dict,
    positioner_from_toml_text,
)


def _perturbed():
    """The built-in positioner off nominal in every parameter, so no derivative is zero by symmetry."""
    pos = load_positioner("positioner2")
    rng = np.random.default_rng(3)
    return pos.with_parameters({n: v + rng.normal(0, 0.05) for n, v in pos.parameters.items()})


def test_builtin_positioner_places_the_gimbal_beside_the_irb6640():
    assert "positioner2" in builtin_positioners()
    pos = load_positioner("positioner2")
    assert pos.joint_columns == ("e1", "e2")
    centre = pos.fixture_points(np.zeros((1, 2)), [0.15, 0.0, 0.10]).centre[0]
    np.testing.assert_allclose(centre, [1.45, 0.0, 0.45], atol=1e-12)
    # e1 tilts about the robot's +y axis, e2 turns the table about the (tilted) vertical
    tilted = pos.fixture_points(np.array([[math.pi / 2, 0.0]]), [0.0, 0.0, 0.10]).centre[0]
    np.testing.assert_allclose(tilted, [1.30 + 0.30, 0.0, 0.15], atol=1e-12)
    turned = pos.fixture_points(np.array([[0.0, math.pi / 2]]), [0.15, 0.0, 0.10]).centre[0]
    np.testing.assert_allclose(turned, [1.30, 0.15, 0.45], atol=1e-12)


def test_fixture_point_derivatives_match_finite_differences():
    pos = _perturbed()
    rng = np.random.default_rng(4)
    e = rng.uniform(-1.2, 1.2, (7, 2))
    local = np.array([0.12, -0.07, 0.09])
    names = pos.parameter_names
    fp = pos.fixture_points(e, local, names)
    h = 1e-6
    for c, name in enumerate(names):
        up = pos.with_parameters({name: pos.value(name) + h}).fixture_points(e, local).centre
        down = pos.with_parameters({name: pos.value(name) - h}).fixture_points(e, local).centre
        np.testing.assert_allclose(fp.d_parameters[:, :, c], (up - down) / (2 * h), atol=1e-8, err_msg=name)
    for k in range(3):
        dl = np.zeros(3)
        dl[k] = h
        fd = (pos.fixture_points(e, local + dl).centre - pos.fixture_points(e, local - dl).centre) / (2 * h)
        np.testing.assert_allclose(fp.d_local[:, :, k], fd, atol=1e-8)
    for j in range(2):
        de = np.zeros(2)
        de[j] = h
        fd = (pos.fixture_points(e + de, local).centre - pos.fixture_points(e - de, local).centre) / (2 * h)
        np.testing.assert_allclose(fp.d_joints[:, :, j], fd, atol=1e-8)


def test_positioner_file_errors_are_one_line_model_errors():
    good = {"name": "p", "placement": [1, 0, 0], "joint": [{"limits_deg": [-90, 90]}],
            "fixed": ["pos_a1", "pos_alpha1", "pos_d1", "pos_theta1", "pos_z", "pos_rz"]}
    assert positioner_from_dict(good, "p.toml").n_joints == 1
    for bad, needle in (
        ({**good, "joint": []}, "one or two [[joint]]"),
        ({**good, "placement": [1, 0]}, "'placement' (m) must be [x, y, z]"),
        ({**good, "joint": [{"limits_deg": [90, -90]}]}, "must be below upper"),
        ({**good, "joint": [{}]}, "needs 'limits'"),
        ({**good, "fixed": ["pos_q1"]}, "no parameter 'pos_q1'"),
        ({k: v for k, v in good.items() if k != "fixed"}, "a one-axis positioner names its fixed set"),
        ({**good, "placement": [1300, 0, 150]}, "'placement' x 1300 m is not a plausible position"),
        ({**good, "joint": [{"d": 200, "limits_deg": [-90, 90]}]}, "joint 1 'd' 200 m"),
        ({**good, "joint": [{"a": 10**400, "limits_deg": [-90, 90]}]}, "an integer of 401 digits"),
    ):
        with pytest.raises(ModelError, match=None) as info:
            positioner_from_dict(bad, "p.toml")
        assert needle in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(ModelError, match="unknown positioner 'nope'"):
        load_positioner("nope")
    with pytest.raises(ModelError, match="an integer too long to read"):
        positioner_from_toml_text('name = "p"\nplacement = [' + "9" * 5000 + ', 0, 0]\n', "p.toml")
