"""``graphcal batch`` and ``graphcal fleet``: many datasets at once, one robot type across a fleet."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from graphcal.batch.options import START_METHODS, Z_THRESHOLD, BatchOptions, FleetOptions
from graphcal.cli.args import add_solve_flags, positive_int, solve_options
from graphcal.io import check_outputs, write_outputs


def cmd_batch(args: argparse.Namespace) -> int:
    """``graphcal batch``: 0 when every dataset converged, 1 when any failed (everything is still written).

    Stopped by SIGINT or SIGTERM, it writes what finished and the summary
    (the rest marked ``interrupted``), prints one line on stderr and exits
    130 or 143 (128 + the signal's number).
    """
    from graphcal.batch.runner import BatchInterrupted, run_batch

    options = BatchOptions(
        solve=solve_options(args), exclude_outliers=bool(getattr(args, "exclude_outliers", False)),
        jobs=args.jobs, scheduler=args.scheduler, start_method=args.start_method, progress=args.progress,
        command=tuple(getattr(args, "command_line", ())) or None,
        tls_ca_file=args.tls_ca_file, tls_cert=args.tls_cert, tls_key=args.tls_key,
    )
    try:
        batch = run_batch(args.datasets, args.out, options)
    except BatchInterrupted as stop:
        batch = stop.result
    for path in batch.skipped:
        print(f"graphcal batch: skipped {path}: a glob match that is not a directory", file=sys.stderr)
    print(batch.report(), end="", flush=True)
    if os.environ.get("GRAPHCAL_DEBUG"):
        for o in batch.outcomes:
            if o.traceback:
                print(f"--- {o.dataset}\n{o.traceback}", file=sys.stderr)
    if batch.interrupted_by is not None:
        print(f"graphcal: {batch.interruption}", file=sys.stderr)
    return batch.exit_code


def cmd_fleet(args: argparse.Namespace) -> int:
    """``graphcal fleet``: print the fleet tables; write the HTML page and the PNG when asked."""
    from graphcal.batch.fleet import load_fleet

    read = Path(args.summary_dir)  # the summary and the result JSONs load_fleet reads
    check_outputs({"--html": args.html, "--plot": args.plot},
                  inputs=[read / "summary.parquet", read / "summary.csv", *read.glob("*.json")])
    report = load_fleet(args.summary_dir, robot=args.robot, options=FleetOptions(z_threshold=args.threshold))
    print(report.report(), end="")
    outputs = {}
    if args.plot is not None:
        outputs[args.plot] = report.png()
    if args.html is not None:
        outputs[args.html] = report.html()
    write_outputs(outputs)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``batch`` and ``fleet`` to the sub-commands."""
    p = sub.add_parser(
        "batch", help="solve many datasets (paths or globs), in parallel or on a Dask cluster",
        description="Solve every dataset with the same options; write <name>.json, <name>.md and "
                    "summary.csv/summary.parquet in DIR. A failed dataset is recorded and the batch carries on; "
                    "exit status 1 when any dataset failed.",
    )
    p.add_argument("datasets", nargs="+", metavar="DATASET",
                   help="dataset directory, a glob pattern (quoted, so that the shell leaves it) or bundled "
                        "dataset name")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--jobs", type=positive_int, default=1, metavar="N",
                   help="solve in N worker processes on this machine (default 1: in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask distributed cluster, e.g. tls://host:8786 with --tls-* (workers "
                        "need graphcal and the dataset paths); tcp:// is plaintext and unauthenticated: whoever "
                        "reaches the scheduler runs code on its workers and the batch unpickles their results")
    p.add_argument("--tls-ca-file", metavar="CA.pem",
                   help="with a tls:// --scheduler: the CA certificate that signed the cluster's certificates")
    p.add_argument("--tls-cert", metavar="CERT.pem", help="with a tls:// --scheduler: this client's certificate")
    p.add_argument("--tls-key", metavar="KEY.pem",
                   help="with a tls:// --scheduler: this client's private key (when not in --tls-cert)")
    p.add_argument("--start-method", choices=START_METHODS, default="auto",
                   help="how --jobs starts its workers: auto (default: fork when safe, else forkserver), "
                        "fork, forkserver, spawn")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: only when stderr is a terminal)")
    add_solve_flags(p)
    p.set_defaults(func=cmd_batch)

    p = sub.add_parser(
        "fleet", help="fleet report of a batch: parameter distributions, outlier robots, scale from the fleet",
        description="From a graphcal batch output directory of one robot type: each parameter's deviation across "
                    "robots, robots far outside the fleet (robust z-score), and each robot's scale factor "
                    "(identified / nominal lengths) with the rod length it implies.",
    )
    p.add_argument("summary_dir", type=Path, metavar="SUMMARY_DIR", help="the --out directory of graphcal batch")
    p.add_argument("--html", type=Path, metavar="OUT.html", help="write the report as one self-contained HTML page")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="write the distribution plots as PNG")
    p.add_argument("--robot", metavar="NAME", help="use only the datasets of this robot (for a mixed batch)")
    p.add_argument("--threshold", type=float, default=Z_THRESHOLD, metavar="Z",
                   help=f"flag robots beyond this robust z-score (default {Z_THRESHOLD:g})")
    p.set_defaults(func=cmd_fleet)
