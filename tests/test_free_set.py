"""The data-chosen fixed set of a URDF chain: exact dependencies, and parameters seen only below the noise.

panda.urdf's ball link (the MUKCa ball) sits 88 um off the joint-7 axis, so a few origin parameters of the
wrist are free (their columns are not exactly dependent) but seen only through that offset: their stds given
the others are of millimetres and tens of milliradians at any poses. The free set holds them at nominal,
each with its std as the reason, so that the rest is well conditioned."""

import re
from pathlib import Path

import numpy as np

from graphcal.estimation.free_set import below_noise
from graphcal.estimation.graph import data_fixed
from graphcal.estimation.options import SolveOptions
from graphcal.program.scatter import reachable_poses
from graphcal.robot.files import load_robot
from graphcal.robot.geometry import default_setup
from graphcal.simulation.program_run import simulate_program
from graphcal.studies.planning import predict
from graphcal.studies.program_plan import _poses_program

URDF = Path(__file__).resolve().parent / "data" / "mukca" / "urdf" / "panda.urdf"  # vendored, MIT
WRIST = {"panda_joint6_y", "panda_joint6_pitch", "panda_joint7_x", "panda_joint7_y", "panda_joint7_roll"}


def _random_program():
    model = load_robot(str(URDF), tip="ball_link")
    fixture, rod = default_setup(model)
    q = reachable_poses(model, fixture, rod, 40_000, 0.6, seed=3)[:300]
    assert q.shape[0] == 300
    return _poses_program(str(URDF), fixture, rod, q, None, {"tip": "ball_link"})


def test_parameters_seen_below_the_noise_are_fixed_with_their_std():
    """At 300 random reachable poses of the default set-up: some of the five wrist parameters are held, each
    with its std given the others as the reason; every free parameter is then seen to well under 1 mm or
    1 mrad and the scaled condition number is under 200 (with all five free it is in the thousands)."""
    program = _random_program()
    ds = simulate_program([program], errors={}, noise=1e-4, fixture_guess_error=0.0,
                          own_tool=True).dataset(exact=True, path="random")
    chosen = data_fixed(ds, SolveOptions())
    weak = [n for n in chosen.fixed if "seen below the noise" in chosen.reasons[n]]
    assert weak and set(weak) <= WRIST, chosen.reasons
    for name in weak:
        assert f"{name}: seen below the noise: std " in chosen.describe()
    prediction = predict(program, noise=1e-4)
    assert set(weak) <= set(prediction.fixed)
    robot = {n: s for n, s in prediction.std.items() if not n.startswith("fixture")}
    assert max(robot.values()) < 1e-3, robot  # m or rad
    assert prediction.condition_number < 200, prediction.condition_number
    freed = predict(program, noise=1e-4, options=SolveOptions(free=tuple(weak)))
    assert freed.condition_number > 1000, freed.condition_number
    assert min(freed.std[n] for n in weak) > 1e-2  # m or rad: above the limits, 10 mm and 10 mrad


def test_the_worst_goes_first_and_the_rest_is_judged_again():
    """Two robot columns nearly alike (the second the first plus 1e-6 of it in noise) and one well seen: one of
    the pair is held (its std given the other is about 1e3 m), the other, seen alone then, stays free. A robot
    column nearly a fixture's is held, never the fixture's."""
    rng = np.random.default_rng(1)
    a, b, c = rng.normal(size=(3, 500)) * 50.0  # whitened: a 1 m error moves each row by about 50 sigma
    jac = np.column_stack([a, a + 1e-6 * a.std() * rng.normal(size=500), b, c])
    names = ("j1_x", "j2_x", "j3_x", "fixture0_x")
    out = below_noise(jac, names, names[:3], ())
    assert list(out) in (["j1_x"], ["j2_x"]), out
    std_mm = float(re.search(r"std (\S+) mm given the other free parameters exceeds 10 mm", out[next(iter(out))])[1])
    assert 1e5 < std_mm < 1e7, out  # 1 / (|a| 1e-6 / sqrt 2): about 1e3 m
    assert below_noise(jac, names, names[:3], (next(iter(out)),)) == {}
    near_fixture = np.column_stack([a, c + 1e-6 * c.std() * rng.normal(size=500), c])
    assert list(below_noise(near_fixture, ("j1_x", "j3_x", "fixture0_x"), ("j1_x", "j3_x"), ())) == ["j3_x"]
