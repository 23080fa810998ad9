"""Whole-process solve: ``graphcal solve DS --json OUT`` against scipy baselines run as processes of their own.

Each run is a fresh Python process that loads the same dataset and writes
a JSON (graphcal: the result contract; the baselines: estimates and the
covariance ``inv(J^T J)``), so imports, loading, the solve and the
covariance are all in the time, on both sides:

- ``graphcal``: the ``graphcal solve DS --json OUT`` command (default
  options: Huber, noise-scale estimation, marginals, the report printed);
- ``scipy-jac``: ``scipy.optimize.least_squares(method="lm")`` on graphcal's
  vectorised whitened residuals with the analytic Jacobian (plain least
  squares: the cheapest honest baseline);
- ``scipy-fd``: the same with scipy's default 2-point finite differences.

Every child runs with ``OPENBLAS_NUM_THREADS=1`` (graphcal's command line
sets it for itself; the baselines get the same), so no side is charged for
idle BLAS threads spinning. Runs are interleaved (graphcal, scipy-jac, scipy-fd, graphcal, ...) so that
load on the machine hits all alike; each figure is the median of
``--pairs`` runs. CPU time (user + system) and peak RSS come from
``os.wait4`` for each child. Prints seconds and ratios graphcal / baseline.
The last line per size is graphcal's peak RSS above a process that only
imports what it imports, per pose. Children run byte-compiled, as an installed package does (one untimed run
of each kind first; ``PYTHONDONTWRITEBYTECODE`` is dropped for them).

``python benchmarks/solve_process.py [--sizes 12000] [--pairs 5]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def child_scipy(dataset: str, out: str, analytic: bool) -> None:
    """The baseline process: load, build the vectorised residuals, least_squares, inv(J^T J), write JSON."""
    import numpy as np
    from solve_speed import scipy_fit  # this script's directory is on sys.path

    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.graph import build_problem
    from graphcal.estimation.options import SolveOptions

    problem = build_problem(load_dataset(dataset), SolveOptions(robust="none"))
    x, cov = scipy_fit(problem, analytic)
    Path(out).write_text(json.dumps({"names": list(problem.layout.estimated_names), "x": x.tolist(),
                                     "std": np.sqrt(np.diag(cov)).tolist()}))


#: the import baseline: a process that imports what ``graphcal solve`` imports, and stops
IMPORTS = [sys.executable, "-c",
           "import graphcal.cli, graphcal.cli.solve, graphcal.data.dataset, graphcal.estimation.solve"]


def run(argv: list[str]) -> tuple[float, float, float]:
    """Run a child process; return (CPU s, wall s, peak RSS MiB)."""
    start = time.perf_counter()
    # every child with one BLAS thread, as graphcal's command line runs itself: the same policy on both sides;
    # and byte-compiled, as an installed package is (pip compiles at install; PYTHONDONTWRITEBYTECODE would
    # have every child compile graphcal's sources again, about 60 ms for graphcal solve)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["OPENBLAS_NUM_THREADS"] = "1"
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}): {err}")
    return usage.ru_utime + usage.ru_stime, wall, usage.ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="12000")
    parser.add_argument("--pairs", type=int, default=5)
    parser.add_argument("--child", nargs=3, metavar=("KIND", "DATASET", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        kind, dataset, out = args.child
        child_scipy(dataset, out, analytic=kind == "scipy-jac")
        return
    graphcal = [sys.executable, "-m", "graphcal"]
    me = [sys.executable, __file__, "--child"]
    print(f"{'poses':>7} {'kind':>10} {'cpu s':>7} {'wall s':>7} {'MiB':>6} {'cpu ratio':>10}  (median of "
          f"{args.pairs})")
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(s) for s in args.sizes.split(",")):
            ds = Path(tmp) / f"n{n}"
            subprocess.run(graphcal + ["simulate", str(ds), "--robot", "irb140", "--poses", str(n), "--noise", "1e-4",
                                       "--seed", str(n), "--errors", "thesis-5.2"], check=True,
                           stdout=subprocess.DEVNULL)
            runs = {
                "graphcal": graphcal + ["solve", str(ds), "--json", str(Path(tmp) / "g.json")],
                "scipy-jac": me + ["scipy-jac", str(ds), str(Path(tmp) / "j.json")],
                "scipy-fd": me + ["scipy-fd", str(ds), str(Path(tmp) / "f.json")],
            }
            times: dict[str, list[tuple[float, float, float]]] = {k: [] for k in runs}
            for argv in runs.values():  # one untimed run each: byte-compiles, warms the file cache
                run(argv)
            for _ in range(args.pairs):
                for kind, argv in runs.items():
                    times[kind].append(run(argv))
            med = {k: tuple(statistics.median(t[i] for t in v) for i in range(3)) for k, v in times.items()}
            for kind, (cpu, wall, rss) in med.items():
                ratio = "" if kind == "graphcal" else f"{med['graphcal'][0] / cpu:10.2f}"
                print(f"{n:>7} {kind:>10} {cpu:7.2f} {wall:7.2f} {rss:6.0f} {ratio:>10}")
            base = statistics.median(run(IMPORTS)[2] for _ in range(3))
            print(f"{n:>7} graphcal peak RSS above its imports ({base:.0f} MiB): "
                  f"{(med['graphcal'][2] - base) * 2**20 / n:.0f} B per pose")


if __name__ == "__main__":
    main()
