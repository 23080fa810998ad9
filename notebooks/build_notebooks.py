"""Write the graphcal notebooks, stored without outputs: python notebooks/build_notebooks.py notebooks"""
import sys
from pathlib import Path

import nbformat as nbf


class Long(str):
    """A code cell that computes for seconds: marked so that tests/test_notebooks.py gives it the long timeout."""


def cell(c):
    if c.startswith("## ") or c.startswith("#  "):
        return nbf.v4.new_markdown_cell(c[3:])
    code = nbf.v4.new_code_cell(c.strip("\n"))
    if isinstance(c, Long):
        code.metadata["graphcal"] = {"long": True}
    return code


def nb(cells):
    n = nbf.v4.new_notebook()
    n.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    n.cells = [cell(c) for c in cells]
    return n

books = {}

books["identifiability.ipynb"] = nb([
"""## # Identifiability from data: thesis Tables 3.1-3.8

With every DH parameter, the fixture centre and the rod length free, which
parameters can a single ball-bar sphere identify (thesis 3.5, Table 3.1)?
And what does fixing one of them with a 1 cm / 10 mrad error do to the rest
(Tables 3.2-3.8)? Both are computed from the poses of the bundled IRB 140
dataset.""",
"""
from graphcal import load_dataset, sensitivity
from graphcal.studies.identifiability import dataset_identifiability
from graphcal.robot.model import THESIS_FIXED

dataset = load_dataset("irb140_table52")
ident = dataset_identifiability(dataset)
print(ident.report())
""",
"""## The thesis finds exactly eight non-identifiable quantities: alpha6, d1, d3, d5,
theta1, theta5, theta6 and the rod length, so the rank is 29 - 8 = 21 (24 DH
parameters, Hayati's beta2 for the parallel joints 2-3, the fixture and the rod;
beta2 is identifiable). `alpha6` is marked `0`: its Jacobian column is exactly zero. `theta6` is marked `n`, as
in the thesis: with the ball on joint 6's axis its column is zero to round-off
(norm about 5e-12 against 2e5), and it is treated as zero before the columns
are scaled to unit length (scaled, it would count as one more rank).""",
"""
assert len(ident.non_identifiable) == 8
sorted(ident.non_identifiable)
""",
"""## With the thesis's fixed set and a known rod the problem is full rank:""",
"""
free = [n for n in dataset.robot.dh_names if n not in THESIS_FIXED] + ["fixture0_x", "fixture0_y", "fixture0_z"]
print(dataset_identifiability(dataset, parameters=free).report())
""",
"""## Tables 3.2-3.8: fix one parameter with an error, re-solve on noise-free poses,
mark what moves by more than 50 um / 50 urad (f: fixed, e: error, -: not affected, a: affected).""",
"""
for name in ("d1", "d3", "d5", "theta1", "theta5", "theta6", "rod_length"):
    print(sensitivity(dataset, name).report())
""",
"""## Where graphcal and the thesis differ: Tables 3.4 and 3.6

The thesis's Table 3.4 marks nearly every parameter affected (50-200 um) by a
d5 error, and Table 3.6 most of them by a theta5 error. Here a d5 error moves
alpha5 and d6 only, and a theta5 error a5 only. graphcal's answer is the exact
one; it follows from the geometry of the last two links.

**d5 (Table 3.4).** In joint 5's frame after its rotation (DH: `Rz(q5 + theta5)
Tz(d5) Tx(a5) Rx(alpha5)`, then `Rz(q6 + theta6) Tz(d6)`), with a5 = 0 and the
ball on joint 6's axis, the ball is at `(0, -d6 sin alpha5, d5 + d6 cos alpha5)`;
q6 turns it about that axis without moving it. With alpha5 = +90 deg that is
`(0, -d6, d5)`. With d5 held at `d5 + delta` (the tables' experiment) the ball
stays where it is *exactly* when `d6' sin alpha5' = d6` and
`d6' cos alpha5' = -delta`: `alpha5' = 90 deg + atan(delta / d6)` and
`d6' = sqrt(d6^2 + delta^2)`. For delta = 10 mm and d6 = 65 mm that is alpha5
+152.6 mrad and d6 +765 um, and no other parameter has anything left to absorb.

**theta5 (Table 3.6).** A zero offset delta of joint 5 turns the ball about
joint 5's axis by delta: it moves `d6 delta` along joint 5's x axis at every
pose, which a5 reproduces to first order with `a5 = -d6 delta = -650 um`; the
remainder, `d6 delta^2 / 2 = 3 um`, is far below the 50 um threshold.

**theta1 (Table 3.5)** turns the whole robot about the base z axis, which the
fixture's position takes up: its y moves by `|c| sin delta = 4.5 mm`, its x by
`x (1 - cos delta) = 23 um`, under the threshold (the thesis marks both).
**theta6 (Table 3.7)** moves nothing, as in the thesis. The thesis's solves of
3.4 and 3.6 spread the error over many parameters by 50-300 um: moves that the
exact compensation shows are not needed (its optimiser stopped short of the
exact minimum, or its noise was not taken out). `tests/test_identifiability.py`
checks these values.""",
"""
import math
d5 = sensitivity(dataset, "d5")
print({n: d5.moved[n] for n, m in d5.marks.items() if m == "a"},
      "expected alpha5", math.atan(0.01 / 0.065), "d6", math.hypot(0.065, 0.01) - 0.065)
""",
"""## The IRB 6640 and its external axis

The thesis set out to calibrate "the IRB 6640-185 and the external axis". The
bundled `irb6640_positioner` dataset has the gimbal on the built-in two-axis
positioner (tilt, then turn table), moved to 12 stations; `poses.csv` holds its
readings `e1, e2` beside `q1..q6`. The gimbal centre at each pose is
`T_base_positioner A_1(e1) A_2(e2) c_local`: the positioner's placement and DH
parameters (`pos_...`) are parameters of the same graph as the robot's.
Analysed with every positioner parameter free, the sphere cannot see six of
its fourteen, and the analysis says what each is tied to:""",
"""
positioned = load_dataset("irb6640_positioner")
both = dataset_identifiability(positioned)
print("\\n".join(f"{n}: {both.reasons[n]}" for n in both.non_identifiable if n.startswith("pos_")))
print(both.report().split("[[Positioner]]")[1])
""",
"""## `pos_d1` and `pos_theta1` move the gimbal exactly as the placement does
(along and about the tilt axis), the last joint's four exactly as the gimbal
point in the last frame does. Those six are the positioner's default fixed set;
the robot's non-identifiable set is the thesis's (its `d1` and `theta1` now tie
to the placement instead of the fixture). With that fixed set one solve
identifies both mechanisms; against the simulation's truth every estimated
positioner parameter is within two standard deviations:""",
"""
import json
from graphcal import solve
result = solve(positioned)
truth = json.loads((positioned.path / "truth.json").read_text())["positioner"]["parameters"]
rows = result.parameter_rows()
for n in result.layout.positioner:
    z = (rows[n]["estimate"] - truth[n]) / rows[n]["stddev"]
    print(f"{n:11s} estimate - truth = {z:+.2f} std")
    assert abs(z) < 3
assert (set(both.non_identifiable) - set(result.layout.fixed) - {"rod_length"}
        == set(positioned.positioner.default_fixed()))
""",
])

