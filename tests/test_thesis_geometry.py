"""The thesis's simulation geometry: the tool its Table 4.2 implies, and Hayati's beta2 on the ABB arms.

Thesis Table 4.2's unknown-rod columns are its known-rod ones scaled; the
scale and the d6 column give the ball's distance from joint 5, so the tool
the study gives the IRB 140. Joints 2 and 3 of the IRB 140 and IRB 6640 are
parallel: the built-in files declare Hayati's beta2, held at nominal by
default, identifiable when freed.
"""

from __future__ import annotations

import pytest

from graphcal.errors import GraphcalError
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.robot.files import load_robot
from graphcal.robot.ik import spherical_wrist
from graphcal.robot.model import THESIS_FIXED, TOOL_NAMES, default_fixed
from graphcal.simulation.shadow import THESIS_TABLE_4_1, SimulationSpec, simulate
from graphcal.studies.identifiability import dataset_identifiability
from graphcal.studies.table42 import (
    SCALE_NOMINAL,
    THESIS_TABLE_4_2_PRINTED,
    THESIS_TOOL,
    thesis_ball_distance,
    thesis_table_4_2,
)


def test_the_thesis_table_4_2_scaling_puts_its_ball_266_mm_from_joint_5():
    # each length of the scale chain gives the same scale: the unknown-rod columns are the known-rod ones scaled
    for known, unknown, scale in ((0, 2, 3.10e-5), (1, 3, 6.42e-4)):
        for name, length in SCALE_NOMINAL.items():
            row = THESIS_TABLE_4_2_PRINTED[name]
            s = (length * 1e6 + row[unknown]) / (length * 1e6 + row[known]) - 1.0
            assert s == pytest.approx(scale, rel=0.01), name
    n1, n2 = thesis_ball_distance("N1"), thesis_ball_distance("N2")
    assert n1 == pytest.approx(0.26547, abs=2e-5) and n2 == pytest.approx(0.26558, abs=2e-5)
    d6 = load_robot("irb140").d[5]
    assert d6 == 0.065 and abs(d6 + THESIS_TOOL[2] - n1) < 3e-4 and abs(d6 + THESIS_TOOL[2] - n2) < 3e-4
    assert THESIS_TOOL[:2] == (0.0, 0.0)
    with pytest.raises(GraphcalError, match="'N1' or 'N2'"):
        thesis_ball_distance("N3")


def test_the_thesis_table_4_2_in_si():
    table = thesis_table_4_2()
    assert table.loc["a1", "N1 known"] == pytest.approx(137.02e-6)
    assert table.loc["theta4", "N2 unknown"] == pytest.approx(-795.57e-6)
    assert (table.loc[list(THESIS_FIXED)] == 0.0).all().all()  # the thesis's fixed rows print 0.00
    assert table.shape == (24, 4)


@pytest.mark.parametrize("name", ["irb140", "irb6640"])
def test_the_abb_arms_declare_beta2_held_at_nominal_by_default(name):
    model = load_robot(name)
    assert model.has_beta == (False, True, False, False, False, False) and model.beta[1] == 0.0
    assert "beta2" in model.parameter_names
    fixed = default_fixed(model)
    assert set(fixed) == set(THESIS_FIXED + TOOL_NAMES) | {"beta2"}
    assert spherical_wrist(model) == ""  # a zero beta: the closed-form IK still plans its programs
    assert model.is_standard_six_axis
    assert "Hayati" in model.source


def test_beta2_freed_is_recovered_from_noise_free_data():
    """A shadow IRB 140 whose joint 3 is tilted by beta2 = 0.4 mrad: freed, beta2 and the rest come back."""
    errors = dict(THESIS_TABLE_4_1, beta2=4e-4, alpha2=-2e-4, theta3=3e-4)
    sim = simulate(SimulationSpec(robot="irb140", n_poses=300, seed=4, errors=errors))
    dataset = sim.dataset(exact=True, path="noise-free")
    freed = solve(dataset, SolveOptions(free=("beta2",)))
    assert freed.converged, freed.message
    table = freed.table()
    free = [n for n in table.index if not table.loc[n, "fixed"] and n in dataset.robot.parameter_names]
    assert "beta2" in free and len(free) == 18  # the thesis's 17 and beta2
    worst = max(abs(table.loc[n, "deviation"] - errors.get(n, 0.0)) for n in free)
    assert worst < 1e-6  # m and rad
    assert abs(table.loc["beta2", "deviation"] - 4e-4) < 1e-7
    held = solve(dataset)  # the default holds beta2 at 0: the tilt is left in the residual
    assert held.table().loc["beta2", "fixed"]
    assert held.residual_rms > 50 * freed.residual_rms


def test_beta2_is_identifiable_on_one_sphere_of_the_irb6640():
    sim = simulate(SimulationSpec(robot="irb6640", n_poses=300, seed=3))
    ident = dataset_identifiability(sim.dataset(path="irb6640"))
    assert ident.n_params == 29 and ident.rank_svd == 21  # 24 DH + beta2 + fixture x y z + rod; the thesis's 8 not
    assert "beta2" in ident.identifiable
    assert set(ident.non_identifiable) == set(THESIS_FIXED) | {"rod_length"}


def test_the_thesis_sensitivity_tables_hold_beta2():
    """Tables 3.2-3.8 are the thesis's DH model: beta2, held by default, stays held (marked f), and the
    parameters a d1 error moves are the thesis's (only the fixture height), not beta2 and its partners."""
    from graphcal.data.dataset import load_dataset
    from graphcal.studies.sensitivity import sensitivity

    s = sensitivity(load_dataset("irb140_table52"), "d1")
    assert s.marks["beta2"] == "f"
    assert sorted(n for n, m in s.marks.items() if m == "a") == ["fixture0_z"]
