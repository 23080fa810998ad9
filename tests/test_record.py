"""graphcal record (issue 21, part 1 and the client of part 3): the line protocol, durability, resume, faults."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graphcal.cli import main
from graphcal.data.dataset import load_dataset
from graphcal.errors import GraphcalError
from graphcal.estimation.solve import solve
from graphcal.record import Client
from graphcal.record.server import parse_address
from graphcal.record.store import PoseStore, RecordError
from tests.helpers import one_line_error

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """A program run by the shadow robot: its dataset (the poses a robot would stream) and experiment."""
    root = tmp_path_factory.mktemp("record")
    assert main(["program", "--robot", "irb140", "--fixture", "0.35,-0.3,0.2", "--rod-length", "0.25", "--record-all",
                 "--wrist", "one", "--csv", str(root / "p.csv")]) == 0
    assert main(["simulate", str(root / "sim"), "--program", str(root / "p.csv"), "--seed", "1"]) == 0
    lines = (root / "sim" / "poses.csv").read_text().splitlines()
    return root, root / "sim" / "experiment.toml", lines


class Server:
    """``graphcal record`` as a real process on a free loopback port."""

    def __init__(self, outdir: Path, experiment: Path, *extra: str, listen: str = "127.0.0.1:0") -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "graphcal", "record", str(outdir), "--listen",
                                      listen, "--experiment", str(experiment), *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.lines: list[str] = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise AssertionError(f"the server ended: {self.proc.stderr.read()}")
            self.lines.append(line.rstrip("\n"))
            found = re.search(r"listening on ([\d.]+):(\d+)", line)
            if found:
                self.port = int(found.group(2))
                return
        raise AssertionError("the server did not start listening")

    def wait_for(self, text: str, timeout: float = 120.0) -> str:
        """Read the server's log until a line holding ``text``; ``timeout`` only bounds a hang."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise AssertionError(f"the server ended before '{text}': {self.proc.stderr.read()}")
            self.lines.append(line.rstrip("\n"))
            if text in line:
                return line
        raise AssertionError(f"no '{text}' from the server in {timeout} s")

    def stop(self, signum: int = signal.SIGTERM) -> tuple[int, str]:
        self.proc.send_signal(signum)
        out, err = self.proc.communicate(timeout=60)
        return self.proc.returncode, "\n".join(self.lines) + out + err


def _rows(path: Path) -> list[str]:
    return [line for line in path.read_text().splitlines() if line.strip()]


def test_a_streamed_program_is_the_dataset_and_its_result_is_the_batch_solve(simulated, tmp_path, capsys):
    root, experiment, lines = simulated
    out = tmp_path / "rec"
    server = Server(out, experiment)
    try:
        assert main(["simulate", str(tmp_path / "again"), "--program", str(root / "p.csv"), "--seed", "1",
                     "--stream", f"127.0.0.1:{server.port}"]) == 0
        assert f"the server holds {len(lines) - 1} of the {len(lines) - 1} poses" in capsys.readouterr().out
        deadline = time.monotonic() + 60
        while not (out / "result.json").is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        code, log = server.stop()
    assert code == 0, log
    assert _rows(out / "poses.csv") == lines  # every pose, exactly as sent
    recorded = json.loads((out / "result.json").read_text())
    batch = solve(load_dataset(root / "sim"))
    assert recorded["status"] == batch.status
    for name, est, std in zip(batch.names, batch.estimates, batch.stddev, strict=True):
        entry = recorded["parameters"].get(name)
        if entry is not None:
            assert abs(entry["estimate"] - est) <= 1e-3 * std and entry["stddev"] == pytest.approx(std, rel=0.01)
    assert (out / "result.md").read_text().startswith("#")
    assert "wrote" in log and "result.md" in log


