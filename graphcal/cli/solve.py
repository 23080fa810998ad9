"""``graphcal solve``, ``identifiability`` and ``sensitivity``: identify, and judge what the data identify."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from graphcal.cli.args import add_solve_flags, dataset_files, names, positive, solve_options
from graphcal.cli.output import stamp, write
from graphcal.errors import GraphcalError
from graphcal.io import check_outputs
from graphcal.protocol import json_text


def cmd_solve(args: argparse.Namespace) -> int:
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.solve import solve

    check_outputs({"--json": args.json, "--report": args.report}, inputs=dataset_files(args.dataset))
    dataset = load_dataset(args.dataset)
    options = solve_options(args)
    if args.scale_method == "interpolate":
        from graphcal.estimation.scale import interpolate_rod_length

        interp = interpolate_rod_length(dataset, options, refit_outliers=args.exclude_outliers)
        print(interp.line())
        result = interp.result
    else:
        result = solve(dataset, options, refit_outliers=args.exclude_outliers)
    if result.refit:
        rows = result.options.exclude_rows
        print(f"[[Refit]] excluding {len(rows)} pose(s), the outliers and any --exclude-rows: rows "
              f"{', '.join(map(str, rows))}")
    if not result.status.ok:
        raise GraphcalError(f"{dataset.path}: {result.message}")
    print(result.report(), end="")
    if args.compare_dynamics:
        from graphcal.studies.dynamics_comparison import dynamics_comparison

        print(dynamics_comparison(dataset, options).report(), end="")
    outputs = {}
    if args.json is not None:
        outputs[args.json] = result.json_text(stamp(args))
    if args.report is not None:  # the Markdown report of graphcal report --markdown, its PNGs beside it
        from graphcal.report.document import render_outputs, report_identifiability

        outputs.update(render_outputs(result, dataset, report_identifiability(result, dataset), None, args.report))
    write(outputs, {args.json: "result JSON", args.report: "report (Markdown)"})
    if not result.converged:  # exit 1 says it did not converge; this line says why and what to do
        print(f"graphcal: warning: {dataset.path}: did not converge ({result.status}): {result.message}",
              file=sys.stderr)
    return 0 if result.converged else 1


def cmd_identifiability(args: argparse.Namespace) -> int:
    from graphcal.data.dataset import load_dataset
    from graphcal.studies.identifiability import dataset_identifiability

    check_outputs({"--json": args.json}, inputs=dataset_files(args.dataset))
    dataset = load_dataset(args.dataset)
    params = None if args.free in (None, ("all",)) else args.free
    ident = dataset_identifiability(
        dataset, parameters=params, at=args.at, tolerance=args.tolerance,
        threshold_length=args.threshold_length, threshold_angle=args.threshold_angle,
    )
    print(ident.report(), end="")
    if args.json is not None:
        write({args.json: json_text(ident.to_json(), stamp(args))})
    return 0


def cmd_sensitivity(args: argparse.Namespace) -> int:
    from graphcal.data.dataset import load_dataset
    from graphcal.robot.model import THESIS_FIXED
    from graphcal.studies.sensitivity import sensitivity

    check_outputs({"--json": args.json}, inputs=dataset_files(args.dataset))
    dataset = load_dataset(args.dataset)
    params = args.parameters or (THESIS_FIXED[1:] + ("rod_length",))
    out = []
    for name in params:
        s = sensitivity(dataset, name, error=args.error,
                        threshold_length=args.threshold_length, threshold_angle=args.threshold_angle)
        print(s.report())
        out.append(s.to_json())
    if args.json is not None:
        write({args.json: json_text({"tables": out}, stamp(args))})
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``solve``, ``identifiability`` and ``sensitivity`` to the sub-commands."""
    p = sub.add_parser("solve", help="identify the robot's parameters from a dataset")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the result JSON (the contract) here")
    p.add_argument("--report", type=Path, metavar="OUT.md",
                   help="write the full report as Markdown here, with its PNGs beside it (OUT_<figure>.png): "
                        "the same as graphcal report --markdown")
    p.add_argument("--scale-method", choices=("graph", "interpolate"), default="graph",
                   help="graph: estimate the rod with the distance factors in one solve (default); "
                        "interpolate: the thesis's two-rod interpolation (section 3.4), for comparison")
    p.add_argument("--compare-dynamics", action="store_true",
                   help="also identify without the stiffness correction and show both (thesis Tables 5.2 vs 5.3)")
    add_solve_flags(p)
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("identifiability", help="rank, null space, Table 3.1, observability of a dataset")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--free", type=names, default=None,
                   help="parameters to analyse: all (default: every robot parameter, fixtures, rod) or NAMES")
    p.add_argument("--at", choices=("nominal", "solution"), default="nominal",
                   help="linearise at the nominal model (default) or at the identified solution")
    p.add_argument("--tolerance", type=positive, default=1e-8, help="relative rank tolerance (default 1e-8)")
    p.add_argument("--threshold-length", type=positive, default=1e-3, help="std limit for lengths, m (default 1e-3)")
    p.add_argument("--threshold-angle", type=positive, default=1e-3, help="std limit for angles, rad (default 1e-3)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the analysis as JSON")
    p.set_defaults(func=cmd_identifiability)

    p = sub.add_parser("sensitivity", help="thesis Tables 3.2-3.8: fix a parameter with an error, re-solve")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--parameters", type=names,
                   help="parameters to fix with an error (default d1,d3,d5,theta1,theta5,theta6,rod_length)")
    p.add_argument("--error", type=positive, default=0.01, help="error in m or rad (default 0.01)")
    p.add_argument("--threshold-length", type=positive, default=50e-6, help="affected above this, m (default 5e-5)")
    p.add_argument("--threshold-angle", type=positive, default=50e-6, help="affected above this, rad (default 5e-5)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write the tables as JSON")
    p.set_defaults(func=cmd_sensitivity)
