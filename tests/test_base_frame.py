"""The base frame as the thesis measured it (5.5): circles of joints 1 and 2, axes from linear moves."""

from __future__ import annotations

import json
import math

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


def _tracker_points(seed: int, n: int, sigma: float = SIGMA):
    """A true base frame (tracker <- robot base) and the tracker's points of the five motions: a marker on
    link 1 while joint 1 turns 340 deg, on link 2 while joint 2 turns 170 deg, the tool along base x, y, z."""
    rng = np.random.default_rng(seed)
    rotation = Rotation.from_rotvec(rng.normal(0.0, 0.3, 3)).as_matrix()
    translation = rng.uniform(-2.0, 2.0, 3)

    def measured(p):
        return p @ rotation.T + translation + rng.normal(0.0, sigma, p.shape)

    def marker(joint, span, offset):
        q = np.zeros((n, 6))
        q[:, joint] = np.linspace(-span / 2, span / 2, n)
        f = link_frames(MODEL, q)[:, joint]
        return f[:, :3, :3] @ np.asarray(offset) + f[:, :3, 3]

    s = np.linspace(0.0, 0.8, n)[:, None]
    start = np.array([0.4, -0.2, 0.3])
    points = {"joint1": measured(marker(0, math.radians(340), (0.05, 0.3, 0.0))),
              "joint2": measured(marker(1, math.radians(170), (-0.3, 0.0, 0.1)))}
    points.update({axis: measured(start + s * np.eye(3)[k]) for k, axis in enumerate("xyz")})
    return rotation, translation, points


def _errors(n: int, seeds=range(20)):
    """Per seed the translation error (3,) m and rotation error (rotation vector, 3,) rad."""
    dt, dr = [], []
    for seed in seeds:
        rotation, translation, points = _tracker_points(seed, n)
        frame = base_frame_from_points(points, MODEL)
        dt.append(frame.translation - translation)
        dr.append(Rotation.from_matrix(frame.rotation @ rotation.T).as_rotvec())
    return np.array(dt), np.array(dr)


def test_the_base_frame_is_recovered_to_the_marker_noise_over_sqrt_n():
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
    rotation, translation, points = _tracker_points(7, 30, sigma=0.0)
    frame = base_frame_from_points(points, MODEL)
    np.testing.assert_allclose(frame.translation, translation, atol=1e-12)
    np.testing.assert_allclose(frame.rotation, rotation, atol=1e-12)
    assert frame.axis_tilt < 1e-9
    without_z = base_frame_from_points({k: v for k, v in points.items() if k != "z"}, MODEL)
    np.testing.assert_allclose(without_z.rotation, rotation, atol=1e-12)


def test_a_circle_fit_refuses_a_short_arc_and_a_line():
    t = np.linspace(0.0, 0.2, 10)
    with pytest.raises(Exception, match="deg of arc"):
        fit_circle(np.column_stack([np.cos(t), np.sin(t), np.zeros(10)]), "joint1")
    with pytest.raises(Exception, match="lie on a line"):
        fit_circle(np.column_stack([t, 2 * t, 3 * t]), "joint1")


def _write_tracker(path, points):
    lines = ["motion,px,py,pz"] + [f"{m},{float(p[0])!r},{float(p[1])!r},{float(p[2])!r}" for m, pts in points.items()
                                   for p in pts]
    path.write_text("\n".join(lines) + "\n")


def test_base_frame_writes_the_file_verify_reads(tmp_path, capsys):
    rotation, translation, points = _tracker_points(3, 100)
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
    _, _, points = _tracker_points(3, 20)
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
