"""Does graphcal record keep up with a robot while it estimates live? (issue 21)

    python benchmarks/record_stream.py [--poses 12000] [--every 50] [--rate 200]

Plans a program of about ``--poses`` recorded poses for the IRB 140, lets the shadow robot run it
(100 urad), starts ``graphcal record`` as its own process with the live estimate every ``--every`` poses,
and streams the poses through :class:`graphcal.record.Client`:

- first as fast as the server answers, to report its sustained rate (poses/s) against the target rate
  (the ratio says how much faster than ``--rate`` it keeps up);
- the live update times against the pose count (from the server's own lines): by quarter, at 1,000, 4,000,
  8,000 and 12,000 poses, and how they grow;
- the time from the end of the stream to ``result.json`` on disk;
- the same poses through a live estimator in this process, its last estimate against the batch solve.

The baseline is the same stream into a server without the live estimate (``--no-live``), in the same run.
``--baseline REV`` also streams into the live server of revision ``REV`` (its ``graphcal`` and ``factors``
extracted with ``git archive``, run with ``PYTHONPATH`` on them) and prints the total live update time of
both, and their ratio.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from graphcal.cli import main as graphcal
from graphcal.record.client import Client

ROOT = Path(__file__).resolve().parents[1]


def _server(out: Path, experiment: Path, *extra: str, tree: Path = ROOT) -> tuple[subprocess.Popen, int]:
    env = {**os.environ, "PYTHONPATH": str(tree)} if tree != ROOT else None
    proc = subprocess.Popen([sys.executable, "-m", "graphcal", "record", str(out), "--listen", "127.0.0.1:0",
                             "--experiment", str(experiment), *extra], stdout=subprocess.PIPE, text=True, cwd=tree,
                            env=env)
    while True:
        line = proc.stdout.readline()
        if not line:
            raise SystemExit("the server did not start")
        found = re.search(r"listening on [\d.]+:(\d+)", line)
        if found:
            return proc, int(found.group(1))


def _stream(lines: list[str], port: int) -> float:
    """Send every pose as fast as the server answers; seconds taken."""
    start = time.perf_counter()
    with Client("127.0.0.1", port, header=lines[0].split(",")) as client:
        for line in lines[1:]:
            reply = client.send_line(line)
            if not reply.startswith(("ok", "identified")):
                raise SystemExit(f"the server refused a pose: {reply}")
    return time.perf_counter() - start


def _extract(revision: str, into: Path) -> Path:
    """The ``graphcal`` and ``factors`` packages of ``revision`` in ``into`` (via ``git archive``)."""
    into.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "graphcal", "factors"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def _updates(log: list[str]) -> list[tuple[int, float]]:
    """(poses, update ms) of every live update line of a server's log."""
    return [(int(m.group(1)), float(m.group(2))) for m in
            (re.search(r"live: (\d+) poses.*update (\d+) ms", ln) for ln in log) if m]


def _run(lines: list[str], experiment: Path, out: Path, *extra: str,
         tree: Path = ROOT) -> tuple[float, float, list[str]]:
    proc, port = _server(out, experiment, *extra, tree=tree)
    seconds = _stream(lines, port)
    ended = time.perf_counter()
    while not (out / "result.json").is_file():
        time.sleep(0.01)
    result_after = time.perf_counter() - ended
    proc.terminate()
    log, _ = proc.communicate(timeout=120)
    return seconds, result_after, log.splitlines()