def test_malformed_rows_are_answered_and_never_stored(simulated, tmp_path):
    _, experiment, lines = simulated
    out = tmp_path / "rec"
    server = Server(out, experiment)
    try:
        with Client("127.0.0.1", server.port, header=lines[0].split(",")) as client:
            assert client.ready == 0
            assert client.send_line(lines[1]) == "ok 1"
            good = lines[2].split(",")
            bad = {
                "short": ",".join(good[:-1]),
                "word": ",".join(["abc", *good[1:]]),
                "nan": ",".join(["nan", *good[1:]]),
                "limits": ",".join([good[0], "7.5", *good[2:]]),
                "empty": "   ",
            }
            replies = {k: client.send_line(v) for k, v in bad.items()}
            assert replies["short"].startswith("error: ") and "columns" in replies["short"]
            assert "'abc' is not a number" in replies["word"] and "not finite" in replies["nan"]
            assert "column 'q2'" in replies["limits"] and "limits" in replies["limits"]
            assert replies["empty"].startswith("error: ")
            assert client.send_line(lines[2]) == "ok 2"  # the connection stays open
    finally:
        code, log = server.stop()
    assert code == 0 and "row not stored" in log
    assert _rows(out / "poses.csv") == lines[:3]


def test_a_client_killed_mid_line_loses_that_line_only_and_the_next_resumes(simulated, tmp_path):
    _, experiment, lines = simulated
    out = tmp_path / "rec"
    server = Server(out, experiment)
    try:
        raw = socket.create_connection(("127.0.0.1", server.port), timeout=10)
        reader = raw.makefile("r")
        raw.sendall((lines[0] + "\n" + lines[1] + "\n").encode())
        assert reader.readline().strip() == "ready 0" and reader.readline().strip() == "ok 1"
        raw.sendall(lines[2][:25].encode())  # half a line, then the client dies
        reader.close()
        raw.close()
        server.wait_for("client gone")  # the seat is free: no sleep that a loaded machine outlasts
        with Client("127.0.0.1", server.port, header=lines[0].split(",")) as client:
            assert client.ready == 1
            assert client.send_line(lines[2]) == "ok 2"
        with pytest.raises(GraphcalError, match="refused the header"):
            Client("127.0.0.1", server.port, header=["q1", "q2"])
    finally:
        code, log = server.stop()
    assert "left mid-line" in log
    assert _rows(out / "poses.csv") == lines[:3]


