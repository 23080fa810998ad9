"""A solve that moves parameters far beyond any manufacturing error warns and names the likely cause."""

from __future__ import annotations

import re

from graphcal.cli import main
from graphcal.simulation.shadow import SimulationSpec, simulate


def _dataset(tmp_path, rod=None):
    path = simulate(SimulationSpec(n_poses=300, seed=3)).write(tmp_path / "ds")
    if rod is not None:
        toml = path / "experiment.toml"
        toml.write_text(re.sub(r"(?m)^rod_length = .*$", f"rod_length = {rod}", toml.read_text()))
    return path


def test_a_wrong_rod_length_is_named(tmp_path, capsys):
    """Recorded with a 0.245 m rod, declared as 0.5 m: the fit converges (a2 +316 mm, the fixture 0.47 m from
    its guess) and the warning says the rod is likely wrong, with the rod the data fit."""
    assert main(["solve", str(_dataset(tmp_path, rod=0.5)), "--json", str(tmp_path / "r.json")]) == 0
    out, err = capsys.readouterr()
    warning = [line for line in err.splitlines() if line.startswith("graphcal: warning:")]
    assert len(warning) == 1, err
    assert "moved far beyond any manufacturing error" in warning[0] and "a2 by +" in warning[0]
    assert "the declared rod length (0.5 m) is likely wrong" in warning[0]
    fitted = float(re.search(r"the data fit a rod of about ([0-9.]+) m", warning[0]).group(1))
    assert 0.245 < fitted < 0.5 * 0.6  # nearer the rod that was used than the one declared
    assert "WARNING" in out


def test_a_good_solve_does_not_warn(tmp_path, capsys):
    assert main(["solve", str(_dataset(tmp_path))]) == 0
    out, err = capsys.readouterr()
    assert "warning" not in err and "WARNING" not in out
