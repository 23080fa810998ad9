"""``graphcal record``: a recording server that grows a dataset from a joint stream."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from graphcal.cli.args import non_negative, positive, positive_int
from graphcal.record.options import IDLE_TIMEOUT, UPDATE_EVERY


def cmd_record(args: argparse.Namespace) -> int:
    """``graphcal record OUTDIR --listen HOST:PORT --experiment experiment.toml``: serve until SIGINT/SIGTERM."""
    from graphcal.record.server import format_address, is_loopback, open_recording, parse_address

    address = parse_address(args.listen, allow_remote=args.allow_remote)
    until = _until(args.until_std) if args.until_std else None
    server = open_recording(args.outdir, args.experiment, address, live=not args.no_live,
                            update_every=args.update_every, until=until, update_seconds=args.update_seconds,
                            idle_timeout=args.idle_timeout)
    where = format_address(*server.address)
    try:
        remote = not is_loopback(address[0])
    except ValueError:  # a host name
        remote = True
    if remote:
        print(f"graphcal: warning: listening on {where} for other machines: the record protocol is plaintext and "
              "unauthenticated, anyone who reaches the port can add poses to OUTDIR (keep it on a trusted network "
              "or behind a firewall or an SSH tunnel)", file=sys.stderr, flush=True)
    store = server.store
    server.serve(announce=(*([store.note] if store.note else []),
                           f"recording into {store.directory}: {store.n_poses} poses stored; listening on {where}"))
    server.say(f"stopped: {store.n_poses} poses in {store.poses_path}")
    return 0


#: ``--until-std`` units: factor to m or rad
UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "rad": 1.0, "mrad": 1e-3, "urad": 1e-6}


def _until(text: str) -> tuple[float, float]:
    """``20um,0.1mrad`` -> (2e-05 m, 1e-04 rad): the std targets of lengths and angles."""
    from graphcal.errors import GraphcalError

    out: dict[str, float] = {}
    for part in text.split(","):
        number = part.strip().rstrip("abcdefghijklmnopqrstuvwxyz")
        unit = part.strip()[len(number):]
        if unit not in UNITS or not number:
            raise GraphcalError(f"--until-std {text}: give a length and an angle with units, e.g. 20um,0.1mrad")
        kind = "angle" if unit.endswith("rad") else "length"
        try:
            value = float(number) * UNITS[unit]
        except ValueError:
            raise GraphcalError(f"--until-std {text}: '{number}' is not a number") from None
        if not value > 0:
            raise GraphcalError(f"--until-std {text}: targets must be positive")
        out[kind] = value
    if set(out) != {"length", "angle"}:
        raise GraphcalError(f"--until-std {text}: give both a length and an angle target, e.g. 20um,0.1mrad")
    return out["length"], out["angle"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``record`` to the sub-commands."""
    p = sub.add_parser(
        "record", help="serve a joint stream into a dataset: one line per pose, each on disk before it is acknowledged",
        description="A line protocol over TCP: the client sends the poses.csv header (answered 'ready N'), then one "
                    "CSV row per pose (answered 'ok N', or 'error: REASON' when not stored). Every pose is flushed "
                    "and fsync-ed before 'ok'. When a client leaves, OUTDIR/result.json and result.md are written. "
                    "The same command resumes a recording. SIGINT/SIGTERM end it (exit 0). SI units.")
    p.add_argument("outdir", type=Path, metavar="OUTDIR", help="the dataset directory to grow (created if missing)")
    p.add_argument("--listen", default="127.0.0.1:5005", metavar="HOST:PORT",
                   help="address to listen on (default 127.0.0.1:5005; port 0: any free port, printed)")
    p.add_argument("--experiment", type=Path, required=True, metavar="experiment.toml",
                   help="the dataset contract's experiment file; copied into OUTDIR (a resumed OUTDIR must hold "
                        "the same)")
    p.add_argument("--allow-remote", action="store_true",
                   help="listen on an address that is not loopback (other machines can then send poses; the "
                        "protocol is plaintext and unauthenticated: a trusted network only)")
    p.add_argument("--update-every", type=positive_int, default=UPDATE_EVERY, metavar="K",
                   help=f"update the live estimate every K poses (default {UPDATE_EVERY})")
    p.add_argument("--update-seconds", type=non_negative, metavar="T",
                   help="also update it when T seconds have passed since the last update (and a pose came in)")
    p.add_argument("--idle-timeout", type=positive, default=IDLE_TIMEOUT, metavar="SECONDS",
                   help=f"close a client that sends nothing for this long, freeing the seat for a bridge that "
                        f"reconnects (default {IDLE_TIMEOUT:g} s; TCP keepalive also finds a peer that lost power)")
    p.add_argument("--until-std", metavar="LENGTH,ANGLE",
                   help="stop rule, e.g. 20um,0.1mrad: once every free parameter's live std is below its target, "
                        "rows are answered 'identified N' so that the controller can stop")
    p.add_argument("--no-live", action="store_true", help="no live estimate (only record, and solve at the end)")
    p.set_defaults(func=cmd_record)
