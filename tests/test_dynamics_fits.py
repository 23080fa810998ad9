"""Clamping (spring constants, backlash) and friction (eq. 3.6) fits: recovery, files, CLI."""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from graphcal import load_robot
from graphcal.cli import build_parser
from graphcal.data.dataset import load_dataset
from graphcal.dynamics.clamping import dynamics_toml, fit_clamping, fit_clamping_joint
from graphcal.dynamics.data import load_clamping, load_friction
from graphcal.dynamics.friction import FRICTION_NAMES, FrictionParameters, fit_friction, friction_torque
from graphcal.errors import DatasetError, GraphcalError
from graphcal.report.result_figures import friction_figure
from graphcal.simulation.dynamics import DEFAULT_FRICTION, simulate_clamping, simulate_friction
from graphcal.simulation.shadow import SimulationSpec, simulate

from .helpers import one_line_error

#: Thesis Table 5.1, rad/(N m), motor side.
TABLE_5_1 = (0.056, 0.077, 0.095, 0.089, 0.373, 2.647)
#: Backlash, rad (motor side): 0.2-0.3 mrad on the joint side with the IRB 140's gear ratios.
BACKLASH = (0.03, 0.03, 0.025, 0.02, 0.02, 0.02)


def _parser() -> argparse.ArgumentParser:
    return build_parser()


def _run(*argv: str) -> int:
    args = _parser().parse_args([str(a) for a in argv])
    return args.func(args)


# ------------------------------------------------------------------ clamping
@pytest.mark.parametrize("seed", [1, 2])
def test_clamping_recovers_table_5_1_and_backlash_within_3_std(tmp_path, seed):
    path = simulate_clamping(TABLE_5_1, BACKLASH, np.random.default_rng(seed), tmp_path / "c.csv").path
    result = fit_clamping(path)
    assert [f.joint for f in result.fits] == [1, 2, 3, 4, 5, 6]
    for f, k, b in zip(result.fits, TABLE_5_1, BACKLASH, strict=True):
        assert abs(f.k - k) < 3 * f.k_std, (f.joint, f.k, f.k_std, k)
        assert abs(f.backlash - b) < 3 * f.backlash_std, (f.joint, f.backlash, f.backlash_std, b)
        assert abs(f.phi0) < 3 * f.phi0_std
        assert f.k_std / k < 0.01 and f.backlash_std / b < 0.05  # informative, not absurd
        assert 0.5 * f.n_samples < f.n_points < f.n_samples
        # the residual is the simulated noise: 1 % of max torque = 0.2 rad * 1 % of motor position
        assert f.residual_rms == pytest.approx(0.2 * 0.01, rel=0.15)


def test_clamping_std_is_honest_over_seeds():
    """Normalised errors (fit - truth) / std have an rms near 1 over many seeds."""
    z = []
    for seed in range(10, 20):
        data = simulate_clamping(TABLE_5_1, BACKLASH, np.random.default_rng(seed))
        for f, k, b in zip(fit_clamping(data).fits, TABLE_5_1, BACKLASH, strict=True):
            z += [(f.k - k) / f.k_std, (f.backlash - b) / f.backlash_std]
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.7 < rms < 1.4, rms
    assert abs(float(np.mean(z))) < 0.4


def test_position_regression_is_exact_without_torque_noise():
    data = simulate_clamping(TABLE_5_1, BACKLASH, np.random.default_rng(3), torque_noise=0.0, position_noise=1e-6)
    for regress in ("torque", "position"):
        for f, k, b in zip(fit_clamping(data, regress=regress).fits, TABLE_5_1, BACKLASH, strict=True):
            assert f.k == pytest.approx(k, rel=1e-4) and f.backlash == pytest.approx(b, rel=1e-3)
            assert f.regress == regress


def test_clamping_band_and_threshold():
    rng = np.random.default_rng(4)
    data = simulate_clamping(TABLE_5_1[:1], BACKLASH[:1], rng, max_torque=[2.0])
    wide = fit_clamping(data, band=0.6).fits[0]
    narrow = fit_clamping(data, band=0.2).fits[0]
    assert wide.threshold == pytest.approx(0.6 * np.abs(data.torque).max())
    assert wide.n_points < narrow.n_points
    fixed = fit_clamping(data, threshold={1: 0.5}).fits[0]
    assert fixed.threshold == 0.5
    with pytest.raises(DatasetError, match="joint 1: .* at least 3 on each side"):
        fit_clamping_joint(data.position, np.abs(data.torque), source="x.csv")
    with pytest.raises(GraphcalError, match="band must be a fraction"):
        fit_clamping(data, band=1.5)


