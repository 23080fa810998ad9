"""``graphcal plan``: the uncertainty a program will give, before the robot moves (issue 19)."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import add_solve_flags, floats, solve_options
from graphcal.cli.output import stamp, write
from graphcal.io import check_outputs


def cmd_plan(args: argparse.Namespace) -> int:
    from graphcal.studies.planning import predict

    check_outputs({"--json": args.json}, inputs=list(args.programs))
    prediction = predict([str(p) for p in args.programs], noise=noise_value(args.noise), options=solve_options(args),
                         rod_length_sigma=args.rod_length_sigma)
    print(prediction.report(), end="")
    if args.json is not None:
        write({args.json: prediction.json_text(stamp(args))})
    return 0


def noise_value(values: list[float] | tuple[float, ...]) -> float | tuple[float, ...]:
    """``--noise``: one value for every joint, or one per joint (rad)."""
    return values[0] if len(values) == 1 else tuple(values)


def add_prediction_flags(p: argparse.ArgumentParser) -> None:
    """``--noise`` and ``--rod-length-sigma``: what the recording will have."""
    p.add_argument("--noise", type=floats, default=[1e-4], metavar="SIGMA",
                   help="joint (encoder) noise std, rad: one value or one per joint (default 1e-4)")
    p.add_argument("--rod-length-sigma", type=float, metavar="M",
                   help="the measured rod length's std, m (default: known exactly)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``plan`` to the sub-commands."""
    p = sub.add_parser(
        "plan", help="predict the std of every free parameter from program CSVs, before measuring",
        description="The stds, condition number and observability indices a solve of the program(s) will give, "
                    "from the programs' nominal poses and the joint noise alone: nothing is measured. One program "
                    "CSV (graphcal program --csv) per fixture. SI units: m, rad.",
    )
    p.add_argument("programs", nargs="+", type=Path, metavar="PROGRAM.csv")
    add_prediction_flags(p)
    p.add_argument("--json", type=Path, metavar="OUT.json", help="write the prediction as JSON")
    add_solve_flags(p)
    p.set_defaults(func=cmd_plan)
