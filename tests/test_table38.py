"""Thesis Tables 3.4, 3.6 and 3.8 as geometry: the exact compensations, and a4, which a pure scale cannot move."""

from __future__ import annotations

import math

import pytest

from graphcal.data.dataset import load_dataset
from graphcal.simulation.shadow import SimulationSpec, simulate
from graphcal.studies.sensitivity import sensitivity


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    spec = SimulationSpec(robot="irb140", n_poses=300, noise=0.0, errors={}, seed=2)
    return load_dataset(simulate(spec).write(tmp_path_factory.mktemp("t38") / "ds"))


def test_a_rod_error_scales_every_length_and_cannot_move_the_zero_a4(dataset):
    s = sensitivity(dataset, "rod_length")
    scale = 0.01 / dataset.rod_length
    for name, nominal in (("a1", 0.070), ("a2", 0.360), ("d4", 0.380), ("d6", 0.065)):
        assert s.moved[name] == pytest.approx(nominal * scale, rel=1e-6), name
    assert abs(s.moved["a4"]) < 1e-9 and s.marks["a4"] == "-"  # the thesis marks it 'a'
    assert s.marks["d4"] == "a"


def test_d5_and_theta5_errors_are_taken_up_exactly_by_the_wrist(dataset):
    d5 = sensitivity(dataset, "d5")
    assert d5.moved["alpha5"] == pytest.approx(math.atan2(0.01, 0.065), rel=1e-6)
    assert d5.moved["d6"] == pytest.approx(math.hypot(0.065, 0.01) - 0.065, rel=1e-6)
    assert {n for n, m in d5.marks.items() if m == "a"} == {"alpha5", "d6"}
    theta5 = sensitivity(dataset, "theta5")
    assert theta5.moved["a5"] == pytest.approx(-0.065 * math.sin(0.01), rel=1e-6)
    assert {n for n, m in theta5.marks.items() if m == "a"} == {"a5"}