def test_a_server_killed_hard_resumes_with_every_acknowledged_pose(simulated, tmp_path):
    _, experiment, lines = simulated
    out = tmp_path / "rec"
    server = Server(out, experiment)
    with Client("127.0.0.1", server.port, header=lines[0].split(",")) as client:
        acknowledged = [client.send_line(line) for line in lines[1:51]]
        assert acknowledged[-1] == "ok 50"
        server.proc.kill()  # -9, with the client still connected
        server.proc.wait(timeout=30)
    assert _rows(out / "poses.csv") == lines[:51]  # a valid dataset: every acknowledged pose
    assert load_dataset(out).n_poses == 50
    with open(out / "poses.csv", "a") as f:  # as if killed in the middle of writing a line
        f.write(lines[51][:30])
    again = Server(out, experiment)
    try:
        assert any("cut off a partial last line" in line for line in again.lines)
        assert any("50 poses stored" in line for line in again.lines)
        with Client("127.0.0.1", again.port, header=lines[0].split(",")) as client:
            assert client.ready == 50 and client.send_line(lines[51]) == "ok 51"
    finally:
        again.stop()
    assert _rows(out / "poses.csv") == lines[:52]
    other = tmp_path / "other.toml"
    other.write_text(experiment.read_text().replace("noise_sigma = 0.0001", "noise_sigma = 0.0002"))
    proc = subprocess.run([sys.executable, "-m", "graphcal", "record", str(out), "--listen", "127.0.0.1:0",
                           "--experiment", str(other)], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 2 and "joints.noise_sigma" in proc.stderr and proc.stderr.count("\n") == 1


def test_one_client_at_a_time_and_sigterm_writes_the_result(simulated, tmp_path):
    _, experiment, lines = simulated
    out = tmp_path / "rec"
    server = Server(out, experiment)
    with Client("127.0.0.1", server.port, header=lines[0].split(",")) as first:
        for line in lines[1:41]:
            assert first.send_line(line).startswith("ok ")
        second = socket.create_connection(("127.0.0.1", server.port), timeout=10)
        with second.makefile("r") as answer:
            assert answer.readline().startswith("error: another client is recording")
        second.close()
        code, log = server.stop(signal.SIGTERM)  # with the first client connected
    assert code == 0, log
    assert "refused a second client" in log and (out / "result.json").is_file()
    assert json.loads((out / "result.json").read_text())["n_poses"] == 40


def test_a_write_error_stores_nothing_and_says_so(simulated, tmp_path, monkeypatch):
    _, experiment, lines = simulated
    store = PoseStore.open(tmp_path / "rec", experiment)
    store.start(lines[0])
    assert store.append(lines[1]) == 1
    before = (tmp_path / "rec" / "poses.csv").read_bytes()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(RecordError, match="not stored: writing .* failed"):
        store.append(lines[2])
    monkeypatch.undo()
    assert (tmp_path / "rec" / "poses.csv").read_bytes() == before and store.n_poses == 1
    assert store.append(lines[2]) == 2


def test_only_loopback_unless_asked():
    assert parse_address("127.0.0.1:5005") == ("127.0.0.1", 5005)
    with pytest.raises(RecordError, match="not a loopback address"):
        parse_address("0.0.0.0:5005")
    assert parse_address("0.0.0.0:5005", allow_remote=True) == ("0.0.0.0", 5005)
    assert parse_address("robotpc:5005", allow_remote=True) == ("robotpc", 5005)  # a host name, where asked
    with pytest.raises(RecordError, match="not an IP address"):
        parse_address("robotpc:5005")
    with pytest.raises(RecordError, match="HOST:PORT"):
        parse_address("5005")


def test_live_estimates_converge_to_the_batch_solve_and_the_stop_rule_fires_at_the_crossing(tmp_path):
    """A 2,000-pose program streamed through the client, live updates every 50 poses,
    the stop ('identified') when every std is below its target."""
    import threading

    import numpy as np

    from graphcal.record.client import stream_csv
    from graphcal.record.server import RecordServer, live_estimator

    assert main(["program", "--robot", "irb140", "--fixture", "0.35,-0.3,0.2", "--rod-length", "0.25", "--record-all",
                 "--wrist", "one", "--poses", "2000", "--csv", str(tmp_path / "p.csv")]) == 0
    assert main(["simulate", str(tmp_path / "sim"), "--program", str(tmp_path / "p.csv"), "--seed", "4"]) == 0
    text = (tmp_path / "sim" / "poses.csv").read_text()
    total = len(text.splitlines()) - 1
    assert total >= 1900
    full = solve(load_dataset(tmp_path / "sim"))
    robot = [(n, s) for n, s in zip(full.names, full.stddev, strict=True) if not n.startswith("fixture")]
    from graphcal.robot.model import is_angle

    until = (1.5 * max(s for n, s in robot if not is_angle(n)), 1.5 * max(s for n, s in robot if is_angle(n)))

    def serve(out, until_std):
        store = PoseStore.open(out, tmp_path / "sim" / "experiment.toml")
        server = RecordServer(store, ("127.0.0.1", 0), log=open(out.parent / f"{out.name}.log", "w"),
                              live=live_estimator(store), update_every=50, until=until_std)
        thread = threading.Thread(target=server.serve, kwargs={"install_signals": False})
        thread.start()
        return server, thread

    # 1. every pose, no stop rule: the live estimate ends where the batch solve is
    server, thread = serve(tmp_path / "all", None)
    stored, errors = stream_csv(text, *server.address, stop_when_identified=False)
    server.stop()
    thread.join(timeout=120)
    assert stored == total and not errors
    assert _rows(tmp_path / "all" / "poses.csv") == [line for line in text.splitlines() if line.strip()]
    updates = [ln for ln in (tmp_path / "all.log").read_text().splitlines() if ln.startswith("live: ")]
    assert len(updates) == total // 50
    rest = server.live.update()  # the poses after the last update, folded in
    assert rest is None or rest.n_poses == total
    latest = server.live.latest
    assert latest.n_poses == total
    batch = solve(load_dataset(tmp_path / "all"))
    assert latest.names == batch.names
    assert np.max(np.abs(latest.estimates - batch.estimates) / batch.stddev) < 0.01
    assert np.max(np.abs(latest.stddev / batch.stddev - 1)) < 0.05

    # 2. the stop rule: 'identified' from the first update whose stds are all below the targets
    server, thread = serve(tmp_path / "stop", until)
    stored, _ = stream_csv(text, *server.address)
    server.stop()
    thread.join(timeout=120)
    log = (tmp_path / "stop.log").read_text()
    assert "identified: every free parameter's std is below" in log
    assert 200 < stored < total  # stopped early
    lines = [ln for ln in log.splitlines() if ln.startswith("live: ")]
    ratios = [float(re.search(r"\(([\d.]+) of its target\)", ln).group(1)) for ln in lines]
    assert ratios[-1] < 1.0 <= ratios[-2]  # it fired at the crossing
    # the client stopped at the first 'identified' reply: the reply to the pose whose update crossed
    assert int(re.search(r"live: (\d+) poses", lines[-1]).group(1)) == stored


def test_on_a_terminal_the_server_shows_a_live_table(simulated, tmp_path):
    """stdout a terminal (a pty): rich's live view with each std against its target and the poses per fixture.

    The terminal is 24 lines, shorter than the view: rich crops the view from the bottom, so the stop rule's
    note must be a line of its own above it (it was cropped away)."""
    import pty
    import select

    _, experiment, lines = simulated
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "graphcal", "record", str(tmp_path / "rec"), "--listen",
                             "127.0.0.1:0", "--experiment", str(experiment), "--update-every", "100",
                             "--until-std", "20mm,0.5rad"], stdout=slave, stderr=subprocess.PIPE, cwd=ROOT,
                            env={**os.environ, "COLUMNS": "140", "LINES": "24", "TERM": "xterm"})
    os.close(slave)
    seen = b""

    def read(until: bytes, timeout: float = 60) -> None:
        nonlocal seen
        deadline = time.monotonic() + timeout
        while until not in seen and time.monotonic() < deadline:
            if select.select([master], [], [], 0.2)[0]:
                try:
                    seen += os.read(master, 65536)
                except OSError:
                    break
        assert until in seen, seen[-2000:]

    try:
        read(b"listening on ")
        port = int(re.search(rb"listening on [\d.]+:(\d+)", seen).group(1))
        with Client("127.0.0.1", port, header=lines[0].split(",")) as client:
            replies = [client.send_line(line) for line in lines[1:201]]
        read(b"identified: every free parameter")
        read(b"fixture 0: 200")
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        os.close(master)
    text = re.sub(rb"\x1b\[[0-9;?]*[A-Za-z]", b"", seen).decode("utf-8", "replace")
    assert "live estimate at 200 poses" in text and "target" in text and "20000 um" in text
    assert "poses per fixture  fixture 0: 200" in text and "below" in text, text[-3000:]
    assert replies[99] == "ok 100" or replies[99].startswith("identified")
    assert replies[-1] == "identified 200"