def test_negative_slope_is_refused():
    data = simulate_clamping(TABLE_5_1[:1], BACKLASH[:1], np.random.default_rng(5))
    with pytest.raises(DatasetError, match="not positive.*check the signs"):
        fit_clamping_joint(-data.position, data.torque, source="x.csv")


def test_a_sweep_that_does_not_move_is_refused():
    tau = np.concatenate([np.linspace(0.5, 1, 5), -np.linspace(0.5, 1, 5)])
    phi = np.linspace(-1, 1, 10)
    message = "x.csv: joint 4: motor position and torque do not vary independently"
    with pytest.raises(DatasetError, match=message):
        fit_clamping_joint(np.full(10, 0.3), tau, joint=4, source="x.csv")  # position stuck
    with pytest.raises(DatasetError, match=message):
        fit_clamping_joint(phi, np.sign(tau), joint=4, regress="position", source="x.csv")  # torque stuck


def test_dynamics_block_loads_as_a_dataset_dynamics(tmp_path):
    robot = load_robot("irb140")
    result = fit_clamping(simulate_clamping(TABLE_5_1, BACKLASH, np.random.default_rng(6)))
    block = dynamics_toml(result, robot, source="c.csv")
    parsed = tomllib.loads(block)["dynamics"]
    assert parsed["gear_ratio"] == list(robot.gear_ratio)
    np.testing.assert_allclose(parsed["spring_constant"], [f.k for f in result.fits], rtol=1e-5)
    np.testing.assert_allclose(parsed["backlash"], [f.backlash for f in result.fits], rtol=1e-5)
    # the block is what experiment.toml's loader takes: spring constants and their sigmas
    sim = simulate(SimulationSpec(n_poses=30, seed=3, gravity=True, write_dynamics=False))
    root = sim.write(tmp_path / "ds")
    with (root / "experiment.toml").open("a") as fh:
        fh.write("\n" + block)
    dyn = load_dataset(root).dynamics
    np.testing.assert_allclose(dyn.spring_constant, [f.k for f in result.fits], rtol=1e-5)
    np.testing.assert_allclose(dyn.spring_constant_sigma, [f.k_std for f in result.fits], rtol=1e-2)
    assert dyn.gear_ratio == robot.gear_ratio
    # without a robot there is no gear ratio; a partial fit cannot make a block
    assert "gear_ratio" not in dynamics_toml(result)
    with pytest.raises(DatasetError, match=r"no clamping fit for joint\(s\) 2, 3, 4, 5, 6"):
        dynamics_toml(result.fits[:1], robot)


# ------------------------------------------------------------------ friction
def _assert_recovered(result, truth):
    for f, p in zip(result.fits, truth, strict=True):
        assert f.converged, f.message
        assert not f.at_bound
        est, std, true = f.parameters.as_array(), f.std.as_array(), p.as_array()
        for name, e, s, t in zip(FRICTION_NAMES, est, std, true, strict=True):
            assert abs(e - t) < 3 * s, (f.joint, name, e, s, t)
            assert s < 0.1 * abs(t), (f.joint, name, s, t)


@pytest.mark.parametrize("seed", [1, 2])
def test_friction_recovers_eq_3_6_within_3_std(tmp_path, seed):
    data = simulate_friction(DEFAULT_FRICTION, np.random.default_rng(seed), tmp_path / "f.csv")
    result = fit_friction(data.path)
    assert [f.joint for f in result.fits] == [1, 2, 3, 4, 5, 6]
    _assert_recovered(result, DEFAULT_FRICTION)
    for f, p in zip(result.fits, DEFAULT_FRICTION, strict=True):
        assert f.residual_rms == pytest.approx(0.02 * (p.fc + p.fs), rel=0.15)


def test_friction_std_is_honest_over_seeds():
    z = []
    for seed in range(10, 16):
        result = fit_friction(simulate_friction(DEFAULT_FRICTION[:3], np.random.default_rng(seed)))
        for f, p in zip(result.fits, DEFAULT_FRICTION[:3], strict=True):
            z.append((f.parameters.as_array() - p.as_array()) / f.std.as_array())
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.6 < rms < 1.5, rms


