"""Batch speed: ``graphcal batch`` sequentially, with ``--jobs 2``, and on a two-worker Dask cluster.

Simulates ``--datasets`` IRB140 datasets (random errors, 100 urad noise,
``--poses`` poses each) once into a temporary directory, then times, in
this process, :func:`graphcal.batch.run_batch` over all of them:

- sequential (``jobs=1``: in this process, imports already warm, so the
  sequential time carries no start-up cost);
- ``jobs=2`` with each worker start method (``auto`` is what ``graphcal
  batch --jobs 2`` uses; ``forkserver`` and ``spawn`` show what their
  fresh-interpreter imports cost); the time includes starting the workers;
- a ``dask.distributed.LocalCluster(n_workers=2, threads_per_worker=1,
  processes=True)`` through ``--scheduler`` (the cluster's own start-up is
  timed apart: ``--scheduler`` uses an existing cluster).

Each mode runs ``--repeat`` times, the process-pool modes interleaved
round by round (so a burst of load from elsewhere hits them alike), the
cluster's runs after them (a Dask client leaves a thread behind, and
``--jobs`` forks only a single-threaded process). ``first`` is a mode's
first run, ``best`` its fastest; the ratios are sequential (best) /
parallel. A forkserver
stays up between runs with graphcal imported, so only its ``first`` run
shows what one ``graphcal batch`` command pays. ``solve s`` is the sum of the per-dataset times measured inside
the workers (load + solve + JSON + report), so a ratio below 2 splits into
start-up cost (time - solve s / 2) and slower solves (solve s above the
sequential one). Every run's outputs are checked to be byte-identical (a result JSON up to its provenance).
Run: ``python benchmarks/batch_speed.py [--datasets 20] [--poses 2000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

from graphcal.batch.options import BatchOptions
from graphcal.batch.runner import BatchResult, run_batch
from graphcal.batch.worker import solve_one
from graphcal.simulation.shadow import SimulationSpec, simulate


class Mode:
    """One way of running the batch, its wall times (s) and the result of its fastest run."""

    def __init__(self, label: str, options: BatchOptions, out: Path) -> None:
        self.label, self.options, self.out = label, options, out
        self.times: list[float] = []
        self.best: BatchResult | None = None

    def run(self, specs: list[str]) -> None:
        t = time.perf_counter()
        result = run_batch(specs, self.out, self.options)
        self.times.append(time.perf_counter() - t)
        if self.times[-1] == min(self.times):
            self.best = result


def outputs(directory: Path) -> dict[str, bytes]:
    # a result JSON's last key, its provenance (the time), differs between runs; every byte before it may not
    return {p.name: p.read_bytes().partition(b',\n  "provenance": {')[0]
            for p in sorted(directory.iterdir()) if p.suffix in (".json", ".md", ".csv")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--datasets", type=int, default=20)
    parser.add_argument("--poses", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-dask", action="store_true", help="skip the LocalCluster run")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "data").mkdir()
        t = time.perf_counter()
        for i in range(args.datasets):
            sim = simulate(SimulationSpec(robot="irb140", n_poses=args.poses, seed=1000 + i))
            sim.write(root / "data" / f"r{i:02d}")
        print(f"{args.datasets} simulated IRB140 datasets of {args.poses} poses in {time.perf_counter() - t:.1f} s; "
              f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} at start")
        specs = [str(root / "data" / "r*")]
        solve_one(str(root / "data" / "r00"))  # warm the imports of this process

        modes = [
            Mode("sequential", BatchOptions(jobs=1, progress=False), root / "out-seq"),
            Mode("--jobs 2", BatchOptions(jobs=2, progress=False), root / "out-jobs"),
            Mode("--jobs 2 forkserver", BatchOptions(jobs=2, start_method="forkserver", progress=False),
                 root / "out-forkserver"),
            Mode("--jobs 2 spawn", BatchOptions(jobs=2, start_method="spawn", progress=False), root / "out-spawn"),
        ]
        for _ in range(args.repeat):
            for mode in modes:
                assert threading.active_count() == 1  # so --jobs 2 (auto) forks
                mode.run(specs)
        cluster_start = None
        if not args.no_dask:
            from dask.distributed import LocalCluster

            t = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
                cluster_start = time.perf_counter() - t
                mode = Mode("dask LocalCluster(2)", BatchOptions(scheduler=cluster.scheduler_address, progress=False),
                            root / "out-dask")
                for _ in range(args.repeat):
                    mode.run(specs)
                modes.append(mode)

        runs = [(m.label, m.times[0], min(m.times), m.best) for m in modes]
        reference = outputs(runs[0][3].out_dir)
        seq = runs[0][2]
        print(f"{'mode':<22} {'runner':<26} {'first s':>7} {'best s':>7} {'ratio first':>11} {'ratio best':>10} "
              f"{'solve s':>8} {'identical':>9}")
        for label, first, best, batch in runs:
            same = outputs(batch.out_dir) == reference
            work = sum(o.seconds for o in batch.outcomes)
            print(f"{label:<22} {batch.runner[:26]:<26} {first:>7.2f} {best:>7.2f} {seq / first:>11.2f} "
                  f"{seq / best:>10.2f} {work:>8.2f} {'yes' if same else 'NO':>9}")
        if cluster_start is not None:
            print(f"(LocalCluster start-up, not in its time: {cluster_start:.2f} s)")
        print(f"load average {os.getloadavg()[0]:.2f} at the end; {args.repeat} runs each; "
              "solve s = sum of the per-dataset times inside the workers (best run)")


if __name__ == "__main__":
    main()
