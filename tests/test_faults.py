"""Faults (issue 15, item 8): a killed write leaves no file half-written, and its debris is cleaned by the next run."""

from __future__ import annotations

import hashlib
import importlib.resources
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from graphcal.batch.summary import read_summary
from graphcal.cli import main
from graphcal.data.dataset import load_dataset, resolve_dataset
from graphcal.errors import GraphcalError
from graphcal.io import atomic_directory, remove_stale_temporaries, write_outputs


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_debris_of_a_dead_writer_is_removed_by_the_next_write(tmp_path):
    dead = _dead_pid()
    debris = [tmp_path / f".r.json.graphcal-{dead}.x1y2.tmp", tmp_path / f".ds.graphcal-{dead}.abcd.tmp"]
    debris[0].write_text("half a result")
    debris[1].mkdir()
    (debris[1] / "poses.csv").write_text("q1\n")
    alive = tmp_path / f".r.json.graphcal-{os.getpid()}.live.tmp"  # a writer still running: left alone
    alive.write_text("in progress")
    foreign = tmp_path / ".r.json.someone-else.tmp"  # not ours: left alone
    foreign.write_text("x")
    write_outputs({tmp_path / "r.json": "{}\n"})
    with atomic_directory(tmp_path / "ds") as build:
        (build / "a.txt").write_text("a")
    assert not any(p.exists() for p in debris)
    assert alive.exists() and foreign.exists()
    assert remove_stale_temporaries(tmp_path / "r.json") == []


def test_a_dataset_moved_aside_by_a_killed_write_comes_back(tmp_path):
    """Killed between moving the old dataset aside and moving the new one in: the next write restores it."""
    aside = tmp_path / f".ds.graphcal-{_dead_pid()}.k3j2.old"
    aside.mkdir()
    (aside / "experiment.toml").write_text("robot = 'irb140'\n")
    with pytest.raises(GraphcalError, match="not empty"):
        with atomic_directory(tmp_path / "ds") as build:  # without overwrite the restored one is kept
            (build / "a.txt").write_text("a")
    assert (tmp_path / "ds" / "experiment.toml").read_text() == "robot = 'irb140'\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    with atomic_directory(tmp_path / "ds", overwrite=True, marker="experiment.toml") as build:
        (build / "experiment.toml").write_text("robot = 'panda'\n")
    assert (tmp_path / "ds" / "experiment.toml").read_text() == "robot = 'panda'\n"


def test_directories_are_made_with_the_users_umask(tmp_path):
    old = os.umask(0o022)
    try:
        assert main(["simulate", str(tmp_path / "ds"), "--poses", "30", "--seed", "1"]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "ds").stat().st_mode & 0o777 == 0o755


def test_solve_killed_at_random_moments_leaves_a_complete_result_or_none(tmp_path):
    ds = Path(shutil.copytree(resolve_dataset("irb140_table52"), tmp_path / "ds"))
    inputs = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in ds.iterdir()}
    out = tmp_path / "r.json"
    rng = random.Random(14)
    for _ in range(4):
        proc = subprocess.Popen([sys.executable, "-m", "graphcal", "solve", str(ds), "--json", str(out),
                                 "--report", str(tmp_path / "r.md")],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.2, 1.5))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        assert proc.poll() is not None
        if out.exists():
            json.loads(out.read_text())  # complete, never half-written
        assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in ds.iterdir()} == inputs
    assert main(["solve", str(ds), "--json", str(out)]) == 0
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".r.json.")]
    assert leftovers == [], leftovers
    assert json.loads(out.read_text())["converged"] is True


