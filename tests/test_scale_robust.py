"""Several fixtures, measured distances, unknown rod, the thesis's interpolation, robust solving."""

from __future__ import annotations

import dataclasses
import json

import gtsam
import numpy as np
import pytest
from gtsam.utils.numerical_derivative import numericalDerivative11

from factors.distance import component_prior_factor, distance_factor
from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.scale import compare_methods
from graphcal.estimation.solve import solve
from graphcal.robot.kinematics import tool_positions
from graphcal.simulation.shadow import SimulationSpec, simulate


def test_distance_factor_jacobians():
    """Points x[1:4] and x[5:8] of one Vector variable (the state's fixture centres)."""
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 1e-5)
    f = distance_factor(7, 1, 5, 9, 0.9, noise)
    a, b = np.array([0.4, 0.5, 0.1]), np.array([0.3, -0.4, 0.2])
    x = np.concatenate([[0.3], a, [-1.0], b, [2.0]])

    def err(z):
        v = gtsam.Values()
        v.insert(7, z)
        return f.unwhitenedError(v)

    v = gtsam.Values()
    v.insert(7, x)
    jac, _ = f.linearize(v).jacobian()
    np.testing.assert_allclose(jac * 1e-5, numericalDerivative11(err, x, 1e-7), atol=1e-8)
    assert err(x)[0] == pytest.approx(np.linalg.norm(a - b) - 0.9)
    assert np.all(jac[0, [0, 4, 8]] == 0.0)


def test_component_prior_factor_jacobian():
    f = component_prior_factor(7, 2, 4, 1.5, gtsam.noiseModel.Isotropic.Sigma(1, 1.0))
    x = np.array([0.1, 0.2, 1.7, -3.0])

    def err(z):
        v = gtsam.Values()
        v.insert(7, z)
        return f.unwhitenedError(v)

    v = gtsam.Values()
    v.insert(7, x)
    np.testing.assert_allclose(f.linearize(v).jacobian()[0], numericalDerivative11(err, x, 1e-7), atol=1e-9)
    assert err(x)[0] == pytest.approx(0.2)


@pytest.fixture(scope="module")
def two_fixture_irb6640(tmp_path_factory):
    sim = simulate(SimulationSpec(
        robot="irb6640", n_poses=1200, noise=2e-5, seed=64,
        fixtures=((1.4, 0.5, 0.45), (1.4, -0.5, 0.45)), rod_length_known=False, distance_sigma=1e-5,
    ))
    return sim, load_dataset(sim.write(tmp_path_factory.mktemp("two") / "irb6640"))


def test_two_fixtures_measured_distance_unknown_rod(two_fixture_irb6640):
    sim, ds = two_fixture_irb6640
    assert ds.fixture_ids == (0, 1) and len(ds.fixture_distances) == 1
    table = compare_methods(ds, sim.true, sim.rod_length)
    graph_err = abs(table.loc["graph (distance factor)", "rod_error_um"])
    interp_err = abs(table.loc["interpolation (thesis 3.4)", "rod_error_um"])
    print("\n" + table.to_string())
    assert graph_err < 50.0
    assert graph_err < interp_err
    result = solve(ds)
    assert result.layout.rod_free and result.rod_length_std < 50e-6
    for fid in (0, 1):
        assert np.max(np.abs(result.fixture_centre(fid) - sim.fixtures[fid])) < 5 * result.fixture_stddev(fid).max()
    assert "fixture distance(s)" in result.report()


def test_link_prior_fixes_scale(tmp_path):
    sim = simulate(SimulationSpec(n_poses=500, seed=21, rod_length_known=False))
    ds = load_dataset(sim.write(tmp_path / "lp"))
    a2 = sim.true.value("a2")
    result = solve(ds, SolveOptions(priors=(("a2", a2, 1e-6),)))
    assert result.converged
    assert abs(result.rod_length - sim.rod_length) < 5 * result.rod_length_std
    assert "the prior on a2" in result.report()


