"""The ``graphcal`` command line.

Every sub-command prints to stdout; errors print one line to stderr, exit
non-zero and never show a traceback (set ``GRAPHCAL_DEBUG=1`` to see one).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Callable, NoReturn, Sequence

import numpy as np

from graphcal.data.dataset import Dataset, load_dataset
from graphcal.errors import GraphcalError
from graphcal.io import check_output_dir, parse_point
from graphcal.robot.model import default_fixed


# ------------------------------------------------------------------- helpers
def _floats(text: str, n: int | None = None, what: str = "value") -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} must be comma-separated numbers, got '{text}'") from None
    if n is not None and len(values) != n:
        raise argparse.ArgumentTypeError(f"{what} needs {n} numbers, got '{text}'")
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{what} must be finite, got '{text}'")
    return values


def _non_negative(text: str) -> float:
    """A finite number >= 0 (a std in SI units)."""
    value = _floats(text, 1)[0]
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be zero or positive, got '{text}'")
    return value


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(",") if n.strip())


def _prior(text: str) -> tuple[str, float, float]:
    """``NAME=VALUE:SIGMA`` -> (name, value, sigma)."""
    name, sep, rest = text.partition("=")
    value, sep2, sigma = rest.partition(":")
    try:
        out = (name.strip(), float(value), float(sigma))
    except ValueError:
        out = None
    if not sep or not sep2 or out is None or not out[2] > 0:
        raise argparse.ArgumentTypeError(f"--prior takes NAME=VALUE:SIGMA with a positive SIGMA, got '{text}'")
    return out


def _rows(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"rows must be comma-separated integers, got '{text}'") from None


def _errors_arg(text: str) -> str | dict[str, float]:
    """``random``, ``none``, ``thesis-4.1``, ``thesis-5.2`` or ``name=value,...`` (m, rad)."""
    if text in ("random", "none", "thesis-4.1", "thesis-5.2"):
        return text
    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(
                f"--errors takes random, none, thesis-4.1, thesis-5.2 or NAME=VALUE,... (m, rad); got '{item}'"
            )
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--errors: '{value}' is not a number") from None
    return out


# ------------------------------------------------------------------ commands
def format_info(ds: Dataset) -> str:
    """A summary of a dataset: robot, poses per fixture, joint use, dynamics, fixed set."""
    robot = ds.robot
    lines = [f"dataset    {ds.path}", f"robot      {robot.name} ({ds.robot_spec}): {robot.description}"]
    lines.append(f"poses      {ds.n_poses}")
    counts = ds.poses_per_fixture()
    for f in ds.fixtures:
        c = ", ".join(f"{v:.4f}" for v in f.centre)
        lines.append(f"  fixture {f.id} ({f.kind}): {counts[f.id]} poses, centre guess [{c}] m")
    for fd in ds.fixture_distances:
        lines.append(
            f"  distance fixture {fd.between[0]} - {fd.between[1]}: {fd.distance:.6f} m "
            f"+/- {fd.sigma * 1e6:.1f} um"
        )
    if any(f.kind == "sphere" for f in ds.fixtures):
        state = "known" if ds.rod_length_known else "unknown, to be estimated"
        sig = f" +/- {ds.rod_length_sigma * 1e6:.1f} um" if ds.rod_length_sigma else ""
        lines.append(f"rod length {ds.rod_length:.6f} m{sig} ({state})")
    noise = ", ".join(f"{v * 1e6:.1f}" for v in ds.joint_noise)
    lines.append(f"noise      [{noise}] urad per joint")
    lines.append("joint ranges used [deg] (limits [deg], fraction of range used):")
    qmin, qmax = ds.q_measured.min(axis=0), ds.q_measured.max(axis=0)
    for i in range(robot.n_joints):
        span = robot.upper[i] - robot.lower[i]
        lines.append(
            f"  q{i + 1}: {math.degrees(qmin[i]):8.2f} .. {math.degrees(qmax[i]):8.2f}"
            f"   ({math.degrees(robot.lower[i]):7.1f} .. {math.degrees(robot.upper[i]):7.1f}, "
            f"{(qmax[i] - qmin[i]) / span:5.1%})"
        )
    if ds.torques is None:
        lines.append("torques    none")
    else:
        tmax = np.abs(ds.torques).max(axis=0)
        lines.append("torques    tau1..tau{}: max |tau| [{}] N m".format(
            robot.n_joints, ", ".join(f"{v:.2f}" for v in tmax)))
    if ds.dynamics is None:
        lines.append("dynamics   no stiffness correction")
    else:
        corr = np.abs(ds.q_measured - ds.q).max(axis=0)
        lines.append(
            "dynamics   stiffness correction (eq. 5.1) applied: max |correction| [{}] urad".format(
                ", ".join(f"{v * 1e6:.1f}" for v in corr))
        )
    if ds.fixed is not None:
        lines.append(f"fixed      {', '.join(ds.fixed)} (from [identification])")
    else:
        try:
            lines.append(f"fixed      {', '.join(default_fixed(robot))} (default)")
        except GraphcalError as exc:
            lines.append(f"fixed      none set: {exc}")
    return "\n".join(lines)


def cmd_info(args: argparse.Namespace) -> int:
    print(format_info(load_dataset(args.dataset)))
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    if getattr(args, "program", None):
        from graphcal.program.program import simulate_program_cmd

        return simulate_program_cmd(args)
    from graphcal.simulation.shadow import SimulationSpec, errors_from_spec, simulate

    errors = errors_from_spec(args.errors)
    noise = args.noise[0] if len(args.noise) == 1 else args.noise
    spec = SimulationSpec(
        robot=args.robot,
        n_poses=args.poses,
        noise=noise,
        seed=args.seed,
        errors=errors,
        fixtures=tuple(args.fixture) if args.fixture else None,
        rod_length=args.rod_length,
        rod_length_known=args.rod_known,
        fixed=args.fixed,
        distance_sigma=args.distance_sigma,
        gravity=args.gravity,
        torque_noise=args.torque_noise,
    )
    sim = simulate(spec)
    sim.write(args.outdir, overwrite=args.overwrite)
    print(
        f"wrote {args.outdir}: {sim.q_true.shape[0]} poses of a shadow {sim.nominal.name} on "
        f"{len(sim.fixtures)} fixture(s), rod {sim.rod_length} m, noise "
        f"{', '.join(f'{v * 1e6:g}' for v in sorted(set(sim.noise_sigma.tolist())))} urad, "
        f"max sphere residual before noise {np.max(np.abs(sim.sphere_residual)):.1e} m"
    )
    return 0




def solve_options(args: argparse.Namespace):
    """SolveOptions from the solve command's flags."""
    from graphcal.estimation.graph import SolveOptions

    return SolveOptions(
        fix=args.fix or (),
        free=args.free or (),
        noise="isotropic" if args.isotropic_noise is not None else "propagated",
        isotropic_sigma=args.isotropic_noise,
        max_iterations=args.max_iterations,
        covariance_scale=args.covariance_scale,
        robust=args.robust,
        robust_threshold=args.robust_threshold,
        priors=tuple(args.prior or ()),
        exclude_rows=tuple(args.exclude_rows or ()),
        compliance=tuple(args.compliance or ()),
        socket_sigma=args.socket_sigma,
    )


