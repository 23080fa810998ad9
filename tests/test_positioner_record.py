"""A program over positioner stations that records itself: the RAPID module sends the external axes with every
pose, the real server stores them as e1, e2 and estimates live with them."""

from __future__ import annotations

import numpy as np
import pytest

from graphcal.cli import main
from graphcal.program.stations import load_station_program
from graphcal.simulation.station_run import simulate_station_programs
from tests import emulated_rapid
from tests.helpers import one_line_error
from tests.test_program_record import Operator, _free_port, _stored_and_simulated

STATIONS = ["--station=-0.4,-1.5", "--station", "0.4,-0.5", "--station", "0,0.5", "--station", "0.3,1.5"]
PROGRAM = ["--robot", "irb6640", "--positioner", "positioner2", *STATIONS, "--gimbal", "0.15,0,0.1",
           "--pattern", "spirals", "--spiral", "0,0,1", "--spacing", "0.15", "--wrist", "one"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """The recording RAPID module over four stations, its experiment, its CSV and the simulator's dataset."""
    root, port = tmp_path_factory.mktemp("posrec"), _free_port()
    assert main(["program", *PROGRAM, "--csv", str(root / "p.csv"), "--rapid", str(root / "p.mod"), "--record",
                 f"127.0.0.1:{port}"]) == 0
    assert main(["simulate", str(root / "sim"), "--program", str(root / "p.csv"), "--seed", "1"]) == 0
    return root, port


@pytest.mark.parametrize("kill_at", [None, 50])
def test_the_rapid_module_sends_the_positioner_readings_and_the_server_stores_and_estimates_with_them(recording,
                                                                                                        kill_at):
    root, port = recording
    held = load_station_program(root / "p.csv")
    sim = simulate_station_programs(list(held.programs), held.positioner, held.stations, held.gimbal, seed=1)
    rows = [ln.split(",") for ln in (root / "p.csv").read_text().splitlines()  # the moves between stations too
            if ln and not ln.startswith(("#", "q1,"))]
    row = {t: k for k, t in enumerate(i for i, cells in enumerate(rows) if cells[6] == "spiral")}

    def reading(index: int) -> list[float]:
        q = sim.q_measured[row[index]] if index in row else [float(v) for v in rows[index][:6]]
        return list(np.degrees(q))

    assert "[positioner]" in (root / "experiment.toml").read_text()
    run = root / f"run{kill_at}"
    operator = Operator(run, root / "experiment.toml", port, kill_at, "--update-every", "21")
    controller = emulated_rapid.Controller((root / "p.mod").read_text(), reading, on_stop=operator.on_stop,
                                           on_send=operator.on_send)
    head, got, want, log = _stored_and_simulated(controller, operator, run, root, 8)
    assert head == "q1,q2,q3,q4,q5,q6,e1,e2" and len(got) == 84
    assert np.abs(got[:, :6] - want[:, :6]).max() < 1e-9  # the joints, to the 9 decimals sent (rad)
    # the readings as the controller holds its external axes: the jointtargets' degrees to 1e-6 deg
    assert np.abs(got[:, 6:] - np.repeat(held.stations, 21, axis=0)).max() < np.radians(1e-6)
    assert "graphcal: leave the ball-bar in its dock; station 1 next" in controller.pendant
    # the live estimate takes the readings: it places the positioner once four stations are in
    if kill_at:  # killed in station 2: the restarted server resumed from the 49 rows stored, their readings too
        assert operator.restarts == 1 and f": {kill_at - 1} poses stored; listening on" in log, log
    else:
        assert "live estimate: not determined yet (rank 23 of 28 with the stations so far" in log, log
    # updates every 21 poses from the start, or from the 49 the restarted server resumed with
    live = next(ln for ln in log.splitlines() if ln.startswith(f"live: {70 if kill_at else 84} poses, residual rms "))
    assert float(live.split("residual rms ")[1].split()[0]) < 200, live  # um: the 1e-4 rad noise, no divergence


def test_urscript_with_a_positioner_is_refused_in_one_line(tmp_path, capsys):
    one_line_error(capsys, ["program", *PROGRAM, "--urscript", tmp_path / "p.script", "--record", "127.0.0.1:5005"],
                   "--urscript with --positioner", "no external axes")
    assert not list(tmp_path.iterdir())


def test_the_server_refuses_a_reading_outside_the_positioner_limits(recording, tmp_path):
    import socket

    from tests.test_record import Server

    root, _ = recording
    server = Server(tmp_path / "rec", root / "experiment.toml", "--no-live")
    try:
        with socket.create_connection(("127.0.0.1", server.port), timeout=30) as s:
            f = s.makefile("rw", newline="\n")
            f.write("q1,q2,q3,q4,q5,q6\n")  # a robot that does not send the positioner's readings
            f.flush()
            reply = f.readline()
            assert reply.startswith("error:") and "lacks e1, e2" in reply, reply
        with socket.create_connection(("127.0.0.1", server.port), timeout=30) as s:
            f = s.makefile("rw", newline="\n")
            f.write("q1,q2,q3,q4,q5,q6,e1,e2\n")
            f.flush()
            assert f.readline().startswith("ready 0")
            f.write("0,0,0,0,0.5,0,2.5,0\n")  # e1 2.5 rad: beyond the tilt's 90 deg
            f.flush()
            reply = f.readline()
            assert reply.startswith("error:") and "column 'e1'" in reply and "limits" in reply, reply
            f.write("0,0,0,0,0.5,0,0.5,1\n")
            f.flush()
            assert f.readline().startswith("ok 1")
    finally:
        code, log = server.stop()
    assert code == 0, log
    lines = (tmp_path / "rec" / "poses.csv").read_text().splitlines()
    assert lines == ["q1,q2,q3,q4,q5,q6,e1,e2", "0,0,0,0,0.5,0,0.5,1"]


def test_simulate_streams_a_station_program_with_its_readings(recording, tmp_path, capsys):
    from tests.test_record import Server

    root, _ = recording
    server = Server(tmp_path / "rec", root / "experiment.toml", "--no-live")
    try:
        assert main(["simulate", str(tmp_path / "sim"), "--program", str(root / "p.csv"), "--seed", "1",
                     "--stream", f"127.0.0.1:{server.port}"]) == 0
    finally:
        code, log = server.stop()
    assert code == 0, log
    assert "the server holds 84 of the 84 poses, each with the positioner's readings" in capsys.readouterr().out
    assert (tmp_path / "rec" / "poses.csv").read_text() == (tmp_path / "sim" / "poses.csv").read_text()
    # what the station programs' simulation does not model is refused, not ignored
    for flags, needle in ((["--friction"], "--friction"), (["--torque-noise", "1"], "--torque-noise"),
                          (["--sockets"], "--sockets")):
        one_line_error(capsys, ["simulate", tmp_path / "x", "--program", root / "p.csv", *flags], needle)
    assert not (tmp_path / "x").exists()


def test_simulate_of_a_station_program_writes_the_known_rod_fixed_set_and_quantum(recording, tmp_path):
    from graphcal.data.dataset import load_dataset

    root, _ = recording
    assert main(["simulate", str(tmp_path / "sim"), "--program", str(root / "p.csv"), "--no-rod-known",
                 "--fixed", "d1,theta1", "--quantum", "1.745e-4"]) == 0
    ds = load_dataset(tmp_path / "sim")
    assert not ds.rod_length_known and ds.fixed == ("d1", "theta1")
    assert ds.config["joints"]["quantum"] == pytest.approx(1.745e-4)
    steps = ds.q / 1.745e-4
    assert np.abs(steps - np.round(steps)).max() < 1e-6  # every reading a multiple of the encoders' quantum


def test_three_stations_record_live_and_solve_without_hand_edits(tmp_path):
    """Three stations cannot place pos_ry, pos_rz: the recording's experiment holds them (named with their
    tie), so the live estimate is determined once the stations are in and the final solve needs no --fix."""
    root, port = tmp_path, _free_port()
    three = ["--robot", "irb6640", "--positioner", "positioner2", *STATIONS[:5], "--gimbal", "0.15,0,0.1",
             *PROGRAM[-8:]]
    assert main(["program", *three, "--csv", str(root / "p.csv"), "--rapid", str(root / "p.mod"), "--record",
                 f"127.0.0.1:{port}"]) == 0
    experiment = (root / "experiment.toml").read_text()
    assert 'fixed = ["pos_d1", "pos_theta1", "pos_a2", "pos_alpha2", "pos_d2", "pos_theta2", "pos_ry", "pos_rz"]' \
        in experiment and "(pos_ry ~ fixture0_x" in experiment
    assert main(["simulate", str(root / "sim"), "--program", str(root / "p.csv"), "--seed", "1"]) == 0
    held = load_station_program(root / "p.csv")
    sim = simulate_station_programs(list(held.programs), held.positioner, held.stations, held.gimbal, seed=1)
    rows = [ln.split(",") for ln in (root / "p.csv").read_text().splitlines()
            if ln and not ln.startswith(("#", "q1,"))]
    row = {t: k for k, t in enumerate(i for i, cells in enumerate(rows) if cells[6] == "spiral")}

    def reading(index: int) -> list[float]:
        q = sim.q_measured[row[index]] if index in row else [float(v) for v in rows[index][:6]]
        return list(np.degrees(q))

    operator = Operator(root / "run", root / "experiment.toml", port, None, "--update-every", "21")
    controller = emulated_rapid.Controller((root / "p.mod").read_text(), reading, on_stop=operator.on_stop,
                                           on_send=operator.on_send)
    _, got, _, log = _stored_and_simulated(controller, operator, root / "run", root, 8)
    assert len(got) == 63
    live = next(ln for ln in log.splitlines() if ln.startswith("live: 63 poses, residual rms "))
    assert float(live.split("residual rms ")[1].split()[0]) < 200, live  # um: the 1e-4 rad noise
    assert "wrote " in log and "converged, 63 poses" in log
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.graph import decide_setup

    setup = decide_setup(load_dataset(root / "run" / "rec"))
    assert {f.name: f.reason for f in setup.positioner_fixed}["pos_ry"].endswith("[positioner] fixed")
    assert set(setup.layout.positioner) == {"pos_a1", "pos_alpha1", "pos_x", "pos_y", "pos_z", "pos_rx"}
