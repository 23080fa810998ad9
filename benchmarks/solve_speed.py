"""Solve speed: graphcal (GTSAM graph build + LM + marginals) against scipy.

For simulated IRB140 datasets of 1,000 to 48,000 poses (thesis Table 5.4
has 11,939), times in the same process:

- graphcal: ``build_problem`` + ``gtsam.LevenbergMarquardtOptimizer`` +
  ``gtsam.Marginals`` (everything ``graphcal.solve`` does after loading),
  with plain least squares (``robust="none"``) so that both sides minimise
  the same objective; the default Huber solve is timed too (``huber s``);
- scipy: ``scipy.optimize.least_squares`` on the same whitened residuals,
  vectorised, once with the same analytic Jacobian (``jac=``) and once with
  scipy's default 2-point finite differences, plus the covariance
  ``inv(J^T J)`` so both sides deliver the same thing.

Runs are interleaved round by round (graphcal, Huber, scipy-jac, scipy-fd,
graphcal, ...) and each figure is the median of ``--repeat`` rounds. Prints
seconds per pose and the ratio graphcal / scipy. Run:
``python benchmarks/solve_speed.py [--sizes 1000,4000,12000,48000] [--repeat 5]``.
"""

from __future__ import annotations

import os

# as the command line runs (graphcal/cli/__init__.py), for both sides
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from graphcal.data.dataset import load_dataset
from graphcal.estimation.graph import build_problem, values_from_vector
from graphcal.estimation.options import SolveOptions
from graphcal.estimation.solve import solve
from graphcal.simulation.shadow import THESIS_TABLE_5_2, SimulationSpec, simulate


def scipy_fit(problem, analytic: bool, timed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """least_squares on ``problem``'s whitened rows, then inv(J^T J); ``timed`` excludes building the problem."""
    if timed:
        _START[0] = time.perf_counter()
    x0 = problem.vector_at(problem.initial)

    def fun(x):
        return problem.whitened_jacobian(values_from_vector(problem, x))[1]

    def jac(x):
        return problem.whitened_jacobian(values_from_vector(problem, x))[0]

    fit = least_squares(fun, x0, jac=jac if analytic else "2-point", method="lm", xtol=1e-12, ftol=1e-12)
    j = jac(fit.x)
    return fit.x, np.linalg.inv(j.T @ j)


#: when the timed part of a run began (scipy_fit with timed=True resets it after building its problem)
_START = [0.0]


def timed(fn) -> tuple[float, object]:
    """(seconds, result) of one call of ``fn`` (:func:`scipy_fit` with ``timed`` resets the start)."""
    _START[0] = time.perf_counter()
    out = fn()
    return time.perf_counter() - _START[0], out


def interleaved(fns: dict, repeat: int) -> dict[str, tuple[float, object]]:
    """Each of ``fns`` run ``repeat`` times, round by round (so load hits all alike): median s and a result."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    out: dict[str, object] = {}
    for _ in range(repeat):
        for name, fn in fns.items():
            t, out[name] = timed(fn)
            times[name].append(t)
    return {k: (statistics.median(v), out[k]) for k, v in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,4000,12000,48000")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved rounds; each figure is their median")
    parser.add_argument("--no-scipy", action="store_true", help="graphcal only (for the largest sizes)")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"{'poses':>7} {'graphcal s':>11} {'us/pose':>8} {'scipy-jac s':>12} {'ratio':>6} "
          f"{'scipy-fd s':>11} {'ratio':>6} {'iters':>5} {'max |dx|/std':>13} {'huber s':>8} {'iters':>5}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            sim = simulate(SimulationSpec(n_poses=n, seed=n, errors=THESIS_TABLE_5_2))
            ds = load_dataset(sim.write(Path(tmp) / f"n{n}"))
            plain = SolveOptions(robust="none")  # the same objective as scipy's least squares
            fns = {"graphcal": lambda: solve(ds, plain), "huber": lambda: solve(ds, SolveOptions())}
            if not args.no_scipy:
                # a fresh problem per run: its memo of whitened Jacobians must not carry over between runs
                fns["scipy-jac"] = lambda: scipy_fit(build_problem(ds, plain), True, timed=True)
                fns["scipy-fd"] = lambda: scipy_fit(build_problem(ds, plain), False, timed=True)
            med = interleaved(fns, args.repeat)
            (t_gc, result), (t_hu, huber) = med["graphcal"], med["huber"]
            if args.no_scipy:
                print(f"{n:>7} {t_gc:>11.3f} {t_gc / n * 1e6:>8.1f} {'-':>12} {'-':>6} {'-':>11} {'-':>6} "
                      f"{result.iterations:>5} {'-':>13} {t_hu:>8.3f} {huber.iterations:>5}")
                continue
            (t_sj, (x_sj, _)), (t_fd, _) = med["scipy-jac"], med["scipy-fd"]
            agree = np.max(np.abs(result.estimates - x_sj) / result.stddev)
            print(f"{n:>7} {t_gc:>11.3f} {t_gc / n * 1e6:>8.1f} {t_sj:>12.3f} {t_gc / t_sj:>6.2f} "
                  f"{t_fd:>11.3f} {t_gc / t_fd:>6.2f} {result.iterations:>5} {agree:>13.2e} "
                  f"{t_hu:>8.3f} {huber.iterations:>5}")


if __name__ == "__main__":
    main()
