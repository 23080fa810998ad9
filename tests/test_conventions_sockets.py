"""Modified DH, Hayati beta, seven joints, socket (point) constraints, the Panda and its real data."""

from __future__ import annotations

import math
from pathlib import Path

import gtsam
import numpy as np
import pytest
from gtsam.utils.numerical_derivative import numericalDerivative11
from hypothesis import given, settings
from hypothesis import strategies as st

from factors.point import PointBatch
from graphcal import jacobians, load_robot, tool_positions
from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.data.sockets import import_sockets
from graphcal.errors import SolveError
from graphcal.estimation.graph import STATE_KEY, resolve_fixed
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.robot.ik import position_ik
from graphcal.robot.model import RobotModel
from graphcal.studies.crossval import block_cv_score, crossval, fixture_groups, restrict, select_fixed

from .helpers import random_joints

REAL = Path(__file__).resolve().parent / "data" / "mukca" / "panda_2"  # vendored, MIT (data/mukca/LICENSE)


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _t(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def reference_point(model: RobotModel, q):
    """The contract's per-joint formulas, multiplied out one pose at a time."""
    t = np.eye(4)
    for i in range(model.n_joints):
        a, al, d, th, be = model.a[i], model.alpha[i], model.d[i], model.theta[i], model.beta[i]
        if model.convention[i] == "dh":
            t = t @ _rz(q[i] + th) @ _t(0, 0, d) @ _t(a, 0, 0) @ _rx(al) @ _ry(be)
        else:  # Craig: Rot_x(alpha) Trans_x(a) Rot_y(beta) Rot_z(q + theta) Trans_z(d)
            t = t @ _rx(al) @ _t(a, 0, 0) @ _ry(be) @ _rz(q[i] + th) @ _t(0, 0, d)
    return (t @ np.append(model.tool, 1.0))[:3]


def _hayati_irb140():
    """IRB140 with a Hayati beta on joint 2 (its axis is parallel to joint 3's)."""
    from dataclasses import replace

    m = load_robot("irb140")
    return replace(m, beta=(0, 1.5e-3, 0, 0, 0, 0), has_beta=(False, True, False, False, False, False))


def _mixed_model():
    from dataclasses import replace

    m = load_robot("panda")
    return replace(m, convention=("mdh", "dh", "mdh", "dh", "mdh", "mdh", "dh"),
                   beta=(0, 0, 2e-3, 0, -1e-3, 0, 0), has_beta=(False, False, True, False, True, False, False))


@pytest.mark.parametrize("make", [lambda: load_robot("panda"), _hayati_irb140, _mixed_model],
                         ids=["panda-mdh", "irb140-hayati", "mixed-7"])
def test_forward_matches_independent_formula(make):
    model = make()
    q = random_joints(model, 60, seed=11)
    ref = np.array([reference_point(model, qk) for qk in q])
    assert np.max(np.abs(tool_positions(model, q) - ref)) < 1e-12


def test_panda_matches_frankas_recorded_tcp():
    """The Panda model reproduces the robot's own TCP (hole_*_pose.csv, flange + hand) to < 1 mm."""
    model = load_robot("panda").with_parameters(tool_z=0.107 + 0.1034)
    q = np.loadtxt(REAL / "front_center" / "hole_0.csv", delimiter=",")
    pose = np.loadtxt(REAL / "front_center" / "hole_0_pose.csv", delimiter=",")
    assert np.max(np.abs(tool_positions(model, q) - pose[: len(q), :3])) < 1e-3


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), which=st.sampled_from(["panda", "hayati", "mixed"]))
def test_jacobians_match_finite_differences_all_conventions(seed, which):
    rng = np.random.default_rng(seed)
    base = {"panda": lambda: load_robot("panda"), "hayati": _hayati_irb140, "mixed": _mixed_model}[which]()
    model = base.with_errors({n: rng.normal(0, 0.01) for n in base.parameter_names})
    q = random_joints(model, 5, seed=seed % 1000)
    names = model.parameter_names
    jac = jacobians(model, q, names)
    h = 1e-6
    for c, name in enumerate(names):
        v = model.value(name)
        fd = (tool_positions(model.with_parameters({name: v + h}), q)
              - tool_positions(model.with_parameters({name: v - h}), q)) / (2 * h)
        assert np.max(np.abs(jac.parameters[:, :, c] - fd)) < 1e-7, name
    for j in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[j] = h
        fd = (tool_positions(model, q + dq) - tool_positions(model, q - dq)) / (2 * h)
        assert np.max(np.abs(jac.joints[:, :, j] - fd)) < 1e-7


