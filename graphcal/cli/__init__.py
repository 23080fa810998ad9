"""The ``graphcal`` command line: a thin layer over the library.

Each command module registers its sub-commands (``register(sub)``); each
handler parses its flags, calls the library, prints and writes. Building the
parser imports only the standard library and the option dataclasses: the
library's modules (and GTSAM, pandas, matplotlib) are imported by the handler
that needs them, so ``graphcal --help`` is instant.

Every sub-command prints to stdout; errors print one line to stderr, exit
non-zero and never show a traceback (set ``GRAPHCAL_DEBUG=1`` to see one).

The command modules: ``solve`` (solve, identifiability, sensitivity), ``report``, ``dataset`` (info),
``plan``, ``program``, ``check`` (check-program), ``simulate``, ``sockets`` (import-sockets), ``record``,
``verify`` (verify, simulate-verification, export), ``crossval``, ``frames`` (base-frame), ``dynamics`` (clamping,
friction and their simulations), ``batch`` (batch, fleet); shared by them: ``args`` (argument types, shared flags),
``flags`` (library parameter names to flags), ``output`` (writing a command's outputs).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from typing import Callable, Sequence

# graphcal's linear algebra is many small BLAS calls: extra BLAS threads only spin against each other
# (3-4x slower when the other core is busy, and CPU burnt even when it is idle). threadpoolctl (below)
# limits the BLAS libraries loaded when a command starts; scipy's own OpenBLAS loads later, so the
# command line asks every OpenBLAS for one thread before any is loaded. A user's setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from graphcal.cli import (
    batch,
    check,
    crossval,
    dataset,
    dynamics,
    frames,
    plan,
    program,
    record,
    report,
    simulate,
    sockets,
    solve,
    verify,
)
from graphcal.cli.args import OneLineParser
from graphcal.errors import GraphcalError, GraphcalWarning
from graphcal.protocol import provenance
from graphcal.version import __version__  # noqa: E402 - after the thread setting, before numpy can load

#: Command modules in the order their commands appear in ``graphcal --help``.
COMMAND_MODULES = (dataset, solve, sockets, crossval, simulate, program, check, plan, report, dynamics, verify, frames,
                   batch, record)


def build_parser() -> argparse.ArgumentParser:
    """The ``graphcal`` argument parser with every sub-command."""
    parser = OneLineParser(
        prog="graphcal",
        description="Kinematic robot calibration with a double ball-bar, solved as a GTSAM factor graph.",
    )
    parser.add_argument("--version", action="version", version=f"graphcal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``graphcal`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    # the command line as given, for the provenance of the files the command writes
    args.command_line = ["graphcal", *(sys.argv[1:] if argv is None else [str(a) for a in argv])]
    with warnings.catch_warnings(record=True) as caught:
        code = _run(func, args)
    # a failure's one line says what went wrong; its side warnings would only confuse
    if code in (0, 1) and not sys.stderr.closed:
        for text in dict.fromkeys(str(w.message) if issubclass(w.category, GraphcalWarning)
                                  else f"{w.category.__name__}: {w.message}" for w in caught):
            print(f"graphcal: warning: {text}", file=sys.stderr)
    return code


def _run(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """``func(args)``, every failure turned into one stderr line and an exit status."""
    try:
        # one BLAS thread for the BLAS libraries already loaded (see OPENBLAS_NUM_THREADS above)
        from threadpoolctl import threadpool_limits

        # the provenance of this command's JSON files, made first: a bad SOURCE_DATE_EPOCH stops it before any work
        args.provenance = provenance(getattr(args, "command_line", None))
        with threadpool_limits(limits=1, user_api="blas"):
            return func(args)
    except GraphcalError as exc:
        from graphcal.cli.flags import shown

        print(f"graphcal: error: {shown(exc, getattr(args, 'command', None))}", file=sys.stderr)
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
