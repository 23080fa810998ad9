"""The base frame as the thesis measured it (5.5): circles of joints 1 and 2, axes from linear moves."""

from __future__ import annotations

import functools
import json
import math
import tomllib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from graphcal.cli import main
from graphcal.robot.files import load_robot
from graphcal.robot.kinematics import forward, link_frames
from graphcal.verification.base_frame import BaseFrame, base_frame_from_points, fit_circle, tcp_frames
from tests.helpers import one_line_error

SIGMA = 50e-6  # marker noise per axis, m
MODEL = load_robot("irb140")
LINE = 0.8  # length of each linear move, m
#: The thesis-like motions: joint 1 over 340 deg, joint 2 over 170 deg, the marker on link 2 300 mm towards axis 2.
THESIS_SPANS = ((-math.radians(170), math.radians(170)), (-math.radians(85), math.radians(85)))
THESIS_MARKERS = ((0.05, 0.3, 0.0), (-0.3, 0.0, 0.1))
#: A cell's motions: joint 1 over 300 deg (-150..150, clear of a fixture behind the robot), joint 2 over 140 deg
#: (-60..80, joint 3 set to keep the arm clear of the table); a marker on link 1 120 mm from axis 1 and 52 mm
#: above the base, one at the elbow 360 mm from axis 2.
CELL_SPANS = ((-math.radians(150), math.radians(150)), (-math.radians(60), math.radians(80)))
CELL_MARKERS = ((0.05, 0.3, 0.0), (0.0, 0.0, 0.1))


def _tracker_points(seed: int, n: int, sigma: float = SIGMA, spans=THESIS_SPANS, markers=THESIS_MARKERS):
    """A true base frame (tracker <- robot base), the tracker's points of the five motions and the joint
    readings at each point: a marker on link 1 while joint 1 turns over ``spans[0]`` (rad, from, to), on link 2
    while joint 2 turns over ``spans[1]``, the tool along base x, y, z (0.8 m each). The tracker's noise is
    isotropic, ``sigma`` per axis; the readings are exact."""
    rng = np.random.default_rng(seed)
    rotation = Rotation.from_rotvec(rng.normal(0.0, 0.3, 3)).as_matrix()
    translation = rng.uniform(-2.0, 2.0, 3)

    def measured(p):
        return p @ rotation.T + translation + rng.normal(0.0, sigma, p.shape)

    def marker(joint, span, offset):
        q = np.zeros((n, 6))
        q[:, joint] = np.linspace(*span, n)
        f = link_frames(MODEL, q)[:, joint]
        return f[:, :3, :3] @ np.asarray(offset) + f[:, :3, 3], q

    s = np.linspace(0.0, LINE, n)[:, None]
    start = np.array([0.4, -0.2, 0.3])
    points, joints = {}, {}
    for k, motion in enumerate(("joint1", "joint2")):
        p, joints[motion] = marker(k, spans[k], markers[k])
        points[motion] = measured(p)
    for k, axis in enumerate("xyz"):
        points[axis], joints[axis] = measured(start + s * np.eye(3)[k]), np.zeros((n, 6))
    return rotation, translation, points, joints


def _errors(n: int, seeds=range(20)):
    """Per seed the translation error (3,) m and rotation error (rotation vector, 3,) rad of the circles."""
    dt, dr = [], []
    for seed in seeds:
        rotation, translation, points, _ = _tracker_points(seed, n)
        frame = base_frame_from_points(points, MODEL)
        dt.append(frame.translation - translation)
        dr.append(Rotation.from_matrix(frame.rotation @ rotation.T).as_rotvec())
    return np.array(dt), np.array(dr)


def test_the_circles_recover_the_base_frame_to_a_few_times_the_marker_noise_over_sqrt_n():
    for n in (100, 400):
        dt, dr = _errors(n)
        unit = SIGMA / math.sqrt(n)
        rms_t, rms_r = np.sqrt(np.mean(dt**2, axis=0)), np.sqrt(np.mean(dr**2, axis=0))
        # per coordinate 1.5-3.2 sigma/sqrt(N): the axis-1 tilt over the 352 mm height, joint 2's 170 deg arc
        assert np.all(rms_t < 4.0 * unit), rms_t / unit
        assert np.all(rms_r * 1.0 < 4.0 * unit), rms_r / unit  # rad, over 1 m
    small, large = (np.sqrt(np.mean(_errors(n)[0] ** 2)) for n in (100, 400))
    assert 0.3 < large / small < 0.7  # 1/sqrt(N): four times the points, half the error