def test_point_factor_jacobians():
    model = load_robot("panda")
    names = model.parameter_names
    q = random_joints(model, 3, seed=1)

    def point_model(theta, part=slice(None)):
        jac = jacobians(model.with_parameters(dict(zip(names, theta.tolist(), strict=True))), q[part], names)
        return jac.position, jac.parameters

    p = len(names)
    batch = PointBatch(point_model, STATE_KEY, p + 3, slice(0, p), model.parameter_vector(names), {0: p},
                       np.zeros(3, int))
    x = np.concatenate([model.parameter_vector(names) + np.random.default_rng(0).normal(0, 1e-3, p), [0.4, 0.1, 0.2]])
    cov = np.diag([1e-8, 2e-8, 3e-8])

    def values(z):
        v = gtsam.Values()
        v.insert(STATE_KEY, np.asarray(z, dtype=float))
        return v

    for k in range(3):
        f = batch.factor(k, gtsam.noiseModel.Gaussian.Covariance(cov))

        def err(z, f=f):
            return f.unwhitenedError(values(z))

        ball = tool_positions(model.with_parameters(dict(zip(names, x[:p].tolist(), strict=True))), q[k : k + 1])[0]
        np.testing.assert_allclose(err(x), ball - x[p:], atol=1e-12)  # p - c from the forward kinematics
        a, _ = f.linearize(values(x)).jacobian()
        whitened_numeric = np.linalg.inv(np.linalg.cholesky(cov)) @ numericalDerivative11(err, x, 1e-6)
        np.testing.assert_allclose(np.abs(a), np.abs(whitened_numeric), rtol=1e-5, atol=1e-3)


def _socket_dataset(tmp_path, true: RobotModel, nominal_name: str, sockets, n_per: int, noise: float, seed: int,
                    seat: float = 0.0):
    """Write a socket dataset: the true robot's ball in each socket (off its centre by N(0, seat) per axis),
    joints with noise."""
    import tomli_w

    rng = np.random.default_rng(seed)
    model = load_robot(nominal_name)
    rows, fixtures = [], []
    for fid, c in enumerate(sockets):
        found = []
        while len(found) < n_per:
            q0 = rng.uniform(np.asarray(model.lower) * 0.8, np.asarray(model.upper) * 0.8, (4 * n_per, model.n_joints))
            q0[:, 3] = rng.uniform(-2.8, -0.5, 4 * n_per)
            q0[:, 5] = rng.uniform(0.5, 3.2, 4 * n_per)
            target = np.asarray(c) + rng.normal(0, seat, (len(q0), 3)) if seat else np.broadcast_to(c, (len(q0), 3))
            q, ok = position_ik(true, target, q0, tol=1e-12)
            ok &= true.within_limits(q, tol=-0.02)
            found.extend(q[ok])
        q = np.array(found[:n_per]) + rng.normal(0, noise, (n_per, model.n_joints))
        rows += [list(qk) + [fid] for qk in q]
        guess = np.asarray(c) + rng.normal(0, 3e-3, 3)
        fixtures.append({"id": fid, "centre": guess.tolist(), "kind": "socket", "group": f"board{fid // 2}"})
    d = tmp_path / "sockets"
    d.mkdir()
    exp = {"robot": nominal_name, "joints": {"noise_sigma": noise}, "fixture": fixtures,
           "fixture_distance": [{"between": [2 * b, 2 * b + 1],
                                 "distance": float(np.linalg.norm(np.subtract(sockets[2 * b], sockets[2 * b + 1]))),
                                 "sigma": 1e-6} for b in range(len(sockets) // 2)]}
    (d / "experiment.toml").write_text(tomli_w.dumps(exp))
    header = ",".join([f"q{i + 1}" for i in range(model.n_joints)] + ["fixture"])
    (d / "poses.csv").write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in r[:-1]) + f",{r[-1]}"
                                                             for r in rows) + "\n")
    return d