books["dynamics.ipynb"] = nb([
"""## # Dynamic effects: thesis Tables 5.2 vs 5.3

A shadow IRB 140 with lumped link masses sags under gravity; the joint
springs of Table 5.1 turn the gravity torques into joint deflections the
encoders cannot see. Identification on the raw readings bends the geometry
to absorb them (Table 5.2); with the stiffness correction of eq. 5.1 the
geometry comes back (Table 5.3).""",
"""
import tempfile
from pathlib import Path
import numpy as np
from graphcal import simulate, SimulationSpec, load_dataset
from graphcal.simulation.shadow import THESIS_TABLE_5_2
from graphcal.studies.dynamics_comparison import dynamics_comparison

tmp = Path(tempfile.mkdtemp())
sim = simulate(SimulationSpec(n_poses=2000, seed=600, gravity=True, errors=THESIS_TABLE_5_2, torque_noise=0.002))
dataset = load_dataset(sim.write(tmp / "gravity"))
comparison = dynamics_comparison(dataset)
print(comparison.report())
""",
"""## The tool-position error of both models near the measured region, after the
best-fit base frame (the ball-bar cannot see the base frame):""",
"""
from graphcal.robot.gravity import motor_torques, deflection
from graphcal import tool_positions
from graphcal.robot.geometry import position_rms

q = sim.q_true + np.random.default_rng(0).normal(0, 0.05, sim.q_true.shape)
tau = motor_torques(sim.true, q)
readings = q + deflection(sim.true, tau)
truth = tool_positions(sim.true, q)
e_with = position_rms(tool_positions(comparison.with_correction.identified, readings - deflection(sim.nominal, tau)),
                      truth)
e_without = position_rms(tool_positions(comparison.without.identified, readings), truth)
print(f"with the correction {e_with * 1e6:.1f} um, without {e_without * 1e6:.1f} um")
""",
"""## Clamping and friction (thesis 3.6, Figs 3.11, 3.12): fit the spring constants
and backlash from a simulated clamping experiment, and the friction model from a
velocity sweep.""",
"""
from graphcal import fit_clamping, fit_friction, load_robot
from graphcal.report.result_figures import friction_figure
from graphcal.simulation.dynamics import DEFAULT_FRICTION, simulate_clamping, simulate_friction

rng = np.random.default_rng(1)
robot = load_robot("irb140")
clamp = simulate_clamping(robot.spring_constant, (0.02,) * 6, rng)
clamping = fit_clamping(clamp)
print(clamping.report(robot))
friction = fit_friction(simulate_friction(DEFAULT_FRICTION, rng))
print(friction.report())
friction_figure(friction)
""",
"""## Friction filtering (thesis 5.3, Table 5.7): the motor torques also hold the
friction of the motor and gearbox, which the joint springs never feel. A robot
that records while it moves (joint velocities `dq1..dqn` in poses.csv) has eq.
3.6's friction at the motor velocity `G dq` in every torque; eq. 5.1 on the raw
torques turns it into a false deflection. The fitted model above, written as a
`[friction]` block (`graphcal friction --toml`), is subtracted first.""",
"""
print(friction.toml())
moving = simulate(SimulationSpec(n_poses=600, seed=3, gravity=True, friction=True))
with_block = load_dataset(moving.write(tmp / "moving"))
text = (tmp / "moving" / "experiment.toml").read_text()
import shutil
shutil.copytree(tmp / "moving", tmp / "moving_raw")
(tmp / "moving_raw" / "experiment.toml").write_text(text[: text.index("[friction]")])
without_block = load_dataset(tmp / "moving_raw")
print(f"friction's false deflection: up to {np.abs(with_block.q - without_block.q).max() * 1e3:.3f} mrad")

from graphcal import solve
truth = moving.true.parameters()
for label, data in (("filtered", with_block), ("not filtered", without_block)):
    result = solve(data)
    z = {n: (e - truth[n]) / s for n, e, s in zip(result.names, result.estimates, result.stddev)
         if not n.startswith("fixture")}
    worst = max(z, key=lambda n: abs(z[n]))
    print(f"{label:>13}: largest error {worst} {z[worst]:+.1f} std")
""",
])

