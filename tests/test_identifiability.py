"""Identifiability from data: thesis Table 3.1, Tables 3.2-3.8, observability indices."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.estimation.identifiability import analyse, observability
from graphcal.robot.model import THESIS_FIXED
from graphcal.studies.identifiability import dataset_identifiability
from graphcal.studies.sensitivity import sensitivity


@pytest.fixture(scope="module")
def bundled():
    return load_dataset("irb140_table52")


def test_table_3_1_eight_non_identifiable(bundled):
    ident = dataset_identifiability(bundled)
    assert ident.n_params == 29  # 24 DH, Hayati's beta2 (joints 2-3 parallel), fixture x y z, rod length
    assert len(ident.non_identifiable) == 8
    assert {"alpha6", "d1", "theta1", "rod_length"} <= set(ident.non_identifiable)
    assert set(ident.non_identifiable) == set(THESIS_FIXED) | {"rod_length"}
    assert ident.mark("alpha6") == "0" and ident.mark("theta6") == "n"  # as thesis Table 3.1 marks them
    assert "numerically zero Jacobian column" in ident.reasons["theta6"]
    assert ident.rank_svd == ident.rank_qr == 21 == ident.n_params - 8  # 29 - 8: theta6's round-off is no rank
    assert ident.suggested_fixed == ident.non_identifiable
    assert "d1 ~ fixture0_z" in ident.reasons["d1"]
    assert ident.dependencies["d3"].keys() == {"d3", "d2"}
    assert {"a2", "d4"} <= set(ident.dependencies["rod_length"])  # the global scale chain
    table = ident.table_3_1(6)
    assert table[1] == ["1", "-", "-", "n", "n", "n", "-", "-", "-"]
    assert table[6][:5] == ["6", "-", "0", "-", "n"]  # thesis Table 3.1, link 6


def test_thesis_fixed_set_with_known_rod_is_full_rank(bundled):
    free = [n for n in bundled.robot.dh_names if n not in THESIS_FIXED] + ["fixture0_x", "fixture0_y", "fixture0_z"]
    ident = dataset_identifiability(bundled, parameters=free)
    assert ident.full_rank and ident.n_params == 20 and ident.non_identifiable == ()
    assert "full rank            = yes" in ident.report()


def test_sensitivity_d1_matches_table_3_2(bundled):
    s = sensitivity(bundled, "d1")
    affected = sorted(n for n, m in s.marks.items() if m == "a")
    assert affected == ["fixture0_z"]
    assert s.marks["d1"] == "e" and s.marks["theta1"] == "f"
    assert s.moved["fixture0_z"] == pytest.approx(0.01, abs=1e-7)  # the fixture rises with d1


def test_sensitivity_rod_length_matches_table_3_8_pattern(bundled):
    s = sensitivity(bundled, "rod_length")
    affected = {n for n, m in s.marks.items() if m == "a"}
    assert {"a1", "a2", "d4", "d6", "fixture0_x", "fixture0_z"} <= affected
    assert not affected & {"alpha1", "alpha2", "alpha3", "theta2", "theta3", "theta4"}


def test_sensitivity_d3_only_moves_d2(bundled):
    s = sensitivity(bundled, "d3")
    assert sorted(n for n, m in s.marks.items() if m == "a") == ["d2"]


def _affected(s):
    return {n: s.moved[n] for n, m in s.marks.items() if m == "a"}


def test_sensitivity_tables_3_4_to_3_7_are_the_exact_compensations(bundled):
    """Tables 3.4-3.7 from the geometry (see notebooks/identifiability.ipynb for the derivation).

    The ball lies on joint 6's axis, d6 = 65 mm beyond joint 5's frame, so a d5 error of 10 mm is taken up
    exactly by alpha5 and d6 (not, as the thesis's Table 3.4 has it, 50-200 um by nearly everything), a theta5
    error to first order by a5 alone (Table 3.6: the thesis again marks most), a theta1 error by the fixture's
    y (its x moves by x (1 - cos 0.01) = 23 um, under the 50 um threshold) and a theta6 error by nothing.
    """
    d6, delta = 0.065, 0.01
    d5 = _affected(sensitivity(bundled, "d5"))
    assert d5.keys() == {"alpha5", "d6"}
    assert d5["alpha5"] == pytest.approx(math.atan(delta / d6), abs=1e-6)  # +152.6 mrad
    assert d5["d6"] == pytest.approx(math.hypot(d6, delta) - d6, abs=1e-7)  # +765 um
    theta5 = _affected(sensitivity(bundled, "theta5"))
    assert theta5.keys() == {"a5"} and theta5["a5"] == pytest.approx(-d6 * delta, abs=5e-6)  # -650 um
    x, y, _ = bundled.fixtures[0].centre
    theta1 = sensitivity(bundled, "theta1")
    assert _affected(theta1).keys() == {"fixture0_y"}
    assert abs(theta1.moved["fixture0_y"]) == pytest.approx(math.hypot(x, y) * math.sin(delta), rel=0.01)
    assert abs(theta1.moved["fixture0_x"]) < 50e-6
    assert _affected(sensitivity(bundled, "theta6")) == {}  # Table 3.7: nothing


def test_observability_indices_by_hand():
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(50, 4)) @ np.diag([3.0, 1.0, 0.5, 0.1])
    ident = analyse(jac, ("a", "b", "c", "d"), threshold_length=1e9, threshold_angle=1e9)
    scaled = jac / np.linalg.norm(jac, axis=0)
    s = np.linalg.svd(scaled, compute_uv=False)
    o = ident.observability
    assert o.o1 == pytest.approx(np.prod(s) ** (1 / 4) / np.sqrt(50))
    assert o.o2 == pytest.approx(s[-1] / s[0])
    assert o.o3 == pytest.approx(s[-1])
    assert o.o4 == pytest.approx(s[-1] ** 2 / s[0])
    assert o.condition_number == pytest.approx(s[0] / s[-1])
    direct = observability([2.0, 1.0, 0.5], 9)
    assert direct.o1 == pytest.approx(1.0 / 3.0) and direct.o4 == pytest.approx(0.125)
    assert direct.verdict.startswith("good")
    assert observability([700.0, 1.0], 4).verdict.startswith("unusable")


def test_zero_column_and_dependent_pair_detected():
    rng = np.random.default_rng(2)
    base = rng.normal(size=(30, 3))
    jac = np.column_stack([base, base[:, 0] * 2.0, np.zeros(30)])
    ident = analyse(jac, ("x", "y", "z", "w", "v"), threshold_length=1e9, threshold_angle=1e9)
    assert ident.rank_svd == 3 and ident.rank_qr == 3
    assert set(ident.non_identifiable) == {"w", "v"}
    assert ident.mark("v") == "0"
    assert ident.dependencies["w"] == pytest.approx({"w": 1.0, "x": -1.0})


def test_cli_identifiability_json(tmp_path, capsys):
    out = tmp_path / "ident.json"
    assert main(["identifiability", "irb140_table52", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "[[Table 3.1]]" in text
    data = json.loads(out.read_text())
    for key in ("rank", "n_params", "non_identifiable", "groups", "condition_number", "observability"):
        assert key in data
    assert data["rank"] == 21 and data["n_params"] == 29
    assert set(data["observability"]) >= {"O1", "O2", "O3", "O4"}
    assert ["d1", "fixture0_z"] in data["groups"]


def test_cli_identifiability_bad_input(capsys):
    assert main(["identifiability", "irb140_table52", "--free", "a1,zz9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "zz9" in err


def test_rank_from_chunked_r_matches_the_svd_of_the_whole_jacobian(monkeypatch):
    """analyse_rank factors the scaled Jacobian chunk by chunk; singular values and null groups are the SVD's."""
    import graphcal.estimation.rank as rank_module
    from graphcal.estimation.rank import analyse_rank

    rng = np.random.default_rng(2)
    jac = rng.normal(size=(50, 6)) * np.array([1e3, 1.0, 1e-2, 5.0, 1.0, 1.0])
    jac[:, 5] = 2.0 * jac[:, 1] - 0.5 * jac[:, 3]  # one tied group: b, d, f
    names = ("a", "b", "c", "d", "e", "f")
    monkeypatch.setattr(rank_module, "QR_CHUNK", 7)
    got = analyse_rank(jac, names)
    scaled = jac / np.linalg.norm(jac, axis=0)
    np.testing.assert_allclose(got.singular_values[:5], np.linalg.svd(scaled, compute_uv=False)[:5], rtol=1e-12)
    assert got.rank == 5
    assert got.groups == (("b", "d", "f"),)


def test_identifiability_of_a_simulated_sphere_has_the_thesis_rank(tmp_path, capsys):
    """A simulated IRB 140 sphere, every parameter free: rank 21 of 29 (beta2 counts) and the thesis's 8."""
    assert main(["simulate", str(tmp_path / "s"), "--robot", "irb140", "--poses", "300", "--seed", "2"]) == 0
    capsys.readouterr()
    assert main(["identifiability", str(tmp_path / "s"), "--free", "all"]) == 0
    out = capsys.readouterr().out
    assert "rank (SVD)           = 21 of 29" in out and "rank (pivoted QR)    = 21 of 29" in out
    assert "non-identifiable     = 8: alpha6, d1, d3, d5, theta1, theta5, theta6, rod_length" in out
    assert "       6    -        0    -        n" in out  # Table 3.1's link 6: alpha6 zero, theta6 n