def test_socket_constraint_recovers_seven_axis_errors(tmp_path):
    nominal = load_robot("panda")
    fixed = set(nominal.fixed_default)
    rng = np.random.default_rng(4)
    errors = {n: rng.normal(0, 3e-4 if n[0] in "ad" and not n.startswith("alpha") else 5e-4)
              for n in nominal.parameter_names if n not in fixed and not n.startswith("tool")}
    errors.update(tool_x=1e-3, tool_y=-5e-4)
    true = nominal.with_errors(errors)
    sockets = [(0.45, 0.2, 0.1), (0.45, 0.25, 0.1), (0.3, -0.35, 0.2), (0.35, -0.35, 0.2),
               (0.55, 0.0, 0.35), (0.55, 0.05, 0.35)]
    ds = load_dataset(_socket_dataset(tmp_path, true, "panda", sockets, 40, 2e-5, seed=5))
    result = solve(ds, SolveOptions(robust="none"))
    assert result.converged, result.message
    z = [(result.identified.value(n) - true.value(n)) / s for n, s in zip(result.names, result.stddev, strict=True)
         if n in true.parameter_names]
    assert len(z) == len(result.layout.free) and np.max(np.abs(z)) < 4
    assert result.to_json()["model"]["convention"] == "mdh" and "dh" not in result.to_json()


def test_socket_seating_error_enters_the_noise_model(tmp_path):
    """Ball seated 0.1 mm (per axis) off the socket centre, 10 urad joint noise: with socket_sigma at that level
    the reduced chi-square is about 1 and the parameter errors match their std; joint noise alone is far too small."""
    nominal = load_robot("panda")
    rng = np.random.default_rng(7)
    errors = {n: rng.normal(0, 3e-4) for n in ("a2", "a3", "d3", "d5", "a7", "d7")}
    errors.update(theta2=4e-4, theta4=-6e-4, alpha3=3e-4, tool_x=5e-4)
    true = nominal.with_errors(errors)
    sockets = [(0.45, 0.2, 0.1), (0.45, 0.25, 0.1), (0.3, -0.35, 0.2), (0.35, -0.35, 0.2),
               (0.55, 0.0, 0.35), (0.55, 0.05, 0.35)]
    ds = load_dataset(_socket_dataset(tmp_path, true, "panda", sockets, 50, 1e-5, seed=8, seat=1e-4))
    seated = solve(ds, SolveOptions(robust="none", socket_sigma=1e-4))
    assert 0.8 < seated.reduced_chi2 < 1.25
    assert "100 um seating error per axis" in seated.report()
    z = np.array([(seated.identified.value(n) - true.value(n)) / s for n, s in zip(seated.names, seated.stddev,
                                                                                   strict=True)
                  if n in true.parameter_names])
    assert np.max(np.abs(z)) < 4 and 0.5 < np.sqrt(np.mean(z**2)) < 1.5
    joints_only = solve(ds, SolveOptions(robust="none", socket_sigma=0.0))
    assert joints_only.reduced_chi2 > 20
    with pytest.raises(SolveError, match="socket_sigma"):
        SolveOptions(socket_sigma=-1e-4)


def test_import_sockets_from_shared_real_data(tmp_path, capsys):
    out = tmp_path / "panda"
    assert main(["import-sockets", str(REAL), str(out), "--robot", "panda", "--distance", "0.05"]) == 0
    ds = load_dataset(out)
    assert ds.robot.name == "panda" and ds.robot.n_joints == 7
    assert len(ds.fixtures) == 18 and all(f.kind == "socket" for f in ds.fixtures)
    assert len(ds.fixture_distances) == 9 and all(d.distance == 0.05 for d in ds.fixture_distances)
    assert len(fixture_groups(ds)) == 9
    raw = sum(len(np.loadtxt(p, delimiter=",")) for p in REAL.glob("*/hole_[01].csv"))
    assert ds.n_poses == raw  # nothing dropped


