"""``graphcal info``: what a dataset holds."""

from __future__ import annotations

import argparse


def cmd_info(args: argparse.Namespace) -> int:
    from graphcal.data.dataset import load_dataset
    from graphcal.data.info import format_info

    print(format_info(load_dataset(args.dataset)))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``info`` to the sub-commands."""
    p = sub.add_parser("info", help="summarise a dataset (path or bundled name)")
    p.add_argument("dataset", metavar="DATASET")
    p.set_defaults(func=cmd_info)
