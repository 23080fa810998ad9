"""``graphcal report``: the full calibration report (HTML and/or Markdown with plots)."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import add_solve_flags, changed_solve_flags, dataset_files, solve_options
from graphcal.cli.output import write
from graphcal.errors import GraphcalError
from graphcal.io import check_outputs


def _load_or_solve(spec: str, args: argparse.Namespace):
    """A result JSON is read (and its dataset loaded, for the poses); a dataset is solved with the flags.

    ``--resolve`` solves a result's dataset again with the result's own options and says whether it gives the
    recorded estimates; the report is still of the result as read.
    """
    from graphcal.data.dataset import load_dataset
    from graphcal.estimation.evaluate import result_dataset, with_poses
    from graphcal.estimation.result import CalibrationResult

    path = Path(spec)
    if path.is_file():
        changed = changed_solve_flags(args)
        if changed:
            raise GraphcalError(f"{path}: {', '.join(changed)} cannot change a result JSON (it is reported as "
                                "written); give the dataset instead")
        result = CalibrationResult.read(path)
        dataset = result_dataset(result, path)
        if args.resolve:
            from graphcal.estimation.resolve import resolve_result_json

            resolve_result_json(path)
            print(f"[[Reproducibility]] re-solving {dataset.path} with the result's options gives the estimates "
                  f"{path} records")
        return with_poses(result, dataset), dataset
    if args.resolve:
        raise GraphcalError(f"{spec}: --resolve re-solves the dataset of a result JSON; give the result JSON")
    from graphcal.estimation.solve import solve

    dataset = load_dataset(spec)
    result = solve(dataset, solve_options(args), refit_outliers=args.exclude_outliers)
    if not result.status.ok:
        raise GraphcalError(f"{dataset.path}: {result.message}")
    return result, dataset


def cmd_report(args: argparse.Namespace) -> int:
    """``graphcal report``: print the text report, write the HTML and/or Markdown report.

    Returns 0 when the solve converged, 1 when it did not (the report is
    still written). Every user error raises :class:`GraphcalError` before
    anything is written.
    """
    from graphcal.report.document import render_outputs, report_identifiability

    spec = Path(args.dataset_or_result)
    check_outputs({"--html": args.html, "--markdown": args.markdown},
                  inputs=[spec] if spec.is_file() else dataset_files(args.dataset_or_result))
    result, dataset = _load_or_solve(args.dataset_or_result, args)
    ident = report_identifiability(result, dataset)
    outputs = render_outputs(result, dataset, ident, args.html, args.markdown)
    print(result.report(), end="")
    print(ident.report(), end="")
    write(outputs)
    return 0 if result.converged else 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``report`` to the sub-commands."""
    p = sub.add_parser(
        "report", help="full calibration report with plots: one self-contained HTML file and/or Markdown",
        description="Solve a dataset (or read a graphcal solve --json result) and write the "
                    "full report: statistics, parameters, Table 5.2 deviations, correlations, residuals, the poses "
                    "on the fitted sphere, identifiability and observability.",
    )
    p.add_argument("dataset_or_result", metavar="DATASET_OR_RESULT",
                   help="dataset directory, bundled dataset name (e.g. irb140_table52) or result JSON of "
                        "graphcal solve")
    p.add_argument("--html", type=Path, metavar="OUT.html", help="write the report as one self-contained HTML file")
    p.add_argument("--markdown", type=Path, metavar="OUT.md",
                   help="write the report as Markdown, with its PNGs beside it (OUT_<figure>.png)")
    p.add_argument("--resolve", action="store_true",
                   help="for a result JSON: solve its dataset again with its options and check that it gives the "
                        "recorded estimates (a reproducibility check; the report is of the result as read)")
    add_solve_flags(p)
    p.set_defaults(func=cmd_report)
