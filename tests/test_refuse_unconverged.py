"""export and compensate refuse a result whose solve did not converge (exit 2, one line naming why; --force
overrides), and say so when the result's generalisation check is not ok."""

from __future__ import annotations

import pytest

from graphcal import SimulationSpec, SolveOptions, load_dataset, simulate, solve
from graphcal.cli import main
from graphcal.program.options import ProgramOptions, SpiralOptions
from graphcal.program.passes import make_program

from .helpers import one_line_error


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("refuse")
    ds = load_dataset(simulate(SimulationSpec(n_poses=200, seed=3)).write(root / "ds"))
    stopped = solve(ds, SolveOptions(max_iterations=1))
    assert stopped.status == "max-iterations"
    stopped.write_json(root / "stopped.json")
    solve(ds).write_json(root / "good.json")
    poor_ds = load_dataset(simulate(SimulationSpec(n_poses=60, seed=3, errors={"a2": 2e-5}, noise=3e-4))
                           .write(root / "poor"))
    poor = solve(poor_ds)
    assert poor.converged and poor.generalisation.verdict == "poor"
    poor.write_json(root / "poor.json")
    program = make_program("irb140", (0.35, -0.3, 0.2), 0.25, ProgramOptions(spiral=SpiralOptions(spacing=0.08)))
    return root, program.write_csv(root / "p.csv")


def test_export_refuses_a_result_that_did_not_converge(results, capsys, tmp_path):
    root, _ = results
    out = tmp_path / "cal.urdf"
    one_line_error(capsys, ["export", root / "stopped.json", "--urdf", out],
                   "stopped.json", "did not converge (max-iterations", "--force")
    assert not out.exists()
    assert main(["export", str(root / "stopped.json"), "--urdf", str(out), "--force"]) == 0
    err = capsys.readouterr().err
    assert out.exists() and "graphcal: warning:" in err and "used anyway" in err


def test_compensate_refuses_a_result_that_did_not_converge(results, capsys, tmp_path):
    root, csv = results
    out = tmp_path / "comp.csv"
    one_line_error(capsys, ["compensate", csv, root / "stopped.json", out], "did not converge", "--force")
    assert not out.exists()
    assert main(["compensate", str(csv), str(root / "stopped.json"), str(out), "--force"]) == 0
    assert out.exists()


def test_export_and_compensate_print_a_verdict_that_is_not_ok(results, capsys, tmp_path):
    root, csv = results
    assert main(["export", str(root / "good.json"), "--toml", str(tmp_path / "good.toml")]) == 0
    assert "generalisation" not in capsys.readouterr().err
    assert main(["export", str(root / "poor.json"), "--toml", str(tmp_path / "poor.toml")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert any(line.startswith("graphcal: warning: ") and "generalisation poor: prediction:" in line
               for line in err), err
    assert main(["compensate", str(csv), str(root / "poor.json"), str(tmp_path / "c.csv")]) == 0
    assert "generalisation poor" in capsys.readouterr().err
