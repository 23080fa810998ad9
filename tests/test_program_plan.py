"""The default program (plan_program, graphcal program): poses chosen for every free parameter, its prediction
against the reachable-pose bound, and the tool offset; checked by graphcal's prediction and by a plain numpy one."""

import re
from dataclasses import replace

import numpy as np
import pytest

from graphcal.cell.description import load_cell
from graphcal.cli import main
from graphcal.errors import GraphcalError
from graphcal.program.program import load_program
from graphcal.robot.files import load_robot
from graphcal.studies.planning import predict
from graphcal.studies.program_plan import plan_program, reachable_reference

from .helpers import one_line_error

FIXTURE, ROD = (0.45, 0.10, 0.15), 0.25


def _dh_ball(dh: np.ndarray, tool: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Ball centres (N, 3) of a standard-DH arm: A_i = Rot_z(q_i + theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)."""
    n = q.shape[0]
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for i, (a, alpha, d, theta) in enumerate(dh):
        t = q[:, i] + theta
        ct, st, ca, sa = np.cos(t), np.sin(t), np.cos(alpha), np.sin(alpha)
        A = np.zeros((n, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d
        A[:, 3, 3] = 1.0
        T = T @ A
    return T[:, :3, :3] @ tool + T[:, :3, 3]


def independent_prediction(model, q: np.ndarray, fixture, rod: float, names, noise: float = 1e-4):
    """Stds and the scaled condition number of the sphere residuals ``||p - c|| - l`` at poses ``q``: the DH
    parameters ``names`` and the fixture centre, central differences of a plain numpy forward kinematics,
    every row divided by its std from the joint noise. Nothing of graphcal's planning is used."""
    kinds = {"a": 0, "alpha": 1, "d": 2, "theta": 3}
    dh = np.column_stack([model.a, model.alpha, model.d, model.theta]).astype(float)
    tool, c = np.asarray(model.tool, dtype=float), np.asarray(fixture, dtype=float)

    def residual(dh_, q_, c_):
        return np.linalg.norm(_dh_ball(dh_, tool, q_) - c_, axis=1) - rod

    h = 1e-6
    columns = []
    for name in names:
        kind, index = re.fullmatch(r"([a-z]+)(\d)", name).groups()
        plus, minus = dh.copy(), dh.copy()
        plus[int(index) - 1, kinds[kind]] += h
        minus[int(index) - 1, kinds[kind]] -= h
        columns.append((residual(plus, q, c) - residual(minus, q, c)) / (2 * h))
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        columns.append((residual(dh, q, c + step) - residual(dh, q, c - step)) / (2 * h))
    jac = np.column_stack(columns)
    dq = []
    for j in range(q.shape[1]):
        step = np.zeros(q.shape[1])
        step[j] = h
        dq.append((residual(dh, q + step, c) - residual(dh, q - step, c)) / (2 * h))
    sigma = noise * np.linalg.norm(np.column_stack(dq), axis=1)
    white = jac / sigma[:, None]
    std = np.sqrt(np.diag(np.linalg.inv(white.T @ white)))
    s = np.linalg.svd(white / np.linalg.norm(white, axis=0), compute_uv=False)
    return dict(zip(list(names) + ["fixture0_x", "fixture0_y", "fixture0_z"], std, strict=True)), float(s[0] / s[-1])


def test_the_default_program_meets_the_reachable_pose_bound_on_the_irb140(tmp_path, capsys):
    """The issue's set-up (IRB 140 at (0.45, 0.10, 0.15) m, rod 0.25 m, 400 poses) through the command line with
    its defaults: every free parameter's std within 1.5 x of the reachable-pose bound and the scaled condition
    number under 200, by graphcal's prediction and by the independent numpy one of the written CSV's recorded
    poses."""
    csv = tmp_path / "p.csv"
    assert main(["program", "--robot", "irb140", "--fixture", "0.45,0.10,0.15", "--rod-length", "0.25",
                 "--csv", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "NOT COMPLETE" not in out and "scaled condition number" in out and "reachable-pose bound" in out
    program = load_program(csv)
    assert program.n_recorded == 400 and not program.incomplete and program.n_passes == 2
    model = load_robot("irb140")
    bound = reachable_reference(model, "irb140", FIXTURE, ROD, 400, cell=load_cell(None)).bound.std
    prediction = predict(program, noise=1e-4)
    assert prediction.condition_number < 200, prediction.condition_number
    assert set(bound) == {n for n in prediction.std}
    ratios = {n: prediction.std[n] / bound[n] for n in bound}
    assert max(ratios.values()) <= 1.5, ratios
    printed = re.search(r"std / reachable-pose bound .*: worst ([\d.]+) \((\w+)\), median ([\d.]+)", out)
    worst = max(ratios, key=ratios.__getitem__)
    assert printed and printed.group(2) == worst and abs(float(printed.group(1)) - ratios[worst]) < 0.006
    assert f"scaled condition number {prediction.condition_number:.0f}," in out

    names = [n for n in prediction.std if not n.startswith("fixture")]
    own, cond = independent_prediction(model, program.joints[program.recorded], FIXTURE, ROD, names)
    for name, std in own.items():
        assert abs(std / prediction.std[name] - 1) < 0.02, (name, std, prediction.std[name])
        assert std / bound[name] <= 1.5, (name, std, bound[name])
    assert cond < 200 and abs(cond / prediction.condition_number - 1) < 0.05, (cond, prediction.condition_number)


def test_a_tool_offset_is_planned_for_recorded_in_the_csv_and_predicted_with(tmp_path, capsys):
    """--tool: the program's joints put the offset ball on the sphere, the CSV says which tool, graphcal plan
    predicts with it (the same stds as the numpy prediction with that tool, not the robot file's), the report
    shows the bound's ratio against the file's tool, and plan --tool gives a CSV without the line the same."""
    tool = (0.0, 0.0, 0.15)
    program = plan_program("irb140", FIXTURE, ROD, poses=80, tool=tool, n_draws=40_000)
    assert program.tool == tool and not program.incomplete
    assert np.abs(program.sphere_error()[~program.free]).max() < 1e-9  # the dock moves are off the sphere
    note = "\n".join(program.prediction_note)
    ratio = re.search(r"this tool / the file's\): .*theta4 ([\d.]+)", note)
    assert ratio and float(ratio.group(1)) < 0.7, note  # the offset sees joint 4's offset far better
    csv = program.write_csv(tmp_path / "tool.csv")
    assert "# tool = 0.0, 0.0, 0.15" in csv.read_text()
    back = load_program(csv)
    assert back.tool == tool and back.prediction_note == program.prediction_note
    assert main(["plan", str(csv), "--json", str(tmp_path / "plan.json")]) == 0
    planned = capsys.readouterr().out
    prediction = predict(back)
    names = [n for n in prediction.std if not n.startswith("fixture")]
    own, _ = independent_prediction(replace(load_robot("irb140"), tool=tool), back.joints[back.recorded], FIXTURE,
                                    ROD, names)
    for name, std in own.items():
        assert abs(std / prediction.std[name] - 1) < 0.02, (name, std, prediction.std[name])
    printed = re.search(r"\n +theta4 +([\d.]+) mrad", planned)
    assert printed and abs(float(printed.group(1)) / (prediction.std["theta4"] * 1e3) - 1) < 1e-3, planned
    # the same joints read as the robot file's tool would put the ball 150 mm off the sphere: the tool matters
    bare = tmp_path / "bare.csv"
    bare.write_text("".join(line for line in csv.read_text().splitlines(keepends=True)
                            if not line.startswith("# tool")))
    assert main(["plan", str(bare), "--tool", "0,0,0.15"]) == 0
    assert capsys.readouterr().out.split("[[Predicted std]]")[1] == planned.split("[[Predicted std]]")[1].split(
        "wrote")[0]
    # a simulated dataset names the robot file, whose tool is not the program's: refused, nothing written
    one_line_error(capsys, ["simulate", "--program", csv, tmp_path / "sim"], "planned for tool [0.0, 0.0, 0.15]",
                   "a TOML file with that tool")
    assert not (tmp_path / "sim").exists()


def test_the_default_program_refuses_what_it_cannot_plan(capsys):
    """One line, exit 2: a spiral flag with --pattern scattered, --tool on a spiral program, a malformed tool,
    a budget below the unknowns."""
    base = ["program", "--robot", "irb140", "--fixture", "0.45,0.10,0.15", "--rod-length", "0.25"]
    one_line_error(capsys, [*base, "--pattern", "scattered", "--spiral", "0,0,1"], "--spiral",
                   "--pattern spirals")
    one_line_error(capsys, [*base, "--tool", "0,0,0.1", "--record-all"], "--tool", "scattered")
    one_line_error(capsys, [*base, "--tool", "0,0"], "--tool", "X,Y,Z")
    one_line_error(capsys, ["plan", "p.csv", "--tool", "0,0,nan"], "--tool", "X,Y,Z")
    with pytest.raises(GraphcalError, match="10 poses cannot identify 20 unknowns"):
        plan_program("irb140", FIXTURE, ROD, poses=10, n_draws=20_000)
    with pytest.raises(GraphcalError, match="tool must be three finite numbers"):
        plan_program("irb140", FIXTURE, ROD, poses=10, tool=(0.0, float("inf"), 0.0))
    one_line_error(capsys, [*base, "--noise", "0"], "--noise 0 rad is not a plausible joint noise")
    one_line_error(capsys, [*base, "--limit-margin", "5"], "limit_margin 5.0 rad leaves no joint range")
    one_line_error(capsys, [*base, "--rod-length", "-0.25"], "rod_length -0.25 m")
    one_line_error(capsys, [*base, "--fixture", "10,0,0.5"], "only 0 of 200000 random poses are reachable",
                   "[10.0, 0.0, 0.5]")


def test_the_greedy_choice_is_that_of_covariances_inverted_afresh():
    """greedy_choice updates every row's product with the covariance by rank one (refreshed every REFRESH
    additions): it picks, step by step, the row a fresh inversion of every candidate's information matrix
    picks, over more additions than REFRESH."""
    from graphcal.studies.pose_choice import REFRESH, greedy_choice

    rng = np.random.default_rng(4)
    rows = rng.normal(size=(240, 7)) * rng.uniform(0.1, 10.0, 7)
    scale, favour, seed = rng.uniform(0.5, 2.0, 7), [0, 3, 5, 6], np.arange(10)
    poses = 10 + REFRESH + 30
    chosen = list(seed)
    base = rows[seed].T @ rows[seed]
    eps = 1e-12 * np.trace(base) / 7 * np.eye(7)
    for _ in range(poses - len(seed)):
        info = rows[chosen].T @ rows[chosen] + eps
        trial = np.linalg.inv(info[None] + np.einsum("ni,nj->nij", rows, rows))
        score = (np.diagonal(trial, axis1=1, axis2=2)[:, favour] * scale[favour]).max(axis=1)
        score[chosen] = np.inf
        chosen.append(int(np.argmin(score)))
    np.testing.assert_array_equal(greedy_choice(rows, poses, favour, scale, seed), np.sort(chosen))


def test_a_poorly_conditioned_bound_is_traded_for_conditioning_on_the_irb6640():
    """At the README's IRB 6640 set-up (1.62, -1.13, 0.32) m, rod 0.8 m, the bound's own poses give a scaled
    condition number above 200 (the floor leaves little of the sphere below the fixture: fixture z and theta2
    are seen together): the program's choice blends the goal with the column norms until its poses are under
    CONDITION_AIM, and the planned program stays within 1.5 x of the bound with a condition number under 200."""
    from graphcal.studies.program_plan import CONDITION_AIM

    fixture, rod = (1.62, -1.13, 0.32), 0.8
    model = load_robot("irb6640")
    ref = reachable_reference(model, "irb6640", fixture, rod, 400, cell=load_cell(None))
    assert ref.chooser.condition(ref.chosen) > 200 and ref.blend > 0 and ref.condition <= CONDITION_AIM
    program = plan_program("irb6640", fixture, rod)
    prediction = predict(program)
    assert prediction.condition_number < 200, prediction.condition_number
    assert max(prediction.std[n] / s for n, s in ref.bound.std.items()) <= 1.5
    names = [n for n in prediction.std if not n.startswith("fixture")]
    own, cond = independent_prediction(model, program.joints[program.recorded], fixture, rod, names)
    assert cond < 200 and max(own[n] / s for n, s in ref.bound.std.items()) <= 1.5


def test_the_tour_turns_every_pose_as_the_single_pose_turn_does():
    """The scattered tour's nearest pose is measured on every candidate at once (_near_all): the same joints,
    bit for bit, as _near of each candidate alone, joints 4 and 6 turned by whole turns inside the limits."""
    from graphcal.program.configurations import near_turns as _near
    from graphcal.program.configurations import near_turns_all as _near_all

    from .helpers import random_joints

    for robot in ("irb140", "irb6640"):
        model = load_robot(robot)
        poses, here = random_joints(model, 300, seed=1), random_joints(model, 3, seed=2)
        for h in here:
            poses[:20, 3], poses[20:40, 5] = h[3] + np.pi, h[5] - np.pi  # two turns equally near: the first kept
            together = _near_all(model, poses, h, 0.02)
            np.testing.assert_array_equal(together, np.array([_near(model, p, h, 0.02) for p in poses]))
            assert np.any(together[:, [3, 5]] != poses[:, [3, 5]])


@pytest.mark.parametrize("robot", ["irb140", "irb6640"])
def test_the_linear_prediction_is_the_solves(robot):
    """graphcal program predicts in numpy what the solve would (the weak priors included): the stds within 1e-10
    of graphcal's prediction, the same names, rank, condition number and fixed set."""
    from graphcal.program.scatter import reachable_poses
    from graphcal.robot.geometry import default_setup
    from graphcal.studies.program_plan import _poses_program, linear_prediction

    model = load_robot(robot)
    fixture, rod = ((0.45, 0.10, 0.15), 0.25) if robot == "irb140" else default_setup(model)
    pool = reachable_poses(model, fixture, rod, 20_000, 0.6)
    program = _poses_program(robot, fixture, rod, pool[:120], None)
    want, got = predict(program, noise=1e-4), linear_prediction(program, 1e-4)
    assert list(got.std) == list(want.std) and got.fixed == want.fixed and got.noise == want.noise
    assert max(abs(got.std[n] / want.std[n] - 1) for n in want.std) < 1e-10
    assert (got.rank, got.n_params, got.n_poses) == (want.rank, want.n_params, want.n_poses) == (20, 20, 120)
    assert abs(got.condition_number / want.condition_number - 1) < 1e-10


def test_graphcal_program_predicts_without_loading_gtsam(tmp_path):
    """The default program of a robot with a default fixed set is planned and predicted without the solve: the
    process never imports GTSAM (about a tenth of the command's time)."""
    import subprocess
    import sys

    script = ("import sys; from graphcal.cli import main; "
              "code = main(['program', '--robot', 'irb140', '--fixture', '0.45,0.10,0.15', '--rod-length', '0.25', "
              f"'--poses', '60', '--csv', {str(tmp_path / 'p.csv')!r}]); "
              "print('gtsam' in sys.modules); sys.exit(code)")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "prediction (60 recorded poses" in done.stdout and done.stdout.strip().endswith("False")
