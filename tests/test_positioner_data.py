"""The dataset contract's positioner part: ``[positioner]`` in experiment.toml, ``e1, e2`` in poses.csv."""

from __future__ import annotations

import numpy as np
import pytest

from graphcal.data.dataset import load_dataset
from graphcal.data.write import poses_columns
from graphcal.simulation.shadow import SimulationSpec, simulate
from tests.helpers import one_line_error, set_cell


@pytest.fixture(scope="module")
def positioner_dir(tmp_path_factory):
    sim = simulate(SimulationSpec(robot="irb6640", n_poses=48, noise=1e-5, seed=5, positioner="positioner2",
                                  positioner_noise=1e-5))
    return sim, sim.write(tmp_path_factory.mktemp("pos") / "ds")


def test_old_datasets_load_unchanged():
    ds = load_dataset("irb140_table52")
    assert ds.positioner is None and ds.e is None and ds.positioner_fixtures == ()
    assert not ds.on_positioner.any()
    assert poses_columns(ds) == [f"q{i}" for i in range(1, 7)] + list(ds.extra_text)


def test_positioner_dataset_round_trips(positioner_dir):
    sim, path = positioner_dir
    header = (path / "poses.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == [f"q{i}" for i in range(1, 7)] + ["e1", "e2"]
    assert '[positioner]\nmodel = "positioner2"' in (path / "experiment.toml").read_text()
    ds = load_dataset(path)
    assert ds.positioner.name == "positioner2" and ds.positioner_fixtures == (0,)
    np.testing.assert_array_equal(ds.e, sim.e_measured)
    assert ds.on_positioner.all() and "e1" not in ds.extra_text
    sub = ds.subset(np.arange(ds.n_poses) % 2 == 0)
    np.testing.assert_array_equal(sub.e, sim.e_measured[::2])


def _copy(src, tmp_path):
    dst = tmp_path / "ds"
    dst.mkdir(parents=True)
    for f in ("experiment.toml", "poses.csv"):
        (dst / f).write_text((src / f).read_text())
    return dst


def test_bad_positioner_columns_are_one_line_errors(positioner_dir, tmp_path, capsys):
    _, src = positioner_dir
    d = _copy(src, tmp_path)
    set_cell(d / "poses.csv", 3, "e1", "tilt")
    one_line_error(capsys, ["info", d], "poses.csv", "row 3", "e1")
    set_cell(d / "poses.csv", 3, "e1", "30.0")  # degrees
    one_line_error(capsys, ["info", d], "row 3", "e1", "outside positioner joint e1's limits", "degrees")
    set_cell(d / "poses.csv", 3, "e1", "nan")
    one_line_error(capsys, ["info", d], "row 3", "e1")

    d = _copy(src, tmp_path / "b")
    lines = (d / "poses.csv").read_text().splitlines()
    header = lines[0].split(",")
    k = header.index("e2")
    cut = "\n".join(",".join(c for i, c in enumerate(line.split(",")) if i != k) for line in lines) + "\n"
    (d / "poses.csv").write_text(cut)
    one_line_error(capsys, ["info", d], "lacks positioner column(s) e2", "positioner2")

    d = _copy(src, tmp_path / "c")
    lines = (d / "poses.csv").read_text().splitlines()
    (d / "poses.csv").write_text("\n".join([lines[0] + ",e3"] + [ln + ",0.1" for ln in lines[1:]]) + "\n")
    one_line_error(capsys, ["info", d], "e3", "has only 2 joint(s)")

    d = _copy(src, tmp_path / "d")
    toml = (d / "experiment.toml").read_text()
    (d / "experiment.toml").write_text(toml.replace('[positioner]\nmodel = "positioner2"\n', ""))
    one_line_error(capsys, ["info", d], "positioner column(s) e1, e2", "no [positioner]")
    (d / "experiment.toml").write_text(toml.replace('model = "positioner2"', 'model = "turntable9"'))
    one_line_error(capsys, ["info", d], "[positioner] model", "unknown positioner 'turntable9'")
    (d / "experiment.toml").write_text(toml.replace('model = "positioner2"', 'model = "positioner2"\nfixtures = [4]'))
    one_line_error(capsys, ["info", d], "[positioner] fixtures", "fixture id 4 has no [[fixture]]")
    (d / "experiment.toml").write_text(toml.replace('model = "positioner2"', 'modle = "positioner2"'))
    one_line_error(capsys, ["info", d], "did you mean 'model'")
    (d / "experiment.toml").write_text(toml.replace('model = "positioner2"',
                                                    'model = "positioner2"\nplacement = [1300, 0, 150]'))
    one_line_error(capsys, ["info", d], "pos_x 1300 m", "in mm it would be 1.3 m")
    own = 'model = "positioner2"\nnoise_sigma = 1e-05'
    assert own in toml
    (d / "experiment.toml").write_text(toml.replace(own, 'model = "positioner2"\nnoise_sigma = 0.01'))
    one_line_error(capsys, ["info", d], "[positioner] noise_sigma", "joint noise")
    (d / "experiment.toml").write_text(toml.replace(own, 'model = "positioner2"\nnoise_sigma = [1e-4, 1e-4, 1e-4]'))
    one_line_error(capsys, ["info", d], "[positioner] noise_sigma has 3 entries")
    for bad, needle in (('fixed = "pos_ry"', "'fixed' must be a list of positioner parameter names"),
                        ('fixed = ["pos_ry", "pos_q9"]', "has no parameter 'pos_q9'")):
        (d / "experiment.toml").write_text(toml.replace(own, f"{own}\n{bad}"))
        one_line_error(capsys, ["info", d], "[positioner] ", needle)


def test_info_lists_the_positioner(positioner_dir, capsys):
    from graphcal.cli import main

    _, path = positioner_dir
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "positioner positioner2: 2 axes at [1.3000, 0.0000, 0.1500] m, carries fixture(s) 0" in out
    assert "  e1:   -28.65 ..    28.65" in out


def test_cli_simulate_writes_a_positioner_dataset_the_solve_recovers(tmp_path, capsys):
    import json

    from graphcal.cli import main
    from graphcal.estimation.solve import solve

    out = tmp_path / "sim"
    assert main(["simulate", str(out), "--robot", "irb6640", "--positioner", "positioner2", "--poses", "96",
                 "--noise", "0", "--station=-0.4,-1.5", "--station=0.4,-0.5", "--station", "0,0.5",
                 "--station", "0.3,1.5", "--gimbal", "0.12,0.02,0.08"]) == 0
    assert "carried by positioner2 to 4 stations" in capsys.readouterr().out
    truth = json.loads((out / "truth.json").read_text())["positioner"]
    assert truth["gimbal_local"] == [0.12, 0.02, 0.08] and len(truth["errors"]) == 8
    ds = load_dataset(out)
    assert sorted({tuple(r) for r in ds.e.tolist()}) == sorted(map(tuple, truth["stations"]))
    result = solve(ds)
    ident = result.positioner_identified
    worst = max(abs(ident.value(n) - truth["parameters"][n]) for n in result.layout.positioner)
    assert worst < 1e-6


def test_simulate_positioner_flags_are_one_line_errors(tmp_path, capsys):
    out = tmp_path / "x"
    one_line_error(capsys, ["simulate", out, "--station", "0,0"], "--station", "--positioner")
    one_line_error(capsys, ["simulate", out, "--robot", "irb6640", "--positioner", "positioner2", "--station", "3,0"],
                   "--station: station 1", "outside the limits")
    one_line_error(capsys, ["simulate", out, "--robot", "irb6640", "--positioner", "positioner2", "--station", "0"],
                   "--station", "2 reading(s)")
    one_line_error(capsys, ["simulate", out, "--robot", "irb6640", "--positioner", "nope"], "unknown positioner 'nope'")
    assert not out.exists()


def test_bundled_positioner_example_is_reproducible_and_small():
    from datasets.regenerate import BUNDLED
    from graphcal.data.dataset import bundled_datasets, resolve_dataset

    assert "irb6640_positioner" in bundled_datasets()
    path = resolve_dataset("irb6640_positioner")
    ds = load_dataset("irb6640_positioner")
    assert ds.n_poses <= 300 and ds.e.shape == (ds.n_poses, 2) and ds.positioner_noise == (1e-4, 1e-4)
    assert len({tuple(r) for r in np.round(ds.e, 2).tolist()}) == 12  # 12 stations, 100 urad noise on each reading
    assert simulate(BUNDLED["irb6640_positioner"]).poses_csv() == (path / "poses.csv").read_text()
