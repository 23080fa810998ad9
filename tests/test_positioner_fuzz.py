"""Fuzzing the positioner's readers: a damaged positioner file or positioner dataset is read or refused with
one GraphcalError line, never anything else (the promise of tests/test_fuzz_readers.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from .test_fuzz_readers import _settings, changes_or_none, damaged, damages, read_or_refuse

POSITIONER = Path(__file__).resolve().parents[1] / "graphcal" / "robot" / "positioners" / "positioner2.toml"


@pytest.fixture(scope="module")
def positioner_dataset(tmp_path_factory) -> Path:
    from graphcal.simulation.shadow import SimulationSpec, simulate

    sim = simulate(SimulationSpec(robot="irb6640", n_poses=24, noise=1e-4, seed=9, positioner="positioner2",
                                  stations=((0.0, 0.0), (0.3, 1.0)), positioner_noise=1e-4))
    return sim.write(tmp_path_factory.mktemp("posds") / "ds")


def _use_positioner(path: Path) -> None:
    from graphcal.robot.positioner import load_positioner

    pos = load_positioner(path)
    pos.fixture_points(np.zeros((2, pos.n_joints)), (0.1, 0.0, 0.1), pos.parameter_names)


@_settings(250)
@given(damage_list=damages, changes=changes_or_none)
def test_fuzz_positioner_toml(tmp_path_factory, damage_list, changes):
    case = tmp_path_factory.mktemp("pos") / "positioner.toml"
    case.write_bytes(damaged(POSITIONER.read_bytes(), "toml", damage_list, changes))
    read_or_refuse(_use_positioner, case)


@_settings(250)
@given(which=st.sampled_from(["experiment.toml", "poses.csv"]), damage_list=damages, changes=changes_or_none)
def test_fuzz_positioner_dataset(tmp_path_factory, positioner_dataset, which, damage_list, changes):
    from graphcal.data.dataset import load_dataset

    case = tmp_path_factory.mktemp("posds") / "ds"
    shutil.copytree(positioner_dataset, case)
    fmt = "toml" if which.endswith(".toml") else "csv"
    (case / which).write_bytes(damaged((positioner_dataset / which).read_bytes(), fmt, damage_list, changes))
    read_or_refuse(load_dataset, case)


@pytest.fixture(scope="module")
def station_program_csv(tmp_path_factory) -> Path:
    """A program over two stations of positioner2 (graphcal program --positioner), as its CSV."""
    from graphcal.cli import main

    path = tmp_path_factory.mktemp("posprog") / "s.csv"
    assert main(["program", "--robot", "irb6640", "--positioner", "positioner2", "--station", "0,0",
                 "--station", "0.3,1", "--gimbal", "0.15,0,0.1", "--pattern", "spirals", "--spiral", "0,0,1",
                 "--spacing", "0.3", "--wrist", "one", "--csv", str(path)]) == 0
    return path


@_settings(250)
@given(damage_list=damages, changes=changes_or_none)
def test_fuzz_station_program_csv(tmp_path_factory, station_program_csv, damage_list, changes):
    from graphcal.program.stations import load_station_program

    case = tmp_path_factory.mktemp("posprog") / "s.csv"
    case.write_bytes(damaged(station_program_csv.read_bytes(), "csv", damage_list, changes))
    read_or_refuse(load_station_program, case)