def test_friction_from_a_joint_subset_and_noise_free():
    truth = {2: FrictionParameters(0.45, 0.25, 6.0, 1.2, 1.8e-3)}
    data = simulate_friction(truth, np.random.default_rng(0), torque_noise=1e-6, velocity_noise=0.0)
    f = fit_friction(data).fit(2)
    np.testing.assert_allclose(f.parameters.as_array(), truth[2].as_array(), rtol=1e-4)
    v = np.linspace(-50, 50, 11)
    np.testing.assert_allclose(f.parameters.torque(v), friction_torque(v, truth[2].as_array()), atol=1e-6)
    assert friction_torque(np.array([0.0]), truth[2].as_array())[0] == 0.0


def test_friction_zero_velocity_rows_are_left_out(tmp_path):
    data = simulate_friction(DEFAULT_FRICTION[:1], np.random.default_rng(0))
    path = data.write(tmp_path / "f.csv")
    with path.open("a") as fh:
        fh.write("1,0.0,0.7\n1,0,-0.2\n")
    f = fit_friction(path).fits[0]
    assert f.n_zero == 2 and f.n_points == data.joint.size


def test_friction_too_few_speeds(tmp_path):
    path = tmp_path / "f.csv"
    path.write_text("joint,velocity,torque\n" + "".join(f"3,{v},{0.1 * v}\n" for v in (1, 1, -1, -1, 2, 2, -2)))
    with pytest.raises(DatasetError, match="joint 3: 7 moving sample.* 2 distinct speed"):
        fit_friction(path)


def test_friction_figure_has_units():
    result = fit_friction(simulate_friction(DEFAULT_FRICTION[:2], np.random.default_rng(0)))
    fig = friction_figure(result)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 2
    for ax in axes:
        assert ax.get_xlabel() == "motor velocity [rad/s]" and ax.get_ylabel() == "motor torque [N m]"


def test_results_speak_the_protocol(tmp_path):
    clamping = fit_clamping(simulate_clamping(TABLE_5_1[:2], 0.02, np.random.default_rng(0)))
    df = clamping.table()
    assert list(df.index) == [1, 2] and df.index.name == "joint"
    assert df.loc[2, "k"] == clamping.fit(2).k and df.loc[1, "backlash"] == clamping.fit(1).backlash  # SI
    assert clamping.report().startswith("clamping fit: <clamping data>") and "robot k" in clamping.report(
        load_robot("irb140"))
    assert "<pre>clamping fit" in clamping._repr_html_() and "<table" in clamping._repr_html_()
    friction = fit_friction(simulate_friction(DEFAULT_FRICTION[:2], np.random.default_rng(0)))
    df = friction.table()
    assert list(df.index) == [1, 2] and list(df.columns[:5]) == list(FRICTION_NAMES)
    assert df.loc[2, "Fc"] == friction.fit(2).parameters.fc and df.loc[1, "Fv_std"] == friction.fit(1).std.fv
    assert friction.report().startswith("friction fit: <friction data>")
    path = friction.write_json(tmp_path / "f.json")
    written = json.loads(path.read_text())
    written.pop("provenance", None)  # graphcal version, command, time: outside the deterministic part
    assert written == json.loads(json.dumps(friction.to_json()))


# ------------------------------------------------------------------- files
def _clamping_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "clamp.csv"
    path.write_text(text)
    return path