def test_the_live_estimate_can_also_follow_the_clock(simulated, tmp_path):
    import io
    import threading

    from graphcal.record.client import stream_csv
    from graphcal.record.server import RecordServer, live_estimator

    _, experiment, lines = simulated
    log = io.StringIO()
    store = PoseStore.open(tmp_path / "rec", experiment)
    server = RecordServer(store, ("127.0.0.1", 0), log=log, live=live_estimator(store),
                          update_every=10**6, update_seconds=0.0)  # never by count: at every pose, by time
    thread = threading.Thread(target=server.serve, kwargs={"install_signals": False})
    thread.start()
    stream_csv("\n".join(lines[:81]), *server.address)
    server.stop()
    thread.join(timeout=60)
    updates = re.findall(r"live: (\d+) poses", log.getvalue())
    assert updates and updates[0] == "30" and updates[-1] == "80"  # from the first estimable pose on


def test_rows_are_checked_as_the_loader_reads_them(simulated, tmp_path):
    """Nothing the store accepts can make the dataset unreadable: quotes, 1_0, a fixture column with one
    fixture, torque columns without [dynamics] are checked as load_dataset checks them."""
    _, experiment, lines = simulated
    store = PoseStore.open(tmp_path / "rec", experiment)
    with pytest.raises(RecordError, match="empty column name"):
        store.start(lines[0] + ",")
    header = lines[0] + ",fixture,tau1,tau2,tau3,tau4,tau5,tau6,note"
    store.start(header)
    good = lines[1] + ",0,1,1,1,1,1,1,fine"
    assert store.append(good) == 1
    for bad, why in ((good.replace("fine", '"a,b'), "quoted cell"),
                     (good.replace(",0,1,", ",5,1,"), "not one of the experiment's fixture ids"),
                     (good.replace(",0,1,1,", ",0,x,1,"), "'tau1': 'x' is not a number"),
                     ("1_0" + good[good.index(","):], "'q1': '1_0' is not a number")):
        with pytest.raises(RecordError, match=why):
            store.append(bad)
    assert load_dataset(tmp_path / "rec").n_poses == 1  # still a dataset the loader reads
    broken = tmp_path / "broken.toml"
    broken.write_text(experiment.read_text().replace('robot = "irb140"', 'robot = "no-such-robot"'))
    with pytest.raises(GraphcalError):
        PoseStore.open(tmp_path / "never", broken)
    assert not (tmp_path / "never").exists()  # checked before anything is written