def _children(pid: int) -> set[int]:
    """Every descendant of ``pid`` now alive (from /proc)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parents.items() if pp in frontier} - found
        found |= frontier
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _group(pgid: int) -> list[int]:
    """Processes of process group ``pgid`` still alive (not zombies), from /proc."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def _gone(pids: set[int], pgid: int, timeout: float = 15.0) -> None:
    """Wait until none of ``pids`` and no process of group ``pgid`` is alive; fail naming the survivors."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and ([p for p in pids if _alive(p)] or _group(pgid)):
        time.sleep(0.05)
    survivors = sorted({p for p in pids if _alive(p)} | set(_group(pgid)))
    assert not survivors, f"processes outlived the killed command: {survivors}"


def _digests(directory: Path) -> dict[str, str]:
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob("*")) if p.is_file()}


def _debris(directory: Path) -> list[str]:
    """Temporary files and directories of graphcal writes (``.NAME.graphcal-PID.XXXX.tmp`` or ``.old``)."""
    return sorted(p.name for p in directory.iterdir() if re.fullmatch(r"\..+\.graphcal-\d+\..+\.(tmp|old)", p.name))


def test_batch_killed_with_sigkill_leaves_no_worker_running(tmp_path):
    """Issue 15, item 4: workers end with their parent (the kernel's parent-death signal).

    Killed once while the first solves run and once at a random moment after
    the first result is written: no process of it is left, no input changed,
    every output is complete or absent, and the next run cleans up.
    """
    data = tmp_path / "data"
    data.mkdir()
    for i in range(4):
        assert main(["simulate", str(data / f"r{i}"), "--poses", "4000", "--seed", str(40 + i)]) == 0
    inputs = _digests(data)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "graphcal", "batch", str(data / "r*"), "--out", str(out), "--jobs", "2"]
    rng = random.Random(4)
    for wait_for_a_result in (False, True):
        started = time.time()
        proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        workers: set[int] = set()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None and (
            len(workers) < 2 or (wait_for_a_result and not [p for p in out.glob("*.json")
                                                            if p.stat().st_mtime >= started])
        ):
            workers |= _children(proc.pid)
            time.sleep(0.02)
        assert workers, "the batch started no worker"
        if wait_for_a_result:
            time.sleep(rng.uniform(0.0, 0.3))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        _gone(workers, proc.pid)
        assert _digests(data) == inputs
        for result in out.glob("*.json"):
            assert json.loads(result.read_text())["converged"] is True  # complete, never half-written
        if (out / "summary.csv").exists():  # a batch killed before its end has none, or the last complete one
            assert len(pd.read_csv(out / "summary.csv")) == 4 and len(read_summary(out)) == 4
    # what a killed writer leaves (the kills above rarely land inside a write): the next run removes it
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    planted = [out / f".r0.json.graphcal-{dead.pid}.k1l2.tmp", out / f".summary.csv.graphcal-{dead.pid}.k3l4.tmp"]
    for path in planted:
        path.write_text("half")
    assert main(command[3:]) == 0
    assert _debris(out) == []
    assert list(read_summary(out)["status"]) == ["converged"] * 4
    assert sorted(p.name for p in out.glob("*.json")) == [f"r{i}.json" for i in range(4)]
    assert _digests(data) == inputs


def test_simulate_killed_at_random_moments_leaves_a_complete_dataset_or_none(tmp_path):
    """Issue 15, acceptance: kill -9 of ``graphcal simulate`` at random moments, half of them inside its write."""
    robot = tmp_path / "robot.toml"  # an input of the command
    robot.write_bytes((importlib.resources.files("graphcal.robot.builtin") / "irb140.toml").read_bytes())
    digest = hashlib.sha256(robot.read_bytes()).hexdigest()
    out = tmp_path / "sim"
    command = [sys.executable, "-m", "graphcal", "simulate", str(out), "--robot", str(robot), "--poses", "10000",
               "--seed", "3", "--overwrite"]
    rng = random.Random(15)
    debris_seen = set()
    for k in range(6):
        proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        if k % 2:  # a random moment of the write: once its temporary directory exists
            deadline = time.monotonic() + 30
            while (time.monotonic() < deadline and proc.poll() is None
                   and not list(tmp_path.glob(".sim.graphcal-*.tmp"))):
                time.sleep(0.005)
            time.sleep(rng.uniform(0.0, 0.1))  # it lives about 0.14 s (2-core machine)
        else:  # a random moment of the whole run
            time.sleep(rng.uniform(0.2, 2.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        _gone({proc.pid}, proc.pid)
        if out.exists():
            assert load_dataset(out).q.shape == (10000, 6)  # complete, never half-written
        assert hashlib.sha256(robot.read_bytes()).hexdigest() == digest
        debris_seen |= set(_debris(tmp_path))
    assert debris_seen, "no kill landed inside the write: the test did not test it"
    assert main(command[3:]) == 0
    assert _debris(tmp_path) == []
    assert load_dataset(out).q.shape == (10000, 6)
    assert hashlib.sha256(robot.read_bytes()).hexdigest() == digest


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def held_data(tmp_path_factory) -> Path:
    """r0..r3: quick datasets; held1..held5: copies of r0 whose solves never end under tests/held_batch.py."""
    root = tmp_path_factory.mktemp("held")
    for i in range(4):
        assert main(["simulate", str(root / f"r{i}"), "--poses", "300", "--seed", str(60 + i)]) == 0
    for i in range(1, 6):
        shutil.copytree(root / "r0", root / f"held{i}")
    return root


def _held_batch(datasets, out: Path, markers: Path, *options: str, once: bool = False) -> subprocess.Popen:
    """``graphcal batch DATASETS --out OUT OPTIONS`` in which the ``held*`` solves do not end (tests/held_batch.py)."""
    from .held_batch import COMMAND

    markers.mkdir(exist_ok=True)
    env = dict(os.environ, HELD_MARKERS=str(markers), HELD_ONCE="1" if once else "0")
    return subprocess.Popen([*COMMAND, *map(str, datasets), "--out", str(out), *options], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _wait_until(proc: subprocess.Popen, what: str, condition, timeout: float = 120.0) -> None:
    """Wait until ``condition()``; fail if the batch ends first. ``timeout`` only bounds a hang."""
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"the batch ended (exit {proc.returncode}) before {what}: {proc.communicate()[1].decode()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"no {what} after {timeout} s")
        time.sleep(0.02)


def _holders(markers: Path) -> list[tuple[str, int]]:
    """(dataset, pid) of every held solve started so far, in the order they started."""
    found = [(p.stat().st_mtime_ns, p.name.rsplit(".", 1)) for p in markers.iterdir()]
    return [(name, int(pid)) for _, (name, pid) in sorted(found)]


@pytest.mark.parametrize(("signum", "jobs"), [(signal.SIGINT, 2), (signal.SIGTERM, 2), (signal.SIGINT, 1)],
                         ids=["SIGINT-jobs2", "SIGTERM-jobs2", "SIGINT-jobs1"])
def test_batch_stopped_by_a_signal_keeps_what_finished_and_writes_the_summary(held_data, tmp_path, signum, jobs):
    """SIGINT/SIGTERM end the workers at once, keep the finished results, write the summary.

    r0 is solved; held1..held5 never finish by themselves, so the batch is
    still running when the signal comes (however loaded the machine), and it
    can only end by killing the solves that run.
    """
    inputs = _digests(held_data)
    out, markers = tmp_path / "out", tmp_path / "markers"
    datasets = [held_data / "r0", *(held_data / f"held{i}" for i in range(1, 6))]
    proc = _held_batch(datasets, out, markers, "--jobs", str(jobs))
    _wait_until(proc, f"r0's result and {jobs} held solve(s)",
                lambda: (out / "r0.json").exists() and len(_holders(markers)) == jobs)
    workers = _children(proc.pid)
    assert {pid for _, pid in _holders(markers)} <= (workers if jobs > 1 else {proc.pid})
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=120)  # returns once every holder of its pipes (the workers) is gone
    assert proc.returncode == 128 + signum, stderr.decode()
    _gone(workers, proc.pid)
    assert _digests(held_data) == inputs

    summary = read_summary(out)
    assert list(summary["dataset"]) == ["r0"] + [f"held{i}" for i in range(1, 6)]
    csv = pd.read_csv(out / "summary.csv", keep_default_na=False)
    assert list(csv["dataset"]) == list(summary["dataset"]) and list(csv["status"]) == list(summary["status"])
    assert list(summary["status"]) == ["converged"] + ["interrupted"] * 5
    not_run = summary[summary["status"] == "interrupted"]
    assert not_run["message"].str.startswith(f"not run: the batch was stopped by {signal.Signals(signum).name}").all()
    assert not_run["poses"].isna().all()
    assert sorted(p.name for p in out.glob("*.json")) == ["r0.json"]
    assert sorted(p.name for p in out.glob("*.md")) == ["r0.md"]
    assert json.loads((out / "r0.json").read_text())["converged"] is True
    assert _debris(out) == []
    lines = stderr.decode().splitlines()
    assert lines == [f"graphcal: interrupted by {signal.Signals(signum).name} after 1 of 6 datasets; "
                     f"{out / 'summary.csv'} covers the 1 that finished and marks the other 5 'interrupted'"], lines
    assert "interrupted" in stdout.decode()


@pytest.mark.parametrize("method", ["fork", "forkserver", "spawn"])
def test_a_batch_killed_with_sigkill_leaves_no_process_with_any_start_method(held_data, tmp_path, method):
    """kill -9 of a batch, one worker idle and one mid-solve: every process it started ends (server and tracker too).

    A forkserver's workers are the server's children, not the batch's: a
    parent-death signal alone leaves them, the server and the resource
    tracker running for ever.
    """
    out, markers = tmp_path / "out", tmp_path / "markers"
    proc = _held_batch([held_data / "r0", held_data / "held1"], out, markers, "--jobs", "2", "--start-method", method)
    _wait_until(proc, "r0's result and the held solve", lambda: (out / "r0.json").exists() and _holders(markers))
    started = _children(proc.pid)
    [(_, holder)] = _holders(markers)
    assert holder in started and len(started) >= {"fork": 2, "spawn": 3, "forkserver": 4}[method], started
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    _gone(started, proc.pid, timeout=30.0)
    assert json.loads((out / "r0.json").read_text())["converged"] is True


@pytest.mark.parametrize("kills", [1, 2], ids=["killed-once", "killed-twice"])
def test_a_killed_worker_loses_no_result(held_data, tmp_path, kills):
    """A worker killed with SIGKILL (the OOM killer's signal): the pool runs once more for the unfinished datasets.

    held1 is held in its worker until the test kills it, after the other
    datasets are solved (so that the kill breaks no other solve); killed
    once, its second attempt is solved and every dataset converges. Killed again in
    the restarted pool, it is recorded as an error and its earlier result is
    kept: no result that finished, in this run or an earlier one, is deleted.
    """
    datasets = [held_data / f"r{i}" for i in range(4)] + [held_data / "held1"]
    out, markers = tmp_path / "out", tmp_path / "markers"
    assert main(["batch", *map(str, datasets), "--out", str(out)]) == 0  # an earlier run: five results
    earlier = {p.name: p.read_bytes() for p in out.glob("*.json")}
    assert len(earlier) == 5
    proc = _held_batch(datasets, out, markers, "--jobs", "2", once=kills == 1)
    killed = []

    def others_solved_in_this_run() -> bool:  # the kill then breaks no other dataset's solve
        try:
            return all("--jobs 2" in json.loads((out / f"r{i}.json").read_text())["provenance"]["command"]
                       for i in range(4))
        except (OSError, ValueError, KeyError):  # a result being replaced
            return False

    for k in range(kills):
        _wait_until(proc, f"held solve {k + 1}", lambda: len(_holders(markers)) > k)
        _wait_until(proc, "the other datasets' results of this run", others_solved_in_this_run)
        name, pid = _holders(markers)[k]
        assert name == "held1" and pid in _children(proc.pid) and pid not in killed
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == (0 if kills == 1 else 1), stderr.decode()
    assert "restarted once after a worker died (killed by SIGKILL)" in stdout.decode(), stdout.decode()
    summary = read_summary(out).set_index("dataset")
    assert sorted(p.name for p in out.glob("*.json")) == sorted(earlier)  # nothing deleted
    for i in range(4):
        assert summary.loc[f"r{i}", "status"] == "converged"
        assert json.loads((out / f"r{i}.json").read_text())["converged"] is True
    if kills == 1:
        assert summary.loc["held1", "status"] == "converged"
        assert "--jobs 2" in json.loads((out / "held1.json").read_text())["provenance"]["command"]  # this run's
    else:
        assert summary.loc["held1", "status"] == "error" and summary.loc["held1", "error_type"] == "BrokenProcessPool"
        assert "killed by SIGKILL" in summary.loc["held1", "message"]
        assert summary.loc["held1", "message"].endswith("any earlier result of this dataset is kept")
        assert (out / "held1.json").read_bytes() == earlier["held1.json"]
    _gone(set(killed) | _children(proc.pid), proc.pid)


def test_import_sockets_quotes_placement_names_and_names_the_source_file(tmp_path, capsys):
    """Issue 15, item 8: a comma in a placement name; a bad reading named in its source file, not a temporary one."""
    raw = Path(__file__).resolve().parent / "data" / "mukca" / "panda_2"
    src = tmp_path / "src"
    names = sorted(p.name for p in raw.iterdir() if p.is_dir())[:2]
    shutil.copytree(raw / names[0], src / "front, left")
    shutil.copytree(raw / names[1], src / names[1])
    assert main(["import-sockets", str(src), str(tmp_path / "ds")]) == 0
    from graphcal.data.dataset import load_dataset

    ds = load_dataset(tmp_path / "ds")
    assert "front, left" in set(ds.extra["placement"])
    lines = (src / names[1] / "hole_1.csv").read_text().splitlines()
    cells = lines[2].split(",")
    cells[3] = "171.9"  # degrees, not radians
    lines[2] = ",".join(cells)
    (src / names[1] / "hole_1.csv").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["import-sockets", str(src), str(tmp_path / "ds2")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{src / names[1] / 'hole_1.csv'}: line 3, column 4" in err, err
    assert ".tmp" not in err and "degrees" in err
    assert not (tmp_path / "ds2").exists()