def cmd_solve(args: argparse.Namespace) -> int:
    from graphcal.io import atomic_write
    from graphcal.estimation.solve import solve

    check_output_dir(args.json, "--json")
    check_output_dir(args.report, "--report")
    dataset = load_dataset(args.dataset)
    options = solve_options(args)
    if args.scale_method == "interpolate":
        from graphcal.estimation.scale import interpolate_rod_length

        interp = interpolate_rod_length(dataset, options)
        print(f"[[Scale]] thesis interpolation (eqs. 3.2-3.4): rods {interp.rod_lengths[0]:.6f}, "
              f"{interp.rod_lengths[1]:.6f} m give fixture distances {interp.distances[0]:.6f}, "
              f"{interp.distances[1]:.6f} m; measured {interp.measured_distance:.6f} m -> rod {interp.rod_length:.6f} m")
        result = interp.result
    else:
        result = solve(dataset, options)
    if args.exclude_outliers and result.status != "rank-deficient" and len(result.outliers):
        from dataclasses import replace

        rows = tuple(sorted(set(options.exclude_rows) | set(int(r) for r in result.outliers["row"])))
        print(f"[[Refit]] excluding {len(rows)} pose(s) beyond 3 sigma: rows {', '.join(map(str, rows))}")
        result = solve(dataset, replace(options, exclude_rows=rows))
    if result.status == "rank-deficient":
        raise GraphcalError(f"{dataset.path}: {result.message}")
    print(result.report(), end="")
    if args.compare_dynamics:
        from graphcal.studies.study import dynamics_comparison

        print(dynamics_comparison(dataset, options).text(), end="")
    if args.json is not None:
        result.write_json(args.json)
    if args.report is not None:
        atomic_write(args.report, result.report(fmt="markdown"))
    return 0 if result.converged else 1