def test_nothing_fixes_scale_is_a_clear_error(tmp_path, capsys):
    sim = simulate(SimulationSpec(n_poses=100, seed=2, rod_length_known=False))
    path = sim.write(tmp_path / "noscale")
    out = tmp_path / "r.json"
    assert main(["solve", str(path), "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nothing fixes the scale" in err
    for way in ("(1) measure the rod", "(2) measure the distance", "(3) give a known link length", "--prior a2="):
        assert way in err
    with pytest.raises(GraphcalError) as raised:  # the library names its parameter, not the flag
        solve(load_dataset(path))
    assert "priors a2=VALUE:SIGMA" in str(raised.value) and "--prior" not in str(raised.value)
    assert not out.exists()


def _with_gross_errors(sim, fraction=0.02, sigma=3e-3, seed=0):
    rng = np.random.default_rng(seed)
    n = sim.q_measured.shape[0]
    bad = rng.choice(n, int(round(fraction * n)), replace=False)
    q = sim.q_measured.copy()
    q[bad] += rng.normal(0.0, sigma, (bad.size, q.shape[1]))
    return dataclasses.replace(sim, q_measured=q), bad


def _position_error(model, sim, seed=9):
    q = sim.q_true + np.random.default_rng(seed).normal(0, 0.05, sim.q_true.shape)
    return float(np.sqrt(np.mean(np.sum((tool_positions(model, q) - tool_positions(sim.true, q)) ** 2, axis=1))))


@pytest.mark.parametrize("seed", [300, 303])
def test_robust_default_resists_gross_errors(tmp_path, seed):
    sim = simulate(SimulationSpec(n_poses=500, seed=seed))
    bad_sim, bad = _with_gross_errors(sim, seed=seed)
    ds = load_dataset(bad_sim.write(tmp_path / "bad"))
    robust = solve(ds)
    plain = solve(ds, SolveOptions(robust="none"))
    clean = solve(ds.subset(~np.isin(np.arange(ds.n_poses), bad)), SolveOptions(robust="none"))
    e_robust, e_plain, e_clean = (_position_error(r.identified, sim) for r in (robust, plain, clean))
    print(f"\nseed {seed}: tool-position rms robust {e_robust * 1e6:.1f} um, plain LS {e_plain * 1e6:.1f} um, "
          f"clean {e_clean * 1e6:.1f} um")
    assert e_robust <= 1.5 * e_clean
    # the bad rows that visibly break the sphere (> 5 sigma in truth) are all listed
    p_true = tool_positions(sim.true, bad_sim.q_measured[bad])
    centre = np.asarray(sim.fixtures[0])
    visible = np.abs(np.linalg.norm(p_true - centre, axis=1) - sim.rod_length) > 5 * robust.sigmas[bad]
    listed = set(robust.outliers["row"].tolist())
    assert {int(r) for r in ds.rows[bad][visible]} <= listed
    assert len(listed - {int(r) for r in ds.rows[bad]}) <= 3  # few false alarms among 490 good poses


def test_robust_changes_clean_fit_by_less_than_a_tenth_std(tmp_path):
    for seed in (500, 501, 502):
        sim = simulate(SimulationSpec(n_poses=400, seed=seed))
        ds = load_dataset(sim.write(tmp_path / f"c{seed}"))
        robust, plain = solve(ds), solve(ds, SolveOptions(robust="none"))
        assert np.max(np.abs(robust.estimates - plain.estimates) / plain.stddev) < 0.1


def test_outliers_listed_and_refit_excludes_them(tmp_path, capsys):
    sim = simulate(SimulationSpec(n_poses=300, seed=77))
    bad_sim, bad = _with_gross_errors(sim, fraction=0.03, sigma=5e-3, seed=4)
    path = bad_sim.write(tmp_path / "bad")
    out = tmp_path / "r.json"
    assert main(["solve", str(path), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    data = json.loads(out.read_text())
    rows = [o["row"] for o in data["outliers"]]
    assert data["n_outliers"] == len(rows) >= 5
    assert all(f"row {r:>6}" in text for r in rows)
    assert len(set(rows) & {int(r) for r in bad + 1}) >= len(rows) - 1  # nearly all listed rows are bad ones
    out2 = tmp_path / "r2.json"
    assert main(["solve", str(path), "--exclude-outliers", "--json", str(out2)]) == 0
    text2 = capsys.readouterr().out
    data2 = json.loads(out2.read_text())
    assert sorted(data2["excluded_rows"]) == sorted(rows)
    assert data2["n_poses"] == 300 - len(rows)
    assert "[[Refit]] excluding" in text2
    assert any(line.startswith("    excluded rows") and line.endswith(f"= {len(rows)}: " + ", ".join(map(str,
                                                                                                         sorted(rows))))
               for line in text2.splitlines())


def test_exclude_unknown_row_is_an_error(capsys):
    assert main(["solve", "irb140_table52", "--exclude-rows", "5,9999"]) == 2
    assert "no such row" in capsys.readouterr().err