def test_noise_free_points_give_the_base_frame_exactly():
    rotation, translation, points, _ = _tracker_points(7, 30, sigma=0.0)
    frame = base_frame_from_points(points, MODEL)
    np.testing.assert_allclose(frame.translation, translation, atol=1e-12)
    np.testing.assert_allclose(frame.rotation, rotation, atol=1e-12)
    assert frame.axis_tilt < 1e-9
    without_z = base_frame_from_points({k: v for k, v in points.items() if k != "z"}, MODEL)
    np.testing.assert_allclose(without_z.rotation, rotation, atol=1e-12)


@functools.lru_cache(maxsize=None)
def _joint_fits(n: int, seeds: int = 200, method: str = "joints"):
    """Over ``seeds`` simulated cells (CELL_SPANS, CELL_MARKERS): the errors (seeds, 6) of the translation (m) and
    rotation (rotation vector, rad), both in tracker axes, the translation errors in the base axes (seeds, 3), and
    the fit's reported stds (seeds, 6) and those of the translation in base axes (seeds, 3)."""
    errors, base, std, base_std = [], [], [], []
    for seed in range(seeds):
        rotation, translation, points, joints = _tracker_points(seed, n, spans=CELL_SPANS, markers=CELL_MARKERS)
        frame = base_frame_from_points(points, MODEL, joints=joints, method=method)
        dt = frame.translation - translation
        errors.append([*dt, *Rotation.from_matrix(frame.rotation @ rotation.T).as_rotvec()])
        base.append(rotation.T @ dt)
        if frame.covariance is not None:
            std.append(frame.std)
            base_std.append(np.sqrt(np.diag(rotation.T @ frame.covariance[:3, :3] @ rotation)))
    return tuple(np.array(a) for a in (errors, base, std, base_std))


def _rms(a):
    return np.sqrt(np.mean(np.asarray(a) ** 2, axis=0))


def test_the_joint_fit_recovers_the_base_frame_to_its_predicted_std_near_the_marker_noise_over_sqrt_n():
    # the angular bound: each base axis is seen turning by two of the three linear moves, each a lever of
    # LINE/sqrt(12) rms along it
    angular = math.sqrt(12.0) / LINE / math.sqrt(2.0)  # rad per (sigma/sqrt(N) m)
    for n in (100, 400):
        errors, base, std, base_std = _joint_fits(n)
        unit = SIGMA / math.sqrt(n)
        rms_t, rms_r, predicted = _rms(errors[:, :3]), _rms(errors[:, 3:]), _rms(std)
        # the empirical error is the predicted one (200 seeds: 5 % sampling error on an rms, 1.15 is 3 of them)
        assert np.all(rms_t <= 1.15 * predicted[:3]), (rms_t / unit, predicted[:3] / unit)
        assert np.all(rms_r <= 1.15 * predicted[3:]), (rms_r / unit, predicted[3:] / unit)
        # across axis 1 (base x, y, seen by joint 1's 300 deg arc and axis 2) the marker noise over sqrt(N);
        # along it (base z, seen only by joint 2's 140 deg arc, whose centre its radius and phase blur) 1.6 times
        in_plane, along = _rms(base_std)[:2] / unit, _rms(base_std)[2] / unit
        assert np.all(in_plane <= 1.1) and along <= 1.7, (in_plane, along)
        assert np.all(_rms(base) <= 1.15 * _rms(base_std)), (_rms(base) / unit, _rms(base_std) / unit)
        assert np.all(predicted[3:] <= angular * unit) and np.all(rms_r <= angular * unit), (rms_r / unit, angular)
    # better than the circles of the same points in every coordinate, by 1.3 times or more
    circles = _rms(_joint_fits(100, method="circles")[0])
    assert np.all(circles[:3] > 1.3 * _rms(_joint_fits(100)[0])[:3])