def _check_names(dataset: Dataset, names, flag: str) -> None:
    try:
        dataset.robot.check_names(names)
    except GraphcalError as exc:
        raise GraphcalError(f"{flag}: {exc}") from None


def cmd_identifiability(args: argparse.Namespace) -> int:
    import json

    from graphcal.io import atomic_write
    from graphcal.studies.study import dataset_identifiability

    check_output_dir(args.json, "--json")
    dataset = load_dataset(args.dataset)
    params = None if args.free in (None, ("all",)) else args.free
    if params is not None:
        _check_names(dataset, [p for p in params if p != "rod_length" and not p.startswith("fixture")], "--free")
    ident = dataset_identifiability(
        dataset, parameters=params, at=args.at, tolerance=args.tolerance,
        threshold_length=args.threshold_length, threshold_angle=args.threshold_angle,
    )
    print(ident.summary(), end="")
    if args.json is not None:
        atomic_write(args.json, json.dumps(ident.to_json(), indent=2, allow_nan=False) + "\n")
    return 0


def cmd_sensitivity(args: argparse.Namespace) -> int:
    import json

    from graphcal.io import atomic_write
    from graphcal.robot.model import THESIS_FIXED
    from graphcal.studies.study import sensitivity

    check_output_dir(args.json, "--json")
    dataset = load_dataset(args.dataset)
    params = args.parameters or (THESIS_FIXED[1:] + ("rod_length",))
    _check_names(dataset, [p for p in params if p != "rod_length"], "--parameters")
    out = []
    for name in params:
        s = sensitivity(dataset, name, error=args.error,
                        threshold_length=args.threshold_length, threshold_angle=args.threshold_angle)
        print(s.text())
        out.append(s.to_json())
    if args.json is not None:
        atomic_write(args.json, json.dumps(out, indent=2) + "\n")
    return 0


def cmd_import_sockets(args: argparse.Namespace) -> int:
    from graphcal.data.sockets import import_sockets

    out = import_sockets(args.dir, args.outdir, robot=args.robot, distance=args.distance,
                         distance_sigma=args.distance_sigma, noise=args.noise, overwrite=args.overwrite)
    ds = load_dataset(out)
    print(f"wrote {out}: {ds.n_poses} poses on {len(ds.fixtures)} socket fixtures "
          f"({len(ds.fixture_distances)} placements, {args.distance} m apart)")
    return 0


def cmd_crossval(args: argparse.Namespace) -> int:
    import json

    from graphcal.studies.crossval import crossval
    from graphcal.io import atomic_write
    from graphcal.report.plots import figure_png

    check_output_dir(args.json, "--json")
    check_output_dir(args.plot, "--plot")
    dataset = load_dataset(args.dataset)
    cv = crossval(dataset, tuple(args.train_size), solve_options(args),
                  select=None if args.select == "none" else args.select, blocks=args.select_blocks)
    print(cv.text(), end="")
    print(cv.table.assign(consistency_um=cv.table["consistency"] * 1e6,
                          distortion_um=cv.table["distortion"] * 1e6)
          [["train", "test", "consistency_um", "distortion_um", "status"]].to_string(index=False,
                                                                                    float_format="%.1f"))
    png = figure_png(cv.figure()) if args.plot is not None else None  # render before writing anything
    if args.json is not None:
        table = cv.table.astype(object).where(cv.table.notna(), None)  # NaN is not JSON
        atomic_write(args.json, json.dumps({"table": table.to_dict(orient="records"), "in_sample": cv.in_sample},
                                           indent=2, allow_nan=False) + "\n")
    if png is not None:
        atomic_write(args.plot, png)
    return 0