books["scale.ipynb"] = nb([
"""## # Scale: two fixtures and a measured distance against the thesis's interpolation

The sphere constraint cannot tell a robot from a uniformly larger one (thesis
3.4). graphcal puts the measured distance between two fixture positions in the
graph and estimates the rod length jointly; the thesis interpolated between
two assumed rod lengths (eqs. 3.2-3.4). Both on the same simulated IRB 6640 data:""",
Long("""
import tempfile
from pathlib import Path
from graphcal import simulate, SimulationSpec, load_dataset
from graphcal.estimation.scale import compare_methods

tmp = Path(tempfile.mkdtemp())
rows = []
for seed in (1, 2, 3):
    sim = simulate(SimulationSpec(robot="irb6640", n_poses=1000, noise=2e-5, seed=seed,
                                  fixtures=((1.4, 0.5, 0.45), (1.4, -0.5, 0.45)),
                                  rod_length_known=False, distance_sigma=1e-5))
    table = compare_methods(load_dataset(sim.write(tmp / f"s{seed}")), sim.true, sim.rod_length)
    rows.append(table.assign(seed=seed))
import pandas as pd
result = pd.concat(rows)
result
"""),
"""
summary = result.groupby(level=0)[["rod_error_um", "length_rms_um", "angle_rms_urad"]].agg(lambda x: (x.abs()).mean())
summary
""",
"""## Nothing fixing the scale is refused with the three ways out:""",
"""
from graphcal import solve, GraphcalError
sim = simulate(SimulationSpec(n_poses=100, seed=2, rod_length_known=False))
try:
    solve(load_dataset(sim.write(tmp / "noscale")))
except GraphcalError as exc:
    print(exc)
""",
])