def test_the_joint_fit_reports_the_std_the_errors_have():
    for n in (100, 400):
        errors, _, std, _ = _joint_fits(n)
        spread = np.std(errors / std, axis=0)  # 1 where the reported std is the errors' own
        assert np.all((spread > 0.7) & (spread < 1.3)), spread
        assert np.all(np.abs(np.mean(errors / std, axis=0)) < 0.25)  # no bias: 200 seeds, 0.07 std of a mean


def test_the_height_is_as_good_as_joint_2s_arc_lets_it_be():
    # the predicted std along axis 1 (base z), with the noise's own sigma: 140 deg of joint 2 against a full turn
    unit = SIGMA / math.sqrt(100)
    for span, low, high in ((CELL_SPANS[1], 1.45, 1.75), ((-math.pi, math.pi * (1 - 1 / 100)), 0.9, 1.15)):
        along = []
        for seed in range(5):
            rotation, _, points, joints = _tracker_points(seed, 100, spans=(CELL_SPANS[0], span), markers=CELL_MARKERS)
            frame = base_frame_from_points(points, MODEL, joints=joints)
            along.append(math.sqrt(rotation[:, 2] @ frame.covariance[:3, :3] @ rotation[:, 2]) * SIGMA / frame.rms)
        assert low < np.mean(along) / unit < high, (span, np.mean(along) / unit)


def test_noise_free_points_and_readings_give_the_base_frame_exactly_by_the_joint_fit(tmp_path):
    rotation, translation, points, joints = _tracker_points(7, 30, sigma=0.0, spans=CELL_SPANS, markers=CELL_MARKERS)
    for given in (points, {m: points[m] for m in ("joint1", "joint2")}):  # the lines are optional
        frame = base_frame_from_points(given, MODEL, joints=joints)
        assert frame.method == "joints"
        np.testing.assert_allclose(frame.translation, translation, atol=1e-12)
        np.testing.assert_allclose(frame.rotation, rotation, atol=1e-12)
        np.testing.assert_allclose(frame.markers["joint1"], CELL_MARKERS[0], atol=1e-12)
        np.testing.assert_allclose(frame.markers["joint2"], CELL_MARKERS[1], atol=1e-12)
        assert np.all(frame.std < 1e-12)
    # another height of axis 2 above the base moves the origin along axis 1 only
    higher = base_frame_from_points(points, MODEL, joints=joints, height=0.362)
    np.testing.assert_allclose(higher.translation, translation - 0.01 * rotation[:, 2], atol=1e-12)


def test_a_circle_fit_refuses_a_short_arc_and_a_line():
    t = np.linspace(0.0, 0.2, 10)
    with pytest.raises(Exception, match="deg of arc"):
        fit_circle(np.column_stack([np.cos(t), np.sin(t), np.zeros(10)]), "joint1")
    with pytest.raises(Exception, match="lie on a line"):
        fit_circle(np.column_stack([t, 2 * t, 3 * t]), "joint1")


def _write_tracker(path, points, joints=None):
    """The tracker CSV of ``points`` (by motion), with the columns q1..q6 when ``joints`` (by motion) are given."""
    head = "motion,px,py,pz" + (",q1,q2,q3,q4,q5,q6" if joints is not None else "")
    lines = [head] + [",".join([m, *(repr(float(v)) for v in p), *(repr(float(v)) for v in
                                                                   (joints[m][k] if joints is not None else ()))])
                      for m, pts in points.items() for k, p in enumerate(pts)]
    path.write_text("\n".join(lines) + "\n")