GOOD = "joint,motor_position,motor_torque\n1,0.1,1.0\n1,0.2,2.0\n"


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("", ["clamp.csv", "empty file", "joint, motor_position, motor_torque"]),
        ("joint,motor_position,motor_torque\n", ["clamp.csv", "header but no data rows"]),
        ("joint,motor_position,torque\n1,0.1,1.0\n", ["clamp.csv", "column 'motor_torque'", "missing"]),
        ("joint,motor_position,motor_torque\n1,0.1,1.0\n1,abc,2.0\n",
         ["clamp.csv", "row 2 (line 3)", "column 'motor_position'", "'abc' is not a finite number"]),
        ("joint,motor_position,motor_torque\n1,0.1,1.0\n\n1,0.2,nan\n",
         ["row 2 (line 4)", "column 'motor_torque'", "not a finite number"]),  # a blank line is no row
        ("joint,motor_position,motor_torque\n0,0.1,1.0\n", ["row 1 (line 2)", "column 'joint'", "1-based integer"]),
        ("joint,motor_position,motor_torque\n1.5,0.1,1.0\n", ["row 1 (line 2)", "column 'joint'"]),
        ("joint,motor_position,motor_torque\n1,0.1\n", ["row 1 (line 2)", "has 2 fields, the header has 3"]),
        ("joint,joint,motor_position,motor_torque\n1,1,0.1,1.0\n", ["duplicate column 'joint'"]),
        ("joint,time,motor_position,motor_torque\n1,x,0.1,1.0\n", ["row 1 (line 2)", "column 'time'"]),
    ],
    ids=["empty", "header-only", "missing-column", "non-numeric", "nan-after-blank-line", "joint-zero",
         "joint-fraction", "ragged", "duplicate", "bad-time"],
)
def test_bad_clamping_file_gives_one_line_error(tmp_path, text, fragments):
    path = _clamping_file(tmp_path, text)
    with pytest.raises(DatasetError) as info:
        load_clamping(path)
    message = str(info.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_bad_friction_file_and_missing_file(tmp_path):
    path = tmp_path / "f.csv"
    path.write_text("joint,velocity\n1,0.5\n")
    with pytest.raises(DatasetError, match=r"f.csv: column 'torque': missing from the header"):
        load_friction(path)
    path.write_text("joint,velocity,torque\n1,0.5,0.2\n1,fast,0.3\n")
    with pytest.raises(DatasetError, match=r"row 2 \(line 3\), column 'velocity': 'fast' is not a finite number"):
        load_friction(path)
    with pytest.raises(DatasetError, match="nope.csv: friction file not found"):
        load_friction(tmp_path / "nope.csv")
    path.write_bytes(b"joint,velocity,torque\n1,\xff,0.2\n")
    with pytest.raises(DatasetError, match="not a UTF-8 text file"):
        load_friction(path)


def test_files_round_trip_and_keep_extra_columns_out(tmp_path):
    data = simulate_clamping(TABLE_5_1[:2], 0.01, np.random.default_rng(0), tmp_path / "c.csv")
    back = load_clamping(tmp_path / "c.csv")
    np.testing.assert_array_equal(back.position, data.position)
    np.testing.assert_array_equal(back.torque, data.torque)
    np.testing.assert_array_equal(back.time, data.time)
    assert back.joints == (1, 2) and back.rows[0] == 1
    path = _clamping_file(tmp_path, "note,motor_torque,joint,motor_position\nx,1.0,2,0.1\n")
    loaded = load_clamping(path)
    assert loaded.joints == (2,) and loaded.time is None and loaded.torque[0] == 1.0


# --------------------------------------------------------------------- CLI
def test_cli_simulate_and_fit_clamping(tmp_path, capsys):
    csv_path, toml_path = tmp_path / "c.csv", tmp_path / "dyn.toml"
    assert _run("simulate-clamping", csv_path, "--robot", "irb140", "--seed", "3") == 0
    assert _run("clamping", csv_path, "--robot", "irb140", "--band", "0.25", "--toml", toml_path) == 0
    out = capsys.readouterr().out
    assert "k [rad/(N m)]" in out and "backlash [mrad]" in out and "25% of each joint's max |tau|" in out
    assert "[dynamics]" in out and f"wrote {toml_path}" in out
    dyn = tomllib.loads(toml_path.read_text())["dynamics"]
    assert dyn["gear_ratio"] == [118, 118, 100, 60, 60, 40]
    k, sk, b = map(np.asarray, (dyn["spring_constant"], dyn["spring_constant_sigma"], dyn["backlash"]))
    assert np.all(np.abs(k - TABLE_5_1) < 3 * sk)
    np.testing.assert_allclose(b, 0.02, rtol=0.15)
    lines = [ln for ln in out.splitlines() if ln.strip().startswith(("1 ", "6 "))]
    assert len(lines) == 2 and "+/-" in lines[0]


def test_cli_clamping_regress_position_without_robot(tmp_path, capsys):
    csv_path = tmp_path / "c.csv"
    assert _run("simulate-clamping", csv_path, "--backlash", "0.01,0.01,0.01,0.01,0.01,0.01") == 0
    assert _run("clamping", csv_path, "--regress", "position") == 0
    out = capsys.readouterr().out
    assert "motor position regressed on motor torque" in out and "gear_ratio" not in out


def test_cli_simulate_and_fit_friction(tmp_path, capsys):
    csv_path, png, out_json = tmp_path / "f.csv", tmp_path / "f.png", tmp_path / "f.json"
    assert _run("simulate-friction", csv_path, "--seed", "2") == 0
    assert _run("friction", csv_path, "--plot", png, "--json", out_json) == 0
    out = capsys.readouterr().out
    for text in ("joint 1:", "joint 6:", "Fc", "Fs", "vs", "alpha", "Fv", "N m s/rad", "rad/s", "+/-"):
        assert text in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads(out_json.read_text())
    assert doc["units"]["Fv"] == "N m s/rad"
    j2 = doc["joints"]["2"]
    for name, p in zip(FRICTION_NAMES, DEFAULT_FRICTION[1].as_array(), strict=True):
        assert abs(j2[name]["value"] - p) < 3 * j2[name]["stddev"]


def test_cli_errors_are_graphcal_errors(tmp_path):
    bad = _clamping_file(tmp_path, "joint,motor_position\n1,0.1\n")
    with pytest.raises(DatasetError, match="column 'motor_torque'"):
        _run("clamping", bad)
    with pytest.raises(GraphcalError, match="directory .* does not exist"):
        _run("clamping", bad, "--toml", tmp_path / "no" / "dyn.toml")
    with pytest.raises(GraphcalError, match="unknown robot 'irb9'"):
        _run("simulate-clamping", tmp_path / "c.csv", "--robot", "irb9")
    with pytest.raises(GraphcalError, match="--backlash needs one value or 6"):
        _run("simulate-clamping", tmp_path / "c.csv", "--backlash", "0.1,0.2")
    with pytest.raises(SystemExit):
        _parser().parse_args(["clamping", str(bad), "--band", "2"])


# ------------------------------------------------- unit mistakes (issue 15, item 2)
def test_clamping_file_in_degrees_is_refused(tmp_path, capsys):
    """A clamping sweep of +-0.2 rad written in degrees spans 23 "rad" with the tool clamped."""
    data = simulate_clamping(TABLE_5_1, 0.02, np.random.default_rng(0))
    path = tmp_path / "clamp_deg.csv"
    text = ["joint,motor_position,motor_torque"] + [
        f"{j},{float(np.degrees(p))!r},{float(t)!r}" for j, p, t in zip(data.joint, data.position, data.torque,
                                                                        strict=True)]
    path.write_text("\n".join(text) + "\n")
    one_line_error(capsys, ["clamping", path], "clamp_deg.csv", "column 'motor_position'", "joint 1",
                   "looks like degrees; the file must be in rad")
    # the same sweep in rad loads
    assert load_clamping(data.write(tmp_path / "clamp_rad.csv")).joints == (1, 2, 3, 4, 5, 6)


def test_friction_file_in_degrees_is_refused(tmp_path, capsys):
    """A sweep up to 300 rad/s is 17,000 "rad/s" in degrees per second: faster than any robot motor."""
    data = simulate_friction(DEFAULT_FRICTION[:2], np.random.default_rng(0))
    path = tmp_path / "friction_deg.csv"
    text = ["joint,velocity,torque"] + [f"{j},{float(np.degrees(v))!r},{float(t)!r}"
                                        for j, v, t in zip(data.joint, data.velocity, data.torque, strict=True)]
    path.write_text("\n".join(text) + "\n")
    line = one_line_error(capsys, ["friction", path], "friction_deg.csv", "column 'velocity'", "rad/s",
                          "looks like degrees; the file must be in rad/s")
    assert "row " in line and "(line " in line
    assert load_friction(data.write(tmp_path / "friction_rad.csv")).joints == (1, 2)


def test_a_wild_value_is_not_called_degrees(tmp_path):
    """A value beyond the limit even as degrees is a bad value, not a unit mistake."""
    path = _clamping_file(tmp_path, GOOD + "1,1e300,3.0\n")
    with pytest.raises(DatasetError, match=r"row 3 \(line 4\), column 'motor_position'.*not a plausible value"):
        load_clamping(path)


def test_tab_separated_clamping_file_gets_a_hint(tmp_path):
    path = _clamping_file(tmp_path, GOOD.replace(",", "\t"))
    with pytest.raises(DatasetError, match="line 1: .*looks tab-separated: graphcal reads comma-separated CSV"):
        load_clamping(path)