books["quickstart.ipynb"] = nb([
"""## # graphcal quick start: simulate, solve, report, verify

A shadow IRB 140 with the errors the thesis identified on the real robot
(Table 5.2) is tied to a ball-bar; its joint readings are the dataset. graphcal
identifies the DH parameters from them, and a simulated tracker measurement
verifies the result.""",
"""
import tempfile
from pathlib import Path
from graphcal import simulate, SimulationSpec, load_dataset, solve
from graphcal.simulation.shadow import THESIS_TABLE_5_2

tmp = Path(tempfile.mkdtemp())
sim = simulate(SimulationSpec(robot="irb140", n_poses=500, noise=3e-5, seed=1, errors=THESIS_TABLE_5_2))
path = sim.write(tmp / "irb140")
dataset = load_dataset(path)
result = solve(dataset)
print(result.report())
""",
"""## The parameter table is a pandas DataFrame (SI units); deviations in um and mrad:""",
"""
table = result.table()
table.assign(deviation_um_or_mrad=table["deviation"] * table["unit"].map({"m": 1e6, "rad": 1e3}))[
    ["nominal", "estimate", "deviation_um_or_mrad", "stddev", "fixed"]].head(12)
""",
"""## The identified errors against the truth of the simulation, in units of their std:""",
"""
import numpy as np
truth = sim.true.parameters()
z = {n: (e - truth[n]) / s for n, e, s in zip(result.names, result.estimates, result.stddev) if n in truth}
print({n: round(v, 2) for n, v in z.items()})
print("rms of (error / std):", round(float(np.sqrt(np.mean(np.square(list(z.values()))))), 2))
""",
"""## Verification against a simulated tracker (thesis 5.5): random poses, 20 um noise,
an unknown base frame that each model gets fitted.""",
"""
from graphcal.simulation.verification import VerificationSpec, load_truth, simulate_verification
from graphcal import CalibrationResult, load_models, load_verification, verify

result.write_json(tmp / "result.json")
measured = simulate_verification(load_truth(path), VerificationSpec(path="random", n_poses=50))
csv_path, _ = measured.write(tmp / "measured.csv")
verification = verify(load_models(CalibrationResult.read(tmp / "result.json")), load_verification(csv_path))
print(verification.report())
from graphcal.report.result_figures import verification_figure
verification_figure(verification)
""",
])

