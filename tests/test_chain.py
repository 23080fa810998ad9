"""The chain interface (graphcal/robot/chain.py): DH, MDH, Hayati and URDF chains give their parameters, their
elementary motions and their capabilities through one interface, and the rest of graphcal asks it."""

from __future__ import annotations

import copy
import math
import pickle
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from graphcal import load_robot
from graphcal.data.export import changes_table, model_from_block
from graphcal.robot.chain import DHChain, URDFChain
from graphcal.robot.kinematics import forward
from graphcal.robot.model import TOOL_NAMES

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "tests" / "data" / "mukca" / "urdf"


def _hayati() -> object:
    """The IRB 140 with Hayati rotations on joints 2 and 3 (the thesis's parallel axes)."""
    model = load_robot("irb140")
    return replace(model, has_beta=(False, True, True, False, False, False),
                   beta=(0.0, 2e-3, -1e-3, 0.0, 0.0, 0.0))


def _mixed() -> object:
    """The IRB 140 with joints 2 and 5 in modified DH."""
    model = load_robot("irb140")
    return replace(model, convention=("dh", "mdh", "dh", "dh", "mdh", "dh"))


MODELS = {
    "dh": lambda: load_robot("irb140"),
    "mdh": lambda: load_robot("panda"),
    "mixed": _mixed,
    "hayati": _hayati,
    "urdf": lambda: load_robot(URDF / "iiwa14.urdf", tip="ball_link"),
    "urdf-panda": lambda: load_robot(URDF / "panda.urdf", tip="ball_link"),
}


def _elementary(kind: str, axis, value: float) -> np.ndarray:
    """The 4x4 matrix of one motion: rotation about (Rodrigues) or translation along a local axis or unit vector."""
    unit = np.eye(3)[axis] if isinstance(axis, int) else np.asarray(axis, dtype=float)
    out = np.eye(4)
    if kind == "trans":
        out[:3, 3] = value * unit
        return out
    skew = np.array([[0.0, -unit[2], unit[1]], [unit[2], 0.0, -unit[0]], [-unit[1], unit[0], 0.0]])
    out[:3, :3] = np.eye(3) + math.sin(value) * skew + (1 - math.cos(value)) * skew @ skew
    return out


def _composed(model, q: np.ndarray) -> np.ndarray:
    """The tool frame of one pose from the chain's motions, one 4x4 product at a time."""
    frame = np.eye(4)
    for i, steps in enumerate(model.chain.motions):
        assert sum(step.joint for step in steps) == 1, f"joint {i + 1} has not exactly one motion of its own"
        for step in steps:
            frame = frame @ _elementary(step.kind, step.axis, step.value + (q[i] if step.joint else 0.0))
    frame = frame @ _elementary("trans", 0, model.tool[0]) @ _elementary("trans", 1, model.tool[1]) \
        @ _elementary("trans", 2, model.tool[2])
    roll, pitch, yaw = model.chain.tip_rpy
    return frame @ _elementary("rot", 2, yaw) @ _elementary("rot", 1, pitch) @ _elementary("rot", 0, roll)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_chains_motions_compose_to_the_forward_kinematics(name):
    model = MODELS[name]()
    rng = np.random.default_rng(3)
    q = rng.uniform(np.maximum(model.lower, -2.0), np.minimum(model.upper, 2.0), (12, model.n_joints))
    frames = forward(model, q)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(_composed(model, q[k]), frames[k], atol=1e-12)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_parameter_is_one_named_motion_or_the_tool(name):
    model = MODELS[name]()
    named = [step.name for steps in model.chain.motions for step in steps if step.name is not None]
    # a DH joint's own rotation carries theta_i; a URDF joint's carries no parameter
    assert len(named) == len(set(named))
    assert set(named) | set(TOOL_NAMES) == set(model.parameter_names)
    for steps in model.chain.motions:
        for step in steps:
            if step.name is not None:
                assert step.value == model.value(step.name)
    rows = [n for row in model.chain.joint_rows for n in row]
    assert set(rows) == set(model.joint_parameter_names)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_a_model_block_reads_back_to_the_same_chain(name):
    nominal = MODELS[name]()
    errors = {n: 1e-4 * ((k % 7) - 3) for k, n in enumerate(nominal.parameter_names)}
    moved = nominal.with_errors(errors)
    again = model_from_block(nominal, moved.model_block(), "test: 'model'")
    assert again == moved
    assert again.parameters() == moved.parameters()


def test_the_capabilities_are_the_chains():
    dh, urdf = load_robot("irb140"), MODELS["urdf"]()
    assert isinstance(dh.chain, DHChain) and isinstance(urdf.chain, URDFChain)
    assert (dh.chain.kind, urdf.chain.kind) == ("dh", "urdf")
    assert dh.chain.plans_programs and dh.chain.dh_table and not dh.chain.redundant
    assert not urdf.chain.plans_programs and not urdf.chain.dh_table and urdf.chain.redundant
    assert urdf.chain.fixed_from_data and not dh.chain.fixed_from_data
    assert not replace(urdf, fixed_default=("tool_x",)).chain.fixed_from_data
    assert urdf.chain.urdf_source is not None and dh.chain.urdf_source is None
    assert dh.is_urdf is False and urdf.is_urdf is True
    assert urdf.prismatic == (False,) * urdf.n_joints and dh.chain.local_axes == ((0.0, 0.0, 1.0),) * 6


def test_a_beta_only_the_calibrated_model_declares_is_zero_in_the_nominal_column():
    nominal = load_robot("irb140")
    calibrated = replace(nominal, has_beta=(False, True, False, False, False, False),
                         beta=(0.0, 1e-3, 0.0, 0.0, 0.0, 0.0))
    text = changes_table(nominal, calibrated)
    (row,) = [line for line in text.splitlines() if line.startswith("beta2 ")]
    assert row.split()[1:5] == ["deg", "0.000000", f"{math.degrees(1e-3):.6f}", "+1.000"]
    names = [line.split()[0] for line in text.splitlines() if not line.startswith("#")][1:]
    assert names[:9] == ["a1", "alpha1", "d1", "theta1", "a2", "alpha2", "d2", "theta2", "beta2"]


def test_model_kind_is_asked_of_the_chain_not_branched_on():
    sources = list((ROOT / "graphcal").rglob("*.py"))
    uses = [f"{p.relative_to(ROOT)}:{i + 1}" for p in sources
            for i, line in enumerate(p.read_text().splitlines()) if "is_urdf" in line]
    assert len(uses) <= 3, uses
    # the elementary motions of a DH joint are declared once, in the chain module
    declared = [p.relative_to(ROOT).as_posix() for p in sources
                if re.search(r"\(\"rot\", \"theta\", 2\)", p.read_text())]
    assert declared == ["graphcal/robot/chain.py"]


def test_a_copied_or_pickled_model_has_its_own_chain():
    model = load_robot("irb140")
    assert model.chain.motions  # cached on the original
    for other in (copy.copy(model), copy.deepcopy(model), pickle.loads(pickle.dumps(model))):
        assert other == model and other.chain.model is other
    assert len(pickle.dumps(model)) == len(pickle.dumps(load_robot("irb140")))
