"""``graphcal crossval``: train on some fixture groups (placements), judge the calibration on the others."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import add_solve_flags, dataset_files, positive_int, positive_ints, solve_options
from graphcal.cli.output import stamp, write
from graphcal.errors import GraphcalError
from graphcal.io import check_outputs


def cmd_crossval(args: argparse.Namespace) -> int:
    from graphcal.data.dataset import load_dataset
    from graphcal.figures import figure_png
    from graphcal.studies.crossval import compare_compliance, crossval

    check_outputs({"--json": args.json, "--plot": args.plot}, inputs=dataset_files(args.dataset))
    dataset = load_dataset(args.dataset)
    options = solve_options(args)
    comparison = None
    if args.compare_compliance:
        if args.select != "none":
            raise GraphcalError("--compare-compliance and --select: give one or the other")
        comparison = compare_compliance(dataset, tuple(options.compliance), tuple(args.train_size), options)
        cv = comparison.compliance if comparison.winner()[0] == "compliance" else comparison.geometry
    else:
        cv = crossval(dataset, tuple(args.train_size), options,
                      select=None if args.select == "none" else args.select, blocks=args.select_blocks)
    print(cv.report(), end="")
    folds = cv.table()
    print(folds.assign(consistency_um=folds["consistency"] * 1e6, distortion_um=folds["distortion"] * 1e6)
          [["train", "test", "consistency_um", "distortion_um", "status", "verdict"]]
          .to_string(index=False, float_format="%.1f"))
    if comparison is not None:
        print(comparison.report(), end="")
    outputs = {}
    if args.json is not None:
        outputs[args.json] = (comparison or cv).json_text(stamp(args))
    if args.plot is not None:
        from graphcal.report.result_figures import crossval_figure

        outputs[args.plot] = figure_png(crossval_figure(cv))
    write(outputs)
    verdict = cv.verdict()[0]
    print(cv.verdict_line())
    return 1 if verdict == "poor" else 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``crossval`` to the sub-commands."""
    p = sub.add_parser("crossval", help="train on some fixture groups (placements), judge on the others")
    p.add_argument("dataset", metavar="DATASET")
    p.add_argument("--by", choices=("fixture-group",), default="fixture-group")
    p.add_argument("--train-size", type=positive_ints, default=(1,),
                   help="placements to train on, comma-separated sizes (default 1)")
    p.add_argument("--json", type=Path, metavar="OUT", help="write every fold's numbers as JSON")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="box plot of held-out consistency")
    p.add_argument("--select", choices=("none", "block-cv"), default="none",
                   help="block-cv: per training fold, fix at nominal the parameters whose removal improves an "
                        "inner cross-validation on the training poses only (slow)")
    p.add_argument("--select-blocks", type=positive_int, default=5, help="inner cross-validation blocks (default 5)")
    p.add_argument("--compare-compliance", action="store_true",
                   help="cross-validate the geometry alone and with the --compliance spring constants estimated, "
                        "and say which generalises by held-out placement")
    add_solve_flags(p)
    p.set_defaults(func=cmd_crossval)