books["verification.ipynb"] = nb([
"""## # Verification: thesis Tables 5.5-5.7 with simulated data

The thesis verified its IRB 140 calibration along a square measured by a Nikon
K600 (Fig. 5.10), with the identification done without (Table 5.6) and with
(Table 5.7) the stiffness correction. Here the shadow robot sags under gravity,
is identified both ways, and is measured along the square.""",
"""
import tempfile, dataclasses
from pathlib import Path
from graphcal import (CalibrationResult, simulate, SimulationSpec, load_dataset, solve, load_models,
                      load_verification, verify)
from graphcal.simulation.shadow import THESIS_TABLE_5_2
from graphcal.simulation.verification import VerificationSpec, load_truth, simulate_verification

tmp = Path(tempfile.mkdtemp())
sim = simulate(SimulationSpec(robot="irb140", n_poses=3000, seed=7, gravity=True, torque_noise=0.002,
                              errors=THESIS_TABLE_5_2, noise=5e-5))
path = sim.write(tmp / "irb140")
dataset = load_dataset(path)
with_correction = solve(dataset)
without = solve(dataclasses.replace(dataset, dynamics=None, q=dataset.q_measured))
with_correction.write_json(tmp / "with.json")
without.write_json(tmp / "without.json")
measured = simulate_verification(load_truth(path), VerificationSpec(path="square", n_poses=40, repeats=3))
csv_path, _ = measured.write(tmp / "square.csv")
data = load_verification(csv_path)
""",
"""## Table 5.6: the model identified without the dynamics (the measured joints are corrected
only for the model that was identified with the correction).""",
"""
print(verify(load_models(CalibrationResult.read(tmp / "without.json")), data, compliance=False).report())
""",
"""## Table 5.7: identified with the stiffness correction, joints corrected the same way:""",
"""
v = verify(load_models(CalibrationResult.read(tmp / "with.json")), data)
print(v.report())
from graphcal.report.result_figures import verification_figure
verification_figure(v)
""",
"""## As the thesis did it (5.5): with the base frame measured (joint 1 and 2 circle fits)
instead of fitted to each model. The simulation knows the true frame; a real cell would
measure it. Every model is judged in the same frame, so the nominal model can no longer
hide part of its error in a base frame of its own (`graphcal verify --base-frame`).""",
"""
import json
truth = json.loads((tmp / "square.truth.json").read_text())
measured_base = [*truth["base_translation"], *truth["base_rotation_vector"]]
given = verify(load_models(CalibrationResult.read(tmp / "with.json")), data, base_frame=measured_base)
print(given.report())
for label in ("nominal", "calibrated"):
    print(f"{label:>10}: mean |dp| {v.result(label).as_dict()['dp_mean'] * 1e3:.3f} mm with fitted frames, "
          f"{given.result(label).as_dict()['dp_mean'] * 1e3:.3f} mm in the measured one")
""",
])

