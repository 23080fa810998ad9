"""Faults (issue 15, item 8): a killed write leaves no file half-written, and its debris is cleaned by the next run."""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from graphcal.cli import main
from graphcal.data.dataset import resolve_dataset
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


def test_batch_killed_with_sigkill_leaves_no_worker_running(tmp_path):
    """Issue 15, item 4: workers end with their parent (the kernel's parent-death signal)."""
    for i in range(4):
        assert main(["simulate", str(tmp_path / f"r{i}"), "--poses", "4000", "--seed", str(40 + i)]) == 0
    proc = subprocess.Popen([sys.executable, "-m", "graphcal", "batch", str(tmp_path / "r*"), "--out",
                             str(tmp_path / "out"), "--jobs", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: set[int] = set()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(workers) < 2 and proc.poll() is None:
        workers |= _children(proc.pid)
        time.sleep(0.05)
    assert workers, "the batch started no worker"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)], "workers outlived the killed batch"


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