def test_base_frame_writes_the_file_verify_reads(tmp_path, capsys):
    rotation, translation, points, _ = _tracker_points(3, 100)
    tracker, out = tmp_path / "tracker.csv", tmp_path / "base.toml"
    _write_tracker(tracker, points)
    assert main(["base-frame", str(tracker), str(out), "--robot", "irb140", "--json", str(tmp_path / "b.json")]) == 0
    printed = capsys.readouterr().out
    assert "joint1: circle of 100 points" in printed and "arcmin from the base z axis" in printed
    written = json.loads((tmp_path / "b.json").read_text())
    values = written["base_frame"]
    again = BaseFrame.from_json(written)
    assert printed.startswith(again.report()) and again.toml() == out.read_text()
    assert np.linalg.norm(np.subtract(values[:3], translation)) < 4 * SIGMA  # well inside the marker noise
    # a verification measured in the tracker frame, judged in the measured base frame
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.5, 0.5, (12, 6))
    p = forward(MODEL, q)[:, :3, 3] @ rotation.T + translation
    rows = ["q1,q2,q3,q4,q5,q6,px,py,pz"] + [",".join(repr(float(v)) for v in [*a, *b]) for a, b in zip(q, p,
                                                                                                        strict=True)]
    (tmp_path / "v.csv").write_text("\n".join(rows) + "\n")
    assert main(["verify", "irb140", str(tmp_path / "v.csv"), "--base-frame", str(out)]) == 0
    report = capsys.readouterr().out
    assert "Base frame measured" in report
    mean_error = float(next(line for line in report.splitlines() if line.startswith("|dp| mean")).split()[-1])
    assert mean_error < 0.05  # mm: the measured frame's own error, a few tens of um over the workspace


def test_base_frame_refuses_bad_tracker_files(tmp_path, capsys):
    _, _, points, _ = _tracker_points(3, 20)
    tracker, out = tmp_path / "tracker.csv", tmp_path / "base.toml"
    _write_tracker(tracker, {**points, "joint3": points["x"][:2]})
    one_line_error(capsys, ["base-frame", tracker, out], "tracker.csv", "row 101", "motion", "'joint3' is not a motion")
    _write_tracker(tracker, {k: v for k, v in points.items() if k != "joint2"})
    one_line_error(capsys, ["base-frame", tracker, out], "no points of motion joint2")
    _write_tracker(tracker, {k: v * 1000 for k, v in points.items()})
    one_line_error(capsys, ["base-frame", tracker, out], "look like mm")
    assert not out.exists()
    _write_tracker(tracker, points)
    before = tracker.read_bytes()
    one_line_error(capsys, ["base-frame", tracker, tracker], "tracker.csv")  # the output would overwrite the input
    one_line_error(capsys, ["base-frame", tracker, out, "--height", "-0.3"], "--height")
    assert tracker.read_bytes() == before and not out.exists()


def test_base_frame_with_joint_readings_fits_them_and_writes_the_std(tmp_path, capsys):
    rotation, translation, points, joints = _tracker_points(3, 100, spans=CELL_SPANS, markers=CELL_MARKERS)
    tracker, out, js = tmp_path / "tracker.csv", tmp_path / "base.toml", tmp_path / "b.json"
    _write_tracker(tracker, points, joints)
    assert main(["base-frame", str(tracker), str(out), "--json", str(js)]) == 0
    printed = capsys.readouterr().out
    assert "joint fit of the joint1 and joint2 points" in printed and "std translation [" in printed
    assert "joint2: marker at [0.00, 0.00, 100.00] mm in link 2's frame" in printed.replace("-0.00", "0.00")
    written = json.loads(js.read_text())
    again = BaseFrame.from_json(written)
    assert again.method == "joints" and printed.startswith(again.report()) and again.toml() == out.read_text()
    std = np.array(written["base_frame_std"])
    config = tomllib.loads(out.read_text())
    np.testing.assert_allclose(config["base_frame_std"], std)
    unit = SIGMA / math.sqrt(100)
    assert np.all(std[:3] < 2 * unit) and np.all(std[:3] > 0.5 * unit)  # m
    assert np.all(np.abs(np.subtract(config["base_frame"][:3], translation)) < 4 * std[:3])
    # the same file read by the circles
    assert main(["base-frame", str(tracker), str(out), "--method", "circles"]) == 0
    assert "circles of joints 1 and 2" in capsys.readouterr().out and "base_frame_std" not in out.read_text()
    # verify reads the file with the std in it
    q = np.random.default_rng(5).uniform(-0.5, 0.5, (12, 6))
    p = forward(MODEL, q)[:, :3, 3] @ rotation.T + translation
    rows = ["q1,q2,q3,q4,q5,q6,px,py,pz"] + [",".join(repr(float(v)) for v in [*a, *b]) for a, b in zip(q, p,
                                                                                                        strict=True)]
    (tmp_path / "v.csv").write_text("\n".join(rows) + "\n")
    assert main(["base-frame", str(tracker), str(out)]) == 0
    assert main(["verify", "irb140", str(tmp_path / "v.csv"), "--base-frame", str(out)]) == 0