books["sockets.ipynb"] = nb([
"""## # Socket calibration of a real Franka Emika Panda (MUKCa data)

The MUKCa project recorded a Panda with its tool ball seated in one of two
sockets 50 mm apart, on a board put down at nine places (MIT licence,
vendored in the repository as `tests/data/mukca/panda_2` with its licence). No external measurement: every pose of a
socket must put the ball at one point. This notebook imports the recordings,
calibrates a seven-axis modified-DH model with point factors, and judges it
on placements it has not seen.""",
"""
import tempfile
from pathlib import Path

import graphcal
from graphcal import crossval, load_dataset, import_sockets, solve

# the recordings, vendored with their MIT licence: tests/data/mukca/panda_2
RAW = Path(graphcal.__file__).resolve().parents[1] / "tests" / "data" / "mukca" / "panda_2"
tmp = Path(tempfile.mkdtemp())
dataset = load_dataset(import_sockets(RAW, tmp / "panda", robot="panda", distance=0.05))
print(dataset.n_poses, "poses on", len(dataset.fixtures), "sockets")
""",
"""## One solve on all nine placements. Each socket pose has a 3x3 noise model: the
joint noise through the joint Jacobian plus the ball's seating error in the
socket (0.15 mm per axis by default, `socket_sigma`).""",
"""
result = solve(dataset)
print(result.report()[:2500])
""",
"""## Cross-validation: train on one or four placements, judge the others by
consistency (rms distance of the predicted ball centres from their socket's
mean) and distortion (error of the 50 mm between the two socket means).
The *floor* is each held-out placement fitted to itself: no model with these
parameters does much better there.""",
Long("""
cv = crossval(dataset, (1, 4))
print(cv.report())
from graphcal.report.result_figures import crossval_figure
crossval_figure(cv)
"""),
"""## Per held-out placement, trained on four: the held-out score against the floor
and the in-sample score of one fit to all placements. The "high" placement is
inconsistent even fitted to itself (about 1 mm), so no calibration can make
it agree; the others have floors of 140-360 um, which is what the set-up's seating
and repeatability allow.""",
"""
t = cv.table()[cv.table().train_size == 4]
per = (t.groupby("test")[["consistency", "floor"]].mean() * 1e6).round(0)
per["in_sample_all"] = [round(cv.in_sample[g] * 1e6) for g in per.index]
per.rename(columns={"consistency": "held_out_um", "floor": "floor_um", "in_sample_all": "all_placements_um"})
""",
])

books["urdf.ipynb"] = nb([
"""## # Any robot from its URDF: a KUKA LBR iiwa 14 on sockets

A URDF describes a serial arm joint by joint: each joint's origin (xyz, rpy)
in its parent's frame, its axis and its limits. graphcal reads the chain from
the base to the ball's link, makes every joint origin six named parameters
(`joint_a3_x` ... `joint_a3_yaw`), chooses from the data which of them can be
identified, and writes the calibrated origins back into the same file. The
URDF here is MUKCa's iiwa 14 (MIT licence, vendored as
`tests/data/mukca/urdf/iiwa14.urdf`), tip link `ball_link`.""",
"""
import difflib
import tempfile
from pathlib import Path

import numpy as np

import graphcal
from graphcal import SimulationSpec, calibrated_urdf, load_dataset, load_robot, simulate, solve, tool_positions

URDF = Path(graphcal.__file__).resolve().parents[1] / "tests" / "data" / "mukca" / "urdf" / "iiwa14.urdf"
nominal = load_robot(URDF, tip="ball_link")
print(nominal)
print(len(nominal.parameter_names), "parameters:", ", ".join(nominal.parameter_names[:8]), "...")
""",
"""## A shadow iiwa with errors on every joint origin (0.3 mm, 0.5 mrad) puts its ball
in six sockets, three boards of two sockets 50 mm apart (distance known to
10 um), 80 poses each from random starts, seated to 50 um per axis.""",
"""
tmp = Path(tempfile.mkdtemp())
boards = [(0.5, 0.1, 0.2), (0.3, -0.4, 0.3), (0.1, 0.55, 0.4)]
sockets = tuple(c for x, y, z in boards for c in ((x, y, z), (x + 0.05, y, z)))
spec = SimulationSpec(robot=str(URDF), tip="ball_link", n_poses=480, seed=7, fixtures=sockets,
                      fixture_kind="socket", seat_sigma=5e-5, distance_sigma=1e-5)
sim = simulate(spec)
dataset = load_dataset(sim.write(tmp / "iiwa_sockets"))
print(dataset.n_poses, "poses on", len(dataset.fixtures), "sockets; errors on", len(sim.errors), "origin parameters")
""",
"""## Identifiability of the URDF parametrisation. With every origin parameter free the
rank is far below the parameter count: the base's six are the sockets' (they
move with it), a translation along a joint axis is the previous joint's,
a rotation about it the next one's, and so on. Table 3.1's layout, per joint.""",
"""
ident = graphcal.identifiability(dataset)
print(ident.report().split("[[Table 3.1]]")[0][:1500], "...")
print("[[Table 3.1]]" + ident.report().split("[[Table 3.1]]")[1])
""",
"""## The solve chooses the fixed set itself, from the same analysis at the poses moved
onto their constraints (fixtures kept first, then the chain from base to tip),
and names each fixed parameter's dependency.""",
"""
result = solve(dataset)
stats = result.report().split("[[Parameters]]")[0]
print("\\n".join(line for line in stats.splitlines() if not line.lstrip().startswith("fixed from the data")))
print("fixed from the data:", result.descriptions["chosen_fixed"][:600], "...")
""",
"""## Against the truth: the free parameters' estimates absorb the errors of the fixed
ones (a fixed parameter's error is some combination of the free ones), so the
fair comparison is the ball position over the workspace, after the best-fit
base frame (the sockets cannot see the base).""",
"""
from graphcal.robot.geometry import position_rms

rng = np.random.default_rng(1)
q = rng.uniform(np.array(nominal.lower) * 0.8, np.array(nominal.upper) * 0.8, (2000, nominal.n_joints))
truth = tool_positions(sim.true, q)
for name, model in (("nominal", nominal), ("calibrated", result.identified)):
    print(f"{name:>10}: ball position rms error {position_rms(tool_positions(model, q), truth) * 1e6:8.1f} um")
""",
"""## The calibrated URDF: the input file with only the changed joint origins (and the
tip) rewritten; links, inertials, meshes, limits and comments untouched.""",
"""
written = tmp / "iiwa14_calibrated.urdf"
written.write_text(calibrated_urdf(result.identified))
diff = list(difflib.unified_diff(URDF.read_text().splitlines(), written.read_text().splitlines(), "iiwa14.urdf",
                                 "iiwa14_calibrated.urdf", n=0, lineterm=""))
print("\\n".join(diff))
reloaded = load_robot(written, tip="ball_link")
print("reloaded FK vs the result:", np.abs(tool_positions(reloaded, q) - tool_positions(result.identified, q)).max(),
      "m")
""",
])