def _against_batch(directory: Path, every: int) -> tuple[float, float]:
    """The recorded poses through a :class:`~graphcal.estimation.live.LiveEstimator` in this process, an
    update every ``every`` poses, against the batch solve of the same dataset: the largest
    ``|live - batch| / std`` of the estimates, and the largest ``|live std / batch std - 1|``."""
    from graphcal.data.dataset import load_dataset
    from graphcal.data.experiment import Experiment
    from graphcal.estimation.live import LiveEstimator
    from graphcal.estimation.solve import solve

    dataset = load_dataset(directory)
    live = LiveEstimator(Experiment.from_mapping(dataset.experiment))
    for start in range(0, dataset.n_poses, every):
        live.add(dataset.q_measured[start:start + every], dataset.fixture_id[start:start + every])
        live.update()
    batch = solve(dataset)
    last = live.latest
    assert last.n_poses == dataset.n_poses and last.names == batch.names
    return (float(np.max(np.abs(last.estimates - batch.estimates) / batch.stddev)),
            float(np.max(np.abs(last.stddev / batch.stddev - 1))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=12000)
    parser.add_argument("--every", type=int, default=50)
    parser.add_argument("--rate", type=float, default=200.0, help="the robot's pose rate to keep up with, poses/s")
    parser.add_argument("--baseline", help="git revision whose live server to compare the total update time with")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="graphcal-record-bench-") as tmp:
        root = Path(tmp)
        for argv in (["program", "--robot", "irb140", "--fixture", "0.35,-0.3,0.2", "--rod-length", "0.25",
                      "--record-all", "--wrist", "one", "--poses", str(args.poses), "--csv", str(root / "p.csv")],
                     ["simulate", str(root / "sim"), "--program", str(root / "p.csv"), "--seed", "1"]):
            if graphcal(argv) != 0:
                raise SystemExit(f"graphcal {' '.join(argv)} failed")
        lines = [ln for ln in (root / "sim" / "poses.csv").read_text().splitlines() if ln.strip()]
        n = len(lines) - 1
        base, base_result, _ = _run(lines, root / "sim" / "experiment.toml", root / "plain", "--no-live")
        live, live_result, log = _run(lines, root / "sim" / "experiment.toml", root / "live", "--update-every",
                                      str(args.every))
        updates = _updates(log)
        print(f"{n} poses, live update every {args.every}")
        print(f"  record only      : {n / base:7.0f} poses/s ({n / base / args.rate:.1f}x the {args.rate:g} poses/s "
              f"target); result.json {base_result:.2f} s after the stream")
        print(f"  record + live    : {n / live:7.0f} poses/s ({n / live / args.rate:.1f}x the target; "
              f"{base / live:.2f}x the record-only rate); result.json {live_result:.2f} s after the stream")
        if updates:
            poses, ms = np.array(updates).T
            print(f"  live updates     : {len(updates)}, median {np.median(ms):.0f} ms, max {ms.max():.0f} ms")
            for lo, hi in ((0, n // 4), (n // 4, n // 2), (n // 2, 3 * n // 4), (3 * n // 4, n + 1)):
                sel = (poses > lo) & (poses <= hi)
                if sel.any():
                    print(f"    poses {lo:>6}-{hi:<6}: median update {np.median(ms[sel]):6.1f} ms "
                          f"({np.median(ms[sel]) / args.every:.2f} ms per new pose)")
            marks = [m for m in (1000, 4000, 8000, 12000) if m <= poses.max()]
            at = [ms[np.argmin(np.abs(poses - m))] for m in marks]
            shown = ", ".join(f"{m:,} poses {t:.0f} ms" for m, t in zip(marks, at, strict=True))
            print(f"  update at        : {shown}")
            slope = np.polyfit(poses, ms, 1)[0]
            print(f"  growth           : {slope * 1000:.2f} ms per 1,000 poses stored (linear fit of update time)")
            total = float(np.sum(ms))
            print(f"  total update time: {total / 1e3:.1f} s over {len(updates)} updates")
        moved, spread = _against_batch(root / "live", args.every)
        print(f"  last live update : {moved:.4f} std from the batch solve of the same poses (largest), stds "
              f"within {spread * 100:.2f} %")
        if args.baseline:
            tree = _extract(args.baseline, root / "baseline")
            old_live, _, old_log = _run(lines, root / "sim" / "experiment.toml", root / "live_baseline",
                                        "--update-every", str(args.every), tree=tree)
            old = np.array([ms for _, ms in _updates(old_log)])
            print(f"  baseline {args.baseline}: {n / old_live:7.0f} poses/s, {len(old)} updates, median "
                  f"{np.median(old):.0f} ms, total update time {old.sum() / 1e3:.1f} s; current/baseline total "
                  f"{total / old.sum():.3f}")


if __name__ == "__main__":
    main()