def add_solve_flags(p: argparse.ArgumentParser) -> None:
    """Flags shared by the commands that run an identification."""
    p.add_argument("--fix", type=_names, help="also hold these parameters fixed (comma-separated names)")
    p.add_argument("--free", type=_names, help="estimate these parameters although fixed by default")
    p.add_argument(
        "--isotropic-noise", type=float, metavar="SIGMA",
        help="use one residual std SIGMA (m) for every pose instead of the propagated joint noise",
    )
    p.add_argument(
        "--socket-sigma", type=_non_negative, default=1.5e-4, metavar="SIGMA",
        help="seating error of the ball in a socket fixture, m per axis, added to the joint noise (default 1.5e-4)",
    )
    p.add_argument(
        "--covariance-scale", choices=("auto", "always", "never"), default="auto",
        help="scale the covariance by the reduced chi-square: auto (when it exceeds 1), always, never",
    )
    p.add_argument("--max-iterations", type=int, default=100, help="LM iteration limit (default 100)")
    p.add_argument("--robust", choices=("huber", "cauchy", "none"), default="huber",
                   help="M-estimator against docking slips: huber (default), cauchy, none (plain least squares)")
    p.add_argument("--robust-threshold", type=float, default=3.0,
                   help="robust threshold in per-pose sigmas (default 3)")
    p.add_argument("--prior", type=_prior, action="append", metavar="NAME=VALUE:SIGMA",
                   help="a measured parameter, e.g. a2=0.36:1e-5 (m or rad); repeatable")
    p.add_argument("--exclude-rows", type=_rows, metavar="ROWS", help="leave these poses.csv rows out (comma-separated)")
    p.add_argument("--compliance", type=_names, metavar="NAMES",
                   help="estimate these spring constants with the geometry, e.g. spring2,spring3 (needs [dynamics])")
    p.add_argument("--exclude-outliers", action="store_true",
                   help="solve, then refit without the poses beyond 3 sigma (they are listed as excluded)")