def test_an_over_long_line_gets_one_reply(simulated, tmp_path):
    _, experiment, lines = simulated
    from graphcal.record.server import MAX_LINE

    server = Server(tmp_path / "rec", experiment)
    try:
        raw = socket.create_connection(("127.0.0.1", server.port), timeout=10)
        with raw.makefile("r") as reader:
            raw.sendall((lines[0] + "\n").encode())
            assert reader.readline().startswith("ready 0")
            raw.sendall(b"1" * (MAX_LINE + 10))
            raw.sendall(b"2" * 1000 + b"\n" + (lines[1] + "\n").encode())
            assert "longer than" in reader.readline()
            assert reader.readline().strip() == "ok 1"  # the next reply is the next line's
        raw.close()
    finally:
        server.stop()


def test_rows_and_headers_the_loader_would_read_otherwise_are_refused(simulated, tmp_path):
    """A CR ends the loader's row, a quote starts a quoted cell: such rows and header names are refused,
    and the dataset keeps loading."""
    _, experiment, lines = simulated
    for name in ('"note', "no\rte", "\ufeffq0"):
        store = PoseStore.open(tmp_path / f"h{len(name)}{name.isprintable()}", experiment)
        with pytest.raises(RecordError, match="quote or a control character"):
            store.start(lines[0] + "," + name)
    store = PoseStore.open(tmp_path / "rec", experiment)
    store.start(lines[0] + ",note")
    assert store.append(lines[1] + ",fine") == 1
    with pytest.raises(RecordError, match="line break"):
        store.append(lines[2] + ",a\rb")
    assert load_dataset(tmp_path / "rec").n_poses == 1


def test_the_resume_counts_rows_as_the_loader_does(simulated, tmp_path):
    """Vertical tab, form feed, the separators, NEL and the Unicode line breaks in a cell are text to the
    loader, not line ends: 25 rows stored are 25 on resume."""
    _, experiment, lines = simulated
    store = PoseStore.open(tmp_path / "rec", experiment)
    store.start(lines[0] + ",note")
    marks = ["\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029"]
    for k in range(25):
        store.append(f"{lines[k + 1]},a{marks[k % len(marks)]}b")
    assert store.n_poses == 25 == load_dataset(tmp_path / "rec").n_poses
    assert PoseStore.open(tmp_path / "rec", experiment).n_poses == 25


def test_a_complete_last_row_without_its_line_end_is_kept(simulated, tmp_path):
    _, experiment, lines = simulated
    store = PoseStore.open(tmp_path / "rec", experiment)
    store.start(lines[0])
    for line in lines[1:4]:
        store.append(line)
    with open(tmp_path / "rec" / "poses.csv", "a") as f:
        f.write(lines[4])  # the whole row, not its newline
    again = PoseStore.open(tmp_path / "rec", experiment)
    assert again.n_poses == 4 and "kept the last row" in again.note
    assert again.append(lines[5]) == 5
    assert _rows(tmp_path / "rec" / "poses.csv") == lines[:6] and load_dataset(tmp_path / "rec").n_poses == 5


def test_symbolic_links_inside_outdir_are_refused(simulated, tmp_path):
    """A poses.csv linked to a file outside OUTDIR: the resume would cut that file; it is refused untouched."""
    _, experiment, lines = simulated
    store = PoseStore.open(tmp_path / "rec", experiment)
    store.start(lines[0])
    store.append(lines[1])
    outside = tmp_path / "precious.csv"
    outside.write_text("keep me, no newline")
    (tmp_path / "rec" / "poses.csv").unlink()
    (tmp_path / "rec" / "poses.csv").symlink_to(outside)
    with pytest.raises(RecordError, match="is a symbolic link"):
        PoseStore.open(tmp_path / "rec", experiment)
    assert outside.read_text() == "keep me, no newline"
    (tmp_path / "rec" / "poses.csv").unlink()
    (tmp_path / "rec" / "result.json").symlink_to(outside)
    with pytest.raises(RecordError, match="result.json: is a symbolic link"):
        PoseStore.open(tmp_path / "rec", experiment)