def test_a_linear_move_off_its_base_axis_shows_as_its_angle_not_as_bad_readings():
    rotation, translation, points, joints = _tracker_points(4, 100, spans=CELL_SPANS, markers=CELL_MARKERS)
    x = points["x"]
    turn = Rotation.from_rotvec(0.002 * rotation[:, 2]).as_matrix()  # the x move 2 mrad off, about base z
    tilted = {**points, "x": (x - x[0]) @ turn.T + x[0]}
    frame = base_frame_from_points(tilted, MODEL, joints=joints)
    angles = frame.line_angles()
    assert 1.0e-3 < angles["x"] < 2.5e-3 and angles["y"] < 1.0e-3, angles
    assert frame.rms < 2.0 * SIGMA  # the lines pull the rotation, the joint1, joint2 points follow
    assert "mrad from the fitted base x axis" in frame.report()


def test_base_frame_refuses_bad_joint_readings(tmp_path, capsys):
    _, _, points, joints = _tracker_points(3, 20, spans=CELL_SPANS, markers=CELL_MARKERS)
    tracker, out = tmp_path / "tracker.csv", tmp_path / "base.toml"
    _write_tracker(tracker, points)
    one_line_error(capsys, ["base-frame", tracker, out, "--method", "joints"], "tracker.csv", "joint readings",
                   "q1..q6", "circles")
    _write_tracker(tracker, points, {m: np.degrees(q) for m, q in joints.items()})
    one_line_error(capsys, ["base-frame", tracker, out], "tracker.csv", "row 1", "q1", "look like deg")
    _write_tracker(tracker, points, joints)
    text = tracker.read_text().splitlines()
    tracker.write_text("\n".join(",".join(line.split(",")[:-1]) for line in text) + "\n")  # no q6
    one_line_error(capsys, ["base-frame", tracker, out], "tracker.csv", "q6", "all of q1..q6")
    frozen = {m: np.zeros_like(q) for m, q in joints.items()}  # readings that never change
    _write_tracker(tracker, points, frozen)
    one_line_error(capsys, ["base-frame", tracker, out], "tracker.csv", "do not fix the base frame")
    swapped = {**joints, "joint1": joints["joint1"][::-1]}  # readings that belong to other points
    _write_tracker(tracker, {m: points[m] for m in ("joint1", "joint2")}, swapped)
    one_line_error(capsys, ["base-frame", tracker, out], "tracker.csv", "from the joint fit", "do not match")
    _write_tracker(tracker, {m: points[m] for m in ("joint1", "x", "y")}, joints)
    one_line_error(capsys, ["base-frame", tracker, out], "no points of motion joint2")
    assert not out.exists()


def test_the_tcp_frame_from_three_markers_is_orthonormal_with_z_x_cross_y():
    rng = np.random.default_rng(1)
    frames = Rotation.random(5, random_state=2).as_matrix()
    origin = rng.uniform(-1, 1, (5, 3))
    x_marker = origin + 0.1 * frames[:, :, 0]
    y_marker = origin + 0.08 * frames[:, :, 1] + 0.01 * frames[:, :, 0]  # the y diode a little off its axis
    got = tcp_frames(origin, x_marker, y_marker)
    np.testing.assert_allclose(got, frames, atol=1e-12)
    with pytest.raises(Exception, match="on one line"):
        tcp_frames(origin, x_marker, origin + 2 * (x_marker - origin))


def test_a_joint_fit_that_does_not_converge_says_its_last_step_in_um_and_mrad():
    from graphcal.errors import DatasetError
    from graphcal.verification.base_frame import joint_fit

    rotation, _, points, joints = _tracker_points(3, 30, spans=CELL_SPANS, markers=CELL_MARKERS)
    start = Rotation.from_rotvec([0.01, -0.02, 0.03]).as_matrix() @ rotation  # 37 mrad off: more than one step
    with pytest.raises(DatasetError, match=r"did not converge in 1 iterations \(last step [0-9.e+-]+ um, "
                                           r"[0-9.e+-]+ mrad\)"):
        joint_fit(points, joints, MODEL, start, iterations=1)