def test_import_sockets_bad_input(tmp_path, capsys):
    bad = tmp_path / "raw" / "board"
    bad.mkdir(parents=True)
    (bad / "hole_0.csv").write_text("0,0,0,-1,0,1,0\n0,0,x,-1,0,1,0\n")
    assert main(["import-sockets", str(tmp_path / "raw"), str(tmp_path / "out")]) == 2
    assert "hole_1.csv" in capsys.readouterr().err
    (bad / "hole_1.csv").write_text("0,0,0,-1,0,1,0\n")
    assert main(["import-sockets", str(tmp_path / "raw"), str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "hole_0.csv: line 2, column 3: 'x' is not a finite number" in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_real_panda_calibration_and_crossvalidation(tmp_path):
    """Measured on the MUKCa Panda data (see the issue note for the numbers and the targets)."""
    ds = load_dataset(import_sockets(REAL, tmp_path / "panda"))
    result = solve(ds)
    assert result.converged
    assert result.residual_rms < 1e-3
    cv = crossval(ds, (1, 4), SolveOptions(noise="isotropic", isotropic_sigma=3e-4, robust="cauchy"))
    s = cv.by_train_size()
    print("\n" + cv.report())
    nominal = s.loc[1, "nominal_consistency_median_um"]
    assert nominal > 3000  # several millimetres
    assert s.loc[1, "consistency_median_um"] < nominal / 5
    assert s.loc[4, "consistency_median_um"] < s.loc[1, "consistency_median_um"]
    assert s.loc[4, "distortion_median_um"] < s.loc[4, "nominal_distortion_median_um"]


def test_block_cv_parameter_selection_uses_the_training_poses_only(tmp_path):
    """select_fixed: chosen from one placement alone, lowers its inner score, deterministic; crossval records it."""
    ds = load_dataset(import_sockets(REAL, tmp_path / "panda"))
    groups = fixture_groups(ds)
    one = restrict(ds, groups["mid_left"])
    options = SolveOptions(noise="isotropic", isotropic_sigma=3e-4, robust="cauchy")
    extra = select_fixed(one, options)
    free = tuple(n for n in ds.robot.parameter_names if n not in resolve_fixed(ds.robot, one, options))
    assert extra and set(extra) < set(free)
    kept = tuple(n for n in free if n not in extra)
    assert block_cv_score(one, kept) < block_cv_score(one, free)
    two = restrict(ds, groups["mid_left"] + groups["mid_right"])
    cv = crossval(two, (1,), options, select="block-cv")
    fold = cv.table().set_index("train").loc["mid_left"]
    assert fold["selected_fix"] == ",".join(extra) and fold["status"] == "converged"
    with pytest.raises(SolveError, match="select"):
        crossval(two, (1,), options, select="aic")


def test_import_sockets_leaves_nothing_when_the_data_fail_validation(tmp_path, capsys):
    board = tmp_path / "raw" / "b"
    board.mkdir(parents=True)
    row = "0,0,0,-1,0,1,0\n"
    (board / "hole_0.csv").write_text(row * 3)
    (board / "hole_1.csv").write_text(row + "0,0,0,-1,0,9,0\n")  # q6 = 9 rad: outside the limits
    assert main(["import-sockets", str(tmp_path / "raw"), str(tmp_path / "out")]) == 2
    assert "outside joint 6's limits" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def _independent_crossval(ds, sizes):
    """The independent least-squares fit (tests/independent_sockets.py) on graphcal's folds: (fold, test) -> m."""
    from graphcal.studies.crossval import folds

    from .independent_sockets import consistency, fit_sockets

    groups = fixture_groups(ds)
    names = list(groups)
    nominal = ds.robot.parameters()
    free = [n for n in ds.robot.parameter_names if n not in resolve_fixed(ds.robot, ds, SolveOptions())]
    out = {}
    for size in sizes:
        for train in folds(names, size):
            ids = [i for g in train for i in groups[g]]
            sel = np.isin(ds.fixture_id, ids)
            socket = np.searchsorted(sorted(ids), ds.fixture_id[sel])
            pairs = [(sorted(ids).index(d.between[0]), sorted(ids).index(d.between[1]), d.distance)
                     for d in ds.fixture_distances if set(d.between) <= set(ids)]
            values = fit_sockets(nominal, free, ds.robot.n_joints, ds.q[sel], socket, pairs)
            for test in names:
                if test not in train:
                    held = np.isin(ds.fixture_id, groups[test])
                    out[size, "+".join(train), test] = consistency(values, ds.robot.n_joints, ds.q[held],
                                                                   ds.fixture_id[held])
    return out


def test_real_panda_graphcal_against_an_independent_least_squares_fit(tmp_path):
    """Held-out consistency on the MUKCa Panda data: graphcal's default against plain least squares, same folds.

    The independent fit shares nothing with graphcal but the nominal values,
    the parameter list and the folds; its own forward kinematics agrees with
    graphcal's (checked here) so the comparison is of estimators only. With
    all parameters free the two are about equal here (graphcal's median is
    not above, its mean within 2 %) when d6 and theta6 were held; with them
    free by default (issue 17), graphcal's weak priors and estimated seating
    error make it at least as good in mean and median, trained on one
    placement and on four. The larger gain comes from choosing the
    parameters (next test).
    """
    ds = load_dataset(import_sockets(REAL, tmp_path / "panda"))
    from .independent_sockets import mdh_points

    m = ds.robot
    assert np.max(np.abs(mdh_points(np.array(m.a), np.array(m.alpha), np.array(m.d), np.array(m.theta),
                                    m.tool, ds.q) - tool_positions(m, ds.q))) < 1e-12
    # the default free set no longer holds d6 and theta6: the data see them away from nominal
    assert {"d6", "theta6"} <= set(solve(ds).layout.free)
    assert {"d6", "theta6"} <= set(ds.robot.parameter_names) - set(resolve_fixed(ds.robot, ds, SolveOptions()))
    ref = _independent_crossval(ds, (1, 4))
    cv = crossval(ds, (1, 4))
    t = cv.table()
    print("\n" + cv.report())
    for size in (1, 4):
        ours = t[t.train_size == size]
        theirs = np.array([ref[size, tr, te] for tr, te in zip(ours.train, ours.test, strict=True)])
        print(f"train on {size}: graphcal {ours.consistency.mean() * 1e6:.0f} / {ours.consistency.median() * 1e6:.0f} "
              f"um, independent least squares {theirs.mean() * 1e6:.0f} / {np.median(theirs) * 1e6:.0f} um "
              "(mean/median)")
        # at least as good with the same free set (weak priors, the estimated seating error, Huber)
        assert ours.consistency.median() <= np.median(theirs)
        assert ours.consistency.mean() <= theirs.mean()
        assert (ours.floor <= ours.consistency).all()  # nothing beats a placement fitted to itself
    # the fit to all placements at once, judged in-sample, sets what a held-out score can hope for
    assert np.median(list(cv.in_sample.values())) < t[t.train_size == 4].consistency.median()


def test_real_panda_block_cv_selection_beats_least_squares_trained_on_one_placement(tmp_path):
    """Trained on one placement, choosing the parameters by block cross-validation inside it generalises better
    than fitting all of them (graphcal default and the independent least squares), mean and median."""
    ds = load_dataset(import_sockets(REAL, tmp_path / "panda"))
    ref = _independent_crossval(ds, (1,))
    t = crossval(ds, (1,), select="block-cv").table()
    plain = crossval(ds, (1,)).table()
    theirs = np.array([ref[1, tr, te] for tr, te in zip(t.train, t.test, strict=True)])
    print(f"\ntrain on 1: block-cv {t.consistency.mean() * 1e6:.0f} / {t.consistency.median() * 1e6:.0f} um, "
          f"all parameters {plain.consistency.mean() * 1e6:.0f} / {plain.consistency.median() * 1e6:.0f} um, "
          f"independent least squares {theirs.mean() * 1e6:.0f} / {np.median(theirs) * 1e6:.0f} um (mean/median)")
    assert t.consistency.mean() < 0.95 * theirs.mean() and t.consistency.median() < 0.97 * np.median(theirs)
    assert t.consistency.mean() < 0.95 * plain.consistency.mean()
    assert (t.selected_fix != "").all()


def test_crossval_command_writes_table_json_and_plot(tmp_path, capsys):
    ds_dir = import_sockets(REAL, tmp_path / "panda")
    out_json, out_png = tmp_path / "cv.json", tmp_path / "cv.png"
    assert main(["crossval", str(ds_dir), "--by", "fixture-group", "--train-size", "1",
                 "--json", str(out_json), "--plot", str(out_png)]) == 0
    text = capsys.readouterr().out
    assert "floor mean/median" in text and "one fit to all 9 groups" in text
    assert text.splitlines()[-1].startswith("verdict: ok: trained on 1: calibrated ")  # far better than nominal
    import json

    data = json.loads(out_json.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert len(data["table"]) == 9 * 8 and set(data["in_sample"]) == set(fixture_groups(load_dataset(ds_dir)))
    assert all(r["floor"] <= r["consistency"] for r in data["table"])
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a plot that cannot be written leaves no JSON behind either
    out_json.unlink()
    assert main(["crossval", str(ds_dir), "--train-size", "1", "--json", str(out_json),
                 "--plot", str(tmp_path / "missing" / "cv.png")]) == 2
    assert not out_json.exists()


def test_socket_seating_error_is_estimated_from_the_residuals(tmp_path):
    """Ball seated 0.1 mm (per axis) off the socket centre: the default solve estimates the seating error
    (inlier reduced chi-square 1) and reports it with its std; a given one is used as given."""
    nominal = load_robot("panda")
    true = nominal.with_errors({"a2": 3e-4, "d5": -2e-4, "theta4": -6e-4, "tool_x": 5e-4})
    sockets = [(0.45, 0.2, 0.1), (0.45, 0.25, 0.1), (0.3, -0.35, 0.2), (0.35, -0.35, 0.2),
               (0.55, 0.0, 0.35), (0.55, 0.05, 0.35)]
    ds = load_dataset(_socket_dataset(tmp_path, true, "panda", sockets, 60, 1e-5, seed=9, seat=1e-4))
    result = solve(ds)
    assert result.converged, result.message
    seat, std = result.seating
    assert abs(seat - 1e-4) < 0.15e-4 and abs(seat - 1e-4) < 4 * std and 0 < std < 1e-5
    # re-solving re-estimates
    assert result.options.socket_sigma is None and abs(result.reduced_chi2_inliers - 1) < 0.01
    assert "estimated (inlier reduced chi-square 1)" in result.report()
    assert result.to_json()["socket_seating"] == {"sigma": seat, "stddev": std, "estimated": True}
    given = solve(ds, SolveOptions(socket_sigma=2e-4))
    assert given.seating == (2e-4, None) and given.to_json()["socket_seating"]["estimated"] is False
    assert "200.0 um per axis (given)" in given.report()


def test_the_seating_estimate_does_not_collapse_when_most_poses_are_beyond_3_sigma_at_zero_seating():
    """Seated 300 um off, joints read to 0.1 urad: at zero seating every row is thousands of sigma out, so the
    inlier statistic has no rows (undefined) or only the smallest few, and once read as "the joint noise
    explains it" (0). The estimate is the root the statistic crosses coming down from large seating errors."""
    from graphcal.estimation.seating import estimate_seating
    from graphcal.estimation.solve import inlier_reduced_chi2

    rng = np.random.default_rng(3)
    residual = rng.normal(0.0, 3e-4, (200, 3))
    joint_cov = np.broadcast_to(np.eye(3) * (0.5 * 1e-7) ** 2, (200, 3, 3))
    seat, std = estimate_seating(residual, joint_cov, 30, inlier_reduced_chi2)
    assert abs(seat - 3e-4) < 0.1 * 3e-4 and 0 < std < 3e-5
    # a few rows near zero at zero seating (the smallest of many) read as well explained there
    residual[:40] *= 1e-4
    seat, _ = estimate_seating(residual, joint_cov, 30, inlier_reduced_chi2)
    assert seat > 1e-4
    # the joint noise alone explaining the scatter still gives 0
    assert estimate_seating(rng.normal(0.0, 1e-8, (200, 3)), joint_cov * 4e4, 30, inlier_reduced_chi2)[0] == 0.0


def test_a_solve_of_sockets_seated_far_beyond_the_joint_noise_estimates_the_seating(tmp_path):
    nominal = load_robot("panda")
    true = nominal.with_errors({"a2": 3e-4, "d5": -2e-4})
    sockets = [(0.45, 0.2, 0.1), (0.45, 0.25, 0.1), (0.3, -0.35, 0.2), (0.35, -0.35, 0.2)]
    ds = load_dataset(_socket_dataset(tmp_path, true, "panda", sockets, 40, 1e-7, seed=5, seat=3e-4))
    result = solve(ds)
    seat, std = result.seating
    assert result.diagnostics.seating.estimated and 2e-4 < seat < 4e-4, result.seating
    assert abs(result.reduced_chi2_inliers - 1) < 0.05


def test_mixed_sphere_and_socket_data_estimate_the_noise_scale_and_the_seating_apart(tmp_path):
    """Sphere poses with their noise declared 5x too small and sockets seated 150 um off: the noise scale comes
    from the sphere poses and the seating error from the socket poses (not one soaking up the other), and the
    result's options re-solve to the same numbers."""
    from graphcal.estimation.options import options_from_json
    from graphcal.simulation.shadow import SimulationSpec, simulate

    errors = {"tool_x": -5.7e-3, "tool_y": -4.3e-3, "a2": 2e-4, "theta3": 1e-3}
    sim = simulate(SimulationSpec(robot="panda", n_poses=300, noise=1e-4, seed=4, errors=errors))
    path = sim.write(tmp_path / "mixed")
    rng = np.random.default_rng(7)
    rows = []
    for fid, c in {1: (0.45, 0.25, 0.05), 2: (0.45, -0.25, 0.05)}.items():
        q0 = sim.q_true[rng.choice(len(sim.q_true), 300)]
        q, ok = position_ik(sim.true, np.asarray(c) + rng.normal(0, 1.5e-4, (300, 3)), q0)
        q = q[ok & sim.true.within_limits(q, -0.01)][:120] + rng.normal(0, 1e-4, (120, 7))
        rows += [",".join([repr(float(v)) for v in r] + [str(fid)]) for r in q]
    lines = (path / "poses.csv").read_text().splitlines()
    body = [",".join(line.split(",")[:7] + ["0"]) for line in lines[1:]]
    (path / "poses.csv").write_text("\n".join([",".join(lines[0].split(",")[:7] + ["fixture"])] + body + rows) + "\n")
    toml = (path / "experiment.toml").read_text().replace("noise_sigma = 0.0001", "noise_sigma = 2e-05")
    for fid, c in {1: (0.45, 0.25, 0.05), 2: (0.45, -0.25, 0.05)}.items():
        g = np.asarray(c) + rng.normal(0, 2e-3, 3)
        toml += f'\n[[fixture]]\nid = {fid}\ncentre = {[float(v) for v in g]!r}\nkind = "socket"\n'
    (path / "experiment.toml").write_text(toml)
    ds = load_dataset(path)
    result = solve(ds)
    assert result.converged, result.message
    assert 4.0 < result.options.noise_scale < 6.0  # the sphere poses' 5x
    seat, std = result.seating
    assert abs(seat - 1.5e-4) < 4 * std and std < 2e-5
    assert len(result.outlier_list) < 5
    again = solve(ds, options_from_json(result.to_json()["options"]))
    assert again.seating[1] is not None  # estimated again, not taken as given
    assert np.max(np.abs(again.estimates - result.estimates) / result.stddev) < 0.05