def test_record_refuses_a_misspelt_experiment_and_a_file_as_outdir(simulated, tmp_path, capsys):
    _, experiment, _ = simulated
    typo = tmp_path / "typo.toml"
    typo.write_text(experiment.read_text().replace("rod_length_known", "rod_lenght_known"))
    one_line_error(capsys, ["record", tmp_path / "out", "--listen", "127.0.0.1:0", "--experiment", typo],
                   str(typo), "rod_lenght_known", "did you mean 'rod_length_known'")
    assert not (tmp_path / "out").exists()
    shapeless = tmp_path / "shapeless.toml"
    shapeless.write_text('robot = "irb140"\nfixture = 5\n[ballbar]\nrod_length = 0.25\n[joints]\nnoise_sigma = 1e-4\n')
    one_line_error(capsys, ["record", tmp_path / "out", "--listen", "127.0.0.1:0", "--experiment", shapeless],
                   str(shapeless), "'fixture' must be an array of tables")
    assert not (tmp_path / "out").exists()
    one_line_error(capsys, ["record", tmp_path / "out", "--listen", "127.0.0.1:0", "--experiment",
                            tmp_path / "missing.toml"], "missing.toml: file not found",
                   "graphcal record needs --experiment experiment.toml")
    (tmp_path / "file").write_text("not a directory")
    one_line_error(capsys, ["record", tmp_path / "file", "--listen", "127.0.0.1:0", "--experiment", experiment],
                   "file: exists and is not a directory")
    assert (tmp_path / "file").read_text() == "not a directory"


def _serving(store, **options):
    """A RecordServer (no live estimate) serving ``store`` on a free loopback port in a thread."""
    import io
    import threading

    from graphcal.record.server import RecordServer

    log = io.StringIO()
    server = RecordServer(store, ("127.0.0.1", 0), log=log, **options)
    thread = threading.Thread(target=server.serve, kwargs={"install_signals": False})
    thread.start()
    return server, thread, log


def test_the_address_is_bound_before_outdir_is_created(simulated, tmp_path, capsys):
    _, experiment, _ = simulated
    taken = socket.create_server(("127.0.0.1", 0))
    try:
        port = taken.getsockname()[1]
        one_line_error(capsys, ["record", tmp_path / "out", "--listen", f"127.0.0.1:{port}", "--experiment",
                                experiment], f"cannot listen on 127.0.0.1:{port}", "in use")
    finally:
        taken.close()
    assert not (tmp_path / "out").exists()
    one_line_error(capsys, ["record", tmp_path / "out", "--listen", "127.0.0.1:0", "--experiment", experiment,
                            "--update-every", "0"], "--update-every", "positive")
    assert not (tmp_path / "out").exists()
    from graphcal.record.server import open_recording

    with pytest.raises(RecordError, match="update_every must be a whole number of poses"):
        open_recording(tmp_path / "out", experiment, ("127.0.0.1", 0), live=False, update_every=0)
    assert not (tmp_path / "out").exists()


def test_an_ipv6_loopback_address_is_served(simulated, tmp_path):
    import threading

    from graphcal.record.server import open_recording

    _, experiment, lines = simulated
    try:
        socket.create_server(("::1", 0), family=socket.AF_INET6).close()
    except OSError:
        pytest.skip("no IPv6 loopback on this machine")
    address = parse_address("[::1]:0")
    assert address == ("::1", 0)
    server = open_recording(tmp_path / "rec", experiment, address, live=False, log=open(tmp_path / "log", "w"))
    thread = threading.Thread(target=server.serve, kwargs={"install_signals": False})
    thread.start()
    try:
        with Client("::1", server.address[1], header=lines[0].split(",")) as client:
            assert client.ready == 0 and client.send_line(lines[1]) == "ok 1"
    finally:
        server.stop()
        thread.join(timeout=60)
    assert _rows(tmp_path / "rec" / "poses.csv") == lines[:2]