books["planning.ipynb"] = nb([
"""## # Planning a calibration before the robot moves

Which program, which fixture position, and how good will the result be?
`graphcal.predict` answers the last question from a program's nominal poses
and the joint noise alone: the poses become a noise-free dataset of the
nominal robot on its sphere, and the solve's own covariance
(`gtsam.Marginals`) at that point is what a real run will report. This notebook
predicts an IRB 140 program in one and in both wrist configurations, checks
the prediction against a simulated run, and searches a box of fixture
positions for the best predicted uncertainty.""",
"""
import tempfile
from dataclasses import replace
from pathlib import Path

import pandas as pd

from graphcal import ProgramOptions, load_dataset, make_program, predict, search_setup, solve
from graphcal.simulation.program_run import simulate_program

fixture, rod = (0.35, -0.3, 0.2), 0.25
one = make_program("irb140", fixture, rod)                                  # the IK's wrist configuration
both = make_program("irb140", fixture, rod, replace(ProgramOptions(wrist="both"),
                                                    spiral=replace(ProgramOptions().spiral, spacing=0.03)))
print(both.report())
""",
"""## Predicted stds (mrad, um) at 100 urad joint noise. The second pass, with the wrist
flipped (`q4 +/- 180 deg, -q5, q6 +/- 180 deg`), decorrelates the wrist parameters:
alpha5's Jacobian column changes sign between the configurations.""",
"""
p_one, p_both = predict(one, noise=1e-4), predict(both, noise=1e-4)
table = pd.DataFrame({"one configuration": p_one.table()["std_um_or_mrad"],
                      "both configurations": p_both.table()["std_um_or_mrad"]}).round(3)
print(f"recorded poses: {p_one.n_poses} and {p_both.n_poses}")
table.loc[["alpha4", "alpha5", "theta4", "a5", "a6", "d6", "theta2", "d4"]]
""",
"""## The check: the shadow robot (random errors, 100 urad noise) runs the two-pass
program, graphcal solves the recording, and its stds are compared with the
prediction made before anything was measured.""",
"""
sim = simulate_program(both, noise=1e-4, seed=3)
result = solve(load_dataset(sim.write(Path(tempfile.mkdtemp()) / "run")))
measured = pd.Series(dict(zip(result.names, result.stddev)))
check = pd.DataFrame({"predicted": pd.Series(p_both.std), "simulated run": measured})
check["ratio"] = check["simulated run"] / check["predicted"]
print(f"largest |ratio - 1|: {abs(check['ratio'] - 1).max():.3f}")
check.round(7)
""",
"""## What the flip cannot do: theta4's column is the same in both configurations (the ball
and joint 4's axis do not move). The data see theta4 only through the tool's tilt
from the rod times d6, and the cardan limit bounds that tilt. With these spirals theta4
stays near 0.24 mrad, while alpha5 drops tenfold; poses spread over the whole sphere and
the cardan's range of tilts see it better (the scattered program below).

## Choosing the set-up: a 2 x 2 grid of fixture positions beside the robot, each with a
program in both wrist configurations for a 300-pose budget, ranked by D-optimality (the
mean log std of the free robot parameters). The best position is planned again six
times denser and records the 300 targets with the smallest *worst std ratio* against
the thesis example set-up at the same budget: one fixture at the robot's default
position, the default spirals in one wrist configuration. The best position then also
gets a **scattered program** (`graphcal.program.scatter`): poses drawn at random over the
whole sphere and the cardan's range of tool tilts, chosen for the issue's goal itself, and
joined into one dock-to-dock pass per wrist configuration by moves on the sphere; a program
that meets the goal is preferred. Every program compared after the grid is checked for
collisions in the cell (`cell=`; by default the floor at z = 0 and the fixture's stand), the
scattered poses drawn clear of it, and one that checks clean is preferred to any that does not;
the result carries the check (`found.checks`, `found.clean`: the smallest clearance per pass).
`refine=0` and 50,000 random draws for the scattered
poses (200,000 by default) keep this notebook quick; `graphcal setup`
by default also re-plans the best position with 16 spirals over the cap within 100 deg of
vertical (about 1.5 min on an IRB 140; the README gives a full run).""",
Long("""
found = search_setup("irb140", ((0.25, -0.35, 0.2), (0.3, -0.3, 0.2)), rod, 300, steps=2, turns=(0.0,), refine=0,
                     scatter_draws=50_000)
print(found.report().split("[[Prediction]]")[0])
print("".join(check.report() for check in found.checks))
assert found.clean
found.table()[["fixture", "pattern", "complete", "poses", "wrist_configurations", "d_criterion", "worst_ratio",
               "clean", "clearance_m"]]
"""),
"""## Every std against the thesis example's (chosen / example): below 1 is better. The
issue's goal is every wrist std 3 x smaller and none larger (`found.beats_reference`).""",
"""
ratios = pd.Series(found.ratios, name="std ratio").sort_values(ascending=False)
print("goal met:", found.beats_reference)
ratios.round(3).to_frame().T
""",
"""## The simulated check of the chosen set-up: the shadow robot runs the chosen program,
and the solve's stds are compared with the prediction the search made.""",
"""
best = found.programs[0]
run = solve(load_dataset(simulate_program(best, noise=1e-4, seed=4).write(Path(tempfile.mkdtemp()) / "best")))
chosen_check = pd.DataFrame({"predicted": pd.Series(found.prediction.std),
                             "simulated run": pd.Series(dict(zip(run.names, run.stddev)))})
chosen_check["ratio"] = chosen_check["simulated run"] / chosen_check["predicted"]
print(f"{run.n_poses} poses; largest |ratio - 1|: {abs(chosen_check['ratio'] - 1).max():.3f}")
""",
])

out = Path(sys.argv[1])
for name, book in books.items():
    nbf.write(book, out / name)
    print("wrote", out / name)