# -------------------------------------------------------------------- parser
class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (and exits 2), like every other error."""

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        self.exit(2, f"graphcal: error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="graphcal",
        description="Kinematic robot calibration with a double ball-bar, solved as a GTSAM factor graph.",
    )
    parser.add_argument("--version", action="version", version="graphcal 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("info", help="summarise a dataset (path or bundled name)")
    p.add_argument("dataset", metavar="DATASET")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("solve", help="identify the robot's parameters from a dataset")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the result JSON (the contract) here")
    p.add_argument("--report", type=Path, metavar="OUT.md", help="write the report as Markdown here")
    p.add_argument("--scale-method", choices=("graph", "interpolate"), default="graph",
                   help="graph: estimate the rod with the distance factors in one solve (default); "
                        "interpolate: the thesis's two-rod interpolation (section 3.4), for comparison")
    p.add_argument("--compare-dynamics", action="store_true",
                   help="also identify without the stiffness correction and show both (thesis Tables 5.2 vs 5.3)")
    add_solve_flags(p)
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("identifiability", help="rank, null space, Table 3.1, observability of a dataset")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--free", type=_names, default=None,
                   help="parameters to analyse: all (default: every robot parameter, fixtures, rod) or NAMES")
    p.add_argument("--at", choices=("nominal", "solution"), default="nominal",
                   help="linearise at the nominal model (default) or at the identified solution")
    p.add_argument("--tolerance", type=float, default=1e-8, help="relative rank tolerance (default 1e-8)")
    p.add_argument("--threshold-length", type=float, default=1e-3, help="std limit for lengths, m (default 1e-3)")
    p.add_argument("--threshold-angle", type=float, default=1e-3, help="std limit for angles, rad (default 1e-3)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the analysis as JSON")
    p.set_defaults(func=cmd_identifiability)

    p = sub.add_parser("sensitivity", help="thesis Tables 3.2-3.8: fix a parameter with an error, re-solve")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--parameters", type=_names,
                   help="parameters to fix with an error (default d1,d3,d5,theta1,theta5,theta6,rod_length)")
    p.add_argument("--error", type=float, default=0.01, help="error in m or rad (default 0.01)")
    p.add_argument("--threshold-length", type=float, default=50e-6, help="affected above this, m (default 5e-5)")
    p.add_argument("--threshold-angle", type=float, default=50e-6, help="affected above this, rad (default 5e-5)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the tables as JSON")
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("import-sockets", help="import socket recordings (one sub-directory per placement)")
    p.add_argument("dir", metavar="DIR", type=Path)
    p.add_argument("outdir", metavar="OUTDIR", type=Path)
    p.add_argument("--robot", default="panda", help="built-in model or robot TOML (default panda)")
    p.add_argument("--distance", type=float, default=0.05, help="distance between the two sockets, m (default 0.05)")
    p.add_argument("--distance-sigma", type=float, default=1e-5, help="its std, m (default 1e-5)")
    p.add_argument("--noise", type=float, default=1e-4, help="joint noise std written to the dataset, rad")
    p.add_argument("--overwrite", action="store_true", help="replace OUTDIR if it exists")
    p.set_defaults(func=cmd_import_sockets)

    p = sub.add_parser("crossval", help="train on some fixture groups (placements), judge on the others")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--by", choices=("fixture-group",), default="fixture-group")
    p.add_argument("--train-size", type=lambda t: [int(v) for v in t.split(",")], default=[1],
                   help="placements to train on, comma-separated sizes (default 1)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write every fold's numbers as JSON")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="box plot of held-out consistency")
    p.add_argument("--select", choices=("none", "block-cv"), default="none",
                   help="block-cv: per training fold, fix at nominal the parameters whose removal improves an "
                        "inner cross-validation on the training poses only (slow)")
    p.add_argument("--select-blocks", type=int, default=5, help="inner cross-validation blocks (default 5)")
    add_solve_flags(p)
    p.set_defaults(func=cmd_crossval)

    p = sub.add_parser("simulate", help="simulate a shadow robot on the ball-bar and write a dataset")
    p.add_argument("outdir", metavar="OUTDIR", type=Path)
    p.add_argument("--robot", default="irb140", help="built-in model name or robot TOML path (default irb140)")
    p.add_argument("--poses", type=int, default=500, help="number of poses (default 500)")
    p.add_argument(
        "--noise", type=lambda t: _floats(t, None, "--noise"), default=(1e-4,),
        help="encoder noise std in rad, one value or one per joint (default 1e-4)",
    )
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument(
        "--errors", type=_errors_arg, default="random",
        help="shadow robot errors: random (default), none, thesis-4.1, thesis-5.2, or NAME=VALUE,... in m/rad",
    )
    p.add_argument("--fixture", type=parse_point, action="append", help="fixture centre X,Y,Z in m (repeat for several)")
    p.add_argument("--rod-length", type=float, help="rod length in m (default: scaled to the robot)")
    p.add_argument(
        "--rod-known", action=argparse.BooleanOptionalAction, default=True,
        help="write rod_length_known (default: known)",
    )
    p.add_argument("--fixed", type=_names, help="write [identification] fixed = NAMES (comma-separated)")
    p.add_argument("--gravity", action="store_true",
                   help="deflect the joints by gravity through the spring constants and write torques + [dynamics]")
    p.add_argument("--torque-noise", type=float, default=0.0, help="motor torque noise std, N m (default 0)")
    p.add_argument("--distance-sigma", type=float, metavar="SIGMA",
                   help="with several fixtures, write the measured distance between consecutive ones, std SIGMA m")
    p.add_argument("--overwrite", action="store_true", help="replace OUTDIR if it exists")
    from graphcal.program.program import add_program_parsers, add_simulate_program_flags

    add_simulate_program_flags(p)
    p.set_defaults(func=cmd_simulate)
    add_program_parsers(sub)

    from graphcal.report.document import add_report_parser
    from graphcal.dynamics.dynamics import add_dynamics_parsers
    from graphcal.batch.runner import add_batch_parsers
    from graphcal.verification.verify import add_verify_parsers

    add_report_parser(sub)
    add_dynamics_parsers(sub)
    add_verify_parsers(sub)
    add_batch_parsers(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``graphcal`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        # graphcal's linear algebra is many small BLAS calls: extra BLAS threads only spin
        # against each other (3-4x slower when the other core is busy), so use one.
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            return func(args)
    except GraphcalError as exc:
        print(f"graphcal: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("graphcal: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `graphcal ... | head`: the reader left; not an error of ours
        sys.stderr.close()
        return 0
    except Exception as exc:  # noqa: BLE001 - the one place that turns surprises into one line
        if os.environ.get("GRAPHCAL_DEBUG"):
            raise
        print(
            f"graphcal: internal error: {type(exc).__name__}: {exc} "
            "(set GRAPHCAL_DEBUG=1 for a traceback, and please report it)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
