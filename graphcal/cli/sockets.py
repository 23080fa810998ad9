"""``graphcal import-sockets``: a dataset from socket recordings (one sub-directory per placement)."""

from __future__ import annotations

import argparse
from pathlib import Path

from graphcal.cli.args import add_robot_flags, robot_links


def cmd_import_sockets(args: argparse.Namespace) -> int:
    from graphcal.data.dataset import load_dataset
    from graphcal.data.sockets import import_sockets

    out = import_sockets(args.dir, args.outdir, robot=args.robot, **robot_links(args), distance=args.distance,
                         distance_sigma=args.distance_sigma, noise=args.noise, overwrite=args.overwrite,
                         inertials=args.inertials, limits=args.limits)
    ds = load_dataset(out)
    print(f"wrote {out}: {ds.n_poses} poses on {len(ds.fixtures)} socket fixtures "
          f"({len(ds.fixture_distances)} placements, {args.distance} m apart)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``import-sockets`` to the sub-commands."""
    p = sub.add_parser("import-sockets", help="import socket recordings (one sub-directory per placement)")
    p.add_argument("dir", metavar="DIR", type=Path)
    p.add_argument("outdir", metavar="OUTDIR", type=Path)
    add_robot_flags(p, "panda")
    p.add_argument("--distance", type=float, default=0.05, help="distance between the two sockets, m (default 0.05)")
    p.add_argument("--distance-sigma", type=float, default=1e-5, help="its std, m (default 1e-5)")
    p.add_argument("--noise", type=float, default=1e-4, help="joint noise std written to the dataset, rad")
    p.add_argument("--inertials", metavar="NAME|FILE",
                   help="a URDF robot's link masses from a built-in robot, robot TOML or URDF, matched by link name")
    p.add_argument("--limits", choices=("robot", "data"), default="robot",
                   help="joint limits: robot (the robot file's; a reading outside is refused, the default) or data "
                        "(widened to the readings, with a warning per joint)")
    p.add_argument("--overwrite", action="store_true", help="replace OUTDIR if it exists")
    p.set_defaults(func=cmd_import_sockets)