def test_a_silent_client_is_closed_and_the_seat_is_free(simulated, tmp_path):
    """A client that connects and sends nothing (a bridge that lost power) holds the seat only until the idle
    timeout; connections have TCP keepalive."""
    _, experiment, lines = simulated
    server, thread, log = _serving(PoseStore.open(tmp_path / "rec", experiment), idle_timeout=0.3)
    try:
        silent = socket.create_connection(server.address, timeout=30)
        with silent.makefile("r") as reader:
            assert reader.readline().startswith("error: nothing received for 0.3 s; closed")
            assert reader.readline() == ""  # closed by the server
        silent.close()
        server.idle_timeout = 3600.0  # the next client is not silent, however slow the machine
        with Client(*server.address, header=lines[0].split(",")) as client:
            assert client.ready == 0
            assert server._client.getsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE) == 1
            assert client.send_line(lines[1]) == "ok 1"
    finally:
        server.stop()
        thread.join(timeout=60)
    assert "closed a client that sent nothing for 0.3 s" in log.getvalue()


def test_a_result_that_cannot_be_written_is_said_and_the_server_serves_on(simulated, tmp_path):
    _, experiment, lines = simulated
    out = tmp_path / "rec"
    PoseStore.open(out, experiment)
    (out / "result.json").mkdir()  # a directory in the way
    server = Server(out, experiment, "--no-live")
    try:
        with Client("127.0.0.1", server.port, header=lines[0].split(",")) as client:
            for line in lines[1:41]:
                assert client.send_line(line).startswith("ok ")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not any("result not written" in ln for ln in server.lines):
            server.lines.append(server.proc.stdout.readline().rstrip("\n"))
        assert any("result.json: cannot write it" in ln for ln in server.lines), server.lines
        with Client("127.0.0.1", server.port, header=lines[0].split(",")) as client:  # still serving
            assert client.ready == 40
    finally:
        code, log = server.stop()
    assert code == 0, log
    assert load_dataset(out).n_poses == 40


def test_control_characters_from_the_network_are_escaped(simulated, tmp_path):
    _, experiment, lines = simulated
    server, thread, log = _serving(PoseStore.open(tmp_path / "rec", experiment))
    try:
        raw = socket.create_connection(server.address, timeout=30)
        with raw.makefile("rb") as reader:
            raw.sendall((lines[0] + "\n").encode())
            assert reader.readline() == b"ready 0\n"
            evil = "\x1b]0;owned\x07\x1b[2J" + lines[1][lines[1].index(","):]
            raw.sendall((evil + "\n").encode())
            reply = reader.readline()
        raw.close()
    finally:
        server.stop()
        thread.join(timeout=60)
    assert reply.startswith(b"error: column 'q1': '\\x1b]0;owned\\x07\\x1b[2J' is not a number")
    assert b"\x1b" not in reply and "\x1b" not in log.getvalue() and "\\x1b]0;owned" in log.getvalue()


def test_the_bundled_client_resumes_from_ready(simulated, tmp_path):
    """A restarted server answers ready N: stream_csv (and simulate --stream) sends only the rows after N."""
    from graphcal.record.client import stream_csv

    _, experiment, lines = simulated
    text = "\n".join(lines[:101]) + "\n"
    for run in range(2):
        server, thread, _ = _serving(PoseStore.open(tmp_path / "rec", experiment))
        try:
            stored, errors = stream_csv(text if run == 0 else "\n".join(lines[:151]) + "\n", *server.address)
        finally:
            server.stop()
            thread.join(timeout=60)
        assert not errors and stored == (100 if run == 0 else 150)
    assert _rows(tmp_path / "rec" / "poses.csv") == lines[:151]  # no pose twice


def test_simulate_stream_without_a_server_is_one_line_and_writes_nothing(simulated, tmp_path, capsys):
    root, _, _ = simulated
    free = socket.create_server(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()  # nothing listens there now
    one_line_error(capsys, ["simulate", tmp_path / "sim", "--program", root / "p.csv", "--stream",
                            f"127.0.0.1:{port}"], f"cannot connect to the recording server at 127.0.0.1:{port}")
    assert not (tmp_path / "sim").exists()


def test_a_remote_address_needs_allow_remote_and_warns(simulated, tmp_path, capsys):
    _, experiment, _ = simulated
    one_line_error(capsys, ["record", tmp_path / "out", "--listen", "0.0.0.0:0", "--experiment", experiment],
                   "not a loopback address", "--allow-remote")
    assert not (tmp_path / "out").exists()
    server = Server(tmp_path / "out", experiment, "--allow-remote", "--no-live", listen="0.0.0.0:0")
    code, log = server.stop()
    assert code == 0
    assert "graphcal: warning: listening on 0.0.0.0:" in log and "plaintext and unauthenticated" in log
