"""Shared test helpers: small datasets written to tmp_path."""

from __future__ import annotations

from pathlib import Path

import pytest

from graphcal.simulation.shadow import SimulationSpec, simulate


@pytest.fixture(scope="session")
def small_sim():
    """A 60-pose IRB140 simulation with random errors, 100 urad noise."""
    return simulate(SimulationSpec(robot="irb140", n_poses=60, seed=7))


@pytest.fixture()
def dataset_dir(tmp_path: Path, small_sim) -> Path:
    """A fresh, valid dataset directory to break in tests."""
    return small_sim.write(tmp_path / "ds")
