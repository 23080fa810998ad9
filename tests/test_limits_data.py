"""Joint readings beyond a robot file's limits: refused by default, widened to the data on request."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.robot.files import load_robot
from tests.helpers import one_line_error

GEN3LITE = Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "gen3lite.urdf"  # joint 6: +/- 2.09 rad


@pytest.fixture
def board(tmp_path) -> Path:
    """One board of Gen3 lite recordings in rad, joint 6 reading 2.74 rad on one pose (as the real robot does)."""
    model = load_robot(GEN3LITE, tip="ball_link")
    rng = np.random.default_rng(0)
    (tmp_path / "raw" / "b").mkdir(parents=True)
    for hole in (0, 1):
        q = rng.uniform(np.asarray(model.lower) * 0.5, np.asarray(model.upper) * 0.5, (6, model.n_joints))
        q[2, 5] = 2.74
        np.savetxt(tmp_path / "raw" / "b" / f"hole_{hole}.csv", q, delimiter=",")
    return tmp_path / "raw"


def _import(board: Path, out: Path, *more: str) -> list[str]:
    return ["import-sockets", str(board), str(out), "--robot", str(GEN3LITE), "--tip", "ball_link", *more]


def test_a_reading_beyond_a_urdf_limit_is_refused_without_a_degrees_hint(board, tmp_path, capsys):
    line = one_line_error(capsys, _import(board, tmp_path / "ds"), "hole_0.csv", "2.74 rad is outside joint 6",
                          "--limits data")
    assert "degrees;" not in line and "may be in degrees" not in line  # 2.74 is no angle in degrees here
    assert not (tmp_path / "ds").exists()


def test_limits_data_widens_them_to_the_readings_with_a_warning(board, tmp_path, capsys):
    assert main(_import(board, tmp_path / "ds", "--limits", "data")) == 0
    err = capsys.readouterr().err
    warned = [line for line in err.splitlines() if line.startswith("graphcal: warning:")]
    assert warned and all("joint 6 (joint_6)" in line and "by 0.65 rad (37.2 deg)" in line for line in warned), err
    with pytest.warns(UserWarning, match="joint 6 .* upper limit 2.09 rad by 0.65 rad"):
        ds = load_dataset(tmp_path / "ds")  # the dataset keeps the choice: [joints] limits = "data"
    assert ds.robot.upper[5] == pytest.approx(2.74) and ds.robot.lower[5] == pytest.approx(-2.09)
    assert ds.robot.upper[:5] == load_robot(GEN3LITE, tip="ball_link").upper[:5]  # the others as the file has them


def test_readings_in_degrees_still_get_the_degrees_hint(board, tmp_path, capsys):
    q = np.loadtxt(board / "b" / "hole_0.csv", delimiter=",")
    np.savetxt(board / "b" / "hole_0.csv", np.degrees(q), delimiter=",")
    one_line_error(capsys, _import(board, tmp_path / "ds", "--limits", "data"), "looks like degrees")
    assert not (tmp_path / "ds").exists()
